"""Actor and critic networks.

* :class:`Actor`, :class:`Critic`: the paper's siamese networks on image features (Fig. 2,
  Table I). Both take the features of the current and the previous frame (p = 2); the critic
  also takes the action and the previous action.
* :class:`MLPActor`, :class:`MLPCritic`: OpenAI Baselines' DDPG networks for low-dimensional
  observations (paper Sec. III-D).

Shapes: ``B`` batch, ``F`` feature width (1001), ``d`` action dimensions, ``O`` observation
width. Actions are normalised to ``[-1, 1]`` per dimension.

>>> import torch
>>> actor = Actor(feature_dim=4, action_dim=1, hidden=(8, 8))
>>> actor(torch.zeros(3, 4), torch.zeros(3, 4)).shape
torch.Size([3, 1])
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

from regq_agent.precision import compute

__all__ = [
    "ENSEMBLE_REDUCTIONS",
    "PAPER_ACTOR_HIDDEN",
    "PAPER_CRITIC_HIDDEN",
    "Actor",
    "AdvantageCritic",
    "Critic",
    "CriticEnsemble",
    "MLPActor",
    "MLPCritic",
    "hard_update",
    "soft_update",
]

#: Table I: actor FC1, FC2 sizes (FC3 = action_dim).
PAPER_ACTOR_HIDDEN = (2002, 2002)
#: Table I: critic FC1, FC2 sizes (FC3 = 1).
PAPER_CRITIC_HIDDEN = (2005, 2005)


def _check_input(name: str, x: Tensor, width: int, batch: int | None = None) -> None:
    if not isinstance(x, Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if x.ndim != 2 or x.shape[1] != width:
        raise ValueError(f"{name} must have shape (B, {width}), got {tuple(x.shape)}")
    if batch is not None and x.shape[0] != batch:
        raise ValueError(f"{name} has batch size {x.shape[0]}, expected {batch}")


def _check_dims(feature_dim: int, action_dim: int) -> None:
    if feature_dim < 1 or action_dim < 1:
        raise ValueError(
            f"feature_dim and action_dim must be >= 1, got {feature_dim}, {action_dim}"
        )


def _check_widths(hidden: Sequence[int]) -> tuple[int, ...]:
    widths = tuple(int(h) for h in hidden)
    if not widths or any(h < 1 for h in widths):
        raise ValueError(f"hidden widths must be a non-empty sequence of ints >= 1, got {hidden}")
    return widths


def _check_mlp(obs_dim: int, act_dim: int, hidden: Sequence[int]) -> tuple[int, int,
                                                                          tuple[int, ...]]:
    if obs_dim < 1 or act_dim < 1:
        raise ValueError(f"obs_dim and act_dim must be >= 1, got {obs_dim}, {act_dim}")
    return obs_dim, act_dim, _check_widths(hidden)


def _mlp(
    in_dim: int, hidden: Sequence[int], out_dim: int, layer_norm: bool = False
) -> nn.Sequential:
    layers: list[nn.Module] = []
    width = in_dim
    for h in hidden:
        layers.append(nn.Linear(width, h))
        if layer_norm:
            layers.append(nn.LayerNorm(h))
        layers.append(nn.ReLU())
        width = h
    layers.append(nn.Linear(width, out_dim))
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """Siamese actor ``pi(x)``: ``[f(x_t), f(x_{t-1})] -> FC1 -> FC2 -> FC3 -> tanh``, ReLU between.

    Args:
        feature_dim: ``F``, width of one frame's features (1001).
        action_dim: ``d`` (Table I: FC3 = 1, steering).
        hidden: widths of FC1, FC2, ... (Table I: ``(2002, 2002)``).
        siamese: read the previous frame's features beside the current ones (the paper's
            pair); ``False``: ``f(x_t)`` alone, ``prev_feat`` is checked and ignored (the
            state track, whose features carry their own history).
        layer_norm: a ``LayerNorm`` after each hidden layer, before its ReLU (not in the paper).

    ``forward(feat (B, F), prev_feat (B, F)) -> (B, d)`` in ``(-1, 1)``.
    """

    def __init__(
        self,
        feature_dim: int = 1001,
        action_dim: int = 1,
        hidden: Sequence[int] = PAPER_ACTOR_HIDDEN,
        siamese: bool = True,
        layer_norm: bool = False,
    ) -> None:
        super().__init__()
        _check_dims(feature_dim, action_dim)
        self.feature_dim = feature_dim
        self.action_dim = action_dim
        self.siamese = siamese
        self.hidden = _check_widths(hidden)
        self.net = _mlp((2 if siamese else 1) * feature_dim, self.hidden, action_dim, layer_norm)

    def forward(self, feat: Tensor, prev_feat: Tensor) -> Tensor:
        """Action ``(B, d)`` from current and previous frame features, each ``(B, F)``."""
        _check_input("feat", feat, self.feature_dim)
        _check_input("prev_feat", prev_feat, self.feature_dim, feat.shape[0])
        x = torch.cat([feat, prev_feat], dim=1) if self.siamese else feat
        with compute(self, feat):
            out = torch.tanh(self.net(x))
        return out.float()


class Critic(nn.Module):
    """Siamese critic ``Q(x, c)``: ``[f(x_t), f(x_{t-1}), c_t, c_{t-1}] -> FC1 -> FC2 -> 1``.

    ReLU after FC1 and FC2, no output non-linearity (Fig. 2). For the first frame of an episode
    the caller passes the current frame and action as the previous ones (docs/design.md).

    Args:
        feature_dim: ``F`` (1001).
        action_dim: ``d``.
        hidden: widths of FC1, FC2, ... (Table I: ``(2005, 2005)``).
        layer_norm: a ``LayerNorm`` after each hidden layer, before its ReLU (not in the paper).
        siamese: read the previous frame and action (the paper's); ``False``: ``[f(x_t),
            c_t]`` alone, ``prev_feat`` and ``prev_action`` checked and ignored (the state
            track, whose features carry their own history).

    ``forward(feat (B, F), prev_feat (B, F), action (B, d), prev_action (B, d)) -> (B,)``.
    """

    def __init__(
        self,
        feature_dim: int = 1001,
        action_dim: int = 1,
        hidden: Sequence[int] = PAPER_CRITIC_HIDDEN,
        layer_norm: bool = False,
        siamese: bool = True,
    ) -> None:
        super().__init__()
        _check_dims(feature_dim, action_dim)
        self.feature_dim = feature_dim
        self.action_dim = action_dim
        self.siamese = siamese
        self.hidden = _check_widths(hidden)
        width = 2 * (feature_dim + action_dim) if siamese else feature_dim + action_dim
        self.net = _mlp(width, self.hidden, 1, layer_norm)

    def forward(
        self, feat: Tensor, prev_feat: Tensor, action: Tensor, prev_action: Tensor
    ) -> Tensor:
        """Q-value ``(B,)``."""
        _check_input("feat", feat, self.feature_dim)
        b = feat.shape[0]
        _check_input("prev_feat", prev_feat, self.feature_dim, b)
        _check_input("action", action, self.action_dim, b)
        _check_input("prev_action", prev_action, self.action_dim, b)
        x = (torch.cat([feat, prev_feat, action, prev_action], dim=1) if self.siamese
             else torch.cat([feat, action], dim=1))
        with compute(self, feat):
            out = self.net(x).squeeze(1)
        return out.float()

    def encode_state(self, feat: Tensor, prev_feat: Tensor, prev_action: Tensor) -> Tensor:
        """FC1's pre-activation without the action's term, ``(B, H1)``: ``W_x [f(x_t),
        f(x_{t-1})] + W_p c_{t-1} + b``. With :meth:`q_from_state`, one state is rated at
        several actions for the cost of one FC1 pass (FC1 is half the critic's work)."""
        _check_input("feat", feat, self.feature_dim)
        b = feat.shape[0]
        _check_input("prev_feat", prev_feat, self.feature_dim, b)
        _check_input("prev_action", prev_action, self.action_dim, b)
        x = (torch.cat([feat, prev_feat, torch.zeros_like(prev_action), prev_action], dim=1)
             if self.siamese else torch.cat([feat, torch.zeros_like(prev_action)], dim=1))
        with compute(self, feat):
            return self.net[0](x)

    def q_from_state(self, state: Tensor, action: Tensor) -> Tensor:
        """Q of the state that :meth:`encode_state` gave, ``state (B, H1)``, at ``action``
        ``(B, d)`` -> ``(B,)``, or at ``K`` actions ``(K, B, d)`` -> ``(K, B)``. Equals
        :meth:`forward` up to float rounding (the action's FC1 term is added, not
        concatenated)."""
        if action.ndim not in (2, 3) or action.shape[-1] != self.action_dim or (
                action.shape[-2] != state.shape[0]):
            raise ValueError(f"action must have shape (B, {self.action_dim}) or (K, B, "
                             f"{self.action_dim}) with B = {state.shape[0]}, got "
                             f"{tuple(action.shape)}")
        col = (2 if self.siamese else 1) * self.feature_dim
        w_action = self.net[0].weight[:, col:col + self.action_dim]  # (H1, d)
        with compute(self, state):
            h = state + action.to(state.dtype) @ w_action.t().to(state.dtype)  # (..., B, H1)
            out = self.net[1:](h.reshape(-1, h.shape[-1])).reshape(action.shape[:-1])
        return out.float()


def _init_output_layer(layer: nn.Linear, limit: float = 3e-3) -> None:
    # Baselines DDPG: final layer weights uniform(-3e-3, 3e-3) so early outputs are near 0.
    nn.init.uniform_(layer.weight, -limit, limit)
    nn.init.zeros_(layer.bias)


class MLPActor(nn.Module):
    """OpenAI Baselines DDPG actor: ``obs -> 64 -> 64 -> act_dim -> tanh``.

    Hidden layers are ``Linear -> [LayerNorm] -> ReLU``; Baselines' DDPG uses layer norm by
    default (``--layer-norm``), here it is an argument.

    ``forward(obs (B, O)) -> (B, d)`` in ``(-1, 1)``; rescale to the action space outside.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int] = (64, 64),
        layer_norm: bool = True,
    ) -> None:
        super().__init__()
        self.obs_dim, self.act_dim, self.hidden = _check_mlp(obs_dim, act_dim, hidden)
        self.net = _mlp(obs_dim, self.hidden, act_dim, layer_norm)
        _init_output_layer(self.net[-1])

    def forward(self, obs: Tensor) -> Tensor:
        """Action ``(B, d)`` from observations ``(B, O)``."""
        _check_input("obs", obs, self.obs_dim)
        return torch.tanh(self.net(obs))


class MLPCritic(nn.Module):
    """OpenAI Baselines DDPG critic: ``obs -> 64``, then ``[h, action] -> 64 -> 1``.

    As in Baselines the action joins after the first hidden layer (``action_layer=1``);
    ``action_layer=0`` concatenates it with the observation at the input instead.

    ``forward(obs (B, O), action (B, d)) -> (B,)``.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int] = (64, 64),
        layer_norm: bool = True,
        action_layer: int = 1,
    ) -> None:
        super().__init__()
        self.obs_dim, self.act_dim, self.hidden = _check_mlp(obs_dim, act_dim, hidden)
        if not 0 <= action_layer < len(self.hidden):
            raise ValueError(
                f"action_layer must be in [0, {len(self.hidden) - 1}], got {action_layer}"
            )
        self.action_layer = action_layer
        self.layers = nn.ModuleList()
        self.norms = nn.ModuleList()
        width = obs_dim
        for i, h in enumerate(self.hidden):
            extra = act_dim if i == action_layer else 0
            self.layers.append(nn.Linear(width + extra, h))
            self.norms.append(nn.LayerNorm(h) if layer_norm else nn.Identity())
            width = h
        self.out = nn.Linear(width, 1)
        _init_output_layer(self.out)

    def forward(self, obs: Tensor, action: Tensor) -> Tensor:
        """Q-value ``(B,)`` of observations ``(B, O)`` and normalised actions ``(B, d)``."""
        _check_input("obs", obs, self.obs_dim)
        _check_input("action", action, self.act_dim, obs.shape[0])
        x = obs
        for i, (layer, norm) in enumerate(zip(self.layers, self.norms, strict=True)):
            if i == self.action_layer:
                x = torch.cat([x, action], dim=1)
            x = torch.relu(norm(layer(x)))
        return self.out(x).squeeze(1)


