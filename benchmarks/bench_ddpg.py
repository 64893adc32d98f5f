"""Throughput: regq's regularised DDPG vs Stable-Baselines3 DDPG at identical settings.

Both run HalfCheetah-v5 with actor and critic MLPs 64-64 (ReLU; the critic takes
``[obs, action]`` at its input in both), batch 64, gamma 0.99, tau 0.01, the same number of
gradient steps per env step (default: Baselines' cycle of 100 env steps then 50 updates; ``--every
1 --updates 1`` for one update per step), one torch thread, CPU. regq runs with the regulariser on
(alpha = 0.1: one more critic evaluation per update, labels from the shipped reference actor) and
its default adaptive parameter noise; SB3 uses Gaussian action noise (its DDPG has no parameter
noise). Evaluation is excluded from regq's figure (``train()`` reports training throughput) and
SB3 does none. Env steps/s are wall-clock over ``--steps`` steps in one run each.

    python benchmarks/bench_ddpg.py                      # 20000 steps each, Baselines cycle
    python benchmarks/bench_ddpg.py --every 1 --updates 1 --steps 10000

The figures are noisy when other processes share the cores; rerun on an idle machine to quote.
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time

import gymnasium as gym
import numpy as np
import torch
from common import Recorder  # benchmarks/common.py (the script's folder is on sys.path)


def bench_regq(steps: int, every: int, updates: int, seed: int) -> float:
    from regq_agent.mujoco.ddpg import parse_config, train

    with tempfile.TemporaryDirectory() as out:
        cfg = parse_config([
            "--env", "HalfCheetah-v5", "--alpha", "0.1", "--steps", str(steps),
            "--eval-every", str(steps), "--eval-episodes", "1", "--seed", str(seed),
            "--rollout-steps", str(every), "--train-steps", str(updates), "--batch-size", "64",
            "--hidden", "64", "64", "--threads", "1", "--out", out, "--no-progress"])
        result = train(cfg)
    return float(result["sps"])


def bench_sb3(steps: int, every: int, updates: int, seed: int) -> float:
    from stable_baselines3 import DDPG
    from stable_baselines3.common.noise import NormalActionNoise

    env = gym.make("HalfCheetah-v5")
    d = env.action_space.shape[0]
    model = DDPG(
        "MlpPolicy", env, learning_rate=1e-3, buffer_size=1_000_000, learning_starts=every,
        batch_size=64, tau=0.01, gamma=0.99, train_freq=every, gradient_steps=updates,
        action_noise=NormalActionNoise(np.zeros(d), 0.1 * np.ones(d)),
        policy_kwargs={"net_arch": [64, 64]}, device="cpu", seed=seed, verbose=0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    return steps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=20_000, help="env steps per library")
    p.add_argument("--every", type=int, default=100, help="env steps between training phases")
    p.add_argument("--updates", type=int, default=50, help="gradient steps per training phase")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    torch.set_num_threads(1)
    rec = Recorder("ddpg" if (a.every, a.updates) == (100, 50) else f"ddpg_every{a.every}")
    print(f"HalfCheetah-v5, {a.steps} env steps, {a.updates} updates every {a.every} steps, "
          f"batch 64, 64-64 MLPs, torch {torch.__version__}, {platform.processor() or 'cpu'}")
    regq = bench_regq(a.steps, a.every, a.updates, a.seed)
    print(f"regq DDPG (alpha=0.1): {regq:8.0f} env steps/s")
    sb3 = bench_sb3(a.steps, a.every, a.updates, a.seed)
    print(f"SB3 DDPG             : {sb3:8.0f} env steps/s")
    print(f"ratio regq / SB3     : {regq / sb3:8.2f}x")
    rec.figures.update({"regq DDPG env steps/s": regq, "SB3 DDPG env steps/s": sb3,
                        "ratio regq / SB3": regq / sb3, "steps": a.steps, "every": a.every,
                        "updates": a.updates})
    rec.save()


if __name__ == "__main__":
    main()
