"""``LabelWrapper``: any Gymnasium task, plus a reference actor's action in ``info``.

Also the entry point of the labelled ids (``RegQHalfCheetah-v5`` and friends, see
``regq_envs.registration.register_labelled``).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from regq_envs.references import load_reference

__all__ = ["LABELLED_TASKS", "LabelWrapper", "make_labelled"]

Reference = Callable[[Any], Any]

#: Labelled id -> (base Gymnasium id, default reference name). Registered on ``import regq_envs``.
LABELLED_TASKS: dict[str, tuple[str, str]] = {
    "RegQHalfCheetah-v5": ("HalfCheetah-v5", "HalfCheetah-v5"),
    "RegQHopper-v5": ("Hopper-v5", "Hopper-v5"),
    "RegQInvertedDoublePendulum-v5": ("InvertedDoublePendulum-v5", "InvertedDoublePendulum-v5"),
    "RegQSwimmer-v5": ("Swimmer-v5", "Swimmer-v5"),
    "RegQFetchReach-v4": ("FetchReach-v4", "FetchReach-v4"),
}


class LabelWrapper(
    gym.Wrapper[Any, Any, Any, Any],
    gym.utils.RecordConstructorArgs,
):
    """Add a reference actor's action to ``info["reference_action"]`` on reset and every step.

    The reference sees the same observation the agent sees and answers what *it* would do
    there; the agent is free to do something else. Observation, reward, ``terminated``,
    ``truncated`` and the rest of ``info`` pass through unchanged (``info`` is copied, not
    edited in place).

    ``info["reference_action"]`` is a float32 array of the action space's shape, clipped into
    its bounds (a reference that steps slightly outside them is clipped, as an env clips an
    agent's out-of-range action). A reference that answers with the wrong shape, NaN or inf
    raises ``ValueError`` naming the problem: that is a bug in the reference, never clipped.

    Args:
        env: the task; its action space must be a ``Box``. Box and Dict observations work.
        reference: a callable ``obs -> action`` (env action units), or a name / path for
            :func:`regq_envs.load_reference` (``"HalfCheetah-v5"``, ``"FetchReach-v4"``,
            ``"my_actor.npz"``). ``None`` loads the shipped reference for ``env.spec.id``.

    Example (a hand-written reference; a shipped one is ``LabelWrapper(env, "HalfCheetah-v5")``):

    >>> import gymnasium as gym
    >>> import numpy as np
    >>> from regq_envs.labels import LabelWrapper
    >>> env = LabelWrapper(gym.make("Pendulum-v1"), lambda obs: -2.0 * obs[2:3])
    >>> obs, info = env.reset(seed=0)
    >>> info["reference_action"].shape, info["reference_action"].dtype
    ((1,), dtype('float32'))
    >>> obs, reward, terminated, truncated, info = env.step(info["reference_action"])
    >>> bool(np.all(np.abs(info["reference_action"]) <= 2.0))
    True
    """

    def __init__(self, env: gym.Env[Any, Any], reference: Reference | str | os.PathLike[str]
                 | None = None) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, reference=reference)
        gym.Wrapper.__init__(self, env)
        if not isinstance(env.action_space, spaces.Box):
            raise TypeError(f"LabelWrapper needs a Box action space, got {env.action_space}")
        if reference is None:
            if env.spec is None:
                raise ValueError("reference=None needs an env made by gym.make (to know its id);"
                                 " pass a callable, a shipped name or a file path")
            reference = env.spec.id
        if isinstance(reference, str | os.PathLike):
            reference = load_reference(reference)
        if not callable(reference):
            raise TypeError(f"reference must be callable or a name/path, got {type(reference)}")
        self.reference: Reference = reference
        box = env.action_space
        self._shape = box.shape
        self._low = box.low.astype(np.float32)
        self._high = box.high.astype(np.float32)

    def reference_action(self, obs: Any) -> np.ndarray:
        """The reference's action for ``obs``: float32, action-space shape, inside the bounds.

        Raises:
            ValueError: the reference answered with the wrong shape or a non-finite value.
        """
        try:
            action = np.asarray(self.reference(obs), dtype=np.float32)
        except (TypeError, ValueError) as e:
            raise ValueError(f"reference {self.reference!r} failed on this observation: {e}") from e
        if action.shape != self._shape:
            raise ValueError(f"reference action has shape {action.shape}, the action space needs"
                             f" {self._shape}")
        if not np.all(np.isfinite(action)):
            raise ValueError(f"reference action is not finite (NaN or inf): {action}")
        return np.clip(action, self._low, self._high)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the task; ``info["reference_action"]`` is the reference's action at ``obs``."""
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, {**info, "reference_action": self.reference_action(obs)}

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the task; ``info["reference_action"]`` is the reference's action at the new obs."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, {
            **info, "reference_action": self.reference_action(obs)}


def make_labelled(
    base_id: str, reference: Reference | str | os.PathLike[str] | None = None, **kwargs: Any
) -> LabelWrapper:
    """Entry point of the labelled ids: the raw base env (no wrappers), wrapped in LabelWrapper.

    ``gym.make`` adds TimeLimit, order enforcing and the env checker *outside* the label, from
    the labelled id's own spec (its ``max_episode_steps`` equals the base id's). MuJoCo and
    gymnasium-robotics are imported here, at make time, never on ``import regq_envs``.

    Args:
        base_id: the Gymnasium id to label, e.g. ``"HalfCheetah-v5"``.
        reference: as in :class:`LabelWrapper`; ``None`` means the default for ``base_id``.
        **kwargs: passed to the base env's constructor (``render_mode``, reward weights, ...).
    """
    from gymnasium.envs.registration import load_env_creator

    if base_id.startswith("Fetch"):
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
    spec = gym.spec(base_id)
    if not callable(spec.entry_point):
        creator = load_env_creator(spec.entry_point)
    else:
        creator = spec.entry_point
    env = creator(**{**spec.kwargs, **kwargs})
    if reference is None:
        reference = next((ref for base, ref in LABELLED_TASKS.values() if base == base_id),
                         base_id)
    return LabelWrapper(env, reference)
