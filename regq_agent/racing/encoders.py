"""What turns an observation into the features the actor, critic and replay read: the encoder
choice of the one trainer (``RacingConfig.obs``).

* ``pixels`` (the paper's): :class:`~regq_agent.racing.features.FeatureNet`, InceptionV1
  features of a frame, fine-tuned and frozen; the siamese actor and critic also read the
  previous frame's features (and the critic the previous action).
* ``state`` (the state track): :class:`StateEncoder`, no parameters, whose features are the
  env's state vector, or the last ``k`` states (and, optionally, the ``k`` actions before
  them) stacked; the actor and critic are built with ``siamese=False``, so they read that one
  vector (and the critic the action), nothing of the previous step beside it.

Both are driven through a :class:`FeatureStream` (:func:`feature_stream`): ``begin(obs)`` at
an episode's first step, ``advance(obs, actions)`` after each step. The pixel stream is the
frozen net's ``features`` and nothing else, so the pixel track computes what it always did.

>>> import numpy as np
>>> enc = StateEncoder(state_dim=2, action_dim=1, history=2, with_actions=True)
>>> s = enc.stream()
>>> s.begin(np.array([[1.0, 2.0]])).tolist()
[[1.0, 2.0, 1.0, 2.0, 0.0, 0.0]]
>>> s.advance(np.array([[3.0, 4.0]]), np.array([[0.5]])).tolist()
[[3.0, 4.0, 1.0, 2.0, 0.5, 0.0]]
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, Protocol

import gymnasium as gym
import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor, nn

from regq_agent.networks import Actor
from regq_agent.racing.config import STATE_DIM
from regq_agent.racing.features import FeatureNet
from regq_agent.residual import ReferenceSlice, ResidualActor, is_residual_state
from regq_agent.sac import GaussianActor, is_gaussian_state

if TYPE_CHECKING:
    from regq_agent.racing.config import RacingConfig

__all__ = [
    "Encoder",
    "FeatureStream",
    "ReferenceInState",
    "StateEncoder",
    "actor_for_state",
    "feature_dtype",
    "feature_stream",
    "make_actor",
    "make_encoder",
    "make_residual",
]


class FeatureStream(Protocol):
    """Features of N lockstep episodes, step by step: ``(N, F)`` float32 tensors."""

    def begin(self, obs: NDArray[Any]) -> Tensor:
        """The features of the episodes' first observations ``(N, ...)``."""
        ...

    def advance(self, obs: NDArray[Any], actions: NDArray[Any]) -> Tensor:
        """The features after a step that drove ``actions`` ``(N, d)`` into ``obs``."""
        ...