@torch.no_grad()
def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """Exponential moving average: ``target <- (1 - tau) * target + tau * source``.

    Used for DDPG target networks and for the parameter smoothing of supervised pretraining
    (Table I: soft update coefficient 0.1). Floating-point buffers (e.g. BatchNorm running
    statistics) are averaged the same way; integer buffers are copied.
    """
    if not 0.0 <= tau <= 1.0:
        raise ValueError(f"tau must be in [0, 1], got {tau}")
    t_params = list(target.parameters())
    s_params = list(source.parameters())
    t_buffers = list(target.buffers())
    s_buffers = list(source.buffers())
    if len(t_params) != len(s_params) or len(t_buffers) != len(s_buffers):
        raise ValueError("soft_update: target and source have different architectures")
    for tp, sp in zip(t_params, s_params, strict=True):
        if tp.shape != sp.shape:
            raise ValueError(f"soft_update: shape {tuple(tp.shape)} vs {tuple(sp.shape)}")
        tp.lerp_(sp, tau)
    for tb, sb in zip(t_buffers, s_buffers, strict=True):
        if tb.is_floating_point():
            tb.lerp_(sb, tau)
        else:
            tb.copy_(sb)


@torch.no_grad()
def hard_update(target: nn.Module, source: nn.Module) -> None:
    """Copy ``source``'s parameters and buffers into ``target`` (same architecture)."""
    target.load_state_dict(source.state_dict())


