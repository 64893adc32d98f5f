"""Residual RL on a frozen actor: ``a = clip(pi_0(x) + bound * delta(x), -1, 1)``.

After Silver, Allen, Tenenbaum and Kaelbling, "Residual Policy Learning", 2018, and Ankile et
al., "From Imitation to Refinement: Residual RL for Precise Assembly", 2025 (ResFiT, a residual
on a frozen behaviour-cloning policy). ``pi_0`` is the pretrained (BC) actor, frozen;
``delta`` is an actor of the same shape whose last layer starts at zero, so that its
``tanh`` output is exactly 0 and the residual actor's first actions are exactly ``pi_0``'s.
``bound`` caps ``|a - pi_0(x)|`` per action dimension (before the clip to [-1, 1]). The
racing trainer learns ``delta`` with TD3's rules on the executed action
(:data:`regq_agent.peers.RECIPES` ``"residual"``), and the residual actor deploys alone: it
needs no reference at run time.

>>> import torch
>>> from regq_agent.networks import Actor
>>> base = Actor(4, 1, (8,), siamese=False)
>>> res = ResidualActor(base, Actor(4, 1, (8,), siamese=False), bound=0.3)
>>> x = torch.randn(5, 4)
>>> bool(torch.equal(res(x, x), base(x, x)))
True
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from typing import Any

import torch
from torch import Tensor, nn

from regq_agent.networks import Actor
from regq_agent.precision import compute

__all__ = ["ReferenceSlice", "ResidualActor", "is_residual_state"]


def is_residual_state(state: Mapping[str, Any]) -> bool:
    """Whether an actor ``state_dict`` is a :class:`ResidualActor`'s (it has ``delta.*``)."""
    return any(k.startswith("delta.") for k in state)


class ReferenceSlice(nn.Module):
    """The reference's own action as a parameterless base actor: columns ``offset`` to
    ``offset + d`` of the features, where the observation carries it (the racing agent's
    ``residual_base="reference"``, :class:`regq_agent.racing.encoders.ReferenceInState`).

    ``forward(feat (B, F), prev_feat (B, F)) -> (B, d)``, clipped to [-1, 1].
    """

    def __init__(self, feature_dim: int, action_dim: int, offset: int) -> None:
        super().__init__()
        if not 0 <= offset <= feature_dim - action_dim:
            raise ValueError(f"the reference's {action_dim} columns from {offset} do not fit "
                             f"in {feature_dim} features")
        self.feature_dim, self.action_dim, self.offset = feature_dim, action_dim, offset
        self.siamese, self.hidden = False, ()

    def forward(self, feat: Tensor, prev_feat: Tensor) -> Tensor:
        """The reference's action in the features, ``(B, d)``."""
        return feat[:, self.offset:self.offset + self.action_dim].float().clamp(-1.0, 1.0)


class ResidualActor(nn.Module):
    """A frozen ``base`` actor plus a bounded learned residual.

    Args:
        base: the actor to refine, copied and frozen (``requires_grad`` off, eval mode): a
            pretrained actor, or a :class:`ReferenceSlice`.
        delta: the residual network, an :class:`~regq_agent.networks.Actor` with ``base``'s
            input; its last linear layer is set to zero here.
        bound: the largest residual per action dimension, in action units, in (0, 2].

    ``forward(feat (B, F), prev_feat (B, F)) -> (B, d)`` in [-1, 1], as ``Actor``'s. Only
    ``delta``'s parameters take gradients (:meth:`trainable`).
    """

    def __init__(self, base: Actor | ReferenceSlice, delta: Actor, bound: float) -> None:
        super().__init__()
        if isinstance(bound, bool) or not isinstance(bound, int | float) or not (
                math.isfinite(bound) and 0 < bound <= 2):
            raise ValueError(f"residual bound must be a number in (0, 2], got {bound!r}")
        if (delta.feature_dim, delta.action_dim, delta.siamese) != (
                base.feature_dim, base.action_dim, base.siamese):
            raise ValueError("the residual network must read and write what the base actor "
                             f"does: base {(base.feature_dim, base.action_dim, base.siamese)},"
                             f" delta {(delta.feature_dim, delta.action_dim, delta.siamese)}"
                             " (feature_dim, action_dim, siamese)")
        self.base = copy.deepcopy(base).eval().requires_grad_(False)
        self.delta = delta
        last = [m for m in delta.net.modules() if isinstance(m, nn.Linear)][-1]
        with torch.no_grad():
            last.weight.zero_()
            last.bias.zero_()
        self.bound = float(bound)
        self.feature_dim, self.action_dim = base.feature_dim, base.action_dim
        self.siamese, self.hidden = base.siamese, base.hidden

    def train(self, mode: bool = True) -> ResidualActor:
        """Train or eval mode for ``delta``; the frozen base stays in eval mode."""
        super().train(mode)
        self.base.eval()
        return self

    def trainable(self) -> list[nn.Parameter]:
        """The parameters an optimiser may move: ``delta``'s."""
        return list(self.delta.parameters())

    def residual(self, feat: Tensor, prev_feat: Tensor) -> Tensor:
        """``bound * delta(x)``, ``(B, d)``, before the clip."""
        return self.bound * self.delta(feat, prev_feat)

    def mean_abs_residual(self, feat: Tensor, prev_feat: Tensor) -> float:
        """How far the residual has moved: the mean of ``|bound * delta(x)|`` over a batch and
        the action dimensions (0 at the start), in action units."""
        with torch.no_grad():
            return float(self.residual(feat, prev_feat).abs().mean())

    def forward(self, feat: Tensor, prev_feat: Tensor) -> Tensor:
        """``clip(base(x) + bound * delta(x), -1, 1)``, ``(B, d)`` float32."""
        with compute(self, feat):
            with torch.no_grad():
                a0 = self.base(feat, prev_feat)
            out = (a0 + self.residual(feat, prev_feat)).clamp(-1.0, 1.0)
        return out.float()