class StateEncoder(nn.Module):
    """The state track's encoder: the last ``history`` = k states, newest first, then (with
    ``with_actions``) the k actions before them, newest first, in one vector of width
    ``k S`` (+ ``k d``).

    At an episode start the first state stands in for the states before it (as the pixel
    track's first frame is its own previous frame) and the actions before it are zeros. With
    k = 1 and no actions the features are the state itself. No parameters (its
    ``state_dict`` is empty); a non-persistent buffer keeps the device the networks are on.

    Args:
        state_dim: ``S``, the env's state width (9).
        action_dim: ``d``.
        history: k >= 1.
        with_actions: add the k actions before the k states.
    """

    def __init__(self, state_dim: int = STATE_DIM, action_dim: int = 1, history: int = 1,
                 with_actions: bool = False) -> None:
        super().__init__()
        if min(state_dim, action_dim, history) < 1:
            raise ValueError(f"state_dim, action_dim and history must be >= 1, got "
                             f"{state_dim}, {action_dim}, {history}")
        self.state_dim, self.action_dim = state_dim, action_dim
        self.history, self.with_actions = history, with_actions
        self.feature_dim = history * (state_dim + action_dim * with_actions)
        self.frozen = True
        self.register_buffer("_device", torch.zeros(0), persistent=False)

    def freeze(self) -> StateEncoder:
        """Nothing to freeze (kept so that it reads like the pixel track's net)."""
        return self

    def _tensor(self, x: NDArray[Any]) -> Tensor:
        return torch.as_tensor(np.asarray(x, dtype=np.float32), device=self._device.device)

    def features(self, obs: NDArray[Any]) -> Tensor:
        """Features of observations ``(N, S)`` taken as episodes' first steps, ``(N, F)``."""
        return self.stream().begin(obs)

    def stream(self) -> StateStream:
        """A :class:`FeatureStream` over lockstep episodes (its own history)."""
        return StateStream(self)

    def encode_sequence(self, states: NDArray[Any], actions: NDArray[Any],
                        is_first: NDArray[np.bool_]) -> Tensor:
        """Features of recorded episodes laid end to end, ``(N, F)``: ``states`` ``(N, S)``,
        ``actions`` ``(N, d)`` (row t's executed action, the one before row t + 1),
        ``is_first`` ``(N,)``. Equal to a :meth:`stream` over each episode."""
        n = len(states)
        idx = np.arange(n)
        start = np.maximum.accumulate(np.where(is_first, idx, 0))  # each row's episode start
        states, actions = np.asarray(states, np.float32), np.asarray(actions, np.float32)
        parts = [states[np.maximum(idx - j, start)] for j in range(self.history)]
        if self.with_actions:
            for j in range(1, self.history + 1):
                lag = idx - j
                parts.append(np.where((lag >= start)[:, None], actions[np.maximum(lag, 0)], 0.0))
        return self._tensor(np.concatenate(parts, axis=1))


class StateStream:
    """:class:`StateEncoder`'s :class:`FeatureStream`: the last k states and actions of each
    of N episodes, ``(N, k, S)`` and ``(N, k, d)``, newest first."""

    def __init__(self, encoder: StateEncoder) -> None:
        self.encoder = encoder
        self.states = np.empty(0, np.float32)
        self.actions = np.empty(0, np.float32)

    def _features(self) -> Tensor:
        n = len(self.states)
        parts = [self.states.reshape(n, -1)]
        if self.encoder.with_actions:
            parts.append(self.actions.reshape(n, -1))
        return self.encoder._tensor(np.concatenate(parts, axis=1))

    def begin(self, obs: NDArray[Any]) -> Tensor:
        """Start N episodes at ``obs`` ``(N, S)``: the history is the first state, repeated,
        and zero actions."""
        e, obs = self.encoder, np.asarray(obs, np.float32).reshape(-1, self.encoder.state_dim)
        self.states = np.repeat(obs[:, None], e.history, axis=1)
        self.actions = np.zeros((len(obs), e.history, e.action_dim), np.float32)
        return self._features()

    def advance(self, obs: NDArray[Any], actions: NDArray[Any]) -> Tensor:
        """Shift in ``actions`` ``(N, d)`` and the states ``obs`` ``(N, S)`` they led to."""
        e = self.encoder
        self.states = np.concatenate([np.asarray(obs, np.float32).reshape(-1, 1, e.state_dim),
                                      self.states[:, :-1]], axis=1)
        self.actions = np.concatenate([np.asarray(actions, np.float32).reshape(
            -1, 1, e.action_dim), self.actions[:, :-1]], axis=1)
        return self._features()


class FrameStream:
    """The pixel track's :class:`FeatureStream`: the frozen net's features of each frame."""

    def __init__(self, net: FeatureNet) -> None:
        self.net = net

    def begin(self, obs: NDArray[Any]) -> Tensor:
        """``net.features(obs)``."""
        return self.net.features(obs)

    def advance(self, obs: NDArray[Any], actions: NDArray[Any]) -> Tensor:
        """``net.features(obs)`` (the actions are the siamese critic's business)."""
        return self.net.features(obs)


#: What a run encodes its observations with.
Encoder = FeatureNet | StateEncoder


def feature_stream(net: Encoder) -> FeatureStream:
    """A fresh :class:`FeatureStream` of ``net``."""
    return net.stream() if isinstance(net, StateEncoder) else FrameStream(net)


