"""Gymnasium ids that ``import regq_envs`` registers.

Gymnasium 1.x has no entry-point plugins, so registering on import is the convention;
``gym.make("regq_envs:RegQRacing-v1")`` imports this package first and so works without it.
"""

from __future__ import annotations

import gymnasium as gym

#: The racing env's first id, kept unchanged for old results (Gymnasium warns that it is out of
#: date when it is made).
RACING_ID = "RegQRacing-v0"
#: The racing benchmark's id: wrong-way steps earn nothing and 2 s of them are recovered (see
#: ``RegQRacing``'s Rewards and Version History). The default id of every regq_envs path.
RACING_V1_ID = "RegQRacing-v1"
#: What v1 sets beside v0's defaults.
RACING_V1_KWARGS = {"wrong_way_pays": False, "wrong_way_window_s": 2.0}


def _register_once(env_id: str, **kwargs: object) -> None:
    if env_id not in gym.registry:
        gym.register(id=env_id, **kwargs)  # type: ignore[arg-type]


def register_racing() -> None:
    """Register the pixel racing env (3000-step episodes, as Table I's L_TESTING_EPISODES):
    v0, and v1 where wrong-way steps earn nothing and 2 s of them are recovered."""
    for env_id, kwargs in ((RACING_ID, {}), (RACING_V1_ID, RACING_V1_KWARGS)):
        _register_once(
            env_id,
            entry_point="regq_envs.racing.env:RegQRacing",
            vector_entry_point="regq_envs.racing.vector:RegQRacingVectorEnv",
            max_episode_steps=3000,
            kwargs=dict(kwargs),
        )


def register_labelled() -> None:
    """Register the labelled MuJoCo / gymnasium-robotics ids (see ``regq_envs.labels``).

    Each id makes its base task through ``regq_envs.labels:make_labelled`` and labels it with
    the shipped reference. Nothing here imports mujoco or gymnasium-robotics: the v5 specs are
    gymnasium's own (lazy entry points); the Fetch id's episode length is written out because
    gymnasium-robotics registers its ids only when imported. ``FetchReach-v4`` is the newest
    FetchReach that gymnasium-robotics 1.4.x registers (v1 is the old mujoco-py one).
    """
    # Local import: labels.py only imports numpy/gymnasium, but keep the face of this module thin.
    from regq_envs.labels import LABELLED_TASKS

    fetch_max_episode_steps = 50  # gymnasium-robotics 1.4: FetchReach-v4 max_episode_steps
    for env_id, (base_id, _) in LABELLED_TASKS.items():
        if base_id.startswith("Fetch"):
            max_steps: int | None = fetch_max_episode_steps
        else:
            max_steps = gym.spec(base_id).max_episode_steps
        _register_once(
            env_id,
            entry_point="regq_envs.labels:make_labelled",
            kwargs={"base_id": base_id},
            max_episode_steps=max_steps,
        )


def register_all() -> None:
    """Register every regq id; safe to call more than once."""
    register_racing()
    register_labelled()
