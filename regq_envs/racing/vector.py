"""A native vector env of the racing task: N cars stepped in one process, or split over workers.

    envs = gym.make_vec("RegQRacing-v0", num_envs=8, vectorization_mode="vector_entry_point")
    envs = gym.make_vec("RegQRacing-v0", num_envs=32, vectorization_mode="vector_entry_point",
                        num_workers=2)              # both cores: 16 cars in each process

Same kwargs as ``gym.make("RegQRacing-v0", ...)`` (plus ``max_episode_steps``, default the
registered 3000, ``num_workers`` and ``worker_spin_s``). It follows Gymnasium 1.x's
conventions: batched observations ``(N, H, W, 3)`` uint8, rewards / terminations /
truncations ``(N,)``, infos as a dict of arrays with ``_key`` masks, and next-step autoreset
(the step after an episode ends resets that car and returns its reset observation with reward
0). With the same seeds it gives the same observations, rewards, flags and infos as
``SyncVectorEnv`` of N single envs.

With ``num_workers = W > 1`` the cars are split into W contiguous groups: this process steps
the first while W - 1 worker processes step the others, and observations come back through one
shared-memory array, so a step costs one message per worker instead of one per car
(``AsyncVectorEnv``). Between steps a worker polls for ``worker_spin_s`` before it sleeps.
"""

from __future__ import annotations

import contextlib
import itertools
import multiprocessing as mp
import time
from multiprocessing.connection import Connection
from multiprocessing.shared_memory import SharedMemory
from typing import Any, ClassVar

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from regq_envs.racing.env import RegQRacing

__all__ = ["RegQRacingVectorEnv"]


class _Missing:
    """Marks a car whose info lacks a key (an instance survives pickling as an instance)."""


_MISSING = _Missing()


def _empty(first: Any, n: int) -> NDArray[Any]:
    """The (n, ...) array Gymnasium's ``VectorEnv._add_info`` batches values like ``first``
    into: its own dtype for Python and NumPy scalars and for arrays, objects otherwise."""
    if type(first) in (int, float, bool) or isinstance(first, np.number):
        return np.zeros(n, dtype=type(first))
    if isinstance(first, np.ndarray):
        return np.zeros((n, *first.shape), dtype=first.dtype)
    return np.full(n, None, dtype=object)


def _typed(col: list[Any]) -> NDArray[Any] | None:
    """A column whose values share one scalar type (or one array shape and dtype) as the
    array Gymnasium would batch it into, else ``None``."""
    first = col[0]
    if isinstance(first, dict) or len(set(map(type, col))) != 1:
        return None
    if isinstance(first, np.ndarray):
        if any(v.shape != first.shape or v.dtype != first.dtype for v in col):
            return None
        return np.stack(col)
    if type(first) in (int, float, bool) or isinstance(first, np.number):
        return np.array(col, dtype=type(first))
    return None


def info_columns(per_env: list[dict[str, Any]]) -> dict[str, NDArray[Any] | list[Any]]:
    """Per-car info dicts as one column per key, what a worker sends: the batched array where
    every car has the key with values of one type, else the raw values (``_MISSING`` where a
    car lacks the key), so that the dtype is then chosen from the first car of all workers."""
    keys = dict.fromkeys(k for info in per_env for k in info)
    columns: dict[str, NDArray[Any] | list[Any]] = {}
    for k in keys:
        col = [info.get(k, _MISSING) for info in per_env]
        typed = None if k == "final_obs" else _typed(col)
        columns[k] = col if typed is None else typed
    return columns


def concat_columns(parts: list[dict[str, NDArray[Any] | list[Any]]], sizes: list[int]
                   ) -> dict[str, NDArray[Any] | list[Any]]:
    """The columns of consecutive groups of cars (``sizes`` cars each) as one."""
    if len(parts) == 1:
        return parts[0]
    keys = dict.fromkeys(k for part in parts for k in part)
    columns: dict[str, NDArray[Any] | list[Any]] = {}
    for k in keys:
        got = [part.get(k) for part in parts]
        arrays = [c for c in got if isinstance(c, np.ndarray)]
        if len(arrays) == len(got) and len({(c.dtype, c.shape[1:]) for c in arrays}) == 1:
            columns[k] = np.concatenate(arrays)
        else:
            columns[k] = [v for c, m in zip(got, sizes, strict=True)
                          for v in ([_MISSING] * m if c is None else list(c))]
    return columns


def stack_columns(columns: dict[str, NDArray[Any] | list[Any]]) -> dict[str, Any]:
    """Info columns as one vector info dict: the keys, ``_key`` masks, dtypes and nesting of
    Gymnasium's ``VectorEnv._add_info`` applied car by car."""
    out: dict[str, Any] = {}
    for key, col in columns.items():
        n = len(col)
        if isinstance(col, np.ndarray):
            out[key], out[f"_{key}"] = col, np.ones(n, dtype=np.bool_)
            continue
        present = [i for i, v in enumerate(col) if not isinstance(v, _Missing)]
        first = col[present[0]]
        if key != "final_obs" and isinstance(first, dict):
            array: Any = stack_columns(info_columns(
                [{} if isinstance(v, _Missing) else v for v in col]))
        else:
            array = np.full(n, None, dtype=object) if key == "final_obs" else _empty(first, n)
            for i in present:
                array[i] = col[i]
        mask = np.zeros(n, dtype=np.bool_)
        mask[present] = True
        out[key], out[f"_{key}"] = array, mask
    return out


