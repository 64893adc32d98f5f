"""The learning rules of the peer methods, as plain functions of tensors.

Each rule learns from the same reference labels ``ref(x)`` as the paper's eq. (4)
(:func:`regq_agent.losses.regularised_actor_loss`). With ``peer_recipe="shared"`` every method
also shares the paper's critic (one network, no target network) and only the actor's objective,
or how an action is chosen, differs; with ``"published"`` each method gets the critic and rules
of its paper (:data:`RECIPES`, :func:`recipe`):

* ``dagger``: Ross, Gordon and Bagnell, "A Reduction of Imitation Learning and Structured
  Prediction to No-Regret Online Learning", AISTATS 2011. Supervised regression on the
  aggregated states labelled by the expert; no critic (:func:`dagger_actor_loss`).
* ``td3bc``: Fujimoto and Gu, "A Minimalist Approach to Offline Reinforcement Learning",
  NeurIPS 2021. ``-lambda Q(x, pi) / mean|Q(x, pi)| + mse(pi, ref)``, lambda = 2.5
  (:func:`td3bc_actor_loss`). Published recipe: twin critics with the min target, target
  networks (tau 0.005), target-policy smoothing (noise std 0.2 clipped at 0.5, action units),
  one actor step per 2 critic steps.
* ``qfilter``: Nair, McGrew, Andrychowicz, Zaremba and Abbeel, "Overcoming Exploration in
  Reinforcement Learning with Demonstrations", ICRA 2018. The behaviour-cloning term applies
  only where the critic rates the reference above the actor's action
  (:func:`qfilter_actor_loss`). Published recipe: ``lambda_1 L_RL + lambda_2 L_BC`` with
  lambda_1 = 1e-3 on ``-mean Q`` and lambda_2 = 1 / N_D on the BC sum over the N_D samples
  (a mean here), as OpenAI Baselines' HER with demonstrations sets them
  (``baselines/her/experiment/config.py``: ``prm_loss_weight`` 0.001, ``aux_loss_weight``
  0.0078 = 1 / 128 for ``demo_batch_size`` 128; ``baselines/her/ddpg.py`` sums the filtered
  squared errors over the demonstration part of the batch), and DDPG target networks (tau
  0.05: that code's polyak 0.95; the paper does not state it). Left out: that code's action
  penalty ``lambda_1 * action_l2 * mean (pi / max_u)^2`` (weight 1e-3 against the BC term's 1).
* ``ibrl``: Hu, Mirchandani and Sadigh, "Imitation Bootstrapped Reinforcement Learning",
  RSS 2024. A frozen imitation actor proposes an action beside the RL actor; the critic's
  argmax picks between them for acting and for the TD target (:func:`ibrl_select`); the RL
  actor maximises Q alone. Published recipe (their code's critic for image observations, which
  ours are: twin critics, the min of both in the TD target, in the choice and in the actor's
  objective), target networks (tau 0.01), target-policy smoothing (std 0.1 clipped at 0.3) and
  exploration noise of std 0.1 on the actor's action while collecting data. The config's
  ``ibrl_critics`` (default 2) sets the ensemble's size: 5 or 10 is their code's critic for
  state observations, the TD target's min over a random pair of members and the actor
  maximising the min over all of them.
* ``residual``: Silver, Allen, Tenenbaum and Kaelbling, "Residual Policy Learning", 2018, on a
  frozen BC actor as in Ankile et al. 2025 (ResFiT): ``a = clip(pi_BC(x) + delta(x))`` with a
  bounded residual whose last layer starts at zero (:class:`regq_agent.residual.ResidualActor`);
  ``delta`` maximises Q alone, the labels are not read after pretraining. Published recipe:
  TD3's (Fujimoto, van Hoof and Meger 2018), on the executed action: twin critics with the
  min target, target networks (tau 0.005), target-policy smoothing (std 0.2 clipped at 0.5),
  one actor step per 2 critic steps and exploration noise of std 0.1 while collecting data.
* ``sac``: Haarnoja et al., "Soft Actor-Critic", ICML 2018 (:mod:`regq_agent.sac`): from
  scratch (no pretraining), on reward alone (the labels are never read). Recipe:
  Stable-Baselines3's defaults: twin critics with the min in the target and the actor's
  objective, target critics (tau 0.005), no target actor, the entropy temperature learned
  towards ``-d`` from 1.0, Adam lr 3e-4 for all three, gamma 0.99 per step, one critic, actor
  and temperature step per sample collected, and actions drawn from the policy while
  collecting. Always this recipe (``peer_recipe`` does not apply).

Shapes: ``B`` batch, ``d`` action dimensions; ``q_*`` are ``(B,)``, actions ``(B, d)``.

>>> import torch
>>> pi, ref = torch.tensor([[0.5]]), torch.tensor([[0.0]])
>>> dagger_actor_loss(pi, ref).item()
0.25
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch
from torch import Tensor

from regq_agent.losses import l2_distance

__all__ = ["CRITIC_TARGETS", "METHODS", "PEER_RECIPES", "RECIPES", "VARIANTS", "Recipe",
           "dagger_actor_loss", "ibrl_select", "pair_min", "qfilter_actor_loss", "recipe",
           "smoothed_action", "td3bc_actor_loss"]

#: The learning rules a racing run can use (``--method``); ``regq`` is the paper's eq. (4).
METHODS = ("regq", "dagger", "td3bc", "qfilter", "ibrl", "residual", "sac")
#: ``peer_recipe``: each method's published critic and rules, or the paper's critic for all.
PEER_RECIPES = ("published", "shared")
#: How an ensemble's TD target is formed: ``single`` (member k's own Q at the next state, the
#: paper with one critic), ``min_pair`` (the min over a random pair of members, shared by all).
CRITIC_TARGETS = ("single", "min_pair")
#: Named flag sets of the comparison runner: ``regq`` with the stronger critic of issue 24 part 4
#: (5 s horizon, 5-step returns, LayerNorm, twin critics with the min-pair target).
VARIANTS: dict[str, dict[str, object]] = {
    "regq_critic": {"method": "regq", "horizon_s": 5.0, "n_step": 5, "critic_layer_norm": True,
                    "critic_ensemble": 2, "critic_target": "min_pair"},
}


@dataclass(frozen=True)
class Recipe:
    """The critic and update rules a method trains with (see :func:`recipe`).

    ``tau`` 1 means no target networks: the TD target reads the critic and the acting actor
    themselves, as the paper's Algorithm 1 does.
    """

    ensemble: int = 1  #: critics trained on the same targets
    target: str = "single"  #: one of CRITIC_TARGETS
    tau: float = 1.0  #: soft update of the target critic and actor per critic step
    policy_noise: float = 0.0  #: target-policy smoothing noise std, action units
    noise_clip: float = 0.0  #: its clip, action units
    actor_every: int = 1  #: critic steps per actor step (TD3's policy delay)
    explore_std: float = 0.0  #: Gaussian noise std on the acting actor's actions in the rounds
    actor_q: str = "first"  #: which Q the actor climbs: ``first`` member, ``mean`` or ``min``
    rl_weight: float = 1.0  #: weight of ``-mean Q`` in the actor loss (Q-filter's lambda_1)
    bc_weight: float | None = None  #: Q-filter's BC weight on a mean (``None``: alpha)
    boundary: bool = True  #: the paper's boundary samples, where the config has them on
    stochastic: bool = False  #: SAC: a Gaussian actor, sampled while collecting, entropy terms
    lr: float | None = None  #: Adam lr of every network (``None``: the config's)
    gamma: float | None = None  #: discount per env step (``None``: the config's)
    updates_per_sample: float | None = None  #: steps per sample (``None``: the config's counts)


#: The published recipes (the module docstring gives each one's source). None has the paper's
#: boundary samples Q(x, +-1) = 0, which are regq's own critic rule.
RECIPES: dict[str, Recipe] = {
    "td3bc": Recipe(ensemble=2, target="min_pair", tau=0.005, policy_noise=0.2, noise_clip=0.5,
                    actor_every=2, boundary=False),
    "ibrl": Recipe(ensemble=2, target="min_pair", tau=0.01, policy_noise=0.1, noise_clip=0.3,
                   explore_std=0.1, actor_q="min", boundary=False),
    "qfilter": Recipe(tau=0.05, rl_weight=1e-3, bc_weight=1.0, boundary=False),
    "residual": Recipe(ensemble=2, target="min_pair", tau=0.005, policy_noise=0.2,
                       noise_clip=0.5, actor_every=2, explore_std=0.1, boundary=False),
    "sac": Recipe(ensemble=2, target="min_pair", tau=0.005, actor_q="min", boundary=False,
                  stochastic=True, lr=3e-4, gamma=0.99, updates_per_sample=1.0),
}


def recipe(method: str, peer_recipe: str, ensemble: int = 1, target: str = "single",
           ibrl_critics: int = 2) -> Recipe:
    """The recipe of ``method``: its published one (``peer_recipe="published"``, for td3bc,
    ibrl, qfilter and residual; ibrl with ``ibrl_critics`` critics; sac always), else the
    paper's critic with the run's ``critic_ensemble`` and ``critic_target`` (regq and dagger
    always; ``"shared"``: every method but sac)."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if peer_recipe not in PEER_RECIPES:
        raise ValueError(f"peer_recipe must be one of {PEER_RECIPES}, got {peer_recipe!r}")
    if isinstance(ibrl_critics, bool) or not isinstance(ibrl_critics, int) or ibrl_critics < 2:
        raise ValueError(f"ibrl_critics must be an int >= 2, got {ibrl_critics!r}")
    if method == "sac":  # a stochastic actor on reward alone: only its own recipe fits
        return RECIPES["sac"]
    if peer_recipe == "published" and method == "ibrl":
        return replace(RECIPES["ibrl"], ensemble=ibrl_critics)
    if peer_recipe == "published" and method in RECIPES:
        return RECIPES[method]
    return Recipe(ensemble=ensemble, target=target,
                  actor_q="mean" if ensemble > 1 else "first")


