"""What a DDPG run needs around the algorithm: the (labelled) task, the observation
normaliser, the actor as a numpy policy and its evaluation through the rollout harness."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from regq_agent.networks import MLPActor
from regq_envs.references import MLPReference
from regq_envs.rollout import run_episodes


def base_id(env_id: str) -> str:
    from regq_envs.labels import LABELLED_TASKS

    return LABELLED_TASKS[env_id][0] if env_id in LABELLED_TASKS else env_id


def make_env(env_id: str, reference: str | None) -> gym.Env[Any, Any]:
    """The task, labelled with ``reference`` if given, Dict observations flattened."""
    import regq_envs  # noqa: F401  (registers the RegQ ids)
    from regq_envs.labels import LabelWrapper

    base = base_id(env_id)
    if base.startswith("Fetch"):
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
    env = gym.make(base)
    if reference is not None:
        env = LabelWrapper(env, reference)
    if isinstance(env.observation_space, gym.spaces.Dict):
        env = gym.wrappers.FlattenObservation(env)
    return env


def reference_mean_return(reference: str | None) -> float | None:
    """The reference actor's measured mean return from its metadata, if recorded."""
    if reference is None:
        return None
    from regq_envs.references import reference_metadata

    try:
        value = reference_metadata(reference).get("evaluation", {}).get("mean_return")
    except (FileNotFoundError, ValueError):
        return None
    return float(value) if value is not None else None


class RunningMeanStd:
    """Running mean/variance of observations (Chan et al. parallel update), float64.

    ``std`` is floored at 0.1, as Baselines' ``RunningMeanStd(epsilon=1e-2)`` floors the variance.
    """

    def __init__(self, dim: int) -> None:
        self.mean = np.zeros(dim)
        self.var = np.ones(dim)
        self.count = 1e-4

    def update(self, batch: np.ndarray) -> None:
        """Merge a batch of observations ``(N, dim)``."""
        n = batch.shape[0]
        if n == 0:
            return
        b_mean, b_var = batch.mean(axis=0), batch.var(axis=0)
        delta = b_mean - self.mean
        total = self.count + n
        self.mean = self.mean + delta * n / total
        self.var = (self.var * self.count + b_var * n + delta**2 * self.count * n / total) / total
        self.count = total

    @property
    def std(self) -> np.ndarray:
        """Standard deviation used to normalise, ``>= 0.1``."""
        return np.sqrt(np.maximum(self.var, 1e-2))

    def state_dict(self) -> dict[str, Any]:
        """As tensors (checkpoints load with ``weights_only=True``)."""
        return {"mean": torch.from_numpy(self.mean.copy()),
                "var": torch.from_numpy(self.var.copy()), "count": float(self.count)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict`."""
        self.mean, self.var = state["mean"].numpy().copy(), state["var"].numpy().copy()
        self.count = float(state["count"])


def actor_snapshot(actor: MLPActor, rms: RunningMeanStd | None, obs_clip: float,
                   low: np.ndarray, high: np.ndarray) -> Any:
    """The actor (with its observation normaliser) as a numpy ``regq_envs`` reference actor.

    This is what :func:`export_reference` saves; :class:`LiveActor` computes the same function
    without copying the weights.
    """

    linears = [m for m in actor.net if isinstance(m, nn.Linear)]
    norms = [m for m in actor.net if isinstance(m, nn.LayerNorm)]
    if rms is None:
        mean, std, obs_clip = np.zeros(actor.obs_dim), np.ones(actor.obs_dim), 1e30
    else:
        mean, std = rms.mean, rms.std
    return MLPReference(
        weights=[m.weight.detach().numpy().T for m in linears],
        biases=[m.bias.detach().numpy() for m in linears],
        ln_scales=[m.weight.detach().numpy() for m in norms],
        ln_offsets=[m.bias.detach().numpy() for m in norms],
        layer_norm_eps=norms[0].eps if norms else 1e-5,
        activation="relu", obs_mean=mean, obs_std=std, obs_clip=obs_clip,
        action_low=low, action_high=high)


class LiveActor:
    """Numpy forward pass over *views* of a torch ``MLPActor``'s parameters (no copies).

    The optimiser and the parameter-noise perturbation write the torch parameters in place, so
    this object always acts with the current weights and never needs refreshing: acting one
    observation at a time costs a few numpy calls instead of a dozen torch dispatches.

    Args:
        actor: the torch actor (CPU, float32).
        obs_mean, obs_std: float32 normaliser arrays, updated in place by the caller.
        obs_clip: normalised observations are clipped to +-this.
        low, high: action bounds (env units).
    """

    def __init__(self, actor: MLPActor, obs_mean: np.ndarray, obs_std: np.ndarray,
                 obs_clip: float, low: np.ndarray, high: np.ndarray) -> None:
        mods = list(actor.net)
        self.layers: list[tuple[np.ndarray, np.ndarray, Any]] = []
        for i, m in enumerate(mods):
            if isinstance(m, nn.Linear):
                norm = mods[i + 1] if i + 1 < len(mods) and isinstance(mods[i + 1],
                                                                       nn.LayerNorm) else None
                self.layers.append((m.weight.detach().numpy().T, m.bias.detach().numpy(), norm))
        self.obs_mean, self.obs_std, self.obs_clip = obs_mean, obs_std, obs_clip
        self.mid, self.half = (high + low) / 2, (high - low) / 2

    def normalised_action(self, obs: np.ndarray) -> np.ndarray:
        """Actor output in ``[-1, 1]`` for one observation ``(O,)`` (or a batch ``(B, O)``)."""
        z = np.clip((obs - self.obs_mean) / self.obs_std, -self.obs_clip, self.obs_clip)
        last = len(self.layers) - 1
        for i, (w, b, norm) in enumerate(self.layers):
            z = z @ w + b
            if i < last:
                if norm is not None:
                    z = (z - z.mean(-1, keepdims=True)) / np.sqrt(
                        z.var(-1, keepdims=True) + norm.eps) * norm.weight.detach().numpy() \
                        + norm.bias.detach().numpy()
                z = np.maximum(z, 0.0)
        return np.tanh(z)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Action in env units."""
        return self.mid + self.normalised_action(np.asarray(obs, dtype=np.float32)) * self.half


def evaluate_policy(env: gym.Env[Any, Any], policy: Any, episodes: int, seed: int) -> np.ndarray:
    """Returns of ``episodes`` episodes of ``policy(obs) -> env action``; seeds ``seed + k``."""
    records = run_episodes(env, lambda obs, info: policy(obs), range(seed, seed + episodes))
    return np.array([r.total_reward for r in records])
