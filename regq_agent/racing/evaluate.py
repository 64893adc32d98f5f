"""The racing benchmark's evaluation: a run's actors, paired on the fixed evaluation set.

    python -m regq_agent.run evaluate --run runs/cpu-alpha100-seed0
    python -m regq_agent.run evaluate --run runs/sweep/seed0/alpha100 runs/sweep/seed1/alpha100
    python -m regq_agent.run evaluate --run runs/x --track technical --video videos/x.mp4
    python -m regq_agent.run evaluate --run runs/x --noise-floor

Each run folder's actors drive the K episodes of
:func:`regq_envs.racing.evaluation.evaluation_set` (starts spread along the lap; default
K = 10, reset seeds 10000 + k), all K as one lockstep batch (:func:`regq_envs.rollout.run_lockstep`
with the trainer's :class:`~regq_agent.racing.data.LockstepActor`):

- the run's final actor: the one its checkpoint holds (the actor its last test round drove;
  method ``ibrl`` acts through its proposer rule);
- the run's pretrained actor, if one is kept: ``pretrained.pt`` in the run folder, else in the
  sweep's layout ``<out>/seed<S>/pretrained/`` beside it; without one that comparison is
  skipped and ``evaluation.json`` says so;
- the run's reference: the config's ``reference`` field where the config has one, else
  ``"bot"``;
- the default bot, the yardstick: every score is a % of its return on the same episode.

Per episode it compares the final actor with the pretrained actor and with the reference, in
points of the bot's return (:func:`regq_agent.stats.paired_gain`), and prints the mean, the IQM
and the IQM's 95% CI of each over the episodes for one run (an interval about that one
trained actor, not about the method); for several runs (seeds of one config) each seed's mean
over the episodes, then the mean over seeds with a 95% CI from a bootstrap of whole seeds and
a t-interval beside it (:func:`regq_agent.stats.seed_estimate`). Each run
folder gets ``evaluation.json`` (written atomically): every actor's per-episode returns, so
tables over seeds are built from it without driving again
(:mod:`regq_agent.experiments.benchmark`).

``--noise-floor`` measures what the evaluation cannot resolve: one actor (the pretrained one,
else the final one) driven twice on the set with the same thread count, which must agree
exactly, and with 1 and 2 torch threads, whose difference is the floor (``noise_floor.json``).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from regq_agent.checkpoint import CHECKPOINT
from regq_agent.cli import UsageError
from regq_agent.precision import cpu_id, cpu_model
from regq_agent.racing.actors import (
    EnvPool,
    RunActor,
    SiameseActorPolicy,
    actor_fingerprint,
    drive_actor,
    drive_reference,
    load_actor,
    load_policy,
    pretrained_checkpoint,
)
from regq_agent.racing.config import RacingConfig
from regq_agent.stats import (
    BOOTSTRAP_REPS,
    interval_estimate,
    over_episodes,
    paired_gain,
    pct_of,
    seed_estimate,
)
from regq_envs.atomic import write_json
from regq_envs.racing.evaluation import (
    EVALUATION_EPISODES,
    EVALUATION_SEED,
    EvalEpisode,
    evaluation_set,
)
from regq_envs.rollout import EpisodeRecord

# the actors and their drivers live in regq_agent.racing.actors; they are named here too
__all__ = [
    "EVALUATION_FILE",
    "NOISE_FLOOR_FILE",
    "EnvPool",
    "RunActor",
    "SiameseActorPolicy",
    "actor_fingerprint",
    "drive_actor",
    "drive_reference",
    "estimates",
    "evaluate",
    "evaluate_run",
    "load_actor",
    "load_policy",
    "noise_floor",
    "pretrained_checkpoint",
    "record_rows",
    "seed_estimates",
]

EVALUATION_FILE = "evaluation.json"
NOISE_FLOOR_FILE = "noise_floor.json"
#: ``evaluation.json``'s layout version.
EVALUATION_FORMAT = 1
#: The actors of ``evaluation.json``'s ``returns``, in its order.
ACTORS = ("actor", "pretrained", "reference", "bot")


def _cached_actor_records(path: Path, cfg: RacingConfig, eval_set: Sequence[EvalEpisode],
                          steps: int, track: str | None, threads: int,
                          fingerprint: str, role: str = "actor") -> list[EpisodeRecord] | None:
    """The ``role`` records (``actor`` or ``pretrained``) of the evaluation file ``path`` (a
    seed's shared pretrained actor, evaluated before its trials, or an earlier evaluation of
    the same run), or ``None`` unless that actor had ``fingerprint``
    (:func:`actor_fingerprint`) and drove the same episodes on the same env (id, reference,
    control, track), steps and torch threads: the same actor there gives the same returns bit
    for bit, so it need not drive again."""
    if not path.exists():
        return None
    ev = json.loads(path.read_text())
    if ev.get("format") != EVALUATION_FORMAT or ev["returns"].get(role) is None:
        return None
    want = {"env_id": getattr(cfg, "env_id", None),
            "reference": str(getattr(cfg, "reference", "bot")),
            "control": str(getattr(cfg, "control", "steer")), "track": str(track or cfg.track),
            "steps": steps, "torch_threads": threads, f"{role}_sha256": fingerprint}
    if any(ev.get(k) != v for k, v in want.items()) or ev["set"]["seeds"] != [
            e.seed for e in eval_set] or ev["set"]["start_progress"] != [
            e.options["start_progress"] for e in eval_set]:
        return None
    n = len(ev["set"]["seeds"])
    causes = (ev.get("recovery_causes") or {}).get(role) or [None] * n  # older files lack them
    return [EpisodeRecord(seed=s, total_reward=r, steps=steps, laps=laps, recoveries=rec,
                          recovery_causes=c)
            for s, r, laps, rec, c in zip(ev["set"]["seeds"], ev["returns"][role],
                                          ev["laps"][role], ev["recoveries"][role],
                                          causes, strict=True)]


def _reused(paths: Sequence[Path], role: str, notes: list[str], fingerprint: str,
            *args: Any) -> list[EpisodeRecord] | None:
    """The first of ``paths`` whose ``role`` records :func:`_cached_actor_records` takes (the
    same actor, set, env, steps and threads), with a line in ``notes``; else ``None``."""
    for path in paths:
        cached = _cached_actor_records(path, *args, fingerprint, role=role)
        if cached is not None:
            notes.append(f"{role}: the {role} records of {path} (same weights, sha256 "
                         f"{fingerprint[:12]}; same set, env, steps and threads)")
            return cached
    return None


def _returns(records: Sequence[EpisodeRecord]) -> list[float]:
    return [float(r.total_reward) for r in records]


#: The per-episode fields an evaluation keeps of each actor, in the file's order.
ROW_FIELDS = ("returns", "recoveries", "laps", "recovery_causes")


def record_rows(records: Sequence[EpisodeRecord]) -> dict[str, list[Any]]:
    """One actor's :data:`ROW_FIELDS` over its episodes, as ``evaluation.json`` stores them."""
    return {"returns": _returns(records), "recoveries": [r.recoveries for r in records],
            "laps": [r.laps for r in records],
            "recovery_causes": [r.recovery_causes for r in records]}


