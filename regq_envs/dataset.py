"""Record a reference actor's episodes as a Minari dataset (Farama's offline-RL format).

    python -m regq_envs.dataset --env RegQRacing-v1 --episodes 10 --policy reference \
        --steer-noise 0.04 --dataset-id regq/racing-default-bot-v0 --seed 0
    python -m regq_envs.dataset --env RegQHalfCheetah-v5 --episodes 5 --action-noise 0.1 \
        --dataset-id regq/halfcheetah-reference-v0
    python -m regq_envs.dataset --env RegQRacing-v1 --episodes 10 --policy reference \
        --racing-reference novice --dataset-id regq/racing-default-novice-v0 --seed 0
    python -m regq_envs.dataset --env Hopper-v5 --reference my_actor.npz --episodes 5 \
        --dataset-id me/hopper-mine-v0

Episodes are recorded with Minari's own ``DataCollector`` (observations stored losslessly,
no JPEG), so ``minari.load_dataset(ID)`` reads them back and ``recover_environment()``
rebuilds the env from the stored spec. Stored per step: observations, the executed actions,
rewards, terminations, truncations, and the infos that matter: ``reference_action`` always and,
for the racing task, ``speed_mps``, ``recoveries``, ``lap``, ``lap_time_s`` (NaN until a lap is
completed), ``progress``, ``off_track``, ``wrong_way`` and ``reward_speed``. Datasets live
where Minari puts them (``MINARI_DATASETS_PATH``, default ``~/.minari/datasets``).

Policies: ``reference`` drives ``info["reference_action"]`` plus noise: for the racing task an
Ornstein-Uhlenbeck steering noise of std ``--steer-noise`` and correlation time
``--noise-corr-s`` (as the racing trainer's supervised dataset), for other tasks Gaussian noise
of std ``--action-noise`` in units of half the action range; ``random`` samples the action
space. ``--racing-reference`` (``bot``, ``cautious`` or ``novice``; the env kwarg
``reference``) picks the racing driver whose labels, and so whose driving, are recorded.
Episode ``k`` is reset with seed ``seed + k``. Requires the ``datasets`` extra
(``pip install 'regq[datasets]'``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import regq_envs  # noqa: F401  (registers the ids)
from regq_envs.noise import ou_noise
from regq_envs.racing.references import REFERENCES

__all__ = ["RACING_INFO_KEYS", "DatasetError", "load", "main", "record"]

#: The racing infos a dataset keeps (beside ``reference_action``).
RACING_INFO_KEYS = ("speed_mps", "recoveries", "lap", "lap_time_s", "progress", "off_track",
                    "wrong_way", "reward_speed")


class DatasetError(ValueError):
    """A dataset id that is malformed, missing, or holds data this code cannot use."""


def _minari() -> Any:
    try:
        import minari
    except ImportError as exc:  # the optional extra
        raise DatasetError("Minari datasets need the 'datasets' extra: "
                           "pip install 'regq[datasets]'") from exc
    return minari


def _info_callback(keys: Sequence[str]) -> type:
    """A Minari ``StepDataCallback`` keeping ``keys`` of ``info`` (``None`` -> NaN)."""
    from minari.data_collector.callbacks import StepDataCallback

    class InfoSubset(StepDataCallback):
        def __call__(self, env: gym.Env, **kwargs: Any) -> Any:
            data = super().__call__(env, **kwargs)
            info = data["info"]
            data["info"] = {k: (math.nan if info.get(k) is None else info[k]) for k in keys}
            return data

    return InfoSubset


def _check_id(dataset_id: str) -> None:
    from minari.namespace import validate_namespace
    from minari.utils import parse_dataset_id

    try:
        namespace, _, version = parse_dataset_id(dataset_id)
        if namespace is not None:
            validate_namespace(namespace)
    except Exception as exc:  # Minari raises ValueError / AssertionError / its own errors
        raise DatasetError(f"malformed dataset id {dataset_id!r} ({exc}); expected "
                           "'namespace/name-v0'") from exc
    if version is None:
        raise DatasetError(f"dataset id {dataset_id!r} lacks a version; expected "
                           "'namespace/name-v0'")


def make_env(env_id: str, reference: str | None = None, /, **kwargs: Any) -> gym.Env:
    """``gym.make(env_id, **kwargs)``, wrapped with ``LabelWrapper(reference)`` when given (any
    task); ``kwargs`` may hold the racing env's own ``reference`` (its driver's name)."""
    try:
        env = gym.make(env_id, **kwargs)
    except (gym.error.Error, ValueError, TypeError) as exc:  # unknown id, bad or foreign kwargs
        raise DatasetError(f"env {env_id!r}: {exc}") from exc
    if reference:
        from regq_envs.labels import LabelWrapper

        env = LabelWrapper(env, reference)
    return env


def record(env_id: str, episodes: int, dataset_id: str, policy: str = "reference",
           steer_noise: float = 0.0, noise_corr_s: float = 0.5, action_noise: float = 0.0,
           seed: int = 0, max_steps: int | None = None, reference: str | None = None,
           overwrite: bool = False, env_kwargs: dict[str, Any] | None = None) -> Any:
    """Record ``episodes`` episodes of ``policy`` on ``env_id`` into Minari dataset
    ``dataset_id``; returns the ``MinariDataset``. See the module docstring."""
    minari = _minari()
    _check_id(dataset_id)
    if episodes < 1:
        raise DatasetError(f"episodes must be >= 1, got {episodes}")
    if policy not in ("reference", "random"):
        raise DatasetError(f"policy must be 'reference' or 'random', got {policy!r}")
    if min(steer_noise, action_noise, noise_corr_s) < 0:
        raise DatasetError("noise parameters must be >= 0")
    if dataset_id in minari.list_local_datasets():
        if not overwrite:
            raise DatasetError(f"dataset {dataset_id!r} exists; pass --overwrite to replace it")
        minari.delete_dataset(dataset_id)
    kwargs = dict(env_kwargs or {})
    if max_steps is not None:
        kwargs["max_episode_steps"] = max_steps
    base = make_env(env_id, reference, **kwargs)
    racing = base.spec is not None and base.spec.id.startswith("RegQRacing")
    keys = ["reference_action", *(RACING_INFO_KEYS if racing else ())]
    env = minari.DataCollector(base, step_data_callback=_info_callback(keys), record_infos=True,
                               jpeg_encoding=False)
    space = base.action_space
    if not isinstance(space, gym.spaces.Box):
        raise DatasetError(f"{env_id} needs a Box action space, got {space}")
    half = (space.high - space.low) / 2
    rng = np.random.default_rng(seed)
    space.seed(seed)
    horizon = (base.spec.max_episode_steps if base.spec else None) or 1000
    for k in range(episodes):
        _, info = env.reset(seed=seed + k)
        if policy == "reference" and "reference_action" not in info:
            raise DatasetError(f"{env_id} gives no info['reference_action']; pass --reference "
                               "or use a RegQ* id")
        noise = (ou_noise(rng, horizon, space.shape[0], steer_noise, noise_corr_s) if racing
                 else rng.normal(0.0, action_noise, (horizon, space.shape[0])) * half)
        t, done = 0, False
        while not done:
            if policy == "random":
                action = space.sample()
            else:
                action = np.clip(info["reference_action"] + noise[t % horizon], space.low,
                                 space.high).astype(space.dtype)
            _, _, terminated, truncated, info = env.step(action)
            done, t = terminated or truncated, t + 1
    described = (f"{policy} policy" + (f", OU steering noise std {steer_noise}" if racing
                                        else f", Gaussian action noise {action_noise}"))
    if racing and policy == "reference":
        described += f", reference {kwargs.get('reference', 'bot')!r}"
    dataset = env.create_dataset(
        dataset_id=dataset_id, eval_env=base.spec,
        algorithm_name=f"regq_envs.dataset ({described})",
        code_permalink="https://pypi.org/project/regq/", author="regq",
        description=f"{episodes} episodes of {env_id}, {described}, seeds {seed}.."
                    f"{seed + episodes - 1}; infos: {', '.join(keys)}.")
    env.close()
    return dataset


def load(dataset_id: str) -> Any:
    """``minari.load_dataset(dataset_id)`` with a clear error for a missing or bad id."""
    minari = _minari()
    _check_id(dataset_id)
    if dataset_id not in minari.list_local_datasets():
        raise DatasetError(f"no local Minari dataset {dataset_id!r} (looked in "
                           f"{minari.storage.get_dataset_path()}); record it with "
                           "python -m regq_envs.dataset --dataset-id ...")
    try:
        return minari.load_dataset(dataset_id)
    except Exception as exc:  # a truncated or foreign folder
        raise DatasetError(f"dataset {dataset_id!r} cannot be read: {exc}") from exc


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m regq_envs.dataset",
                                description=__doc__.splitlines()[0])
    p.add_argument("--env", required=True, help="Gymnasium id (RegQ* ids carry labels)")
    p.add_argument("--episodes", type=int, required=True)
    p.add_argument("--dataset-id", required=True, help="namespace/name-vN")
    p.add_argument("--policy", choices=("reference", "random"), default="reference")
    p.add_argument("--steer-noise", type=float, default=0.0,
                   help="racing: OU steering noise std (action units)")
    p.add_argument("--noise-corr-s", type=float, default=0.5,
                   help="racing: the noise's correlation time, s (0: white)")
    p.add_argument("--action-noise", type=float, default=0.0,
                   help="other tasks: Gaussian noise std in half action ranges")
    p.add_argument("--reference", default=None,
                   help="label any --env with this reference (name or .npz path)")
    p.add_argument("--max-steps", type=int, default=None, help="episode length cap")
    p.add_argument("--env-kwargs", type=json.loads, default={}, metavar="JSON",
                   help="keyword arguments of gym.make, e.g. '{\"steer_range\": 1.0, "
                        "\"bot_steer_limit\": 0.25}' (the racing trainer's env)")
    p.add_argument("--racing-reference", default=None, metavar="NAME",
                   help=f"racing: the reference driver, one of {', '.join(REFERENCES)} (the "
                        "env's 'reference' kwarg; default the env's, 'bot')")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset")
    args = p.parse_args(argv)
    if args.racing_reference is not None:
        problem = (None if args.racing_reference in REFERENCES else
                   f"--racing-reference must be one of {REFERENCES}, "
                   f"got {args.racing_reference!r}")
        if not args.env.startswith("RegQRacing"):
            problem = f"--racing-reference needs a RegQRacing id, got {args.env!r}"
        if problem is not None:
            sys.stderr.write(f"regq: error: {problem}\n")
            return 2
        args.env_kwargs = {**args.env_kwargs, "reference": args.racing_reference}
    try:
        ds = record(args.env, args.episodes, args.dataset_id, args.policy, args.steer_noise,
                    args.noise_corr_s, args.action_noise, args.seed, args.max_steps,
                    args.reference, args.overwrite, args.env_kwargs)
    except (DatasetError, FileNotFoundError) as exc:
        sys.stderr.write(f"regq: error: {exc}\n")
        return 2
    print(f"wrote {args.dataset_id}: {ds.total_episodes} episodes, {ds.total_steps} steps")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
