"""The native racing vector env: exactly N single envs, Gymnasium's autoreset, workers, SB3."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import regq_envs  # noqa: F401
from regq_envs.racing.infos import concat_columns, info_columns, pack_columns, stack_columns
from regq_envs.racing.vector import RegQRacingVectorEnv, _Slots
from regq_envs.registration import RACING_V1_KWARGS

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
        assert np.asarray(a[4][k]).dtype == np.asarray(b[4][k]).dtype, k


@pytest.mark.parametrize("workers", [1, 2, pytest.param(3, marks=pytest.mark.slow)])
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_same_trajectories_as_n_single_envs_across_autoresets(workers, mode):
    n = 3
    ours = gym.make_vec("RegQRacing-v1", num_envs=n, vectorization_mode="vector_entry_point",
                        max_episode_steps=40, num_workers=workers, autoreset_mode=mode, **KW)
    assert isinstance(ours.unwrapped, RegQRacingVectorEnv)
    ref = SyncVectorEnv([lambda: gym.make("RegQRacing-v1", max_episode_steps=40, **KW)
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
    with pytest.raises(ValueError, match="worker_spin_s"):
        RegQRacingVectorEnv(2, worker_spin_s=-1.0)
    with pytest.raises(ValueError, match="does not render"):
        RegQRacingVectorEnv(2, render_mode="rgb_array")


@pytest.mark.parametrize("workers", [1, 2])
def test_bad_actions_are_named_and_out_of_range_ones_clipped(workers):
    envs = RegQRacingVectorEnv(3, num_workers=workers, **KW, **RACING_V1_KWARGS)
    ref = SyncVectorEnv([lambda: gym.make("RegQRacing-v1", **KW) for _ in range(3)])
    envs.reset(seed=4)
    ref.reset(seed=4)
    with pytest.raises(ValueError, match=r"finite; cars \[1\]"):
        envs.step(np.array([[0.0], [np.nan], [0.1]], np.float32))
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros((2, 1), np.float32))
    with pytest.raises(ValueError, match="numeric"):
        envs.step([["left"], [0.0], [0.0]])
    # the rejected steps left every car where it was; beyond [-1, 1] is clipped as one env does
    wide = np.array([[3.0], [-7.5], [0.25]], np.float32)
    _assert_same_step(envs.step(wide), ref.step(wide))
    envs.close()
    ref.close()


@pytest.mark.slow
def test_a_workers_error_is_raised_here_with_its_car_and_leaves_no_reply_behind():
    from gymnasium.error import Error

    envs = RegQRacingVectorEnv(4, num_workers=2, **KW, **RACING_V1_KWARGS)
    with pytest.raises(Error, match="-5") as err:  # car 2 lives in the worker
        envs.reset(seed=[0, 1, -5, 3])
    assert "worker 1 (cars 2-3)" in err.value.__notes__[0]
    assert "Traceback" in err.value.__notes__[0]
    with pytest.raises(Error, match="-1"):  # this process's own group fails first
        envs.reset(seed=[-1, 1, 2, 3])
    # every reply of the failed calls was read: the next reset and step are the single envs'
    ref = SyncVectorEnv([lambda: gym.make("RegQRacing-v1", **KW) for _ in range(4)])
    (a_obs, a_info), (b_obs, b_info) = envs.reset(seed=7), ref.reset(seed=7)
    _assert_same_step((a_obs, 0, 0, 0, a_info), (b_obs, 0, 0, 0, b_info))
    actions = np.full((4, 1), 0.2, np.float32)
    _assert_same_step(envs.step(actions), ref.step(actions))
    envs._procs[0].kill()
    envs._procs[0].join()
    with pytest.raises(RuntimeError, match="exited") as err:
        envs.step(actions)
    assert "worker 1 (cars 2-3)" in err.value.__notes__[0]
    envs.close()
    ref.close()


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


def _gymnasium_infos(per_env):
    """What Gymnasium's own ``VectorEnv._add_info`` builds from per-car infos, car by car."""
    vec = gym.vector.VectorEnv()
    vec.num_envs = len(per_env)
    infos = {}
    for i, info in enumerate(per_env):
        infos = vec._add_info(infos, info, i)
    return infos


def _assert_same_infos(a, b):
    assert list(a) == list(b)
    for k in a:
        if isinstance(a[k], dict):
            _assert_same_infos(a[k], b[k])
            continue
        assert a[k].dtype == b[k].dtype, k
        assert a[k].shape == b[k].shape, k
        for u, v in zip(a[k], b[k], strict=True):
            np.testing.assert_array_equal(u, v, err_msg=k)


