"""The native racing vector env as a Stable-Baselines3 ``VecEnv`` (optional: needs SB3).

    from regq_envs.sb3 import RacingVecEnv
    from stable_baselines3 import PPO
    with RacingVecEnv(num_envs=8, num_workers=2) as venv:  # RegQRacing-v1; its kwargs work
        PPO("CnnPolicy", venv, n_steps=128).learn(10_000)
    RacingVecEnv(num_envs=8, env_id="RegQRacing-v0")  # v0's rules, for old results

The cars follow ``env_id``'s rules: its registered kwargs (v1's ``wrong_way_pays=False,
wrong_way_window_s=2.0``), under any given here.

SB3 resets an ended episode within the same step and reports its last observation in
``infos[i]["terminal_observation"]`` (and ``"TimeLimit.truncated"``); this adapter runs the
vector env in its same-step autoreset mode and converts Gymnasium's batched infos into SB3's
list of per-env dicts. ``seed(s)`` seeds car i with ``s + i`` at the next reset, as SB3 does.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from numpy.typing import NDArray
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from regq_envs.racing.vector import RegQRacingVectorEnv
from regq_envs.registration import RACING_ID, RACING_V1_ID

#: The ids whose cars ``RacingVecEnv`` drives.
RACING_IDS = (RACING_V1_ID, RACING_ID)

__all__ = ["RacingVecEnv"]


class RacingVecEnv(VecEnv):
    """``num_envs`` racing cars of ``env_id`` (optionally over ``num_workers`` processes) for SB3.

    Args:
        num_envs: N cars.
        num_workers: processes that step the cars, this one included (see
            :class:`~regq_envs.racing.vector.RegQRacingVectorEnv`).
        max_episode_steps: truncation length (3000 by default, as both ids register;
            ``None``: none).
        env_id: the racing id whose rules the cars follow: ``"RegQRacing-v1"`` (the
            benchmark's, the default) or ``"RegQRacing-v0"``.
        **kwargs: ``RegQRacing``'s arguments, over ``env_id``'s registered ones.

    Raises:
        ValueError: ``env_id`` is not a racing id.
    """

    def __init__(self, num_envs: int, num_workers: int = 1, max_episode_steps: int | None = 3000,
                 *, env_id: str = RACING_V1_ID, **kwargs: Any) -> None:
        if env_id not in RACING_IDS:
            raise ValueError(f"env_id must be one of {', '.join(RACING_IDS)}, got {env_id!r}")
        spec = gym.spec(env_id)
        self.env_id = env_id  #: the id whose rules the cars follow
        self.venv = RegQRacingVectorEnv(num_envs, num_workers, max_episode_steps,
                                        autoreset_mode=AutoresetMode.SAME_STEP,
                                        **{**spec.kwargs, **kwargs})
        super().__init__(num_envs, self.venv.single_observation_space,
                         self.venv.single_action_space)
        self._actions: NDArray[np.float32] | None = None

    def reset(self) -> NDArray[np.uint8]:
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        obs, infos = self.venv.reset(seed=seeds)
        self._seeds = [None] * self.num_envs
        self.reset_infos = [self._env_info(infos, i) for i in range(self.num_envs)]
        return obs

    def step_async(self, actions: NDArray[np.float32]) -> None:
        self._actions = np.asarray(actions, dtype=np.float32)

    def step_wait(self) -> tuple[NDArray[np.uint8], NDArray[np.float32], NDArray[np.bool_],
                                 list[dict[str, Any]]]:
        assert self._actions is not None, "step_async first"
        obs, rewards, terms, truncs, infos = self.venv.step(self._actions)
        dones = terms | truncs
        out = []
        for i in range(self.num_envs):
            info = self._env_info(infos, i)
            if dones[i]:
                info["terminal_observation"] = infos["final_obs"][i]
                info["TimeLimit.truncated"] = bool(truncs[i] and not terms[i])
            out.append(info)
        return obs, rewards.astype(np.float32), dones, out

    @staticmethod
    def _env_info(infos: dict[str, Any], i: int) -> dict[str, Any]:
        """Car ``i``'s own info dict out of Gymnasium's batched one."""
        return {k: v[i] for k, v in infos.items()
                if not k.startswith("_") and k not in ("final_obs", "final_info")
                and infos.get(f"_{k}", np.ones(len(v), bool))[i]}

    def close(self) -> None:
        self.venv.close()

    def __enter__(self) -> RacingVecEnv:
        return self

    def __exit__(self, *exc_info: object) -> None:
        """Close the cars (workers and shared memory) when a ``with`` block ends."""
        self.close()

    def _cars(self, indices: VecEnvIndices) -> list[Any]:
        cars = self.venv._cars
        if cars is None:
            raise NotImplementedError("attributes of cars in worker processes are not reachable")
        return [cars.envs[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name == "render_mode":
            return [None for _ in self._get_indices(indices)]
        return [getattr(env, attr_name) for env in self._cars(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for env in self._cars(indices):
            setattr(env, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        return [getattr(env, method_name)(*method_args, **method_kwargs)
                for env in self._cars(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

