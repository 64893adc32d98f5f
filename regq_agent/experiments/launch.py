"""Does a racing actor leave the line from rest? The launch probe.

    python -m regq_agent.experiments.launch \
        --runs runs/matrix/novice-steer_pedals/seed*/pretrained --checkpoint pretrained.pt \
        --dataset --table results/racing_launch.csv

Every episode of the racing task starts at rest, and every recovery puts the car back at rest.
A car whose pedal stays below what the rolling resistance needs never moves; 3 s later it is
recovered as stuck (``info["recovery_cause"] == "stuck"``), at rest again, and an actor that
answers the same view with the same pedal is stuck for the rest of the episode: a 3000-step
episode of 50 stuck recoveries and a return of 0. A siamese actor sees its episode's first
frame twice (current and previous frame alike), so the pair it is given at rest is the one it
was given at the start of each pretraining episode, where a reference with a reaction delay
(``reference="novice"``) has not pressed the pedal yet.

For each run's actor (``--checkpoint``: the run's latest checkpoint by default, or e.g. its
``pretrained.pt``) on each start of the evaluation set (:func:`regq_envs.racing.evaluation_set`)
of the run's env, or with ``--seeds`` on those reset seeds from the start line (as Algorithm
1's test rounds drive: the same seeds in the same lockstep batch give the round's episodes bit
for bit), driven in one lockstep batch for ``--steps`` steps (default 120: two windows of the
stuck test), one row of :data:`COLUMNS`:

- ``steer_first``, ``pedal_first``: the actor's action on the first frame (``pedal_first``
  empty under ``control="steer"``, where the bot's speed controller works the pedals);
- ``reference_steer_first``, ``reference_pedal_first``: the run's reference's label there;
- ``speed_end_mps``: the car's speed after the last step (m/s); ``distance_m``: how far
  along the lap it got (m, from ``lap + progress``, which count from its start; a recovery's
  jump included);
- ``stuck``: stuck recoveries in those steps; ``no_stall``: none in them (over the default
  120 steps: the car left its start);
- ``stall_step``, ``stall_progress``: the step and the lap fraction (``progress``) of the first
  stuck recovery, and ``pedal_after_stall``: the actor's pedal two steps after it, when both
  frames of its pair show the car at rest where the recovery put it, and
  ``reference_pedal_after_stall`` the reference's label there (empty without a stall): an
  actor that brakes there is recovered to the same point again and again.

:func:`launch_pedal` also finds, on the run's env, the smallest constant pedal (on a grid of
0.01) with which a car at rest on the start line is not recovered as stuck within one stuck
window: the pedal below which an actor at rest stays there. ``--dataset`` adds, for a run folder
that keeps its supervised ``dataset.npz``, the pedal labels of the dataset's samples at rest.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from regq_agent.checkpoint import CHECKPOINT
from regq_agent.cli import Parser, UsageError, run_command
from regq_envs.atomic import write_csv

__all__ = ["COLUMNS", "dataset_at_rest", "launch_pedal", "measure"]

COLUMNS = ("run", "checkpoint", "run_seed", "epoch", "reference", "control", "episode_seed",
           "start_progress", "steps", "steer_first", "pedal_first", "reference_steer_first",
           "reference_pedal_first", "speed_end_mps", "distance_m", "stuck", "no_stall",
           "stall_step", "stall_progress", "pedal_after_stall", "reference_pedal_after_stall")

#: Speed below which a dataset sample counts as at rest, m/s (the stuck test's threshold).
REST_SPEED_MPS = 1.0


class _Tally:
    """Per-episode launch counts of one lockstep batch: ``run_lockstep``'s ``on_step``, which
    passes each step on to the driving actor's own hook first."""

    def __init__(self, n: int, driver: Any) -> None:
        self.driver = driver
        self.stuck = np.zeros(n, dtype=int)
        self.stall_step = np.full(n, -1)
        self.stall_progress = np.full(n, np.nan)
        self.pedal_after = np.full(n, np.nan)
        self.reference_after = np.full(n, np.nan)
        self.speed = np.zeros(n)
        self.where = np.zeros(n)

    def __call__(self, t: int, actions: NDArray[Any], obs: NDArray[Any],
                 rewards: NDArray[np.float32], infos: list[dict[str, Any]]) -> None:
        self.driver.on_step(t, actions, obs, rewards, infos)
        for k, info in enumerate(infos):
            if 0 <= self.stall_step[k] == t - 2 and actions.shape[1] > 1:
                self.pedal_after[k] = float(actions[k, 1])  # at rest where it was put
                self.reference_after[k] = float(self.driver.ref_actions[t, k, 1])
            if info["recovery_cause"] == "stuck" and self.stall_step[k] < 0:
                self.stall_step[k], self.stall_progress[k] = t, float(info["progress"])
            self.stuck[k] += info["recovery_cause"] == "stuck"
            self.speed[k] = float(info["speed_mps"])
            self.where[k] = info["lap"] + info["progress"]