def _scores(returns: dict[str, NDArray[np.float64]]) -> dict[str, NDArray[np.float64]]:
    """Per-episode scores ``(runs, K)`` of per-actor returns: % of the bot, paired gains."""
    bot = returns["bot"]
    scores: dict[str, NDArray[np.float64]] = {
        f"{name}_pct_bot": pct_of(returns[name], bot)
        for name in ("actor", "pretrained", "reference") if name in returns}
    scores["actor_pct_reference"] = pct_of(returns["actor"], returns["reference"])
    if "pretrained" in returns:
        scores["gain_vs_pretrained"] = paired_gain(returns["actor"], returns["pretrained"], bot)
    scores["gain_vs_reference"] = paired_gain(returns["actor"], returns["reference"], bot)
    return scores


def estimates(returns: dict[str, NDArray[np.float64]], seed: int,
              reps: int) -> dict[str, dict[str, float | int]]:
    """One run's statistics of per-actor returns ``(1, K)`` (``pretrained`` may be absent): %
    of the bot and paired gains, each as :class:`~regq_agent.stats.Estimate` over the run's
    K episodes (an interval about this one trained actor, not over seeds)."""
    out = {}
    for name, s in _scores(returns).items():
        out[name] = interval_estimate(over_episodes(s, name), seed=seed, reps=reps,
                                      name=name).to_dict()
    return out