def test_batched_infos_match_gymnasiums_add_info():
    frame = np.arange(12, dtype=np.uint8).reshape(2, 2, 3)
    per_env = [
        {"ref": np.array([0.1], np.float32), "lap": 0, "t": 1.5, "ok": True, "lap_time": None,
         "x": np.float32(2.0), "best": 1.0},
        {"ref": np.array([0.2], np.float32), "lap": 1, "t": 2.5, "ok": False, "lap_time": 30.1,
         "x": np.float32(3.0), "best": 2.0, "final_obs": frame, "final_info": {"lap": 3, "t": 9.0}},
        {"ref": np.array([-0.3], np.float32), "lap": 2, "t": 3.5, "ok": True, "lap_time": 29.0,
         "x": np.float32(4.0), "best": None},
        {"ref": np.array([0.0], np.float32), "lap": 2, "t": 4.5, "ok": True, "lap_time": None,
         "x": np.float32(5.0), "final_obs": frame + 1, "final_info": {"lap": 4, "t": 8.0,
                                                                      "extra": "x"}},
    ]
    expected = _gymnasium_infos(per_env)
    _assert_same_infos(stack_columns(info_columns(per_env)), expected)
    # two worker groups (1 + 3, 2 + 2, 3 + 1 cars): merged as if all were stacked at once
    for cut in (1, 2, 3):
        parts = [info_columns(per_env[:cut]), info_columns(per_env[cut:])]
        _assert_same_infos(stack_columns(concat_columns(parts, [cut, len(per_env) - cut])),
                           expected)
    # what the groups send: equal-shape arrays packed into one (n, ...) array, alone, beside
    # an unpacked group (a car lacking the key) and after the whole stack
    packed = pack_columns(info_columns(per_env))
    assert isinstance(packed["ref"], np.ndarray) and packed["ref"].shape == (4, 1)
    assert isinstance(packed["final_obs"], list)  # never packed: Gymnasium keeps it as objects
    _assert_same_infos(stack_columns(packed), expected)
    for cut in (1, 2, 3):
        sizes = [cut, len(per_env) - cut]
        parts = [pack_columns(info_columns(per_env[:cut])),
                 pack_columns(info_columns(per_env[cut:]))]
        _assert_same_infos(stack_columns(concat_columns(parts, sizes)), expected)
        mixed = [parts[0], info_columns(per_env[cut:])]
        _assert_same_infos(stack_columns(concat_columns(mixed, sizes)), expected)
    partial = [dict(info) for info in per_env]
    del partial[1]["ref"]
    parts = [pack_columns(info_columns(partial[:1])), pack_columns(info_columns(partial[1:]))]
    assert isinstance(parts[0]["ref"], np.ndarray) and isinstance(parts[1]["ref"], list)
    _assert_same_infos(stack_columns(concat_columns(parts, [1, 3])),
                       _gymnasium_infos(partial))


