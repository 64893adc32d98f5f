"""Replay storage shared by the agents: uniform sampling and state checks, and
:class:`TransitionBuffer`, plain float32 arrays of ``(obs, action, ref_action, reward, next_obs,
done)`` for regularised DDPG. The racing agent's step-row layout is
:class:`regq_agent.racing.replay.FeatureReplayBuffer`.

Buffers evict the oldest entries first (FIFO) once full, sample uniformly with a caller-provided
``numpy.random.Generator`` or ``torch.Generator`` (reproducible), return typed batches of
float32 torch tensors, and have ``state_dict()`` / ``load_state_dict()`` for checkpoints.

>>> import numpy as np
>>> buf = TransitionBuffer(capacity=10, obs_dim=2, action_dim=1)
>>> buf.extend(np.zeros((3, 2)), np.zeros((3, 1)), np.zeros((3, 1)), np.ones(3),
...            np.zeros((3, 2)), np.zeros(3))
>>> len(buf), buf.sample(2, np.random.default_rng(0)).obs.shape
(3, torch.Size([2, 2]))
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch
from torch import Tensor

__all__ = [
    "ArrayLike",
    "Generator",
    "TransitionBatch",
    "TransitionBuffer",
    "as_array",
    "check_state",
    "sample_indices",
    "to_numpy",
]

Generator = np.random.Generator | torch.Generator
ArrayLike = np.ndarray | Tensor | float | list[float]


class TransitionBatch(NamedTuple):
    """A batch of DDPG transitions; float32 tensors, ``B`` rows."""

    obs: Tensor  #: ``(B, O)``
    action: Tensor  #: ``(B, d)``, normalised to ``[-1, 1]``
    ref_action: Tensor  #: ``(B, d)``, same units as ``action``
    reward: Tensor  #: ``(B,)``
    next_obs: Tensor  #: ``(B, O)``
    done: Tensor  #: ``(B,)``, 1.0 where ``next_obs`` is terminal


def sample_indices(n: int, batch_size: int, generator: Generator | None) -> np.ndarray:
    """``batch_size`` uniform draws (with replacement) from ``range(n)`` as int64."""
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    if n < 1:
        raise ValueError("cannot sample from an empty replay buffer")
    if isinstance(generator, torch.Generator):
        return torch.randint(n, (batch_size,), generator=generator).numpy()
    if generator is None or isinstance(generator, np.random.Generator):
        rng = generator if generator is not None else np.random.default_rng()
        return rng.integers(0, n, size=batch_size, dtype=np.int64)
    raise TypeError(
        f"generator must be a numpy.random.Generator or torch.Generator, got "
        f"{type(generator).__name__}"
    )


def to_numpy(x: ArrayLike) -> np.ndarray:
    """A float32 numpy view/copy of an array, tensor or number."""
    if isinstance(x, Tensor):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float32)


def as_array(name: str, x: ArrayLike, shape: tuple[int, ...]) -> np.ndarray:
    """``x`` as a float32 numpy array of exactly ``shape``; NaN/inf rejected."""
    arr = to_numpy(x)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def check_state(state: dict[str, Any], expected: dict[str, Any], kind: str) -> None:
    for key, value in expected.items():
        if key not in state:
            raise ValueError(f"{kind} state dict is missing {key!r}")
        if state[key] != value:
            raise ValueError(
                f"{kind} state dict has {key}={state[key]!r} but this buffer has {value!r}"
            )


class TransitionBuffer:
    """FIFO replay buffer of low-dimensional transitions for regularised DDPG.

    Args:
        capacity: maximum number of transitions.
        obs_dim: ``O`` (flatten Dict observations before storing).
        action_dim: ``d``.
        device: where sampled batches are put.

    Arrays (float32 numpy, ``capacity`` rows): ``obs``, ``action``, ``ref_action``, ``reward``,
    ``next_obs``, ``done``.
    """

    _FIELDS = ("obs", "action", "ref_action", "reward", "next_obs", "done")

    def __init__(
        self, capacity: int, obs_dim: int, action_dim: int, device: torch.device | str = "cpu"
    ) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        if obs_dim < 1 or action_dim < 1:
            raise ValueError(f"obs_dim and action_dim must be >= 1, got {obs_dim}, {action_dim}")
        self.capacity = int(capacity)
        self.obs_dim = int(obs_dim)
        self.action_dim = int(action_dim)
        self.device = torch.device(device)
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.action = np.zeros((capacity, action_dim), dtype=np.float32)
        self.ref_action = np.zeros((capacity, action_dim), dtype=np.float32)
        self.reward = np.zeros(capacity, dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.done = np.zeros(capacity, dtype=np.float32)
        self._total = 0

    def __len__(self) -> int:
        """Transitions currently stored."""
        return min(self._total, self.capacity)

    @property
    def nbytes(self) -> int:
        """Bytes allocated for storage."""
        return sum(getattr(self, f).nbytes for f in self._FIELDS)

    def add(
        self,
        obs: ArrayLike,
        action: ArrayLike,
        ref_action: ArrayLike,
        reward: float,
        next_obs: ArrayLike,
        done: bool,
    ) -> None:
        """Store one transition (``obs``/``next_obs`` ``(O,)``, actions ``(d,)``)."""
        self.extend(
            to_numpy(obs)[None],
            to_numpy(action)[None],
            to_numpy(ref_action)[None],
            np.asarray([reward], dtype=np.float32),
            to_numpy(next_obs)[None],
            np.asarray([done], dtype=np.float32),
        )

    def extend(
        self,
        obs: ArrayLike,
        action: ArrayLike,
        ref_action: ArrayLike,
        reward: ArrayLike,
        next_obs: ArrayLike,
        done: ArrayLike,
    ) -> None:
        """Store ``N`` transitions at once (leading dimension ``N`` on every argument)."""
        obs_a = to_numpy(obs)
        if obs_a.ndim != 2:
            raise ValueError(f"obs must have shape (N, {self.obs_dim}), got {obs_a.shape}")
        n = obs_a.shape[0]
        obs_a = as_array("obs", obs_a, (n, self.obs_dim))
        act = as_array("action", action, (n, self.action_dim))
        ref = as_array("ref_action", ref_action, (n, self.action_dim))
        rew = as_array("reward", reward, (n,))
        nxt = as_array("next_obs", next_obs, (n, self.obs_dim))
        dne = as_array("done", done, (n,))
        if n > self.capacity:  # only the newest `capacity` survive anyway
            obs_a, act, ref, rew, nxt, dne = (
                a[-self.capacity :] for a in (obs_a, act, ref, rew, nxt, dne)
            )
            self._total += n - self.capacity
            n = self.capacity
        slots = (self._total + np.arange(n)) % self.capacity
        self.obs[slots] = obs_a
        self.action[slots] = act
        self.ref_action[slots] = ref
        self.reward[slots] = rew
        self.next_obs[slots] = nxt
        self.done[slots] = dne
        self._total += n

    def sample(self, batch_size: int, generator: Generator | None = None) -> TransitionBatch:
        """Uniformly sample ``batch_size`` transitions (with replacement) as float32 tensors."""
        idx = sample_indices(len(self), batch_size, generator)
        dev = self.device
        return TransitionBatch(
            *(torch.from_numpy(getattr(self, f)[idx]).to(dev) for f in self._FIELDS)
        )

    def state_dict(self) -> dict[str, Any]:
        """Arrays (as tensors, only the stored rows) and counters."""
        n = len(self)
        state: dict[str, Any] = {
            "kind": "TransitionBuffer",
            "capacity": self.capacity,
            "obs_dim": self.obs_dim,
            "action_dim": self.action_dim,
            "total": self._total,
        }
        for f in self._FIELDS:
            state[f] = torch.from_numpy(getattr(self, f)[:n].copy())
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict`; sizes must match this buffer's."""
        check_state(
            state,
            {
                "kind": "TransitionBuffer",
                "capacity": self.capacity,
                "obs_dim": self.obs_dim,
                "action_dim": self.action_dim,
            },
            "TransitionBuffer",
        )
        n = min(int(state["total"]), self.capacity)
        for f in self._FIELDS:
            src = state[f]
            dst = getattr(self, f)
            if not isinstance(src, Tensor) or src.shape[0] != n or src.shape[1:] != dst.shape[1:]:
                raise ValueError(f"TransitionBuffer state dict: {f!r} has a wrong shape")
            dst[:n] = src.numpy()
        self._total = int(state["total"])
