"""Steps per second of RegQRacing-v0 against Gymnasium's CarRacing-v3, in one process.

    python benchmarks/bench_racing_env.py [--steps 20000] [--peer-steps 2000]

Both envs take uniformly random actions with 96x96 RGB observations, through ``gym.make`` (so
with the same wrappers), on one process. Steady state only: each measurement first steps
``--warmup`` untimed steps. The contenders alternate ``--repeats`` times; each figure is the
median over its trials (the minimum is printed beside it). Also the mean reset time of ours and
the bot's steps/s (reference action fed back). CarRacing-v3 needs the ``bench`` extra
(``gymnasium[box2d]``); without it only our figures are printed.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np
from common import Recorder  # benchmarks/common.py (the script's folder is on sys.path)

import regq_envs  # noqa: F401


def steps_per_second(env: gym.Env, steps: int, policy: str = "random", warmup: int = 200) -> float:
    obs, info = env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps + warmup)]
    start = time.perf_counter()
    for k, a in enumerate(actions):
        if k == warmup:
            start = time.perf_counter()
        if policy == "bot":
            a = info["reference_action"]
        obs, reward, terminated, truncated, info = env.step(a)
        if terminated or truncated:
            obs, info = env.reset()
    return steps / (time.perf_counter() - start)


def reset_ms(env: gym.Env, n: int = 200) -> float:
    start = time.perf_counter()
    for k in range(n):
        env.reset(seed=k)
    return (time.perf_counter() - start) / n * 1000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--peer-steps", type=int, default=2_000)
    parser.add_argument("--warmup", type=int, default=200, help="untimed steps first")
    parser.add_argument("--repeats", type=int, default=2, help="trials per contender")
    args = parser.parse_args()
    rec = Recorder("racing_env")
    try:
        peer = gym.make("CarRacing-v3")
    except Exception as exc:  # box2d missing: report ours alone
        print(f"CarRacing-v3 unavailable ({type(exc).__name__}: {exc}); "
              "install the bench extra: pip install -e '.[bench]'")
        peer = None
    contenders = {
        "RegQRacing-v0 steps/s (steer, random)": (gym.make("RegQRacing-v0"), "random", args.steps),
        "RegQRacing-v0 steps/s (steer_pedals, random)": (
            gym.make("RegQRacing-v0", control="steer_pedals"), "random", args.steps),
        "RegQRacing-v0 steps/s (bot drives)": (gym.make("RegQRacing-v0"), "bot", args.steps),
    }
    if peer is not None:
        contenders["CarRacing-v3 steps/s (random)"] = (peer, "random", args.peer_steps)
    sps: dict[str, list[float]] = {k: [] for k in contenders}
    for r in range(args.repeats):
        for name, (env, policy, steps) in contenders.items():
            sps[name].append(steps_per_second(env, steps, policy, args.warmup))
            print(f"  trial {r + 1}: {name:46s} {sps[name][-1]:9.0f}", flush=True)
    for name, values in sps.items():
        med = statistics.median(values)
        print(f"{name:46s} median {med:9.0f}  min {min(values):9.0f}")
        rec.add(name, med)
    ours = contenders["RegQRacing-v0 steps/s (steer, random)"][0]
    rec.add("RegQRacing-v0 reset, ms", reset_ms(ours))
    print(f"RegQRacing-v0 reset: {rec.figures['RegQRacing-v0 reset, ms']:.3f} ms")
    if peer is not None:
        ratio = (statistics.median(sps["RegQRacing-v0 steps/s (steer, random)"])
                 / statistics.median(sps["CarRacing-v3 steps/s (random)"]))
        rec.add("CarRacing-v3 reset, ms", reset_ms(peer, 5))
        rec.add("ratio RegQRacing-v0 / CarRacing-v3 (medians)", ratio)
        print(f"ratio RegQRacing-v0 / CarRacing-v3 (medians): {ratio:.1f}x")
        np.testing.assert_array_equal(ours.observation_space.shape, peer.observation_space.shape)
    rec.figures.update(steps=args.steps, peer_steps=args.peer_steps, repeats=args.repeats)
    rec.save()


if __name__ == "__main__":
    main()
