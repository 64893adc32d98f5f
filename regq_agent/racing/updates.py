"""The update steps of Algorithm 1 (racing): the critic on eq. (6) with the boundary samples of
Sec. III-B, the actor on eqs. (3)-(5), and the regulariser of eq. (4) in the forms the config
names (each form's help in :class:`~regq_agent.racing.config.RacingConfig` says which is the
paper's). ``regq_agent.racing.greedy`` calls them once per epoch.

The critic options beyond the paper (:mod:`regq_agent.critics`: horizon, decision interval,
n-step returns, advantage updating; :mod:`regq_agent.peers`: ensembles, target networks and
the peers' published recipes) go through :func:`update_critic`'s second path; with every option
at its default the paper's path runs, unchanged."""

from __future__ import annotations

import copy
import math
from typing import Any

import torch
from torch import Tensor
from tqdm import tqdm

from regq_agent.critics import (
    CONTROL_DT_S,
    advantage_td_loss,
    n_step_target,
    span_weights,
    step_discount,
)
from regq_agent.losses import (
    boundary_actions,
    boundary_loss,
    boundary_samples_loss,
    critic_td_loss,
    l2_distance,
    per_dimension_boundary_actions,
    regularised_actor_loss,
    relative_l1,
    rho,
    td_target,
)
from regq_agent.networks import Actor, AdvantageCritic, Critic, CriticEnsemble, soft_update
from regq_agent.peers import (
    Recipe,
    dagger_actor_loss,
    pair_min,
    qfilter_actor_loss,
    smoothed_action,
    td3bc_actor_loss,
)
from regq_agent.racing.config import RacingConfig
from regq_agent.racing.data import LabelledDataset
from regq_agent.racing.replay import FeatureBatch, FeatureReplayBuffer
from regq_agent.sac import (
    GaussianActor,
    Temperature,
    sac_actor_loss,
    sac_target,
    temperature_loss,
)

__all__ = ["Targets", "actor_batch", "make_critic", "next_actions", "paper_critic",
           "regulariser_distance", "regulariser_weight", "update_actor",
           "update_critic", "update_sac"]

AnyCritic = Critic | CriticEnsemble | AdvantageCritic


def paper_critic(cfg: RacingConfig) -> bool:
    """Whether the critic update is eq. (6) as the paper has it: one critic, no target
    network, one-step TD with ``gamma``, the Q form."""
    return (cfg.recipe() == Recipe() and cfg.horizon_s is None and cfg.action_repeat == 1
            and cfg.n_step == 1 and cfg.critic_form == "q")


def make_critic(cfg: RacingConfig, action_dim: int) -> AnyCritic:
    """The run's critic: the paper's :class:`Critic`, an :class:`AdvantageCritic`
    (``critic_form``) or a :class:`CriticEnsemble` of the recipe's size; siamese on pixels,
    on one feature vector on the state track."""
    rec = cfg.recipe()
    width, siamese = cfg.feature_width, cfg.obs == "pixels"  # the state track: one vector
    if cfg.critic_form == "advantage":
        return AdvantageCritic(width, action_dim, cfg.critic_hidden, cfg.critic_layer_norm,
                               dt=cfg.action_repeat * CONTROL_DT_S, siamese=siamese)
    members = [Critic(width, action_dim, cfg.critic_hidden, cfg.critic_layer_norm, siamese)
               for _ in range(rec.ensemble)]
    return members[0] if rec.ensemble == 1 else CriticEnsemble(members, rec.actor_q)


