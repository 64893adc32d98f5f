"""The racing task's graded references: the default stays byte for byte, only the labels change
with the reference, the novice is seeded and stateful, and every consumer takes the name."""

from __future__ import annotations

import math
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import SyncVectorEnv

import regq_envs
from regq_envs.racing.bot import BotParams, SimplixBot
from regq_envs.racing.env import RegQRacing
from regq_envs.racing.references import (
    REFERENCES,
    NoviceDriver,
    NoviceErrors,
    cautious_params,
    make_reference,
)
from tests.test_racing_fingerprint import RECORDED, fingerprint

gym.register_envs(regq_envs)


def _drive(env: gym.Env, seed: int, steps: int, action_seed: int = 0) -> list[tuple]:
    """A seeded episode under fixed random actions (not the labels): obs, reward, label."""
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    out = [(obs, 0.0, info["reference_action"])]
    for _ in range(steps):
        a = rng.uniform(-0.3, 1.0, env.action_space.shape).astype(np.float32)
        obs, reward, _, _, info = env.step(a)
        out.append((obs, reward, info["reference_action"]))
    return out


@pytest.mark.parametrize(("kwargs", "digest", "ret"), RECORDED[:2], ids=["steer", "steer_pedals"])
def test_reference_bot_named_explicitly_is_v0_s_recorded_default(kwargs, digest, ret):
    # v0 on purpose: the fingerprints were recorded on it (tests/test_racing_fingerprint.py)
    got_digest, got_ret, _ = fingerprint(gym.make("RegQRacing-v0", reference="bot", **kwargs))
    assert (got_digest, got_ret) == (digest, ret)


def test_a_bad_reference_name_is_refused_naming_the_choices():
    with pytest.raises(ValueError, match=r"reference must be one of \('bot', 'cautious', "
                                         r"'novice'\), got 'expert'"):
        RegQRacing(reference="expert")
    env = RegQRacing(obs_type="state")
    with pytest.raises(ValueError, match="reference must be one of"):
        make_reference("Bot", env.track, env.car_spec)


@pytest.mark.parametrize("control", ["steer", "steer_pedals"])
def test_only_the_labels_change_with_the_reference(control):
    runs = {name: _drive(gym.make("RegQRacing-v1", control=control, obs_type="state",
                                  reference=name), 4, 200) for name in REFERENCES}
    bot = runs["bot"]
    for name in ("cautious", "novice"):
        other = runs[name]
        for (o1, r1, _), (o2, r2, _) in zip(bot, other, strict=True):
            np.testing.assert_array_equal(o1, o2)  # same task: same dynamics, same pedals
            assert r1 == r2
        labels = np.array([x[2] for x in other])
        assert not np.array_equal(labels, np.array([x[2] for x in bot])), name


def test_the_cautious_driver_keeps_off_the_edges_below_a_speed_cap():
    env = RegQRacing(obs_type="state")
    cautious = make_reference("cautious", env.track, env.car_spec)
    assert isinstance(cautious, SimplixBot)
    assert cautious.params == BotParams(grip_fraction=0.58, top_speed_mps=50.0,
                                        edge_margin_m=2.4, lookahead_gain_s=0.7)
    room = env.track.width / 2 - np.abs(cautious.offsets)
    assert room.min() >= 2.4 - 1e-6 and np.abs(env.bot.offsets).max() > np.abs(
        cautious.offsets).max()
    assert cautious.target_speed.max() <= 50.0
    assert cautious.target_speed.mean() < 0.95 * env.bot.target_speed.mean()
    # a more cautious base stays as cautious as it is
    slow = BotParams(grip_fraction=0.4, top_speed_mps=30.0, edge_margin_m=3.0,
                     lookahead_gain_s=1.0)
    assert cautious_params(slow) == slow