def feature_dtype(net: Encoder) -> torch.dtype:
    """How a run stores features (episode records, replay, dataset cache): float16 for the
    pixel track's 1001-d features (half the memory), float32 for states (whose ranges are
    wide: a float16 lateral velocity of 40 m/s is rounded to 1/32 m/s)."""
    return torch.float32 if isinstance(net, StateEncoder) else torch.float16


def make_encoder(cfg: RacingConfig) -> Encoder:
    """The run's encoder: ``FeatureNet`` (pixels) or ``StateEncoder`` (state)."""
    if cfg.obs == "state":
        return StateEncoder(cfg.state_width, cfg.action_dim, cfg.state_history,
                            cfg.state_history_actions)
    return FeatureNet(cfg.action_dim, input_size=cfg.feature_input_size,
                      feature_dim=cfg.feature_dim)


def make_actor(cfg: RacingConfig) -> Actor:
    """The run's actor on ``cfg.feature_width`` features: siamese on pixels, one vector on
    state; method ``sac``'s is a :class:`~regq_agent.sac.GaussianActor` (its forward is the
    deterministic action, as an ``Actor``'s)."""
    if cfg.method == "sac":
        return GaussianActor(cfg.feature_width, cfg.action_dim,  # type: ignore[return-value]
                             cfg.actor_hidden, siamese=cfg.obs == "pixels",
                             layer_norm=cfg.actor_layer_norm)
    return Actor(cfg.feature_width, cfg.action_dim, cfg.actor_hidden,
                 siamese=cfg.obs == "pixels", layer_norm=cfg.actor_layer_norm)


def make_residual(cfg: RacingConfig, pretrained: Actor) -> ResidualActor:
    """Method ``residual``'s actor, its residual at zero: around ``pretrained`` (frozen), or
    with ``residual_base`` "reference" around the reference's action in the state."""
    base = pretrained if cfg.residual_base == "pretrained" else ReferenceSlice(
        cfg.feature_width, cfg.action_dim, STATE_DIM)
    return ResidualActor(base, make_actor(cfg), cfg.residual_bound)


def actor_for_state(cfg: RacingConfig, state: Mapping[str, Any]) -> Actor | ResidualActor:
    """An actor to load ``state`` (an actor's ``state_dict``) into: the run's :func:`make_actor`,
    or for a residual run's learned actor a :class:`~regq_agent.residual.ResidualActor`
    (:func:`make_residual`)."""
    if is_residual_state(state):
        return make_residual(cfg, make_actor(cfg))
    if is_gaussian_state(state) and cfg.method != "sac":
        return make_actor(cfg.replace(method="sac"))
    return make_actor(cfg)


class ReferenceInState(gym.Wrapper[NDArray[np.float32], NDArray[np.float32],
                                   NDArray[np.float32], NDArray[np.float32]]):
    """The racing env's state with the reference's action after it: ``(S + d,)`` float32,
    ``[state, info["reference_action"]]`` at every reset and step (rewards, infos and actions
    untouched). ``residual_base="reference"`` runs see this observation, so that the residual
    can refine the reference's action and the replay keeps it beside each state."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        space = env.observation_space
        d = env.action_space.shape[0]  # type: ignore[index]
        assert isinstance(space, gym.spaces.Box) and len(space.shape) == 1, space
        self.observation_space = gym.spaces.Box(
            np.concatenate([space.low, -np.ones(d, np.float32)]),
            np.concatenate([space.high, np.ones(d, np.float32)]), dtype=np.float32)

    @staticmethod
    def _with_reference(obs: NDArray[Any], info: dict[str, Any]) -> NDArray[np.float32]:
        return np.concatenate([obs, info["reference_action"]]).astype(np.float32)

    def reset(self, **kwargs: Any) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """The env's reset, the reference's action appended to the state."""
        obs, info = self.env.reset(**kwargs)
        return self._with_reference(obs, info), info

    def step(self, action: Any) -> tuple[NDArray[np.float32], Any, bool, bool, dict[str, Any]]:
        """The env's step, the reference's action appended to the state."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._with_reference(obs, info), reward, terminated, truncated, info