#: How an ensemble gives the one Q the actor climbs and the diagnostics read.
ENSEMBLE_REDUCTIONS = ("first", "mean", "min")


class CriticEnsemble(nn.Module):
    """``E`` siamese critics trained on one target (TD3's twins, REDQ's and IBRL's ensembles).

    It reads like one :class:`Critic`: :meth:`forward`, :meth:`encode_state` and
    :meth:`q_from_state` give the members' Q reduced by ``reduce`` (``first``: member 0, TD3's
    Q1; ``mean``: REDQ; ``min``: IBRL's actor), so the actor loss, the diagnostics and IBRL's
    choice need no change; :meth:`forward_all` and :meth:`q_all_from_state` keep the member
    axis, ``(E, ...)``, for the TD loss. ``encode_state``'s state is ``(E, B, H1)``.
    """

    def __init__(self, members: Sequence[Critic], reduce: str = "mean") -> None:
        super().__init__()
        if len(members) < 2:
            raise ValueError(f"an ensemble needs >= 2 critics, got {len(members)}")
        if reduce not in ENSEMBLE_REDUCTIONS:
            raise ValueError(f"reduce must be one of {ENSEMBLE_REDUCTIONS}, got {reduce!r}")
        self.members = nn.ModuleList(members)
        self.reduce = reduce
        self.feature_dim, self.action_dim = members[0].feature_dim, members[0].action_dim

    def _reduce(self, q: Tensor) -> Tensor:
        if self.reduce == "first":
            return q[0]
        return q.mean(0) if self.reduce == "mean" else q.amin(0)

    def forward_all(self, feat: Tensor, prev_feat: Tensor, action: Tensor,
                    prev_action: Tensor) -> Tensor:
        """Every member's Q, ``(E, B)``."""
        return torch.stack([m(feat, prev_feat, action, prev_action) for m in self.members])

    def forward(self, feat: Tensor, prev_feat: Tensor, action: Tensor,
                prev_action: Tensor) -> Tensor:
        """The reduced Q, ``(B,)``."""
        return self._reduce(self.forward_all(feat, prev_feat, action, prev_action))

    def encode_state(self, feat: Tensor, prev_feat: Tensor, prev_action: Tensor) -> Tensor:
        """Each member's :meth:`Critic.encode_state`, ``(E, B, H1)``."""
        return torch.stack([m.encode_state(feat, prev_feat, prev_action) for m in self.members])

    def q_all_from_state(self, state: Tensor, action: Tensor) -> Tensor:
        """Every member's :meth:`Critic.q_from_state`: ``(E, B)``, or ``(E, K, B)`` for ``K``
        actions."""
        return torch.stack([m.q_from_state(s, action)
                            for m, s in zip(self.members, state, strict=True)])

    def q_from_state(self, state: Tensor, action: Tensor) -> Tensor:
        """The reduced :meth:`q_all_from_state`, ``(B,)`` or ``(K, B)``."""
        return self._reduce(self.q_all_from_state(state, action))


