"""Export a DDPG run's actor as a reference actor file (``regq-mlp-actor``, read by
:func:`regq_envs.load_reference`) with its measured return.

    python -m regq_agent.mujoco export runs/hc --out my_actor                # -> my_actor.npz
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from regq_agent.checkpoint import load_checkpoint
from regq_agent.cli import Parser
from regq_agent.mujoco.ddpg import CHECKPOINT, DDPGConfig
from regq_agent.mujoco.env import RunningMeanStd, actor_snapshot, base_id, evaluate_policy, make_env
from regq_agent.networks import MLPActor


def export_reference(run_dir: str | os.PathLike[str], out_path: str | os.PathLike[str],
                     episodes: int = 10, seed: int = 12345) -> dict[str, Any]:
    """Turn a run's final actor into a ``regq-mlp-actor`` file and measure its return.

    Args:
        run_dir: a run folder with ``checkpoint.pt`` and ``config.json``.
        out_path: file to write (``.npz`` added; the ``.json`` sidecar goes next to it).
        episodes: evaluation episodes for the recorded mean/std return.
        seed: first evaluation seed (episodes use ``seed, seed + 1, ...``).

    Returns:
        The metadata written to the sidecar.
    """
    run = Path(run_dir)
    ck = load_checkpoint(run / CHECKPOINT)
    cfg_json = json.loads((run / "config.json").read_text())
    cfg = DDPGConfig(**{f.name: cfg_json[f.name] for f in dataclasses.fields(DDPGConfig)
                        if f.name in cfg_json})
    cfg.hidden = tuple(cfg.hidden)
    actor = MLPActor(ck["obs_dim"], ck["act_dim"], cfg.hidden, cfg.layer_norm)
    actor.load_state_dict(ck["actor"])
    rms = RunningMeanStd(ck["obs_dim"])
    rms.load_state_dict(ck["rms"])
    ref = actor_snapshot(actor, rms if cfg.normalize_observations else None, cfg.obs_clip,
                         ck["action_low"].numpy(), ck["action_high"].numpy())
    env = make_env(cfg.env, None)
    returns = evaluate_policy(env, ref, episodes, seed)
    env.close()
    metadata = {
        "env_id": base_id(cfg.env),
        "kind": "mlp",
        "description": f"DDPG actor: MLP {'-'.join(map(str, cfg.hidden))}, ReLU"
                       f"{', LayerNorm' if cfg.layer_norm else ''}, tanh output, observations "
                       f"normalised by the training run's running mean/std",
        "trained_by": {"algorithm": f"regq_agent.mujoco.ddpg (alpha={cfg.alpha})",
                       "command": cfg_json.get("command"), "steps": int(ck["step"]),
                       "seed": cfg.seed, "noise": cfg.noise,
                       "wall_s": round(float(ck["wall_s"]), 1),
                       "torch": cfg_json.get("torch"), "gymnasium": cfg_json.get("gymnasium"),
                       "code_version": cfg_json.get("code_version")},
        "evaluation": {"episodes": episodes, "seeds": f"{seed}..{seed + episodes - 1}",
                       "mean_return": round(float(returns.mean()), 2),
                       "std_return": round(float(returns.std()), 2),
                       "returns": [round(float(r), 2) for r in returns]},
    }
    ref.save(out_path, metadata)
    return metadata


def export_main(argv: Sequence[str]) -> int:
    """``python -m regq_agent.mujoco export RUN_DIR --out FILE [--episodes 10]``."""
    p = Parser(prog="python -m regq_agent.mujoco export",
                                description="Write a run's actor as a reference actor file.")
    p.add_argument("run_dir", help="run folder with checkpoint.pt")
    p.add_argument("--out", required=True, help="output file (.npz added), e.g. "
                   "assets/references/HalfCheetah-v5")
    p.add_argument("--episodes", type=int, default=10, help="evaluation episodes")
    p.add_argument("--seed", type=int, default=12345, help="first evaluation seed")
    a = p.parse_args(argv)
    meta = export_reference(a.run_dir, a.out, a.episodes, a.seed)
    ev = meta["evaluation"]
    print(f"wrote {Path(a.out).with_suffix('.npz')}: mean return {ev['mean_return']:.1f} "
          f"+- {ev['std_return']:.1f} over {ev['episodes']} episodes")
    return 0


