"""Contract tests of RegQRacing-v1 (the benchmark's id; the class itself has v0's defaults):
Gymnasium API, determinism, info, recovery, laps, reuse."""

from __future__ import annotations

import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import regq_envs
from regq_envs.racing.env import RegQRacing

gym.register_envs(regq_envs)

INFO_KEYS = {"reference_action", "speed_mps", "lap", "lap_time_s", "progress", "off_track",
             "recovered", "recoveries"}
CONFIGS = [
    {"control": "steer"},
    {"control": "steer_pedals"},
    {"control": "steer", "obs_type": "state"},
    {"control": "steer_pedals", "obs_size": (64, 80)},
    {"control": "steer", "steer_range": 1.0, "bot_steer_limit": 0.25},  # the agent's setting
]


@pytest.mark.parametrize("kwargs", CONFIGS, ids=lambda k: "-".join(map(str, k.values())))
def test_check_env_without_warnings(kwargs):
    env = gym.make("RegQRacing-v1", **kwargs).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=False)


def test_make_without_import_prefix():
    env = gym.make("regq_envs:RegQRacing-v1")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (96, 96, 3) and obs.dtype == np.uint8
    assert env.spec.max_episode_steps == 3000


def rollout(env, seed, steps):
    obs, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    history = [(obs.copy(), None, info)]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        history.append((obs.copy(), reward, info))
    return history


def assert_same(h1, h2):
    assert len(h1) == len(h2)
    for (o1, r1, i1), (o2, r2, i2) in zip(h1, h2, strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2
        assert i1.keys() == i2.keys()
        for key in i1:
            np.testing.assert_array_equal(i1[key], i2[key])


@pytest.mark.parametrize("control", ["steer", "steer_pedals"])
def test_same_seed_same_episode_and_different_seed_differs(control):
    h1 = rollout(gym.make("RegQRacing-v1", control=control), 3, 300)
    h2 = rollout(gym.make("RegQRacing-v1", control=control), 3, 300)
    assert_same(h1, h2)
    h3 = rollout(gym.make("RegQRacing-v1", control=control), 4, 300)
    assert any(not np.array_equal(a[0], b[0]) for a, b in zip(h1, h3, strict=True))


def test_reset_with_seed_repeats_after_other_episodes():
    env = gym.make("RegQRacing-v1")
    first = rollout(env, 11, 100)
    rollout(env, 12, 250)
    assert_same(first, rollout(env, 11, 100))


def _touching_a_wall(env: RegQRacing) -> bool:
    arbiters: list[object] = []
    env.car.body.each_arbiter(arbiters.append)
    return bool(arbiters)


def test_reset_after_an_episode_ending_in_a_wall_hit_drives_as_a_new_env():
    # the contact solver leaves a bias velocity on a body that hits a wall at speed; an
    # episode that ends on that step must not hand it to the next one
    env = RegQRacing(control="steer_pedals")
    _, info = env.reset(seed=0)
    for _ in range(200):
        _, _, _, _, info = env.step(info["reference_action"])
    for _ in range(400):  # full lock at speed: the last step is the first one on the wall
        env.step(np.array([1.0, 1.0], dtype=np.float32))
        if _touching_a_wall(env):
            break
    assert _touching_a_wall(env) and env.car.speed_mps > 10.0
    new = RegQRacing(control="steer_pedals")
    infos = [env.reset(seed=3)[1], new.reset(seed=3)[1]]
    for _ in range(50):
        poses = []
        for k, e in enumerate((env, new)):
            _, _, _, _, infos[k] = e.step(infos[k]["reference_action"])
            poses.append(e.car.pose())
        assert poses[0] == poses[1]


def test_pickle_roundtrip():
    env = RegQRacing()
    obs, info = env.reset(seed=5)
    for _ in range(50):
        env.step(info["reference_action"])
    clone = pickle.loads(pickle.dumps(env))
    # mid-episode the clone carries on (pymunk does not pickle its solver's bias velocities,
    # so the two agree to rounding, not bit for bit)
    for _ in range(100):
        a = np.array([0.3], dtype=np.float32)
        o1, r1, *_, i1 = env.step(a)
        o2, r2, *_, i2 = clone.step(a)
        assert r1 == pytest.approx(r2, rel=1e-6) and i1["lap"] == i2["lap"]
    # after a seeded reset they are identical, as Gymnasium's pickle check expects
    assert_same(rollout(env, 9, 200), rollout(clone, 9, 200))


@pytest.mark.parametrize("control", ["steer", "steer_pedals"])
def test_info_contract_and_reward_parts(control):
    env = gym.make("RegQRacing-v1", control=control)
    obs, info = env.reset(seed=0)
    assert info.keys() >= INFO_KEYS
    env.action_space.seed(0)
    for _ in range(200):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert info.keys() >= INFO_KEYS
        ref = info["reference_action"]
        assert ref.shape == env.action_space.shape and ref.dtype == np.float32
        assert env.action_space.contains(ref)
        parts = sum(v for k, v in info.items() if k.startswith("reward_"))
        assert reward == pytest.approx(parts, abs=0.0)
        assert reward >= 0.0 and reward == (0.0 if info["wrong_way"] else info["speed_mps"])
        assert 0.0 <= info["progress"] <= 1.0
        assert terminated is False


@pytest.mark.parametrize("bad", [[float("nan")], [float("inf")], [0.1, 0.2], [[0.1]], "left"])
def test_bad_actions_raise_value_error(bad):
    env = RegQRacing()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)


