"""The racing benchmark's tables, built from run folders' ``evaluation.json`` without driving.

    python -m regq_agent.run evaluate --run runs/bench/seed0/peer_regq ...   # each run, once
    python -m regq_agent.experiments.benchmark runs/bench --table results/racing_benchmark.csv

Every ``evaluation.json`` (and per-track ``evaluation_<track>.json``) under the given folders
(:mod:`regq_agent.racing.evaluate`) gives one row per run, and every group of runs that differ
only in their seed gives a summary row over the seeds. Seeds are the unit of every interval
(:func:`regq_agent.stats.seed_estimate`): per seed, the mean over its K evaluation episodes;
over seeds, their mean (IQM from 10 seeds) with a 95% CI from a bootstrap that resamples whole
seeds, the paired t-interval beside it below 10 seeds, the seeds' SD and the smallest
difference a paired t-test on that many seeds detects with 80% power. A run's row is one
seed: its means over its episodes, and no interval (``interval`` says so). Columns
(:data:`COLUMNS`):

- ``reference, control, method, seed, seeds, epoch, samples, track``: what drove, where; a
  summary row's ``seed`` lists its seeds (``"0 1 2"``), ``seeds`` counts them;
- ``start_sha256``: the first 12 hex digits of the start (pretrained actor) of each seed's
  trial (:func:`start_of`); ``start_matches``: ``yes`` where it is the seed's committed start
  (the seed's ``pretrained`` evaluation's ``actor_sha256``), ``no: seed <S> ...`` (naming
  the seeds) where it is a known re-made start (:func:`load_remade_starts`), empty where a
  hash is missing;
- ``interval``: what the intervals are over (``one seed: no interval`` on a run's row);
- ``mean_return``: the final actor's mean return on the evaluation set;
- ``pct_reference``: its % of the run's reference's return on the same episode;
- ``pct_bot`` and every ``gain_vs_*``, each with :data:`ESTIMATE_SUFFIXES` (``_lo``, ``_hi``:
  the whole-seed bootstrap CI; ``_t_lo``, ``_t_hi``: the t-interval; ``_seed_sd``;
  ``_detectable``): the % of the default bot's return (the yardstick) on the same episode,
  and the paired per-episode difference in points of the bot's return from the run's own
  pretrained actor (``gain_vs_pretrained``), from the ``dagger`` run of the same seed,
  reference, control, track and evaluation set (at the same epoch where there is one;
  ``gain_vs_dagger``), and from the run's reference driving the same episode
  (``gain_vs_reference``; positive: above the actor whose labels it learnt from).

A comparison without its baseline (no pretrained actor kept, no DAgger run, or not for every
seed of a summary row) is left empty, and so is a baseline's comparison with itself (a
``pretrained`` row's ``gain_vs_pretrained``, a ``dagger`` row's ``gain_vs_dagger``). Two runs
whose starts differ are never paired: where one is a known re-made start the comparison is
left empty and the row marked; otherwise the table is refused, naming both hashes
(:func:`starts_pair`, :func:`start_status`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from regq_agent.cli import Parser, UsageError, run_command
from regq_agent.stats import (
    BOOTSTRAP_REPS,
    MIN_SEEDS_FOR_IQM,
    paired_gain,
    pct_of,
    seed_estimate,
    seed_point,
)
from regq_envs.atomic import write_csv

#: The SB3 floor's method name in the matrix and the tables; its files from before the trainer
#: had its own method ``sac`` say ``sac`` (stage ``sac``), and :func:`read_evaluations` reads
#: them as this.
SB3_SAC = "sb3_sac"

__all__ = ["COLUMNS", "DRIVER_RTOL", "REMADE_STARTS_FILE", "SB3_SAC", "benchmark_rows",
           "committed_starts", "differing_episodes", "drive_key", "evaluation_order",
           "load_remade_starts", "read_evaluations", "start_of", "start_status", "starts_pair",
           "summary_rows", "warn_driver_disagreements", "write_table"]

#: the statistics each estimate column carries (:func:`regq_agent.stats.seed_estimate`)
ESTIMATE_SUFFIXES = ("", "_lo", "_hi", "_t_lo", "_t_hi", "_seed_sd", "_detectable")
#: the estimates over seeds of a row: % of the bot and the three paired gains
ESTIMATES = ("pct_bot", "gain_vs_pretrained", "gain_vs_dagger", "gain_vs_reference")
COLUMNS = ("reference", "control", "method", "seed", "seeds", "epoch", "samples", "track",
           "start_sha256", "start_matches", "interval", "mean_return", "pct_reference",
           *(f"{name}{suffix}" for name in ESTIMATES for suffix in ESTIMATE_SUFFIXES))
#: the file under a results folder naming the re-made starts that its committed trials were
#: paired with (:func:`load_remade_starts`)
REMADE_STARTS_FILE = "remade_starts.json"
EVALUATION_FILE = "evaluation.json"  # as regq_agent.racing.evaluate writes it
#: the files a folder is searched for: ``evaluation.json`` and per-track ``evaluation_<track>.json``
EVALUATION_GLOB = "evaluation*.json"
#: relative difference under which two driver returns of one episode are the same drive
#: (:func:`warn_driver_disagreements`)
DRIVER_RTOL = 1e-6
_REQUIRED = ("run", "reference", "control", "method", "seed", "epoch", "samples", "track",
             "steps", "set", "returns")


def evaluation_order(ev: dict[str, Any]) -> tuple[Any, ...]:
    """The tables' order of evaluations: reference, control, method, track, seed, epoch."""
    return ev["reference"], ev["control"], ev["method"], ev["track"], ev["seed"], ev["epoch"]


