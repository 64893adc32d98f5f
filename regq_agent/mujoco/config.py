"""Regularised DDPG's settings: :class:`DDPGConfig` (defaults = OpenAI Baselines' DDPG, see
:mod:`regq_agent.mujoco.ddpg`), the flags generated from it, their validation and the alpha
schedule."""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from dataclasses import dataclass

import gymnasium as gym

from regq_agent.cli import Parser, UsageError, add_dataclass_arguments, dataclass_from_args, option
from regq_agent.losses import exponential_decay

__all__ = ["DDPGConfig", "alpha_at", "config_parser", "parse_config", "validate_config"]


@dataclass
class DDPGConfig:
    """Regularised DDPG settings; defaults are OpenAI Baselines' DDPG defaults (see module doc)."""

    env: str = option(
        "HalfCheetah-v5", "Gymnasium id (Box actions; Dict observations are flattened)"
    )
    reference: str = option(
        "", "reference actor (name or .npz path); '' = the shipped one for --env, "
        "'none' = no labels"
    )
    alpha: str = option(
        "0.1", "regulariser weight: '0' (plain DDPG), a float, or 'decay' "
        "(alpha0 * rate**(t/period))"
    )
    alpha0: float = option(1.0, "initial alpha of the 'decay' schedule")
    alpha_decay_rate: float = option(
        0.01, "'decay' schedule: alpha is multiplied by this every --alpha-decay-period env steps"
    )
    alpha_decay_period: int = option(
        20000, "'decay' schedule: env steps per multiplication by --alpha-decay-rate"
    )
    alpha_staircase: bool = option(
        False, "'decay' schedule: integer exponent floor(t/period) (TensorFlow staircase=True)"
    )
    steps: int = option(100_000, 'total environment steps')
    seed: int = option(0, 'seed of networks, noise, replay sampling and the training env')
    out: str = option("runs/ddpg", 'run folder: config.json, eval.csv, checkpoint.pt, eval.png')
    resume: bool = option(False, 'continue from OUT/checkpoint.pt if it exists')
    eval_every: int = option(
        5000, "env steps between evaluations (also at step 0 and at the end); a checkpoint "
        "follows each"
    )
    eval_episodes: int = option(10, 'deterministic (noise-free) episodes per evaluation')
    gamma: float = option(0.99, 'discount factor')
    tau: float = option(0.01, 'soft target update coefficient')
    batch_size: int = option(64, 'minibatch size')
    actor_lr: float = option(1e-4, 'actor Adam learning rate')
    critic_lr: float = option(1e-3, 'critic Adam learning rate')
    critic_l2_reg: float = option(
        1e-2, "L2 weight decay on the critic's hidden-layer weights (Baselines critic_l2_reg)"
    )
    hidden: tuple[int, ...] = option((64, 64), 'hidden widths of actor and critic')
    layer_norm: bool = option(
        False, "LayerNorm after each hidden layer (Baselines' mlp default: off)"
    )
    critic_action_layer: int = option(
        0, "hidden layer whose input gets the action (0: concatenated with obs, as Baselines' mlp)"
    )
    noise: str = option(
        "adaptive-param_0.2", 'exploration: adaptive-param_S, normal_S, ou_S (S = stddev) or none'
    )
    param_noise_adaption_interval: int = option(
        50, 'updates between parameter-noise scale adaptations'
    )
    rollout_steps: int = option(100, 'env steps per cycle (Baselines nb_rollout_steps)')
    train_steps: int = option(50, 'gradient steps per cycle (Baselines nb_train_steps)')
    fast_update: bool = option(
        True, 'hand-written gradients (mujoco.fastgrad) where the nets allow; false: autograd'
    )
    buffer_size: int = option(1_000_000, 'replay capacity in transitions')
    normalize_observations: bool = option(
        True, 'normalise observations by running mean/std and clip them'
    )
    obs_clip: float = option(5.0, 'clip normalised observations to +-this')
    threads: int = option(1, 'torch intra-op threads (small nets run fastest on one)')
    flush_denormal: bool = option(
        True, "flush denormal floats to zero (x86 FTZ/DAZ; arithmetic on denormals is slow)"
    )
    progress: bool = option(True, 'show a tqdm progress bar')
    tensorboard: bool = option(False, 'also write TensorBoard scalars to OUT/tb')
    stop_after: int = option(
        0, 'testing aid: stop after this many env steps without saving, as if killed (0 = off)'
    )


def config_parser(prog: str = "python -m regq_agent.mujoco") -> argparse.ArgumentParser:
    """An argparse parser generated from :class:`DDPGConfig` (flags ``--field-name``)."""
    parser = Parser(
        prog=prog, description="Regularised DDPG (paper Sec. III-D). Subcommands: 'export "
        "RUN_DIR --out FILE' (trained actor -> reference .npz), 'fig6 ...' (the Fig. 6 sweep).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_dataclass_arguments(parser, DDPGConfig)
    return parser


def parse_config(argv: Sequence[str] | None = None) -> DDPGConfig:
    """Command line -> validated :class:`DDPGConfig` (a bad value raises ``UsageError``)."""
    cfg = dataclass_from_args(config_parser().parse_args(argv), DDPGConfig())
    try:
        validate_config(cfg)
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    return cfg


def validate_config(cfg: DDPGConfig) -> None:
    """Raise ``ValueError`` naming the first bad setting."""
    alpha_at(cfg, 0)  # parses --alpha
    try:
        gym.spec(cfg.env)
    except gym.error.Error as exc:
        raise ValueError(f"env {cfg.env!r}: {exc}") from exc
    positive = ["steps", "eval_every", "eval_episodes", "batch_size", "rollout_steps",
                "buffer_size", "threads", "alpha_decay_period", "param_noise_adaption_interval"]
    for name in positive:
        if getattr(cfg, name) < 1:
            raise ValueError(f"{name} must be >= 1, got {getattr(cfg, name)}")
    if cfg.train_steps < 0 or cfg.stop_after < 0:
        raise ValueError("train_steps and stop_after must be >= 0")
    if not 0.0 <= cfg.gamma <= 1.0 or not 0.0 < cfg.tau <= 1.0:
        raise ValueError(f"need gamma in [0, 1] and tau in (0, 1], got {cfg.gamma}, {cfg.tau}")
    if cfg.noise != "none" and cfg.noise.split("_")[0] not in ("adaptive-param", "normal", "ou"):
        raise ValueError(f"noise must be adaptive-param_S, normal_S, ou_S or none, got {cfg.noise}")


def alpha_at(cfg: DDPGConfig, step: int) -> float:
    """The regulariser weight at env step ``step`` under ``cfg.alpha``'s schedule."""
    if cfg.alpha == "decay":
        return exponential_decay(cfg.alpha0, step, cfg.alpha_decay_rate,
                                 cfg.alpha_decay_period, cfg.alpha_staircase)
    try:
        alpha = float(cfg.alpha)
    except ValueError:
        raise ValueError(f"alpha must be a number >= 0 or 'decay', got {cfg.alpha!r}") from None
    if not (math.isfinite(alpha) and alpha >= 0):
        raise ValueError(f"alpha must be a finite number >= 0 or 'decay', got {cfg.alpha!r}")
    return alpha
