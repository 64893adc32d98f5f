"""The racing env's constructor arguments: their allowed values, checked before anything is
built, and the track an argument names."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from regq_envs.numeric import is_finite_real, is_integer, is_real
from regq_envs.racing.references import REFERENCES
from regq_envs.racing.track import Track

__all__ = ["CONTROLS", "OBS_TYPES", "REWARDS", "check_options", "make_track", "start_index"]

CONTROLS = ("steer", "steer_pedals")
OBS_TYPES = ("pixels", "state")
REWARDS = ("speed", "progress")


def _finite_above(value: object, low: float) -> bool:
    """Whether ``value`` is a finite real number greater than ``low``."""
    return is_finite_real(value) and value > low  # type: ignore[operator]


def check_options(*, control: str, steer_range: float, obs_type: str,
                  obs_size: int | tuple[int, int], view_m: float, render_mode: str | None,
                  render_modes: Sequence[str], physics_substeps: int, stuck_window_s: float,
                  stuck_speed_mps: float, reference: str, reward: str, wrong_way_pays: bool,
                  wrong_way_window_s: float | None) -> tuple[int, int]:
    """Check :class:`~regq_envs.racing.env.RegQRacing`'s arguments (its ``track`` is read by
    :func:`make_track`); returns the observation's ``(height, width)`` in pixels.

    Numbers may be Python's or NumPy's (``np.float32(0.5)``, ``np.int64(3)``); a bool is not
    a number here.

    Raises:
        ValueError: naming the first argument that is out of its range or not a number.
    """
    if reference not in REFERENCES:
        raise ValueError(f"reference must be one of {REFERENCES}, got {reference!r}")
    if reward not in REWARDS:
        raise ValueError(f"reward must be one of {REWARDS}, got {reward!r}")
    if not isinstance(wrong_way_pays, bool | np.bool_):
        raise ValueError(f"wrong_way_pays must be a bool, got {wrong_way_pays!r}")
    if wrong_way_window_s is not None and not _finite_above(wrong_way_window_s, 0):
        raise ValueError(f"wrong_way_window_s must be None or a number of seconds > 0, "
                         f"got {wrong_way_window_s!r}")
    if control not in CONTROLS:
        raise ValueError(f"control must be one of {CONTROLS}, got {control!r}")
    if obs_type not in OBS_TYPES:
        raise ValueError(f"obs_type must be one of {OBS_TYPES}, got {obs_type!r}")
    if not (is_real(steer_range) and 0 < steer_range <= 1):
        raise ValueError(f"steer_range must be a number in (0, 1], got {steer_range!r}")
    if is_integer(obs_size):
        size: tuple[object, ...] = (obs_size, obs_size)
    else:
        size = tuple(obs_size) if isinstance(obs_size, Sequence | np.ndarray) else ()
    if len(size) != 2 or not all(is_integer(v) and 8 <= v <= 1024  # type: ignore[operator]
                                 for v in size):
        raise ValueError(f"obs_size must be an int or (h, w) of ints in [8, 1024], "
                         f"got {obs_size!r}")
    if not _finite_above(view_m, 0):
        raise ValueError(f"view_m must be a positive number of metres, got {view_m!r}")
    if render_mode is not None and render_mode not in render_modes:
        raise ValueError(f"render_mode must be None or one of "
                         f"{render_modes}, got {render_mode!r}")
    if not (is_integer(physics_substeps) and 1 <= physics_substeps <= 50):
        raise ValueError(f"physics_substeps must be an int in [1, 50], "
                         f"got {physics_substeps!r}")
    if not (_finite_above(stuck_window_s, 0) and is_finite_real(stuck_speed_mps)
            and stuck_speed_mps >= 0):
        raise ValueError(f"stuck_window_s must be a number > 0 and stuck_speed_mps a number "
                         f">= 0, got {stuck_window_s!r} and {stuck_speed_mps!r}")
    return int(size[0]), int(size[1])  # type: ignore[call-overload]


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


def start_index(track: Track, options: Mapping[str, Any] | None) -> int:
    """The centre-line sample an episode starts at: 0, or the sample nearest
    ``options["start_progress"]`` (a fraction of the lap length in [0, 1)).

    Raises:
        ValueError: an unknown option, or a ``start_progress`` that is not a number in [0, 1).
    """
    if not options:
        return 0
    unknown = set(options) - {"start_progress"}
    if unknown:
        raise ValueError(f"unknown reset option(s) {sorted(unknown)}; RegQRacing takes "
                         "'start_progress'")
    frac = options["start_progress"]
    if not (is_real(frac) and math.isfinite(frac) and 0 <= frac < 1):
        raise ValueError(f"start_progress must be a number in [0, 1) (Python's or NumPy's),"
                         f" got {frac!r}")
    s = np.asarray(track.s)
    return int(np.searchsorted(s, float(frac) * track.length_m, side="right") - 1)
