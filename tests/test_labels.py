"""LabelWrapper and the labelled ids: labels added, nothing else changed."""

from __future__ import annotations

import pickle
import re
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.env_match import check_environments_match

import regq_envs  # noqa: F401  (registers the ids)
from regq_envs.labels import LABELLED_TASKS, LabelWrapper

MUJOCO_IDS = [i for i, (base, _) in LABELLED_TASKS.items() if not base.startswith("Fetch")]


def _register_robotics() -> None:
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)


def _pendulum_reference(obs: np.ndarray) -> np.ndarray:
    return -2.0 * obs[2:3]


def _rollout(env: gym.Env, seed: int, actions: list[np.ndarray]) -> list[tuple]:
    obs, info = env.reset(seed=seed)
    out = [(obs, None, None, None)]
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        out.append((obs, reward, terminated, truncated))
        if terminated or truncated:
            obs, info = env.reset()
            out.append((obs, None, None, None))
    return out


def _assert_same(a: list[tuple], b: list[tuple]) -> None:
    assert len(a) == len(b)
    for (oa, ra, ta, tra), (ob, rb, tb, trb) in zip(a, b, strict=True):
        if isinstance(oa, dict):
            for k in oa:
                np.testing.assert_array_equal(oa[k], ob[k])
        else:
            np.testing.assert_array_equal(oa, ob)
        assert ra == rb and ta == tb and tra == trb


@pytest.mark.parametrize("env_id", ["Pendulum-v1", "HalfCheetah-v5", "Hopper-v5"])
def test_wrapper_leaves_obs_reward_flags_identical(env_id: str) -> None:
    reference = _pendulum_reference if env_id == "Pendulum-v1" else env_id
    bare = gym.make(env_id)
    labelled = LabelWrapper(gym.make(env_id), reference)
    rng = np.random.default_rng(0)
    space = bare.action_space
    actions = [rng.uniform(space.low, space.high).astype(np.float32) for _ in range(300)]
    _assert_same(_rollout(bare, 3, actions), _rollout(labelled, 3, actions))
    # gymnasium's own helper: labelled info is a superset of the bare env's info
    check_environments_match(gym.make(env_id), LabelWrapper(gym.make(env_id), reference),
                             num_steps=100, seed=1, info_comparison="superset")


def test_labels_on_reset_and_step_have_action_shape_dtype_and_bounds() -> None:
    env = gym.make("RegQHalfCheetah-v5")
    box = env.action_space
    _, info = env.reset(seed=0)
    for _ in range(50):
        ref = info["reference_action"]
        assert ref.shape == box.shape and ref.dtype == np.float32
        assert np.all(ref >= box.low) and np.all(ref <= box.high)
        _, _, _, _, info = env.step(box.sample())


def test_info_is_copied_not_edited_in_place() -> None:
    shared = {"k": 1}

    class FixedInfo(gym.Wrapper):
        def reset(self, **kw):
            obs, _ = self.env.reset(**kw)
            return obs, shared

    env = LabelWrapper(FixedInfo(gym.make("Pendulum-v1")), _pendulum_reference)
    _, info = env.reset(seed=0)
    assert "reference_action" in info and "reference_action" not in shared


def test_out_of_range_reference_is_clipped() -> None:
    env = LabelWrapper(gym.make("Pendulum-v1"), lambda obs: np.array([100.0]))
    _, info = env.reset(seed=0)
    assert info["reference_action"].tolist() == [2.0]


@pytest.mark.parametrize(
    ("reference", "message"),
    [
        (lambda obs: np.zeros(3), "shape"),
        (lambda obs: np.array([np.nan]), "NaN"),
        (lambda obs: np.array([np.inf]), "not finite"),
        (lambda obs: "left", "failed"),
    ],
)
def test_bad_reference_output_raises_value_error(reference, message: str) -> None:
    env = LabelWrapper(gym.make("Pendulum-v1"), reference)
    with pytest.raises(ValueError, match=message):
        env.reset(seed=0)


def test_bad_constructor_arguments() -> None:
    with pytest.raises(TypeError, match="Box action space"):
        LabelWrapper(gym.make("CartPole-v1"), lambda obs: 0)
    with pytest.raises(TypeError, match="callable"):
        LabelWrapper(gym.make("Pendulum-v1"), 3)  # type: ignore[arg-type]
    with pytest.raises(FileNotFoundError, match="no-such-actor"):
        LabelWrapper(gym.make("Pendulum-v1"), "no-such-actor")


def test_reference_none_loads_the_shipped_reference_for_the_env_id() -> None:
    env = LabelWrapper(gym.make("Swimmer-v5"))
    _, info = env.reset(seed=0)
    assert info["reference_action"].shape == (2,)


def test_dict_observation_task_gets_labels() -> None:
    env = gym.make("RegQFetchReach-v4")
    obs, info = env.reset(seed=0)
    assert isinstance(obs, dict) and info["reference_action"].shape == (4,)
    assert info["reference_action"][3] == -1.0  # gripper closed
    obs, _, _, _, info = env.step(info["reference_action"])
    assert "is_success" in info and info["reference_action"].shape == (4,)


def test_fetch_reach_wrapper_matches_bare_env() -> None:
    _register_robotics()
    bare = gym.make("FetchReach-v4")
    labelled = gym.make("RegQFetchReach-v4")
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, 4).astype(np.float32) for _ in range(60)]
    _assert_same(_rollout(bare, 5, actions), _rollout(labelled, 5, actions))


def _checker_warnings(env: gym.Env) -> set[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # Render check off: it would open a "human" window (no display here).
        check_env(env, skip_render_check=True)
    # The env's repr differs between base and labelled ids; compare the messages without it.
    return {re.sub(r"\(<.*>\)", "(ENV)", str(w.message)) for w in caught}


@pytest.mark.parametrize("env_id", list(LABELLED_TASKS))
def test_every_labelled_id_passes_check_env_with_no_new_warnings(env_id: str) -> None:
    base_id = LABELLED_TASKS[env_id][0]
    if base_id.startswith("Fetch"):
        _register_robotics()
    base_warnings = _checker_warnings(gym.make(base_id))
    labelled = gym.make(env_id)
    assert labelled.spec is not None
    assert labelled.spec.max_episode_steps == gym.spec(base_id).max_episode_steps
    new = _checker_warnings(labelled) - base_warnings
    assert not new, f"check_env warnings the base task does not have: {new}"


def test_labelled_env_pickles_and_vectorises() -> None:
    env = gym.make("RegQInvertedDoublePendulum-v5")
    env.reset(seed=0)
    clone = pickle.loads(pickle.dumps(env))
    _, info = clone.reset(seed=0)
    assert info["reference_action"].shape == (1,)
    vec = gym.make_vec("RegQHopper-v5", num_envs=2, vectorization_mode="sync")
    _, info = vec.reset(seed=0)
    assert info["reference_action"].shape == (2, 3)
    _, _, _, _, info = vec.step(vec.action_space.sample())
    assert info["reference_action"].shape == (2, 3)


def test_import_regq_envs_imports_no_mujoco_robotics_or_torch() -> None:
    code = ("import sys, regq_envs, regq_envs.labels, regq_envs.references; "
            "bad = [m for m in ('mujoco', 'gymnasium_robotics', 'torch') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=False)
    assert result.returncode == 0, result.stdout + result.stderr
