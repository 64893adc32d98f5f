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
    "PAPER_ACTOR_HIDDEN",
    "PAPER_CRITIC_HIDDEN",
    "Actor",
    "Critic",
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

    ``forward(feat (B, F), prev_feat (B, F)) -> (B, d)`` in ``(-1, 1)``.
    """

    def __init__(
        self,
        feature_dim: int = 1001,
        action_dim: int = 1,
        hidden: Sequence[int] = PAPER_ACTOR_HIDDEN,
    ) -> None:
        super().__init__()
        _check_dims(feature_dim, action_dim)
        self.feature_dim = feature_dim
        self.action_dim = action_dim
        self.hidden = _check_widths(hidden)
        self.net = _mlp(2 * feature_dim, self.hidden, action_dim)

    def forward(self, feat: Tensor, prev_feat: Tensor) -> Tensor:
        """Action ``(B, d)`` from current and previous frame features, each ``(B, F)``."""
        _check_input("feat", feat, self.feature_dim)
        _check_input("prev_feat", prev_feat, self.feature_dim, feat.shape[0])
        with compute(self, feat):
            out = torch.tanh(self.net(torch.cat([feat, prev_feat], dim=1)))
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

    ``forward(feat (B, F), prev_feat (B, F), action (B, d), prev_action (B, d)) -> (B,)``.
    """

    def __init__(
        self,
        feature_dim: int = 1001,
        action_dim: int = 1,
        hidden: Sequence[int] = PAPER_CRITIC_HIDDEN,
        layer_norm: bool = False,
    ) -> None:
        super().__init__()
        _check_dims(feature_dim, action_dim)
        self.feature_dim = feature_dim
        self.action_dim = action_dim
        self.hidden = _check_widths(hidden)
        self.net = _mlp(2 * feature_dim + 2 * action_dim, self.hidden, 1, layer_norm)

    def forward(
        self, feat: Tensor, prev_feat: Tensor, action: Tensor, prev_action: Tensor
    ) -> Tensor:
        """Q-value ``(B,)``."""
        _check_input("feat", feat, self.feature_dim)
        b = feat.shape[0]
        _check_input("prev_feat", prev_feat, self.feature_dim, b)
        _check_input("action", action, self.action_dim, b)
        _check_input("prev_action", prev_action, self.action_dim, b)
        x = torch.cat([feat, prev_feat, action, prev_action], dim=1)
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
        x = torch.cat([feat, prev_feat, torch.zeros_like(prev_action), prev_action], dim=1)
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
        col = 2 * self.feature_dim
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