def _rounded(x: float) -> float | None:
    return round(float(x), 4) if np.isfinite(x) else None


def launch_pedal(cfg: Any, grid: float = 0.01) -> float | None:
    """The smallest pedal ``k * grid`` (``k = 1, 2, ...``) that, held from rest on the start
    line with the steering straight, keeps the car from a stuck recovery over one stuck window
    of ``cfg``'s env; ``None`` under ``control="steer"`` (the agent has no pedal)."""
    from regq_agent.racing.data import make_env

    if str(getattr(cfg, "control", "steer")) != "steer_pedals":
        return None
    env = make_env(cfg, steps=10**6)
    window = int(env.unwrapped.stuck_steps)
    try:
        for k in range(1, round(1 / grid) + 1):
            pedal = k * grid
            env.reset(seed=0)
            action = np.array([0.0, pedal], dtype=np.float32)
            stuck = False
            for _ in range(window + 1):
                *_, info = env.step(action)
                stuck = stuck or info["recovery_cause"] == "stuck"
            if not stuck:
                return round(pedal, 6)
        return None
    finally:
        env.close()


def dataset_at_rest(run: Path) -> dict[str, Any] | None:
    """The supervised dataset's pedal labels at rest (speed reward below
    :data:`REST_SPEED_MPS`): ``samples`` of ``size``, their ``mean_pedal`` and the share below
    0.2 (``share_low``), and the labels of each episode's first two samples (``first_labels``,
    where the siamese pair at rest shows no motion); ``None`` without ``dataset.npz`` or pedals."""
    path = Path(run) / "dataset.npz"
    if not path.exists():
        return None
    with np.load(path) as d:
        labels, rewards, first = d["labels"], d["rewards"], d["is_first"]
    if labels.ndim != 2 or labels.shape[1] < 2:
        return None
    rest = rewards < REST_SPEED_MPS
    starts = np.flatnonzero(first)
    return {"size": len(labels), "samples": int(rest.sum()),
            "mean_pedal": round(float(labels[rest, 1].mean()), 4) if rest.any() else None,
            "share_low": round(float((labels[rest, 1] < 0.2).mean()), 4) if rest.any() else None,
            "first_labels": [[round(float(v), 4) for v in labels[i:i + 2, 1]] for i in starts]}


def measure(runs: Sequence[Path], checkpoint: str = CHECKPOINT, episodes: int = 10,
            seed: int | None = None, steps: int = 120, threads: int = 1,
            seeds: Sequence[int] | None = None) -> list[dict[str, Any]]:
    """The rows of :data:`COLUMNS` for each run's actor (see the module); ``seed``: the
    evaluation set's first reset seed (default: the benchmark's); ``seeds``: instead, these
    reset seeds from the start line."""
    import torch

    from regq_agent.racing.actors import load_actor
    from regq_agent.racing.data import LockstepActor, make_env
    from regq_envs.racing.evaluation import EVALUATION_SEED, EvalEpisode, evaluation_set
    from regq_envs.rollout import run_lockstep

    torch.set_num_threads(threads)
    eval_set = (evaluation_set(episodes, EVALUATION_SEED if seed is None else seed)
                if seeds is None else [EvalEpisode(s) for s in seeds])
    rows = []
    for run in runs:
        actor = load_actor(Path(run) / checkpoint)
        cfg = actor.cfg
        envs = [make_env(cfg, steps=steps) for _ in eval_set]
        try:
            d = envs[0].action_space.shape[0]
            driver = LockstepActor(actor.net, actor.actor, steps,
                                   np.zeros((steps, len(envs), d), dtype=np.float32),
                                   actor.chooser)
            tally = _Tally(len(envs), driver)
            run_lockstep(envs, driver, [e.seed for e in eval_set], steps, on_step=tally,
                         desc=f"{Path(run).name} from rest",
                         options=[e.options for e in eval_set])
            lap_m = envs[0].unwrapped.track.length_m
        finally:
            for env in envs:
                env.close()
        for k, ep in enumerate(eval_set):
            first, ref = driver.actions[0, k], driver.ref_actions[0, k]
            start = ep.options.get("start_progress", 0.0)
            stalled = tally.stall_step[k] >= 0
            rows.append({
                "run": str(run), "checkpoint": checkpoint, "run_seed": cfg.seed,
                "epoch": actor.epoch, "reference": str(getattr(cfg, "reference", "bot")),
                "control": str(getattr(cfg, "control", "steer")), "episode_seed": ep.seed,
                "start_progress": start, "steps": steps,
                "steer_first": round(float(first[0]), 4),
                "pedal_first": round(float(first[1]), 4) if d > 1 else None,
                "reference_steer_first": round(float(ref[0]), 4),
                "reference_pedal_first": round(float(ref[1]), 4) if d > 1 else None,
                "speed_end_mps": round(float(tally.speed[k]), 3),
                "distance_m": round(float(tally.where[k] * lap_m), 2),
                "stuck": int(tally.stuck[k]), "no_stall": bool(tally.stuck[k] == 0),
                "stall_step": int(tally.stall_step[k]) if stalled else None,
                "stall_progress": round(float(tally.stall_progress[k]), 4) if stalled else None,
                "pedal_after_stall": _rounded(tally.pedal_after[k]) if stalled else None,
                "reference_pedal_after_stall": _rounded(tally.reference_after[k]) if stalled
                else None})
    return rows