def test_out_of_range_actions_are_clipped():
    a, b = RegQRacing(control="steer_pedals"), RegQRacing(control="steer_pedals")
    a.reset(seed=0)
    b.reset(seed=0)
    for _ in range(50):
        oa, ra, *_ = a.step(np.array([7.0, -3.0]))
        ob, rb, *_ = b.step(np.array([1.0, -1.0]))
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb


@pytest.mark.parametrize("kwargs", [
    {"control": "throttle"}, {"obs_type": "rgb"}, {"steer_range": 0.0}, {"steer_range": 1.5},
    {"obs_size": 4}, {"obs_size": (96,)}, {"view_m": -1.0}, {"render_mode": "human"},
    {"physics_substeps": 0}, {"track": "procedural:abc"}, {"bot_steer_limit": 0.0},
    {"bot_steer_limit": 1.5},
])
def test_bad_constructor_arguments(kwargs):
    with pytest.raises(ValueError):
        RegQRacing(**kwargs)


def test_car_steered_into_wall_is_recovered_onto_track():
    env = RegQRacing(control="steer_pedals")
    env.reset(seed=0)
    recovered_at = None
    for t in range(1500):
        obs, reward, _, _, info = env.step(np.array([1.0, 1.0]))
        if info["recovered"]:
            recovered_at = t
            break
    assert recovered_at is not None, "full lock into the wall never triggered a recovery"
    assert info["recoveries"] == 1 and reward == 0.0
    assert not info["off_track"] and abs(info["distance_to_centre_m"]) < 1e-6
    assert env.car.speed_mps == 0.0
    # after recovery the bot drives away cleanly
    for _ in range(200):
        _, _, _, _, info = env.step(info["reference_action"])
    assert info["recoveries"] == 1 and info["speed_mps"] > 10.0


def test_paper_steering_setting_drives_the_bot_identically():
    """steer_range=1 with the bot clipped to a quarter of the lock (the paper's setting) is the
    default env in other action units: same car motion, reference actions divided by 4."""
    quarter = gym.make("RegQRacing-v1", max_episode_steps=400)
    full = gym.make("RegQRacing-v1", steer_range=1.0, bot_steer_limit=0.25, max_episode_steps=400)
    _, info_q = quarter.reset(seed=3)
    _, info_f = full.reset(seed=3)
    saturated = 0
    for _ in range(400):
        ref_q, ref_f = info_q["reference_action"], info_f["reference_action"]
        np.testing.assert_allclose(ref_f, ref_q * 0.25, rtol=1e-5, atol=1e-7)
        assert np.all(np.abs(ref_f) <= 0.25 + 1e-7)
        saturated += int(abs(ref_q[0]) > 0.999)
        _, r_q, *_, info_q = quarter.step(ref_q)
        _, r_f, *_, info_f = full.step(ref_f)
        assert r_f == pytest.approx(r_q, rel=1e-5)
    assert saturated > 0, "the start should saturate the bot's steering at least once"


