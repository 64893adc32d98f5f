"""The racing env's constructor arguments: their allowed values, checked before anything is
built, and the track an argument names."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

from regq_envs.racing.references import REFERENCES
from regq_envs.racing.track import Track

__all__ = ["CONTROLS", "OBS_TYPES", "REWARDS", "check_options", "make_track"]

CONTROLS = ("steer", "steer_pedals")
OBS_TYPES = ("pixels", "state")
REWARDS = ("speed", "progress")


def check_options(*, control: str, steer_range: float, obs_type: str,
                  obs_size: int | tuple[int, int], view_m: float, render_mode: str | None,
                  render_modes: Sequence[str], physics_substeps: int, stuck_window_s: float,
                  stuck_speed_mps: float, reference: str, reward: str, wrong_way_pays: bool,
                  wrong_way_window_s: float | None) -> tuple[int, int]:
    """Check :class:`~regq_envs.racing.env.RegQRacing`'s arguments (its ``track`` is read by
    :func:`make_track`); returns the observation's ``(height, width)`` in pixels.

    Raises:
        ValueError: naming the first argument that is out of its range.
    """
    if reference not in REFERENCES:
        raise ValueError(f"reference must be one of {REFERENCES}, got {reference!r}")
    if reward not in REWARDS:
        raise ValueError(f"reward must be one of {REWARDS}, got {reward!r}")
    if not isinstance(wrong_way_pays, bool):
        raise ValueError(f"wrong_way_pays must be a bool, got {wrong_way_pays!r}")
    if wrong_way_window_s is not None and (
            isinstance(wrong_way_window_s, bool)
            or not isinstance(wrong_way_window_s, int | float)
            or not (math.isfinite(wrong_way_window_s) and wrong_way_window_s > 0)):
        raise ValueError(f"wrong_way_window_s must be None or a number of seconds > 0, "
                         f"got {wrong_way_window_s!r}")
    if control not in CONTROLS:
        raise ValueError(f"control must be one of {CONTROLS}, got {control!r}")
    if obs_type not in OBS_TYPES:
        raise ValueError(f"obs_type must be one of {OBS_TYPES}, got {obs_type!r}")
    if not (isinstance(steer_range, int | float) and 0 < steer_range <= 1):
        raise ValueError(f"steer_range must be in (0, 1], got {steer_range!r}")
    size = (obs_size, obs_size) if isinstance(obs_size, int) else tuple(obs_size)
    if len(size) != 2 or not all(isinstance(v, int) and 8 <= v <= 1024 for v in size):
        raise ValueError(f"obs_size must be an int or (h, w) of ints in [8, 1024], "
                         f"got {obs_size!r}")
    if not (math.isfinite(view_m) and view_m > 0):
        raise ValueError(f"view_m must be a positive number of metres, got {view_m!r}")
    if render_mode is not None and render_mode not in render_modes:
        raise ValueError(f"render_mode must be None or one of "
                         f"{render_modes}, got {render_mode!r}")
    if not (isinstance(physics_substeps, int) and 1 <= physics_substeps <= 50):
        raise ValueError(f"physics_substeps must be an int in [1, 50], "
                         f"got {physics_substeps!r}")
    if not (stuck_window_s > 0 and stuck_speed_mps >= 0):
        raise ValueError("stuck_window_s must be > 0 and stuck_speed_mps >= 0")
    return size  # type: ignore[return-value]


def make_track(track: str | os.PathLike[str] | Track) -> Track:
    """The :class:`~regq_envs.racing.track.Track` that ``track`` names: a shipped track's name,
    a track file, ``"procedural:<seed>"``, or a ``Track`` itself.

    Raises:
        ValueError: a procedural track whose seed is not an integer.
    """
    if isinstance(track, Track):
        return track
    if isinstance(track, str) and track.startswith("procedural:"):
        try:
            seed = int(track.split(":", 1)[1])
        except ValueError:
            raise ValueError(f"procedural track needs an integer seed, got {track!r}") from None
        return Track.procedural(seed)
    return Track.load(track)