def seed_estimates(returns: dict[str, NDArray[np.float64]], seed: int,
                   reps: int) -> dict[str, dict[str, Any]]:
    """Several runs' (seeds') statistics of per-actor returns ``(seeds, K)``: each seed's mean
    over its episodes, then :func:`~regq_agent.stats.seed_estimate` over the seeds."""
    return {name: seed_estimate(s, seed=seed, reps=reps, name=name).to_dict()
            for name, s in _scores(returns).items()}


def _set_threads(n: int | None) -> int:
    before = torch.get_num_threads()
    if n is not None:
        torch.set_num_threads(n)
    return before


def _pretrained_records(run: Path, final: RunActor, final_sha: str, pre_path: Path | None,
                        final_records: list[EpisodeRecord], eval_set: Sequence[EvalEpisode],
                        steps: int, track: str | None, threads: int, out_name: str,
                        pool: EnvPool, notes: list[str], reuse: Sequence[Path] = ()
                        ) -> tuple[list[EpisodeRecord] | None, str | None]:
    """The pretrained actor's records on the set and its fingerprint (``None``, ``None``
    without one), driving it only where neither the final actor nor the seed's shared
    pretrained evaluation already holds them; each shortcut adds a line to ``notes``."""
    if pre_path is None:
        notes.append("no pretrained actor kept (no pretrained.pt in the run folder or "
                     "the sweep's seed<S>/pretrained): gain_vs_pretrained skipped")
        return None, None
    cfg = final.cfg
    # on the run's env (the pretrained checkpoint's config differs in the RL stage)
    pretrained = replace(load_actor(pre_path), cfg=cfg)
    sha = actor_fingerprint(pretrained)
    if sha == final_sha:  # the same weights and proposer rule: they drive alike
        notes.append("the final actor is the pretrained actor: driven once")
        return final_records, sha
    shared = pre_path.parent / out_name
    cached = None if pre_path.parent == run else _cached_actor_records(
        shared, cfg, eval_set, steps, track, threads, sha)
    if cached is not None:
        notes.append(f"pretrained: the actor records of {shared} (same weights, sha256 "
                     f"{sha[:12]}; same set, env, steps and threads)")
        return cached, sha
    cached = _reused(reuse, "pretrained", notes, sha, cfg, eval_set, steps, track, threads)
    if cached is not None:
        return cached, sha
    return drive_actor(pretrained, eval_set, steps, track, pool=pool), sha


def evaluation_record(cfg: RacingConfig, records: dict[str, list[EpisodeRecord] | None],
                      eval_set: Sequence[EvalEpisode], steps: int, track: str | None,
                      threads: int, reps: int, bootstrap_seed: int, notes: list[str],
                      **identity: Any) -> dict[str, Any]:
    """``evaluation.json``'s content from each actor's records on ``eval_set`` (see
    :func:`evaluate_run`); ``identity``: ``run``, ``method``, ``stage``, ``epoch``, ``samples``
    and the pretrained actor's and fingerprints' fields and ``wall_s``, which the env's fields
    join."""
    rows = {k: record_rows(v) for k, v in records.items() if v is not None}
    stats = estimates({k: np.array([v["returns"]]) for k, v in rows.items()}, bootstrap_seed,
                      reps)
    head = {"format": EVALUATION_FORMAT, "run": identity.pop("run"),
            "method": identity.pop("method"), "seed": cfg.seed, "alpha": cfg.alpha,
            "preset": cfg.preset, "reference": str(getattr(cfg, "reference", "bot")),
            "control": str(getattr(cfg, "control", "steer"))}
    return {
        **head, **{k: identity.pop(k) for k in ("stage", "epoch", "samples")},
        "env_id": getattr(cfg, "env_id", None), "track": str(track or cfg.track), "steps": steps,
        "torch_threads": threads, "machine": cpu_model(), "cpu_id": cpu_id(),
        "set": {"episodes": len(eval_set), "seed": eval_set[0].seed,
                "seeds": [e.seed for e in eval_set],
                "start_progress": [e.options["start_progress"] for e in eval_set]},
        **identity,
        **{field: {k: rows[k][field] if k in rows else None for k in ACTORS}
           for field in ROW_FIELDS},
        "bootstrap": {"reps": reps, "seed": bootstrap_seed, "over": "episodes"},
        "stats": stats, "notes": notes,
    }