def read_evaluations(paths: Sequence[Path]) -> list[dict[str, Any]]:
    """Every ``evaluation.json`` of ``paths`` (files, run folders, or folders searched
    recursively), sorted by (reference, control, method, track, seed, epoch).

    Raises:
        FileNotFoundError: a path does not exist or holds no ``evaluation.json``.
        UsageError: a file lacks a field the tables need.
    """
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_file():
            files.append(p)
        elif p.is_dir():
            found = sorted(p.rglob(EVALUATION_GLOB))
            if not found:
                raise FileNotFoundError(f"{p}: no {EVALUATION_FILE} in it (run `python -m "
                                        "regq_agent.run evaluate --run` on its runs)")
            files += found
        else:
            raise FileNotFoundError(f"{p}: no such file or folder")
    evals = []
    for f in dict.fromkeys(files):
        ev = json.loads(f.read_text())
        missing = [k for k in _REQUIRED if k not in ev]
        if missing:
            raise UsageError(f"{f}: not an evaluation file (no {', '.join(missing)})")
        if ev["method"] == "sac" and ev.get("stage") == "sac":  # the SB3 floor, named "sac"
            ev["method"] = SB3_SAC  # before the trainer had its own method sac
        evals.append(ev)
    return sorted(evals, key=evaluation_order)


def _set_key(ev: dict[str, Any]) -> str:
    """What makes two evaluations' episodes the same episodes."""
    return repr((ev["track"], ev["steps"], ev["set"]["seeds"], ev["set"]["start_progress"]))


def _group_key(ev: dict[str, Any]) -> str:
    """Runs of one config on one set, apart from the seed."""
    return repr((ev["reference"], ev["control"], ev["method"], ev["epoch"], _set_key(ev)))


def _dagger_partner(ev: dict[str, Any], evals: Sequence[dict[str, Any]]
                    ) -> dict[str, Any] | None:
    """The ``dagger`` evaluation paired with ``ev``: same seed, reference, control and
    episodes; the same epoch if there is one, else the latest."""
    same = [d for d in evals if d["method"] == "dagger" and d["seed"] == ev["seed"]
            and d["reference"] == ev["reference"] and d["control"] == ev["control"]
            and _set_key(d) == _set_key(ev)]
    if not same:
        return None
    return next((d for d in same if d["epoch"] == ev["epoch"]),
                max(same, key=lambda d: d["epoch"]))


def start_of(ev: dict[str, Any]) -> str | None:
    """The sha256 (:func:`~regq_agent.racing.actors.actor_fingerprint`) of the pretrained
    actor ``ev``'s trial started from: a ``pretrained`` row's own actor, a trial's
    ``pretrained_sha256``; ``None`` for the SAC floor (no start) or a file that records none."""
    if ev["method"] in ("sac", SB3_SAC):  # from scratch
        return None
    if ev["method"] == "pretrained":
        return ev.get("actor_sha256") or ev.get("pretrained_sha256")
    return ev.get("pretrained_sha256")


