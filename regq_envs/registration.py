"""Gymnasium ids that ``import regq_envs`` registers.

Gymnasium 1.x has no entry-point plugins, so registering on import is the convention;
``gym.make("regq_envs:RegQRacing-v0")`` imports this package first and so works without it.
"""

from __future__ import annotations

import gymnasium as gym

RACING_ID = "RegQRacing-v0"


def _register_once(env_id: str, **kwargs: object) -> None:
    if env_id not in gym.registry:
        gym.register(id=env_id, **kwargs)  # type: ignore[arg-type]


def register_racing() -> None:
    """Register the pixel racing env (3000-step episodes, as Table I's L_TESTING_EPISODES)."""
    _register_once(
        RACING_ID,
        entry_point="regq_envs.racing.env:RegQRacing",
        max_episode_steps=3000,
    )


def register_labelled() -> None:
    """Register the labelled MuJoCo / gymnasium-robotics ids (see ``regq_envs.labels``)."""
    # Filled in by the MuJoCo track (LabelWrapper); keep each id's kwargs here.


def register_all() -> None:
    """Register every regq id; safe to call more than once."""
    register_racing()
    register_labelled()