@pytest.mark.parametrize("track", ["default", "technical", "flowing"])
def test_bot_laps_every_shipped_track_without_recovery(track):
    env = gym.make("RegQRacing-v1", track=track, max_episode_steps=4000)
    obs, info = env.reset(seed=0)
    total = 0.0
    lap_step = None
    for t in range(4000):
        obs, reward, terminated, truncated, info = env.step(info["reference_action"])
        total += reward
        if info["lap"] == 1 and lap_step is None:
            lap_step = t + 1
            assert info["lap_time_s"] == pytest.approx(lap_step * 0.05)
            assert info["progress"] < 0.05
        if truncated:
            break
    assert lap_step is not None, "the bot did not complete a lap"
    assert info["recoveries"] == 0
    assert info["lap"] >= 1
    # the default track is about one 3000-step episode long for the bot
    if track == "default":
        assert 2400 <= lap_step <= 3300


def test_lap_is_not_counted_by_reversing_over_the_line():
    env = RegQRacing(control="steer_pedals")
    env.reset(seed=0)
    env.car.place(*env.track.xy[5], env.track.heading_rad(5) + math.pi)
    for _ in range(200):
        _, _, _, _, info = env.step(np.array([0.0, 1.0]))
    assert info["lap"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("control", ["steer", "steer_pedals"])
def test_random_steps_never_leave_the_world(control):
    env = RegQRacing(control=control)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    x_min, y_min, x_max, y_max = env.track.bounds()
    actions = rng.uniform(-1, 1, size=(50_000, env.action_space.shape[0])).astype(np.float32)
    for t, a in enumerate(actions):
        _, reward, _, _, info = env.step(a)
        x, y = env.car.body.position
        assert x_min <= x <= x_max and y_min <= y <= y_max, f"left the world at step {t}"
        assert math.isfinite(reward)
        if t % 3000 == 2999:
            env.reset()


def test_procedural_track_id():
    env = gym.make("RegQRacing-v1", track="procedural:5")
    obs, info = env.reset(seed=0)
    assert env.unwrapped.track.name == "procedural-5"
    assert 3000 < env.unwrapped.track.length_m < 5000


def test_render_rgb_array():
    env = gym.make("RegQRacing-v1", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    assert frame.std() > 5


def test_async_vector_env():
    envs = gym.vector.AsyncVectorEnv([lambda: gym.make("RegQRacing-v1")] * 2)
    obs, info = envs.reset(seed=[0, 1])
    assert obs.shape == (2, 96, 96, 3)
    assert info["reference_action"].shape == (2, 1)
    for _ in range(10):
        obs, reward, terminated, truncated, info = envs.step(info["reference_action"])
    assert reward.shape == (2,) and (reward > 0).all()
    envs.close()


def test_stable_baselines3_checker_and_ppo_cnn():
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make("RegQRacing-v1")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env, warn=True)
    model = sb3.PPO("CnnPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0,
                    device="cpu", verbose=0)
    model.learn(total_timesteps=128)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(action)


def test_view_equals_a_three_channel_warp_of_the_track_image():
    import cv2

    from regq_envs.racing.render import GRASS_RGB

    env = RegQRacing()
    obs, info = env.reset(seed=2)
    view = env._view
    assert view is not None
    rgb = np.ascontiguousarray(view.image.image)
    for _ in range(40):  # headings and sub-pixel offsets of a driven lap start
        obs, *_, info = env.step(info["reference_action"] + np.float32(0.3))
        body = env.car.body
        expected = cv2.warpAffine(rgb, view.matrix(*body.position, body.angle), (96, 96),
                                  flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                  borderMode=cv2.BORDER_CONSTANT, borderValue=GRASS_RGB)
        np.copyto(expected[view._box], view._box_rgb, where=view._box_mask)
        expected[:, :2] = obs[:, :2]  # the speed bar is drawn over the view
        np.testing.assert_array_equal(obs, expected)
