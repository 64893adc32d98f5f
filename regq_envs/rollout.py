"""One rollout harness: drive a policy through episodes and get typed records back.

Every episode loop of the project goes through here: the ``play`` CLI, the bot baseline, the
agent's evaluation and lockstep test episodes, the SB3 and DDPG evaluations, the sensitivity
study and the benchmarks.

A policy is any callable ``policy(obs, info) -> action``; if it also has a ``reset(seed)``
method, that is called after each ``env.reset`` (to seed its noise or clear its memory).

>>> import gymnasium as gym
>>> import regq_envs
>>> env = gym.make("RegQRacing-v1", max_episode_steps=20)
>>> [rec] = run_episodes(env, reference_policy, seeds=[0])
>>> rec.steps, rec.recoveries
(20, 0)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

__all__ = [
    "BatchPolicy",
    "EpisodeRecord",
    "Policy",
    "RandomPolicy",
    "reference_policy",
    "run_episode",
    "run_episodes",
    "run_lockstep",
]


class Policy(Protocol):
    """``policy(obs, info) -> action`` for one env (``info`` of the step that gave ``obs``)."""

    def __call__(self, obs: Any, info: dict[str, Any]) -> Any: ...


class BatchPolicy(Protocol):
    """``policy(obs (N, ...), infos) -> actions (N, d)`` for N envs in lockstep."""

    def __call__(self, obs: NDArray[Any], infos: Sequence[dict[str, Any]]) -> NDArray[Any]: ...


@dataclass(frozen=True)
class EpisodeRecord:
    """One episode's outcome.

    ``laps``, ``lap_times_s`` and ``recoveries`` come from the racing env's ``info`` (``None``
    / empty for envs without them); ``recovery_causes`` counts the episode's recoveries by
    ``info["recovery_cause"]`` (``{"stuck": 2, "wrong_way": 1}``; empty where there were none or
    the env has no such info; ``None`` where not known, as in a record read back from a file
    that lacks them); ``last_obs`` is the observation after the last step.
    """

    seed: int
    total_reward: float
    steps: int
    laps: int | None = None
    lap_times_s: tuple[float, ...] = ()
    recoveries: int | None = None
    recovery_causes: dict[str, int] | None = field(default=None, hash=False)
    last_obs: Any = field(default=None, repr=False, compare=False)


def reference_policy(obs: Any, info: dict[str, Any]) -> Any:
    """The reference actor of a labelled env: ``info["reference_action"]``."""
    return info["reference_action"]


class RandomPolicy:
    """Uniform samples of ``action_space``, which is seeded with each episode's seed."""

    def __init__(self, action_space: gym.Space[Any]) -> None:
        self.action_space = action_space

    def reset(self, seed: int) -> None:
        self.action_space.seed(seed)

    def __call__(self, obs: Any, info: dict[str, Any]) -> Any:
        return self.action_space.sample()


def _new_lap(info: dict[str, Any], lap_times: list[float]) -> bool:
    return info.get("lap_time_s") is not None and (not lap_times or info["lap"] > len(lap_times))


def _count_recovery(info: dict[str, Any], causes: dict[str, int]) -> None:
    cause = info.get("recovery_cause")
    if cause is not None:
        causes[cause] = causes.get(cause, 0) + 1


