"""The native racing vector env as a Stable-Baselines3 ``VecEnv`` (optional: needs SB3).

    from regq_envs.sb3 import RacingVecEnv
    from stable_baselines3 import PPO
    venv = RacingVecEnv(num_envs=8, num_workers=2)          # RegQRacing-v0's kwargs also work
    PPO("CnnPolicy", venv, n_steps=128).learn(10_000)

SB3 resets an ended episode within the same step and reports its last observation in
``infos[i]["terminal_observation"]`` (and ``"TimeLimit.truncated"``); this adapter runs the
vector env in its same-step autoreset mode and converts Gymnasium's batched infos into SB3's
list of per-env dicts. ``seed(s)`` seeds car i with ``s + i`` at the next reset, as SB3 does.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from numpy.typing import NDArray
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from regq_envs.racing.vector import RegQRacingVectorEnv

__all__ = ["RacingVecEnv"]


class RacingVecEnv(VecEnv):
    """``num_envs`` racing cars (optionally over ``num_workers`` processes) for SB3.

    Args:
        num_envs: N cars.
        num_workers: processes that step the cars, this one included (see
            :class:`~regq_envs.racing.vector.RegQRacingVectorEnv`).
        max_episode_steps: truncation length (the registered 3000 by default).
        **kwargs: ``RegQRacing``'s arguments.
    """

    def __init__(self, num_envs: int, num_workers: int = 1, max_episode_steps: int | None = 3000,
                 **kwargs: Any) -> None:
        self.venv = RegQRacingVectorEnv(num_envs, num_workers, max_episode_steps,
                                        autoreset_mode=AutoresetMode.SAME_STEP, **kwargs)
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