class Targets:
    """Target networks (recipes with ``tau < 1``): copies of the critic and the acting actor,
    moved towards them by ``tau`` (the critic every ``actor_every`` critic steps, the actor
    after each actor step). With ``tau`` 1 there are none and the TD target reads the critic
    and the acting actor themselves (the paper)."""

    def __init__(self, critic: AnyCritic, actor: Actor, tau: float) -> None:
        self.tau = tau
        self.critic = copy.deepcopy(critic).requires_grad_(False)
        self.actor = copy.deepcopy(actor).requires_grad_(False)

    def state_dict(self) -> dict[str, Any]:
        """Both networks' state."""
        return {"critic": self.critic.state_dict(), "actor": self.actor.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """From :meth:`state_dict`."""
        self.critic.load_state_dict(state["critic"])
        self.actor.load_state_dict(state["actor"])


def regulariser_distance(cfg: RacingConfig, pi: Tensor, ref: Tensor) -> Tensor:
    """rho of eq. (4), ``(B,)``: eq. (8) (``paper``), squared L2 (``l2``) or eq. (7)."""
    if cfg.rho_form == "l2":
        return l2_distance(pi, ref)
    if cfg.rho_form == "loss7":
        return relative_l1(pi, ref, cfg.supervised_eps)
    return rho(pi, ref, cfg.rho_eps)


def regulariser_weight(cfg: RacingConfig, q_ref: Tensor) -> Tensor:
    """w(x) of eq. (4), ``(B,)``, a constant: Q(x, ref), max(0, Q(x, ref)) or 1."""
    if cfg.weight_form == "constant":
        return torch.ones_like(q_ref)
    q_ref = q_ref.detach()
    return q_ref.clamp(min=0.0) if cfg.weight_form == "clamped" else q_ref


def actor_batch(cfg: RacingConfig, buffer: FeatureReplayBuffer,
                dataset: LabelledDataset | None, gen: torch.Generator) -> FeatureBatch:
    """An actor batch: ``round(actor_dataset_share * batch_size)`` rows from the dataset (with
    the bot's labels as reference and the executed previous action), the rest from the replay.

    Only ``feat``, ``prev_feat``, ``prev_action`` and ``ref_action`` of dataset rows are real;
    their other fields are zeros (the actor loss reads none of them).
    """
    b = (buffer.sample(cfg.batch_size, gen) if cfg.action_repeat == 1 else
         buffer.batch(buffer.sample_decision_slots(cfg.batch_size, cfg.action_repeat, gen)))
    n_data = round(cfg.actor_dataset_share * cfg.batch_size) if dataset is not None else 0
    if n_data == 0:
        return b
    idx = torch.randint(len(dataset.labels), (n_data,), generator=gen)
    prev = dataset.prev[idx]
    rows = {"feat": dataset.feat[idx].float(), "prev_feat": dataset.feat[prev].float(),
            "prev_action": dataset.actions[prev], "ref_action": dataset.labels[idx]}
    keep = cfg.batch_size - n_data
    return FeatureBatch(*(
        torch.cat([getattr(b, f)[:keep], rows[f].to(getattr(b, f).device)])
        if f in rows else torch.cat([getattr(b, f)[:keep],
                                     torch.zeros_like(getattr(b, f)[:n_data])])
        for f in FeatureBatch._fields))


NEXT_ACTION_CHUNK = 4096  # replay rows per batch when the next actions are precomputed


def next_actions(actors: list[Actor], buffer: FeatureReplayBuffer) -> Tensor:
    """``pi(x_{i+1})`` of each actor for every transition slot ``i``, ``(A, capacity, d)``
    (rows of slots without a transition are 0), in batches of ``NEXT_ACTION_CHUNK``."""
    out = torch.zeros(len(actors), buffer.capacity, buffer.action_dim)
    with torch.no_grad():
        for slots in buffer.valid_slots().split(NEXT_ACTION_CHUNK):
            b = buffer.batch(slots)
            for k, actor in enumerate(actors):
                out[k, slots] = actor(b.next_feat, b.next_prev_feat).cpu()
    return out


def update_critic(
    cfg: RacingConfig, critic: AnyCritic, actor: Actor, buffer: FeatureReplayBuffer,
    opt: torch.optim.Optimizer, gen: torch.Generator, steps: int | None = None,
    proposer: Actor | None = None, precompute: bool | None = None,
    targets: Targets | None = None, step0: int = 0, progress: bool = True,
) -> float:
    """``steps`` (N_GD_UPDATE_CRITIC) Adam steps on (6) plus ``boundary_weight`` times the
    boundary samples' Q(x, t) = 0 (``boundary_mode``: the corners t1 = (-1, ..., -1) and
    t2 = (1, ..., 1), or each dimension at -1 and +1 with the others at the stored action);
    returns the mean loss. ``actor`` is the acting
    actor (it gives the TD target's next action). With ``proposer`` (method ``ibrl``) the next
    action is whichever of the two actors' proposals the critic rates higher. Method
    ``dagger`` has no critic: no step is taken and the loss is NaN.

    The actors do not change during these steps, so their next actions can be computed once
    for every stored transition (:func:`next_actions`) instead of once per sampled row:
    ``precompute`` ``None`` does so when the buffer holds fewer transitions than the steps
    sample (``steps * batch_size``); the results agree up to float rounding.

    With any critic option off its paper default (:func:`paper_critic` false) the steps are
    :func:`_update_critic_options`'s; ``targets`` are the recipe's target networks, if any, and
    ``step0`` the critic steps of the round before this call (``schedule`` "online": its policy
    delay counts across calls). ``progress`` shows a progress bar."""
    if cfg.method == "dagger":
        return math.nan
    steps = cfg.n_gd_update_critic if steps is None else steps
    if not paper_critic(cfg):
        return _update_critic_options(cfg, critic, actor, buffer, opt, gen, steps, proposer,
                                      targets, step0, progress)
    boundary = (cfg.boundary_augmentation and cfg.boundary_weight > 0
                and cfg.boundary_mode != "off")
    if precompute is None:
        precompute = len(buffer) < steps * cfg.batch_size
    actors = [actor] if proposer is None else [actor, proposer]
    cached = next_actions(actors, buffer) if precompute and steps > 0 else None
    total = 0.0
    for _ in tqdm(range(steps), desc="critic updates", unit="step", leave=False,
                  disable=not progress):
        slots = buffer.sample_slots(cfg.batch_size, gen)
        b = buffer.batch(slots)
        # ---- TD target r + gamma Q(x', pi(x')), with the next state's previous action = c_i
        with torch.no_grad():
            proposals = (cached[:, slots].to(b.feat.device) if cached is not None else
                         torch.stack([a(b.next_feat, b.next_prev_feat) for a in actors]))
            next_action = proposals[0]
            if proposer is not None:  # ibrl: Q at the better of the two proposals
                next_state = critic.encode_state(b.next_feat, b.next_prev_feat,
                                                 b.next_prev_action)
                q_next = critic.q_from_state(next_state, proposals).amax(0)
            else:
                q_next = critic(b.next_feat, b.next_prev_feat, next_action, b.next_prev_action)
            target = td_target(b.reward * cfg.reward_scale, q_next, cfg.gamma, b.terminated)
        if boundary and cfg.boundary_mode == "per_dimension":
            # ---- the real and the 2d one-dimension boundary samples share FC1's state term
            state = critic.encode_state(b.feat, b.prev_feat, b.prev_action)
            edges = per_dimension_boundary_actions(b.action)
            q_all = critic.q_from_state(state, torch.cat([b.action[None], edges]))
            loss = (critic_td_loss(q_all[0], target)
                    + cfg.boundary_weight * boundary_samples_loss(q_all[1:]))
        elif boundary:
            # ---- the real and the two boundary samples Q(x, t1), Q(x, t2) share FC1's state term
            low, high = boundary_actions(b.action)
            state = critic.encode_state(b.feat, b.prev_feat, b.prev_action)
            q, q_low, q_high = critic.q_from_state(state, torch.stack([b.action, low, high]))
            loss = critic_td_loss(q, target) + cfg.boundary_weight * boundary_loss(q_low, q_high)
        else:
            q = critic(b.feat, b.prev_feat, b.action, b.prev_action)
            loss = critic_td_loss(q, target)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        total += loss.item()
    return total / max(1, steps)


def _next_q(critic: AnyCritic, b: FeatureBatch, proposals: Tensor, rec: Recipe,
            gen: torch.Generator) -> Tensor:
    """Q at the span's last state for the TD target: ``(B,)``, or ``(E, B)`` for an ensemble
    with the ``single`` target (each member bootstraps on itself). ``proposals`` ``(P, B, d)``:
    the acting actor's next action and, for ibrl, the proposer's; the better-rated one counts."""
    if isinstance(critic, AdvantageCritic):
        return critic.value(b.next_feat, b.next_prev_feat, b.next_prev_action)
    state = critic.encode_state(b.next_feat, b.next_prev_feat, b.next_prev_action)
    if not isinstance(critic, CriticEnsemble):
        return critic.q_from_state(state, proposals).amax(0)
    q = critic.q_all_from_state(state, proposals)  # (E, P, B)
    if rec.target == "min_pair":  # one random pair per batch rates the proposals and bootstraps
        return pair_min(q.flatten(1), gen).reshape(q.shape[1:]).amax(0)
    return q.amax(1)


def _critic_loss(cfg: RacingConfig, critic: AnyCritic, actor: Actor, b: FeatureBatch,
                 target: Tensor, boundary: bool) -> Tensor:
    """The TD loss on ``target`` (``(B,)``, or ``(E, B)`` per member) plus the boundary
    samples' ``boundary_weight`` times Q(x, t1)^2 + Q(x, t2)^2 where they are on (each
    dimension's Q(x, t)^2 at -1 and +1 with ``boundary_mode`` "per_dimension")."""
    if not boundary:
        actions = b.action[None]
    elif cfg.boundary_mode == "per_dimension":
        actions = torch.cat([b.action[None], per_dimension_boundary_actions(b.action)])
    else:
        actions = torch.stack([b.action, *boundary_actions(b.action)])

    def edges_loss(q_edges: Tensor) -> Tensor:  # q_edges (K, B): the boundary samples' Q
        if cfg.boundary_mode == "per_dimension":
            return boundary_samples_loss(q_edges)
        return boundary_loss(q_edges[0], q_edges[1])

    if isinstance(critic, AdvantageCritic):
        with torch.no_grad():
            pi = actor(b.feat, b.prev_feat)
        v, adv = critic.value_and_advantage(b.feat, b.prev_feat, actions, b.prev_action, pi)
        loss = advantage_td_loss(v, adv[0], target, critic.dt)
        if boundary:
            q_b = v + critic.dt * adv[1:]
            loss = loss + cfg.boundary_weight * edges_loss(q_b)
        return loss
    state = critic.encode_state(b.feat, b.prev_feat, b.prev_action)
    if not isinstance(critic, CriticEnsemble):
        q = critic.q_from_state(state, actions)  # (K, B)
        q, target = q[None], target[None]
    else:
        q = critic.q_all_from_state(state, actions)  # (E, K, B)
        target = target.expand(q.shape[0], -1) if target.ndim == 1 else target
    loss = q.new_zeros(())
    for q_e, y_e in zip(q, target, strict=True):
        loss = loss + critic_td_loss(q_e[0], y_e)
        if boundary:
            loss = loss + cfg.boundary_weight * edges_loss(q_e[1:])
    return loss


def _update_critic_options(
    cfg: RacingConfig, critic: AnyCritic, actor: Actor, buffer: FeatureReplayBuffer,
    opt: torch.optim.Optimizer, gen: torch.Generator, steps: int, proposer: Actor | None,
    targets: Targets | None, step0: int = 0, progress: bool = True,
) -> float:
    """:func:`update_critic` with the critic options (:mod:`regq_agent.critics`,
    :mod:`regq_agent.peers`): spans of ``n_step`` decisions of ``action_repeat`` env steps from
    decision rows, the discount per env step of :func:`~regq_agent.critics.step_discount`,
    the recipe's target networks and target-policy smoothing, an ensemble's target (its own Q
    per member, or the min over a random pair shared by all; each member's squared TD error is
    summed, as TD3 and IBRL do), or advantage updating. The boundary samples apply to every
    member (to Q = V + dt A in the advantage form) unless the recipe drops them (the published
    peers). The next actions are computed per batch (no ``precompute``). Returns the mean
    loss."""
    rec = cfg.recipe()
    gamma = step_discount(cfg.gamma, cfg.horizon_s)
    length = cfg.n_step * cfg.action_repeat
    weights = span_weights(gamma, cfg.n_step, cfg.action_repeat)
    boundary = (cfg.boundary_augmentation and cfg.boundary_weight > 0 and rec.boundary
                and cfg.boundary_mode != "off")
    t_critic = critic if targets is None else targets.critic
    t_actor = actor if targets is None else targets.actor
    total = 0.0
    for step in tqdm(range(step0, step0 + steps), desc="critic updates", unit="step",
                     leave=False, disable=not progress):
        slots = buffer.sample_decision_slots(cfg.batch_size, cfg.action_repeat, gen)
        span = buffer.span(slots, length)
        b = span.batch
        with torch.no_grad():  # ---- y = sum of the span's rewards + gamma^m Q(x_{i+m}, pi')
            next_action = smoothed_action(t_actor(b.next_feat, b.next_prev_feat),
                                          rec.policy_noise, rec.noise_clip, gen)
            proposals = next_action[None] if proposer is None else torch.stack(
                [next_action, proposer(b.next_feat, b.next_prev_feat)])
            q_next = _next_q(t_critic, b, proposals, rec, gen)
            target = n_step_target(span.rewards * cfg.reward_scale, span.alive, weights, q_next,
                                   gamma, span.done)
        loss = _critic_loss(cfg, critic, actor, b, target, boundary)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if targets is not None and (step + 1) % rec.actor_every == 0:
            soft_update(targets.critic, critic, targets.tau)
        total += loss.item()
    return total / max(1, steps)


def _actor_objective(cfg: RacingConfig, q_pi: Tensor, q_ref: Tensor, weight: Tensor,
                     rho_value: Tensor, pi: Tensor, ref: Tensor, rec: Recipe) -> Tensor:
    """The scalar the actor step minimises under ``cfg.method`` and its recipe ``rec`` (see
    :mod:`regq_agent.peers`)."""
    if cfg.method == "regq":
        return regularised_actor_loss(q_pi, weight, rho_value, cfg.alpha)
    if cfg.method == "dagger":
        return dagger_actor_loss(pi, ref, rho_value)
    if cfg.method == "td3bc":
        return td3bc_actor_loss(q_pi, pi, ref, cfg.td3bc_lambda)
    if cfg.method == "qfilter":
        return qfilter_actor_loss(q_pi, q_ref, pi, ref,
                                  cfg.alpha if rec.bc_weight is None else rec.bc_weight,
                                  rec.rl_weight)
    return -q_pi.mean()  # ibrl, residual: the RL actor (the residual) maximises Q alone


def update_actor(
    cfg: RacingConfig, actor: Actor, critic: AnyCritic, buffer: FeatureReplayBuffer,
    opt: torch.optim.Optimizer, gen: torch.Generator, dataset: LabelledDataset | None = None,
    acting: Actor | None = None, step0: int = 0, targets: Targets | None = None,
    steps: int | None = None, progress: bool = True,
) -> dict[str, float]:
    """N_GD_UPDATE_ACTOR Adam steps maximising (3): Q(x, pi) - alpha w(x) rho(pi, ref); a
    recipe with a policy delay (TD3+BC: one actor step per 2 critic steps) takes
    ``N_GD_UPDATE_ACTOR // actor_every`` of them.

    Args:
        dataset: source of the ``actor_dataset_share`` rows of each batch.
        acting: the acting actor, moved towards ``actor`` by ``rl_soft_update`` after each step
            (``None`` or ``actor`` itself: no averaging).
        step0: actor steps taken before this call (for the lr warm-up).
        targets: the recipe's target networks; the target actor follows the acting actor
            by ``tau`` after each step.
        steps: the actor steps to take (``None``: ``N_GD_UPDATE_ACTOR // actor_every``).
        progress: show a progress bar.
    """
    rec = cfg.recipe()
    n_steps = cfg.n_gd_update_actor // rec.actor_every if steps is None else steps
    critic.requires_grad_(False)
    need_q_ref = cfg.method == "qfilter" or (
        cfg.method == "regq" and cfg.alpha > 0 and cfg.weight_form != "constant")
    q_sum = reg_sum = 0.0
    for k in tqdm(range(n_steps), desc="actor updates", unit="step", leave=False,
                  disable=not progress):
        if cfg.actor_lr_warmup_steps:
            for group in opt.param_groups:
                group["lr"] = cfg.actor_lr * min(1.0, (step0 + k + 1) / cfg.actor_lr_warmup_steps)
        b = actor_batch(cfg, buffer, dataset, gen)
        pi = actor(b.feat, b.prev_feat)
        q_pi = q_ref = pi.new_zeros(pi.shape[0])
        if cfg.method != "dagger":  # the frozen critic's FC1 state term serves pi and ref
            with torch.no_grad():
                state = critic.encode_state(b.feat, b.prev_feat, b.prev_action)
            q_pi = critic.q_from_state(state, pi)
            if need_q_ref:
                with torch.no_grad():  # w(x), a constant
                    q_ref = critic.q_from_state(state, b.ref_action)
        weight = regulariser_weight(cfg, q_ref)
        rho_value = regulariser_distance(cfg, pi, b.ref_action)
        loss = _actor_objective(cfg, q_pi, q_ref, weight, rho_value, pi, b.ref_action, rec)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if acting is not None and acting is not actor:
            with torch.no_grad():  # ---- acting <- (1 - c) acting + c actor
                for p_act, p in zip(acting.parameters(), actor.parameters(), strict=True):
                    p_act.lerp_(p, cfg.rl_soft_update)
        if targets is not None:
            soft_update(targets.actor, actor if acting is None else acting, targets.tau)
        q_sum += q_pi.mean().item()
        reg_sum += (weight * rho_value).mean().item()
    critic.requires_grad_(True)
    n = max(1, n_steps)
    return {"actor_q": q_sum / n, "reg": reg_sum / n}


def update_sac(
    cfg: RacingConfig, actor: GaussianActor, critic: AnyCritic, temperature: Temperature,
    buffer: FeatureReplayBuffer, opts: tuple[torch.optim.Optimizer, ...],
    gen: torch.Generator, steps: int, targets: Targets | None, progress: bool = True,
) -> dict[str, float]:
    """``steps`` of SAC (:mod:`regq_agent.sac`), each on one replay batch, in
    Stable-Baselines3's order: the temperature's step on the actor's draw, the critics' step
    on the soft TD target (the target critics' min at a draw from the policy at the next
    state, with the temperature before its step), the actor's step on the min of the critics
    at its draw, then the target critics move by ``tau``. ``opts`` are the critic's, the
    actor's and the temperature's Adam; ``progress`` shows a progress bar. Returns the mean
    critic loss, actor Q, policy entropy estimate ``-log pi`` and the last temperature."""
    rec = cfg.recipe()
    if not isinstance(critic, CriticEnsemble) or targets is None or rec.gamma is None:
        raise ValueError("method sac needs its recipe: twin critics, target critics, gamma")
    critic_opt, actor_opt, temp_opt = opts
    d, n = actor.action_dim, cfg.batch_size
    target_entropy = -float(d)
    sums = {"critic_loss": 0.0, "actor_q": 0.0, "entropy": 0.0}
    for _ in tqdm(range(steps), desc="sac updates", unit="step", leave=False,
                  disable=not progress):
        b = buffer.sample(n, gen)
        a_pi, logp = actor.sample(b.feat, b.prev_feat, torch.randn((n, d), generator=gen))
        alpha = temperature.alpha  # before its step, for this batch's critic and actor steps
        temp_opt.zero_grad(set_to_none=True)
        temperature_loss(temperature.log_alpha, logp, target_entropy).backward()
        temp_opt.step()
        with torch.no_grad():  # ---- y = r + gamma (min Q'(x', a') - alpha log pi(a'|x'))
            a_next, logp_next = actor.sample(b.next_feat, b.next_prev_feat,
                                             torch.randn((n, d), generator=gen))
            q_next = targets.critic.forward_all(b.next_feat, b.next_prev_feat, a_next,
                                                b.next_prev_action).amin(0)
            y = sac_target(b.reward * cfg.reward_scale, q_next, logp_next, alpha, rec.gamma,
                           b.terminated)
        q = critic.forward_all(b.feat, b.prev_feat, b.action, b.prev_action)  # (E, B)
        loss = sum((critic_td_loss(q_e, y) for q_e in q), q.new_zeros(()))
        critic_opt.zero_grad(set_to_none=True)
        loss.backward()
        critic_opt.step()
        critic.requires_grad_(False)  # ---- the actor climbs min_e Q_e(x, a) - alpha log pi
        q_pi = critic.forward_all(b.feat, b.prev_feat, a_pi, b.prev_action).amin(0)
        actor_loss = sac_actor_loss(q_pi, logp, alpha)
        actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        actor_opt.step()
        critic.requires_grad_(True)
        soft_update(targets.critic, critic, rec.tau)
        sums["critic_loss"] += loss.item()
        sums["actor_q"] += q_pi.mean().item()
        sums["entropy"] -= logp.mean().item()
    out = {k: v / max(1, steps) for k, v in sums.items()}
    return {**out, "sac_alpha": float(temperature.alpha)}

