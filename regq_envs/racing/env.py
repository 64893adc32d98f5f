"""``RegQRacing-v1`` / ``-v0``: pixel top-down racing on pymunk with a reference driver's action in
``info``."""

from __future__ import annotations

import math
import os
from collections import deque
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from regq_envs.numeric import is_integer
from regq_envs.racing.bot import BotParams, CarState, SimplixBot
from regq_envs.racing.car import Car, CarSpec, walled_space
from regq_envs.racing.options import check_options, make_track, start_index
from regq_envs.racing.references import make_reference
from regq_envs.racing.render import TrackImage, ViewRenderer
from regq_envs.racing.state import STATE_HIGH, lookahead_samples, state_vector
from regq_envs.racing.track import Track

CONTROL_DT_S = 0.05
#: Velocity along the track's direction (m/s) below whose negative the car drives the wrong way.
WRONG_WAY_SPEED_MPS = 1.0


class RegQRacing(gym.Env[NDArray[Any], NDArray[np.float32]]):
    """Top-down racing from pixels, with a reference driver's action at every step.

    ## Description
    A rear-wheel-drive GT car (Speed Dreams' "Lynx 220" numbers, ``assets/cars/lynx220.json``)
    on a closed circuit, simulated with pymunk at a 20 Hz control rate (``physics_substeps``
    physics steps per control step). Tyre forces follow a friction-circle model; engine power,
    brakes, aero drag and rolling resistance act on the car; grass off the tarmac has less grip
    and more resistance; walls ``wall_margin_m`` outside the road stop the car. A Simplix-style
    bot (``regq_envs.racing.bot.SimplixBot``) drives a low-curvature racing line and is the
    default reference actor: ``info["reference_action"]`` is what it would do in the current
    state. ``reference="cautious"`` or ``"novice"`` labels the steps with a graded, imperfect
    driver instead (``regq_envs.racing.references``): a pace-limited speed profile, or the
    bot's commands carried out late, laggy and noisy. Only the labels change with the
    reference: the task (dynamics, rewards, recoveries, and in ``control="steer"`` the pedals,
    worked by the default bot's speed controller) is the same for every one, so returns stay
    comparable and the default bot's return stays the yardstick. This reproduces the set-up of
    Kangin, D. and Pugeault, N., "Continuous Control with a Combination of Supervised and
    Reinforcement Learning", IJCNN 2018 (SpeedDreams, Simplix bot, Lynx 220).

    ## Action Space
    ``Box(-1, 1, (1,), float32)`` with ``control="steer"`` (default, as in the paper: the agent
    steers and the bot's speed controller works the pedals), or ``Box(-1, 1, (2,), float32)`` =
    ``[steer, pedal]`` with ``control="steer_pedals"`` (pedal > 0 throttle, < 0 brake). Steering
    +-1 means +-``steer_range`` of the 45 deg lock (0.25 by default, the paper's bot limit);
    positive steers left. ``steer_range=1, bot_steer_limit=0.25`` is the paper's own setting:
    the agent may use the whole lock while the bot (and so ``info["reference_action"]``) stays
    within a quarter of it, i.e. within +-0.25 in action units. Finite actions outside [-1, 1]
    are clipped; NaN/inf actions and wrong shapes raise ``ValueError``.

    ## Observation Space
    ``obs_type="pixels"`` (default): ``Box(0, 255, (H, W, 3), uint8)``, ``(96, 96)`` by default,
    a car-centred heading-up view ``view_m`` metres wide with the car at 70% of the height
    (more road ahead than behind) and a speed bar on the left edge. ``obs_type="state"``:
    ``Box(-high, high, (9,), float32)`` = [speed / 50, lateral offset / half width, heading
    error (rad), yaw rate (rad/s), lateral velocity (m/s), centre-line curvature x 50 at 10, 25,
    50 and 100 m ahead], each clipped to ``high`` = [4, 5, pi, 20, 100, 50, 50, 50, 50].

    ## Rewards
    ``reward="speed"`` (default): the car's speed in m/s, in whatever direction it moves (>= 0,
    so Q >= 0 as the paper assumes), in ``info["reward_speed"]``. With ``wrong_way_pays=False``
    (v1's default) a step flagged wrong-way (``info["wrong_way"]``: velocity along the track
    below -1 m/s, see Episode End) earns 0, and every other step still earns the car's speed:
    a slide, and a car circling on the spot, earn their speed on each step on which the
    velocity along the track is not below -1 m/s (v1 also recovers a circling car whenever its
    wrong-way steps last 2 s without a break). ``reward="progress"``: the car's velocity along
    the track's direction at its nearest centre-line sample, clipped at 0 (m/s, in
    ``info["reward_progress"]``). It pays nothing on a step that moves backwards along the
    track (wrong-way steps included) and nothing for the sideways part of a slide; a car
    circling on the spot still earns on the steps of each circle on which it moves forwards
    along the track, though over whole circles it covers no distance. The ``reward_*`` entries
    of ``info`` sum to the reward. The step on which a recovery happens earns 0 (the car is
    put back at rest).

    ## Starting State
    At rest on the start line (centre-line sample 0) facing along the track, with a lateral
    offset uniform in +-0.5 m and a heading error uniform in +-0.02 rad drawn from
    ``self.np_random``. ``reset(options={"start_progress": f})`` starts at the centre-line
    sample at fraction ``f`` in [0, 1) of the lap instead (same jitter; ``f`` a Python or NumPy
    number, as is ``seed``); laps and ``progress``
    then count from that point. :func:`regq_envs.racing.evaluation_set` builds a fixed set of
    such starts spread along the lap. Each reset puts a new car body in the world, so
    ``reset(seed=s)`` starts the same episode whatever the env drove before.

    ## Episode End
    A continuing task: ``terminated`` is always False (laps do not end it). ``gym.make`` adds a
    ``TimeLimit`` of 3000 steps (150 s, the paper's L_TESTING_EPISODES), about one lap of the
    default track for the bot. When the car is stuck (mean speed below ``stuck_speed_mps`` over
    ``stuck_window_s``), has left the walled area, or (with ``wrong_way_window_s`` set, as in v1)
    has driven the wrong way on every step of the last ``wrong_way_window_s``, it is recovered:
    put at rest on the nearest centre-line point facing along the track; ``info["recovered"]``
    marks that step, ``info["recovery_cause"]`` says why (``"escape"``, ``"stuck"`` or
    ``"wrong_way"``; None on other steps) and ``info["recoveries"]`` counts them. Recovery is
    instant, so its time is excluded as in the paper.

    The car drives the wrong way when its velocity along the track's direction (the unit
    tangent at its nearest centre-line sample) is below ``-WRONG_WAY_SPEED_MPS`` (1 m/s).
    Velocity, not heading: a car spinning while it slides on along the track is not flagged,
    and a car stopped facing backwards is left to the stuck test.

    ## Info
    ``reference_action`` (float32, action shape), ``speed_mps``, ``lap`` (completed laps),
    ``lap_time_s`` (last completed lap, s, or None), ``progress`` (0..1 along the current lap),
    ``off_track`` (car centre off the tarmac), ``wrong_way`` (see Episode End), ``recovered``,
    ``recovery_cause``, ``recoveries``, ``distance_to_centre_m`` (signed, left positive),
    ``reward_speed`` or ``reward_progress`` (see Rewards), ``time_s``.

    ## Arguments
    | name | type | default | meaning |
    |---|---|---|---|
    | track | str, path, Track | ``"default"`` | shipped name, file, ``"procedural:SEED"``, Track |
    | car | str or path | ``"lynx220"`` | shipped car name or car file |
    | control | str | ``"steer"`` | ``"steer"`` or ``"steer_pedals"`` |
    | steer_range | float | 0.25 | fraction of full lock that action +-1 means, in (0, 1] |
    | bot_steer_limit | float, None | None | share of full lock the bot uses (None: steer_range) |
    | obs_type | str | ``"pixels"`` | ``"pixels"`` or ``"state"`` |
    | obs_size | int or (h, w) | 96 | observation size in pixels |
    | view_m | float | 64.0 | width of the observed area, metres |
    | render_mode | str or None | None | ``"rgb_array"``: a 480x480 view for people |
    | physics_substeps | int | 3 | pymunk steps per 0.05 s control step |
    | stuck_window_s | float | 3.0 | window of the stuck test, seconds |
    | stuck_speed_mps | float | 1.0 | mean speed below which the car counts as stuck |
    | bot_params | BotParams or None | None | tuning of the default bot (all references) |
    | reference | str | ``"bot"`` | labels: ``"bot"``, ``"cautious"`` or ``"novice"`` |
    | reward | str | ``"speed"`` | ``"speed"`` or ``"progress"`` (see Rewards) |
    | wrong_way_pays | bool | True (v1: False) | whether wrong-way steps earn the speed |
    | wrong_way_window_s | float, None | None (v1: 2.0) | wrong-way time that is recovered, s |

    An int or float argument may be a NumPy number too (``np.float32(0.5)``, ``np.int64(3)``);
    a bool is not taken for a number. ``RegQRacing(...)`` made directly has the defaults of
    this table, which are v0's; ``gym.make("RegQRacing-v1")`` sets v1's.

    ## Version History
    * v1: wrong-way steps earn 0 (``wrong_way_pays=False``) and 2 s of wrong-way driving is
      recovered (``wrong_way_window_s=2.0``); every other step earns its speed as in v0,
      circling on the spot included (see Rewards). The bot's returns are the same as under
      v0 (it never drives the wrong way). The benchmark's id.
    * v0: first version. Later additions leave its default trajectories, labels and rewards
      unchanged byte for byte: the graded references (``reference``; they change the labels
      only, the task is the same for every one), the ``reward`` and wrong-way arguments, and
      the ``wrong_way`` and ``recovery_cause`` infos.

    Example (run as a doctest):

    >>> import gymnasium as gym
    >>> import regq_envs
    >>> env = gym.make("RegQRacing-v1")
    >>> obs, info = env.reset(seed=1)
    >>> obs.shape, obs.dtype, env.action_space.shape
    ((96, 96, 3), dtype('uint8'), (1,))
    >>> obs, reward, terminated, truncated, info = env.step(info["reference_action"])
    >>> reward == info["reward_speed"], info["lap"], terminated
    (True, 0, False)
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        track: str | os.PathLike[str] | Track = "default",
        car: str | os.PathLike[str] = "lynx220",
        control: str = "steer",
        steer_range: float = 0.25,
        obs_type: str = "pixels",
        obs_size: int | tuple[int, int] = 96,
        view_m: float = 64.0,
        render_mode: str | None = None,
        physics_substeps: int = 3,
        stuck_window_s: float = 3.0,
        stuck_speed_mps: float = 1.0,
        bot_params: BotParams | None = None,
        bot_steer_limit: float | None = None,
        reference: str = "bot",
        reward: str = "speed",
        wrong_way_pays: bool = True,
        wrong_way_window_s: float | None = None,
    ) -> None:
        size = check_options(
            control=control, steer_range=steer_range, obs_type=obs_type,
            obs_size=obs_size, view_m=view_m, render_mode=render_mode,
            render_modes=self.metadata["render_modes"], physics_substeps=physics_substeps,
            stuck_window_s=stuck_window_s, stuck_speed_mps=stuck_speed_mps,
            reference=reference, reward=reward, wrong_way_pays=wrong_way_pays,
            wrong_way_window_s=wrong_way_window_s)
        # NumPy numbers (np.float32, np.int64) are let in; from here on they are Python's
        steer_range, view_m = float(steer_range), float(view_m)
        stuck_window_s, stuck_speed_mps = float(stuck_window_s), float(stuck_speed_mps)
        physics_substeps, wrong_way_pays = int(physics_substeps), bool(wrong_way_pays)
        if wrong_way_window_s is not None:
            wrong_way_window_s = float(wrong_way_window_s)
        self.track = make_track(track)
        self.car_spec = CarSpec.load(car)
        self.control = control
        self.steer_range = steer_range
        self.obs_type = obs_type
        self.render_mode = render_mode
        self.physics_substeps = physics_substeps
        self._dt_sub = CONTROL_DT_S / physics_substeps
        self.stuck_steps = max(1, round(stuck_window_s / CONTROL_DT_S))  #: stuck-test window, steps
        self._stuck_speed = stuck_speed_mps
        self.reference_name = reference
        self.reward_mode = reward
        self.wrong_way_pays = wrong_way_pays
        self._reward_key = f"reward_{reward}"
        #: consecutive wrong-way steps that are recovered (None: never)
        self._wrong_way_len = (None if wrong_way_window_s is None
                               else max(1, round(wrong_way_window_s / CONTROL_DT_S)))

        d = 1 if control == "steer" else 2
        self.action_space = spaces.Box(-1.0, 1.0, (d,), np.float32)
        if obs_type == "pixels":
            self.observation_space = spaces.Box(0, 255, (*size, 3), np.uint8)
        else:
            self.observation_space = spaces.Box(-STATE_HIGH, STATE_HIGH, dtype=np.float32)

        #: the default bot: the pedals of control="steer", and the reference when reference="bot"
        self.bot = SimplixBot(self.track, self.car_spec, self.steer_range, control, bot_params,
                              bot_steer_limit)
        #: the driver whose action info["reference_action"] is (regq_envs.racing.references)
        self.reference = make_reference(reference, self.track, self.car_spec, self.steer_range,
                                        control, bot_params, bot_steer_limit, bot=self.bot)
        self._build_world()
        self._obs_size = size
        self._view_m = view_m
        self._view: ViewRenderer | None = None
        if obs_type == "pixels":
            ppm = size[1] / view_m
            image = self.track.derived(("image", ppm), lambda: TrackImage(self.track, ppm))
            self._view = ViewRenderer(image, size, view_m, 0.7, self.car_spec)
        self._human_view: ViewRenderer | None = None
        self._read_track()
        #: the car's (x, y, heading, vx, vy) as of the last change (Car.pose), which the
        #: reference, observation and info read instead of asking the body again
        self._pose = self.car.pose()
        self._reset_episode_state()

    # -- construction ------------------------------------------------------------------------
    def _read_track(self) -> None:
        """The track's per-sample numbers as Python lists, which the step reads by index."""
        track = self.track
        self._state_lookahead = lookahead_samples(track)
        self._curv = track.curvature.tolist()
        self._halfw = (track.width / 2).tolist()
        self._tx, self._ty = track.tangent[:, 0].tolist(), track.tangent[:, 1].tolist()
        self._escape = (track.width / 2 + track.wall_margin_m + 3.0).tolist()

    def _build_world(self) -> None:
        self.space = walled_space(self.track)
        self.car = Car(self.car_spec, self.space)

    def _reset_episode_state(self) -> None:
        self._index = 0
        self._dist_m = 0.0
        self._last_s = 0.0
        self._lap = 0
        self._lap_start_s = 0.0
        self._last_lap_time: float | None = None
        self._time_s = 0.0
        self._recoveries = 0
        self._speeds: deque[float] = deque(maxlen=self.stuck_steps)
        self._speed_sum = 0.0
        self._wrong_way_steps = 0
        self._bot_pedal = 0.0
        self._reference = np.zeros(self.action_space.shape, dtype=np.float32)

    # -- gymnasium API -----------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[Any], dict[str, Any]]:
        super().reset(seed=int(seed) if is_integer(seed) else seed)  # NumPy ints too
        start = start_index(self.track, options)
        self._reset_episode_state()
        lateral = float(self.np_random.uniform(-0.5, 0.5))
        heading_err = float(self.np_random.uniform(-0.02, 0.02))
        if self.reference.needs_rng:  # drawn after the jitter, so the bot's episodes are as ever
            self.reference.reset(np.random.default_rng(int(self.np_random.integers(2**63))))
        x, y = self.track.xy[start] + self.track.normal[start] * lateral
        # a new body: no contact-solver bias of the previous episode reaches this one
        self.car.place(float(x), float(y), self.track.heading_rad(start) + heading_err,
                       fresh=True)
        self._pose = self.car.pose()
        self._index = self.track.nearest_index(float(x), float(y))
        self._last_s = self._s_of(self._index, float(x), float(y))
        self._dist_m = 0.0
        self._update_reference()
        return self._observation(), self._info(0.0, 0.0, False, False, None)

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[Any], float, bool, bool, dict[str, Any]]:
        reward, info = self._advance(self._check_action(action))
        return self._observation(), reward, False, False, info

    def _advance(self, a: list[float]) -> tuple[float, dict[str, Any]]:
        """One control step with a checked action (floats in [-1, 1]): physics, progress,
        recoveries and the next reference action; returns the reward and the info (the
        observation is left to :meth:`_observation` or :meth:`_observe_into`)."""
        steer = a[0]
        pedal = a[1] if self.control == "steer_pedals" else self._bot_pedal
        throttle = pedal if pedal > 0.0 else 0.0
        brake = -pedal if pedal < 0.0 else 0.0
        steer_lock_fraction = steer * self.steer_range

        car, track = self.car, self.track
        car.drive(steer_lock_fraction, throttle, brake, self._dt_sub, self.physics_substeps,
                  track, self._index, self._halfw[self._index])
        self._time_s += CONTROL_DT_S

        self._pose = pose = car.pose()
        x, y = pose[0], pose[1]
        cause: str | None = None
        if not (math.isfinite(x) and math.isfinite(y)):
            cause = "escape"
        else:
            self._index = track.nearest_index(x, y, self._index)
            _, lateral = track.frame(self._index, x, y)
            if abs(lateral) > self._escape[self._index]:
                cause = "escape"  # through a wall: never let the car leave the world
        speed = math.hypot(pose[3], pose[4])
        along = 0.0
        wrong_way = False
        if cause is None:
            self._advance_progress(x, y)
            if len(self._speeds) == self.stuck_steps:
                self._speed_sum -= self._speeds[0]
            self._speeds.append(speed)
            self._speed_sum += speed
            along = pose[3] * self._tx[self._index] + pose[4] * self._ty[self._index]
            wrong_way = along < -WRONG_WAY_SPEED_MPS
            self._wrong_way_steps = self._wrong_way_steps + 1 if wrong_way else 0
            if (len(self._speeds) == self.stuck_steps
                    and self._speed_sum < self._stuck_speed * self.stuck_steps):
                cause = "stuck"
            elif self._wrong_way_len is not None and self._wrong_way_steps >= self._wrong_way_len:
                cause = "wrong_way"
        recovered = cause is not None
        if recovered:
            self._recover()
            speed = along = 0.0
            wrong_way = False
        if self.reward_mode == "speed":
            reward = 0.0 if wrong_way and not self.wrong_way_pays else float(speed)
        else:
            reward = max(along, 0.0)
        self._update_reference()
        return reward, self._info(speed, reward, wrong_way, recovered, cause)

    def render(self) -> NDArray[np.uint8] | None:
        """A 480x480 RGB view (120 m wide, heading-up) with speed, lap and steering overlays."""
        if self.render_mode != "rgb_array":
            return None
        import cv2

        if self._human_view is None:
            self._human_view = ViewRenderer(TrackImage(self.track, 4.0), (480, 480), 120.0,
                                            0.62, self.car_spec)
        x, y = self.car.body.position
        frame = self._human_view.render(x, y, self.car.body.angle).copy()
        lap_time = "-" if self._last_lap_time is None else f"{self._last_lap_time:6.1f} s"
        lines = [f"{self.car.speed_mps * 3.6:5.0f} km/h", f"lap {self._lap}  last {lap_time}",
                 f"t {self._time_s:6.1f} s  recoveries {self._recoveries}"]
        for k, text in enumerate(lines):
            cv2.putText(frame, text, (10, 24 + 22 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                        (255, 255, 255), 2, cv2.LINE_AA)
        # bot's steering (yellow) on a bar at the bottom
        u = int(240 + 200 * float(self._reference[0]))
        cv2.line(frame, (40, 460), (440, 460), (255, 255, 255), 1)
        cv2.circle(frame, (u, 460), 6, (250, 210, 40), -1)
        return frame

    # -- internals ---------------------------------------------------------------------------
    def _check_action(self, action: Any) -> list[float]:
        try:
            arr = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"action must be numeric with shape {self.action_space.shape}, "
                             f"got {action!r}") from exc
        if arr.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape} for "
                             f"control={self.control!r}, got shape {arr.shape}")
        values = arr.tolist()
        if not all(map(math.isfinite, values)):
            raise ValueError(f"action must be finite, got {values}")
        return [min(1.0, max(-1.0, v)) for v in values]

    def _s_of(self, i: int, x: float, y: float) -> float:
        along, _ = self.track.frame(i, x, y)
        return float(self.track.s[i]) + along

    def _advance_progress(self, x: float, y: float) -> None:
        length = self.track.length_m
        s = self._s_of(self._index, x, y)
        delta = (s - self._last_s + length / 2) % length - length / 2
        self._last_s = s
        self._dist_m += delta
        if self._dist_m >= (self._lap + 1) * length:
            self._lap += 1
            self._last_lap_time = self._time_s - self._lap_start_s
            self._lap_start_s = self._time_s

    def _recover(self) -> None:
        body = self.car.body
        x, y = body.position
        i = self.track.nearest_index(x, y) if math.isfinite(x) and math.isfinite(y) else self._index
        cx, cy = self.track.xy[i]
        self.car.place(float(cx), float(cy), self.track.heading_rad(i))
        self._pose = self.car.pose()
        self._index = i
        s = self._s_of(i, float(cx), float(cy))
        length = self.track.length_m
        self._dist_m += (s - self._last_s + length / 2) % length - length / 2
        self._last_s = s
        self._recoveries += 1
        self._speeds.clear()
        self._speed_sum = 0.0
        self._wrong_way_steps = 0

    def car_state(self) -> CarState:
        """The car's pose, velocity and nearest centre-line index (what the bot reads)."""
        body = self.car.body
        x, y = body.position
        vx, vy = body.velocity
        return CarState(x, y, body.angle, vx, vy, self._index)

    def _update_reference(self) -> None:
        x, y, h, vx, vy = self._pose
        steer, pedal = self.reference.commands_at(x, y, h, vx, vy, self._index)
        if self.control == "steer" and self.reference is not self.bot:
            # the task's pedals are the default bot's, whatever labels the steps
            self._bot_pedal = self.bot.commands_at(x, y, h, vx, vy, self._index)[1]
        else:
            self._bot_pedal = pedal
        if self.control == "steer":
            self._reference = np.array([steer], dtype=np.float32)
        else:
            self._reference = np.array([steer, pedal], dtype=np.float32)

    def _observation(self) -> NDArray[Any]:
        if self._view is not None:
            return self._frame().copy()
        return self._state_vector()

    def _observe_into(self, out: NDArray[Any]) -> None:
        """Write the observation into ``out`` (an array of the observation's shape)."""
        if self._view is None:
            out[...] = self._state_vector()
        elif out.flags.c_contiguous and out.dtype == np.uint8:
            self._frame(out)
        else:
            out[...] = self._frame()

    def _frame(self, out: NDArray[np.uint8] | None = None) -> NDArray[np.uint8]:
        """The pixel view with the speed bar, written into ``out`` (C-contiguous, the
        observation's shape) or else into the renderer's reused buffer; returns it."""
        x, y, h, vx, vy = self._pose
        assert self._view is not None
        obs = self._view.render(x, y, h, out)
        speed_px = min(obs.shape[0], int(math.hypot(vx, vy) / 80.0 * obs.shape[0]))
        obs[:, :2] = 0
        if speed_px:
            obs[obs.shape[0] - speed_px:, :2] = 255
        return obs

    def _state_vector(self) -> NDArray[np.float32]:
        return state_vector(self.track, self._index, self._pose, self.car.body.angular_velocity,
                            self._curv, self._halfw, self._state_lookahead)

    def _info(self, speed: float, reward: float, wrong_way: bool, recovered: bool,
              cause: str | None) -> dict[str, Any]:
        x, y = self._pose[0], self._pose[1]
        _, lateral = self.track.frame(self._index, x, y)
        length = self.track.length_m
        progress = min(max(self._dist_m / length - self._lap, 0.0), 1.0)
        return {
            "reference_action": self._reference.copy(),
            "speed_mps": float(speed),
            "lap": self._lap,
            "lap_time_s": self._last_lap_time,
            "progress": progress,
            "off_track": abs(lateral) > self._halfw[self._index],
            "wrong_way": wrong_way,
            "recovered": recovered,
            "recovery_cause": cause,
            "recoveries": self._recoveries,
            "distance_to_centre_m": float(lateral),
            self._reward_key: reward,
            "time_s": self._time_s,
        }
