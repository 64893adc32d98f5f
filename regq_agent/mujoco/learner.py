"""Regularised DDPG's run state and acting: :class:`Learner` holds the networks, optimiser,
exploration noise, RNGs, replay, observation normaliser and counters of a run (and saves them in
one checkpoint dict); :class:`Rollout` steps the training env with the exploring actor.
:func:`regq_agent.mujoco.ddpg.train` drives both."""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import Tensor, nn

from regq_agent.buffer import TransitionBuffer
from regq_agent.mujoco.config import DDPGConfig
from regq_agent.mujoco.env import LiveActor, RunningMeanStd
from regq_agent.mujoco.fastgrad import FastDDPGUpdate
from regq_agent.mujoco.fastgrad import supports as fast_update_supports
from regq_agent.networks import MLPActor, MLPCritic

__all__ = ["Learner", "Rollout"]

_TRANSITION = ("obs", "action", "ref_action", "reward", "next_obs", "done")



def _param_noise_(actor: nn.Module, source: nn.Module, stddev: float,
                  generator: torch.Generator) -> None:
    """``actor <- source + N(0, stddev^2)`` on every parameter except LayerNorm's (Baselines)."""
    with torch.no_grad():
        for (name, p), q in zip(actor.named_parameters(), source.parameters(), strict=True):
            p.copy_(q)
            owner = actor.get_submodule(name.rsplit(".", 1)[0]) if "." in name else actor
            if not isinstance(owner, nn.LayerNorm):
                p.add_(torch.randn(p.shape, generator=generator), alpha=stddev)


