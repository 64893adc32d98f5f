"""Regularised DDPG for low-dimensional tasks (paper Sec. III-D), top to bottom.

DDPG as in OpenAI Baselines (``baselines/ddpg``, the implementation the paper used), plus the
paper's regulariser on the actor::

    actor loss = -mean( Q(x, pi(x)) - alpha * max(0, Q(x, ref(x))) * ||pi(x) - ref(x)||^2 )

where ``ref(x)`` is the reference actor's action, read from ``info["reference_action"]`` of a
``regq_envs.LabelWrapper`` task and stored in the replay buffer with each state. ``alpha = 0`` is
plain DDPG.

Baselines defaults kept here (``baselines/ddpg/ddpg.py::learn`` with ``network='mlp'``, the
``python -m baselines.run --alg=ddpg`` path): actor and critic MLPs 64-64, the critic taking
``[obs, action]`` at its input, final layers initialised in +-3e-3, tanh on the actor output;
gamma 0.99, tau 0.01, batch 64, Adam with actor lr 1e-4 and critic lr 1e-3, critic L2 weight
decay 1e-2 on the hidden kernels; observations normalised by a running mean/std and clipped to
+-5; cycles of 100 environment steps then 50 gradient steps (0.5 updates per env step); replay
of 1e6 transitions; exploration by *adaptive parameter noise* (``noise_type=
'adaptive-param_0.2'``: the behaviour actor's weights are perturbed with Gaussian noise at every
episode start, and the noise scale is adapted every 50 updates so perturbed and clean actions
differ by 0.2 RMS). ``normal_0.1`` / ``ou_0.2`` action noise and LayerNorm (older Baselines'
``models.py``, with the action entering the critic after its first layer:
``--layer-norm --critic-action-layer 1``) are options.

Where this file departs from Baselines: hidden activations are ReLU (``regq_agent.networks``;
Baselines' mlp uses tanh); ``terminated`` (not the time-limit ``truncated``) stops
bootstrapping; the observation statistics are updated once per cycle rather than per step;
evaluation runs ``--eval-episodes`` full episodes every ``--eval-every`` steps instead of 100
steps per cycle. As in Baselines (one ``sess.run`` computes both gradients), actor and critic
gradients come from the same pre-update critic and one optimiser step applies both.

The update itself is written twice: ``AutogradDDPGUpdate`` below (autograd, the readable
reference) and ``regq_agent.fastgrad.FastDDPGUpdate`` (hand-written backward passes for plain
ReLU MLPs, the same numbers to float32 rounding, about twice as fast; the default where the
networks allow, ``--no-fast-update`` switches it off). Each training phase draws its batches
from the replay in one call (the buffer does not change while training).

alpha schedules (``--alpha``): ``0``; a fixed float (default 0.1); ``decay`` =
``alpha0 * rate ** (t / period)`` with ``t`` the env step, defaults 1, 0.01, 20000. This reads the
paper's "initial value of alpha is 1, decayed with the coefficient 0.01 every 20,000 timesteps"
as TensorFlow's ``exponential_decay(1, t, 20000, 0.01)`` (continuous, ``--alpha-staircase`` for
the step-wise variant). Distances are in the actor's normalised ``[-1, 1]`` action units.

Usage::

    python -m regq_agent.ddpg --env HalfCheetah-v5 --alpha 0.1 --steps 100000 --out runs/hc
    python -m regq_agent.ddpg --env HalfCheetah-v5 --out runs/hc --resume   # after a kill
    python -m regq_agent.ddpg export runs/hc --out my_actor                # -> my_actor.npz
    python -m regq_agent.ddpg fig6                 # paper Fig. 6: 4 tasks x 3 alphas x 5 seeds

A run folder holds ``config.json``, ``eval.csv`` (``step, eval_return_mean, eval_return_std``,
...), ``checkpoint.pt`` (written atomically at every evaluation; ``--resume`` continues from it)
and ``eval.png``.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import math
import shlex
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import Tensor, nn

from regq_agent.buffer import TransitionBuffer
from regq_agent.checkpoint import load_checkpoint, save_checkpoint
from regq_agent.cli import Parser, UsageError, add_dataclass_arguments, dataclass_from_args, option
from regq_agent.ddpg_env import (
    LiveActor,
    RunningMeanStd,
    actor_snapshot,
    base_id,
    evaluate_policy,
    make_env,
    reference_mean_return,
)
from regq_agent.fastgrad import FastDDPGUpdate
from regq_agent.fastgrad import supports as fast_update_supports
from regq_agent.fig6 import plot_eval
from regq_agent.losses import (
    critic_td_loss,
    ddpg_regularised_actor_loss,
    exponential_decay,
    td_target,
)
from regq_agent.networks import MLPActor, MLPCritic
from regq_agent.provenance import run_record
from regq_envs.atomic import write_csv, write_json

__all__ = [
    "AutogradDDPGUpdate",
    "DDPGConfig",
    "LiveActor",
    "RunningMeanStd",
    "actor_snapshot",
    "alpha_at",
    "config_parser",
    "main",
    "parse_config",
    "train",
]

CHECKPOINT = "checkpoint.pt"
EVAL_CSV = "eval.csv"
EVAL_FIELDS = ["step", "eval_return_mean", "eval_return_std", "alpha", "episodes",
               "train_episode_return", "losses/critic", "losses/actor_q", "losses/reg",
               "param_noise_stddev", "wall_s"]


# ============================================================================================
# Configuration
# ============================================================================================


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
        True, 'hand-written gradients (regq_agent.fastgrad) where the nets allow; false: autograd'
    )
    buffer_size: int = option(1_000_000, 'replay capacity in transitions')
    normalize_observations: bool = option(
        True, 'normalise observations by running mean/std and clip them'
    )
    obs_clip: float = option(5.0, 'clip normalised observations to +-this')
    threads: int = option(1, 'torch intra-op threads (small nets run fastest on one)')
    progress: bool = option(True, 'show a tqdm progress bar')
    tensorboard: bool = option(False, 'also write TensorBoard scalars to OUT/tb')
    stop_after: int = option(
        0, 'testing aid: stop after this many env steps without saving, as if killed (0 = off)'
    )


def config_parser(prog: str = "python -m regq_agent.ddpg") -> argparse.ArgumentParser:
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


def _reference_name(cfg: DDPGConfig) -> str | None:
    """Which reference labels the training env (``None``: unlabelled, plain DDPG only)."""
    from regq_envs.references import shipped_references

    if cfg.reference.lower() == "none":
        return None
    if cfg.reference:
        return cfg.reference
    base = base_id(cfg.env)
    return base if base in shipped_references() else None


def _write_eval_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """Rewrite the whole CSV atomically from the rows held in the checkpoint."""
    write_csv(path, EVAL_FIELDS, rows, lineterminator="\n")



# ============================================================================================
# Training
# ============================================================================================


def _param_noise_(actor: nn.Module, source: nn.Module, stddev: float,
                  generator: torch.Generator) -> None:
    """``actor <- source + N(0, stddev^2)`` on every parameter except LayerNorm's (Baselines)."""
    with torch.no_grad():
        for (name, p), q in zip(actor.named_parameters(), source.parameters(), strict=True):
            p.copy_(q)
            owner = actor.get_submodule(name.rsplit(".", 1)[0]) if "." in name else actor
            if not isinstance(owner, nn.LayerNorm):
                p.add_(torch.randn(p.shape, generator=generator), alpha=stddev)


