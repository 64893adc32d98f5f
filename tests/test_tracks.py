"""Track files, procedural tracks and the bad-input rules for tracks and cars."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from regq_envs.assets import resolve_asset, shipped_names
from regq_envs.racing.car import CarSpec
from regq_envs.racing.env import RegQRacing
from regq_envs.racing.track import Track, TrackError


def circle(radius, n=40):
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    return np.stack([radius * np.cos(a), radius * np.sin(a)], axis=1)


def write(tmp_path, data, name="t.json"):
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


def test_at_least_three_shipped_tracks_of_a_few_km():
    names = shipped_names("tracks", ".json")
    assert {"default", "technical", "flowing"} <= set(names)
    for name in names:
        track = Track.load(name)
        assert 2000 < track.length_m < 8000
        assert (track.width >= 8).all()


def test_circle_geometry():
    track = Track.from_points(circle(200.0), 12.0)
    assert track.length_m == pytest.approx(2 * math.pi * 200.0, rel=1e-3)
    assert track.curvature.mean() == pytest.approx(1 / 200.0, rel=1e-2)
    assert track.min_radius_m() == pytest.approx(200.0, rel=0.05)
    i = track.nearest_index(0.0, 210.0)
    along, lateral = track.frame(i, 0.0, 210.0)
    assert lateral == pytest.approx(-10.0, abs=0.1)  # counter-clockwise: outside is the right


def test_nearest_index_hill_climb_matches_global_search():
    track = Track.load("technical")
    rng = np.random.default_rng(0)
    for i in rng.integers(0, track.n, 50):
        x, y = track.xy[i] + track.normal[i] * rng.uniform(-5, 5)
        assert track.nearest_index(x, y, hint=int(i) + 3) == track.nearest_index(x, y)


def test_save_load_roundtrip(tmp_path):
    track = Track.procedural(3)
    path = tmp_path / "mine.json"
    track.save(path)
    again = Track.load(path)
    assert again.length_m == pytest.approx(track.length_m, rel=1e-3)
    env = RegQRacing(track=str(path))
    assert env.track.name == track.name


@pytest.mark.slow
def test_procedural_is_seeded():
    a, b, c = Track.procedural(1), Track.procedural(1), Track.procedural(2)
    np.testing.assert_array_equal(a.xy, b.xy)
    assert a.xy.shape != c.xy.shape or not np.array_equal(a.xy, c.xy)
    for seed in range(10):
        track = Track.procedural(seed)
        assert track.min_radius_m() >= 20.0
        assert track.length_m == pytest.approx(4000.0, rel=0.02)


@pytest.mark.parametrize("content, message", [
    ("{not json", "not readable JSON"),
    ({"format": "other", "points": [], "width_m": 10}, "format"),
    ({"format": "regq-track/1", "width_m": 10}, "missing 'points'"),
    ({"format": "regq-track/1", "points": [[0, 0], [1, 0], [1, 1]], "width_m": 10},
     "at least 4"),
    ({"format": "regq-track/1", "points": [[0, 0], [100, 0], [100, 100], [0, float("nan")]],
      "width_m": 10}, "finite"),
    ({"format": "regq-track/1", "points": circle(100).tolist(), "width_m": 2}, "width"),
    ({"format": "regq-track/1", "points": circle(100).tolist()}, "width_m"),
    ({"format": "regq-track/1", "points": circle(100).tolist(), "widths_m": [10, 10]},
     "one width per point"),
    ({"format": "regq-track/1", "points": circle(4).tolist(), "width_m": 10}, "folds"),
    # a figure eight crosses itself at the origin
    ({"format": "regq-track/1", "width_m": 10, "points": [
        [300 * math.sin(t), 150 * math.sin(2 * t)]
        for t in np.linspace(0, 2 * math.pi, 40, endpoint=False)]}, "overlaps itself"),
])
def test_malformed_track_files_get_clear_errors(tmp_path, content, message):
    path = write(tmp_path, content)
    with pytest.raises(TrackError, match=message) as err:
        Track.load(path)
    assert str(path) in str(err.value)


def test_missing_track_and_car_files():
    with pytest.raises(FileNotFoundError, match="no track file 'nowhere'"):
        Track.load("nowhere")
    with pytest.raises(FileNotFoundError, match="car"):
        CarSpec.load("no_such_car")


def test_car_file_validation(tmp_path):
    good = json.loads(resolve_asset("cars", "lynx220", ".json").read_text())
    spec = CarSpec.load("lynx220")
    assert spec.mass_kg == 1470.0 and spec.wheelbase_m == pytest.approx(2.56)
    for field, value, message in [("mass_kg", -5, "mass_kg"), ("tyre_mu", "grippy", "tyre_mu")]:
        bad = dict(good, **{field: value})
        with pytest.raises(ValueError, match=message):
            CarSpec.load(write(tmp_path, bad))
    missing = dict(good)
    del missing["engine_power_w"]
    with pytest.raises(ValueError, match="engine_power_w"):
        CarSpec.load(write(tmp_path, missing))
    with pytest.raises(ValueError, match="readable JSON"):
        CarSpec.load(write(tmp_path, "]["))


_TRACK_DIGEST = (
    "import hashlib; from regq_envs.racing.track import Track; "
    "t = Track.load('default'); "
    "print(hashlib.sha256(t.xy.tobytes() + t.width.tobytes()).hexdigest())"
)


def test_a_track_is_the_same_on_every_blas_kernel():
    """OpenBLAS picks its kernels by CPU; its AVX2 and AVX-512 ``ddot`` differ in the last bit
    for a 2-vector's norm, which once made the spline (and every trajectory) depend on the
    host. Each kernel, forced through ``OPENBLAS_CORETYPE``, must build the same track."""
    import os
    import subprocess
    import sys

    digests = set()
    for core in ("Prescott", "Haswell", "SkylakeX"):
        env = {**os.environ, "OPENBLAS_CORETYPE": core}
        out = subprocess.run([sys.executable, "-c", _TRACK_DIGEST], env=env, check=True,
                             capture_output=True, text=True, timeout=120)
        digests.add(out.stdout.strip())
    assert len(digests) == 1


def test_segment_length_is_the_fused_square_sum():
    from regq_envs.racing.track import _length

    assert _length(np.array([3.0, 4.0])) == 5.0
    # 6.5**2 is exact; 7.9**2 is not, and its one rounding inside the fma lands one ulp above
    # the two roundings of 6.5 * 6.5 + 7.9 * 7.9 (= 104.66)
    assert 6.5 * 6.5 + 7.9 * 7.9 == 104.66
    assert _length(np.array([6.5, 7.9])) == math.sqrt(104.66000000000001)