def test_the_novice_is_the_bot_late_and_laggy_by_hand_computed_steps():
    bot = RegQRacing(control="steer_pedals", obs_type="state").bot
    errors = NoviceErrors(reaction_delay_s=0.1, lag_s=0.1, steer_noise=0.0, pedal_noise=0.0)
    novice = NoviceDriver(bot, errors)
    novice.reset(np.random.default_rng(0))
    keep = math.exp(-0.05 / 0.1)
    states = [(0.0, 0.0, 0.0, 10.0, 0.0, 0), (1.0, 0.5, 0.05, 12.0, 0.5, 2),
              (2.0, 0.0, -0.05, 15.0, -0.5, 4), (3.0, -0.5, 0.0, 18.0, 0.0, 6)]
    bot_cmds = [bot.commands_at(*s) for s in states]
    want_steer, want_pedal = 0.0, 0.0
    delayed = [(0.0, 0.0), (0.0, 0.0), *bot_cmds]  # 0.1 s = two control steps late
    got = []
    for t, s in enumerate(states):
        steer, pedal = novice.commands_at(*s)
        got.append((steer, pedal))
        want_steer = keep * want_steer + (1 - keep) * delayed[t][0]
        want_pedal = keep * want_pedal + (1 - keep) * delayed[t][1]
        want_steer = max(-1.0, min(1.0, want_steer))
        want_pedal = max(-1.0, min(1.0, want_pedal))
        assert steer == pytest.approx(want_steer, abs=1e-15)
        assert pedal == pytest.approx(want_pedal, abs=1e-15)
    # a reset forgets the delay line and the lag: the same states give the same commands
    novice.reset(np.random.default_rng(0))
    assert [novice.commands_at(*s) for s in states] == got


def test_the_novice_is_seeded_by_reset_and_forgets_on_reset():
    env = gym.make("RegQRacing-v1", control="steer_pedals", obs_type="state",
                   reference="novice")
    first = _drive(env, 5, 150)
    _drive(env, 6, 90)
    again = _drive(env, 5, 150)
    other = _drive(env, 6, 150)
    for (o1, r1, l1), (o2, r2, l2) in zip(first, again, strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2
        np.testing.assert_array_equal(l1, l2)
    assert not np.array_equal(np.array([x[2] for x in first]), np.array([x[2] for x in other]))


def test_the_novice_labels_stay_within_the_bots_limits():
    env = gym.make("RegQRacing-v1", control="steer_pedals", obs_type="state",
                   reference="novice", steer_range=1.0, bot_steer_limit=0.25)
    labels = np.array([x[2] for x in _drive(env, 0, 300)])
    assert np.abs(labels[:, 0]).max() <= 0.25 and np.abs(labels[:, 1]).max() <= 1.0


def test_a_pickled_novice_env_replays_a_seeded_episode():
    env = gym.make("RegQRacing-v1", control="steer_pedals", obs_type="state",
                   reference="novice")
    _drive(env, 1, 30)
    clone = pickle.loads(pickle.dumps(env))
    for a, b in zip(_drive(env, 2, 100), _drive(clone, 2, 100), strict=True):
        for u, v in zip(a, b, strict=True):
            np.testing.assert_array_equal(u, v)


def test_the_vector_env_passes_the_reference_through_exactly():
    workers = 2  # one car stepped here, two in the worker
    kw = {"obs_size": 16, "control": "steer_pedals", "reference": "novice",
          "max_episode_steps": 20}
    ours = gym.make_vec("RegQRacing-v1", num_envs=3, vectorization_mode="vector_entry_point",
                        num_workers=workers, **kw)
    ref = SyncVectorEnv([lambda: gym.make("RegQRacing-v1", **kw) for _ in range(3)])
    a_obs, a_info = ours.reset(seed=3)
    b_obs, b_info = ref.reset(seed=3)
    np.testing.assert_array_equal(a_obs, b_obs)
    np.testing.assert_array_equal(a_info["reference_action"], b_info["reference_action"])
    rng = np.random.default_rng(0)
    for _ in range(45):  # two autoresets
        actions = rng.uniform(-1, 1, ours.action_space.shape).astype(np.float32)
        a, b = ours.step(actions), ref.step(actions)
        for x, y in zip(a[:4], b[:4], strict=True):
            np.testing.assert_array_equal(x, y)
        for key in ("reference_action", "wrong_way", "recoveries", "speed_mps"):
            np.testing.assert_array_equal(a[4][key], b[4][key], err_msg=key)
    ours.close()
    ref.close()


def test_the_cost_command_writes_one_row_per_episode(tmp_path, capsys):
    from regq_envs.references_cost import COLUMNS, main

    out = tmp_path / "cost.csv"
    assert main(["--episodes", "1", "--steps", "40", "--tracks", "default",
                 "--steerings", "paper", "--references", "bot", "novice", "--out", str(out)]) == 0
    lines = out.read_text().splitlines()
    assert lines[0] == ",".join(COLUMNS)
    rows = [dict(zip(COLUMNS, line.split(","), strict=True)) for line in lines[1:]]
    assert [r["reference"] for r in rows] == ["bot", "novice"]
    assert rows[0]["pct_bot"] == "100.0"
    capsys.readouterr()
    for bad in (["--tracks", "nowhere"], ["--references", "expert"]):
        assert main([*bad, "--episodes", "1", "--steps", "5"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("regq: error: ")
