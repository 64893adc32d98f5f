"""Cost of SB3 SAC (CnnPolicy) per environment sample on RegQRacing-v0, by batch size.

    python benchmarks/bench_sac_update.py            # one torch thread, 200 timed samples

SB3's default is one gradient step per sample; at batch 256 on 96x96x3 frames that decides
whether a pixel SAC baseline fits a CPU at all (``regq_agent/racing/sac.py`` defaults to our
agent's budget, one step of batch 64 per 10 samples, for this reason). Prints seconds per
sample (env step + one update) for each batch size and the ratio between them.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import torch
from common import Recorder  # benchmarks/common.py (the script's folder is on sys.path)

import regq_envs  # noqa: F401


def seconds_per_sample(batch_size: int, samples: int) -> float:
    from stable_baselines3 import SAC

    env = gym.make("RegQRacing-v0", max_episode_steps=3000)
    model = SAC("CnnPolicy", env, buffer_size=5000, learning_starts=100, batch_size=batch_size,
                optimize_memory_usage=True,
                replay_buffer_kwargs={"handle_timeout_termination": False}, device="cpu",
                verbose=0)
    model.learn(150)  # past learning_starts, warm
    t0 = time.perf_counter()
    model.learn(samples, reset_num_timesteps=False)
    return (time.perf_counter() - t0) / samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=200)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=[256, 64])
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rec = Recorder("sac_update")
    results = {b: seconds_per_sample(b, args.samples) for b in args.batch_sizes}
    for b, s in results.items():
        print(f"batch {b}: {s:.3f} s per sample ({75_000 * s / 3600:.1f} h for 75,000 samples)")
    first = args.batch_sizes[0]
    for b in args.batch_sizes[1:]:
        print(f"batch {first} / batch {b}: {results[first] / results[b]:.2f}x")
    rec.figures.update({f"SB3 SAC CnnPolicy s/sample (batch {b})": s for b, s in results.items()})
    rec.save()


if __name__ == "__main__":
    main()