def evaluate_run(run: Path, episodes: int = EVALUATION_EPISODES, seed: int = EVALUATION_SEED,
                 steps: int | None = None, track: str | None = None, video: Path | None = None,
                 threads: int | None = None, reps: int = BOOTSTRAP_REPS,
                 bootstrap_seed: int = 0, pool: EnvPool | None = None,
                 out_name: str = EVALUATION_FILE, method: str | None = None,
                 reuse: Sequence[Path] = ()) -> dict[str, Any]:
    """Drive ``run``'s actors on the evaluation set and write its ``evaluation.json``.

    Args:
        run: a run folder of ``python -m regq_agent.run racing``.
        episodes: K, the evaluation set's size.
        seed: the set's first reset seed.
        steps: steps per episode (default: the run's ``l_testing_episodes``).
        track: another track than the run's.
        video: an MP4 of the final actor's first episode.
        threads: torch intra-op threads (default: the run's ``torch_threads``).
        reps: bootstrap replications of the CIs over the episodes.
        bootstrap_seed: the bootstrap's seed.
        pool: the envs to drive on (default: built for this call).
        out_name: the file's name in the run folder (e.g. one per track).
        method: its rows' label (default: the run's ``method``; ``"pretrained"``: a seed's).
        reuse: earlier evaluation files of this run (its learning-curve points) whose final or
            pretrained actor's records are taken where that actor (by fingerprint), the set,
            env, steps and threads are the same, instead of driving it again (a note says so).

    Returns:
        ``evaluation.json``'s content: the run's identity (method, seed, reference, control,
        epoch, samples, track, steps), the set, per-episode ``returns`` of each actor (lists of
        K floats; ``pretrained`` ``None`` without a pretrained actor), ``recoveries`` and
        ``laps`` alike, ``recovery_causes`` (per episode a count by cause, e.g.
        ``{"stuck": 50}`` for a car that never moves off the line; ``None`` for an episode
        read back from an older file), ``actor_sha256`` and ``pretrained_sha256``
        (:func:`actor_fingerprint` of the final and the pretrained actor), the ``machine``
        (CPU model) and ``cpu_id`` (its family, model and stepping), ``wall_s`` (the seconds
        this call drove for; episodes that ``pool`` already holds, such as a shared bot's,
        are not driven again), and ``stats``: the % of the bot and paired gains as IQM, mean
        and CIs.
    """
    run = Path(run)
    final = load_actor(run / CHECKPOINT)
    cfg = final.cfg
    threads = threads or cfg.torch_threads
    before = _set_threads(threads)
    own = pool is None
    pool = pool or EnvPool()
    start = time.perf_counter()
    try:
        steps = steps or cfg.l_testing_episodes
        eval_set = evaluation_set(episodes, seed)
        notes: list[str] = []
        final_sha = actor_fingerprint(final)
        cached = None if video is not None else _reused(
            reuse, "actor", notes, final_sha, cfg, eval_set, steps, track, threads)
        records: dict[str, list[EpisodeRecord] | None] = {
            "actor": cached or drive_actor(final, eval_set, steps, track, video, pool)}
        pre_path = pretrained_checkpoint(run, cfg)
        records["pretrained"], pre_sha = _pretrained_records(
            run, final, final_sha, pre_path, records["actor"], eval_set, steps, track, threads,
            out_name, pool, notes, reuse)
        records["bot"] = pool.bot(cfg, eval_set, steps, track)
        records["reference"] = pool.reference(cfg, eval_set, steps, track)
        wall_s = round(time.perf_counter() - start, 1)
    finally:
        torch.set_num_threads(before)
        if own:
            pool.close()
    per_round = (cfg.n_testing_episodes + cfg.explore_episodes) * cfg.l_testing_episodes
    result = evaluation_record(
        cfg, records, eval_set, steps, track, threads, reps, bootstrap_seed, notes,
        run=str(run), method=method or cfg.method, stage=final.stage, epoch=final.epoch,
        samples=final.epoch * per_round,
        pretrained_from=None if pre_path is None else str(pre_path),
        actor_sha256=final_sha, pretrained_sha256=pre_sha, wall_s=wall_s)
    write_json(run / out_name, result)
    return result