class AutogradDDPGUpdate:
    """One DDPG update (critic and actor together) with autograd: the reference arithmetic.

    ``update(obs, action, ref_action, reward, next_obs, done, alpha)`` takes a batch with
    normalised observations ``(B, O)``, actions ``(B, d)`` in ``[-1, 1]``, rewards and done flags
    ``(B,)``, steps the optimizer and the target networks, and returns the losses as scalar
    tensors (``critic_loss``, ``q_pi`` = mean ``Q(x, pi(x))``, ``reg`` = the regulariser).
    ``regq_agent.fastgrad.FastDDPGUpdate`` computes the same without autograd.
    """

    def __init__(self, actor: nn.Module, critic: nn.Module, actor_target: nn.Module,
                 critic_target: nn.Module, optimizer: torch.optim.Optimizer, gamma: float,
                 tau: float) -> None:
        self.actor, self.critic = actor, critic
        self.actor_target, self.critic_target = actor_target, critic_target
        self.optimizer, self.gamma, self.tau = optimizer, gamma, tau
        self.critic_params = list(critic.parameters())
        self.target_params = [*actor_target.parameters(), *critic_target.parameters()]
        self.online_params = [*actor.parameters(), *critic.parameters()]

    def __call__(self, obs: Tensor, action: Tensor, ref_action: Tensor, reward: Tensor,
                 next_obs: Tensor, done: Tensor, alpha: float, losses: bool = True
                 ) -> dict[str, Tensor]:
        actor, critic, n = self.actor, self.critic, obs.shape[0]
        # ---- TD target: y = r + gamma * (1 - terminated) * Q'(x', pi'(x')) ----
        with torch.no_grad():
            q_next = self.critic_target(next_obs, self.actor_target(next_obs))
        y = td_target(reward, q_next, self.gamma, done)

        # ---- critic loss (eq. 6): mean (Q(x, c) - y)^2 ----
        critic_loss = critic_td_loss(critic(obs, action), y)

        # ---- regularised actor loss (eq. 4, MuJoCo form): Q(x, pi) - alpha w ||pi - ref||^2,
        # w = max(0, Q(x, ref)). The critic is frozen here so this loss moves only the actor;
        # like Baselines, both gradients come from the same (pre-update) critic.
        for p in self.critic_params:
            p.requires_grad_(False)
        pi = actor(obs)
        if alpha > 0:  # Q(x, pi) and Q(x, ref) in one critic call
            q_both = critic(torch.cat([obs, obs]), torch.cat([pi, ref_action]))
            q_pi, q_ref = q_both[:n], q_both[n:]
        else:
            q_pi = critic(obs, pi)
            q_ref = q_pi.detach()
        for p in self.critic_params:
            p.requires_grad_(True)
        actor_loss = ddpg_regularised_actor_loss(q_pi, q_ref, pi, ref_action, alpha)

        self.optimizer.zero_grad(set_to_none=True)
        (critic_loss + actor_loss).backward()
        self.optimizer.step()

        # ---- soft target update: theta' <- (1 - tau) theta' + tau theta ----
        with torch.no_grad():
            torch._foreach_lerp_(self.target_params, self.online_params, self.tau)
        q_pi_mean = q_pi.detach().mean()
        return {"critic_loss": critic_loss.detach(), "q_pi": q_pi_mean,
                "reg": actor_loss.detach() + q_pi_mean}


