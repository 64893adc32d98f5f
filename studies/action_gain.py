"""Does the RL stage make the actor steer less than the bot? (racing, from finished runs)

    python -m studies.action_gain runs/sweep/seed0/alpha*
    # -> results/racing_action_gain.csv

For every run folder given (its ``checkpoint.pt`` holds the replay buffer of all test rounds
and the last actor and critic), two measurements:

1. Per test round (epoch 0 = the pretrained actor), the actor's effective steering gain
   against the bot on the states it visited: ``gain = sum(a * ref) / sum(ref^2)`` over the
   round's steps (1 = steers like the bot, 0.6 = a systematic under-steer that costs the bot
   itself 22% of its reward, ``python -m studies.sensitivity``), with the mean
   ``|a|`` and ``|ref|``.
2. For the last critic, at the last actor's actions on 4,096 replay states: the share of states
   where the critic's action gradient ``dQ/da`` points towards 0 (``sign(dQ/da) != sign(a)``),
   and its share where it points towards the bot's action (``sign(dQ/da) ==
   sign(ref - a)``). The replay holds only the actor's own deterministic actions and the
   boundary samples ``Q(x, +-1) = 0``; a critic that only interpolated between them would
   pull every action towards 0 (share near 1).

Rows go to ``results/racing_action_gain.csv`` (kind ``round`` or ``critic``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from regq_agent.checkpoint import load_checkpoint
from regq_agent.networks import Actor, Critic
from regq_agent.racing.config import from_dict
from regq_envs.atomic import write_csv

#: the repository's results folder, where the commands run from the repository root
RESULTS = Path("results")


def analyse(run: Path, n_states: int = 4096) -> list[dict[str, object]]:
    """The rows of one run folder (see the module docstring)."""
    ck = load_checkpoint(run / "checkpoint.pt")
    cfg = from_dict(ck["config"])
    buf = ck["buffer"]
    if int(buf["total"]) > int(buf["capacity"]):
        raise ValueError(f"{run}: the replay buffer wrapped around; rounds cannot be told apart")
    name = f"{run.parent.name}/{run.name}"
    rows: list[dict[str, object]] = []
    offset = int(ck["state"].get("dataset_in_replay") or 0)
    if offset:  # the dataset's episodes come first: one row per frame
        offset = cfg.dataset_size
    per_round = cfg.n_testing_episodes * (cfg.l_testing_episodes + 1)
    act, ref, valid = buf["action"][:, 0], buf["ref_action"][:, 0], buf["has_next"]
    rounds = (int(buf["total"]) - offset) // per_round
    for r in range(rounds):
        sl = slice(offset + r * per_round, offset + (r + 1) * per_round)
        a, b = act[sl][valid[sl]].double(), ref[sl][valid[sl]].double()
        rows.append({"run": name, "alpha": cfg.alpha, "kind": "round", "epoch": r,
                     "gain": round(float((a * b).sum() / (b * b).sum()), 4),
                     "mean_abs_action": round(float(a.abs().mean()), 4),
                     "mean_abs_ref": round(float(b.abs().mean()), 4),
                     "share_towards_zero": "", "share_towards_ref": ""})
    actor = Actor(cfg.feature_dim, 1, cfg.actor_hidden)
    critic = Critic(cfg.feature_dim, 1, cfg.critic_hidden)
    actor.load_state_dict(ck["actor"])
    critic.load_state_dict(ck["critic"])
    idx = torch.nonzero(valid).squeeze(1)
    idx = idx[torch.randperm(len(idx), generator=torch.Generator().manual_seed(0))[:n_states]]
    first = buf["is_first"][idx]
    prev = torch.where(first, idx, idx - 1)
    feat, prev_feat = buf["feat"][idx].float(), buf["feat"][prev].float()
    with torch.no_grad():
        a = actor(feat, prev_feat)
    a.requires_grad_(True)
    q = critic(feat, prev_feat, a, buf["action"][prev].float())
    (grad,) = torch.autograd.grad(q.sum(), a)
    a, g, b = a.detach()[:, 0], grad[:, 0], buf["ref_action"][idx, 0].float()
    rows.append({"run": name, "alpha": cfg.alpha, "kind": "critic", "epoch": rounds - 1,
                 "gain": "", "mean_abs_action": round(float(a.abs().mean()), 4),
                 "mean_abs_ref": round(float(b.abs().mean()), 4),
                 "share_towards_zero": round(float((g.sign() != a.sign()).double().mean()), 4),
                 "share_towards_ref": round(float((g.sign() == (b - a).sign()).double().mean()),
                                            4)})
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m studies.action_gain",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+", help="run folders with a checkpoint.pt")
    parser.add_argument("--out", type=Path, default=RESULTS / "racing_action_gain.csv")
    args = parser.parse_args(argv)
    rows = []
    for run in args.runs:
        rows += analyse(run)
        print(json.dumps([r for r in rows if r["run"] == f"{run.parent.name}/{run.name}"]))
    write_csv(args.out, list(rows[0]), rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