def _same(evals: Sequence[dict[str, Any]], key: Callable[[dict[str, Any]], Any],
          what: str) -> None:
    values = {repr(key(e)) for e in evals}
    if len(values) > 1:
        raise UsageError(f"the runs differ in {what} ({', '.join(sorted(values))}); "
                         "aggregate runs of one config")


def aggregate(evals: Sequence[dict[str, Any]], reps: int = BOOTSTRAP_REPS,
              bootstrap_seed: int = 0) -> dict[str, Any]:
    """The statistics of several runs' ``evaluation.json`` contents (seeds of one config) over
    the seeds, each seed its mean over the episodes (:func:`seed_estimates`); one run's are
    over its episodes."""
    if not evals:
        raise ValueError("no evaluations to aggregate")
    _same(evals, lambda e: (e["track"], e["steps"], e["set"]["seeds"],
                            e["set"]["start_progress"]), "track, steps or evaluation set")
    _same(evals, lambda e: (e["method"], e["reference"], e["control"]),
          "method, reference or control")
    names = [k for k in ACTORS if all(e["returns"][k] is not None for e in evals)]
    returns = {k: np.array([e["returns"][k] for e in evals]) for k in names}
    one = len(evals) == 1
    return {"runs": [e["run"] for e in evals], "seeds": [e["seed"] for e in evals],
            "bootstrap": {"reps": reps, "seed": bootstrap_seed,
                          "over": "episodes" if one else "seeds"},
            "stats": (estimates if one else seed_estimates)(returns, bootstrap_seed, reps)}


#: The printed lines: statistic, label.
_LINES = (
    ("actor_pct_bot", "final actor, % of the bot"),
    ("pretrained_pct_bot", "pretrained actor, % of the bot"),
    ("reference_pct_bot", "reference, % of the bot"),
    ("actor_pct_reference", "final actor, % of the reference"),
    ("gain_vs_pretrained", "gain over the pretrained actor, points"),
    ("gain_vs_reference", "gain over the reference, points"),
)


def format_stats(stats: dict[str, dict[str, Any]], title: str) -> str:
    """The statistics as a small text table. One run's (over its episodes): mean, IQM and the
    IQM's 95% CI per line. Several seeds' (:func:`seed_estimates`): the point over seeds, the
    whole-seed bootstrap CI, the t-interval (below 10 seeds), the seeds' SD and the smallest
    difference detectable with 80% power."""
    if any("point" in s for s in stats.values()):
        lines = [title, f"{'':42s} {'over seeds':>10s}   95% CI (whole seeds)   t-interval"
                        "          seed SD   detectable"]
        for name, label in _LINES:
            if name in stats:
                s = stats[name]
                t = (f"[{s['t_lo']:.1f}, {s['t_hi']:.1f}]" if s.get("t_lo") is not None
                     else "-")
                lines.append(f"{label:42s} {s['point']:10.1f}   [{s['lo']:.1f}, {s['hi']:.1f}]"
                             f"{'':8s} {t:18s}  {s['seed_sd']:7.1f}   {s['detectable']:.1f}")
        return "\n".join(lines)
    lines = [title, f"{'':42s} {'mean':>7s} {'IQM':>7s}   95% CI of the IQM"]
    for name, label in _LINES:
        if name in stats:
            s = stats[name]
            lines.append(f"{label:42s} {s['mean']:7.1f} {s['iqm']:7.1f}   "
                         f"[{s['iqm_lo']:.1f}, {s['iqm_hi']:.1f}]")
    return "\n".join(lines)


def evaluate(runs: Sequence[Path], episodes: int = EVALUATION_EPISODES,
             seed: int = EVALUATION_SEED, steps: int | None = None, track: str | None = None,
             video: Path | None = None, threads: int | None = None,
             reps: int = BOOTSTRAP_REPS, bootstrap_seed: int = 0) -> dict[str, Any]:
    """:func:`evaluate_run` for each run folder (``video``: the first run's first episode),
    then their statistics, printed and returned (:func:`aggregate`)."""
    pool = EnvPool()
    try:
        evals = [evaluate_run(r, episodes, seed, steps, track, video if k == 0 else None,
                              threads, reps, bootstrap_seed, pool) for k, r in enumerate(runs)]
    finally:
        pool.close()
    e = evals[0]
    summary = (aggregate(evals, reps, bootstrap_seed) if len(evals) > 1 else
               {"runs": [e["run"]], "seeds": [e["seed"]], "bootstrap": e["bootstrap"],
                "stats": e["stats"]})  # one run: its own statistics, over its episodes
    over = ("over its episodes (one run: not an interval over seeds)" if len(evals) == 1 else
            f"over {len(evals)} seeds ({', '.join(str(x['seed']) for x in evals)}), each "
            "its mean over the episodes, whole seeds resampled")
    title = (f"{e['method']} (reference {e['reference']}), epoch {e['epoch']}, "
             f"{episodes} evaluation episodes of {e['steps']} steps on {e['track']}; "
             f"statistics {over}")
    print(format_stats(summary["stats"], title))
    for ev in evals:
        for note in ev["notes"]:
            print(f"{ev['run']}: {note}")
        print(f"{ev['run']}/{EVALUATION_FILE} written")
    return summary


