"""How much reward do steering errors of a given size and kind cost? (racing, env only)

    python -m studies.sensitivity   # writes results/racing_steering_sensitivity.csv

The bot drives the agent's steering setting (whole lock, bot clipped to a quarter) with its
steering altered in one of two ways: scaled by a gain (systematic under- or over-steer), or
with Ornstein-Uhlenbeck noise of std ``sigma`` (action units) and correlation time
``corr_s`` added (0: white noise). Each row is one 3000-step episode; ``pct_of_bot`` is its
total reward over the unaltered bot's mean on the same seeds. It tells how close to the bot a
learned actor must steer, and that slowly varying errors cost far more than jitter.

Two trivial policies give the floor of the "% of the bot" scale (the pedals stay the bot's, and
the env puts a crashed car back on the track): gain 0 (never steer) and uniform random
steering, the latter also in the env's default setting (``gym.make("RegQRacing-v0")``: action
+-1 = a quarter of the lock), the one the SAC baseline learns in.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

from regq_agent.racing.greedy import make_env, steering_noise
from regq_agent.racing.presets import PRESETS
from regq_envs.atomic import write_csv
from regq_envs.rollout import run_episode

#: the repository's results folder, where the commands run from the repository root
RESULTS = Path("results")
SEEDS = (0, 1, 2)


class AlteredBot:
    """The bot's steering scaled by ``gain`` plus ``noise[t]``, or uniform random steering
    (``random``), clipped to [-1, 1]; a :mod:`regq_envs.rollout` policy."""

    def __init__(self, gain: float = 1.0, noise: np.ndarray | None = None,
                 random: bool = False) -> None:
        self.gain, self.noise, self.random = gain, noise, random

    def reset(self, seed: int) -> None:
        self.rng, self.t = np.random.default_rng(200 + seed), 0

    def __call__(self, obs: np.ndarray, info: dict) -> np.ndarray:
        steer = self.gain * info["reference_action"]
        if self.noise is not None:
            steer = steer + self.noise[self.t]
        if self.random:
            steer = self.rng.uniform(-1.0, 1.0, size=steer.shape)
        self.t += 1
        return np.clip(steer, -1.0, 1.0).astype(np.float32)


def episode(env: gym.Env, seed: int, gain: float = 1.0, noise: np.ndarray | None = None,
            random: bool = False) -> float:
    """Total reward of one 3000-step episode of the altered bot."""
    return run_episode(env, AlteredBot(gain, noise, random), seed, max_steps=3000).total_reward


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m studies.sensitivity",
                                description=(__doc__ or "").splitlines()[0])
    p.add_argument("--out", type=Path, default=RESULTS / "racing_steering_sensitivity.csv")
    out = p.parse_args(argv).out
    env = make_env(PRESETS["cpu"], steps=3000)
    bot = float(np.mean([episode(env, s) for s in SEEDS]))
    rows = []
    for gain in (0.0, 0.4, 0.6, 0.8, 1.2):
        rows += [{"kind": "gain", "gain": gain, "sigma": 0.0, "corr_s": 0.0, "seed": s,
                  "pct_of_bot": 100 * episode(env, s, gain=gain) / bot} for s in SEEDS]
    default_env = gym.make("RegQRacing-v0", max_episode_steps=3000)
    for kind, e in (("random", env), ("random_env_default", default_env)):
        rows += [{"kind": kind, "gain": 0.0, "sigma": 0.0, "corr_s": 0.0, "seed": s,
                  "pct_of_bot": 100 * episode(e, s, random=True) / bot} for s in SEEDS]
    for sigma in (0.03, 0.06):
        for corr_s in (0.0, 0.5, 2.0):
            for s in SEEDS:
                noise = steering_noise(np.random.default_rng(100 + s), 3000, 1, sigma, corr_s)
                rows.append({"kind": "noise", "gain": 1.0, "sigma": sigma, "corr_s": corr_s,
                             "seed": s, "pct_of_bot": 100 * episode(env, s, noise=noise) / bot})
    write_csv(out, list(rows[0]), [{**r, "pct_of_bot": round(r["pct_of_bot"], 2)} for r in rows])
    keys = sorted({(r["kind"], r["gain"], r["sigma"], r["corr_s"]) for r in rows})
    for key in keys:
        vals = [r["pct_of_bot"] for r in rows if (r["kind"], r["gain"], r["sigma"],
                                                  r["corr_s"]) == key]
        print(f"{key}: mean {np.mean(vals):.1f}% (min {min(vals):.1f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
