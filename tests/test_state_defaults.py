"""``studies.state_defaults``: one method under two configs, paired per seed where the starts
match and as independent seeds (Welch) where every start differs, on hand-made evaluations."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from regq_agent.cli import UsageError
from studies.state_defaults import compare, main, trials, welch

BOT = [100.0, 200.0, 400.0]


def _trial(cell: Path, seed: int, pct: list[float], start: str, epochs_s: float = 600.0) -> None:
    run = cell / f"seed{seed}" / "peer_regq"
    run.mkdir(parents=True)
    ev = {"pretrained_sha256": start, "returns": {"actor": [p * b / 100 for p, b in
                                                            zip(pct, BOT, strict=True)],
                                                  "bot": BOT}}
    (run / "evaluation_default.json").write_text(json.dumps(ev))
    (run / "summary.json").write_text(json.dumps({"timings_s": {"epochs": epochs_s}}))


def test_seeds_sharing_their_start_pair_per_episode(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for seed, (pa, pb) in enumerate([([50, 60, 70], [55, 65, 75]), ([40, 40, 40], [42, 42, 42]),
                                     ([80, 70, 60], [83, 73, 63])]):
        _trial(a, seed, pa, f"s{seed}")
        _trial(b, seed, pb, f"s{seed}", epochs_s=1200.0)
    row = compare(trials(a, "regq"), trials(b, "regq"), "default", "batch 64", "batch 256")
    # per-seed differences 5, 2, 3 points: mean 3.33, SD 1.53
    assert row["b_minus_a"] == pytest.approx(3.3) and row["seed_sd"] == pytest.approx(1.5)
    assert row["t_lo"] < 3.3 < row["t_hi"] and row["starts"].startswith("same")
    assert (row["a_pct_bot"], row["b_pct_bot"]) == (56.7, 60.0)
    assert (row["a_epochs_min"], row["b_epochs_min"]) == ("10.0 10.0 10.0", "20.0 20.0 20.0")


def test_seeds_whose_starts_all_differ_are_independent_samples(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for seed, (pa, pb) in enumerate([(50, 60), (60, 50), (70, 80)]):
        _trial(a, seed, [pa] * 3, f"a{seed}")
        _trial(b, seed, [pb] * 3, f"b{seed}")
    row = compare(trials(a, "regq"), trials(b, "regq"), "default", "x", "y")
    assert row["starts"].startswith("differ") and row["b_minus_a"] == pytest.approx(3.3)
    w = welch(np.array([50.0, 60, 70]), np.array([60.0, 50, 80]))
    assert w["t_lo"] < 0 < w["t_hi"] and row["t_lo"] == pytest.approx(w["t_lo"], abs=0.05)


def test_mixed_starts_and_missing_files_are_refused(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    for seed in (0, 1):
        _trial(a, seed, [50] * 3, f"s{seed}")
        _trial(b, seed, [50] * 3, "s0")  # seed 1's starts differ, seed 0's match
    with pytest.raises(UsageError, match=r"seed 1: .* pair all seeds or none"):
        compare(trials(a, "regq"), trials(b, "regq"), "default", "a", "b")
    assert main(["--a", str(a), "--b", str(b), "--tracks", "technical",
                 "--out", str(tmp_path / "t.csv")]) == 2
    assert "evaluation_technical.json: missing" in capsys.readouterr().err
