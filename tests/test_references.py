"""Reference actors: shipped files, the file format, bad files, the FetchReach controller."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from regq_envs.references import (
    FetchReachReference,
    MLPReference,
    ReferenceFileError,
    load_reference,
    reference_metadata,
    references_dir,
    shipped_references,
)

SHIPPED_MLP = ["HalfCheetah-v5", "Hopper-v5", "InvertedDoublePendulum-v5", "Swimmer-v5"]


def _tiny_actor(layer_norm: bool = False) -> MLPReference:
    rng = np.random.default_rng(0)
    sizes = [(3, 4), (4, 4), (4, 2)]
    return MLPReference(
        weights=[rng.normal(size=s) for s in sizes],
        biases=[rng.normal(size=s[1]) for s in sizes],
        ln_scales=[np.ones(4), np.ones(4)] if layer_norm else [],
        ln_offsets=[np.zeros(4), np.zeros(4)] if layer_norm else [],
        obs_mean=np.zeros(3), obs_std=np.ones(3),
        action_low=np.array([-1.0, 0.0]), action_high=np.array([1.0, 4.0]),
        metadata={"env_id": "Tiny-v0"},
    )


def test_shipped_names_listed() -> None:
    names = shipped_references()
    for name in [*SHIPPED_MLP, "FetchReach-v4"]:
        assert name in names


@pytest.mark.parametrize("name", SHIPPED_MLP)
def test_shipped_reference_loads_acts_within_bounds_and_has_metadata(name: str) -> None:
    actor = load_reference(name)
    assert isinstance(actor, MLPReference)
    env = gym.make(name)
    box = env.action_space
    assert actor.obs_dim == env.observation_space.shape[0]
    assert actor.action_dim == box.shape[0]
    np.testing.assert_array_equal(actor.action_low, box.low)
    np.testing.assert_array_equal(actor.action_high, box.high)
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        action = actor(obs)
        assert action.shape == box.shape and action.dtype == np.float32
        assert np.all(action >= box.low) and np.all(action <= box.high)
        obs, *_ = env.step(action)
    batch = actor(np.random.default_rng(0).normal(scale=10.0, size=(7, actor.obs_dim)))
    assert batch.shape == (7, box.shape[0])
    assert np.all(batch >= box.low) and np.all(batch <= box.high)

    meta = actor.metadata
    assert meta == reference_metadata(name)
    assert meta["env_id"] == name
    trained = meta["trained_by"]
    assert "regq_agent.mujoco" in trained["command"] and "--alpha 0" in trained["command"]
    assert trained["steps"] > 0 and isinstance(trained["seed"], int)
    ev = meta["evaluation"]
    assert ev["episodes"] == 10 and len(ev["returns"]) == 10
    assert np.isclose(ev["mean_return"], np.mean(ev["returns"]), atol=0.01)
    assert np.isclose(ev["std_return"], np.std(ev["returns"]), atol=0.01)


def test_save_load_roundtrip(tmp_path: Path) -> None:
    for layer_norm in (False, True):
        actor = _tiny_actor(layer_norm)
        path = actor.save(tmp_path / f"tiny_{layer_norm}")
        assert path.suffix == ".npz" and path.with_suffix(".json").is_file()
        loaded = load_reference(path)
        assert isinstance(loaded, MLPReference)
        obs = np.random.default_rng(1).normal(size=(5, 3))
        np.testing.assert_array_equal(loaded(obs), actor(obs))
        assert loaded.metadata["env_id"] == "Tiny-v0"
        # the suffix may be left out
        np.testing.assert_array_equal(load_reference(tmp_path / f"tiny_{layer_norm}")(obs),
                                      actor(obs))


def test_forward_pass_by_hand() -> None:
    actor = MLPReference(weights=[np.array([[2.0]])], biases=[np.array([0.5])],
                         obs_mean=np.array([1.0]), obs_std=np.array([2.0]),
                         action_low=np.array([0.0]), action_high=np.array([10.0]))
    # z = (3 - 1) / 2 = 1; u = tanh(2 * 1 + 0.5); action = 5 + 5 u
    assert actor(np.array([3.0]))[0] == pytest.approx(5 + 5 * np.tanh(2.5), rel=1e-6)


def test_missing_file_error_names_the_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.npz"
    with pytest.raises(FileNotFoundError, match=re.escape(str(missing))):
        load_reference(missing)
    with pytest.raises(FileNotFoundError, match="HalfCheetah-v5"):  # lists the shipped names
        load_reference("NoSuchTask-v0")


def test_corrupt_file_error_names_the_file(tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"this is not a zip file")
    with pytest.raises(ReferenceFileError, match=r"garbage\.npz"):
        load_reference(garbage)
    truncated = tmp_path / "truncated.npz"
    good = _tiny_actor().save(tmp_path / "good")
    truncated.write_bytes(good.read_bytes()[:200])
    with pytest.raises(ReferenceFileError, match=r"truncated\.npz"):
        load_reference(truncated)


def test_wrong_format_and_missing_entries(tmp_path: Path) -> None:
    other = tmp_path / "other.npz"
    np.savez(other, format=np.array("something-else"), format_version=np.array(1))
    with pytest.raises(ReferenceFileError, match="not a regq-mlp-actor file"):
        load_reference(other)
    good = _tiny_actor().save(tmp_path / "good")
    with np.load(good) as data:
        arrays = {k: data[k] for k in data.files if k != "bias_1"}
    np.savez(tmp_path / "lacking.npz", **arrays)
    with pytest.raises(ReferenceFileError, match="bias_1"):
        load_reference(tmp_path / "lacking.npz")
    arrays["bias_1"] = np.zeros(9, dtype=np.float32)  # wrong width
    np.savez(tmp_path / "badshape.npz", **arrays)
    with pytest.raises(ReferenceFileError, match="layer 1"):
        load_reference(tmp_path / "badshape.npz")
    arrays["bias_1"] = np.full(4, np.nan, dtype=np.float32)
    np.savez(tmp_path / "nan.npz", **arrays)
    with pytest.raises(ReferenceFileError, match="NaN"):
        load_reference(tmp_path / "nan.npz")


def test_corrupt_metadata_error_names_the_json(tmp_path: Path) -> None:
    path = _tiny_actor().save(tmp_path / "meta")
    path.with_suffix(".json").write_text("{not json")
    with pytest.raises(ReferenceFileError, match=r"meta\.json"):
        load_reference(path)
    with pytest.raises(ReferenceFileError, match=r"meta\.json"):
        reference_metadata(path)


def test_file_without_sidecar_loads_with_empty_metadata(tmp_path: Path) -> None:
    path = _tiny_actor().save(tmp_path / "bare")
    path.with_suffix(".json").unlink()
    assert load_reference(path).metadata == {}


def test_shipped_copy_under_another_name_is_a_user_file(tmp_path: Path) -> None:
    src = references_dir() / "Swimmer-v5.npz"
    shutil.copy(src, tmp_path / "mine.npz")
    shutil.copy(src.with_suffix(".json"), tmp_path / "mine.json")
    assert json.loads((tmp_path / "mine.json").read_text())["env_id"] == "Swimmer-v5"
    assert load_reference(tmp_path / "mine.npz").obs_dim == 8


def test_invalid_observation_shape_raises() -> None:
    with pytest.raises(ValueError, match="observation must have shape"):
        _tiny_actor()(np.zeros(5))


def test_fetch_reach_reference_reaches_the_goal() -> None:
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    env = gym.make("FetchReach-v4")
    ref = load_reference("FetchReach-v4")
    assert isinstance(ref, FetchReachReference)
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        for _ in range(50):
            action = ref(obs)
            assert action.shape == (4,) and action.dtype == np.float32
            assert np.all(np.abs(action) <= 1.0) and action[3] == -1.0
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        assert info["is_success"] == 1.0


def test_fetch_reach_reference_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="Dict observation"):
        FetchReachReference()(np.zeros(10))
    with pytest.raises(ValueError, match="gain"):
        FetchReachReference(gain=float("nan"))
