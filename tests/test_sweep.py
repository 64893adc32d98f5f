"""The alpha sweep: shared pretraining, finished trials skipped, the Table III CSV."""

from __future__ import annotations

import csv

import pytest

from regq_agent.sweep import SWEEP_COLUMNS, pretrained_dir, sweep, trial_dir
from tests.test_greedy import TINY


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


def test_sb3_sac_baseline_runs_and_resumes(tmp_path):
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
    assert main([*args[:2], "60", *args[3:], "--resume"]) == 0
    with (out / "eval.csv").open() as f:
        assert [int(r["samples"]) for r in csv.DictReader(f)] == [20, 40, 60]
