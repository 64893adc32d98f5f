"""``python -m regq_agent.experiments.launch``: does an actor leave the line from rest?"""

from __future__ import annotations

import csv

import gymnasium as gym
import numpy as np
import pytest

import regq_envs  # noqa: F401
from regq_agent.experiments import launch
from regq_agent.racing import greedy
from regq_agent.racing.data import make_env
from regq_envs.racing.evaluation import evaluation_set
from tests.conftest import TINY

PEDALS = TINY.replace(control="steer_pedals")


def _stuck_within_one_window(pedal: float) -> bool:
    env = gym.make("RegQRacing-v1", control="steer_pedals", obs_type="state")
    env.reset(seed=0)
    stuck = False
    for _ in range(env.unwrapped.stuck_steps + 1):
        *_, info = env.step(np.array([0.0, pedal], dtype=np.float32))
        stuck = stuck or info["recovery_cause"] == "stuck"
    return stuck


def test_the_launch_pedal_is_the_edge_between_stuck_and_away():
    pedal = launch.launch_pedal(PEDALS)
    assert pedal is not None and 0.01 < pedal < 0.5
    assert not _stuck_within_one_window(pedal)
    assert _stuck_within_one_window(pedal - 0.01)
    assert _stuck_within_one_window(0.0)
    assert launch.launch_pedal(TINY) is None  # steer: the bot works the pedals


def test_the_stuck_window_in_steps_follows_the_env_option():
    assert gym.make("RegQRacing-v1", obs_type="state").unwrapped.stuck_steps == 60
    env = gym.make("RegQRacing-v1", obs_type="state", stuck_window_s=1.5)
    assert env.unwrapped.stuck_steps == 30


def test_dataset_at_rest_reads_the_labels_of_slow_samples(tmp_path):
    labels = np.array([[0, -0.1], [0, 0.05], [0, 0.9], [0, 0.8], [0, 0.1], [0, 1.0]],
                      dtype=np.float32)
    rewards = np.array([0.0, 0.2, 5.0, 0.5, 0.0, 9.0], dtype=np.float32)
    first = np.array([1, 0, 0, 0, 1, 0], dtype=bool)
    np.savez(tmp_path / "dataset.npz", labels=labels, rewards=rewards, is_first=first)
    rest = launch.dataset_at_rest(tmp_path)
    assert rest is not None
    assert (rest["size"], rest["samples"]) == (6, 4)  # rewards 0, 0.2, 0.5, 0
    assert rest["mean_pedal"] == pytest.approx((-0.1 + 0.05 + 0.8 + 0.1) / 4, abs=1e-4)
    assert rest["share_low"] == pytest.approx(0.75)
    assert rest["first_labels"] == [[pytest.approx(-0.1), pytest.approx(0.05)],
                                    [pytest.approx(0.1), pytest.approx(1.0)]]
    assert launch.dataset_at_rest(tmp_path / "none") is None


def test_a_missing_checkpoint_or_bad_flag_is_one_line_and_exit_2(tmp_path, capsys):
    assert launch.main(["--runs", str(tmp_path)]) == 2
    assert "no checkpoint.pt" in capsys.readouterr().err


@pytest.mark.slow
def test_the_probe_reports_the_actors_first_action_and_whether_it_got_away(tmp_path, capsys):
    run = tmp_path / "run"
    greedy.train(PEDALS.replace(epochs=1), run)
    table = tmp_path / "launch.csv"
    episodes, steps = 3, 70
    assert launch.main(["--runs", str(run), "--episodes", str(episodes), "--steps", str(steps),
                        "--threads", "1", "--table", str(table)]) == 0
    assert "without a stuck recovery" in capsys.readouterr().out
    with table.open() as f:
        rows = list(csv.DictReader(f))
    assert [r["episode_seed"] for r in rows] == ["10000", "10001", "10002"]
    from regq_agent.racing.actors import SiameseActorPolicy, load_actor

    actor = load_actor(run / "checkpoint.pt")
    env = make_env(actor.cfg, steps=steps)
    for row, ep in zip(rows, evaluation_set(episodes), strict=True):
        obs, info = env.reset(seed=ep.seed, options=ep.options)
        policy = SiameseActorPolicy(actor.net, actor.actor)
        first = policy(obs, info)  # the first frame, seen as both of the pair
        assert float(row["pedal_first"]) == pytest.approx(float(first[1]), abs=1e-3)
        assert float(row["reference_pedal_first"]) == pytest.approx(
            float(info["reference_action"][1]), abs=1e-3)
        assert (row["no_stall"] == "True") == (row["stuck"] == "0")
        assert (row["stall_step"] == "") == (row["stuck"] == "0")
    assert launch.main(["--runs", str(run), "--seeds", "200", "201", "--steps", "5",
                        "--threads", "1", "--table", str(table)]) == 0
    with table.open() as f:
        rows = list(csv.DictReader(f))
    assert [(r["episode_seed"], r["start_progress"]) for r in rows] == [("200", "0.0"),
                                                                       ("201", "0.0")]


def test_the_tally_finds_the_first_stall_and_the_pedal_pressed_at_rest_after_it():
    class Driver:
        calls = 0
        ref_actions = np.full((7, 2, 2), 0.9)

        def on_step(self, *args):
            Driver.calls += 1

    tally = launch._Tally(2, Driver())
    steps = [  # (recovery cause of env 0, its progress, env 0's pedal); env 1 drives on
        (None, 0.01, 0.9), ("wrong_way", 0.04, 0.8), ("stuck", 0.045, 0.5), (None, 0.045, 0.9),
        (None, 0.045, -0.25), ("stuck", 0.045, -0.25), (None, 0.045, -0.25)]
    for t, (cause, progress, pedal) in enumerate(steps):
        infos = [{"recovery_cause": cause, "speed_mps": 0.0, "lap": 0, "progress": progress},
                 {"recovery_cause": None, "speed_mps": 20.0, "lap": 0, "progress": 0.1 * t}]
        tally(t, np.array([[0.0, pedal], [0.0, 1.0]]), None, np.zeros(2, np.float32), infos)
    assert Driver.calls == len(steps)  # the actor's own hook sees every step
    assert tally.stuck.tolist() == [2, 0]
    assert tally.stall_step.tolist() == [2, -1]
    assert tally.stall_progress[0] == pytest.approx(0.045) and np.isnan(tally.stall_progress[1])
    assert tally.pedal_after[0] == pytest.approx(-0.25) and np.isnan(tally.pedal_after[1])
    assert tally.reference_after[0] == pytest.approx(0.9) and np.isnan(tally.reference_after[1])
