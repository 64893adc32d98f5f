"""Wrong-way driving of a run's final actor, on ``RegQRacing-v0`` and ``-v1`` side by side.

    python -m studies.wrong_way --run runs/cpu-alpha100-seed0 \
        --tracks default technical flowing --seeds 0 1 --table results/racing_wrong_way.csv

The run's final actor (:func:`regq_agent.racing.actors.load_actor`) drives one episode per
reset seed from the start line on each track, under each env id (the run's env otherwise: its
control, reference and car), the episodes of one (id, track) in one lockstep batch; the run's
reference drives the same episodes. One row per (env id, track, seed), columns
:data:`COLUMNS`:

- ``return``, ``pct_reference``: the actor's return and its % of the reference's on the episode;
- ``backward_steps``: steps over which the car's progress along the track (``lap +
  progress``) fell, a recovery's own step left out; ``backward_share``: the % of the return
  earned on those steps;
- ``wrong_way_steps``: steps with ``info["wrong_way"]``; ``recoveries``,
  ``wrong_way_recoveries``: all recoveries and those whose cause was ``"wrong_way"``;
- ``laps``: laps completed.

On ``-v0`` wrong-way driving earns the speed reward; on ``-v1`` it earns nothing and is
recovered after 2 s, so the two ids' returns on one episode say what wrong-way driving was
worth to the actor.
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

__all__ = ["COLUMNS", "ENV_IDS", "measure"]

COLUMNS = ("env_id", "track", "seed", "steps", "return", "reference_return", "pct_reference",
           "backward_steps", "backward_share", "wrong_way_steps", "recoveries",
           "wrong_way_recoveries", "laps")
ENV_IDS = ("RegQRacing-v0", "RegQRacing-v1")


class _Tally:
    """Per-episode counts of one lockstep batch, fed by ``run_lockstep``'s ``on_step``."""

    def __init__(self, n: int) -> None:
        self.last = np.zeros(n)
        self.backward = np.zeros(n, dtype=int)
        self.backward_reward = np.zeros(n)
        self.wrong_way = np.zeros(n, dtype=int)
        self.wrong_way_recoveries = np.zeros(n, dtype=int)

    def __call__(self, t: int, actions: NDArray[Any], obs: NDArray[Any],
                 rewards: NDArray[np.float32], infos: list[dict[str, Any]]) -> None:
        for k, info in enumerate(infos):
            where = info["lap"] + info["progress"]
            if where < self.last[k] and not info["recovered"]:
                self.backward[k] += 1
                self.backward_reward[k] += float(rewards[k])
            self.last[k] = where
            self.wrong_way[k] += bool(info["wrong_way"])
            self.wrong_way_recoveries[k] += info["recovery_cause"] == "wrong_way"


def measure(run: Path, tracks: Sequence[str], seeds: Sequence[int], steps: int | None = None,
            env_ids: Sequence[str] = ENV_IDS, threads: int = 1) -> list[dict[str, Any]]:
    """The rows of :data:`COLUMNS` for ``run``'s final actor (see the module)."""
    import torch

    from regq_agent.racing.actors import load_actor, reference_actions
    from regq_agent.racing.data import LockstepActor, make_env
    from regq_envs.rollout import run_lockstep

    torch.set_num_threads(threads)
    final = load_actor(run / CHECKPOINT)
    steps = steps or final.cfg.l_testing_episodes
    rows = []
    for env_id in env_ids:
        cfg = final.cfg.replace(env_id=env_id)
        for track in tracks:
            envs = [make_env(cfg, steps=steps, track=track) for _ in seeds]
            d = envs[0].action_space.shape[0]
            driver = LockstepActor(final.net, final.actor, steps,
                                   np.zeros((steps, len(envs), d), dtype=np.float32),
                                   final.chooser)
            tally = _Tally(len(envs))
            actor = run_lockstep(envs, driver, seeds, steps, on_step=tally,
                                 desc=f"{env_id} {track}")
            reference = run_lockstep(envs, reference_actions, seeds, steps,
                                     desc=f"{env_id} {track}: reference")
            for env in envs:
                env.close()
            for k, seed in enumerate(seeds):
                ret, ref = float(actor[k].total_reward), float(reference[k].total_reward)
                rows.append({
                    "env_id": env_id, "track": track, "seed": seed, "steps": steps,
                    "return": round(ret, 1), "reference_return": round(ref, 1),
                    "pct_reference": round(100 * ret / ref, 2),
                    "backward_steps": int(tally.backward[k]),
                    "backward_share": round(100 * tally.backward_reward[k] / ret, 2)
                    if ret else 0.0,
                    "wrong_way_steps": int(tally.wrong_way[k]),
                    "recoveries": actor[k].recoveries,
                    "wrong_way_recoveries": int(tally.wrong_way_recoveries[k]),
                    "laps": actor[k].laps})
    return rows


def _main(argv: Sequence[str] | None = None) -> int:
    parser = Parser(prog="python -m studies.wrong_way",
                    description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, required=True, help="a racing run folder")
    parser.add_argument("--tracks", nargs="+", default=["default", "technical", "flowing"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1],
                        help="reset seeds, one episode each")
    parser.add_argument("--steps", type=int, default=None,
                        help="steps per episode (default: the run's episode length)")
    parser.add_argument("--env-ids", nargs="+", default=list(ENV_IDS), choices=ENV_IDS)
    parser.add_argument("--threads", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--table", type=Path, default=Path("results/racing_wrong_way.csv"))
    args = parser.parse_args(argv)
    if not (args.run / CHECKPOINT).exists():
        raise UsageError(f"--run {args.run}: no {CHECKPOINT} in it")
    if args.steps is not None and args.steps < 1:
        raise UsageError(f"--steps must be >= 1, got {args.steps}")
    if args.threads < 1:
        raise UsageError(f"--threads must be >= 1, got {args.threads}")
    rows = measure(args.run, args.tracks, args.seeds, args.steps, args.env_ids, args.threads)
    write_csv(args.table, COLUMNS, rows)
    for r in rows:
        print(f"{r['env_id']} {r['track']:10s} seed {r['seed']}: {r['pct_reference']:6.1f}% of "
              f"the reference, {r['backward_steps']} steps backwards "
              f"({r['backward_share']:.1f}% of the return), {r['wrong_way_recoveries']} "
              f"wrong-way recoveries")
    print(f"table: {args.table}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m studies.wrong_way``: one error line and exit 2 on bad flags."""
    return run_command(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
