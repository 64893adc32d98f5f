"""The car behaves like a car, and the bot is a sound (not optimal) reference."""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pytest

from regq_envs.racing.bot import CarState, SimplixBot, racing_line_offsets, speed_profile
from regq_envs.racing.car import GRAVITY_MPS2, Car, CarSpec
from regq_envs.racing.env import RegQRacing
from regq_envs.racing.track import Track

SPEC = CarSpec.load()
DT = 0.05 / 3


def drive(steps, steer=0.0, throttle=0.0, brake=0.0, grass=False, v0=0.0):
    space = pymunk.Space()
    car = Car(SPEC, space)
    car.place(0.0, 0.0, 0.0)
    car.body.velocity = (v0, 0.0)
    for _ in range(steps):
        car.apply_controls(steer, throttle, brake, grass, grass, DT)
        space.step(DT)
    return car


def test_top_speed_is_power_limited():
    car = drive(int(120 / DT), throttle=1.0)
    # P = 0.5 rho CdA v^3 + c_rr m g v at top speed
    v = car.speed_mps
    power = 0.5 * SPEC.air_density_kg_m3 * SPEC.drag_area_m2 * v**3
    power += SPEC.rolling_resistance * SPEC.mass_kg * GRAVITY_MPS2 * v
    assert power == pytest.approx(SPEC.engine_power_w, rel=0.05)
    assert 65 < v < 95


def test_braking_distance_matches_friction_limit():
    space = pymunk.Space()
    car = Car(SPEC, space)
    car.place(0.0, 0.0, 0.0)
    car.body.velocity = (30.0, 0.0)
    while car.speed_mps > 0.05:
        car.apply_controls(0.0, 0.0, 1.0, False, False, DT)
        space.step(DT)
    distance = car.body.position.x
    decel = min(SPEC.max_brake_force_n, SPEC.tyre_mu * SPEC.mass_kg * GRAVITY_MPS2) / SPEC.mass_kg
    assert distance == pytest.approx(30.0**2 / (2 * decel), rel=0.25)


def test_grass_slows_the_car_more_than_tarmac():
    tarmac = drive(int(5 / DT), v0=25.0)
    grass = drive(int(5 / DT), v0=25.0, grass=True)
    assert grass.speed_mps < tarmac.speed_mps - 3.0


def test_cornering_is_grip_limited():
    # full restricted-range steering at speed cannot exceed mu * g of lateral acceleration
    car = drive(int(4 / DT), steer=0.25, throttle=0.3, v0=30.0)
    lateral_accel = car.speed_mps * abs(car.body.angular_velocity)
    assert lateral_accel < SPEC.tyre_mu * GRAVITY_MPS2 * 1.3


def test_racing_line_stays_on_the_road_and_is_smoother():
    track = Track.load("default")
    bot = SimplixBot(track, SPEC)
    assert (np.abs(bot.offsets) <= track.width / 2 - bot.params.edge_margin_m + 1e-9).all()
    line = np.abs(speed_profile(bot.line_xy, SPEC, bot.params)[1])
    centre = np.abs(speed_profile(track.xy, SPEC, bot.params)[1])
    assert line.max() < centre.max()
    assert np.square(line).mean() < np.square(centre).mean()
    assert racing_line_offsets(track, 1.6).shape == (track.n,)


def test_speed_profile_respects_grip_and_braking():
    track = Track.load("technical")
    bot = SimplixBot(track, SPEC)
    v, kappa = bot.target_speed, bot.line_curvature
    lateral = v**2 * np.abs(kappa)
    assert lateral.max() <= bot.params.grip_fraction * SPEC.tyre_mu * GRAVITY_MPS2 + 1e-6
    ds = track.ds_m
    decel = (v**2 - np.roll(v, -1) ** 2) / (2 * ds)
    assert decel.max() <= bot.params.brake_decel_mps2 * 1.05


def test_bot_policy_equals_reference_action():
    env = RegQRacing(control="steer_pedals")
    obs, info = env.reset(seed=0)
    for _ in range(100):
        action = env.bot.act(env.car_state())
        np.testing.assert_array_equal(action, info["reference_action"])
        obs, reward, _, _, info = env.step(action)