def pair_min(q: Tensor, gen: torch.Generator | None = None) -> Tensor:
    """The min over a random pair of ensemble members, ``q (E, B) -> (B,)`` (REDQ, IBRL): one
    pair drawn per call (per batch) from ``gen``; with E = 2 the min of both (TD3)."""
    if q.ndim != 2 or q.shape[0] < 2:
        raise ValueError(f"q must have shape (E, B) with E >= 2, got {tuple(q.shape)}")
    pair = torch.randperm(q.shape[0], generator=gen)[:2].to(q.device)
    return q[pair].amin(0)


def smoothed_action(action: Tensor, std: float, clip: float,
                    gen: torch.Generator | None = None) -> Tensor:
    """TD3's target-policy smoothing: ``clip(action + clip(N(0, std^2), -clip, clip), -1, 1)``
    per element, ``(B, d)``; ``std`` 0 returns ``action``."""
    if std < 0 or clip < 0:
        raise ValueError(f"std and clip must be >= 0, got {std}, {clip}")
    if std == 0:
        return action
    noise = torch.randn(action.shape, generator=gen).to(action.device) * std
    return (action + noise.clamp(-clip, clip)).clamp(-1.0, 1.0)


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
                       bc_weight: float, rl_weight: float = 1.0) -> Tensor:
    """BC + Q-filter: ``-rl_weight mean Q(x, pi) + bc_weight * mean(1[Q(x, ref) > Q(x, pi)]
    ||pi - ref||^2)``; Nair et al.'s weights are ``rl_weight`` 1e-3 (lambda_1) and
    ``bc_weight`` 1 (lambda_2 = 1 / N_D on their sum over the batch).

    The filter is a constant mask (no gradient through it). Scalar to minimise.
    """
    _check(q_pi, pi, ref)
    _check(q_ref, pi)
    if bc_weight < 0 or rl_weight < 0:
        raise ValueError(f"bc_weight and rl_weight must be >= 0, got {bc_weight}, {rl_weight}")
    mask = (q_ref.detach() > q_pi.detach()).to(pi.dtype)
    return -rl_weight * q_pi.mean() + bc_weight * (mask * l2_distance(pi, ref)).mean()


def ibrl_select(q_rl: Tensor, q_il: Tensor, a_rl: Tensor, a_il: Tensor) -> tuple[Tensor, Tensor]:
    """IBRL's action choice: per sample the proposal with the larger Q (the RL actor's on ties).

    Returns the chosen actions ``(B, d)`` and the mask ``(B,)`` (bool) of samples where the
    imitation actor's proposal won.
    """
    _check(q_rl, a_rl, a_il)
    _check(q_il, a_rl)
    il_wins = q_il > q_rl
    return torch.where(il_wins[:, None], a_il, a_rl), il_wins
