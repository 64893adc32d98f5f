"""A native vector env of the racing task: N cars stepped in one process, or split over workers.

    envs = gym.make_vec("RegQRacing-v1", num_envs=8, vectorization_mode="vector_entry_point")
    with gym.make_vec("RegQRacing-v1", num_envs=32, vectorization_mode="vector_entry_point",
                      num_workers=2) as envs:       # both cores: 16 cars in each process
        obs, infos = envs.reset(seed=0)             # closed when the block ends

Same kwargs as ``gym.make("RegQRacing-v1", ...)`` (plus ``max_episode_steps``, default the
registered 3000, ``num_workers`` and ``worker_spin_s``). ``gym.make_vec`` hands the class the
id's registered kwargs, so its cars follow that id's rules. Made directly,
``RegQRacingVectorEnv(n, ...)`` has :class:`~regq_envs.racing.env.RegQRacing`'s own defaults,
which are v0's rules (wrong-way steps pay, no wrong-way recovery); for v1's, use
``gym.make_vec("RegQRacing-v1", ...)`` or pass ``**regq_envs.registration.RACING_V1_KWARGS``.

It follows Gymnasium 1.x's conventions: batched observations ``(N, H, W, 3)`` uint8, rewards /
terminations / truncations ``(N,)``, infos as a dict of arrays with ``_key`` masks, and
next-step autoreset (the step after an episode ends resets that car and returns its reset
observation with reward 0). With the same seeds it gives the same observations, rewards,
flags and infos as ``SyncVectorEnv`` of N single envs.

With ``num_workers = W > 1`` the cars are split into W contiguous groups: this process steps
the first while W - 1 worker processes step the others, and observations come back through one
shared-memory array, so a step costs one message per worker instead of one per car
(``AsyncVectorEnv``). Between steps a worker polls for ``worker_spin_s`` before it sleeps, and
this process polls as long for the workers' replies. An exception in a worker is raised
here, as itself, with a note naming the worker and its cars and holding its traceback (the
worker stays up); a worker that died raises ``RuntimeError``.

An env that is never closed is closed when it is garbage-collected or, at the latest, when the
interpreter exits (as ``AsyncVectorEnv``): its workers stop and its shared memory, named
``regq_vec_<pid>_<hex>`` (in ``/dev/shm`` on Linux), is unlinked by the process that made it,
never by a worker or a forked child.
"""

from __future__ import annotations

import contextlib
import itertools
import multiprocessing as mp
import os
import pickle
import secrets
import select
import time
import traceback
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.shared_memory import SharedMemory
from typing import Any, ClassVar

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from regq_envs.numeric import is_integer, is_real
from regq_envs.racing.env import RegQRacing
from regq_envs.racing.infos import (
    Column,
    concat_columns,
    info_columns,
    pack_columns,
    stack_columns,
)
from regq_envs.racing.options import make_track

__all__ = ["RegQRacingVectorEnv"]


_STEP = pickle.dumps(("step",), protocol=pickle.HIGHEST_PROTOCOL)  #: the step command, pickled once


