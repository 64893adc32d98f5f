"""Replay buffers.

* :class:`FeatureReplayBuffer` (Algorithm 1): stores the frozen feature network's output for
  every *step* once, as one float16 row, and derives transitions from row order: the step
  after row ``i`` is row ``i + 1``, the one before is ``i - 1`` unless ``i`` starts an episode
  (then the previous frame is the frame itself; docs/design.md). A transition ``(x_i, c_i, c_i^ref,
  r_i, x_{i+1})`` therefore costs one row, not the four feature vectors the siamese critic
  reads (``x_i, x_{i-1}, x_{i+1}`` and again ``x_i`` as the next state's previous frame).
* :class:`TransitionBuffer` (regularised DDPG): plain float32 arrays of
  ``(obs, action, ref_action, reward, next_obs, done)``.

Both evict the oldest entries first (FIFO) once full, sample uniformly with a caller-provided
``numpy.random.Generator`` or ``torch.Generator`` (reproducible), return typed batches of
float32 torch tensors, and have ``state_dict()`` / ``load_state_dict()`` for checkpoints.

>>> import numpy as np
>>> buf = FeatureReplayBuffer(capacity=100, feature_dim=4, action_dim=1)
>>> buf.add_episode(
...     feats=np.zeros((4, 4)), actions=np.zeros((3, 1)), ref_actions=np.zeros((3, 1)),
...     rewards=np.ones(3))
>>> len(buf), buf.num_steps
(3, 4)
>>> batch = buf.sample(2, np.random.default_rng(0))
>>> batch.feat.shape, batch.reward.shape
(torch.Size([2, 4]), torch.Size([2]))
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch
from torch import Tensor

__all__ = [
    "FeatureBatch",
    "FeatureReplayBuffer",
    "TransitionBatch",
    "TransitionBuffer",
]

Generator = np.random.Generator | torch.Generator
ArrayLike = np.ndarray | Tensor | float | list[float]


class FeatureBatch(NamedTuple):
    """A batch of racing transitions; all float32 tensors, ``B`` rows.

    The critic's input for ``(x_i, c_i)`` is ``(feat, prev_feat, action, prev_action)``; for the
    next state ``x_{i+1}`` it is ``(next_feat, next_prev_feat, pi(x_{i+1}), next_prev_action)``,
    where the next state's previous frame and action are the current ones.
    """

    feat: Tensor  #: ``f(x_i)``, ``(B, F)``
    prev_feat: Tensor  #: ``f(x_{i-1})`` (``f(x_i)`` at an episode start), ``(B, F)``
    action: Tensor  #: ``c_i``, ``(B, d)``
    prev_action: Tensor  #: ``c_{i-1}`` (``c_i`` at an episode start), ``(B, d)``
    ref_action: Tensor  #: ``c_i^ref = pi_hat(x_i)``, ``(B, d)``
    reward: Tensor  #: ``r_i``, ``(B,)``
    next_feat: Tensor  #: ``f(x_{i+1})``, ``(B, F)``
    next_prev_feat: Tensor  #: ``f(x_i)``, the next state's previous frame, ``(B, F)``
    next_prev_action: Tensor  #: ``c_i``, the next state's previous action, ``(B, d)``
    terminated: Tensor  #: 1.0 where ``x_{i+1}`` is terminal (no bootstrap), ``(B,)``


class TransitionBatch(NamedTuple):
    """A batch of DDPG transitions; float32 tensors, ``B`` rows."""

    obs: Tensor  #: ``(B, O)``
    action: Tensor  #: ``(B, d)``, normalised to ``[-1, 1]``
    ref_action: Tensor  #: ``(B, d)``, same units as ``action``
    reward: Tensor  #: ``(B,)``
    next_obs: Tensor  #: ``(B, O)``
    done: Tensor  #: ``(B,)``, 1.0 where ``next_obs`` is terminal


def _sample_indices(n: int, batch_size: int, generator: Generator | None) -> np.ndarray:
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


def _to_numpy(x: ArrayLike) -> np.ndarray:
    """A float32 numpy view/copy of an array, tensor or number."""
    if isinstance(x, Tensor):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float32)


def _as_array(name: str, x: ArrayLike, shape: tuple[int, ...]) -> np.ndarray:
    """``x`` as a float32 numpy array of exactly ``shape``; NaN/inf rejected."""
    arr = _to_numpy(x)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def _check_state(state: dict[str, Any], expected: dict[str, Any], kind: str) -> None:
    for key, value in expected.items():
        if key not in state:
            raise ValueError(f"{kind} state dict is missing {key!r}")
        if state[key] != value:
            raise ValueError(
                f"{kind} state dict has {key}={state[key]!r} but this buffer has {value!r}"
            )


class FeatureReplayBuffer:
    """Replay buffer of feature rows for the siamese actor-critic (Algorithm 1).

    Args:
        capacity: maximum number of stored *steps* (rows, frames); older rows are evicted
            first. A transition needs its row and the next one.
        feature_dim: ``F`` (1001).
        action_dim: ``d``.
        feature_dtype: storage dtype of features (float16 halves memory; batches are float32).
        device: where sampled batches are put.

    Storage per row: ``F`` features + action + reference action + reward + three flags, i.e.
    ``bytes_per_step = F * 2 + 2 * d * 4 + 4 + 3`` with float16 (2017 bytes for F=1001, d=1).

    Add data with :meth:`add_episode` (a whole episode, e.g. after batched feature
    extraction) or step by step with :meth:`begin_episode` + :meth:`add_step`.
    ``len(buffer)`` is the number of transitions that can be sampled.
    """

    def __init__(
        self,
        capacity: int,
        feature_dim: int = 1001,
        action_dim: int = 1,
        feature_dtype: torch.dtype = torch.float16,
        device: torch.device | str = "cpu",
    ) -> None:
        if capacity < 2:
            raise ValueError(f"capacity must be >= 2 steps, got {capacity}")
        if feature_dim < 1 or action_dim < 1:
            raise ValueError(
                f"feature_dim and action_dim must be >= 1, got {feature_dim}, {action_dim}"
            )
        if not feature_dtype.is_floating_point:
            raise ValueError(f"feature_dtype must be a float dtype, got {feature_dtype}")
        self.capacity = int(capacity)
        self.feature_dim = int(feature_dim)
        self.action_dim = int(action_dim)
        self.feature_dtype = feature_dtype
        self.device = torch.device(device)
        self._feat = torch.zeros(self.capacity, feature_dim, dtype=feature_dtype)
        self._action = torch.zeros(self.capacity, action_dim, dtype=torch.float32)
        self._ref_action = torch.zeros(self.capacity, action_dim, dtype=torch.float32)
        self._reward = torch.zeros(self.capacity, dtype=torch.float32)
        # is_first: row starts an episode (previous frame/action = its own);
        # has_next: an action was taken from this row and row+1 holds the resulting frame.
        self._is_first = torch.zeros(self.capacity, dtype=torch.bool)
        self._has_next = torch.zeros(self.capacity, dtype=torch.bool)
        self._terminated = torch.zeros(self.capacity, dtype=torch.bool)
        self._total = 0  # rows ever added; row with global id g lives at slot g % capacity
        self._open = False  # the newest row can still receive an action via add_step
        self._valid_cache: np.ndarray | None = None

    # ------------------------------------------------------------------ sizes
    @property
    def num_steps(self) -> int:
        """Rows (frames) currently stored."""
        return min(self._total, self.capacity)

    def __len__(self) -> int:
        """Number of transitions that can be sampled."""
        return int(self._valid_slots().size)

    @property
    def nbytes(self) -> int:
        """Bytes allocated for storage (all ``capacity`` rows)."""
        tensors = (
            self._feat,
            self._action,
            self._ref_action,
            self._reward,
            self._is_first,
            self._has_next,
            self._terminated,
        )
        return sum(t.element_size() * t.nelement() for t in tensors)

    @property
    def bytes_per_step(self) -> int:
        """Bytes stored per step (row)."""
        return self.nbytes // self.capacity

    # ------------------------------------------------------------------ adding
    def _push_row(self, feat: np.ndarray, is_first: bool) -> int:
        slot = self._total % self.capacity
        self._feat[slot] = torch.from_numpy(feat).to(self.feature_dtype)
        self._action[slot] = 0.0
        self._ref_action[slot] = 0.0
        self._reward[slot] = 0.0
        self._is_first[slot] = is_first
        self._has_next[slot] = False
        self._terminated[slot] = False
        self._total += 1
        self._valid_cache = None
        return slot

    def begin_episode(self, feat: ArrayLike) -> None:
        """Store the first frame ``f(x_0)``, shape ``(F,)``, of a new episode."""
        self._push_row(_as_array("feat", feat, (self.feature_dim,)), is_first=True)
        self._open = True

    def add_step(
        self,
        action: ArrayLike,
        ref_action: ArrayLike,
        reward: float,
        next_feat: ArrayLike,
        terminated: bool = False,
    ) -> None:
        """Record one env step from the newest frame.

        Args:
            action: ``c_i`` taken in the newest stored frame ``x_i``, ``(d,)``.
            ref_action: ``pi_hat(x_i)``, the reference action *for that frame*, ``(d,)``.
            reward: ``r_i``.
            next_feat: ``f(x_{i+1})``, ``(F,)``.
            terminated: ``x_{i+1}`` is terminal (after it, call :meth:`begin_episode`).
        """
        if not self._open:
            raise RuntimeError("add_step called before begin_episode (or after termination)")
        d = (self.action_dim,)
        action_arr = _as_array("action", action, d)
        ref_arr = _as_array("ref_action", ref_action, d)
        reward_arr = _as_array("reward", reward, ())
        next_arr = _as_array("next_feat", next_feat, (self.feature_dim,))
        slot = (self._total - 1) % self.capacity
        self._action[slot] = torch.from_numpy(action_arr)
        self._ref_action[slot] = torch.from_numpy(ref_arr)
        self._reward[slot] = float(reward_arr)
        self._terminated[slot] = bool(terminated)
        self._push_row(next_arr, is_first=False)
        self._has_next[slot] = True
        self._open = not terminated

    def add_episode(
        self,
        feats: ArrayLike,
        actions: ArrayLike,
        ref_actions: ArrayLike,
        rewards: ArrayLike,
        terminated: bool = False,
    ) -> None:
        """Store a whole episode of ``T`` steps at once.

        Args:
            feats: ``f(x_0) ... f(x_T)``, ``(T + 1, F)`` (the final frame included).
            actions: ``c_0 ... c_{T-1}``, ``(T, d)``.
            ref_actions: ``pi_hat(x_0) ... pi_hat(x_{T-1})``, ``(T, d)``.
            rewards: ``r_0 ... r_{T-1}``, ``(T,)``.
            terminated: ``x_T`` is terminal (False for the time-limited racing episodes).
        """
        feats_t = torch.as_tensor(
            feats.detach().cpu() if isinstance(feats, Tensor) else np.asarray(feats)
        )
        if feats_t.ndim != 2 or feats_t.shape[1] != self.feature_dim or feats_t.shape[0] < 2:
            raise ValueError(
                f"feats must have shape (T + 1, {self.feature_dim}) with T >= 1, "
                f"got {tuple(feats_t.shape)}"
            )
        if not torch.isfinite(feats_t).all():
            raise ValueError("feats contains NaN or inf")
        steps = feats_t.shape[0] - 1
        acts = _as_array("actions", actions, (steps, self.action_dim))
        refs = _as_array("ref_actions", ref_actions, (steps, self.action_dim))
        rews = _as_array("rewards", rewards, (steps,))
        if steps + 1 > self.capacity:
            raise ValueError(
                f"episode of {steps + 1} frames does not fit a buffer of {self.capacity} rows"
            )
        start = self._total
        slots = torch.arange(start, start + steps + 1) % self.capacity
        act_slots = slots[:-1]
        self._feat[slots] = feats_t.to(self.feature_dtype)
        self._action[slots] = 0.0
        self._ref_action[slots] = 0.0
        self._reward[slots] = 0.0
        self._action[act_slots] = torch.from_numpy(acts)
        self._ref_action[act_slots] = torch.from_numpy(refs)
        self._reward[act_slots] = torch.from_numpy(rews)
        self._is_first[slots] = False
        self._is_first[slots[0]] = True
        self._has_next[slots] = False
        self._has_next[act_slots] = True
        self._terminated[slots] = False
        self._terminated[slots[-2]] = bool(terminated)
        self._total += steps + 1
        self._open = False
        self._valid_cache = None

    # ------------------------------------------------------------------ sampling
    def _valid_slots(self) -> np.ndarray:
        """Slots whose transition is complete: next row stored and previous row still present."""
        if self._valid_cache is None:
            n = self.num_steps
            valid = self._has_next[:n].clone()
            if self._total > self.capacity:
                # the oldest row lost its previous row to eviction unless it starts an episode
                oldest = self._total % self.capacity
                if not self._is_first[oldest]:
                    valid[oldest] = False
            self._valid_cache = torch.nonzero(valid).flatten().numpy()
        return self._valid_cache

    def sample(self, batch_size: int, generator: Generator | None = None) -> FeatureBatch:
        """Uniformly sample ``batch_size`` transitions (with replacement).

        Args:
            batch_size: ``B``.
            generator: ``numpy.random.Generator`` or ``torch.Generator`` for reproducible
                draws (``None``: a fresh, unseeded numpy generator).
        """
        valid = self._valid_slots()
        idx = torch.from_numpy(valid[_sample_indices(valid.size, batch_size, generator)])
        prev = torch.where(self._is_first[idx], idx, (idx - 1) % self.capacity)
        nxt = (idx + 1) % self.capacity
        dev = self.device
        feat = self._feat[idx].float().to(dev)
        action = self._action[idx].to(dev)
        return FeatureBatch(
            feat=feat,
            prev_feat=self._feat[prev].float().to(dev),
            action=action,
            prev_action=self._action[prev].to(dev),
            ref_action=self._ref_action[idx].to(dev),
            reward=self._reward[idx].to(dev),
            next_feat=self._feat[nxt].float().to(dev),
            next_prev_feat=feat,
            next_prev_action=action,
            terminated=self._terminated[idx].float().to(dev),
        )

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        """Tensors and counters to restore the buffer exactly (only stored rows are kept)."""
        n = self.num_steps
        return {
            "kind": "FeatureReplayBuffer",
            "capacity": self.capacity,
            "feature_dim": self.feature_dim,
            "action_dim": self.action_dim,
            "feature_dtype": str(self.feature_dtype).removeprefix("torch."),
            "total": self._total,
            "open": self._open,
            "feat": self._feat[:n].clone(),
            "action": self._action[:n].clone(),
            "ref_action": self._ref_action[:n].clone(),
            "reward": self._reward[:n].clone(),
            "is_first": self._is_first[:n].clone(),
            "has_next": self._has_next[:n].clone(),
            "terminated": self._terminated[:n].clone(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict`; sizes must match this buffer's."""
        _check_state(
            state,
            {
                "kind": "FeatureReplayBuffer",
                "capacity": self.capacity,
                "feature_dim": self.feature_dim,
                "action_dim": self.action_dim,
            },
            "FeatureReplayBuffer",
        )
        n = min(int(state["total"]), self.capacity)
        for name in (
            "feat",
            "action",
            "ref_action",
            "reward",
            "is_first",
            "has_next",
            "terminated",
        ):
            src = state[name]
            dst = getattr(self, f"_{name}")
            if not isinstance(src, Tensor) or src.shape[0] != n or src.shape[1:] != dst.shape[1:]:
                raise ValueError(f"FeatureReplayBuffer state dict: {name!r} has a wrong shape")
            dst[:n] = src.to(dst.dtype)
        self._total = int(state["total"])
        self._open = bool(state["open"])
        self._valid_cache = None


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
            _to_numpy(obs)[None],
            _to_numpy(action)[None],
            _to_numpy(ref_action)[None],
            np.asarray([reward], dtype=np.float32),
            _to_numpy(next_obs)[None],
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
        obs_a = _to_numpy(obs)
        if obs_a.ndim != 2:
            raise ValueError(f"obs must have shape (N, {self.obs_dim}), got {obs_a.shape}")
        n = obs_a.shape[0]
        obs_a = _as_array("obs", obs_a, (n, self.obs_dim))
        act = _as_array("action", action, (n, self.action_dim))
        ref = _as_array("ref_action", ref_action, (n, self.action_dim))
        rew = _as_array("reward", reward, (n,))
        nxt = _as_array("next_obs", next_obs, (n, self.obs_dim))
        dne = _as_array("done", done, (n,))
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
        idx = _sample_indices(len(self), batch_size, generator)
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
        _check_state(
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
