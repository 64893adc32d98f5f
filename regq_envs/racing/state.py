"""The racing env's state vector (``obs_type="state"``): nine numbers read off the car's pose
and the track."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from regq_envs.racing.track import Track

#: Distances ahead along the centre line (m) at which the state vector reads the curvature.
STATE_LOOKAHEAD_M = (10.0, 25.0, 50.0, 100.0)
#: The bound on each entry of the state vector, shape (9,): [speed / 50, lateral offset / half
#: width, heading error (rad), yaw rate (rad/s), lateral velocity (m/s), 4 curvatures x 50].
STATE_HIGH = np.array([4.0, 5.0, math.pi, 20.0, 100.0] + [50.0] * len(STATE_LOOKAHEAD_M),
                      dtype=np.float32)


def lookahead_samples(track: Track) -> list[int]:
    """The centre-line sample offsets of :data:`STATE_LOOKAHEAD_M` on ``track``."""
    return [round(m / track.ds_m) for m in STATE_LOOKAHEAD_M]


def state_vector(track: Track, index: int, pose: Sequence[float], yaw_rate: float,
                 curvature: Sequence[float], half_width: Sequence[float],
                 lookahead: Sequence[int]) -> NDArray[np.float32]:
    """The state vector, shape (9,) float32, clipped to +-:data:`STATE_HIGH`.

    ``pose`` is the car's (x, y, heading, vx, vy) in m, rad and m/s, ``index`` its nearest
    centre-line sample, ``yaw_rate`` its angular velocity (rad/s); ``curvature`` (1/m) and
    ``half_width`` (m) are the track's per-sample lists and ``lookahead`` the sample offsets of
    :func:`lookahead_samples`."""
    x, y, h, vx, vy = pose
    _, lateral = track.frame(index, x, y)
    heading_err = (h - track.heading_rad(index) + math.pi) % (2 * math.pi) - math.pi
    v_lat = -vx * math.sin(h) + vy * math.cos(h)
    n = track.n
    ahead = [curvature[(index + k) % n] * 50.0 for k in lookahead]
    vec = np.array([math.hypot(vx, vy) / 50.0, lateral / half_width[index], heading_err,
                    yaw_rate, v_lat, *ahead], dtype=np.float32)
    return np.clip(vec, -STATE_HIGH, STATE_HIGH)