def test_bot_is_good_not_optimal():
    """A faster-planning bot laps quicker: the reference leaves room for improvement."""
    from dataclasses import replace

    def lap_time(params):
        env = RegQRacing(track="technical", bot_params=params)
        _, info = env.reset(seed=0)
        for _ in range(4000):
            _, _, _, _, info = env.step(info["reference_action"])
            if info["lap"] >= 1:
                return info["lap_time_s"], info["recoveries"]
        return math.inf, info["recoveries"]

    base = SimplixBot(Track.load("technical"), SPEC).params
    t_ref, rec_ref = lap_time(base)
    t_fast, rec_fast = lap_time(replace(base, grip_fraction=0.95, brake_decel_mps2=10.0))
    assert rec_ref == 0 and rec_fast == 0
    assert t_fast < t_ref - 1.0


def test_bot_off_its_line_asks_for_no_more_than_the_tyres_can_give():
    """Far off the racing line at speed, the pursuit curvature is capped at mu g / v^2: the
    wheel angle stays near the grip limit's instead of full lock (sane labels off the line)."""
    env = RegQRacing(steer_range=1.0)
    env.reset(seed=0)
    bot, track, spec = env.bot, env.track, env.car_spec
    i = 200
    x, y = track.xy[i]
    heading = math.atan2(*(track.xy[i + 1] - track.xy[i])[::-1])
    normal = np.array([-math.sin(heading), math.cos(heading)])
    speed = 30.0
    for side in (-1.0, 1.0):
        px, py = np.array([x, y]) + side * 5.0 * normal
        state = CarState(px, py, heading, speed * math.cos(heading), speed * math.sin(heading), i)
        steer = bot.act(state)[0]
        k_max = spec.tyre_mu * GRAVITY_MPS2 / speed**2
        delta_max = math.atan(spec.wheelbase_m * k_max) + bot._understeer_rad_per_mps2 * (
            speed**2 * k_max)
        p = bot.params  # plus the (speed-faded) offset correction, at most for 5 m + half width
        delta_max += p.offset_gain_rad_per_m * (p.offset_fade_mps / speed) ** 2 * (
            5.0 + track.width[i] / 2)
        assert abs(steer) * math.radians(spec.steer_lock_deg) <= delta_max + 1e-3
        assert np.sign(steer) == -side  # back towards the line


def test_drive_equals_the_substeps_written_out():
    """``Car.drive`` is the env's control step: per substep, the axles' surface from the
    centre-line sample's frame, ``apply_controls``, ``space.step`` (bit for bit; ``drive``
    calls Chipmunk directly, the written-out loop goes through pymunk's properties)."""
    track = Track.load("default")
    i = 40
    x0, y0 = track.xy[i]
    tx, ty = track.tangent[i]
    hw = float(track.width[i] / 2)
    cars = []
    for _ in range(2):
        space = pymunk.Space()
        car = Car(SPEC, space)
        # off the centre line, so that the rear axle is on grass and the front is not
        car.place(x0 - ty * (hw + 0.2), y0 + tx * (hw + 0.2), math.atan2(ty, tx) - 0.6)
        car.body.velocity = (20.0 * tx, 20.0 * ty)
        cars.append(car)
    a, b = cars
    for k in range(30):
        steer = 0.3 * math.sin(k)
        throttle, brake = (0.6 if k % 3 else 0.0), (0.4 if k % 5 == 0 else 0.0)
        a.drive(steer, throttle, brake, DT, 3, track, i, hw)
        for _ in range(3):
            x, y = b.body.position
            h = b.body.angle
            _, lat_f = track.frame(i, x + SPEC.front_axle_m * math.cos(h),
                                   y + SPEC.front_axle_m * math.sin(h))
            _, lat_r = track.frame(i, x - SPEC.rear_axle_m * math.cos(h),
                                   y - SPEC.rear_axle_m * math.sin(h))
            b.apply_controls(steer, throttle, brake, abs(lat_f) > hw, abs(lat_r) > hw, DT)
            b.space.step(DT)
        assert tuple(a.body.position) == tuple(b.body.position)
        assert tuple(a.body.velocity) == tuple(b.body.velocity)
        assert a.body.angle == b.body.angle
        assert a.pose() == (*b.body.position, b.body.angle, *b.body.velocity)
