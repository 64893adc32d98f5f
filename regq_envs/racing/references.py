"""The racing task's graded reference drivers: ``bot``, ``cautious`` and ``novice``.

``RegQRacing(reference=NAME)`` labels every step with the named driver's action
(``info["reference_action"]``); the task itself (dynamics, and in ``control="steer"`` the
pedals, worked by the default bot's speed controller) is the same for every name.

* ``bot``: :class:`~regq_envs.racing.bot.SimplixBot` as tuned (the benchmark's yardstick).
* ``cautious``: the same driver, pace-limited and keeping off the edges
  (:func:`cautious_params`): it plans with less of the tyres' grip, never exceeds a speed cap,
  keeps a wider margin to the road edges (so its line is tighter) and looks further ahead
  (so it steers more gently). Its pedals and its steering both differ from the bot's, so its
  labels differ under ``control="steer"`` as well.
* ``novice``: the bot's commands as a beginner would carry them out (:class:`NoviceDriver`):
  late (a reaction delay), laggy (a first-order lag) and noisy (seeded Ornstein-Uhlenbeck
  noise on steering and pedal). It loses time, runs wide and now and then needs a recovery.

(``regq_envs.references`` holds the learned MLP references of the MuJoCo tasks; this module
holds the racing drivers.)

Every driver has the same face: ``needs_rng``; ``reset(rng)``, called by the env on every
``reset`` with a generator seeded from the env's ``np_random`` when ``needs_rng`` is true;
``commands_at(x, y, heading, vx, vy, index)``, called once per control step, returning
``(steer, pedal)`` in action units; and ``act(CarState)``, the action in the env's action
space. A stateful driver's memory follows its own commands, never the agent's actions.

Used as a policy on its own (``info["reference_action"]`` is the same thing):

>>> import gymnasium as gym
>>> import numpy as np
>>> import regq_envs
>>> env = gym.make("RegQRacing-v1", reference="novice", control="steer_pedals")
>>> obs, info = env.reset(seed=0)
>>> driver = make_reference("novice", env.unwrapped.track, env.unwrapped.car_spec,
...                         control="steer_pedals")
>>> driver.reset(np.random.default_rng(1))
>>> driver.act(env.unwrapped.car_state()).shape
(2,)
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from regq_envs.numeric import is_finite_real
from regq_envs.racing.bot import BotParams, CarState, SimplixBot
from regq_envs.racing.car import CarSpec
from regq_envs.racing.track import Track

__all__ = ["REFERENCES", "NoviceDriver", "NoviceErrors", "RacingReference", "cautious_params",
           "make_reference"]

#: The reference names ``RegQRacing(reference=...)`` takes.
REFERENCES = ("bot", "cautious", "novice")

CONTROL_DT_S = 0.05  # the env's control step (regq_envs.racing.env.CONTROL_DT_S)

#: The cautious driver's share of the tyre friction in bends (the bot plans with 0.82).
CAUTIOUS_GRIP_FRACTION = 0.58
#: The cautious driver's speed cap, m/s (the bot's profile is capped at 75 m/s).
CAUTIOUS_TOP_SPEED_MPS = 50.0
#: The cautious line's closest approach to a road edge, m (the bot's: 1.6 m).
CAUTIOUS_EDGE_MARGIN_M = 2.4
#: The cautious pursuit's extra look-ahead per m/s, s (the bot's: 0.5 s).
CAUTIOUS_LOOKAHEAD_GAIN_S = 0.7


class RacingReference(Protocol):
    """What the env asks of a reference driver (see the module docstring)."""

    needs_rng: bool

    def reset(self, rng: np.random.Generator | None = None) -> None: ...

    def commands_at(self, x_m: float, y_m: float, heading_rad: float, vx_mps: float,
                    vy_mps: float, index: int) -> tuple[float, float]: ...

    def act(self, state: CarState) -> NDArray[np.float32]: ...


def cautious_params(base: BotParams | None = None) -> BotParams:
    """``base`` (default :class:`BotParams`) made cautious: grip fraction
    :data:`CAUTIOUS_GRIP_FRACTION` and speed cap :data:`CAUTIOUS_TOP_SPEED_MPS` (or ``base``'s
    own where lower), edge margin :data:`CAUTIOUS_EDGE_MARGIN_M` and look-ahead gain
    :data:`CAUTIOUS_LOOKAHEAD_GAIN_S` (or ``base``'s own where larger)."""
    base = base or BotParams()
    return replace(base, grip_fraction=min(base.grip_fraction, CAUTIOUS_GRIP_FRACTION),
                   top_speed_mps=min(base.top_speed_mps, CAUTIOUS_TOP_SPEED_MPS),
                   edge_margin_m=max(base.edge_margin_m, CAUTIOUS_EDGE_MARGIN_M),
                   lookahead_gain_s=max(base.lookahead_gain_s, CAUTIOUS_LOOKAHEAD_GAIN_S))


@dataclass(frozen=True)
class NoviceErrors:
    """How the novice carries out the bot's commands (seconds, action units)."""

    reaction_delay_s: float = 0.1
    """The novice acts on the bot's command of this long ago (a whole number of 0.05 s steps)."""
    lag_s: float = 0.1
    """Time constant of the first-order lag between the novice's intent and its command."""
    steer_noise: float = 0.02
    """Stationary std of the steering noise, in units of full lock (the paper's bot steers
    within +-0.25 of it)."""
    pedal_noise: float = 0.15
    """Stationary std of the pedal noise (pedal units: +-1 full throttle / brake)."""
    noise_corr_s: float = 0.5
    """Correlation time of both noises (Ornstein-Uhlenbeck), seconds."""

    def __post_init__(self) -> None:
        for name in ("reaction_delay_s", "lag_s", "steer_noise", "pedal_noise"):
            value = getattr(self, name)
            if not (is_finite_real(value) and value >= 0):
                raise ValueError(f"NoviceErrors.{name} must be a finite number >= 0, "
                                 f"got {value!r}")
        if not (is_finite_real(self.noise_corr_s) and self.noise_corr_s > 0):
            raise ValueError(f"NoviceErrors.noise_corr_s must be > 0, got {self.noise_corr_s!r}")
        for name in ("reaction_delay_s", "lag_s", "steer_noise", "pedal_noise", "noise_corr_s"):
            # NumPy numbers are let in and kept as Python floats (no float32 in the driver)
            object.__setattr__(self, name, float(getattr(self, name)))


class NoviceDriver:
    """The bot's commands, late, laggy and noisy (a stateful, seeded reference driver).

    Each control step: the bot's ``(steer, pedal)`` at the current state enters a delay line;
    the one of ``reaction_delay_s`` ago, plus the noise, is the novice's intent; its command
    follows the intent through a first-order lag of time constant ``lag_s``, and is clipped to
    the bot's limits (steering within the bot's ``steer_limit``, pedal in [-1, 1]). The delay
    line starts full of ``(0, 0)`` (a driver who has not reacted yet), the lag at ``(0, 0)``,
    the noise at 0; all three follow the novice's own commands.

    Args:
        bot: the driver whose commands the novice carries out.
        errors: delay, lag and noise.
    """

    needs_rng = True

    def __init__(self, bot: SimplixBot, errors: NoviceErrors | None = None) -> None:
        self.bot = bot
        self.control = bot.control
        self.errors = errors or NoviceErrors()
        e = self.errors
        self._delay_steps = round(e.reaction_delay_s / CONTROL_DT_S)
        self._lag_keep = math.exp(-CONTROL_DT_S / e.lag_s) if e.lag_s > 0 else 0.0
        self._noise_keep = math.exp(-CONTROL_DT_S / e.noise_corr_s)
        self._noise_kick = math.sqrt(1.0 - self._noise_keep ** 2)
        full_lock = 1.0 / bot.steer_range  # full lock in action units
        self._steer_sigma = e.steer_noise * full_lock
        self._max_steer = bot.steer_limit / bot.steer_range
        self._rng: np.random.Generator | None = None
        self.reset(None)

    def reset(self, rng: np.random.Generator | None = None) -> None:
        """Forget the delay line, lag and noise; draw the noise from ``rng`` from now on
        (``None``: a generator seeded with 0)."""
        self._rng = rng if rng is not None else np.random.default_rng(0)
        self._delay: deque[tuple[float, float]] = deque(
            [(0.0, 0.0)] * self._delay_steps, maxlen=self._delay_steps + 1)
        self._steer = 0.0
        self._pedal = 0.0
        self._noise = [0.0, 0.0]

    def commands_at(self, x_m: float, y_m: float, heading_rad: float, vx_mps: float,
                    vy_mps: float, index: int) -> tuple[float, float]:
        """The novice's ``(steer, pedal)`` for this control step (advances its memory)."""
        assert self._rng is not None
        self._delay.append(self.bot.commands_at(x_m, y_m, heading_rad, vx_mps, vy_mps, index))
        steer_in, pedal_in = self._delay.popleft()
        kick = self._rng.standard_normal(2).tolist()
        n = self._noise
        n[0] = self._noise_keep * n[0] + self._noise_kick * kick[0]
        n[1] = self._noise_keep * n[1] + self._noise_kick * kick[1]
        steer_in += self._steer_sigma * n[0]
        pedal_in += self.errors.pedal_noise * n[1]
        keep = self._lag_keep
        self._steer = keep * self._steer + (1.0 - keep) * steer_in
        self._pedal = keep * self._pedal + (1.0 - keep) * pedal_in
        self._steer = max(-self._max_steer, min(self._max_steer, self._steer))
        self._pedal = max(-1.0, min(1.0, self._pedal))
        return self._steer, self._pedal

    def act(self, state: CarState) -> NDArray[np.float32]:
        """The novice's action (shape (1,) or (2,), float32); advances its memory."""
        steer, pedal = self.commands_at(state.x_m, state.y_m, state.heading_rad, state.vx_mps,
                                        state.vy_mps, state.index)
        if self.control == "steer":
            return np.array([steer], dtype=np.float32)
        return np.array([steer, pedal], dtype=np.float32)

    def __call__(self, state: CarState) -> NDArray[np.float32]:
        return self.act(state)


def make_reference(name: str, track: Track, car: CarSpec, steer_range: float = 0.25,
                   control: str = "steer", params: BotParams | None = None,
                   steer_limit: float | None = None,
                   bot: SimplixBot | None = None) -> SimplixBot | NoviceDriver:
    """The reference driver ``name`` (one of :data:`REFERENCES`) for this track and car.

    The arguments are :class:`SimplixBot`'s; ``params`` tunes the default bot, which the
    cautious driver pace-limits and the novice carries out. ``bot``, when given, is that
    default bot already built (``"bot"`` returns it, ``"novice"`` follows it).
    """
    if name not in REFERENCES:
        raise ValueError(f"reference must be one of {REFERENCES}, got {name!r}")
    if name == "cautious":
        return SimplixBot(track, car, steer_range, control, cautious_params(params), steer_limit)
    if bot is None:
        bot = SimplixBot(track, car, steer_range, control, params, steer_limit)
    return bot if name == "bot" else NoviceDriver(bot)