class _Cars:
    """N unwrapped cars with the TimeLimit and the autoreset of a Gymnasium vector env."""

    def __init__(self, n: int, max_episode_steps: int | None, kwargs: dict[str, Any],
                 same_step: bool = False) -> None:
        # one Track object: its walls, racing line and pre-rendered image are built once
        track = RegQRacing._make_track(kwargs.get("track", "default"))
        self.envs = [RegQRacing(**{**kwargs, "track": track}) for _ in range(n)]
        self.max_steps = max_episode_steps
        self.same_step = same_step
        self.elapsed = np.zeros(n, dtype=np.int64)
        self.autoreset = np.zeros(n, dtype=bool)

    def reset(self, seeds: list[int | None], options: dict[str, Any] | None,
              out: NDArray[np.uint8]) -> dict[str, NDArray[Any] | list[Any]]:
        """Reset every car into ``out``; their infos as :func:`info_columns`."""
        infos = []
        for i, (env, seed) in enumerate(zip(self.envs, seeds, strict=True)):
            out[i], info = env.reset(seed=seed, options=options)
            infos.append(info)
        self.elapsed[:] = 0
        self.autoreset[:] = False
        return info_columns(infos)

    def step(self, actions: NDArray[np.float32], out: NDArray[np.uint8]
             ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_],
                        dict[str, NDArray[Any] | list[Any]]]:
        """Step every car into ``out``; rewards, terminations, truncations (N,) and the cars'
        infos as :func:`info_columns` (same-step mode: an ended episode's ``final_obs`` and
        ``final_info`` beside the reset's info)."""
        n = len(self.envs)
        rewards = np.zeros(n)
        terms, truncs = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        infos = []
        for i, env in enumerate(self.envs):
            if self.autoreset[i]:
                out[i], info = env.reset()
                self.elapsed[i] = 0
            else:
                out[i], rewards[i], terms[i], truncs[i], info = env.step(actions[i])
                self.elapsed[i] += 1
                if self.max_steps is not None and self.elapsed[i] >= self.max_steps:
                    truncs[i] = True
                if self.same_step and (terms[i] or truncs[i]):
                    final = {"final_obs": out[i].copy(), "final_info": info}
                    out[i], info = env.reset()
                    self.elapsed[i] = 0
                    info = {**info, **final}
            infos.append(info)
        self.autoreset = (terms | truncs) & (not self.same_step)
        return rewards, terms, truncs, info_columns(infos)

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _next_command(conn: Connection, spin_s: float) -> tuple[Any, ...]:
    """The next message on ``conn``: polled for up to ``spin_s`` seconds (a core left idle
    between steps comes back with cold caches), then waited for."""
    deadline = time.perf_counter() + spin_s
    while time.perf_counter() < deadline and not conn.poll():
        pass
    return conn.recv()


def _worker(conn: Connection, shm_name: str, shape: tuple[int, ...], lo: int, hi: int,
            max_steps: int | None, kwargs: dict[str, Any], same_step: bool,
            spin_s: float) -> None:
    # (no cv2.setNumThreads here: in a forked child it waits for the parent's pool threads,
    # which the fork did not copy, forever)
    shm = SharedMemory(name=shm_name)
    obs = np.ndarray(shape, dtype=np.uint8, buffer=shm.buf)[lo:hi]
    cars = _Cars(hi - lo, max_steps, kwargs, same_step)
    try:
        while True:
            cmd, *args = _next_command(conn, spin_s)
            if cmd == "reset":
                conn.send(cars.reset(args[0], args[1], obs))
            elif cmd == "step":
                conn.send(cars.step(args[0], obs))
            else:
                break
    except (EOFError, KeyboardInterrupt):
        pass
    finally:
        cars.close()
        del obs
        shm.close()


