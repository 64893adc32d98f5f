"""``python -m regq_agent.run evaluate``: a run's actors paired on the fixed evaluation set."""

from __future__ import annotations

import copy
import csv
import json
import shutil

import numpy as np
import pytest

pytest.importorskip("rliable")

from regq_agent import precision
from regq_agent.cli import UsageError
from regq_agent.racing.evaluate import (
    EVALUATION_FILE,
    NOISE_FLOOR_FILE,
    EnvPool,
    aggregate,
    drive_reference,
    evaluate,
    evaluate_run,
    format_stats,
    load_actor,
    noise_floor,
    pretrained_checkpoint,
)
from regq_agent.racing.greedy import CHECKPOINT, PRETRAINED, make_env, train
from regq_agent.run import main
from regq_envs.racing.evaluation import evaluation_set
from regq_envs.rollout import reference_policy, run_episode
from tests.conftest import TINY

EPISODES, STEPS, REPS = 3, 12, 100


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A finished one-epoch run of the tiny config, with its pretrained.pt."""
    run = tmp_path_factory.mktemp("evaluate") / "run"
    train(TINY.replace(epochs=1), run)
    return run


def test_evaluation_json_pairs_every_actor_on_the_same_episodes(tiny_run):
    ev = evaluate_run(tiny_run, EPISODES, steps=STEPS, reps=REPS)
    assert json.loads((tiny_run / EVALUATION_FILE).read_text()) == ev
    assert ev["set"]["seeds"] == [10_000, 10_001, 10_002]
    assert ev["set"]["start_progress"] == pytest.approx([0, 1 / 3, 2 / 3])
    assert all(len(ev["returns"][k]) == EPISODES for k in ("actor", "pretrained", "bot"))
    # the run has no reference field: its reference is the default bot, the yardstick
    assert ev["reference"] == "bot" and ev["returns"]["reference"] == ev["returns"]["bot"]
    assert (ev["method"], ev["seed"], ev["epoch"], ev["stage"]) == ("regq", 0, 1, "epochs")
    assert ev["samples"] == 1 * TINY.n_testing_episodes * TINY.l_testing_episodes
    assert ev["pretrained_from"] == str(tiny_run / PRETRAINED) and ev["notes"] == []
    assert ev["cpu_id"] == precision.cpu_id() and ev["wall_s"] > 0  # which CPU, how long
    actor, pre, bot = (np.array(ev["returns"][k]) for k in ("actor", "pretrained", "bot"))
    gain = ev["stats"]["gain_vs_pretrained"]
    assert gain["mean"] == pytest.approx(np.mean(100 * (actor - pre) / bot))
    assert (gain["runs"], gain["tasks"]) == (EPISODES, 1)  # one run: over its episodes
    assert gain["iqm_lo"] <= gain["iqm"] <= gain["iqm_hi"]
    assert ev["stats"]["reference_pct_bot"]["iqm"] == pytest.approx(100.0)
    assert ev["stats"]["gain_vs_reference"]["mean"] == pytest.approx(
        ev["stats"]["actor_pct_bot"]["mean"] - 100.0)


def test_the_same_actor_twice_on_the_set_scores_exactly_the_same(tiny_run):
    floor = noise_floor(tiny_run, EPISODES, steps=STEPS, reps=REPS)
    assert json.loads((tiny_run / NOISE_FLOOR_FILE).read_text()) == floor
    assert floor["actor"] == "pretrained"
    assert floor["repeat_exact"] is True and floor["repeat_max_abs_points"] == 0.0
    r = floor["returns"]
    assert r["threads1"] == r["threads1_again"] and len(r["threads2"]) == EPISODES
    assert floor["threads_max_abs_points"] >= 0.0


def test_the_bot_in_a_lockstep_batch_on_reused_envs_drives_as_it_does_alone():
    cfg = TINY
    episodes = evaluation_set(2, seed=5)
    pool = EnvPool()
    first = drive_reference(cfg, episodes, STEPS, pool=pool)
    again = drive_reference(cfg, episodes, STEPS, pool=pool)  # the same envs, reset again
    pool.close()
    env = make_env(cfg, steps=STEPS)
    alone = [run_episode(env, reference_policy, e.seed, options=e.options) for e in episodes]
    assert [r.total_reward for r in first] == [r.total_reward for r in again]
    np.testing.assert_allclose([r.total_reward for r in first],
                               [r.total_reward for r in alone], rtol=1e-6)
    assert first[0].total_reward != first[1].total_reward  # other starts, other episodes


def test_a_run_without_a_pretrained_actor_says_so_and_skips_that_comparison(tiny_run,
                                                                           tmp_path):
    run = tmp_path / "seed0" / "alpha0"
    run.mkdir(parents=True)
    shutil.copy(tiny_run / CHECKPOINT, run / CHECKPOINT)
    assert pretrained_checkpoint(run, load_actor(run / CHECKPOINT).cfg) is None
    ev = evaluate_run(run, 2, steps=5, reps=REPS)
    assert ev["returns"]["pretrained"] is None and ev["pretrained_from"] is None
    assert "gain_vs_pretrained" not in ev["stats"] and "no pretrained actor" in ev["notes"][0]


def test_the_sweeps_shared_pretrained_actor_of_the_same_seed_is_found(tiny_run, tmp_path):
    trial, shared = tmp_path / "seed0" / "alpha0", tmp_path / "seed0" / "pretrained"
    for folder in (trial, shared):
        folder.mkdir(parents=True)
    shutil.copy(tiny_run / CHECKPOINT, trial / CHECKPOINT)
    shutil.copy(tiny_run / PRETRAINED, shared / PRETRAINED)
    cfg = load_actor(trial / CHECKPOINT).cfg
    assert pretrained_checkpoint(trial, cfg) == shared / PRETRAINED
    assert pretrained_checkpoint(trial, cfg.replace(seed=1)) is None  # another seed's


def test_a_trial_reuses_its_seeds_pretrained_evaluation_only_where_it_matches(tiny_run,
                                                                              tmp_path):
    trial, shared = tmp_path / "seed0" / "regq", tmp_path / "seed0" / "pretrained"
    for folder in (trial, shared):
        folder.mkdir(parents=True)
    shutil.copy(tiny_run / CHECKPOINT, trial / CHECKPOINT)
    for name in (CHECKPOINT, PRETRAINED):  # a pretraining-only run: both are its actor
        shutil.copy(tiny_run / PRETRAINED, shared / name)
    driven = evaluate_run(trial, EPISODES, steps=STEPS, reps=REPS)  # no shared file yet
    assert driven["notes"] == []
    pre = evaluate_run(shared, EPISODES, steps=STEPS, reps=REPS)
    assert pre["notes"] == ["the final actor is the pretrained actor: driven once"]
    assert pre["returns"]["pretrained"] == pre["returns"]["actor"] == driven["returns"][
        "pretrained"]
    reused = evaluate_run(trial, EPISODES, steps=STEPS, reps=REPS)
    assert "the actor records of" in reused["notes"][0]
    # "same weights" is said with the hash it was checked on
    assert f"same weights, sha256 {reused['pretrained_sha256'][:12]}" in reused["notes"][0]
    keys = ("returns", "recoveries", "recovery_causes", "laps", "stats")
    assert {k: reused[k] for k in keys} == {k: driven[k] for k in keys}
    assert all(isinstance(c, dict) for c in driven["recovery_causes"]["pretrained"])
    older = shared / "evaluation.json"  # a file written before recovery causes were kept
    record = json.loads(older.read_text())
    del record["recovery_causes"]
    older.write_text(json.dumps(record))
    again = evaluate_run(trial, EPISODES, steps=STEPS, reps=REPS)
    assert "the actor records of" in again["notes"][0]
    assert again["returns"] == driven["returns"]
    assert again["recovery_causes"]["pretrained"] == [None] * EPISODES
    other = evaluate_run(trial, EPISODES, steps=STEPS - 2, reps=REPS)  # other steps: driven
    assert other["notes"] == []


def _evaluation(seed, actor, pre, bot):
    return {"run": f"runs/seed{seed}", "seed": seed, "method": "regq", "reference": "bot",
            "control": "steer", "track": "default", "steps": 10,
            "set": {"seeds": [1, 2, 3], "start_progress": [0, 1 / 3, 2 / 3]},
            "returns": {"actor": actor, "pretrained": pre, "reference": bot, "bot": bot}}


def test_several_runs_are_aggregated_over_seeds_each_seed_its_mean_over_episodes():
    bot = [100.0, 200.0, 400.0]
    evals = [_evaluation(s, [b * (1 + 0.01 * s) for b in bot], [b * 0.9 for b in bot], bot)
             for s in range(4)]
    out = aggregate(evals, reps=REPS)
    gain = out["stats"]["gain_vs_pretrained"]
    assert (gain["seeds"], gain["episodes"]) == (4, 3) and out["seeds"] == [0, 1, 2, 3]
    # 10 points + the seeds' 0..3 points: seed means 10 11 12 13, their mean 11.5
    assert gain["statistic"] == "mean" and gain["point"] == pytest.approx(11.5)
    assert gain["per_seed"] == pytest.approx([10.0, 11.0, 12.0, 13.0])
    assert 10 <= gain["lo"] < gain["point"] < gain["hi"] <= 13
    assert gain["t_lo"] < gain["lo"] and gain["hi"] < gain["t_hi"]
    assert gain["seed_sd"] == pytest.approx(np.std([10, 11, 12, 13], ddof=1))
    assert out["bootstrap"]["over"] == "seeds" and gain["over"] == "seeds"
    assert "t-interval" in format_stats(out["stats"], "four seeds")
    evals[1]["returns"] = dict(evals[1]["returns"], pretrained=None)
    assert "gain_vs_pretrained" not in aggregate(evals, reps=REPS)["stats"]


def test_runs_of_different_sets_or_methods_are_not_aggregated():
    bot = [100.0, 200.0, 400.0]
    a = _evaluation(0, bot, bot, bot)
    b = copy.deepcopy(a)
    b["set"]["seeds"] = [7, 8, 9]
    with pytest.raises(UsageError, match="differ in track, steps or evaluation set"):
        aggregate([a, b])
    c = dict(copy.deepcopy(a), method="dagger")
    with pytest.raises(UsageError, match="differ in method"):
        aggregate([a, c])


def test_evaluate_command_prints_mean_iqm_and_ci(tiny_run, capsys):
    assert main(["evaluate", "--run", str(tiny_run), "--episodes", "2", "--steps", "5",
                 "--reps", str(REPS)]) == 0
    out = capsys.readouterr().out
    assert "95% CI of the IQM" in out and "gain over the pretrained actor, points" in out
    assert "statistics over its episodes" in out
    assert json.loads((tiny_run / EVALUATION_FILE).read_text())["set"]["episodes"] == 2


def test_evaluate_over_two_runs_drives_the_bot_once(tiny_run, tmp_path, monkeypatch):
    other = tmp_path / "copy"
    shutil.copytree(tiny_run, other)
    import regq_agent.racing.actors as ac

    calls = []
    real = ac.drive_reference
    monkeypatch.setattr(ac, "drive_reference", lambda *a, **k: calls.append(a) or real(*a, **k))
    out = evaluate([tiny_run, other], 2, steps=5, reps=REPS)
    assert len(calls) == 1
    assert out["stats"]["gain_vs_pretrained"]["seeds"] == 2


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--episodes", "0"], "--episodes must be >= 1"),
        (["--reps", "0"], "--reps must be >= 1"),
        (["--seed", "-1"], "--seed must be >= 0"),
        (["--noise-floor", "--video", "x.mp4"], "--noise-floor drives no video"),
    ],
)
def test_bad_evaluate_flags_are_one_line_and_exit_2(argv, needle, tmp_path, capsys):
    assert main(["evaluate", "--run", str(tmp_path), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("regq: error: ") and needle in err and "\n" not in err


def test_the_wrong_way_tally_counts_falling_progress_but_not_a_recoverys_own_step():
    from studies.wrong_way import _Tally

    tally = _Tally(1)
    steps = [  # (lap, progress, recovered, wrong_way, cause, reward)
        (0, 0.10, False, False, None, 5.0),
        (0, 0.09, False, True, None, 2.0),    # backwards: counted, 2 of the return
        (0, 0.08, False, True, None, 3.0),    # backwards again
        (0, 0.05, True, False, "wrong_way", 0.0),  # the recovery moves it: not counted
        (0, 0.06, False, False, None, 4.0),
        (1, 0.00, False, False, None, 6.0),   # a new lap: lap + progress still rises
    ]
    for t, (lap, prog, rec, ww, cause, r) in enumerate(steps):
        tally(t, None, None, np.array([r], dtype=np.float32),
              [{"lap": lap, "progress": prog, "recovered": rec, "wrong_way": ww,
                "recovery_cause": cause}])
    assert tally.backward.tolist() == [2] and tally.backward_reward.tolist() == [5.0]
    assert tally.wrong_way.tolist() == [2] and tally.wrong_way_recoveries.tolist() == [1]


def test_the_wrong_way_command_drives_v0_and_v1_on_the_same_episodes(tiny_run, tmp_path):
    from studies import wrong_way

    table = tmp_path / "ww.csv"
    assert wrong_way.main(["--run", str(tiny_run), "--tracks", "default", "--seeds", "0", "1",
                           "--steps", "12", "--threads", "1", "--table", str(table)]) == 0
    with open(table) as f:
        rows = list(csv.DictReader(f))
    assert [(r["env_id"], r["seed"]) for r in rows] == [
        ("RegQRacing-v0", "0"), ("RegQRacing-v0", "1"), ("RegQRacing-v1", "0"),
        ("RegQRacing-v1", "1")]
    for v0, v1 in zip(rows[:2], rows[2:], strict=True):
        # the ids differ only where the car drives the wrong way, and the bot never does
        assert v0["reference_return"] == v1["reference_return"]
        if v0["wrong_way_steps"] == v1["wrong_way_steps"] == "0":
            assert v0["return"] == v1["return"]
    assert wrong_way.main(["--run", str(tmp_path), "--table", str(table)]) == 2