def _main(argv: Sequence[str] | None = None) -> int:
    parser = Parser(prog="python -m regq_agent.experiments.launch",
                    description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=Path, nargs="+", required=True,
                        help="racing run folders (e.g. a matrix seed's pretrained/)")
    parser.add_argument("--checkpoint", default=CHECKPOINT,
                        help="the checkpoint file in each run folder (e.g. pretrained.pt)")
    parser.add_argument("--episodes", type=int, default=10, help="starts of the evaluation set")
    parser.add_argument("--seed", type=int, default=None,
                        help="the set's first reset seed (default: the benchmark's)")
    parser.add_argument("--seeds", type=int, nargs="+", default=None,
                        help="instead of the set: these reset seeds from the start line (e.g. a "
                             "test round's, 200 201 202 203 204 for epoch 1)")
    parser.add_argument("--steps", type=int, default=120,
                        help="steps driven from each start (120: two stuck windows)")
    parser.add_argument("--threads", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--dataset", action="store_true",
                        help="also the pedal labels at rest of each run's dataset.npz")
    parser.add_argument("--table", type=Path, default=Path("results/racing_launch.csv"))
    args = parser.parse_args(argv)
    for run in args.runs:
        if not (run / args.checkpoint).exists():
            raise UsageError(f"--runs {run}: no {args.checkpoint} in it")
    for flag in ("episodes", "steps", "threads"):
        if getattr(args, flag) < 1:
            raise UsageError(f"--{flag} must be >= 1, got {getattr(args, flag)}")
    rows = measure(args.runs, args.checkpoint, args.episodes, args.seed, args.steps,
                   args.threads, args.seeds)
    write_csv(args.table, COLUMNS, rows)
    for run in args.runs:
        mine = [r for r in rows if r["run"] == str(run)]
        pedals = [r["pedal_first"] for r in mine if r["pedal_first"] is not None]
        line = (f"{run}: {sum(r['no_stall'] for r in mine)} of {len(mine)} episodes without "
                f"a stuck recovery in {args.steps} steps")
        if pedals:
            line += (f"; pedal on the first frame {min(pedals):+.3f} .. {max(pedals):+.3f} "
                     f"(reference {np.mean([r['reference_pedal_first'] for r in mine]):+.3f})")
        print(line)
        for r in mine:
            if r["stall_step"] is not None:
                after = r["pedal_after_stall"]
                print(f"  seed {r['episode_seed']}: {r['stuck']} stuck recoveries, the first at "
                      f"step {r['stall_step']}, {100 * r['stall_progress']:.1f}% of the lap"
                      + ("" if after is None else f"; pedal at rest there {after:+.3f} "
                         f"(reference {r['reference_pedal_after_stall']:+.3f})"))
        if args.dataset and (rest := dataset_at_rest(run)) is not None:
            print(f"  dataset: {rest['samples']} of {rest['size']} samples at rest, pedal labels "
                  f"mean {rest['mean_pedal']}, {100 * rest['share_low']:.0f}% below 0.2; each "
                  f"episode's first two labels {rest['first_labels']}")
    from regq_agent.racing.config_cli import from_json

    # the env's property, from the first run's config (its checkpoint is not loaded again)
    cfg = from_json((args.runs[0] / "config.json").read_text())
    if (pedal := launch_pedal(cfg)) is not None:
        print(f"the smallest pedal held from rest that escapes the stuck test: {pedal:.2f}")
    print(f"table: {args.table}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m regq_agent.experiments.launch``: one error line and exit 2 on bad flags."""
    return run_command(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
