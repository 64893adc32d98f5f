"""The named choices of the racing config's fields (:class:`regq_agent.racing.config.RacingConfig`
validates against them; ``regq_agent.racing.config`` re-exports them)."""

from __future__ import annotations

__all__ = ["ACTION_NAMES", "BOUNDARY_MODES", "CONTROLS", "CRITIC_FORMS", "ENV_IDS", "OBS",
           "REFERENCES", "RHO_FORMS", "SCHEDULES", "STATE_DIM", "WEIGHT_FORMS"]

#: ``rho_form``: the regulariser's distance.
RHO_FORMS = ("paper", "l2", "loss7")
#: ``control``: what the agent's action drives (the env's ``control`` argument).
CONTROLS = ("steer", "steer_pedals")
#: ``reference``: the env's reference actor, whose action labels the dataset and the regulariser.
REFERENCES = ("bot", "cautious", "novice")
#: ``env_id``: the racing env versions a run can use.
ENV_IDS = ("RegQRacing-v0", "RegQRacing-v1")
#: ``boundary_mode``: where the critic's boundary samples Q(x, a) = 0 lie.
BOUNDARY_MODES = ("corners", "per_dimension", "off")
#: Names of the action dimensions under each control (column suffixes of the diagnostics).
ACTION_NAMES = {"steer": ("steer",), "steer_pedals": ("steer", "pedal")}
WEIGHT_FORMS = ("q_ref", "clamped", "constant")
#: ``obs``: the paper's pixel frames, or the env's state vector (the state track).
OBS = ("pixels", "state")
#: Width of RegQRacing's ``obs_type="state"`` vector (tests/test_state_track.py checks it).
STATE_DIM = 9
CRITIC_FORMS = ("q", "advantage")
#: ``schedule``: Algorithm 1's rounds (collect, then update), or updates between chunks of the
#: round's episodes (online, as the TD3 and SAC recipes have them).
SCHEDULES = ("rounds", "online")