@dataclass(frozen=True)
class _Slots:
    """Views of one block of memory (shared with the workers when there are any) that a step
    reads its actions from and writes its results into: ``obs`` (n, *obs_shape) of the
    observation space's dtype (uint8 pixels (n, H, W, 3), or float32 state vectors),
    ``actions`` (n, A) float32, ``rewards`` (n,) float64, ``terms`` and ``truncs`` (n,) bool."""

    obs: NDArray[Any]
    actions: NDArray[np.float32]
    rewards: NDArray[np.float64]
    terms: NDArray[np.bool_]
    truncs: NDArray[np.bool_]

    @staticmethod
    def fields(n: int, obs_shape: tuple[int, ...], act_shape: tuple[int, ...],
               obs_dtype: str = "uint8") -> list[tuple[str, tuple[int, ...], Any]]:
        return [("obs", (n, *obs_shape), np.dtype(obs_dtype)),
                ("actions", (n, *act_shape), np.float32),
                ("rewards", (n,), np.float64), ("terms", (n,), np.bool_),
                ("truncs", (n,), np.bool_)]

    @staticmethod
    def _padded(shape: tuple[int, ...], dt: Any) -> int:
        """A field's bytes rounded up to a multiple of 64 (so every field starts aligned)."""
        return -(-int(np.prod(shape)) * np.dtype(dt).itemsize // 64) * 64

    @classmethod
    def nbytes(cls, n: int, obs_shape: tuple[int, ...], act_shape: tuple[int, ...],
               obs_dtype: str = "uint8") -> int:
        """The block's size in bytes."""
        return sum(cls._padded(shape, dt)
                   for _, shape, dt in cls.fields(n, obs_shape, act_shape, obs_dtype))

    @classmethod
    def on(cls, buf: Any, n: int, obs_shape: tuple[int, ...], act_shape: tuple[int, ...],
           obs_dtype: str = "uint8") -> _Slots:
        """The views of the block in ``buf`` (a buffer of :meth:`nbytes` bytes)."""
        views, offset = {}, 0
        for name, shape, dt in cls.fields(n, obs_shape, act_shape, obs_dtype):
            views[name] = np.ndarray(shape, dtype=dt, buffer=buf, offset=offset)
            offset += cls._padded(shape, dt)
        return cls(**views)

    def __getitem__(self, sl: slice) -> _Slots:
        """The views of cars ``sl`` only."""
        return _Slots(self.obs[sl], self.actions[sl], self.rewards[sl], self.terms[sl],
                      self.truncs[sl])


class _Cars:
    """N unwrapped cars with the TimeLimit and the autoreset of a Gymnasium vector env."""

    def __init__(self, n: int, max_episode_steps: int | None, kwargs: dict[str, Any],
                 same_step: bool = False) -> None:
        # one Track object: its walls, racing line and pre-rendered image are built once
        track = make_track(kwargs.get("track", "default"))
        self.envs = [RegQRacing(**{**kwargs, "track": track}) for _ in range(n)]
        self.max_steps = max_episode_steps
        self.same_step = same_step
        self.elapsed = np.zeros(n, dtype=np.int64)
        self.autoreset = np.zeros(n, dtype=bool)

    def reset(self, seeds: list[int | None], options: dict[str, Any] | None,
              slots: _Slots) -> dict[str, Column]:
        """Reset every car into ``slots.obs``; their infos as :func:`info_columns`."""
        infos = []
        for i, (env, seed) in enumerate(zip(self.envs, seeds, strict=True)):
            slots.obs[i], info = env.reset(seed=seed, options=options)
            infos.append(info)
        self.elapsed[:] = 0
        self.autoreset[:] = False
        return pack_columns(info_columns(infos))

    def step(self, slots: _Slots) -> dict[str, Column]:
        """Step every car with ``slots.actions``, writing ``slots``' observations, rewards,
        terminations and truncations; returns the cars' infos as :func:`info_columns`
        (same-step mode: an ended episode's ``final_obs`` and ``final_info`` beside the reset's
        info)."""
        out = slots.obs
        rewards, terms, truncs = slots.rewards, slots.terms, slots.truncs
        rewards[:] = 0.0
        terms[:] = False
        truncs[:] = False
        # what RegQRacing.step's own check makes of finite actions of the right shape
        actions = np.clip(slots.actions, -1.0, 1.0).astype(np.float64).tolist()
        infos = []
        for i, env in enumerate(self.envs):
            if self.autoreset[i]:
                out[i], info = env.reset()
                self.elapsed[i] = 0
            else:
                rewards[i], info = env._advance(actions[i])
                env._observe_into(out[i])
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
        return pack_columns(info_columns(infos))

    def close(self) -> None:
        for env in self.envs:
            env.close()


class _Waiter:
    """Reads the next message of one connection, polling for up to ``spin_s`` seconds first
    (a process that sleeps between steps runs its next one markedly slower on these VMs), then
    blocking. The poll is one ``poll(2)`` call on a poller made once, where the platform has
    one (``Connection.poll`` builds a selector per call)."""

    def __init__(self, conn: Connection, spin_s: float) -> None:
        self.conn = conn
        self.spin_s = spin_s
        self._poller: Any = None
        if spin_s > 0 and hasattr(select, "poll"):
            self._poller = select.poll()
            self._poller.register(conn.fileno(), select.POLLIN)

    def __call__(self) -> Any:
        if self.spin_s > 0:
            deadline = time.perf_counter() + self.spin_s
            ready = self._poller.poll if self._poller is not None else self.conn.poll
            while not ready(0) and time.perf_counter() < deadline:
                pass
        return self.conn.recv()


def _worker(conn: Connection, shm_name: str,
            layout: tuple[int, tuple[int, ...], tuple[int, ...], str],
            lo: int, hi: int, max_steps: int | None, kwargs: dict[str, Any], same_step: bool,
            spin_s: float) -> None:
    """Step cars ``[lo, hi)`` on command; every command gets one reply, ``("ok", columns)`` or
    ``("error", exception, traceback text)`` (the worker stays up after an error)."""
    # (no cv2.setNumThreads here: in a forked child it waits for the parent's pool threads,
    # which the fork did not copy, forever)
    shm = SharedMemory(name=shm_name)
    slots = _Slots.on(shm.buf, *layout)[lo:hi]
    cars = _Cars(hi - lo, max_steps, kwargs, same_step)
    next_command = _Waiter(conn, spin_s)
    try:
        while True:
            cmd, *args = next_command()
            if cmd not in ("step", "reset"):
                break
            try:
                reply = ("ok", cars.step(slots) if cmd == "step"
                         else cars.reset(args[0], args[1], slots))
            except Exception as exc:  # handed to the caller, which re-raises it
                reply = ("error", exc, traceback.format_exc())
            try:
                conn.send(reply)
            except (pickle.PicklingError, TypeError, AttributeError):  # an unpicklable exception
                conn.send(("error", RuntimeError(repr(reply[1])), reply[2]))
    except (EOFError, KeyboardInterrupt):
        pass
    finally:
        cars.close()
        del slots
        shm.close()


class RegQRacingVectorEnv(VectorEnv):
    """``num_envs`` racing cars as one :class:`gymnasium.vector.VectorEnv` (see module doc).

    Made directly, its cars have ``RegQRacing``'s own defaults: v0's rules, not the
    benchmark's v1; ``gym.make_vec("RegQRacing-v1", ...)`` passes v1's. A ``with`` block
    closes it, as ``close()`` does.

    Args:
        num_envs: N cars.
        num_workers: processes that step the cars, this one included (1: all cars here; W:
            W contiguous groups, the first stepped here, the others by W - 1 subprocesses).
        max_episode_steps: truncation length (``None``: none).
        autoreset_mode: ``NEXT_STEP`` (Gymnasium 1.x's default) or ``SAME_STEP`` (an ended
            episode's last observation and info in ``infos["final_obs"]``,
            ``infos["final_info"]``, the reset observation returned at once).
        worker_spin_s: how long a subprocess polls for the next step before it sleeps, and
            this process for a subprocess's reply, seconds (0: both sleep at once and leave
            their core to others while they wait).
        context: the workers' ``multiprocessing`` start method (``None``: the platform's
            default; as ``AsyncVectorEnv``'s ``context``).
        **kwargs: ``RegQRacing``'s arguments, the same for every car (its defaults, v0's
            rules, where not given).
    """

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.NEXT_STEP,
                                          "render_modes": []}

    def __init__(self, num_envs: int, num_workers: int = 1, max_episode_steps: int | None = 3000,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 worker_spin_s: float = 0.002, context: str | None = None,
                 **kwargs: Any) -> None:
        if not is_integer(num_envs) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if not is_integer(num_workers) or not 1 <= num_workers <= num_envs:
            raise ValueError(f"num_workers must be an int in [1, num_envs], got {num_workers!r}")
        if not is_real(worker_spin_s) or not 0 <= worker_spin_s <= 1:
            raise ValueError(f"worker_spin_s must be in [0, 1] seconds, got {worker_spin_s!r}")
        if max_episode_steps is not None and (not is_integer(max_episode_steps)
                                              or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be None or an int >= 1, "
                             f"got {max_episode_steps!r}")
        num_envs, num_workers = int(num_envs), int(num_workers)
        max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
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
        self._closed = False
        self._spin_s = float(worker_spin_s)
        self._procs: list[mp.process.BaseProcess] = []
        self._waiters: list[_Waiter] = []
        layout = (num_envs, self.single_observation_space.shape,
                  self.single_action_space.shape, self.single_observation_space.dtype.str)
        size = _Slots.nbytes(*layout)
        self._shm = (SharedMemory(create=True, size=size,
                                  name=f"regq_vec_{os.getpid()}_{secrets.token_hex(4)}")
                     if num_workers > 1 else None)
        # closes on garbage collection or at exit; it holds the parts, not self
        self._release = weakref.finalize(self, _release, self._cars, self._shm, self._waiters,
                                         self._procs, os.getpid())
        self._slots = _Slots.on(bytearray(size) if self._shm is None else self._shm.buf,
                                *layout)
        self._own = self._slots[slice(*self._slices[0])]
        if self._shm is None:
            return
        ctx = mp.get_context(context)
        for lo, hi in self._slices[1:]:
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_worker, daemon=True, args=(
                child, self._shm.name, layout, lo, hi, max_episode_steps, kwargs,
                same_step, self._spin_s))
            proc.start()
            child.close()
            self._waiters.append(_Waiter(parent, self._spin_s))
            self._procs.append(proc)

    @staticmethod
    def _split(n: int, w: int) -> list[tuple[int, int]]:
        """W contiguous, near-equal groups of the n cars (``[lo, hi)`` index pairs)."""
        bounds = np.linspace(0, n, w + 1).round().astype(int)
        return [(int(lo), int(hi)) for lo, hi in itertools.pairwise(bounds)]

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[NDArray[Any], dict[str, Any]]:
        """Reset every car (``seed`` int: car i gets ``seed + i``); partial resets (a
        ``reset_mask`` option) are not supported."""
        if options and "reset_mask" in options:
            raise NotImplementedError("reset_mask is not supported by RegQRacingVectorEnv")
        if seed is None or is_integer(seed):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = [None if s is None else int(s) if is_integer(s) else s
                     for s in seed]  # type: ignore[union-attr]
        if len(seeds) != self.num_envs:
            raise ValueError(f"need {self.num_envs} seeds, got {len(seeds)}")
        self._send([("reset", seeds[lo:hi], options) for lo, hi in self._slices[1:]])
        lo, hi = self._slices[0]
        parts = self._gather("reset", lambda: self._cars.reset(seeds[lo:hi], options, self._own))
        return self._slots.obs.copy(), stack_columns(concat_columns(parts, self._sizes))

    def step(self, actions: NDArray[np.float32]) -> tuple[
            NDArray[Any], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_],
            dict[str, Any]]:
        """One step of every car (next-step autoreset for the cars whose episode ended)."""
        slots = self._slots
        try:
            checked = np.asarray(actions, dtype=np.float32)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"actions must be numeric with shape {self.action_space.shape}, "
                             f"got {actions!r}") from exc
        if checked.size != slots.actions.size:
            raise ValueError(f"actions must have shape {self.action_space.shape}, "
                             f"got shape {checked.shape}")
        checked = checked.reshape(self.action_space.shape)
        if not np.isfinite(checked).all():
            bad = sorted({int(i) for i in np.argwhere(~np.isfinite(checked))[:, 0]})
            raise ValueError(f"actions must be finite; cars {bad} got {checked[bad].tolist()}")
        slots.actions[:] = checked
        self._send([_STEP] * len(self._waiters))
        parts = self._gather("step", lambda: self._cars.step(self._own))
        infos = stack_columns(concat_columns(parts, self._sizes))
        return (slots.obs.copy(), slots.rewards.copy(), slots.terms.copy(), slots.truncs.copy(),
                infos)

    def _send(self, messages: list[tuple[Any, ...] | bytes]) -> None:
        """One message to each worker, a tuple or one already pickled (a dead worker's is
        dropped: :meth:`_gather` names it)."""
        for waiter, msg in zip(self._waiters, messages, strict=True):
            with contextlib.suppress(BrokenPipeError, OSError):
                if isinstance(msg, bytes):
                    waiter.conn.send_bytes(msg)
                else:
                    waiter.conn.send(msg)

    def _gather(self, what: str, own: Callable[[], dict[str, Column]]
                ) -> list[dict[str, Column]]:
        """Run this process's group with ``own``, then read every worker's reply, all of them
        even after a failure (so that none is left over for the next call); the groups' info
        columns in car order, or the first failure raised (a worker's with a note naming it
        and holding its traceback)."""
        error: BaseException | None = None
        parts = []
        try:
            parts.append(own())
        except Exception as exc:  # re-raised below, after the replies are read
            error = exc
        for k, waiter in enumerate(self._waiters, start=1):
            lo, hi = self._slices[k]
            try:
                reply = waiter()
            except (EOFError, OSError):
                proc = self._procs[k - 1]
                proc.join(timeout=1)
                reply = ("error", RuntimeError(f"the worker process exited (exit code "
                                               f"{proc.exitcode})"), "")
            if reply[0] == "ok":
                parts.append(reply[1])
            elif error is None:
                error = reply[1]
                error.add_note(f"raised by {what} in worker {k} (cars {lo}-{hi - 1})"
                               + (f"; its traceback:\n{reply[2]}" if reply[2] else ""))
        if error is not None:
            raise error
        return parts

    def __enter__(self) -> RegQRacingVectorEnv:
        return self

    def __exit__(self, *exc_info: object) -> None:
        """Close the env (its workers and shared memory) when a ``with`` block ends."""
        self.close()

    def close_extras(self, **kwargs: Any) -> None:
        """Stop the workers and free the shared memory."""
        if self._closed:
            return
        self._closed = True
        del self._slots, self._own  # views of the shared memory, which cannot close under them
        self._release()


def _release(cars: _Cars, shm: SharedMemory | None, waiters: list[_Waiter],
             procs: list[mp.process.BaseProcess], owner_pid: int) -> None:
    """Close this process's cars, stop the workers and unlink the shared memory: the body of
    :meth:`RegQRacingVectorEnv.close_extras`, run once, by ``close()``, by garbage collection
    or at interpreter exit, and only in the process that made the env (a forked child that
    exits must not unlink its parent's memory)."""
    if os.getpid() != owner_pid:
        return
    cars.close()
    for waiter in waiters:
        with contextlib.suppress(BrokenPipeError, OSError):
            waiter.conn.send(("close",))
    for proc in procs:
        proc.join(timeout=5)
    if shm is not None:
        # at interpreter exit a live env's views still hold the buffer, which then stays mapped
        # until the process ends; unlinking is what frees the segment
        with contextlib.suppress(BufferError):
            shm.close()
        shm.unlink()