class RegQRacingVectorEnv(VectorEnv):
    """``num_envs`` racing cars as one :class:`gymnasium.vector.VectorEnv` (see module doc).

    Args:
        num_envs: N cars.
        num_workers: processes that step the cars, this one included (1: all cars here; W:
            W contiguous groups, the first stepped here, the others by W - 1 subprocesses).
        max_episode_steps: truncation length (``None``: none).
        autoreset_mode: ``NEXT_STEP`` (Gymnasium 1.x's default) or ``SAME_STEP`` (an ended
            episode's last observation and info in ``infos["final_obs"]``,
            ``infos["final_info"]``, the reset observation returned at once).
        worker_spin_s: how long a subprocess polls for the next step before it sleeps,
            seconds (0: it sleeps at once and leaves its core to others between steps).
        context: the workers' ``multiprocessing`` start method (``None``: the platform's
            default; as ``AsyncVectorEnv``'s ``context``).
        **kwargs: ``RegQRacing``'s arguments, the same for every car.
    """

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.NEXT_STEP,
                                          "render_modes": []}

    def __init__(self, num_envs: int, num_workers: int = 1, max_episode_steps: int | None = 3000,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 worker_spin_s: float = 0.002, context: str | None = None,
                 **kwargs: Any) -> None:
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if not isinstance(num_workers, int) or not 1 <= num_workers <= num_envs:
            raise ValueError(f"num_workers must be an int in [1, num_envs], got {num_workers!r}")
        if not isinstance(worker_spin_s, int | float) or not 0 <= worker_spin_s <= 1:
            raise ValueError(f"worker_spin_s must be in [0, 1] seconds, got {worker_spin_s!r}")
        if kwargs.get("render_mode") is not None:
            raise ValueError("the vector env does not render; use single envs for videos")
        mode = AutoresetMode(autoreset_mode)
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode must be next-step or same-step, got {mode}")
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        same_step = mode == AutoresetMode.SAME_STEP
        self._slices = self._split(num_envs, num_workers)
        self._sizes = [hi - lo for lo, hi in self._slices]
        # the first group is stepped here; its first car gives the spaces
        self._cars = _Cars(self._sizes[0], max_episode_steps, kwargs, same_step)
        first = self._cars.envs[0]
        self.num_envs = num_envs
        self.num_workers = num_workers
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(first.observation_space, num_envs)
        self.action_space = batch_space(first.action_space, num_envs)
        self._shape = (num_envs, *self.single_observation_space.shape)
        self._closed = False
        self._conns: list[Connection] = []
        self._procs: list[mp.process.BaseProcess] = []
        if num_workers == 1:
            self._shm: SharedMemory | None = None
            self._obs = np.zeros(self._shape, dtype=np.uint8)
            return
        self._shm = SharedMemory(create=True, size=int(np.prod(self._shape)))
        self._obs = np.ndarray(self._shape, dtype=np.uint8, buffer=self._shm.buf)
        ctx = mp.get_context(context)
        for lo, hi in self._slices[1:]:
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_worker, daemon=True, args=(
                child, self._shm.name, self._shape, lo, hi, max_episode_steps, kwargs,
                same_step, float(worker_spin_s)))
            proc.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(proc)

    @staticmethod
    def _split(n: int, w: int) -> list[tuple[int, int]]:
        """W contiguous, near-equal groups of the n cars (``[lo, hi)`` index pairs)."""
        bounds = np.linspace(0, n, w + 1).round().astype(int)
        return [(int(lo), int(hi)) for lo, hi in itertools.pairwise(bounds)]

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[NDArray[np.uint8], dict[str, Any]]:
        """Reset every car (``seed`` int: car i gets ``seed + i``); partial resets (a
        ``reset_mask`` option) are not supported."""
        if options and "reset_mask" in options:
            raise NotImplementedError("reset_mask is not supported by RegQRacingVectorEnv")
        if seed is None or isinstance(seed, int):
            seeds = [None if seed is None else seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"need {self.num_envs} seeds, got {len(seeds)}")
        for conn, (lo, hi) in zip(self._conns, self._slices[1:], strict=True):
            conn.send(("reset", seeds[lo:hi], options))
        lo, hi = self._slices[0]
        parts = [self._cars.reset(seeds[lo:hi], options, self._obs[lo:hi])]
        parts += [conn.recv() for conn in self._conns]
        return self._obs.copy(), stack_columns(concat_columns(parts, self._sizes))

    def step(self, actions: NDArray[np.float32]) -> tuple[
            NDArray[np.uint8], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_],
            dict[str, Any]]:
        """One step of every car (next-step autoreset for the cars whose episode ended)."""
        actions = np.asarray(actions, dtype=np.float32).reshape(self.action_space.shape)
        for conn, (lo, hi) in zip(self._conns, self._slices[1:], strict=True):
            conn.send(("step", actions[lo:hi]))
        lo, hi = self._slices[0]
        parts = [self._cars.step(actions[lo:hi], self._obs[lo:hi])]
        parts += [conn.recv() for conn in self._conns]
        rewards = np.concatenate([p[0] for p in parts])
        terms = np.concatenate([p[1] for p in parts])
        truncs = np.concatenate([p[2] for p in parts])
        infos = stack_columns(concat_columns([p[3] for p in parts], self._sizes))
        return self._obs.copy(), rewards, terms, truncs, infos

    def close_extras(self, **kwargs: Any) -> None:
        """Stop the workers and free the shared memory."""
        if self._closed:
            return
        self._closed = True
        self._cars.close()
        for conn in self._conns:
            with contextlib.suppress(BrokenPipeError, OSError):
                conn.send(("close",))
        for proc in self._procs:
            proc.join(timeout=5)
        if self._shm is not None:
            del self._obs
            self._shm.close()
            self._shm.unlink()