def load_remade_starts(path: Path) -> dict[str, str]:
    """``{sha256: what it is}`` of the re-made starts in :data:`REMADE_STARTS_FILE` ``path``
    (``{"remade_starts": {sha256: note}}``); ``{}`` where there is no such file.

    Raises:
        UsageError: the file is not of that layout.
    """
    if not path.exists():
        return {}
    data = json.loads(path.read_text()).get("remade_starts")
    if not isinstance(data, dict) or not all(isinstance(k, str) and len(k) == 64
                                             for k in data):
        raise UsageError(f"{path}: expected {{\"remade_starts\": {{sha256: note}}}} with "
                         "64-hex-digit keys")
    return {k: str(v) for k, v in data.items()}


def committed_starts(evals: Sequence[dict[str, Any]]) -> dict[tuple[str, str, int], str]:
    """(reference, control, seed) -> the sha256 of the seed's committed start: the
    ``actor_sha256`` of its ``pretrained`` evaluations.

    Raises:
        UsageError: one seed's ``pretrained`` evaluations hold two actors (naming both).
    """
    out: dict[tuple[str, str, int], str] = {}
    for e in evals:
        sha = start_of(e) if e["method"] == "pretrained" else None
        if sha is None:
            continue
        key = (e["reference"], e["control"], e["seed"])
        if out.setdefault(key, sha) != sha:
            raise UsageError(f"{e['run']}: seed {e['seed']}'s pretrained evaluations hold two "
                             f"starts, {out[key]} and {sha}: one start per seed")
    return out


def start_status(ev: dict[str, Any], committed: dict[tuple[str, str, int], str],
                 remade: dict[str, str]) -> str:
    """``"yes"`` where ``ev``'s start is its seed's committed start, ``"no"`` where it is one
    of the known ``remade`` starts, ``""`` where either hash is unknown (or there is no start).

    Raises:
        UsageError: the start differs from the committed one and is not a known re-made start;
            the message names both hashes.
    """
    start = start_of(ev)
    seed_start = committed.get((ev["reference"], ev["control"], ev["seed"]))
    if start is None or seed_start is None:
        return ""
    if start == seed_start:
        return "yes"
    if start in remade:
        return "no"
    raise UsageError(f"{ev['run']} ({ev['track']}): its start {start} is not seed "
                     f"{ev['seed']}'s committed start {seed_start}; every method of a seed "
                     "starts from the one committed pretrained actor")


def starts_pair(ev: dict[str, Any], partner: dict[str, Any], remade: dict[str, str]) -> bool:
    """Whether ``ev`` and ``partner`` may be paired: True where their starts match (or one
    records none), False where they differ and one is a known ``remade`` start (the pair is
    left empty, not silently made).

    Raises:
        UsageError: the starts differ and neither is a known re-made start (both named).
    """
    a, b = start_of(ev), start_of(partner)
    if a is None or b is None or a == b:
        return True
    if a in remade or b in remade:
        return False
    raise UsageError(f"{ev['run']} and {partner['run']} ({ev['track']}) started from "
                     f"different pretrained actors, {a} and {b}: they are not paired")


def _array(evals: Sequence[dict[str, Any]], actor: str) -> NDArray[np.float64] | None:
    """``(runs, K)`` returns of ``actor`` in each evaluation, ``None`` if one lacks them."""
    rows = [e["returns"].get(actor) for e in evals]
    return None if any(r is None for r in rows) else np.array(rows, dtype=np.float64)


def _r(x: float | None) -> float | None:
    return None if x is None else round(x, 3)


def _estimate_columns(name: str, scores: NDArray[np.float64] | None, seed: int,
                      reps: int) -> dict[str, float | None]:
    """``name``'s :data:`ESTIMATE_SUFFIXES` columns from per-episode ``scores`` ``(S, K)``
    (:func:`~regq_agent.stats.seed_estimate`); all empty without scores. One seed gives its
    mean over the episodes and no interval."""
    if scores is None:
        return {f"{name}{suffix}": None for suffix in ESTIMATE_SUFFIXES}
    est = seed_estimate(scores, seed=seed, reps=reps, name=name)
    return dict(zip((f"{name}{suffix}" for suffix in ESTIMATE_SUFFIXES),
                    map(_r, (est.point, est.lo, est.hi, est.t_lo, est.t_hi, est.seed_sd,
                             est.detectable)), strict=True))


