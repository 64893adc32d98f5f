"""Tracks: closed centre-lines with widths, their file format, validation and procedural tracks.

File format (``regq-track/1``, JSON)::

    {
      "format": "regq-track/1",
      "name": "oval",
      "description": "free text: how the track was made",
      "points": [[x_m, y_m], ...],      # closed centre-line control points, >= 4, not repeated
      "width_m": 12.0,                   # or "widths_m": [w_0, w_1, ...], one per point
      "wall_margin_m": 5.0               # optional: walls this far outside each edge
    }

The car drives in the order of the points, starting at point 0. The control points are joined by
a closed centripetal Catmull-Rom spline and resampled every ``ds_m`` metres (2 m by default).
A track is rejected (``TrackError``) when it has non-finite numbers, fewer than four points,
a width below 4 m, an edge that folds over itself (radius of curvature below half the width) or
two parts of the road that overlap (the centre-line comes closer to itself than the road width).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from regq_envs.assets import resolve_asset
from regq_envs.atomic import write_json

T = TypeVar("T")

TRACK_FORMAT = "regq-track/1"
MIN_WIDTH_M = 4.0

FloatArray = NDArray[np.float64]


class TrackError(ValueError):
    """A track file or track description that cannot be driven on."""


def _length(v: FloatArray) -> float:
    """Length of the 2-vector ``v`` (m), as ``sqrt(fma(y, y, x * x))`` with the fused
    multiply-add exact (rational arithmetic, one rounding).

    ``np.linalg.norm`` of a 1-d array goes through BLAS ``ddot``, whose last bit depends on
    the kernel OpenBLAS picks for the host's CPU (its AVX-512 kernel gives this formula, its
    AVX2 one ``sqrt(x * x + y * y)``), so the spline, hence every trajectory, would depend on
    the machine. This is the AVX-512 kernel's value, the one the shipped tracks' recorded
    trajectories were made with, on every CPU."""
    x, y = float(v[0]), float(v[1])
    return math.sqrt(float(Fraction(y) * Fraction(y) + Fraction(x * x)))


def _catmull_rom_closed(points: FloatArray, values: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Densely sample a closed centripetal Catmull-Rom spline through ``points`` (N, 2).

    ``values`` (N,) are interpolated linearly along each segment. Returns (M, 2) and (M,).
    """
    n = len(points)
    # chord lengths, once per control point: chord[i] runs from points[i] to points[i + 1]
    chord = [_length(points[(i + 1) % n] - points[i]) for i in range(n)]
    out_pts: list[FloatArray] = []
    out_vals: list[FloatArray] = []
    for i in range(n):
        p0, p1, p2, p3 = (points[(i + k) % n] for k in (-1, 0, 1, 2))
        # centripetal knots avoid cusps and self-loops inside a segment
        t0 = 0.0
        t1 = t0 + max(chord[i - 1], 1e-6) ** 0.5
        t2 = t1 + max(chord[i], 1e-6) ** 0.5
        t3 = t2 + max(chord[(i + 1) % n], 1e-6) ** 0.5
        seg_len = chord[i]
        m = max(4, math.ceil(seg_len / 0.5))
        t = np.linspace(t1, t2, m, endpoint=False)[:, None]
        a1 = (t1 - t) / (t1 - t0) * p0 + (t - t0) / (t1 - t0) * p1
        a2 = (t2 - t) / (t2 - t1) * p1 + (t - t1) / (t2 - t1) * p2
        a3 = (t3 - t) / (t3 - t2) * p2 + (t - t2) / (t3 - t2) * p3
        b1 = (t2 - t) / (t2 - t0) * a1 + (t - t0) / (t2 - t0) * a2
        b2 = (t3 - t) / (t3 - t1) * a2 + (t - t1) / (t3 - t1) * a3
        c = (t2 - t) / (t2 - t1) * b1 + (t - t1) / (t2 - t1) * b2
        out_pts.append(c)
        frac = np.linspace(0.0, 1.0, m, endpoint=False)
        out_vals.append(values[i] + frac * (values[(i + 1) % n] - values[i]))
    return np.concatenate(out_pts), np.concatenate(out_vals)