class Learner:
    """Everything a run trains and counts, in checkpoint order; :meth:`state_dict` saves it.

    Args:
        cfg: the settings.
        obs_dim: ``O``, the flattened observation size.
        act_dim: ``d``; actions are handled in ``[-1, 1]`` (``normalised``) and mapped to
            ``[low, high]`` (``(d,)`` float64, the env's bounds) only when stepping the env.
        autograd_update: the update class used where ``FastDDPGUpdate`` does not apply (or
            ``--no-fast-update``): :class:`regq_agent.mujoco.ddpg.AutogradDDPGUpdate`.
    """

    def __init__(self, cfg: DDPGConfig, obs_dim: int, act_dim: int, low: np.ndarray,
                 high: np.ndarray, autograd_update: type) -> None:
        self.cfg, self.low, self.high = cfg, low, high
        # ---- networks; one Adam steps actor and critic together (see ddpg's update) ----
        torch.manual_seed(cfg.seed)
        self.actor = MLPActor(obs_dim, act_dim, cfg.hidden, cfg.layer_norm)
        self.critic = MLPCritic(obs_dim, act_dim, cfg.hidden, cfg.layer_norm,
                                cfg.critic_action_layer)
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_target = copy.deepcopy(self.critic)
        self.behaviour = copy.deepcopy(self.actor)  # the perturbed actor that explores
        self.adapt_actor = copy.deepcopy(self.actor)  # scratch copy for the noise adaptation
        for net in (self.actor_target, self.critic_target, self.behaviour, self.adapt_actor):
            net.requires_grad_(False)
        kernels = [layer.weight for layer in self.critic.layers]
        rest = [p for p in self.critic.parameters() if all(p is not k for k in kernels)]
        self.optimizer = torch.optim.Adam([
            {"params": list(self.actor.parameters()), "lr": cfg.actor_lr},
            # Adam weight decay adds l2 * W to the gradient, i.e. a 0.5 * l2 * ||W||^2 loss
            # term: exactly Baselines' tf l2_regularizer(critic_l2_reg) on the hidden kernels.
            {"params": kernels, "lr": cfg.critic_lr, "weight_decay": cfg.critic_l2_reg},
            {"params": rest, "lr": cfg.critic_lr},
        ], fused=True)
        nets = (self.actor, self.critic, self.actor_target, self.critic_target, self.optimizer,
                cfg.gamma, cfg.tau)
        self.update = (FastDDPGUpdate(*nets)
                       if cfg.fast_update and fast_update_supports(self.actor, self.critic)
                       else autograd_update(*nets))

        # ---- exploration noise, RNGs, replay, observation normaliser, counters ----
        self.noise_kind, _, scale = cfg.noise.partition("_")
        self.sigma = float(scale) if self.noise_kind != "none" else 0.0
        self.param_noise_stddev = self.sigma  # adapted during training (adaptive-param only)
        self.ou_state = np.zeros(act_dim)
        self.gen = torch.Generator().manual_seed(cfg.seed)  # replay sampling, parameter noise
        self.rng = np.random.default_rng(cfg.seed)  # action noise
        self.replay = TransitionBuffer(cfg.buffer_size, obs_dim, act_dim)
        self.rms = RunningMeanStd(obs_dim)
        self.clip = cfg.obs_clip if cfg.normalize_observations else float("inf")
        # float32 copies of rms, updated in place and shared by numpy (acting) and torch
        self.obs_mean = np.zeros(obs_dim, np.float32)
        self.obs_std = np.ones(obs_dim, np.float32)
        self._mean_t, self._std_t = torch.from_numpy(self.obs_mean), torch.from_numpy(self.obs_std)
        # numpy views of the torch actors, for acting in the env (see LiveActor)
        self.live_actor = LiveActor(self.actor, self.obs_mean, self.obs_std, self.clip, low, high)
        self.live_behaviour = LiveActor(self.behaviour, self.obs_mean, self.obs_std, self.clip,
                                        low, high)
        self.step = self.updates_done = self.n_episodes = 0
        self.eval_rows: list[dict[str, Any]] = []
        self.train_returns: list[float] = []
        self.wall_before = 0.0  # wall-clock of earlier sessions, s

    # ---- observations ----
    def normalise(self, x: Tensor) -> Tensor:
        """``(B, O)`` raw observations -> normalised and clipped."""
        return ((x - self._mean_t) / self._std_t).clamp_(-self.clip, self.clip)

    def sync_normaliser(self) -> None:
        """Copy the running statistics into the arrays the actors read."""
        if self.cfg.normalize_observations:
            self.obs_mean[:] = self.rms.mean
            self.obs_std[:] = self.rms.std

    # ---- exploration ----
    def perturb(self) -> None:
        """A new parameter-noise perturbation of the behaviour actor."""
        _param_noise_(self.behaviour, self.actor, self.param_noise_stddev, self.gen)

    def episode_start(self) -> None:
        """Reset the OU state; a new perturbation per episode under parameter noise."""
        self.ou_state[:] = 0.0
        if self.noise_kind == "adaptive-param":
            self.perturb()

    def explore(self, obs: np.ndarray) -> np.ndarray:
        """The exploring action ``(d,)`` in ``[-1, 1]`` for a raw observation ``(O,)``."""
        acting = self.live_behaviour if self.noise_kind == "adaptive-param" else self.live_actor
        u = acting.normalised_action(obs)
        if self.noise_kind == "normal":
            u = np.clip(u + self.sigma * self.rng.standard_normal(u.shape[0]), -1.0, 1.0)
        elif self.noise_kind == "ou":  # Baselines OU: theta 0.15, dt 1e-2, mu 0
            self.ou_state += (-0.15 * self.ou_state * 1e-2
                              + self.sigma * 0.1 * self.rng.standard_normal(u.shape[0]))
            u = np.clip(u + self.ou_state, -1.0, 1.0)
        return u

    def _adapt_noise(self, obs: Tensor) -> None:
        # Baselines AdaptiveParamNoiseSpec: scale by 1.01 towards an action distance of sigma
        _param_noise_(self.adapt_actor, self.actor, self.param_noise_stddev, self.gen)
        with torch.no_grad():
            distance = (self.actor(obs) - self.adapt_actor(obs)).pow(2).mean().sqrt().item()
        self.param_noise_stddev *= 1 / 1.01 if distance > self.sigma else 1.01

    # ---- training ----
    def learn(self, alpha: float) -> dict[str, float] | None:
        """The updates owed at the current env step (``train_steps / rollout_steps`` per step);
        returns the last update's losses, or ``None`` if none was owed.

        The replay does not change while training, so the phase's batches are drawn (and
        normalised) at once: the same uniform sampling without per-update overhead.
        """
        cfg, bs = self.cfg, self.cfg.batch_size
        n_updates = self.step * cfg.train_steps // cfg.rollout_steps - self.updates_done
        if n_updates <= 0:
            return None
        block = self.replay.sample(n_updates * bs, self.gen)
        all_obs, all_next = self.normalise(block.obs), self.normalise(block.next_obs)
        for k in range(n_updates):
            rows = slice(k * bs, (k + 1) * bs)
            losses = self.update(all_obs[rows], block.action[rows], block.ref_action[rows],
                                 block.reward[rows], all_next[rows], block.done[rows], alpha,
                                 losses=k == n_updates - 1)  # only the last one is logged
            if self.noise_kind == "adaptive-param" and \
                    (self.updates_done + k) % cfg.param_noise_adaption_interval == 0:
                self._adapt_noise(all_obs[rows])
        self.updates_done += n_updates
        return {"losses/critic": losses["critic_loss"].item(),
                "losses/actor_q": -losses["q_pi"].item(), "losses/reg": losses["reg"].item()}

    # ---- checkpoint ----
    _NETS = ("actor", "critic", "actor_target", "critic_target")

    def state_dict(self, wall_s: float) -> dict[str, Any]:
        """Everything needed to continue, ``wall_s`` = wall-clock so far (all sessions)."""
        return {
            "step": self.step, "updates_done": self.updates_done, "n_episodes": self.n_episodes,
            **{k: getattr(self, k).state_dict() for k in self._NETS},
            "optimizer": self.optimizer.state_dict(), "replay": self.replay.state_dict(),
            "rms": self.rms.state_dict(),
            "rng": {"torch_gen": self.gen.get_state(), "torch_global": torch.get_rng_state(),
                    "numpy": self.rng.bit_generator.state},
            "param_noise_stddev": self.param_noise_stddev,
            "ou_state": torch.from_numpy(self.ou_state),
            "eval_rows": self.eval_rows, "train_returns": self.train_returns, "wall_s": wall_s,
            "config": dataclasses.asdict(self.cfg), "obs_dim": self.actor.obs_dim,
            "act_dim": self.actor.act_dim, "action_low": torch.from_numpy(self.low),
            "action_high": torch.from_numpy(self.high),
        }

    def load_state_dict(self, ck: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output (``--resume``)."""
        for key in self._NETS:
            getattr(self, key).load_state_dict(ck[key])
        self.optimizer.load_state_dict(ck["optimizer"])
        self.replay.load_state_dict(ck["replay"])
        self.rms.load_state_dict(ck["rms"])
        self.gen.set_state(ck["rng"]["torch_gen"])
        torch.set_rng_state(ck["rng"]["torch_global"])
        self.rng.bit_generator.state = ck["rng"]["numpy"]
        self.param_noise_stddev = float(ck["param_noise_stddev"])
        self.ou_state = ck["ou_state"].numpy().copy()
        self.step, self.updates_done = ck["step"], ck["updates_done"]
        self.n_episodes, self.eval_rows = ck["n_episodes"], ck["eval_rows"]
        self.train_returns, self.wall_before = ck["train_returns"], ck["wall_s"]




class Rollout:
    """The training env's running episode; :meth:`collect` steps it with the exploring actor.

    Actions are scaled from ``[-1, 1]`` to the env's bounds per dimension; reference actions
    are scaled back the same way (zeros where there is no reference).
    """

    def __init__(self, env: gym.Env, learner: Learner, labelled: bool, seed: int) -> None:
        self.env, self.learner, self.labelled = env, learner, labelled
        self.mid = (learner.high + learner.low) / 2
        self.half = (learner.high - learner.low) / 2
        n, o, d = learner.cfg.rollout_steps, learner.actor.obs_dim, learner.actor.act_dim
        self.chunk = {k: np.zeros((n, o) if k in ("obs", "next_obs") else (n, d), np.float32)
                      for k in ("obs", "action", "ref_action", "next_obs")}
        self.chunk.update(reward=np.zeros(n, np.float32), done=np.zeros(n, np.float32))
        # a resumed run starts a fresh episode: MuJoCo state is not checkpointed, all else is
        obs, info = env.reset(seed=seed)
        self._observe(obs, info)
        self.episode_return = 0.0

    def _observe(self, obs: Any, info: dict[str, Any]) -> None:
        self.obs = np.asarray(obs, dtype=np.float32)
        self.ref = ((info["reference_action"] - self.mid) / self.half if self.labelled
                    else np.zeros_like(self.mid))

    def collect(self, until: int) -> None:
        """Step until ``learner.step == until``, then put the transitions in the replay and
        update the observation statistics."""
        lr, c, n = self.learner, self.chunk, 0
        while lr.step < until:
            u = lr.explore(self.obs)
            next_obs, reward, terminated, truncated, info = self.env.step(self.mid + u * self.half)
            c["obs"][n], c["action"][n], c["ref_action"][n] = self.obs, u, self.ref
            c["reward"][n], c["next_obs"][n] = reward, next_obs
            c["done"][n] = terminated  # a time-limit truncation still bootstraps
            n += 1
            lr.step += 1
            self.episode_return += float(reward)
            if terminated or truncated:
                lr.train_returns.append(self.episode_return)
                lr.n_episodes += 1
                self.episode_return = 0.0
                next_obs, info = self.env.reset()
                lr.episode_start()
            self._observe(next_obs, info)
        if n:
            lr.replay.extend(*(c[k][:n] for k in _TRANSITION))
            if lr.cfg.normalize_observations:
                lr.rms.update(c["obs"][:n])
                lr.sync_normaliser()
