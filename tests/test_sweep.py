"""The alpha sweep: shared pretraining, finished trials skipped, the Table III CSV."""

from __future__ import annotations

import csv
import json

import pytest

from regq_agent.experiments.sweep import (
    EFFICIENCY_COLUMNS,
    SWEEP_COLUMNS,
    best_alpha_key,
    pretrained_dir,
    sample_efficiency,
    sweep,
    trial_dir,
)
from tests.conftest import TINY


@pytest.mark.slow
def test_sweep_shares_pretraining_and_skips_finished_trials(tmp_path):
    base = TINY.replace(epochs=1)
    rows = sweep(base, [0.25, 0.0], [0], tmp_path)
    assert [r["alpha"] for r in rows] == [0.25, 0.0]
    table = tmp_path / "racing_alpha_sweep.csv"
    with table.open() as f:
        read = list(csv.DictReader(f))
    assert tuple(read[0]) == SWEEP_COLUMNS
    assert (tmp_path / "racing_alpha_sweep_all.png").exists()
    assert (tmp_path / "racing_alpha_sweep_best_vs_largest.png").exists()
    assert (pretrained_dir(tmp_path, 0) / "checkpoint.pt").exists()
    stamps = {a: (trial_dir(tmp_path, a, 0) / "metrics.csv").stat().st_mtime_ns
              for a in (0.25, 0.0)}
    sweep(base, [0.25, 0.0], [0], tmp_path)  # everything finished: nothing reruns
    for a, stamp in stamps.items():
        assert (trial_dir(tmp_path, a, 0) / "metrics.csv").stat().st_mtime_ns == stamp
    # both trials started from the same pretrained actor: identical epoch-0 episodes
    def epoch0(a):
        with (trial_dir(tmp_path, a, 0) / "metrics.csv").open() as f:
            return [r["total_reward"] for r in csv.DictReader(f) if r["epoch"] == "0"]
    assert epoch0(0.25) == epoch0(0.0)


@pytest.mark.slow
def test_two_trial_sweep_on_local_ray(tmp_path):
    pytest.importorskip("ray")
    rows = sweep(TINY.replace(epochs=1), [0.25, 0.0], [0], tmp_path, ray_address="local")
    assert len(rows) == 2