def _resample_closed(
    points: FloatArray, values: FloatArray, ds_m: float
) -> tuple[FloatArray, FloatArray]:
    """Resample a closed polyline (M, 2) at equal arc-length steps of about ``ds_m``."""
    closed = np.vstack([points, points[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]
    n = max(8, round(total / ds_m))
    s_new = np.linspace(0.0, total, n, endpoint=False)
    x = np.interp(s_new, s, closed[:, 0])
    y = np.interp(s_new, s, closed[:, 1])
    v = np.interp(s_new, s, np.concatenate([values, values[:1]]))
    return np.stack([x, y], axis=1), v


@dataclass
class Track:
    """A resampled closed track. Arrays have one row per centre-line sample (``n`` of them).

    Attributes:
        name: the track's name.
        xy: (n, 2) centre-line points, m.
        width: (n,) road width, m.
        tangent: (n, 2) unit direction of travel.
        normal: (n, 2) unit left normal.
        s: (n,) arc length from the start, m.
        curvature: (n,) signed curvature of the centre-line, 1/m (positive = left turn).
        length_m: lap length along the centre-line, m.
        wall_margin_m: distance of the walls outside each road edge, m.
    """

    name: str
    xy: FloatArray
    width: FloatArray
    wall_margin_m: float = 5.0
    description: str = ""
    tangent: FloatArray = field(init=False, repr=False)
    normal: FloatArray = field(init=False, repr=False)
    s: FloatArray = field(init=False, repr=False)
    curvature: FloatArray = field(init=False, repr=False)
    length_m: float = field(init=False)
    ds_m: float = field(init=False)

    def __post_init__(self) -> None:
        nxt = np.roll(self.xy, -1, axis=0)
        seg = nxt - self.xy
        seg_len = np.linalg.norm(seg, axis=1)
        self.length_m = float(seg_len.sum())
        self.ds_m = self.length_m / len(self.xy)
        self.s = np.concatenate([[0.0], np.cumsum(seg_len)[:-1]])
        # central-difference tangent
        prv = np.roll(self.xy, 1, axis=0)
        t = nxt - prv
        self.tangent = t / np.linalg.norm(t, axis=1, keepdims=True)
        self.normal = np.stack([-self.tangent[:, 1], self.tangent[:, 0]], axis=1)
        heading = np.arctan2(seg[:, 1], seg[:, 0])
        dh = np.angle(np.exp(1j * (heading - np.roll(heading, 1))))
        self.curvature = dh / seg_len
        # plain-float copies for the per-step hot path (numpy scalars are slow there)
        self._x = self.xy[:, 0].tolist()
        self._y = self.xy[:, 1].tolist()
        self._tx = self.tangent[:, 0].tolist()
        self._ty = self.tangent[:, 1].tolist()

    # -- construction ------------------------------------------------------------------------
    @classmethod
    def from_points(
        cls,
        points: NDArray[np.floating] | list[list[float]],
        widths: float | NDArray[np.floating] | list[float],
        name: str = "custom",
        wall_margin_m: float = 5.0,
        ds_m: float = 2.0,
        description: str = "",
        source: str = "<points>",
    ) -> Track:
        """Build and validate a track from closed centre-line control points.

        Args:
            points: (N, 2) control points in metres, N >= 4, first point not repeated at the end.
            widths: road width in metres, a scalar or one per point.
            ds_m: resampling step of the centre-line, metres.

        Raises:
            TrackError: naming what is wrong and the source.
        """
        try:
            pts = np.asarray(points, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise TrackError(f"track {source}: points are not numbers: {exc}") from exc
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise TrackError(f"track {source}: points must be a list of [x, y], got {pts.shape}")
        if len(pts) >= 2 and np.allclose(pts[0], pts[-1]):
            pts = pts[:-1]
        if len(pts) < 4:
            raise TrackError(f"track {source}: needs at least 4 distinct points, got {len(pts)}")
        w = np.broadcast_to(np.asarray(widths, dtype=np.float64), (len(pts),)).copy()
        if not (np.isfinite(pts).all() and np.isfinite(w).all()):
            raise TrackError(f"track {source}: points and widths must be finite numbers")
        if (w < MIN_WIDTH_M).any():
            raise TrackError(f"track {source}: every width must be >= {MIN_WIDTH_M} m")
        if not (math.isfinite(wall_margin_m) and wall_margin_m > 0):
            raise TrackError(f"track {source}: wall_margin_m must be a positive number")
        if ds_m <= 0:
            raise TrackError(f"track {source}: ds_m must be positive")
        if (np.linalg.norm(pts - np.roll(pts, 1, axis=0), axis=1) < 1e-6).any():
            raise TrackError(f"track {source}: two consecutive points coincide")
        dense, dense_w = _catmull_rom_closed(pts, w)
        xy, width = _resample_closed(dense, dense_w, ds_m)
        track = cls(name=name, xy=xy, width=width, wall_margin_m=wall_margin_m,
                    description=description)
        track.validate(source)
        return track

    @classmethod
    def load(cls, name_or_path: str | os.PathLike[str] = "default") -> Track:
        """Load a shipped track by name (``"default"``, see ``shipped_tracks()``) or a file path.

        Raises:
            FileNotFoundError: no such track.
            TrackError: the file is not a valid ``regq-track/1`` track.
        """
        path = resolve_asset("tracks", name_or_path, ".json")
        try:
            raw = json.loads(Path(path).read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise TrackError(f"track file {path} is not readable JSON: {exc}") from exc
        if not isinstance(raw, dict) or raw.get("format") != TRACK_FORMAT:
            raise TrackError(f"track file {path}: expected a JSON object with format "
                             f"{TRACK_FORMAT!r}")
        if "points" not in raw:
            raise TrackError(f"track file {path}: missing 'points'")
        if "widths_m" in raw:
            widths = raw["widths_m"]
            if not isinstance(widths, list) or len(widths) != len(raw["points"]):
                raise TrackError(f"track file {path}: 'widths_m' needs one width per point")
        elif "width_m" in raw:
            widths = raw["width_m"]
        else:
            raise TrackError(f"track file {path}: needs 'width_m' or 'widths_m'")
        return cls.from_points(
            raw["points"], widths, name=str(raw.get("name", Path(path).stem)),
            wall_margin_m=float(raw.get("wall_margin_m", 5.0)),
            description=str(raw.get("description", "")), source=str(path),
        )

    def save(self, path: str | os.PathLike[str], step: int = 5) -> None:
        """Write the track as a ``regq-track/1`` file, keeping every ``step``-th sample."""
        data = {
            "format": TRACK_FORMAT,
            "name": self.name,
            "description": self.description,
            "points": np.round(self.xy[::step], 3).tolist(),
            "widths_m": np.round(self.width[::step], 3).tolist(),
            "wall_margin_m": self.wall_margin_m,
        }
        write_json(path, data, indent=1)

    @classmethod
    def procedural(
        cls,
        seed: int,
        length_m: float = 4000.0,
        width_m: float = 12.0,
        n_corners: int = 20,
        roughness: float = 0.5,
        min_radius_m: float = 20.0,
        name: str | None = None,
    ) -> Track:
        """A seeded random star-shaped circuit of about ``length_m`` metres.

        Control points sit at jittered angles around a centre with radii drawn uniformly in
        ``1 +- roughness`` (relative); the shape is
        scaled to the requested length and redrawn until it is valid and no bend is tighter
        than ``min_radius_m`` (so the bot can take it under the restricted steering range).
        """
        rng = np.random.default_rng(seed)
        for attempt in range(200):
            # each failed draw is retried a little smoother, so every seed ends in a track
            rough = roughness * 0.97**attempt
            angles = (np.arange(n_corners) + rng.uniform(-0.35, 0.35, n_corners))
            angles = angles * 2 * math.pi / n_corners
            radii = 1.0 + rng.uniform(-rough, rough, n_corners)
            pts = np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)
            dense, _ = _catmull_rom_closed(pts, np.ones(n_corners))
            closed = np.vstack([dense, dense[:1]])
            scale = length_m / float(np.linalg.norm(np.diff(closed, axis=0), axis=1).sum())
            try:
                track = cls.from_points(
                    pts * scale, width_m, name=name or f"procedural-{seed}",
                    description=f"Track.procedural(seed={seed}, length_m={length_m}, "
                                f"width_m={width_m}, n_corners={n_corners}, "
                                f"roughness={roughness})",
                )
            except TrackError:
                continue
            if track.min_radius_m() >= min_radius_m:
                return track
        raise TrackError(f"no valid procedural track for seed {seed} after 200 draws")

    # -- validation --------------------------------------------------------------------------
    def min_radius_m(self) -> float:
        """Tightest radius of curvature of the centre-line (smoothed over ~10 m), metres."""
        k = max(1, round(5.0 / self.ds_m))
        kernel = np.ones(2 * k + 1) / (2 * k + 1)
        smooth = np.convolve(np.concatenate([self.curvature[-k:], self.curvature,
                                             self.curvature[:k]]), kernel, mode="valid")
        return float(1.0 / max(np.abs(smooth).max(), 1e-9))

    def validate(self, source: str = "<track>") -> None:
        """Raise ``TrackError`` if an edge folds or the road overlaps itself."""
        half = self.width / 2
        if self.min_radius_m() < half.max():
            raise TrackError(
                f"track {source}: a bend of radius {self.min_radius_m():.1f} m is tighter than "
                f"half the road width ({half.max():.1f} m), so an edge folds over itself"
            )
        close, i, j = self._self_overlap()
        if close:
            raise TrackError(
                f"track {source}: the road overlaps itself (self-intersecting centre-line) near "
                f"s = {self.s[i]:.0f} m and s = {self.s[j]:.0f} m"
            )

    def _self_overlap(self) -> tuple[bool, int, int]:
        """Find two far-apart (along the track) samples closer than their mean road width."""
        step = max(1, round(4.0 / self.ds_m))
        idx = np.arange(0, len(self.xy), step)
        p = self.xy[idx]
        d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)
        ds = np.abs(self.s[idx][:, None] - self.s[idx][None, :])
        arc = np.minimum(ds, self.length_m - ds)
        w = 0.5 * (self.width[idx][:, None] + self.width[idx][None, :])
        bad = (arc > math.pi * w) & (d < w)
        if bad.any():
            a, b = np.argwhere(bad)[0]
            return True, int(idx[a]), int(idx[b])
        return False, -1, -1

    # -- queries -----------------------------------------------------------------------------
    @property
    def n(self) -> int:
        return len(self.xy)

    def nearest_index(self, x_m: float, y_m: float, hint: int | None = None) -> int:
        """Index of the nearest centre-line sample.

        With a ``hint`` (last step's index) this is a local hill-climb, O(1); without one it
        searches the whole track.
        """
        if hint is None:
            d2 = (self.xy[:, 0] - x_m) ** 2 + (self.xy[:, 1] - y_m) ** 2
            return int(np.argmin(d2))
        xs, ys, n = self._x, self._y, len(self._x)
        i = hint % n
        best = (xs[i] - x_m) ** 2 + (ys[i] - y_m) ** 2
        for direction in (1, -1):
            moved = False
            while True:
                j = (i + direction) % n
                d = (xs[j] - x_m) ** 2 + (ys[j] - y_m) ** 2
                if d >= best:
                    break
                i, best, moved = j, d, True
            if moved:
                break
        return i

    def frame(self, i: int, x_m: float, y_m: float) -> tuple[float, float]:
        """(along, lateral) offset of a point from sample ``i`` in its tangent frame, metres.

        ``lateral`` is positive to the left of the direction of travel.
        """
        dx, dy = x_m - self._x[i], y_m - self._y[i]
        tx, ty = self._tx[i], self._ty[i]
        return dx * tx + dy * ty, -dx * ty + dy * tx

    def heading_rad(self, i: int) -> float:
        """Direction of travel at sample ``i`` (counter-clockwise from +x), radians."""
        return math.atan2(self._ty[i], self._tx[i])

    def offset_polyline(self, offset_m: FloatArray | float) -> FloatArray:
        """(n, 2) points at a lateral offset (left positive) from the centre-line."""
        return self.xy + self.normal * np.asarray(offset_m, dtype=np.float64)[..., None]

    def wall_polylines(self) -> list[FloatArray]:
        """The left and right wall as closed polylines (k, 2), kept off the road elsewhere.

        Where another part of the track passes close by, a wall point that would stand on
        that road is dropped, which leaves a gap rather than a wall across the road.
        """
        return self.derived("walls", self._wall_polylines)

    def _wall_polylines(self) -> list[FloatArray]:
        walls = []
        for side in (1.0, -1.0):
            line = self.offset_polyline(side * (self.width / 2 + self.wall_margin_m))
            d = np.linalg.norm(line[:, None, :] - self.xy[None, ::2, :], axis=2)
            on_road = (d < self.width[None, ::2] / 2 + 1.0).any(axis=1)
            walls.append(np.where(on_road[:, None], np.nan, line))
        return walls

    def derived(self, key: Hashable, make: Callable[[], T]) -> T:
        """``make()``, computed once per track object and kept (read-only arrays) for every
        env built on it: the walls, the bot's racing line, the pre-rendered image."""
        cache = self.__dict__.setdefault("_derived", {})
        if key not in cache:
            value = make()
            for arr in value if isinstance(value, list) else [value]:
                if isinstance(arr, np.ndarray):
                    arr.setflags(write=False)
            cache[key] = value
        return cache[key]

    def bounds(self, margin_m: float = 30.0) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of everything drawn, with a margin, metres."""
        reach = float(self.width.max() / 2 + self.wall_margin_m + margin_m)
        x_min, y_min = self.xy.min(axis=0) - reach
        x_max, y_max = self.xy.max(axis=0) + reach
        return float(x_min), float(y_min), float(x_max), float(y_max)
