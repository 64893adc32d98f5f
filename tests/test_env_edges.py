"""The racing env's edges: NumPy numbers as arguments, what a car circling on the spot earns,
and the ids that the default paths (``regq-play``, the vector envs) drive."""

from __future__ import annotations

import json
import warnings

import gymnasium as gym
import numpy as np
import pytest

import regq_envs  # noqa: F401  (registers the ids)
from regq_envs.racing.env import RegQRacing
from regq_envs.racing.vector import RegQRacingVectorEnv

OUT_OF_DATE = "out of date"  #: what Gymnasium's warning on making RegQRacing-v0 says


def _drive(env: RegQRacing | gym.Env, actions: list[np.ndarray], seed: int = 1) -> list[tuple]:
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, info["speed_mps"])]
    for a in actions:
        obs, reward, _, _, info = env.step(a)
        out.append((obs, reward, info["speed_mps"]))
    return out


# ------------------------------------------------------------------------ NumPy numbers
@pytest.mark.parametrize("number", [np.float32, np.float64, np.int64])
def test_numpy_numbers_build_the_env_that_python_numbers_build(number):
    python = {"steer_range": 1, "view_m": 64, "stuck_window_s": 3, "stuck_speed_mps": 1,
              "wrong_way_window_s": 2, "bot_steer_limit": 1}
    integers = {"physics_substeps": 3, "obs_size": 32}
    ours = {k: number(v) for k, v in python.items()}
    ours |= {k: np.int64(v) for k, v in integers.items()}
    actions = [np.array([0.4 * np.sin(t / 5), 1.0], np.float32) for t in range(40)]
    want = _drive(RegQRacing(control="steer_pedals", wrong_way_pays=False, **python, **integers),
                  actions)
    got_env = RegQRacing(control="steer_pedals", wrong_way_pays=np.bool_(False), **ours)
    assert got_env.observation_space.shape == (32, 32, 3)
    assert type(got_env.physics_substeps) is int and got_env.wrong_way_pays is False
    got = _drive(got_env, actions)
    for (o1, r1, s1), (o2, r2, s2) in zip(want, got, strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert (r1, s1) == (r2, s2)


@pytest.mark.parametrize(("kwargs", "name"), [
    ({"view_m": float("nan")}, "view_m"), ({"view_m": np.float32("inf")}, "view_m"),
    ({"view_m": "64"}, "view_m"), ({"view_m": True}, "view_m"),
    ({"steer_range": np.float64("nan")}, "steer_range"), ({"steer_range": "1"}, "steer_range"),
    ({"stuck_window_s": "3"}, "stuck_window_s"), ({"stuck_speed_mps": np.nan}, "stuck_speed_mps"),
    ({"physics_substeps": 3.0}, "physics_substeps"),
    ({"physics_substeps": True}, "physics_substeps"),
    ({"obs_size": 96.0}, "obs_size"), ({"obs_size": np.float32(96)}, "obs_size"),
    ({"wrong_way_window_s": np.float32("nan")}, "wrong_way_window_s"),
    ({"wrong_way_pays": 0}, "wrong_way_pays"), ({"bot_steer_limit": "0.25"}, "steer_limit"),
])
def test_a_value_that_is_not_a_finite_number_of_the_right_kind_is_refused_by_name(kwargs, name):
    with pytest.raises(ValueError, match=name):
        RegQRacing(obs_type="state", **kwargs)


def test_the_novice_s_errors_take_numpy_numbers_and_refuse_what_is_not_one():
    from regq_envs.racing.references import NoviceDriver, NoviceErrors

    bot = RegQRacing(control="steer_pedals", obs_type="state").bot
    python = NoviceErrors(reaction_delay_s=0.1, lag_s=0.25, steer_noise=0.0, pedal_noise=0.0)
    ours = NoviceErrors(reaction_delay_s=np.float64(0.1), lag_s=np.float32(0.25),
                        steer_noise=np.int64(0), pedal_noise=np.float32(0), noise_corr_s=0.5)
    states = [(0.0, 0.0, 0.0, 10.0, 0.0, 0), (1.0, 0.5, 0.05, 12.0, 0.5, 2)] * 3
    commands = []
    for errors in (python, ours):
        novice = NoviceDriver(bot, errors)
        novice.reset(np.random.default_rng(0))
        commands.append([novice.commands_at(*s) for s in states])
    assert commands[0] == commands[1]
    for bad in ("0.1", np.nan, True):
        with pytest.raises(ValueError, match=r"NoviceErrors\.lag_s must be a finite number"):
            NoviceErrors(lag_s=bad)


def test_the_vector_env_takes_numpy_sizes_and_seeds():
    want = RegQRacingVectorEnv(2, obs_type="state", max_episode_steps=5)
    got = RegQRacingVectorEnv(np.int64(2), num_workers=np.int64(1), obs_type="state",
                              max_episode_steps=np.int64(5), worker_spin_s=np.float32(0.001))
    with want, got:
        np.testing.assert_array_equal(got.reset(seed=np.int64(3))[0], want.reset(seed=3)[0])
        np.testing.assert_array_equal(got.reset(seed=[np.int64(4), 5])[0],
                                      want.reset(seed=[4, 5])[0])
        with pytest.raises(ValueError, match="num_envs"):
            RegQRacingVectorEnv(np.float64(2))


# ------------------------------------------------------------------------ circling on the spot
def test_a_car_circling_on_the_spot_is_paid_as_v1s_rewards_say():
    """Full lock and full throttle: the car circles on the spot. Under v1 and reward="speed" a
    wrong-way step earns 0 and every other step its speed; reward="progress" earns the velocity
    along the track clipped at 0: nothing on a wrong-way step, something on the steps of each
    circle that move forwards, never more than the speed. v0 pays the wrong-way steps too."""
    steps, action = 400, np.array([1.0, 1.0], np.float32)
    runs = {}
    for env_id, reward in (("RegQRacing-v1", "speed"), ("RegQRacing-v1", "progress"),
                           ("RegQRacing-v0", "speed")):  # v0 on purpose: its rule differs
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            env = gym.make(env_id, control="steer_pedals", obs_type="state", steer_range=1.0,
                           reward=reward, max_episode_steps=steps)
        _, info = env.reset(seed=0)
        runs[env_id, reward] = []
        for _ in range(steps):
            _, r, _, _, info = env.step(action)
            runs[env_id, reward].append((r, info))
        assert info["lap"] == 0 and info["progress"] < 0.01  # no way round the lap
    speed, progress = runs["RegQRacing-v1", "speed"], runs["RegQRacing-v1", "progress"]
    wrong_way = np.array([i["wrong_way"] for _, i in speed])
    assert 0.2 < wrong_way.mean() < 0.8  # it circles: both halves of each circle
    assert sum(i["recovery_cause"] == "wrong_way" for _, i in speed) >= 2  # v1 recovers 2 s
    for (r, info), (p, p_info) in zip(speed, progress, strict=True):
        assert info["wrong_way"] == p_info["wrong_way"]  # the reward does not steer the car
        assert r == (0.0 if info["wrong_way"] else info["speed_mps"])
        assert 0.0 <= p <= info["speed_mps"] + 1e-9
        assert not (info["wrong_way"] and p > 0.0)
    assert sum(r for r, _ in speed) > 0 and sum(p for p, _ in progress) > 0
    assert sum(p for p, _ in progress) < sum(r for r, _ in speed)
    v0 = runs["RegQRacing-v0", "speed"]
    assert any(i["wrong_way"] and r > 0 for r, i in v0)
    assert all(r == i["speed_mps"] for r, i in v0)


# ------------------------------------------------------------------------ default ids
def test_regq_play_drives_v1_by_default_without_gymnasiums_warning(tmp_path, capsys):
    from regq_envs.play import main

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main(["--no-video", "--steps", "3", "--json", str(tmp_path / "r.json")]) == 0
    assert not [w for w in caught if OUT_OF_DATE in str(w.message)]
    assert json.loads((tmp_path / "r.json").read_text())["env"] == "RegQRacing-v1"
    with pytest.raises(SystemExit) as err:
        main(["--env", "RegQRacing-v7"])
    assert err.value.code == 2
    assert "invalid choice: 'RegQRacing-v7'" in capsys.readouterr().err


def test_the_vector_envs_follow_the_id_they_are_made_for():
    kw = {"num_envs": 1, "obs_type": "state", "max_episode_steps": 5}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with gym.make_vec("RegQRacing-v1", vectorization_mode="vector_entry_point", **kw) as v1:
            car = v1.unwrapped._cars.envs[0]
            assert (car.wrong_way_pays, car._wrong_way_len) == (False, 40)
    assert not [w for w in caught if OUT_OF_DATE in str(w.message)]
    assert v1.closed
    # made directly it has RegQRacing's own defaults, v0's rules, as its docstring says
    with RegQRacingVectorEnv(**kw) as direct:
        car = direct._cars.envs[0]
        assert (car.wrong_way_pays, car._wrong_way_len) == (True, None)


def test_the_sb3_view_drives_v1_unless_told_another_id():
    pytest.importorskip("stable_baselines3")
    from regq_envs.sb3 import RacingVecEnv

    with RacingVecEnv(num_envs=1, obs_type="state") as venv:
        car = venv.venv._cars.envs[0]
        assert venv.env_id == "RegQRacing-v1"
        assert (car.wrong_way_pays, car._wrong_way_len) == (False, 40)
    assert venv.venv._closed
    with RacingVecEnv(num_envs=1, obs_type="state", env_id="RegQRacing-v0") as venv:
        car = venv.venv._cars.envs[0]
        assert (car.wrong_way_pays, car._wrong_way_len) == (True, None)
    with RacingVecEnv(num_envs=1, obs_type="state", wrong_way_window_s=1.0) as venv:
        assert venv.venv._cars.envs[0]._wrong_way_len == 20  # a kwarg over the id's
    with pytest.raises(ValueError, match="env_id must be one of RegQRacing-v1, RegQRacing-v0"):
        RacingVecEnv(num_envs=1, env_id="CarRacing-v3")
