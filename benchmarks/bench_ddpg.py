"""Throughput: regq's regularised DDPG vs Stable-Baselines3 DDPG at identical settings.

Both run HalfCheetah-v5 with actor and critic MLPs 64-64 (ReLU; the critic takes
``[obs, action]`` at its input in both), batch 64, gamma 0.99, tau 0.01, the same number of
gradient steps per env step (default: Baselines' cycle of 100 env steps then 50 updates; ``--every
1 --updates 1`` for one update per step), one torch thread, CPU. regq runs with the regulariser on
(alpha = 0.1: one more critic evaluation per update, labels from the shipped reference actor) and
its default adaptive parameter noise; SB3 uses Gaussian action noise (its DDPG has no parameter
noise). regq flushes denormal floats to zero (its default); SB3 runs as it ships and, as a third
contender, with the same flush (``torch.set_flush_denormal(True)``), so the table shows what the
flush and what the update account for.

Steady state only: each trial is a fresh process that imports everything, builds its learner and
runs ``--warmup`` env steps (with their updates) before the timer starts; the timed window is
the next ``--steps`` env steps with their updates, no evaluation. The contenders alternate,
``--repeats`` times each; each figure is printed as min and median over its trials.

    python benchmarks/bench_ddpg.py                      # Baselines cycle
    python benchmarks/bench_ddpg.py --every 1 --updates 1 --steps 10000
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

from common import Recorder  # benchmarks/common.py (the script's folder is on sys.path)

CONTENDERS = ("regq", "sb3", "sb3_flush")


def trial_regq(steps: int, warmup: int, every: int, updates: int, seed: int) -> float:
    """regq's env steps/s over ``steps`` steps after ``warmup`` steps (same process)."""
    import tempfile

    from regq_agent.mujoco.ddpg import parse_config, train

    with tempfile.TemporaryDirectory() as out:
        def run(total: int, resume: bool) -> dict:
            cfg = parse_config([
                "--env", "HalfCheetah-v5", "--alpha", "0.1", "--steps", str(total),
                "--eval-every", str(total), "--eval-episodes", "1", "--seed", str(seed),
                "--rollout-steps", str(every), "--train-steps", str(updates),
                "--batch-size", "64", "--hidden", "64", "64", "--threads", "1", "--out", out,
                "--no-progress", *(["--resume"] if resume else [])])
            return train(cfg)

        run(warmup, resume=False)
        return float(run(warmup + steps, resume=True)["sps"])  # excludes evaluation


def trial_sb3(steps: int, warmup: int, every: int, updates: int, seed: int,
              flush: bool) -> float:
    """SB3's env steps/s over ``steps`` steps after ``warmup`` steps (same process)."""
    import time

    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3 import DDPG
    from stable_baselines3.common.noise import NormalActionNoise

    torch.set_num_threads(1)
    torch.set_flush_denormal(flush)
    env = gym.make("HalfCheetah-v5")
    d = env.action_space.shape[0]
    model = DDPG(
        "MlpPolicy", env, learning_rate=1e-3, buffer_size=1_000_000, learning_starts=every,
        batch_size=64, tau=0.01, gamma=0.99, train_freq=every, gradient_steps=updates,
        action_noise=NormalActionNoise(np.zeros(d), 0.1 * np.ones(d)),
        policy_kwargs={"net_arch": [64, 64]}, device="cpu", seed=seed, verbose=0)
    model.learn(total_timesteps=warmup)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - t0)


def _trial(name: str, a: argparse.Namespace) -> float:
    """Run one trial in a fresh interpreter; returns its env steps/s."""
    code = (f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
            f"import bench_ddpg as b; print(b._child({name!r}, {a.steps}, {a.warmup}, "
            f"{a.every}, {a.updates}, {a.seed}))")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True).stdout
    return float(json.loads(out.strip().splitlines()[-1]))


def _child(name: str, steps: int, warmup: int, every: int, updates: int, seed: int) -> str:
    if name == "regq":
        value = trial_regq(steps, warmup, every, updates, seed)
    else:
        value = trial_sb3(steps, warmup, every, updates, seed, flush=name == "sb3_flush")
    return json.dumps(value)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=20_000, help="timed env steps per trial")
    p.add_argument("--warmup", type=int, default=2_000, help="untimed env steps first")
    p.add_argument("--every", type=int, default=100, help="env steps between training phases")
    p.add_argument("--updates", type=int, default=50, help="gradient steps per training phase")
    p.add_argument("--repeats", type=int, default=2, help="trials per contender, alternated")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    if a.warmup < a.every:
        p.error("--warmup must be at least --every")
    rec = Recorder("ddpg" if (a.every, a.updates) == (100, 50) else f"ddpg_every{a.every}")
    import stable_baselines3

    rec.info.update(stable_baselines3=stable_baselines3.__version__, torch_threads=1)
    print(f"HalfCheetah-v5, {a.steps} timed env steps after {a.warmup}, {a.updates} updates "
          f"every {a.every} steps, batch 64, 64-64 MLPs, one torch thread")
    sps: dict[str, list[float]] = {c: [] for c in CONTENDERS}
    for r in range(a.repeats):
        for c in CONTENDERS:
            sps[c].append(_trial(c, a))
            print(f"  trial {r + 1}: {c:9s} {sps[c][-1]:8.0f} env steps/s", flush=True)
    med = {c: statistics.median(v) for c, v in sps.items()}
    for c, v in sps.items():
        print(f"{c:9s} min {min(v):8.0f}  median {med[c]:8.0f} env steps/s")
        rec.add(f"{c} env steps/s, median", med[c])
        rec.add(f"{c} env steps/s, min", min(v))
    for c in ("sb3", "sb3_flush"):
        print(f"ratio regq / {c} (medians): {med['regq'] / med[c]:.2f}x")
        rec.add(f"ratio regq / {c} (medians)", med["regq"] / med[c])
    rec.figures.update(steps=a.steps, warmup=a.warmup, every=a.every, updates=a.updates,
                       repeats=a.repeats)
    rec.save()


if __name__ == "__main__":
    main()
