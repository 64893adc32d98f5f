"""A pretrained (or trained) racing actor driven with fp32 and with bf16 inference.

    python -m studies.precision_check --run runs/sweep/seed0/pretrained

Loads the run's actor (``pretrained.pt`` if present, else ``checkpoint.pt``) and drives the run's
epoch-0 test protocol (its ``n_testing_episodes`` lockstep episodes on the same episode seeds)
once per precision: the frozen features and the actor computed in float32, or under bf16
autocast (``regq_agent.precision``). Prints each episode's return as % of the bot's mean (the
run's own baseline) and appends the rows to ``results/racing_precision.csv``.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
import torch

from regq_agent.precision import set_precision
from regq_agent.racing.actors import load_policy
from regq_agent.racing.data import make_env, run_test_episodes
from regq_agent.racing.greedy import CHECKPOINT, PRETRAINED
from regq_agent.racing.results import read_metrics
from regq_envs.atomic import write_csv

#: the repository's results folder, where the commands run from the repository root
RESULTS = Path("results")
COLUMNS = ("run", "precision", "episode", "seed", "total_reward", "pct_of_bot", "mean_pct")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m studies.precision_check",
                                description=__doc__.splitlines()[0])
    p.add_argument("--run", type=Path, required=True)
    p.add_argument("--precisions", nargs="+", default=["fp32", "bf16"],
                   choices=["fp32", "bf16"])
    p.add_argument("--out", type=Path, default=RESULTS / "racing_precision.csv")
    a = p.parse_args(argv)
    source = PRETRAINED if (a.run / PRETRAINED).exists() else CHECKPOINT
    bot = float(np.mean([b.total_reward for b in read_metrics(a.run)[0]]))
    rows = []
    for prec in a.precisions:
        cfg, net, actor, _ = load_policy(a.run, source)
        torch.set_num_threads(cfg.torch_threads)
        torch.set_flush_denormal(True)
        for module in (net, actor):
            set_precision(module, prec)
        envs = [make_env(cfg) for _ in range(cfg.n_testing_episodes)]
        round_ = run_test_episodes(cfg, envs, net, actor, None, epoch=0)
        pcts = [100 * r.total_reward / bot for r in round_.results]
        print(f"{prec}: " + ", ".join(f"{x:.1f}" for x in pcts) + f"; mean {np.mean(pcts):.1f}% "
              "of the bot")
        rows += [{"run": str(a.run), "precision": prec, "episode": r.episode, "seed": r.seed,
                  "total_reward": round(r.total_reward, 1), "pct_of_bot": round(x, 2),
                  "mean_pct": round(float(np.mean(pcts)), 2)}
                 for r, x in zip(round_.results, pcts, strict=True)]
    old = list(csv.DictReader(a.out.open())) if a.out.exists() else []
    write_csv(a.out, COLUMNS, old + rows)
    print(f"appended {len(rows)} rows to {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
