"""Steps per second of RegQRacing-v0 against Gymnasium's CarRacing-v3, in one process.

    python benchmarks/bench_racing_env.py [--steps 20000] [--peer-steps 2000]

Both envs take uniformly random actions with 96x96 RGB observations, through ``gym.make`` (so
with the same wrappers), on one process. Prints steps/s of each, their ratio, the mean reset
time of ours, and the bot's steps/s (reference action fed back). CarRacing-v3 needs the
``bench`` extra (``gymnasium[box2d]``); without it only our figures are printed.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
from common import Recorder  # benchmarks/common.py (the script's folder is on sys.path)

import regq_envs  # noqa: F401


def steps_per_second(env: gym.Env, steps: int, policy: str = "random") -> float:
    obs, info = env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps)]
    start = time.perf_counter()
    for a in actions:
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
    args = parser.parse_args()
    rec = Recorder("racing_env")

    ours = gym.make("RegQRacing-v0")
    ours_sps = steps_per_second(ours, args.steps)
    bot_sps = steps_per_second(ours, args.steps, policy="bot")
    ours_pedals = steps_per_second(gym.make("RegQRacing-v0", control="steer_pedals"), args.steps)
    print(f"RegQRacing-v0 (steer, random):        {ours_sps:9.0f} steps/s")
    print(f"RegQRacing-v0 (steer_pedals, random): {ours_pedals:9.0f} steps/s")
    print(f"RegQRacing-v0 (bot drives):           {bot_sps:9.0f} steps/s")
    ours_reset = reset_ms(ours)
    print(f"RegQRacing-v0 reset:                  {ours_reset:9.3f} ms")
    rec.figures.update({"RegQRacing-v0 steps/s (steer, random)": ours_sps,
                        "RegQRacing-v0 steps/s (steer_pedals, random)": ours_pedals,
                        "RegQRacing-v0 steps/s (bot drives)": bot_sps,
                        "RegQRacing-v0 reset, ms": ours_reset})
    try:
        peer = gym.make("CarRacing-v3")
    except Exception as exc:  # box2d missing: report ours alone
        print(f"CarRacing-v3 unavailable ({type(exc).__name__}: {exc}); "
              "install the bench extra: pip install -e '.[bench]'")
        rec.save()
        return
    peer_sps = steps_per_second(peer, args.peer_steps)
    print(f"CarRacing-v3 (random):                {peer_sps:9.0f} steps/s")
    print(f"CarRacing-v3 reset:                   {reset_ms(peer, 5):9.3f} ms")
    print(f"ratio RegQRacing-v0 / CarRacing-v3:   {ours_sps / peer_sps:9.1f}x")
    rec.figures.update({"CarRacing-v3 steps/s (random)": peer_sps,
                        "ratio RegQRacing-v0 / CarRacing-v3": ours_sps / peer_sps})
    rec.save()
    np.testing.assert_array_equal(ours.observation_space.shape, peer.observation_space.shape)


if __name__ == "__main__":
    main()