class AdvantageCritic(nn.Module):
    """Advantage updating scaled by the time step (Tallec, Blier and Ollivier, "Making Deep
    Q-learning Methods Robust to Time Discretization", ICML 2019):
    ``Q(x, a) = V(x) + dt * A(x, a)``.

    ``V`` reads the state (``[f(x_t), f(x_{t-1}), c_{t-1}]``; ``f(x_t)`` alone when not
    ``siamese``), ``A`` is a :class:`Critic` on the whole input. The paper normalises
    ``A(x, a) = Abar(x, a) - Abar(x, pi(x))``; that
    needs the policy, so :meth:`forward` and :meth:`q_from_state` return the unnormalised
    ``V + dt * Abar`` (its action gradient ``dt dAbar/da`` is the normalised one's, which is
    what the actor climbs) and :meth:`value_and_advantage` the paper's form for the TD loss.
    ``dt`` is the decision interval in seconds. ``encode_state``'s state is ``(V (B,), h (B,
    H1))``.
    """

    def __init__(self, feature_dim: int = 1001, action_dim: int = 1,
                 hidden: Sequence[int] = PAPER_CRITIC_HIDDEN, layer_norm: bool = False,
                 dt: float = 0.05, siamese: bool = True) -> None:
        super().__init__()
        if not dt > 0:
            raise ValueError(f"dt must be > 0 seconds, got {dt}")
        self.advantage = Critic(feature_dim, action_dim, hidden, layer_norm, siamese)
        self.v = _mlp(2 * feature_dim + action_dim if siamese else feature_dim,
                      self.advantage.hidden, 1, layer_norm)
        self.feature_dim, self.action_dim, self.dt = feature_dim, action_dim, float(dt)
        self.siamese = siamese

    def value(self, feat: Tensor, prev_feat: Tensor, prev_action: Tensor) -> Tensor:
        """``V(x)``, ``(B,)``."""
        _check_input("feat", feat, self.feature_dim)
        _check_input("prev_feat", prev_feat, self.feature_dim, feat.shape[0])
        _check_input("prev_action", prev_action, self.action_dim, feat.shape[0])
        x = torch.cat([feat, prev_feat, prev_action], dim=1) if self.siamese else feat
        with compute(self, feat):
            out = self.v(x).squeeze(1)
        return out.float()

    def forward(self, feat: Tensor, prev_feat: Tensor, action: Tensor,
                prev_action: Tensor) -> Tensor:
        """``V(x) + dt * Abar(x, a)``, ``(B,)``."""
        return (self.value(feat, prev_feat, prev_action)
                + self.dt * self.advantage(feat, prev_feat, action, prev_action))

    def value_and_advantage(self, feat: Tensor, prev_feat: Tensor, action: Tensor,
                            prev_action: Tensor, policy_action: Tensor) -> tuple[Tensor, Tensor]:
        """``V(x)`` ``(B,)`` and the normalised ``A(x, a) = Abar(x, a) - Abar(x, pi(x))`` at
        ``action`` ``(B, d)`` -> ``(B,)`` or ``(K, B, d)`` -> ``(K, B)``; ``policy_action`` is
        ``pi(x)``, ``(B, d)``."""
        v = self.value(feat, prev_feat, prev_action)
        h = self.advantage.encode_state(feat, prev_feat, prev_action)
        a = self.advantage.q_from_state(h, torch.cat([action.reshape(-1, *policy_action.shape),
                                                      policy_action[None]]))
        return v, a[:-1].reshape(action.shape[:-1]) - a[-1]

    def encode_state(self, feat: Tensor, prev_feat: Tensor,
                     prev_action: Tensor) -> tuple[Tensor, Tensor]:
        """``(V(x) (B,), Abar's state (B, H1))`` for :meth:`q_from_state`."""
        return (self.value(feat, prev_feat, prev_action),
                self.advantage.encode_state(feat, prev_feat, prev_action))

    def q_from_state(self, state: tuple[Tensor, Tensor], action: Tensor) -> Tensor:
        """``V + dt * Abar`` at ``action`` ``(B, d)`` -> ``(B,)`` or ``(K, B, d)`` -> ``(K, B)``."""
        v, h = state
        return v + self.dt * self.advantage.q_from_state(h, action)
