"""The car: a pymunk rigid body driven by a two-axle tyre model.

Units are SI throughout (m, s, kg, N, rad). World frame: x east, y north, angle counter-clockwise
from +x. Car frame: x forward, y left. Positive steering turns left.

The tyre model is a "bicycle" model with one tyre per axle:

* lateral force from the slip angle, linear up to the friction limit (cornering stiffness),
* longitudinal drive force on the rear axle, limited by engine power and a traction cap,
* brake force split between the axles,
* each axle's total force limited by a friction circle of radius ``mu * F_z`` (static loads),
* aero drag ``0.5 rho CdA v^2`` and rolling resistance ``c_rr m g`` at the centre of mass.

Explicit integration of stiff tyre forces oscillates at low speed, so every force that opposes a
velocity is capped at what would bring that velocity to zero within one substep.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import pymunk
from pymunk._chipmunk_cffi import lib as _chipmunk

from regq_envs.assets import resolve_asset
from regq_envs.racing.track import Track

GRAVITY_MPS2 = 9.81
CAR_FORMAT = "regq-car/1"


@dataclass(frozen=True)
class CarSpec:
    """Every number of a car, read from ``assets/cars/<name>.json`` (SI units)."""

    name: str
    mass_kg: float
    length_m: float
    width_m: float
    front_axle_m: float
    """Distance from the centre of mass forward to the front axle."""
    rear_axle_m: float
    """Distance from the centre of mass back to the rear axle."""
    steer_lock_deg: float
    """Front-wheel angle at full steering input (before the env's steering range)."""
    tyre_mu: float
    cornering_stiffness_front_n_per_rad: float
    cornering_stiffness_rear_n_per_rad: float
    """A stiffer rear axle makes the car understeer, and so stable at speed."""
    engine_power_w: float
    max_drive_force_n: float
    max_brake_force_n: float
    brake_front_share: float
    drag_area_m2: float
    air_density_kg_m3: float
    rolling_resistance: float
    grass_mu: float
    grass_rolling_resistance: float
    description: str = ""

    @property
    def wheelbase_m(self) -> float:
        return self.front_axle_m + self.rear_axle_m

    @classmethod
    def load(cls, name_or_path: str | os.PathLike[str] = "lynx220") -> CarSpec:
        """Load a shipped car by name or a car file by path.

        Raises:
            FileNotFoundError: no such car.
            ValueError: the file is not valid JSON, lacks a field, or holds a bad number.
        """
        path = resolve_asset("cars", name_or_path, ".json")
        try:
            raw = json.loads(Path(path).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ValueError(f"car file {path} is not readable JSON: {exc}") from exc
        if not isinstance(raw, dict) or raw.get("format") != CAR_FORMAT:
            raise ValueError(f"car file {path}: expected a JSON object with format {CAR_FORMAT!r}")
        return cls.from_dict(raw, source=str(path))

    @classmethod
    def from_dict(cls, raw: dict[str, object], source: str = "<dict>") -> CarSpec:
        """Build and validate a spec from a dict (the file's content)."""
        values: dict[str, object] = {}
        for f in fields(cls):
            if f.name not in raw:
                if f.name == "description":
                    continue
                raise ValueError(f"car file {source}: missing field {f.name!r}")
            values[f.name] = raw[f.name]
        spec = cls(**values)  # type: ignore[arg-type]
        spec.validate(source)
        return spec

    def validate(self, source: str = "<spec>") -> None:
        """Raise ``ValueError`` naming the first field that is not a positive finite number."""
        for f in fields(self):
            if f.name in ("name", "description"):
                continue
            value = getattr(self, f.name)
            if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"car {source}: {f.name} must be a positive number, got {value!r}")
        if not 0.0 <= self.brake_front_share <= 1.0:
            raise ValueError(f"car {source}: brake_front_share must lie in [0, 1]")


# The Chipmunk functions behind pymunk's Body properties and Space.step, called on the
# body's and the space's C handles. ``body.position`` wraps the same call and builds a Vec2d;
# ``space.step`` adds bookkeeping for collision callbacks and for shapes added or removed
# during a step, and the env uses neither (pymunk is pinned to 7.x, where these names hold).
_get_position = _chipmunk.cpBodyGetPosition
_get_velocity = _chipmunk.cpBodyGetVelocity
_get_angle = _chipmunk.cpBodyGetAngle
_get_angular_velocity = _chipmunk.cpBodyGetAngularVelocity
_set_force = _chipmunk.cpBodySetForce
_set_torque = _chipmunk.cpBodySetTorque
_space_step = _chipmunk.cpSpaceStep


class Car:
    """One car in a pymunk space.

    Args:
        spec: the car's numbers.
        space: the pymunk space it lives in (walls are static shapes in the same space).
    """

    def __init__(self, spec: CarSpec, space: pymunk.Space) -> None:
        self.spec = spec
        self.space = space
        s = spec
        load_front_n = s.mass_kg * GRAVITY_MPS2 * s.rear_axle_m / s.wheelbase_m
        load_rear_n = s.mass_kg * GRAVITY_MPS2 * s.front_axle_m / s.wheelbase_m
        self._steer_lock_rad = math.radians(s.steer_lock_deg)
        # per axle: (arm from the centre of mass along the car's x (m), the axle's share of the
        # mass (kg), friction-circle radius on tarmac and on grass (N), cornering stiffness
        # (N/rad), brake share, driven); products of the spec's numbers are formed here once
        self._front = (s.front_axle_m, load_front_n / GRAVITY_MPS2, s.tyre_mu * load_front_n,
                       s.grass_mu * load_front_n, s.cornering_stiffness_front_n_per_rad,
                       s.brake_front_share, False)
        self._rear = (-s.rear_axle_m, load_rear_n / GRAVITY_MPS2, s.tyre_mu * load_rear_n,
                      s.grass_mu * load_rear_n, s.cornering_stiffness_rear_n_per_rad,
                      1.0 - s.brake_front_share, True)
        # resistance: 0.5 rho CdA (N s^2/m^2) and the rolling force on tarmac / grass (N)
        self._drag_n_per_mps2 = 0.5 * s.air_density_kg_m3 * s.drag_area_m2
        self._rolling_n = s.rolling_resistance * s.mass_kg * GRAVITY_MPS2
        self._rolling_grass_n = s.grass_rolling_resistance * s.mass_kg * GRAVITY_MPS2
        self._cp_space = space._space
        self._build_body()
        space.add(self.body, self.shape)

    def _build_body(self) -> None:
        # a new pymunk body and box shape, not yet in the space (the C body handle the substep
        # loop works on is taken here)
        s = self.spec
        moment = pymunk.moment_for_box(s.mass_kg, (s.length_m, s.width_m))
        self.body = pymunk.Body(s.mass_kg, moment)
        self.shape = pymunk.Poly.create_box(self.body, (s.length_m, s.width_m), radius=0.05)
        self.shape.friction = 0.6
        self.shape.elasticity = 0.1
        self._cp_body = self.body._body

    def __getstate__(self) -> dict[str, object]:
        # the C handles do not pickle; pymunk pickles the body and the space themselves
        state = self.__dict__.copy()
        del state["_cp_body"], state["_cp_space"]
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._cp_body = self.body._body
        self._cp_space = self.space._space

    # -- state -------------------------------------------------------------------------------
    def place(self, x_m: float, y_m: float, heading_rad: float, fresh: bool = False) -> None:
        """Put the car at rest at a pose; forgets all contact history with the walls.

        ``fresh=False`` (a recovery) keeps the body: a wall contact in the step before leaves
        the contact solver's bias velocity (chipmunk's ``v_bias``, ``w_bias``, which pymunk does
        not expose) on it, and the next step's position update still applies it, as it always
        has within an episode. ``fresh=True`` (an episode's start) builds a new body instead,
        so that no part of the previous episode reaches the next one: ``reset(seed=s)`` then
        drives exactly as a new env's does.
        """
        self.space.remove(self.body, self.shape)
        if fresh:
            self._build_body()
        self.body.position = (x_m, y_m)
        self.body.angle = heading_rad
        self.body.velocity = (0.0, 0.0)
        self.body.angular_velocity = 0.0
        self.body.force = (0.0, 0.0)
        self.body.torque = 0.0
        self.space.add(self.body, self.shape)

    @property
    def speed_mps(self) -> float:
        vx, vy = self.body.velocity
        return math.hypot(vx, vy)

    def pose(self) -> tuple[float, float, float, float, float]:
        """``(x_m, y_m, heading_rad, vx_mps, vy_mps)``: the body's position, angle and
        velocity, read in one go."""
        cp = self._cp_body
        p = _get_position(cp)
        v = _get_velocity(cp)
        return p.x, p.y, _get_angle(cp), v.x, v.y

    # -- dynamics ----------------------------------------------------------------------------
    def drive(self, steer: float, throttle: float, brake: float, dt_s: float, substeps: int,
              track: Track, index: int, half_width_m: float) -> None:
        """Hold the controls for ``substeps`` physics steps of ``dt_s`` s each.

        Before each step, an axle is on grass when its lateral offset from centre-line sample
        ``index`` of ``track`` (:meth:`Track.frame`) exceeds ``half_width_m``; then the forces
        are set as :meth:`apply_controls` sets them and the space steps.

        Args:
            steer: steering input in [-1, 1] of full lock (positive = left).
            throttle: in [0, 1].
            brake: in [0, 1].
        """
        cp, cp_space, frame = self._cp_body, self._cp_space, track.frame
        front, rear = self.spec.front_axle_m, self.spec.rear_axle_m
        cos, sin = math.cos, math.sin
        for _ in range(substeps):
            p = _get_position(cp)
            x, y = p.x, p.y
            h = _get_angle(cp)
            c, s = cos(h), sin(h)
            _, lat_f = frame(index, x + front * c, y + front * s)
            _, lat_r = frame(index, x - rear * c, y - rear * s)
            self._set_forces(h, c, s, steer, throttle, brake, abs(lat_f) > half_width_m,
                             abs(lat_r) > half_width_m, dt_s)
            _space_step(cp_space, dt_s)

    def apply_controls(
        self,
        steer: float,
        throttle: float,
        brake: float,
        front_on_grass: bool,
        rear_on_grass: bool,
        dt_s: float,
    ) -> None:
        """Set this substep's total force and torque on the body (pymunk clears them per step).

        Args:
            steer: steering input in [-1, 1] of full lock (positive = left).
            throttle: in [0, 1].
            brake: in [0, 1].
            front_on_grass, rear_on_grass: surface under each axle.
            dt_s: the substep length that caps the damping forces.
        """
        theta = self.body.angle
        self._set_forces(theta, math.cos(theta), math.sin(theta), steer, throttle, brake,
                         front_on_grass, rear_on_grass, dt_s)

    def _set_forces(self, theta: float, cos_t: float, sin_t: float, steer: float,
                    throttle: float, brake: float, front_on_grass: bool, rear_on_grass: bool,
                    dt_s: float) -> None:
        """:meth:`apply_controls` given the body's angle ``theta`` (rad) and its cosine and
        sine."""
        cp = self._cp_body
        v = _get_velocity(cp)
        vx, vy = v.x, v.y
        omega = _get_angular_velocity(cp)
        axle = self._axle_force
        ffx, ffy, ftq = axle(self._front, theta + steer * self._steer_lock_rad, cos_t, sin_t,
                             vx, vy, omega, throttle, brake, front_on_grass, dt_s)
        rfx, rfy, rtq = axle(self._rear, theta, cos_t, sin_t, vx, vy, omega, throttle, brake,
                             rear_on_grass, dt_s)
        fx_res, fy_res = self._resistance(vx, vy, front_on_grass or rear_on_grass, dt_s)
        _set_force(cp, (0.0 + ffx + rfx - fx_res, 0.0 + ffy + rfy - fy_res))
        _set_torque(cp, 0.0 + ftq + rtq)

    def _axle_force(self, axle: tuple[float, float, float, float, float, float, bool],
                    wheel_angle: float, cos_t: float, sin_t: float, vx: float, vy: float,
                    omega: float, throttle: float, brake: float, grass: bool,
                    dt_s: float) -> tuple[float, float, float]:
        """One axle's tyre force in the world frame (N, N) and its torque about the centre of
        mass (N m); ``axle`` is ``self._front`` or ``self._rear``, ``wheel_angle`` the wheels'
        heading (rad), ``cos_t, sin_t`` the body's."""
        arm, axle_mass, f_max_tarmac, f_max_grass, stiffness, brake_share, driven = axle
        # velocity of the axle point: v + omega x r, r = arm * (cos, sin)
        rx, ry = arm * cos_t, arm * sin_t
        pvx = vx - omega * ry
        pvy = vy + omega * rx
        cw, sw = math.cos(wheel_angle), math.sin(wheel_angle)
        v_long = pvx * cw + pvy * sw
        v_lat = -pvx * sw + pvy * cw
        f_max = f_max_grass if grass else f_max_tarmac

        # lateral: linear in slip angle, capped by the one-substep damping limit
        # (comparisons in place of min/max: each picks the operand the builtin picks)
        speed_long = abs(v_long)
        f_lat = -math.atan2(v_lat, 1.0 if speed_long < 1.0 else speed_long) * stiffness
        f_lat_cap = axle_mass * abs(v_lat) / dt_s
        if not f_lat < f_lat_cap:  # min(f_lat_cap, f_lat)
            f_lat = f_lat_cap
        if not f_lat > -f_lat_cap:  # max(-f_lat_cap, f_lat)
            f_lat = -f_lat_cap

        # longitudinal: drive (rear), brakes (both), capped so braking never reverses
        f_long = 0.0
        if driven and throttle > 0.0:
            s = self.spec
            f_drive = s.engine_power_w / (1.0 if v_long < 1.0 else v_long)
            f_long += throttle * (s.max_drive_force_n if s.max_drive_force_n < f_drive
                                  else f_drive)
        if brake > 0.0 and v_long != 0.0:
            f_brake = brake * brake_share * self.spec.max_brake_force_n
            f_brake_cap = axle_mass * speed_long / dt_s
            if f_brake_cap < f_brake:
                f_brake = f_brake_cap
            f_long -= math.copysign(f_brake, v_long)

        # friction circle; the drive force only gets the grip the tyre does not need
        # sideways (a traction control), while braking shares it proportionally
        if abs(f_lat) > f_max:
            f_lat = math.copysign(f_max, f_lat)
        if f_long > 0.0:
            f_grip = math.sqrt(f_max * f_max - f_lat * f_lat)
            if f_grip < f_long:
                f_long = f_grip
        else:
            f_norm = math.hypot(f_long, f_lat)
            if f_norm > f_max:
                scale = f_max / f_norm
                f_long *= scale
                f_lat *= scale

        fwx = f_long * cw - f_lat * sw
        fwy = f_long * sw + f_lat * cw
        return fwx, fwy, rx * fwy - ry * fwx

    def _resistance(self, vx: float, vy: float, on_grass: bool,
                    dt_s: float) -> tuple[float, float]:
        """Drag and rolling resistance (N, N, world frame) opposing the velocity ``(vx, vy)``
        m/s at the centre of mass, capped so one substep cannot reverse it."""
        speed = math.hypot(vx, vy)
        if speed <= 1e-6:
            return 0.0, 0.0
        f_res = self._drag_n_per_mps2 * speed * speed
        f_res += self._rolling_grass_n if on_grass else self._rolling_n
        f_res = min(f_res, self.spec.mass_kg * speed / dt_s)
        return f_res * vx / speed, f_res * vy / speed


def walled_space(track: Track) -> pymunk.Space:
    """A pymunk space without gravity (top-down) whose static body holds ``track``'s walls:
    one segment (radius 1 m, friction 0.6, elasticity 0.1) per pair of consecutive finite
    points of each closed wall polyline (:meth:`~regq_envs.racing.track.Track.wall_polylines`,
    metres)."""
    space = pymunk.Space()
    space.gravity = (0.0, 0.0)
    space.iterations = 10
    static = space.static_body
    walls = []
    for line in track.wall_polylines():
        n = len(line)
        for i in range(n):
            a, b = line[i], line[(i + 1) % n]
            if np.isfinite(a).all() and np.isfinite(b).all():
                seg = pymunk.Segment(static, tuple(a), tuple(b), 1.0)
                seg.friction = 0.6
                seg.elasticity = 0.1
                walls.append(seg)
    space.add(*walls)
    return space