def noise_floor(run: Path, episodes: int = EVALUATION_EPISODES, seed: int = EVALUATION_SEED,
                steps: int | None = None, track: str | None = None,
                threads: tuple[int, int] = (1, 2), reps: int = BOOTSTRAP_REPS,
                bootstrap_seed: int = 0) -> dict[str, Any]:
    """The evaluation's noise floor on ``run``: its pretrained actor (else its final one)
    driven twice on the set with ``threads[0]`` torch threads and once with ``threads[1]``;
    writes ``noise_floor.json`` and returns it.

    Returns:
        ``repeat_exact`` (the two same-thread drives agree to the bit),
        ``repeat_max_abs_points`` and ``threads_max_abs_points`` (the largest per-episode
        difference, points of the bot's return), ``threads_gain`` (the paired difference of
        ``threads[1]`` over ``threads[0]`` as IQM, mean and CIs over the episodes) and the
        returns.
    """
    run = Path(run)
    cfg = load_actor(run / CHECKPOINT).cfg
    pre_path = pretrained_checkpoint(run, cfg)
    actor = replace(load_actor(pre_path or run / CHECKPOINT), cfg=cfg)
    steps = steps or cfg.l_testing_episodes
    eval_set = evaluation_set(episodes, seed)
    drives: list[list[float]] = []
    before = torch.get_num_threads()
    pool = EnvPool()
    try:
        for n in (threads[0], threads[0], threads[1]):
            torch.set_num_threads(n)
            drives.append(_returns(drive_actor(actor, eval_set, steps, track, pool=pool)))
        bot = np.array([_returns(pool.bot(cfg, eval_set, steps, track))])
    finally:
        torch.set_num_threads(before)
        pool.close()
    a, b, c = (np.array([d]) for d in drives)
    repeat = paired_gain(b, a, bot)
    across = paired_gain(c, a, bot)
    result = {
        "run": str(run), "actor": "pretrained" if pre_path else "final",
        "checkpoint": str(actor.source), "track": str(track or cfg.track), "steps": steps,
        "set": {"episodes": episodes, "seed": seed}, "threads": list(threads),
        "repeat_exact": drives[0] == drives[1],
        "repeat_max_abs_points": float(np.abs(repeat).max()),
        "threads_max_abs_points": float(np.abs(across).max()),
        "threads_gain": interval_estimate(over_episodes(across), bootstrap_seed, reps,
                                          name="threads_gain").to_dict(),
        "returns": {f"threads{threads[0]}": drives[0], f"threads{threads[0]}_again": drives[1],
                    f"threads{threads[1]}": drives[2], "bot": bot[0].tolist()},
    }
    write_json(run / NOISE_FLOOR_FILE, result)
    g = result["threads_gain"]
    print(f"{run}: {result['actor']} actor, {episodes} episodes of {steps} steps\n"
          f"  same actor twice ({threads[0]} thread(s)): "
          f"{'exact' if result['repeat_exact'] else 'NOT exact'}, largest per-episode "
          f"difference {result['repeat_max_abs_points']:.3g} points of the bot\n"
          f"  {threads[1]} vs {threads[0]} threads: largest per-episode difference "
          f"{result['threads_max_abs_points']:.3g} points; mean {g['mean']:.3g}, IQM "
          f"{g['iqm']:.3g} [{g['iqm_lo']:.3g}, {g['iqm_hi']:.3g}]\n"
          f"  {run / NOISE_FLOOR_FILE} written")
    return result
