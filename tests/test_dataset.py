"""Minari datasets of the reference actors (regq_envs.dataset) and the trainer reading one."""

import json

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("minari")
pytest.importorskip("jax")

from regq_envs.dataset import DatasetError, load, main, record

TRAINER_ENV = {"steer_range": 1.0, "bot_steer_limit": 0.25}


@pytest.fixture(autouse=True)
def _datasets_in_tmp(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))


def test_racing_dataset_reads_back_with_the_env_s_own_labels():
    ds = record("RegQRacing-v1", 2, "regq/racing-tiny-v0", steer_noise=0.04, seed=3,
                max_steps=25, env_kwargs=TRAINER_ENV)
    back = load("regq/racing-tiny-v0")
    assert back.total_episodes == 2 and back.total_steps == 50 == ds.total_steps
    env = gym.make("RegQRacing-v1", max_episode_steps=25, **TRAINER_ENV)
    assert back.observation_space == env.observation_space
    assert back.action_space == env.action_space
    for k, ep in enumerate(back.iterate_episodes()):
        # replay the stored actions: the env's observations and labels are what was stored
        obs, info = env.reset(seed=3 + k)
        refs, frames = [info["reference_action"]], [obs]
        for a in ep.actions:
            obs, _, _, _, info = env.step(a)
            refs.append(info["reference_action"])
            frames.append(obs)
        np.testing.assert_array_equal(ep.infos["reference_action"], np.stack(refs))
        np.testing.assert_array_equal(ep.observations, np.stack(frames))  # lossless
        assert set(ep.infos) >= {"speed_mps", "recoveries", "lap", "lap_time_s", "progress"}
        assert np.any(ep.actions != ep.infos["reference_action"][:-1])  # the noise was applied
    recovered = back.recover_environment()
    obs, _ = recovered.reset(seed=0)
    recovered.step(recovered.action_space.sample())
    assert obs.shape == env.observation_space.shape


def test_mujoco_dataset_with_the_shipped_reference():
    pytest.importorskip("mujoco")
    record("RegQHalfCheetah-v5", 1, "regq/halfcheetah-tiny-v0", action_noise=0.1, max_steps=10)
    ep = next(load("regq/halfcheetah-tiny-v0").iterate_episodes())
    assert ep.actions.shape == (10, 6) and ep.infos["reference_action"].shape == (11, 6)


def test_bad_ids_and_missing_datasets_are_named(capsys):
    with pytest.raises(DatasetError, match="malformed dataset id"):
        record("RegQRacing-v1", 1, "no slash or version!", max_steps=5)
    with pytest.raises(DatasetError, match="no local Minari dataset 'regq/absent-v0'"):
        load("regq/absent-v0")
    with pytest.raises(DatasetError, match="info\\['reference_action'\\]"):
        record("Pendulum-v1", 1, "regq/pendulum-v0", max_steps=5)
    assert main(["--env", "NoSuchEnv-v0", "--episodes", "1", "--dataset-id", "regq/x-v0"]) == 2
    assert "regq: error: env 'NoSuchEnv-v0'" in capsys.readouterr().err


def test_an_existing_dataset_is_not_overwritten_silently():
    record("RegQRacing-v1", 1, "regq/racing-once-v0", max_steps=5)
    with pytest.raises(DatasetError, match="exists; pass --overwrite"):
        record("RegQRacing-v1", 1, "regq/racing-once-v0", max_steps=5)
    assert record("RegQRacing-v1", 1, "regq/racing-once-v0", max_steps=6,
                  overwrite=True).total_steps == 6


@pytest.mark.slow
def test_the_racing_trainer_reads_its_supervised_dataset_from_minari(tmp_path):
    from regq_agent.racing.data import collect_dataset
    from regq_agent.racing.greedy import train
    from tests.conftest import TINY

    cfg = TINY.replace(dataset_id="regq/racing-train-v0")
    kwargs = {"steer_range": cfg.steer_range, "bot_steer_limit": cfg.bot_steer_limit,
              "obs_size": cfg.image_size}
    record("RegQRacing-v1", 2, cfg.dataset_id, steer_noise=0.04, max_steps=20,
           env_kwargs=kwargs)
    data = collect_dataset(cfg)
    assert data["frames"].shape == (40, cfg.image_size, cfg.image_size, 3)
    assert data["is_first"].nonzero()[0].tolist() == [0, 20]
    ep = next(load(cfg.dataset_id).iterate_episodes())
    np.testing.assert_array_equal(data["labels"][:20], ep.infos["reference_action"][:20])
    summary = train(cfg, tmp_path / "run")
    assert summary["epochs_tested"] == cfg.epochs + 1
    with np.load(tmp_path / "run" / "dataset.npz") as z:
        np.testing.assert_array_equal(z["frames"], data["frames"])
    record("RegQRacing-v1", 1, "regq/racing-other-env-v0", max_steps=5)  # env defaults
    with pytest.raises(DatasetError, match=r"recorded on another env .*steer_range"):
        collect_dataset(cfg.replace(dataset_id="regq/racing-other-env-v0"))


def test_a_dataset_is_recorded_from_a_named_racing_reference(capsys):
    kwargs = {"control": "steer_pedals", "obs_size": 16}
    assert main(["--env", "RegQRacing-v1", "--episodes", "1", "--max-steps", "20",
                 "--dataset-id", "regq/racing-novice-tiny-v0", "--racing-reference", "novice",
                 "--env-kwargs", json.dumps(kwargs), "--seed", "4"]) == 0
    ep = next(load("regq/racing-novice-tiny-v0").iterate_episodes())
    # no noise asked for: the novice drove, and its labels replay from the env's seed
    np.testing.assert_array_equal(ep.actions, ep.infos["reference_action"][:-1])
    env = gym.make("RegQRacing-v1", reference="novice", max_episode_steps=20, **kwargs)
    _, info = env.reset(seed=4)
    refs = [info["reference_action"]]
    for a in ep.actions:
        _, _, _, _, info = env.step(a)
        refs.append(info["reference_action"])
    np.testing.assert_array_equal(ep.infos["reference_action"], np.stack(refs))
    bot = gym.make("RegQRacing-v1", max_episode_steps=20, **kwargs)
    _, info = bot.reset(seed=4)
    assert not np.array_equal(ep.infos["reference_action"][0], info["reference_action"])
    assert "wrong_way" in ep.infos
    capsys.readouterr()
    assert main(["--env", "Pendulum-v1", "--episodes", "1", "--dataset-id", "regq/p-v0",
                 "--racing-reference", "cautious"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["regq: error: --racing-reference needs a RegQRacing id, got 'Pendulum-v1'"]
    assert main(["--env", "RegQRacing-v1", "--episodes", "1", "--dataset-id", "regq/p-v0",
                 "--racing-reference", "expert"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["regq: error: --racing-reference must be one of ('bot', 'cautious', "
                   "'novice'), got 'expert'"]