@pytest.mark.slow
def test_sb3_sac_baseline_runs_and_resumes(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from regq_agent.run import main

    out = tmp_path / "sac"
    args = ["sac", "--samples", "40", "--eval-every", "20", "--eval-episodes", "1",
            "--episode-steps", "15", "--buffer-size", "100", "--learning-starts", "10",
            "--batch-size", "8", "--threads", "1", "--out", str(out)]
    assert main(args) == 0
    with (out / "eval.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["samples"]) for r in rows] == [20, 40]
    first = json.loads((out / "summary.json").read_text())["timings_s"]["train"]
    assert first > 0 and json.loads((out / "timings.json").read_text())["train"] == first
    assert main([*args[:2], "60", *args[3:], "--resume"]) == 0
    with (out / "eval.csv").open() as f:
        assert [int(r["samples"]) for r in csv.DictReader(f)] == [20, 40, 60]
    assert json.loads((out / "done.json").read_text())["samples"] == 60
    summary = json.loads((out / "summary.json").read_text())
    assert summary["samples"] == 60
    assert summary["timings_s"]["train"] > first  # the resumed chunk adds to the saved ones
    assert "command" in json.loads((out / "config.json").read_text())["run"]
    capsys.readouterr()
    assert main(args) == 2  # a finished run is not overwritten without --resume
    assert "already holds a run" in capsys.readouterr().err


def test_best_alpha_ignores_the_shared_epoch_0():
    rows = [{"alpha": 100.0, "max_mean_R": 90.0, "max_mean_R_rl": 70.0},
            {"alpha": 0.25, "max_mean_R": 90.0, "max_mean_R_rl": 80.0},
            {"alpha": 0.0, "max_mean_R": 90.0, "max_mean_R_rl": ""}]
    assert [r["alpha"] for r in sorted(rows, key=best_alpha_key)] == [0.25, 100.0, 0.0]


@pytest.mark.slow
def test_sample_efficiency_counts_samples_and_pools_methods(tmp_path):
    base = TINY.replace(epochs=1)
    out = tmp_path / "sweep"
    sweep(base, [0.25, 0.0], [0], out)
    sac = tmp_path / "sac"
    sac.mkdir()
    (sac / "config.json").write_text('{"seed": 3}')
    (sac / "eval.csv").write_text("samples,episode,seed,total_reward,pct_of_bot\n"
                                  "20,0,3000,5.0,10.0\n20,1,3001,7.0,30.0\n40,0,3000,1.0,2.0\n")
    table = tmp_path / "eff.csv"
    rows = sample_efficiency(out, [sac], table, best_alpha=0.25)
    with table.open() as f:
        assert tuple(next(csv.reader(f))) == EFFICIENCY_COLUMNS
    assert table.with_suffix(".png").exists()
    by = {(r["method"], r["alpha"], r["samples"]): r for r in rows}
    per_epoch = base.n_testing_episodes * base.l_testing_episodes
    # the pretrained actor once (not once per alpha), at the dataset's size
    pre = by[("pretrained actor (supervised)", "", base.dataset_size)]
    assert pre["episodes"] == base.n_testing_episodes
    for alpha in (0.25, 0.0):
        row = by[("regularised greedy AC", alpha, base.dataset_size + per_epoch)]
        assert row["episodes"] == base.n_testing_episodes and row["seeds"] == "0"
    sac_rows = [r for r in rows if r["method"].startswith("SB3")]
    assert [(r["samples"], r["episodes"], r["mean_pct_of_bot"], r["seeds"])
            for r in sac_rows] == [(20, 2, 20.0, "3"), (40, 1, 2.0, "3")]


@pytest.mark.slow
def test_ablation_reports_each_seeds_gain_over_its_own_pretrained_actor(tmp_path):
    from regq_agent.experiments.sweep import ABLATION_COLUMNS, ablate

    rows = ablate(TINY.replace(epochs=1), ["default", "boundary_on"], [0], tmp_path)
    assert [r["variant"] for r in rows] == ["default", "boundary_on"]
    with (tmp_path / "racing_ablation.csv").open() as f:
        assert tuple(next(csv.reader(f))) == ABLATION_COLUMNS
    run = tmp_path / "seed0" / "ablation_boundary_on"
    assert json.loads((run / "config.json").read_text())["boundary_weight"] == 1.0
    with (run / "metrics.csv").open() as f:
        tests = [r for r in csv.DictReader(f) if r["epoch"] != "-1"]
    with (run.parent / "pretrained" / "metrics.csv").open() as f:
        bot = [float(r["total_reward"]) for r in csv.DictReader(f)]
    mean = {e: sum(float(r["total_reward"]) for r in tests if r["epoch"] == e)
            / sum(1 for r in tests if r["epoch"] == e) for e in ("0", "1")}
    bot_mean = sum(bot) / len(bot)
    row = rows[1]
    assert row["gain_best_rl"] == pytest.approx(100 * (mean["1"] - mean["0"]) / bot_mean, abs=0.01)
    assert row["gain_best_rl_std"] == ""  # one seed: no spread over seeds
    with pytest.raises(ValueError, match="unknown ablation variants"):
        ablate(TINY, ["nope"], [0], tmp_path)


@pytest.mark.slow
def test_sweep_table_has_the_pretrained_column(tmp_path):
    rows = sweep(TINY.replace(epochs=1), [0.25], [0], tmp_path)
    assert rows[0]["pct_pretrained_mean"] != "" and rows[0]["pct_pretrained_mean"] > 0


def _write_trial(folder, rounds, bot=100.0):
    """A trial folder's metrics.csv: the bot's two baseline episodes, then epoch -> returns."""
    folder.mkdir(parents=True)
    lines = ["epoch,episode,seed,total_reward,steps,recoveries,laps",
             f"-1,0,0,{bot},10,0,0", f"-1,1,1,{bot},10,0,0"]
    lines += [f"{e},{k},{100 * e + k},{x},10,0,0" for e, xs in rounds.items()
              for k, x in enumerate(xs)]
    (folder / "metrics.csv").write_text("\n".join(lines) + "\n")


def test_ablation_gain_over_the_fixed_pretrained_actor_on_the_same_episode_seeds(tmp_path):
    from regq_agent.experiments.sweep import PRETRAINED_ROUNDS, aggregate_ablation

    base = TINY.replace(epochs=2)
    (tmp_path / "ablation.json").write_text(json.dumps(
        {"variants": ["default"], "seeds": [0, 1], "base": base.to_dict()}))
    trial = {0: [80.0, 82.0], 1: [90.0, 88.0], 2: [70.0, 72.0]}
    for seed in (0, 1):
        _write_trial(tmp_path / f"seed{seed}" / "ablation_default", trial)
    # seed 0: its pretrained actor on every epoch's seeds (epoch 0 = the trial's own round);
    # seed 1: a different pretrained actor (epoch 0 differs), which must not count
    for seed, e0 in ((0, [82.0, 80.0]), (1, [60.0, 61.0])):
        rows = [f"x,1.0,{e},{k},0,{x},0,0,0" for e, xs in
                {0: e0, 1: [85.0, 85.0], 2: [75.0, 75.0]}.items() for k, x in enumerate(xs)]
        (tmp_path / f"seed{seed}" / PRETRAINED_ROUNDS).write_text(
            "run,gain,epoch,episode,seed,total_reward,pct_of_bot,mean_pct,mean_abs_action\n"
            + "\n".join(rows) + "\n")
    (row,) = aggregate_ablation(tmp_path)
    assert row["seeds"] == "0 1"
    assert row["gain_best_rl"] == pytest.approx(8.0)  # epoch 1's 89 against epoch 0's 81
    assert row["gain_last"] == pytest.approx(-10.0)
    assert row["seeds_vs_fixed"] == "0"
    assert row["gain_best_vs_fixed"] == pytest.approx(4.0)  # epoch 1: 89 against 85
    assert row["gain_last_vs_fixed"] == pytest.approx(-4.0)  # epoch 2: 71 against 75
    assert row["gain_best_vs_fixed_std"] == ""  # one seed (0) on the same episodes
