"""The learning rules of the peer methods, as plain functions of tensors.

Each rule learns from the same reference labels ``ref(x)`` and the same critic as the paper's
eq. (4) (:func:`regq_agent.losses.regularised_actor_loss`); only the actor's objective, or how
an action is chosen, differs:

* ``dagger``: Ross, Gordon and Bagnell, "A Reduction of Imitation Learning and Structured
  Prediction to No-Regret Online Learning", AISTATS 2011. Supervised regression on the
  aggregated states labelled by the expert; no critic (:func:`dagger_actor_loss`).
* ``td3bc``: Fujimoto and Gu, "A Minimalist Approach to Offline Reinforcement Learning",
  NeurIPS 2021. ``-lambda Q(x, pi) / mean|Q(x, pi)| + mse(pi, ref)``, lambda = 2.5
  (:func:`td3bc_actor_loss`).
* ``qfilter``: Nair, McGrew, Andrychowicz, Zaremba and Abbeel, "Overcoming Exploration in
  Reinforcement Learning with Demonstrations", ICRA 2018. The behaviour-cloning term applies
  only where the critic rates the reference above the actor's action
  (:func:`qfilter_actor_loss`).
* ``ibrl``: Hu, Mirchandani and Sadigh, "Imitation Bootstrapped Reinforcement Learning",
  RSS 2024. A frozen imitation actor proposes an action beside the RL actor; the critic's
  argmax picks between them for acting and for the TD target (:func:`ibrl_select`); the RL
  actor maximises Q alone.

Shapes: ``B`` batch, ``d`` action dimensions; ``q_*`` are ``(B,)``, actions ``(B, d)``.

>>> import torch
>>> pi, ref = torch.tensor([[0.5]]), torch.tensor([[0.0]])
>>> dagger_actor_loss(pi, ref).item()
0.25
"""

from __future__ import annotations

import torch
from torch import Tensor

from regq_agent.losses import l2_distance

__all__ = ["METHODS", "dagger_actor_loss", "ibrl_select", "qfilter_actor_loss",
           "td3bc_actor_loss"]

#: The learning rules a racing run can use (``--method``); ``regq`` is the paper's eq. (4).
METHODS = ("regq", "dagger", "td3bc", "qfilter", "ibrl")


def _check(q: Tensor | None, pi: Tensor, ref: Tensor | None = None) -> None:
    if pi.ndim != 2:
        raise ValueError(f"pi must have shape (B, d), got {tuple(pi.shape)}")
    if ref is not None and ref.shape != pi.shape:
        raise ValueError(f"ref has shape {tuple(ref.shape)}, pi {tuple(pi.shape)}; must match")
    if q is not None and q.shape != pi.shape[:1]:
        raise ValueError(f"Q values must have shape ({pi.shape[0]},), got {tuple(q.shape)}")


def dagger_actor_loss(pi: Tensor, ref: Tensor, distance: Tensor | None = None) -> Tensor:
    """DAgger's regression loss: the batch mean of ``distance`` (per sample, ``(B,)``;
    default the squared L2 distance ``||pi - ref||^2``). Scalar to minimise."""
    _check(None, pi, ref)
    d = l2_distance(pi, ref) if distance is None else distance
    if d.shape != pi.shape[:1]:
        raise ValueError(f"distance must have shape ({pi.shape[0]},), got {tuple(d.shape)}")
    return d.mean()


def td3bc_actor_loss(q_pi: Tensor, pi: Tensor, ref: Tensor, lam: float = 2.5) -> Tensor:
    """TD3+BC's actor loss: ``-(lam / mean|Q(x, pi)|) mean Q(x, pi) + mean (pi - ref)^2``.

    The normaliser ``mean|Q|`` is a constant (detached), as in Fujimoto and Gu (2021); the
    squared error is averaged over batch and action dimensions (``F.mse_loss``). Scalar.
    """
    _check(q_pi, pi, ref)
    if lam < 0:
        raise ValueError(f"lambda must be >= 0, got {lam}")
    scale = lam / q_pi.detach().abs().mean().clamp_min(1e-8)
    return -scale * q_pi.mean() + torch.nn.functional.mse_loss(pi, ref)


def qfilter_actor_loss(q_pi: Tensor, q_ref: Tensor, pi: Tensor, ref: Tensor,
                       bc_weight: float) -> Tensor:
    """BC + Q-filter: ``-mean Q(x, pi) + bc_weight * mean(1[Q(x, ref) > Q(x, pi)] ||pi - ref||^2)``.

    The filter is a constant mask (no gradient through it). Scalar to minimise.
    """
    _check(q_pi, pi, ref)
    _check(q_ref, pi)
    if bc_weight < 0:
        raise ValueError(f"bc_weight must be >= 0, got {bc_weight}")
    mask = (q_ref.detach() > q_pi.detach()).to(pi.dtype)
    return -q_pi.mean() + bc_weight * (mask * l2_distance(pi, ref)).mean()


def ibrl_select(q_rl: Tensor, q_il: Tensor, a_rl: Tensor, a_il: Tensor) -> tuple[Tensor, Tensor]:
    """IBRL's action choice: per sample the proposal with the larger Q (the RL actor's on ties).

    Returns the chosen actions ``(B, d)`` and the mask ``(B,)`` (bool) of samples where the
    imitation actor's proposal won.
    """
    _check(q_rl, a_rl, a_il)
    _check(q_il, a_rl)
    il_wins = q_il > q_rl
    return torch.where(il_wins[:, None], a_il, a_rl), il_wins