def run_episode(
    env: gym.Env[Any, Any], policy: Policy, seed: int, *,
    max_steps: int | None = None,
    on_frame: Callable[[NDArray[np.uint8]], None] | None = None,
    on_step: Callable[[Any, Any, float, dict[str, Any]], None] | None = None,
    progress: bool = False,
    options: dict[str, Any] | None = None,
) -> EpisodeRecord:
    """Run one episode from ``env.reset(seed=seed, options=options)`` until it ends or
    ``max_steps`` steps.

    Args:
        env: any Gymnasium env (its ``TimeLimit`` truncates it, or ``max_steps`` does).
        policy: ``policy(obs, info) -> action``, with an optional ``reset(seed)``.
        seed: the reset seed.
        max_steps: stop after this many steps even if the env has not ended.
        on_frame: called with ``env.render()`` after every step (e.g. a video writer).
        on_step: called after every step with ``(obs, action, reward, info)``: the observation
            the action was chosen from, the action, its reward and the step's ``info``.
        progress: show a progress bar.
        options: the reset options (e.g. the racing env's ``start_progress``).
    """
    obs, info = env.reset(seed=seed, options=options)
    if hasattr(policy, "reset"):
        policy.reset(seed)
    total, steps, lap_times = 0.0, 0, []
    causes: dict[str, int] = {}
    done = False
    total_steps = max_steps or (env.spec.max_episode_steps if env.spec else None)
    bar = tqdm(desc=f"episode seed={seed}", unit="step", disable=not progress,
               total=total_steps, leave=False)
    while not done and (max_steps is None or steps < max_steps):
        action = policy(obs, info)
        next_obs, reward, terminated, truncated, info = env.step(action)
        if on_step is not None:
            on_step(obs, action, reward, info)
        obs = next_obs
        total += float(reward)
        steps += 1
        if _new_lap(info, lap_times):
            lap_times.append(round(float(info["lap_time_s"]), 2))
        _count_recovery(info, causes)
        if on_frame is not None:
            on_frame(env.render())
        bar.update(1)
        done = terminated or truncated
    bar.close()
    return EpisodeRecord(seed, total, steps, info.get("lap"), tuple(lap_times),
                         info.get("recoveries"), causes, obs)


def run_episodes(
    env: gym.Env[Any, Any], policy: Policy, seeds: Sequence[int], *,
    max_steps: int | None = None, progress: bool = False,
) -> list[EpisodeRecord]:
    """:func:`run_episode` for each seed in turn."""
    return [run_episode(env, policy, s, max_steps=max_steps, progress=progress) for s in seeds]


def run_lockstep(
    envs: Sequence[gym.Env[Any, Any]], policy: BatchPolicy, seeds: Sequence[int], steps: int, *,
    on_step: Callable[[int, NDArray[Any], NDArray[Any], NDArray[np.float32],
                       list[dict[str, Any]]], None] | None = None,
    desc: str = "episodes",
    options: Sequence[dict[str, Any] | None] | None = None,
) -> list[EpisodeRecord]:
    """N episodes of exactly ``steps`` steps, all envs stepped in lockstep by a batch policy.

    Batching lets a policy evaluate a network on N observations at once. The episodes must not
    end before ``steps`` (the racing task is continuing and only truncated).

    Args:
        envs: one env per episode.
        policy: ``policy(obs (N, ...), infos) -> actions (N, d)``.
        seeds: the reset seed of each env.
        steps: steps per episode.
        on_step: called after every step with ``(t, actions (N, d), obs (N, ...) after the step,
            rewards (N,), infos)`` (e.g. to store transitions).
        desc: progress bar label.
        options: the reset options of each env (default: none).
    """
    opts = [None] * len(envs) if options is None else list(options)
    if len(opts) != len(envs):
        raise ValueError(f"{len(opts)} reset options for {len(envs)} envs")
    first = [env.reset(seed=s, options=o) for env, s, o in zip(envs, seeds, opts, strict=True)]
    obs = np.stack([o for o, _ in first])
    infos = [i for _, i in first]
    n = len(envs)
    lap_times: list[list[float]] = [[] for _ in range(n)]
    causes: list[dict[str, int]] = [{} for _ in range(n)]
    rewards = np.zeros((steps, n), dtype=np.float32)
    for t in tqdm(range(steps), desc=desc, unit="step", leave=False):
        actions = policy(obs, infos)
        for k, env in enumerate(envs):
            obs[k], rewards[t, k], terminated, truncated, infos[k] = env.step(actions[k])
            if (terminated or truncated) and t + 1 < steps:
                raise RuntimeError(f"episode {k} ended at step {t + 1} of {steps}; "
                                   "run_lockstep needs envs that run the whole length")
            if _new_lap(infos[k], lap_times[k]):
                lap_times[k].append(round(float(infos[k]["lap_time_s"]), 2))
            _count_recovery(infos[k], causes[k])
        if on_step is not None:
            on_step(t, actions, obs, rewards[t], infos)
    return [EpisodeRecord(s, float(rewards[:, k].sum(dtype=np.float64)), steps,
                          infos[k].get("lap"), tuple(lap_times[k]), infos[k].get("recoveries"),
                          causes[k], obs[k].copy())
            for k, s in enumerate(seeds)]
