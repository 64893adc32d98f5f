"""Does a racing actor under-steer? Its test protocol driven with its steering scaled by a gain.

    python results/output_gain.py --run runs/sweep/seed1/pretrained --gains 1 1.5 2

Loads the run's actor (``pretrained.pt`` if present, else the checkpoint's acting actor) and
drives the run's epoch-0 test protocol (its ``n_testing_episodes`` lockstep episodes on the
same episode seeds) once per gain, with every steering output multiplied by the gain and
clipped to [-1, 1]. Gain 1 is the actor as it is (it reproduces the run's own epoch-0 row).
Prints each episode's return as % of the bot's mean (the run's own baseline) and appends the
rows to ``results/racing_output_gain.csv``. The bot's own sensitivity to a steering gain is in
``racing_steering_sensitivity.csv`` (``results/sensitivity.py``).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn

from regq_agent.racing.data import make_env, run_test_episodes
from regq_agent.racing.evaluate import load_policy
from regq_agent.racing.greedy import CHECKPOINT, PRETRAINED
from regq_agent.racing.results import read_metrics
from regq_envs.atomic import write_csv

HERE = Path(__file__).resolve().parent
COLUMNS = ("run", "gain", "episode", "seed", "total_reward", "pct_of_bot", "mean_pct",
           "mean_abs_action")


class ScaledActor(nn.Module):
    """``clip(gain * actor(feat, prev_feat), -1, 1)``: the same (B, d) actions, scaled."""

    def __init__(self, actor: nn.Module, gain: float) -> None:
        super().__init__()
        self.actor, self.gain = actor, gain
        self.abs_sum, self.count = 0.0, 0

    def forward(self, feat: Tensor, prev_feat: Tensor) -> Tensor:
        out = (self.gain * self.actor(feat, prev_feat)).clamp(-1.0, 1.0)
        self.abs_sum += float(out.abs().sum())
        self.count += out.numel()
        return out


def main() -> None:
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--run", type=Path, required=True, help="a racing run folder")
    p.add_argument("--gains", type=float, nargs="+", default=[1.0, 1.5, 2.0],
                   help="steering gains to drive with (1 = the actor as it is)")
    p.add_argument("--out", type=Path, default=HERE / "racing_output_gain.csv")
    a = p.parse_args()
    if any(g <= 0 for g in a.gains):
        p.error(f"gains must be > 0, got {a.gains}")
    source = PRETRAINED if (a.run / PRETRAINED).exists() else CHECKPOINT
    bot = float(np.mean([b.total_reward for b in read_metrics(a.run)[0]]))
    cfg, net, actor, _ = load_policy(a.run, source)
    torch.set_num_threads(cfg.torch_threads)
    rows = []
    for gain in a.gains:
        scaled = ScaledActor(actor, gain)
        envs = [make_env(cfg) for _ in range(cfg.n_testing_episodes)]
        with torch.no_grad():
            round_ = run_test_episodes(cfg.replace(explore_episodes=0), envs, net, scaled,
                                       None, epoch=0)
        pcts = [100 * r.total_reward / bot for r in round_.results]
        mean_abs = scaled.abs_sum / max(scaled.count, 1)
        print(f"gain {gain:g}: " + ", ".join(f"{x:.1f}" for x in pcts)
              + f"; mean {np.mean(pcts):.1f}% of the bot, mean |steering| {mean_abs:.4f}",
              flush=True)
        rows += [{"run": str(a.run), "gain": gain, "episode": r.episode, "seed": r.seed,
                  "total_reward": round(r.total_reward, 1), "pct_of_bot": round(x, 2),
                  "mean_pct": round(float(np.mean(pcts)), 2),
                  "mean_abs_action": round(mean_abs, 4)}
                 for r, x in zip(round_.results, pcts, strict=True)]
    old = list(csv.DictReader(a.out.open())) if a.out.exists() else []
    write_csv(a.out, COLUMNS, old + rows)
    print(f"appended {len(rows)} rows to {a.out}")


if __name__ == "__main__":
    main()
