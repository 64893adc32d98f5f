"""The native racing vector env: exactly N single envs, Gymnasium's autoreset, workers, SB3."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import regq_envs  # noqa: F401
from regq_envs.racing.vector import RegQRacingVectorEnv

KW = {"obs_size": 48}


def _assert_same_step(a, b):
    for x, y in zip(a[:4], b[:4], strict=True):
        np.testing.assert_array_equal(x, y)
    assert a[4].keys() == b[4].keys()
    for k in a[4]:
        if k == "final_obs":  # an object array: the last frame of each car that ended
            for u, v in zip(a[4][k], b[4][k], strict=True):
                assert (u is None) == (v is None)
                if u is not None:
                    np.testing.assert_array_equal(u, v)
            continue
        if k == "final_info":  # batched like the infos themselves
            assert a[4][k].keys() == b[4][k].keys()
            for kk in ("reference_action", "_reference_action", "speed_mps", "recoveries"):
                np.testing.assert_array_equal(a[4][k][kk], b[4][k][kk], err_msg=kk)
            continue
        np.testing.assert_array_equal(np.asarray(a[4][k]), np.asarray(b[4][k]), err_msg=k)


@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_same_trajectories_as_n_single_envs_across_autoresets(workers, mode):
    n = 3
    ours = gym.make_vec("RegQRacing-v0", num_envs=n, vectorization_mode="vector_entry_point",
                        max_episode_steps=40, num_workers=workers, autoreset_mode=mode, **KW)
    assert isinstance(ours.unwrapped, RegQRacingVectorEnv)
    ref = SyncVectorEnv([lambda: gym.make("RegQRacing-v0", max_episode_steps=40, **KW)
                         for _ in range(n)], autoreset_mode=mode)
    assert ours.observation_space == ref.observation_space
    assert ours.action_space == ref.action_space
    a_obs, a_info = ours.reset(seed=11)
    b_obs, b_info = ref.reset(seed=11)
    np.testing.assert_array_equal(a_obs, b_obs)
    assert a_info.keys() == b_info.keys()
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(130):  # three episodes of 40 steps each, with the autoreset steps
        actions = rng.uniform(-1, 1, ours.action_space.shape).astype(np.float32)
        a, b = ours.step(actions), ref.step(actions)
        _assert_same_step(a, b)
        ended += int(np.sum(a[3]))
    assert ended >= 3 * n  # truncations happened and were reset the same way
    ours.close()
    ref.close()


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="num_workers"):
        RegQRacingVectorEnv(2, num_workers=3)
    with pytest.raises(ValueError, match="num_envs"):
        RegQRacingVectorEnv(0)
    with pytest.raises(ValueError, match="does not render"):
        RegQRacingVectorEnv(2, render_mode="rgb_array")


def test_sb3_trains_on_the_vector_env_directly():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from regq_envs.sb3 import RacingVecEnv

    venv = RacingVecEnv(num_envs=2, max_episode_steps=6, obs_size=48)
    venv.seed(3)
    obs = venv.reset()
    assert obs.shape == (2, 48, 48, 3)
    for _ in range(6):
        obs, rewards, dones, infos = venv.step(np.zeros((2, 1), np.float32))
    assert dones.all() and all(i["TimeLimit.truncated"] for i in infos)
    assert all(i["terminal_observation"].shape == (48, 48, 3) for i in infos)
    assert "reference_action" in infos[0]
    model = PPO("CnnPolicy", venv, n_steps=8, batch_size=8, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=16)
    venv.close()
