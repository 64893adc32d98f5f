"""Drive a trained actor (from a run folder) on any track; write its returns and a video.

    python -m regq_agent.run evaluate --run runs/cpu-alpha0.25-seed0 --track technical \
        --episodes 2 --video videos/actor_technical.mp4
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from tqdm import tqdm

import regq_envs  # noqa: F401
from regq_agent.checkpoint import load_checkpoint
from regq_agent.config import RacingConfig, from_dict
from regq_agent.features import FeatureNet
from regq_agent.greedy import CHECKPOINT, make_env
from regq_agent.networks import Actor


def load_policy(run: Path) -> tuple[RacingConfig, FeatureNet, Actor, str]:
    """The frozen feature net and actor of a run's latest checkpoint, and its stage."""
    ck = load_checkpoint(Path(run) / CHECKPOINT)
    cfg = from_dict(ck["config"])
    stage = ck["state"]["stage"]
    if stage not in ("pretrain", "epochs"):
        raise ValueError(f"run {run} has no trained actor yet (stage {stage!r})")
    net = FeatureNet(1, input_size=cfg.feature_input_size, feature_dim=cfg.feature_dim)
    net.load_state_dict(ck["featnet"])
    net.freeze()
    actor = Actor(cfg.feature_dim, 1, cfg.actor_hidden)
    actor.load_state_dict(ck["actor"])
    actor.eval()
    return cfg, net, actor, stage


def evaluate(
    run: Path, track: str | None = None, episodes: int = 1, steps: int | None = None,
    seed: int = 0, video: Path | None = None,
) -> dict[str, Any]:
    """Run ``episodes`` deterministic episodes of the run's actor; optionally record the first.

    Returns the per-episode total rewards, laps and recoveries and their mean.
    """
    cfg, net, actor, stage = load_policy(run)
    torch.set_num_threads(cfg.torch_threads)
    steps = steps or cfg.l_testing_episodes
    env = make_env(cfg, steps=steps, track=track, render_mode="rgb_array" if video else None)
    writer = None
    if video is not None:
        Path(video).parent.mkdir(parents=True, exist_ok=True)
        writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"),
                                 env.metadata["render_fps"], (480, 480))
        if not writer.isOpened():
            raise RuntimeError(f"OpenCV cannot write {video}")
    results = []
    for k in range(episodes):
        obs, info = env.reset(seed=seed + k)
        feat = net.features(obs[None])
        prev = feat
        total = 0.0
        for _ in tqdm(range(steps), desc=f"episode {k}", unit="step", leave=False):
            with torch.no_grad():
                action = actor(feat, prev)[0].numpy()
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            prev, feat = feat, net.features(obs[None])
            if writer is not None and k == 0:
                writer.write(cv2.cvtColor(env.render(), cv2.COLOR_RGB2BGR))
            if terminated or truncated:
                break
        results.append({"seed": seed + k, "total_reward": round(total, 2), "laps": info["lap"],
                        "recoveries": info["recoveries"]})
    if writer is not None:
        writer.release()
    summary = {"run": str(run), "stage": stage, "track": str(track or cfg.track),
               "steps": steps, "episodes": results,
               "mean": float(np.mean([r["total_reward"] for r in results]))}
    print(json.dumps(summary, indent=2))
    return summary