def _interval_label(seeds: int) -> str:
    if seeds == 1:
        return "one seed: no interval"
    if seeds < MIN_SEEDS_FOR_IQM:
        return f"{seeds} seeds: mean; whole-seed bootstrap, t beside"
    return f"{seeds} seeds: IQM; whole-seed bootstrap"


def _start_columns(group: Sequence[dict[str, Any]], statuses: Sequence[str]
                   ) -> dict[str, str]:
    starts = [start_of(e) for e in group]
    sha = " ".join("" if s is None else s[:12] for s in starts).strip()
    if "no" in statuses:
        seeds = " ".join(str(e["seed"]) for e, st in zip(group, statuses, strict=True)
                         if st == "no")
        matches = f"no: seed {seeds}"
    else:
        matches = "yes" if statuses and all(st == "yes" for st in statuses) else ""
    return {"start_sha256": sha, "start_matches": matches}


def _row(group: Sequence[dict[str, Any]], evals: Sequence[dict[str, Any]], seed: int,
         reps: int, committed: dict[tuple[str, str, int], str],
         remade: dict[str, str]) -> dict[str, Any]:
    """The table row of ``group`` (one run, or the seeds of one config)."""
    first = group[0]
    actor, bot, ref = (_array(group, k) for k in ("actor", "bot", "reference"))
    if actor is None or bot is None or ref is None:
        raise UsageError(f"{first['run']}: the evaluation lacks the actor's, the bot's or "
                         "the reference's returns")
    statuses = [start_status(e, committed, remade) for e in group]
    # the pretrained actor and DAgger are the baselines: neither states a gain over itself;
    # a gain over the run's own pretrained actor (its own file) needs no start check
    # from scratch (sac): its "pretrained" actor is its initial one, no start to gain over
    pre = (None if first["method"] in ("pretrained", "sac", SB3_SAC)
           else _array(group, "pretrained"))
    partners = [None if first["method"] == "dagger" else _dagger_partner(e, evals)
                for e in group]
    paired = all(p is not None and starts_pair(e, p, remade)
                 for e, p in zip(group, partners, strict=True))
    dagger = (np.array([p["returns"]["actor"] for p in partners if p is not None])
              if paired else None)
    return {
        "reference": first["reference"], "control": first["control"],
        "method": first["method"],
        "seed": " ".join(str(e["seed"]) for e in group) if len(group) > 1 else first["seed"],
        "seeds": len(group), "epoch": first["epoch"], "samples": first["samples"],
        "track": first["track"], **_start_columns(group, statuses),
        "interval": _interval_label(len(group)),
        "mean_return": round(float(actor.mean()), 2),
        "pct_reference": _r(seed_point(pct_of(actor, ref))),
        **_estimate_columns("pct_bot", pct_of(actor, bot), seed, reps),
        **_estimate_columns("gain_vs_pretrained",
                            None if pre is None else paired_gain(actor, pre, bot), seed, reps),
        **_estimate_columns("gain_vs_dagger",
                            None if dagger is None else paired_gain(actor, dagger, bot), seed,
                            reps),
        **_estimate_columns("gain_vs_reference", paired_gain(actor, ref, bot), seed, reps),
    }


def drive_key(ev: dict[str, Any]) -> str:
    """What makes the drivers (reference, bot) of two evaluations drive the same episodes:
    control, env, track, steps and set; the run's method and seed aside."""
    return repr((ev["control"], ev.get("env_id"), ev["track"], ev["steps"], ev["set"]["seeds"],
                 ev["set"]["start_progress"]))


def differing_episodes(a: Sequence[float], b: Sequence[float]) -> list[int]:
    """The episodes whose returns in ``a`` and ``b`` (one driver's, the same episodes) differ
    by more than a relative :data:`DRIVER_RTOL`: not the same drive."""
    return [i for i, (x, y) in enumerate(zip(a, b, strict=True))
            if not math.isclose(x, y, rel_tol=DRIVER_RTOL, abs_tol=DRIVER_RTOL)]


