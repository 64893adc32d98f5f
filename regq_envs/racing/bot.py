"""A Simplix-style reference driver: racing line, speed profile, look-ahead steering, pedals.

The bot is deliberately good, not optimal: its line minimises curvature (not lap time), its speed
profile uses a fraction of the tyres' grip and a conservative braking rate, and its steering is a
pure-pursuit follower with an understeer feed-forward. That leaves room for RL to beat it, which
is the paper's point.

Usage as a policy on its own (``info["reference_action"]`` is the same thing)::

    >>> import gymnasium as gym
    >>> import regq_envs
    >>> env = gym.make("RegQRacing-v1")
    >>> obs, info = env.reset(seed=0)
    >>> bot = env.unwrapped.bot
    >>> action = bot.act(env.unwrapped.car_state())
    >>> bool((action == info["reference_action"]).all())
    True
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from regq_envs.numeric import is_real
from regq_envs.racing.car import GRAVITY_MPS2, CarSpec
from regq_envs.racing.track import Track


@dataclass(frozen=True)
class BotParams:
    """Tuning of the reference driver (SI units)."""

    edge_margin_m: float = 1.6
    """Closest the racing line comes to a road edge (car half width plus a safety gap)."""
    grip_fraction: float = 0.82
    """Share of the tyre friction the speed profile plans to use in bends."""
    brake_decel_mps2: float = 7.5
    """Deceleration the braking pass plans with (the car can brake at about mu * g)."""
    top_speed_mps: float = 75.0
    lookahead_base_m: float = 8.0
    """Pure-pursuit look-ahead at standstill."""
    lookahead_gain_s: float = 0.5
    """Extra look-ahead per m/s of speed."""
    offset_gain_rad_per_m: float = 0.01
    """Steering correction per metre of lateral offset from the racing line (at low speed)."""
    offset_fade_mps: float = 10.0
    """Above this speed the offset correction falls off as (offset_fade / speed)^2."""
    speed_lead_s: float = 0.5
    """How far ahead (in seconds of travel) the speed controller reads the target speed."""
    pedal_gain_per_mps: float = 0.6
    """Pedal command per m/s of speed error (positive throttle, negative brake)."""
    pursuit_grip_factor: float = 1.0
    """The pursuit curvature is capped at ``factor * mu * g / v^2``: off the line the bot turns
    back at the tyres' limit instead of asking for a wheel angle no tyre can follow (such labels
    would teach an imitating actor to steer far too hard)."""


@dataclass(frozen=True)
class CarState:
    """What the bot needs of the car: pose (m, rad), velocity (m/s) and nearest track index."""

    x_m: float
    y_m: float
    heading_rad: float
    vx_mps: float
    vy_mps: float
    index: int


def racing_line_offsets(track: Track, edge_margin_m: float, iterations: int = 1500) -> NDArray:
    """Lateral offsets (n,) of a minimum-curvature line inside the road, metres (left positive).

    Minimises the sum of squared second differences of the line's points (a discrete bending
    energy, proportional to the summed squared curvature at equal spacing) subject to
    ``|offset| <= width/2 - edge_margin``, by accelerated projected gradient descent (FISTA).
    It runs on a 10 m grid first, so whole bends converge, and is refined at full resolution.
    """
    limit = np.maximum(track.width / 2 - edge_margin_m, 0.0)
    step = max(1, round(10.0 / track.ds_m))
    offsets = np.zeros(track.n)
    for stride, iters in ((step, iterations), (1, iterations // 3)):
        idx = np.arange(0, track.n, stride)
        c, nrm, lim = track.xy[idx], track.normal[idx], limit[idx]
        o = offsets[idx]
        o_prev, t = o.copy(), 1.0
        for _ in range(iters):
            t_next = 0.5 * (1.0 + math.sqrt(1.0 + 4.0 * t * t))
            y = o + ((t - 1.0) / t_next) * (o - o_prev)
            p = c + nrm * y[:, None]
            d = np.roll(p, 1, axis=0) - 2.0 * p + np.roll(p, -1, axis=0)
            grad_p = 2.0 * (np.roll(d, 1, axis=0) - 2.0 * d + np.roll(d, -1, axis=0))
            grad = np.einsum("ij,ij->i", grad_p, nrm)
            o_prev, o, t = o, np.clip(y - grad / 32.0, -lim, lim), t_next
        # back to full resolution (periodic linear interpolation)
        s_idx = np.concatenate([idx, [track.n]])
        offsets = np.interp(np.arange(track.n), s_idx, np.concatenate([o, o[:1]]))
    return offsets


def speed_profile(
    line_xy: NDArray, car: CarSpec, params: BotParams
) -> tuple[NDArray, NDArray]:
    """Target speed (n,) along a closed line, m/s, and the line's curvature (n,), 1/m.

    ``v = sqrt(grip * mu * g / |kappa|)`` in bends, then a backward pass limits deceleration to
    ``brake_decel`` and a forward pass limits acceleration to what power and traction allow.
    """
    nxt = np.roll(line_xy, -1, axis=0)
    seg = nxt - line_xy
    ds = np.linalg.norm(seg, axis=1)
    heading = np.arctan2(seg[:, 1], seg[:, 0])
    dh = np.angle(np.exp(1j * (heading - np.roll(heading, 1))))
    kappa = dh / np.maximum(ds, 1e-6)
    k = 3
    kernel = np.ones(2 * k + 1) / (2 * k + 1)
    kappa = np.convolve(np.concatenate([kappa[-k:], kappa, kappa[:k]]), kernel, mode="valid")
    mu_g = params.grip_fraction * car.tyre_mu * GRAVITY_MPS2
    v = np.minimum(np.sqrt(mu_g / np.maximum(np.abs(kappa), 1e-9)), params.top_speed_mps)
    n = len(v)
    v_list = v.tolist()
    ds_list = ds.tolist()
    for _ in range(2):  # twice round so the closed loop is consistent at the seam
        for i in range(n - 1, -1, -1):
            j = (i + 1) % n
            v_list[i] = min(v_list[i], math.sqrt(v_list[j] ** 2
                                                 + 2 * params.brake_decel_mps2 * ds_list[i]))
    for _ in range(2):
        for i in range(n):
            j = (i - 1) % n
            vj = v_list[j]
            drive = min(car.engine_power_w / max(vj, 1.0), car.max_drive_force_n,
                        car.tyre_mu * car.mass_kg * GRAVITY_MPS2 * 0.5)
            drag = 0.5 * car.air_density_kg_m3 * car.drag_area_m2 * vj * vj
            accel = max((drive - drag) / car.mass_kg, 0.0)
            v_list[i] = min(v_list[i], math.sqrt(vj * vj + 2 * accel * ds_list[j]))
    return np.asarray(v_list), kappa


class SimplixBot:
    """The reference actor of ``RegQRacing-v1`` (and ``-v0``: the same bot).

    Args:
        track: the track it drives.
        car: the car's numbers.
        steer_range: fraction of full lock that action +-1 means (the paper's bot: 0.25).
        control: ``"steer"`` (action = [steer]) or ``"steer_pedals"`` (action = [steer, pedal]).
        params: tuning.
        steer_limit: fraction of full lock the bot itself may use (``None``: ``steer_range``,
            i.e. its steering saturates at action +-1). The paper's setting is an agent with the
            whole lock (``steer_range=1``) and a bot clipped to a quarter (``steer_limit=0.25``),
            so the bot's saturated steering is +-0.25 in action units.
    """

    needs_rng = False  #: a pure function of the state: no seeded memory

    def __init__(
        self,
        track: Track,
        car: CarSpec,
        steer_range: float = 0.25,
        control: str = "steer",
        params: BotParams | None = None,
        steer_limit: float | None = None,
    ) -> None:
        if steer_limit is not None and not (is_real(steer_limit) and 0 < steer_limit <= 1):
            raise ValueError(f"steer_limit must be a number in (0, 1] (a fraction of full lock), "
                             f"got {steer_limit!r}")
        steer_limit = None if steer_limit is None else float(steer_limit)
        steer_range = float(steer_range)
        self.track = track
        self.car = car
        self.steer_range = steer_range
        self.control = control
        self.params = params or BotParams()
        self.offsets = track.derived(
            ("racing_line", self.params.edge_margin_m),
            lambda: racing_line_offsets(track, self.params.edge_margin_m))
        self.line_xy = track.offset_polyline(self.offsets)
        self.target_speed, self.line_curvature = speed_profile(self.line_xy, car, self.params)
        self._lx = self.line_xy[:, 0].tolist()
        self._ly = self.line_xy[:, 1].tolist()
        self._off = self.offsets.tolist()
        self._v = self.target_speed.tolist()
        self._lock_rad = math.radians(car.steer_lock_deg) * steer_range
        self.steer_limit = steer_range if steer_limit is None else min(steer_limit, steer_range)
        self._max_steer = self.steer_limit / steer_range  # in action units, <= 1
        # understeer gradient of the bicycle model: m_front / C_front - m_rear / C_rear
        mass_front = car.mass_kg * car.rear_axle_m / car.wheelbase_m
        mass_rear = car.mass_kg * car.front_axle_m / car.wheelbase_m
        self._understeer_rad_per_mps2 = (mass_front / car.cornering_stiffness_front_n_per_rad
                                         - mass_rear / car.cornering_stiffness_rear_n_per_rad)
        # the pursuit's lateral-acceleration cap (m/s^2) and the wheelbase (m), formed once
        self._grip_accel_mps2 = self.params.pursuit_grip_factor * car.tyre_mu * GRAVITY_MPS2
        self._wheelbase_m = car.wheelbase_m

    def reset(self, rng: np.random.Generator | None = None) -> None:
        """Nothing to forget: the bot is a function of the state (the reference drivers'
        common face, ``regq_envs.racing.references``)."""

    def commands(self, state: CarState) -> tuple[float, float]:
        """(steer, pedal) in [-1, 1]: steer in units of the steering range, pedal > 0 throttle."""
        return self.commands_at(state.x_m, state.y_m, state.heading_rad, state.vx_mps,
                                state.vy_mps, state.index)

    def commands_at(self, x_m: float, y_m: float, heading_rad: float, vx_mps: float,
                    vy_mps: float, index: int) -> tuple[float, float]:
        """:meth:`commands` of the state given as numbers (m, rad, m/s, track index)."""
        p, track, car = self.params, self.track, self.car
        n, ds = track.n, track.ds_m
        speed = math.hypot(vx_mps, vy_mps)
        cos_h, sin_h = math.cos(heading_rad), math.sin(heading_rad)
        # pure pursuit from the rear axle towards a point on the line ahead
        rear_x = x_m - car.rear_axle_m * cos_h
        rear_y = y_m - car.rear_axle_m * sin_h
        lookahead = p.lookahead_base_m + p.lookahead_gain_s * speed
        j = (index + round(lookahead / ds)) % n
        dx, dy = self._lx[j] - rear_x, self._ly[j] - rear_y
        fwd = dx * cos_h + dy * sin_h
        left = -dx * sin_h + dy * cos_h
        dist2 = max(fwd * fwd + left * left, 1e-6)
        curvature = 2.0 * left / dist2
        k_max = self._grip_accel_mps2 / max(speed * speed, 1e-6)
        curvature = max(-k_max, min(k_max, curvature))
        # geometry, plus the extra wheel angle an understeering car needs at lateral accel v^2 k
        delta = math.atan(self._wheelbase_m * curvature)
        delta += self._understeer_rad_per_mps2 * speed * speed * curvature
        _, lateral = track.frame(index, x_m, y_m)
        # the offset term fades with speed: at speed a small wheel angle already turns hard
        fade = min(1.0, (p.offset_fade_mps / max(speed, 1e-3)) ** 2)
        delta -= p.offset_gain_rad_per_m * fade * (lateral - self._off[index])
        steer = max(-self._max_steer, min(self._max_steer, delta / self._lock_rad))
        # speed controller reading the profile a little ahead
        k = (index + round((p.speed_lead_s * speed) / ds)) % n
        pedal = max(-1.0, min(1.0, p.pedal_gain_per_mps * (self._v[k] - speed)))
        return steer, pedal

    def act(self, state: CarState) -> NDArray[np.float32]:
        """The bot's action in the env's action space: shape (1,) or (2,), float32 in [-1, 1]."""
        steer, pedal = self.commands(state)
        if self.control == "steer":
            return np.array([steer], dtype=np.float32)
        return np.array([steer, pedal], dtype=np.float32)

    def __call__(self, state: CarState) -> NDArray[np.float32]:
        return self.act(state)
