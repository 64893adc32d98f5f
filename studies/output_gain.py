r"""Does a racing actor under-steer? Its test protocol driven with its steering scaled by a gain.

    python -m studies.output_gain --run runs/sweep/seed1/pretrained --gains 1 1.5 2
    python -m studies.output_gain --run runs/sweep/seed1/pretrained --gains 1 \
        --epochs 1 2 3 4

Loads the run's actor (``pretrained.pt`` if present, else the checkpoint's acting actor) and
drives the run's test protocol (its ``n_testing_episodes`` lockstep episodes on the episode
seeds of each of ``--epochs``, default epoch 0's) once per gain and epoch, with every steering
output multiplied by the gain and clipped to [-1, 1]. Gain 1 is the actor as it is: on epoch
0's seeds it reproduces the run's own epoch-0 row, and on later epochs' seeds it measures how
much the protocol's score of one fixed actor moves with the episode seeds alone.
Prints each episode's return as % of the bot's mean (the run's own baseline) and appends the
rows to ``results/racing_output_gain.csv``. The bot's own sensitivity to a steering gain is in
``racing_steering_sensitivity.csv`` (``python -m studies.sensitivity``).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn

from regq_agent.racing.actors import load_policy
from regq_agent.racing.config import RacingConfig
from regq_agent.racing.data import make_env, run_test_episodes
from regq_agent.racing.greedy import CHECKPOINT, PRETRAINED
from regq_agent.racing.results import read_metrics
from regq_envs.atomic import write_csv

#: the repository's results folder, where the commands run from the repository root
RESULTS = Path("results")
COLUMNS = ("run", "gain", "epoch", "episode", "seed", "total_reward", "pct_of_bot", "mean_pct",
           "mean_abs_action")


class ScaledActor(nn.Module):
    """``clip(gain * actor(feat, prev_feat), -1, 1)``: the same (B, d) actions, scaled."""

    def __init__(self, actor: nn.Module, gain: float) -> None:
        super().__init__()
        self.actor, self.gain = actor, gain

    def forward(self, feat: Tensor, prev_feat: Tensor) -> Tensor:
        return (self.gain * self.actor(feat, prev_feat)).clamp(-1.0, 1.0)


def _drive(cfg: RacingConfig, net: nn.Module, actor: nn.Module, gain: float, epoch: int,
           bot: float, run: str) -> list[dict[str, object]]:
    """One test round of ``actor`` scaled by ``gain`` on ``epoch``'s episode seeds; its rows."""
    scaled = ScaledActor(actor, gain)
    envs = [make_env(cfg) for _ in range(cfg.n_testing_episodes)]
    with torch.no_grad():
        round_ = run_test_episodes(cfg.replace(explore_episodes=0), envs, net, scaled, None,
                                   epoch=epoch)
    pcts = [100 * r.total_reward / bot for r in round_.results]
    mean_abs = round_.mean_abs_action  # of the scaled actions the episodes drove
    print(f"epoch {epoch} seeds, gain {gain:g}: " + ", ".join(f"{x:.1f}" for x in pcts)
          + f"; mean {np.mean(pcts):.1f}% of the bot, mean |steering| {mean_abs:.4f}",
          flush=True)
    return [{"run": run, "gain": gain, "epoch": epoch, "episode": r.episode, "seed": r.seed,
             "total_reward": round(r.total_reward, 1), "pct_of_bot": round(x, 2),
             "mean_pct": round(float(np.mean(pcts)), 2), "mean_abs_action": round(mean_abs, 4)}
            for r, x in zip(round_.results, pcts, strict=True)]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m studies.output_gain",
                                description=(__doc__ or "").splitlines()[0])
    p.add_argument("--run", type=Path, required=True, help="a racing run folder")
    p.add_argument("--gains", type=float, nargs="+", default=[1.0, 1.5, 2.0],
                   help="steering gains to drive with (1 = the actor as it is)")
    p.add_argument("--epochs", type=int, nargs="+", default=[0],
                   help="whose episode seeds to drive on (0: the pretrained actor's own round)")
    p.add_argument("--out", type=Path, default=RESULTS / "racing_output_gain.csv")
    a = p.parse_args(argv)
    if any(g <= 0 for g in a.gains):
        p.error(f"gains must be > 0, got {a.gains}")
    if any(e < 0 for e in a.epochs):
        p.error(f"epochs must be >= 0, got {a.epochs}")
    source = PRETRAINED if (a.run / PRETRAINED).exists() else CHECKPOINT
    bot = float(np.mean([b.total_reward for b in read_metrics(a.run)[0]]))
    cfg, net, actor, _ = load_policy(a.run, source)
    torch.set_num_threads(cfg.torch_threads)
    rows = []
    for epoch in a.epochs:
        for gain in a.gains:
            rows += _drive(cfg, net, actor, gain, epoch, bot, str(a.run))
    old = list(csv.DictReader(a.out.open())) if a.out.exists() else []
    write_csv(a.out, COLUMNS, old + rows)
    print(f"appended {len(rows)} rows to {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