def warn_driver_disagreements(evals: Sequence[dict[str, Any]]) -> list[str]:
    """Print and return one line per evaluation whose reference or bot rows differ from
    those of the first evaluation of the same driver, env, track, steps and set. Runs of one
    config share those drives, so a difference means an env that did not drive alike
    (``python -m studies.recheck`` drives them again). Returns that agree to a
    relative :data:`DRIVER_RTOL` count as the same drive: another CPU's float rounding moves
    a 3,000-step return in its last digits, not by a wall hit. Compares returns only; drives
    nothing."""
    seen: dict[str, tuple[str, list[float]]] = {}
    lines = []
    for e in evals:
        for driver in ("reference", "bot"):
            rows = e["returns"].get(driver)
            if rows is None:
                continue
            name = e["reference"] if driver == "reference" else "bot"
            first = seen.setdefault(repr((name, drive_key(e))), (e["run"], rows))
            episodes = differing_episodes(first[1], rows)
            if episodes:
                lines.append(f"{e['run']} ({e['track']}): the {name} rows differ from "
                             f"{first[0]}'s on episodes {episodes}; run python -m "
                             "studies.recheck on the results")
    for line in lines:
        print(line)
    return lines


def benchmark_rows(evals: Sequence[dict[str, Any]], reps: int = BOOTSTRAP_REPS,
                   bootstrap_seed: int = 0, remade: dict[str, str] | None = None
                   ) -> list[dict[str, Any]]:
    """One row per evaluation (a run): its means over its episodes, no interval (one seed).
    ``remade``: the known re-made starts (:func:`load_remade_starts`), marked and left
    unpaired; any other start that differs from its seed's or its partner's is refused."""
    committed = committed_starts(evals)
    return [_row([e], evals, bootstrap_seed, reps, committed, remade or {}) for e in evals]


def summary_rows(evals: Sequence[dict[str, Any]], reps: int = BOOTSTRAP_REPS,
                 bootstrap_seed: int = 0, remade: dict[str, str] | None = None
                 ) -> list[dict[str, Any]]:
    """One row per group of evaluations that differ only in the seed, its estimates over the
    seeds (each seed its mean over the episodes; :func:`~regq_agent.stats.seed_estimate`).
    A seed evaluated twice is refused; ``remade`` as in :func:`benchmark_rows`."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for e in evals:
        groups.setdefault(_group_key(e), []).append(e)
    for group in groups.values():
        seeds = [e["seed"] for e in group]
        if len(set(seeds)) != len(seeds):
            raise UsageError(f"seeds {seeds} of {group[0]['method']} appear more than once "
                             f"({', '.join(e['run'] for e in group)})")
    committed = committed_starts(evals)
    return [_row(g, evals, bootstrap_seed, reps, committed, remade or {})
            for g in groups.values()]


def write_table(path: Path, rows: Sequence[dict[str, Any]]) -> Path:
    """The rows as CSV (atomically), :data:`COLUMNS` in order; empty comparisons blank."""
    return write_csv(path, COLUMNS, rows, lineterminator="\n")


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m regq_agent.experiments.benchmark FOLDER ... --table T.csv``."""
    parser = Parser(prog="python -m regq_agent.experiments.benchmark",
                    description=__doc__.splitlines()[0])
    parser.add_argument("paths", type=Path, nargs="+",
                        help="evaluation.json files or folders holding them")
    parser.add_argument("--table", type=Path, required=True,
                        help="the per-run table; the summary over seeds goes beside it "
                             "(<table>_summary.csv)")
    parser.add_argument("--reps", type=int, default=BOOTSTRAP_REPS,
                        help="bootstrap replications")
    parser.add_argument("--bootstrap-seed", type=int, default=0, help="the bootstrap's seed")
    parser.add_argument("--remade-starts", type=Path, default=None,
                        help=f"a {REMADE_STARTS_FILE} naming re-made starts whose trials are "
                             "kept, marked and left unpaired (default: none; any start that "
                             "differs is refused)")
    args = parser.parse_args(argv)
    if args.reps < 1:
        raise UsageError(f"--reps must be >= 1, got {args.reps}")
    evals = read_evaluations(args.paths)
    remade = load_remade_starts(args.remade_starts) if args.remade_starts else {}
    write_table(args.table, benchmark_rows(evals, args.reps, args.bootstrap_seed, remade))
    summary = args.table.with_name(f"{args.table.stem}_summary.csv")
    write_table(summary, summary_rows(evals, args.reps, args.bootstrap_seed, remade))
    print(f"{len(evals)} evaluations: {args.table}, {summary}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_command(main))