def train(cfg: DDPGConfig, command: str | None = None) -> dict[str, Any]:
    """Run (or resume) one regularised-DDPG training; see the module docstring.

    Args:
        cfg: the settings (validated here).
        command: the command line to record in ``config.json`` (default: ``sys.argv``).

    Returns:
        ``{"out": run folder, "step": env steps done, "finished": bool, "eval": rows,
        "sps": env steps per second of this session, evaluations excluded}``.
    """
    validate_config(cfg)
    torch.set_num_threads(cfg.threads)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    ckpt_path = out / CHECKPOINT
    reference = _reference_name(cfg)
    if reference is None and (cfg.alpha == "decay" or alpha_at(cfg, 0) > 0):
        raise ValueError(f"alpha={cfg.alpha} needs a reference actor, and none is shipped for "
                         f"{cfg.env}; pass --reference NAME_OR_PATH or --alpha 0")

    # ---- environments and per-dimension action scaling from the space's own bounds ----
    env = make_env(cfg.env, reference)
    eval_env = make_env(cfg.env, None)
    if not isinstance(env.action_space, gym.spaces.Box):
        raise ValueError(f"DDPG needs a Box action space, got {env.action_space}")
    low = env.action_space.low.astype(np.float64)
    high = env.action_space.high.astype(np.float64)
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
        raise ValueError(f"DDPG needs finite action bounds, got {env.action_space}")
    mid, half = (high + low) / 2, (high - low) / 2
    obs_dim = int(np.prod(env.observation_space.shape))
    act_dim = int(np.prod(env.action_space.shape))

    # ---- networks; one Adam steps actor and critic together (see "update" below) ----
    torch.manual_seed(cfg.seed)
    actor = MLPActor(obs_dim, act_dim, cfg.hidden, cfg.layer_norm)
    critic = MLPCritic(obs_dim, act_dim, cfg.hidden, cfg.layer_norm, cfg.critic_action_layer)
    actor_target, critic_target = copy.deepcopy(actor), copy.deepcopy(critic)
    behaviour = copy.deepcopy(actor)  # the perturbed actor that explores (parameter noise)
    adapt_actor = copy.deepcopy(actor)  # scratch copy for the noise-scale adaptation
    for net in (actor_target, critic_target, behaviour, adapt_actor):
        net.requires_grad_(False)
    hidden_kernels = [layer.weight for layer in critic.layers]
    critic_rest = [p for p in critic.parameters() if all(p is not k for k in hidden_kernels)]
    optimizer = torch.optim.Adam([
        {"params": list(actor.parameters()), "lr": cfg.actor_lr},
        # Adam weight decay adds l2 * W to the gradient, i.e. a 0.5 * l2 * ||W||^2 loss term:
        # exactly Baselines' tf l2_regularizer(critic_l2_reg) on the hidden kernels.
        {"params": hidden_kernels, "lr": cfg.critic_lr, "weight_decay": cfg.critic_l2_reg},
        {"params": critic_rest, "lr": cfg.critic_lr},
    ], fused=True)
    nets = (actor, critic, actor_target, critic_target, optimizer, cfg.gamma, cfg.tau)
    update = (FastDDPGUpdate(*nets) if cfg.fast_update and fast_update_supports(actor, critic)
              else AutogradDDPGUpdate(*nets))

    # ---- exploration noise, RNGs, replay, observation normaliser ----
    noise_kind, _, noise_scale = cfg.noise.partition("_")
    sigma = float(noise_scale) if noise_kind != "none" else 0.0
    param_noise_stddev = sigma  # adapted during training (adaptive-param only)
    ou_state = np.zeros(act_dim)
    gen = torch.Generator().manual_seed(cfg.seed)  # replay sampling, parameter noise
    rng = np.random.default_rng(cfg.seed)  # action noise
    replay = TransitionBuffer(cfg.buffer_size, obs_dim, act_dim)
    rms = RunningMeanStd(obs_dim)
    clip = cfg.obs_clip if cfg.normalize_observations else float("inf")
    obs_mean = np.zeros(obs_dim, np.float32)  # float32 copies of rms, updated in place and
    obs_std = np.ones(obs_dim, np.float32)  # shared by numpy (acting) and torch (training)
    obs_mean_t, obs_std_t = torch.from_numpy(obs_mean), torch.from_numpy(obs_std)

    def normalise(x: Tensor) -> Tensor:
        return ((x - obs_mean_t) / obs_std_t).clamp_(-clip, clip)

    def sync_normaliser() -> None:
        if cfg.normalize_observations:
            obs_mean[:] = rms.mean
            obs_std[:] = rms.std

    # numpy views of the torch actors, for acting in the env (see LiveActor)
    live_actor = LiveActor(actor, obs_mean, obs_std, clip, low, high)
    live_behaviour = LiveActor(behaviour, obs_mean, obs_std, clip, low, high)

    # ---- resume ----
    step, updates_done, n_episodes, wall_before = 0, 0, 0, 0.0
    eval_rows: list[dict[str, Any]] = []
    train_returns: list[float] = []
    if cfg.resume and ckpt_path.is_file():
        ck = load_checkpoint(ckpt_path)
        for net, key in ((actor, "actor"), (critic, "critic"), (actor_target, "actor_target"),
                         (critic_target, "critic_target")):
            net.load_state_dict(ck[key])
        optimizer.load_state_dict(ck["optimizer"])
        replay.load_state_dict(ck["replay"])
        rms.load_state_dict(ck["rms"])
        gen.set_state(ck["rng"]["torch_gen"])
        torch.set_rng_state(ck["rng"]["torch_global"])
        rng.bit_generator.state = ck["rng"]["numpy"]
        param_noise_stddev = float(ck["param_noise_stddev"])
        ou_state = ck["ou_state"].numpy().copy()
        step, updates_done, n_episodes = ck["step"], ck["updates_done"], ck["n_episodes"]
        eval_rows, train_returns, wall_before = ck["eval_rows"], ck["train_returns"], ck["wall_s"]
    sync_normaliser()
    config_json = {**dataclasses.asdict(cfg), "reference_resolved": reference,
                   **run_record(command), "obs_dim": obs_dim, "act_dim": act_dim}
    write_json(out / "config.json", config_json)
    writer = None
    if cfg.tensorboard:
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(str(out / "tb"))

    t_start = time.perf_counter()
    eval_seconds = 0.0

    def save_checkpoint_now() -> None:
        save_checkpoint({
            "step": step, "updates_done": updates_done, "n_episodes": n_episodes,
            "actor": actor.state_dict(), "critic": critic.state_dict(),
            "actor_target": actor_target.state_dict(), "critic_target": critic_target.state_dict(),
            "optimizer": optimizer.state_dict(), "replay": replay.state_dict(),
            "rms": rms.state_dict(),
            "rng": {"torch_gen": gen.get_state(), "torch_global": torch.get_rng_state(),
                    "numpy": rng.bit_generator.state},
            "param_noise_stddev": param_noise_stddev, "ou_state": torch.from_numpy(ou_state),
            "eval_rows": eval_rows, "train_returns": train_returns,
            "wall_s": wall_before + time.perf_counter() - t_start,
            "config": dataclasses.asdict(cfg), "obs_dim": obs_dim, "act_dim": act_dim,
            "action_low": torch.from_numpy(low), "action_high": torch.from_numpy(high),
        }, ckpt_path)
        _write_eval_csv(out / EVAL_CSV, eval_rows)  # after the checkpoint: never ahead of it

    def evaluate_and_checkpoint(logs: dict[str, float]) -> None:
        nonlocal eval_seconds
        t0 = time.perf_counter()
        returns = evaluate_policy(eval_env, live_actor, cfg.eval_episodes,
                                  seed=10**6 + 1000 * cfg.seed)
        row = {"step": step, "eval_return_mean": float(returns.mean()),
               "eval_return_std": float(returns.std()), "alpha": alpha_at(cfg, step),
               "episodes": n_episodes,
               "train_episode_return": float(np.mean(train_returns[-10:])) if train_returns
               else float("nan"),
               "param_noise_stddev": param_noise_stddev,
               "wall_s": round(wall_before + time.perf_counter() - t_start, 2), **logs}
        eval_rows.append({k: row.get(k, float("nan")) for k in EVAL_FIELDS})
        if writer is not None:
            writer.add_scalar("eval/return", row["eval_return_mean"], step)
        save_checkpoint_now()
        eval_seconds += time.perf_counter() - t0

    # ---- the loop: cycles of rollout_steps env steps, then train_steps updates ----
    from tqdm import tqdm

    bar = tqdm(total=cfg.steps, initial=step, disable=not cfg.progress, unit="step",
               desc=f"DDPG {cfg.env} alpha={cfg.alpha} seed={cfg.seed}", dynamic_ncols=True)
    if not eval_rows:
        evaluate_and_checkpoint({})
    # A resumed run starts a fresh episode: MuJoCo state is not checkpointed, all else is.
    obs, info = env.reset(seed=cfg.seed + step)
    obs = np.asarray(obs, dtype=np.float32)
    ref = (info["reference_action"] - mid) / half if reference else np.zeros(act_dim)
    _param_noise_(behaviour, actor, param_noise_stddev, gen)
    act_fn = live_behaviour if noise_kind == "adaptive-param" else live_actor
    episode_return = 0.0
    logs: dict[str, float] = {}
    steps_at_start, time_at_start = step, time.perf_counter()
    stop_at = cfg.stop_after if 0 < cfg.stop_after < cfg.steps else None
    chunk = {"obs": np.zeros((cfg.rollout_steps, obs_dim), np.float32),
             "action": np.zeros((cfg.rollout_steps, act_dim), np.float32),
             "ref_action": np.zeros((cfg.rollout_steps, act_dim), np.float32),
             "reward": np.zeros(cfg.rollout_steps, np.float32),
             "next_obs": np.zeros((cfg.rollout_steps, obs_dim), np.float32),
             "done": np.zeros(cfg.rollout_steps, np.float32)}
    while step < cfg.steps:
        next_eval = (step // cfg.eval_every + 1) * cfg.eval_every
        chunk_end = min(step + cfg.rollout_steps, next_eval, cfg.steps)
        if stop_at is not None:
            chunk_end = min(chunk_end, stop_at)

        # ---- rollout: act with the perturbed (or noisy) actor, collect transitions ----
        n = 0
        while step < chunk_end:
            u = act_fn.normalised_action(obs)
            if noise_kind == "normal":
                u = np.clip(u + sigma * rng.standard_normal(act_dim), -1.0, 1.0)
            elif noise_kind == "ou":  # Baselines OU: theta 0.15, dt 1e-2, mu 0
                ou_state += -0.15 * ou_state * 1e-2 + sigma * 0.1 * rng.standard_normal(act_dim)
                u = np.clip(u + ou_state, -1.0, 1.0)
            next_obs, reward, terminated, truncated, info = env.step(mid + u * half)
            chunk["obs"][n] = obs
            chunk["action"][n] = u
            chunk["ref_action"][n] = ref
            chunk["reward"][n] = reward
            chunk["next_obs"][n] = next_obs
            chunk["done"][n] = terminated  # a time-limit truncation still bootstraps
            n += 1
            step += 1
            episode_return += float(reward)
            if terminated or truncated:
                train_returns.append(episode_return)
                n_episodes += 1
                episode_return = 0.0
                next_obs, info = env.reset()
                ou_state[:] = 0.0
                if noise_kind == "adaptive-param":  # a new perturbation per episode
                    _param_noise_(behaviour, actor, param_noise_stddev, gen)
            obs = np.asarray(next_obs, dtype=np.float32)
            if reference:
                ref = (info["reference_action"] - mid) / half
        if n:
            replay.extend(*(chunk[k][:n] for k in ("obs", "action", "ref_action", "reward",
                                                   "next_obs", "done")))
        if cfg.normalize_observations and n:
            rms.update(chunk["obs"][:n])
            sync_normaliser()

        # ---- train: updates / env steps kept at train_steps / rollout_steps ----
        alpha = alpha_at(cfg, step)
        n_updates = step * cfg.train_steps // cfg.rollout_steps - updates_done
        # the replay does not change while training, so the phase's batches are drawn (and
        # normalised) at once: the same uniform sampling, without per-update overhead
        bs = cfg.batch_size
        if n_updates > 0:
            block = replay.sample(n_updates * bs, gen)
            all_obs, all_next = normalise(block.obs), normalise(block.next_obs)
        for k in range(n_updates):
            rows = slice(k * bs, (k + 1) * bs)
            b_obs = all_obs[rows]
            losses = update(b_obs, block.action[rows], block.ref_action[rows],
                            block.reward[rows], all_next[rows], block.done[rows], alpha,
                            losses=k == n_updates - 1)  # only the last update's are logged

            # ---- adaptive parameter noise (Baselines AdaptiveParamNoiseSpec, factor 1.01) ----
            if noise_kind == "adaptive-param" and \
                    (updates_done + k) % cfg.param_noise_adaption_interval == 0:
                _param_noise_(adapt_actor, actor, param_noise_stddev, gen)
                with torch.no_grad():
                    distance = (actor(b_obs) - adapt_actor(b_obs)).pow(2).mean().sqrt().item()
                param_noise_stddev *= 1 / 1.01 if distance > sigma else 1.01
        if n_updates > 0:
            updates_done += n_updates
            logs = {"losses/critic": losses["critic_loss"].item(),
                    "losses/actor_q": -losses["q_pi"].item(), "losses/reg": losses["reg"].item()}
            if writer is not None:
                for key, value in logs.items():
                    writer.add_scalar(key, value, step)
                writer.add_scalar("charts/alpha", alpha, step)
                writer.add_scalar("charts/param_noise_stddev", param_noise_stddev, step)
                if train_returns:
                    writer.add_scalar("charts/episode_reward", train_returns[-1], step)

        bar.update(step - bar.n)
        sps = (step - steps_at_start) / max(time.perf_counter() - time_at_start - eval_seconds,
                                            1e-9)
        if writer is not None:
            writer.add_scalar("charts/steps_per_second", sps, step)
        if stop_at is not None and step >= stop_at:  # testing aid: exit as if killed here
            bar.close()
            env.close()
            eval_env.close()
            return {"out": out, "step": step, "finished": False, "eval": eval_rows, "sps": sps}
        if step % cfg.eval_every == 0 or step == cfg.steps:
            evaluate_and_checkpoint(logs)
            bar.set_postfix(eval_return=f"{eval_rows[-1]['eval_return_mean']:.1f}",
                            sps=f"{sps:.0f}")
    bar.close()
    env.close()
    eval_env.close()
    if writer is not None:
        writer.close()
    plot_eval(out / "eval.png", eval_rows, f"{base_id(cfg.env)}  alpha={cfg.alpha}  "
               f"seed={cfg.seed}", reference_mean_return(reference))
    sps = (step - steps_at_start) / max(time.perf_counter() - time_at_start - eval_seconds, 1e-9)
    best = max(eval_rows, key=lambda r: r["eval_return_mean"])
    write_json(out / "summary.json",
               {"env": cfg.env, "alpha": cfg.alpha, "seed": cfg.seed, "steps": step,
                "final_eval_return_mean": eval_rows[-1]["eval_return_mean"],
                "best_eval_return_mean": best["eval_return_mean"], "best_eval_step": best["step"],
                "reference_mean_return": reference_mean_return(reference)})
    write_json(out / "done.json",
               {"step": step, "final_eval_return_mean": eval_rows[-1]["eval_return_mean"],
                "steps_per_second_this_session": round(sps, 1)})
    return {"out": out, "step": step, "finished": True, "eval": eval_rows, "sps": sps}


# ============================================================================================
# CLI
# ============================================================================================


def main(argv: list[str] | None = None) -> int:
    """``python -m regq_agent.ddpg [export|fig6] ...``; returns the exit status."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args and args[0] == "export":
        from regq_agent.ddpg_export import export_main

        return export_main(args[1:])
    if args and args[0] == "fig6":
        from regq_agent.fig6 import fig6_main

        return fig6_main(args[1:])
    cfg = parse_config(args)
    result = train(cfg, command=shlex.join(["python", "-m", "regq_agent.ddpg", *args]))
    if not result["finished"]:
        print(f"stopped at step {result['step']} (--stop-after); last checkpoint at step "
              f"{result['eval'][-1]['step']}; continue with --resume")
    else:
        last = result["eval"][-1]
        print(f"done: {result['step']} steps, final eval return {last['eval_return_mean']:.1f}"
              f" +- {last['eval_return_std']:.1f}; {result['sps']:.0f} env steps/s; "
              f"outputs in {result['out']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