@pytest.mark.slow
def test_forked_workers_start_after_the_parent_used_its_thread_pools():
    """Workers forked from a process whose torch and OpenCV thread pools have run (a training
    script's) must step: a worker that called cv2.setNumThreads waited forever. Runs in a
    fresh interpreter with a timeout, so that a hang fails instead of stalling the suite."""
    import subprocess
    import sys

    code = (
        "import cv2, numpy as np, torch, gymnasium as gym, regq_envs\n"
        "torch.set_num_threads(2)\n"
        "x = torch.randn(512, 512)\n"
        "for _ in range(5):\n"
        "    x @ x  # the parent's thread pools at work\n"
        "big = np.zeros((2000, 2000, 3), np.uint8)\n"
        "for _ in range(5):\n"
        "    cv2.warpAffine(big, np.eye(2, 3), (2000, 2000))\n"
        "envs = gym.make_vec('RegQRacing-v1', num_envs=2, vectorization_mode="
        "'vector_entry_point', num_workers=2, obs_size=48)\n"
        "envs.reset(seed=0)\n"
        "envs.step(np.zeros((2, 1), np.float32))\n"
        "envs.close()\n"
        "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("ok")


def test_spawned_workers_give_the_same_steps():
    kw = {"num_envs": 2, "vectorization_mode": "vector_entry_point", "max_episode_steps": 20,
          **KW}
    fork = gym.make_vec("RegQRacing-v1", num_workers=2, **kw)
    spawn = gym.make_vec("RegQRacing-v1", num_workers=2, context="spawn", **kw)
    (obs_f, info_f), (obs_s, info_s) = fork.reset(seed=4), spawn.reset(seed=4)
    _assert_same_step((obs_f, 0, 0, 0, info_f), (obs_s, 0, 0, 0, info_s))
    for k in range(25):
        a = np.full((2, 1), 0.3 * np.sin(k), np.float32)
        _assert_same_step(fork.step(a), spawn.step(a))
    fork.close()
    spawn.close()


def test_the_shared_block_holds_every_field_apart_and_slices_by_car():
    n, obs_shape, act_shape = 3, (5, 7, 3), (2,)
    buf = bytearray(_Slots.nbytes(n, obs_shape, act_shape))
    slots = _Slots.on(buf, n, obs_shape, act_shape)
    fields = [slots.obs, slots.actions, slots.rewards, slots.terms, slots.truncs]
    for i, a in enumerate(fields):  # fill one field at a time: no write may reach another
        a[...] = 1
        assert all(np.all(b == 0) for j, b in enumerate(fields) if j != i), i
        a[...] = 0
    assert [a.shape for a in fields] == [(3, 5, 7, 3), (3, 2), (3,), (3,), (3,)]
    assert [a.dtype for a in fields] == [np.uint8, np.float32, np.float64, np.bool_, np.bool_]
    car1 = slots[slice(1, 2)]
    car1.rewards[0] = -4.0
    car1.obs[0] = 9
    assert slots.rewards.tolist() == [0.0, -4.0, 0.0]
    assert np.all(slots.obs[1] == 9) and np.all(slots.obs[0] == 0) and np.all(slots.obs[2] == 0)


def test_an_env_never_closed_frees_its_shared_memory_on_gc_and_at_exit():
    """A user who drops the env (garbage collection) or leaves it to the interpreter's exit
    gets no resource_tracker warning and no segment left in /dev/shm; a forked child that drops
    its copy of the env meanwhile does not unlink its parent's memory."""
    import os
    import subprocess
    import sys

    code = (
        "import os, numpy as np, gymnasium as gym, regq_envs\n"
        "def make():\n"
        "    e = gym.make_vec('RegQRacing-v1', num_envs=4, vectorization_mode="
        "'vector_entry_point', num_workers=2, obs_size=48)\n"
        "    e.reset(seed=0)\n"
        "    e.step(np.zeros((4, 1), np.float32))\n"
        "    return e\n"
        "print(os.getpid(), flush=True)\n"
        "dropped = make()\n"
        "name = dropped.unwrapped._shm.name\n"
        "del dropped\n"
        "print('gc', os.path.exists('/dev/shm/' + name), flush=True)\n"
        "kept = make()\n"
        "child = os.fork()\n"
        "if child == 0:\n"
        "    del kept  # the child's copy is collected: its finalizer runs there\n"
        "    os._exit(0)\n"
        "os.waitpid(child, 0)\n"
        "kept.step(np.zeros((4, 1), np.float32))\n"
        "print('ok', flush=True)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    pid, gc_line, ok = out.stdout.split("\n")[:3]
    assert gc_line == "gc False" and ok == "ok", out.stdout
    assert "leaked" not in out.stderr and "resource_tracker" not in out.stderr, out.stderr
    if os.path.isdir("/dev/shm"):
        assert [f for f in os.listdir("/dev/shm") if f.startswith(f"regq_vec_{pid}_")] == []


@pytest.mark.parametrize("workers", [1, 2])
def test_state_observations_come_back_as_the_single_envs_float_vectors(workers):
    n = 2
    ours = gym.make_vec("RegQRacing-v1", num_envs=n, vectorization_mode="vector_entry_point",
                        max_episode_steps=30, num_workers=workers, obs_type="state")
    ref = SyncVectorEnv([lambda: gym.make("RegQRacing-v1", max_episode_steps=30,
                                          obs_type="state") for _ in range(n)])
    a_obs, _ = ours.reset(seed=3)
    b_obs, _ = ref.reset(seed=3)
    assert a_obs.dtype == np.float32 and a_obs.shape == (n, 9)
    np.testing.assert_array_equal(a_obs, b_obs)
    rng = np.random.default_rng(1)
    for _ in range(40):
        actions = rng.uniform(-1, 1, ours.action_space.shape).astype(np.float32)
        _assert_same_step(ours.step(actions), ref.step(actions))
    ours.close()
    ref.close()


def test_the_vector_env_page_s_example_runs_as_written_shows_progress_and_closes():
    """docs/vector-env.md's python blocks, run as one script in a fresh interpreter: they finish
    in seconds, print each 10th step and the PPO log, warn of nothing, leave no shared memory."""
    pytest.importorskip("stable_baselines3")
    import re
    import subprocess
    import sys
    from pathlib import Path

    page = (Path(__file__).resolve().parent.parent / "docs" / "vector-env.md").read_text()
    code = "\n".join(re.findall(r"^```python\n(.*?)^```", page, re.DOTALL | re.MULTILINE))
    assert "with gym.make_vec(" in code and "with RacingVecEnv(" in code
    out = subprocess.run([sys.executable, "-W", "always", "-c", code], capture_output=True,
                         text=True, timeout=180)
    assert out.returncode == 0, out.stderr
    assert [line.split(":")[0] for line in out.stdout.splitlines()
            if line.startswith("step ")] == ["step 10", "step 20", "step 30", "step 40"]
    assert "total_timesteps" in out.stdout and "trained for 128 steps" in out.stdout
    assert "out of date" not in out.stderr and "leaked" not in out.stderr, out.stderr
