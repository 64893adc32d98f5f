"""The fixed evaluation set: reset options that start an episode along the lap."""

import gymnasium as gym
import numpy as np
import pytest

import regq_envs  # noqa: F401
from regq_envs.racing.evaluation import evaluation_set
from regq_envs.rollout import reference_policy, run_episode


def test_default_start_is_unchanged_by_an_empty_options_dict():
    env = gym.make("RegQRacing-v1")
    a, info_a = env.reset(seed=3)
    b, info_b = env.reset(seed=3, options={})
    c, _ = env.reset(seed=3, options={"start_progress": 0.0})
    assert np.array_equal(a, b) and np.array_equal(a, c)
    assert np.array_equal(info_a["reference_action"], info_b["reference_action"])


def test_start_progress_places_the_car_at_that_fraction_of_the_lap():
    env = gym.make("RegQRacing-v1")
    env.reset(seed=0, options={"start_progress": 0.5})
    track = env.unwrapped.track
    x, y = env.unwrapped.car.body.position
    i = track.nearest_index(x, y)
    assert abs(track.s[i] / track.length_m - 0.5) < 0.01
    _, info = env.reset(seed=0, options={"start_progress": 0.5})
    assert info["progress"] == 0.0 and info["lap"] == 0


def test_episodes_from_a_start_along_the_lap_are_seeded_and_drive():
    env = gym.make("RegQRacing-v1", max_episode_steps=200)
    opts = {"start_progress": 0.3}
    a = run_episode(env, reference_policy, 5, options=opts)
    b = run_episode(env, reference_policy, 5, options=opts)
    assert a.total_reward == b.total_reward and a.recoveries == 0
    assert a.total_reward > 200 * 5.0  # it drives off from rest


@pytest.mark.parametrize("number", [np.float32, np.float64, np.int64])
def test_numpy_numbers_start_where_python_numbers_do(number):
    env = gym.make("RegQRacing-v1")
    for frac in (0.5, 0.0) if number is not np.int64 else (0,):
        want, want_info = env.reset(seed=2, options={"start_progress": frac})
        got, got_info = env.reset(seed=np.int64(2), options={"start_progress": number(frac)})
        np.testing.assert_array_equal(got, want)
        assert got_info["distance_to_centre_m"] == want_info["distance_to_centre_m"]
    [first, second] = evaluation_set(np.int64(2), seed=np.int64(100))
    assert (first.seed, second.seed, second.options["start_progress"]) == (100, 101, 0.5)
    assert type(first.seed) is int


@pytest.mark.parametrize("bad", [1.0, -0.1, float("nan"), float("inf"), np.float32("nan"),
                                 np.float64(1.0), "half", True, np.bool_(False), None])
def test_a_bad_start_progress_is_refused_by_name(bad):
    env = gym.make("RegQRacing-v1")
    with pytest.raises(ValueError, match="start_progress"):
        env.reset(seed=0, options={"start_progress": bad})


def test_an_unknown_reset_option_is_refused_by_name():
    env = gym.make("RegQRacing-v1")
    with pytest.raises(ValueError, match="start_lap"):
        env.reset(seed=0, options={"start_lap": 2})


def test_the_evaluation_set_spreads_starts_evenly_and_refuses_bad_sizes():
    eps = evaluation_set(10, seed=7)
    assert [e.seed for e in eps] == list(range(7, 17))
    assert [e.options["start_progress"] for e in eps] == [k / 10 for k in range(10)]
    with pytest.raises(ValueError, match="episodes"):
        evaluation_set(0)


def test_records_count_recoveries_by_cause_alike_in_both_loops():
    """A car held at rest is recovered as stuck every 3 s; both rollout loops say so."""
    from regq_envs.rollout import run_lockstep

    steps = 130  # two 60-step stuck windows, then 10 more steps

    def make():
        return gym.make("RegQRacing-v1", control="steer_pedals", max_episode_steps=steps)

    def still(obs, info):
        return np.zeros(2, dtype=np.float32)

    one = run_episode(make(), still, 0)
    [two] = run_lockstep([make()], lambda obs, infos: np.zeros((1, 2), np.float32), [0], steps)
    assert one.recoveries == two.recoveries == 2
    assert one.recovery_causes == two.recovery_causes == {"stuck": 2}
    moving = run_episode(make(), reference_policy, 0)
    assert moving.recovery_causes == {} and moving.recoveries == 0
