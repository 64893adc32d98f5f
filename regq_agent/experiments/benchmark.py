"""The racing benchmark's tables, built from run folders' ``evaluation.json`` without driving.

    python -m regq_agent.run evaluate --run runs/bench/seed0/peer_regq ...   # each run, once
    python -m regq_agent.experiments.benchmark runs/bench --table results/racing_benchmark.csv

Every ``evaluation.json`` (and per-track ``evaluation_<track>.json``) under the given folders
(:mod:`regq_agent.racing.evaluate`) gives one row per run, and every group of runs that differ
only in their seed gives a summary row over the seeds. Columns (:data:`COLUMNS`):

- ``reference, control, method, seed, epoch, samples, track``: what drove, where; a summary
  row's ``seed`` lists its seeds (``"0 1 2"``);
- ``mean_return``: the final actor's mean return on the evaluation set;
- ``pct_bot``, ``pct_reference``: the IQM of its per-episode % of the default bot's return
  (the yardstick) and of the run's reference's return on the same episode;
- ``gain_vs_pretrained`` (``_lo``, ``_hi``): the IQM of the paired per-episode difference from
  the run's pretrained actor, in points of the bot's return, with its 95% CI;
- ``gain_vs_dagger`` (``_lo``, ``_hi``): the same against the ``dagger`` run of the same
  seed, reference, control, track and evaluation set (at the same epoch where there is one);
- ``gain_vs_reference`` (``_lo``, ``_hi``): the same against the run's reference driving the
  same episode (positive: the actor ends above the actor whose labels it learnt from).

A run's row is over its K episodes (its CI resamples episodes); a summary row is over
``seeds x K`` with rliable's stratified bootstrap (runs resampled within each episode).
A comparison without its baseline (no pretrained actor kept, no DAgger run, or not for every
seed of a summary row) is left empty, and so is a baseline's comparison with itself (a
``pretrained`` row's ``gain_vs_pretrained``, a ``dagger`` row's ``gain_vs_dagger``).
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
    interval_estimate,
    iqm,
    over_episodes,
    paired_gain,
    pct_of,
)
from regq_envs.atomic import write_csv

__all__ = ["COLUMNS", "DRIVER_RTOL", "benchmark_rows", "differing_episodes", "drive_key",
           "evaluation_order", "read_evaluations", "summary_rows", "warn_driver_disagreements",
           "write_table"]

COLUMNS = ("reference", "control", "method", "seed", "epoch", "samples", "track",
           "mean_return", "pct_bot", "pct_reference",
           "gain_vs_pretrained", "gain_vs_pretrained_lo", "gain_vs_pretrained_hi",
           "gain_vs_dagger", "gain_vs_dagger_lo", "gain_vs_dagger_hi",
           "gain_vs_reference", "gain_vs_reference_lo", "gain_vs_reference_hi")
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


def _array(evals: Sequence[dict[str, Any]], actor: str) -> NDArray[np.float64] | None:
    """``(runs, K)`` returns of ``actor`` in each evaluation, ``None`` if one lacks them."""
    rows = [e["returns"].get(actor) for e in evals]
    return None if any(r is None for r in rows) else np.array(rows, dtype=np.float64)


def _gain_columns(name: str, gain: NDArray[np.float64] | None, seed: int,
                  reps: int) -> dict[str, float | None]:
    if gain is None:
        return {name: None, f"{name}_lo": None, f"{name}_hi": None}
    layout = over_episodes(gain, name) if gain.shape[0] == 1 else gain
    est = interval_estimate(layout, seed=seed, reps=reps, name=name)
    return {name: round(est.iqm, 3), f"{name}_lo": round(est.iqm_lo, 3),
            f"{name}_hi": round(est.iqm_hi, 3)}


def _row(group: Sequence[dict[str, Any]], evals: Sequence[dict[str, Any]], seed: int,
         reps: int) -> dict[str, Any]:
    """The table row of ``group`` (one run, or the seeds of one config)."""
    first = group[0]
    actor, bot, ref = (_array(group, k) for k in ("actor", "bot", "reference"))
    if actor is None or bot is None or ref is None:
        raise UsageError(f"{first['run']}: the evaluation lacks the actor's, the bot's or "
                         "the reference's returns")
    # the pretrained actor and DAgger are the baselines: neither states a gain over itself
    pre = None if first["method"] == "pretrained" else _array(group, "pretrained")
    partners = [None if first["method"] == "dagger" else _dagger_partner(e, evals)
                for e in group]
    dagger = (None if any(p is None for p in partners) else
              np.array([p["returns"]["actor"] for p in partners if p is not None]))
    return {
        "reference": first["reference"], "control": first["control"],
        "method": first["method"],
        "seed": " ".join(str(e["seed"]) for e in group) if len(group) > 1 else first["seed"],
        "epoch": first["epoch"], "samples": first["samples"], "track": first["track"],
        "mean_return": round(float(actor.mean()), 2),
        "pct_bot": round(iqm(pct_of(actor, bot)), 3),
        "pct_reference": round(iqm(pct_of(actor, ref)), 3),
        **_gain_columns("gain_vs_pretrained",
                        None if pre is None else paired_gain(actor, pre, bot), seed, reps),
        **_gain_columns("gain_vs_dagger",
                        None if dagger is None else paired_gain(actor, dagger, bot), seed,
                        reps),
        **_gain_columns("gain_vs_reference", paired_gain(actor, ref, bot), seed, reps),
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
                   bootstrap_seed: int = 0) -> list[dict[str, Any]]:
    """One row per evaluation (a run), its statistics over its episodes."""
    return [_row([e], evals, bootstrap_seed, reps) for e in evals]


def summary_rows(evals: Sequence[dict[str, Any]], reps: int = BOOTSTRAP_REPS,
                 bootstrap_seed: int = 0) -> list[dict[str, Any]]:
    """One row per group of evaluations that differ only in the seed, its statistics over
    seeds and episodes (stratified by episode). A seed evaluated twice is refused."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for e in evals:
        groups.setdefault(_group_key(e), []).append(e)
    for group in groups.values():
        seeds = [e["seed"] for e in group]
        if len(set(seeds)) != len(seeds):
            raise UsageError(f"seeds {seeds} of {group[0]['method']} appear more than once "
                             f"({', '.join(e['run'] for e in group)})")
    return [_row(g, evals, bootstrap_seed, reps) for g in groups.values()]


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
    args = parser.parse_args(argv)
    if args.reps < 1:
        raise UsageError(f"--reps must be >= 1, got {args.reps}")
    evals = read_evaluations(args.paths)
    write_table(args.table, benchmark_rows(evals, args.reps, args.bootstrap_seed))
    summary = args.table.with_name(f"{args.table.stem}_summary.csv")
    write_table(summary, summary_rows(evals, args.reps, args.bootstrap_seed))
    print(f"{len(evals)} evaluations: {args.table}, {summary}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_command(main))
