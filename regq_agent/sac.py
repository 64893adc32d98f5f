"""Soft actor-critic's rules as plain functions of tensors, and its squashed Gaussian actor.

Haarnoja, Zhou, Abbeel and Levine, "Soft Actor-Critic: Off-Policy Maximum Entropy Deep
Reinforcement Learning with a Stochastic Actor", ICML 2018, with the automatic temperature of
Haarnoja et al., "Soft Actor-Critic Algorithms and Applications", 2018 (target entropy
``-d``), as Stable-Baselines3 has them: twin critics with the min of both in the TD target and
in the actor's objective, target critics moved by ``tau`` after every critic step, no target
actor, ``log sigma`` clamped to [-20, 2], the temperature learned in log space from 1.0.

The racing trainer runs them as method ``sac`` (:mod:`regq_agent.racing.updates`,
:data:`regq_agent.peers.RECIPES`): SAC from scratch, on reward alone.

Shapes: ``B`` batch, ``d`` action dimensions; Q values ``(B,)``, actions ``(B, d)``.

>>> import torch
>>> actor = GaussianActor(4, 2, (8,))
>>> x = torch.randn(3, 4)
>>> a, logp = actor.sample(x, x, torch.zeros(3, 2))
>>> bool(torch.equal(a, actor(x, x))), tuple(logp.shape)
(True, (3,))
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import torch
from torch import Tensor, nn
from torch.nn import functional as F

from regq_agent.networks import _check_dims, _check_input, _check_widths, _mlp
from regq_agent.precision import compute

__all__ = ["LOG_STD_RANGE", "GaussianActor", "Temperature", "is_gaussian_state",
           "sac_actor_loss", "sac_target", "squashed_log_prob", "temperature_loss"]

#: The clamp of ``log sigma`` (Stable-Baselines3's ``LOG_STD_MIN``, ``LOG_STD_MAX``).
LOG_STD_RANGE = (-20.0, 2.0)


def is_gaussian_state(state: Mapping[str, Any]) -> bool:
    """Whether an actor ``state_dict`` is a :class:`GaussianActor`'s (it has
    ``log_std_range``)."""
    return "log_std_range" in state


def squashed_log_prob(u: Tensor, eps: Tensor, log_std: Tensor) -> Tensor:
    """``log pi(tanh(u))`` for ``u = mu + sigma * eps``, ``(B,)``: the Gaussian's log density
    of ``u`` minus ``sum log(1 - tanh(u)^2)``, the latter as ``2 (log 2 - u - softplus(-2u))``
    (exact and stable where ``tanh`` saturates)."""
    gauss = -0.5 * eps.pow(2) - log_std - 0.5 * math.log(2 * math.pi)
    squash = 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))
    return (gauss - squash).sum(-1)


class GaussianActor(nn.Module):
    """SAC's actor: an MLP to the mean and ``log sigma`` of a Gaussian, squashed by ``tanh``.

    Args:
        feature_dim: ``F``, one step's features.
        action_dim: ``d``.
        hidden: the hidden widths.
        siamese: read the previous step's features beside the current ones.
        layer_norm: a ``LayerNorm`` after each hidden layer, before its ReLU.

    ``forward(feat (B, F), prev_feat (B, F)) -> (B, d)``: the deterministic action
    ``tanh(mu)``, in (-1, 1), as :class:`~regq_agent.networks.Actor`'s forward is (the
    evaluation set and the curve points drive it); :meth:`sample` draws from the policy.
    """

    def __init__(self, feature_dim: int, action_dim: int, hidden: Sequence[int],
                 siamese: bool = False, layer_norm: bool = False) -> None:
        super().__init__()
        _check_dims(feature_dim, action_dim)
        self.feature_dim, self.action_dim, self.siamese = feature_dim, action_dim, siamese
        self.hidden = _check_widths(hidden)
        self.net = _mlp((2 if siamese else 1) * feature_dim, self.hidden, 2 * action_dim,
                        layer_norm)
        self.register_buffer("log_std_range", torch.tensor(LOG_STD_RANGE))

    def gaussian(self, feat: Tensor, prev_feat: Tensor) -> tuple[Tensor, Tensor]:
        """The mean and clamped ``log sigma`` before the squash, each ``(B, d)`` float32."""
        _check_input("feat", feat, self.feature_dim)
        _check_input("prev_feat", prev_feat, self.feature_dim, feat.shape[0])
        x = torch.cat([feat, prev_feat], dim=1) if self.siamese else feat
        with compute(self, feat):
            out = self.net(x).float()
        mu, log_std = out.chunk(2, dim=-1)
        return mu, log_std.clamp(*LOG_STD_RANGE)

    def forward(self, feat: Tensor, prev_feat: Tensor) -> Tensor:
        """The deterministic action ``tanh(mu)``, ``(B, d)``."""
        return torch.tanh(self.gaussian(feat, prev_feat)[0])

    def sample(self, feat: Tensor, prev_feat: Tensor, eps: Tensor) -> tuple[Tensor, Tensor]:
        """A reparameterised draw ``tanh(mu + sigma * eps)`` for standard normal ``eps``
        ``(B, d)``, and its log-probability ``(B,)``; gradients flow through both."""
        mu, log_std = self.gaussian(feat, prev_feat)
        if eps.shape != mu.shape:
            raise ValueError(f"eps must have shape {tuple(mu.shape)}, got {tuple(eps.shape)}")
        u = mu + log_std.exp() * eps.to(mu.device)
        return torch.tanh(u), squashed_log_prob(u, eps.to(mu.device), log_std)

    def act(self, feat: Tensor, prev_feat: Tensor, eps: Tensor) -> Tensor:
        """A draw from the policy, ``(B, d)``, without its log-probability (acting)."""
        mu, log_std = self.gaussian(feat, prev_feat)
        return torch.tanh(mu + log_std.exp() * eps.to(mu.device))


class Temperature(nn.Module):
    """SAC's entropy temperature ``alpha = exp(log_alpha)``, learned towards a target
    entropy (:func:`temperature_loss`)."""

    def __init__(self, initial: float = 1.0) -> None:
        super().__init__()
        if isinstance(initial, bool) or not (isinstance(initial, int | float) and initial > 0):
            raise ValueError(f"the initial temperature must be > 0, got {initial!r}")
        self.log_alpha = nn.Parameter(torch.tensor(math.log(initial)))

    @property
    def alpha(self) -> Tensor:
        """``exp(log_alpha)``, a detached scalar."""
        return self.log_alpha.detach().exp()


def sac_target(reward: Tensor, q_next: Tensor, logp_next: Tensor, alpha: Tensor | float,
               gamma: float, terminated: Tensor) -> Tensor:
    """The soft TD target ``r + gamma (1 - terminated) (Q'(x', a') - alpha log pi(a'|x'))``,
    ``(B,)``, with ``a' ~ pi(x')`` and ``Q'`` the min of the target critics."""
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {gamma}")
    alive = 1.0 - terminated.float()
    return reward + gamma * alive * (q_next - alpha * logp_next)


def sac_actor_loss(q_pi: Tensor, logp: Tensor, alpha: Tensor | float) -> Tensor:
    """``mean(alpha log pi(a|x) - Q(x, a))`` over ``a ~ pi(x)`` (reparameterised), scalar."""
    if q_pi.shape != logp.shape:
        raise ValueError(f"Q and log pi must match, got {tuple(q_pi.shape)}, "
                         f"{tuple(logp.shape)}")
    return (alpha * logp - q_pi).mean()


def temperature_loss(log_alpha: Tensor, logp: Tensor, target_entropy: float) -> Tensor:
    """``-mean(log_alpha (log pi + target_entropy))`` with ``log pi`` a constant, scalar: its
    gradient raises ``alpha`` while the policy's entropy is below the target."""
    return -(log_alpha * (logp.detach() + target_entropy)).mean()
