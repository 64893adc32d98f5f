"""A native vector env of the racing task: N cars stepped in one process, or split over workers.

    envs = gym.make_vec("RegQRacing-v0", num_envs=8, vectorization_mode="vector_entry_point")
    envs = gym.make_vec("RegQRacing-v0", num_envs=32, vectorization_mode="vector_entry_point",
                        num_workers=2)              # every core: 16 cars per worker process

Same kwargs as ``gym.make("RegQRacing-v0", ...)`` (plus ``max_episode_steps``, default the
registered 3000, and ``num_workers``). It follows Gymnasium 1.x's conventions: batched
observations ``(N, H, W, 3)`` uint8, rewards / terminations / truncations ``(N,)``, infos as a
dict of arrays with ``_key`` masks, and next-step autoreset (the step after an episode ends
resets that car and returns its reset observation with reward 0). With the same seeds it gives
the same observations, rewards, flags and infos as ``SyncVectorEnv`` of N single envs.

With ``num_workers = W > 1`` the cars are split into W contiguous groups, each stepped by one
worker process; observations come back through one shared-memory array, so a step costs one
message per worker instead of one per car (``AsyncVectorEnv``).
"""

from __future__ import annotations

import contextlib
import itertools
import multiprocessing as mp
from multiprocessing.connection import Connection
from multiprocessing.shared_memory import SharedMemory
from typing import Any, ClassVar

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from regq_envs.racing.env import RegQRacing

__all__ = ["RegQRacingVectorEnv"]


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
              out: NDArray[np.uint8]) -> list[dict[str, Any]]:
        infos = []
        for i, (env, seed) in enumerate(zip(self.envs, seeds, strict=True)):
            out[i], info = env.reset(seed=seed, options=options)
            infos.append(info)
        self.elapsed[:] = 0
        self.autoreset[:] = False
        return infos

    def step(self, actions: NDArray[np.float32], out: NDArray[np.uint8]
             ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_],
                        list[dict[str, Any]]]:
        """Step every car into ``out``; per-car infos (same-step mode: an ended episode's
        ``final_obs`` and ``final_info`` beside the reset's info)."""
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
        return rewards, terms, truncs, infos

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _worker(conn: Connection, shm_name: str, shape: tuple[int, ...], lo: int, hi: int,
            max_steps: int | None, kwargs: dict[str, Any], same_step: bool) -> None:
    shm = SharedMemory(name=shm_name)
    obs = np.ndarray(shape, dtype=np.uint8, buffer=shm.buf)[lo:hi]
    cars = _Cars(hi - lo, max_steps, kwargs, same_step)
    try:
        while True:
            cmd, *args = conn.recv()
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
        num_workers: worker processes (1: all cars in this process).
        max_episode_steps: truncation length (``None``: none).
        autoreset_mode: ``NEXT_STEP`` (Gymnasium 1.x's default) or ``SAME_STEP`` (an ended
            episode's last observation and info in ``infos["final_obs"]``,
            ``infos["final_info"]``, the reset observation returned at once).
        **kwargs: ``RegQRacing``'s arguments, the same for every car.
    """

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.NEXT_STEP,
                                          "render_modes": []}

    def __init__(self, num_envs: int, num_workers: int = 1, max_episode_steps: int | None = 3000,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 **kwargs: Any) -> None:
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if not isinstance(num_workers, int) or not 1 <= num_workers <= num_envs:
            raise ValueError(f"num_workers must be an int in [1, num_envs], got {num_workers!r}")
        if kwargs.get("render_mode") is not None:
            raise ValueError("the vector env does not render; use single envs for videos")
        mode = AutoresetMode(autoreset_mode)
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode must be next-step or same-step, got {mode}")
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        same_step = mode == AutoresetMode.SAME_STEP
        # in-process cars, or (workers) one car here only to read the spaces
        self._cars: _Cars | None = (_Cars(num_envs, max_episode_steps, kwargs, same_step)
                                    if num_workers == 1 else None)
        probe = self._cars.envs[0] if self._cars is not None else RegQRacing(**kwargs)
        self.num_envs = num_envs
        self.single_observation_space = probe.observation_space
        self.single_action_space = probe.action_space
        self.observation_space = batch_space(probe.observation_space, num_envs)
        self.action_space = batch_space(probe.action_space, num_envs)
        self.num_workers = num_workers
        self._shape = (num_envs, *self.single_observation_space.shape)
        self._closed = False
        if self._cars is not None:
            self._obs = np.zeros(self._shape, dtype=np.uint8)
            return
        probe.close()
        self._shm = SharedMemory(create=True, size=int(np.prod(self._shape)))
        self._obs = np.ndarray(self._shape, dtype=np.uint8, buffer=self._shm.buf)
        bounds = np.linspace(0, num_envs, num_workers + 1).round().astype(int)
        self._slices = list(itertools.pairwise(bounds))
        ctx = mp.get_context()
        self._conns, self._procs = [], []
        for lo, hi in self._slices:
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_worker, daemon=True, args=(
                child, self._shm.name, self._shape, int(lo), int(hi), max_episode_steps, kwargs,
                same_step))
            proc.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(proc)

    def _infos(self, per_env: list[dict[str, Any]]) -> dict[str, Any]:
        infos: dict[str, Any] = {}
        for i, info in enumerate(per_env):
            infos = self._add_info(infos, info, i)
        return infos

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
        if self._cars is not None:
            per_env = self._cars.reset(seeds, options, self._obs)
        else:
            for conn, (lo, hi) in zip(self._conns, self._slices, strict=True):
                conn.send(("reset", seeds[lo:hi], options))
            per_env = [info for conn in self._conns for info in conn.recv()]
        return self._obs.copy(), self._infos(per_env)

    def step(self, actions: NDArray[np.float32]) -> tuple[
            NDArray[np.uint8], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_],
            dict[str, Any]]:
        """One step of every car (next-step autoreset for the cars whose episode ended)."""
        actions = np.asarray(actions, dtype=np.float32).reshape(self.action_space.shape)
        if self._cars is not None:
            rewards, terms, truncs, per_env = self._cars.step(actions, self._obs)
        else:
            for conn, (lo, hi) in zip(self._conns, self._slices, strict=True):
                conn.send(("step", actions[lo:hi]))
            parts = [conn.recv() for conn in self._conns]
            rewards = np.concatenate([p[0] for p in parts])
            terms = np.concatenate([p[1] for p in parts])
            truncs = np.concatenate([p[2] for p in parts])
            per_env = [info for p in parts for info in p[3]]
        return self._obs.copy(), rewards, terms, truncs, self._infos(per_env)

    def close_extras(self, **kwargs: Any) -> None:
        """Stop the workers and free the shared memory."""
        if self._closed:
            return
        self._closed = True
        if self._cars is not None:
            self._cars.close()
            return
        for conn in self._conns:
            with contextlib.suppress(BrokenPipeError, OSError):
                conn.send(("close",))
        for proc in self._procs:
            proc.join(timeout=5)
        del self._obs
        self._shm.close()
        self._shm.unlink()
