"""regq_agent.experiments.benchmark: the benchmark's tables from synthetic evaluation files."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rliable")

from regq_agent.cli import UsageError
from regq_agent.experiments.benchmark import (
    COLUMNS,
    benchmark_rows,
    main,
    read_evaluations,
    summary_rows,
)

BOT = [1000.0, 800.0, 500.0, 1250.0]
REPS = 100


def _write(root, seed, method, actor, pretrained=None, reference=None, epoch=4, start=None):
    run = root / f"seed{seed}" / (method if method == "pretrained" else f"peer_{method}")
    run.mkdir(parents=True)
    ev = {"format": 1, "run": str(run), "reference": "bot", "control": "steer",
          "method": method, "seed": seed, "epoch": epoch, "samples": epoch * 15_000,
          "track": "default", "steps": 3000,
          "set": {"episodes": 4, "seed": 10_000, "seeds": [10_000, 10_001, 10_002, 10_003],
                  "start_progress": [0.0, 0.25, 0.5, 0.75]},
          "returns": {"actor": list(actor), "pretrained": pretrained,
                      "reference": list(reference or BOT), "bot": BOT}}
    if start is not None:  # the start's sha256: a pretrained row's own actor, else its start
        ev["pretrained_sha256"] = start
        ev["actor_sha256"] = start if method == "pretrained" else "e" * 64
    (run / "evaluation.json").write_text(json.dumps(ev))
    return run


def _points(points):
    """Returns that are ``points`` % of the bot on every episode."""
    return [p / 100 * b for p, b in zip(points, BOT, strict=True)]


@pytest.fixture
def bench(tmp_path):
    """regq and DAgger on seeds 0 and 1: regq drives 2 points of the bot above DAgger on every
    episode, and 3 + seed points above its pretrained actor; DAgger keeps no pretrained actor."""
    for seed in (0, 1):
        dagger = _points([90.0, 80.0, 95.0, 85.0])
        regq = _points([92.0, 82.0, 97.0, 87.0])
        pre = _points([89.0 - seed, 79.0 - seed, 94.0 - seed, 84.0 - seed])
        _write(tmp_path, seed, "dagger", dagger)
        _write(tmp_path, seed, "regq", regq, pretrained=pre)
    return tmp_path


def test_each_runs_row_pairs_it_with_its_pretrained_actor_and_its_seeds_dagger(bench):
    rows = benchmark_rows(read_evaluations([bench]), reps=REPS)
    assert [(r["method"], r["seed"]) for r in rows] == [("dagger", 0), ("dagger", 1),
                                                        ("regq", 0), ("regq", 1)]
    regq0 = rows[2]
    assert regq0["gain_vs_dagger"] == pytest.approx(2.0)
    # one seed: its means over its episodes, and no interval over seeds
    assert regq0["gain_vs_dagger_lo"] is regq0["gain_vs_dagger_t_hi"] is None
    assert regq0["gain_vs_reference_lo"] is regq0["gain_vs_dagger_seed_sd"] is None
    assert regq0["seeds"] == 1 and regq0["interval"] == "one seed: no interval"
    assert regq0["gain_vs_pretrained"] == pytest.approx(3.0)
    assert rows[3]["gain_vs_pretrained"] == pytest.approx(4.0)
    # 82 87 92 97 % of the bot: one seed's mean over its episodes
    assert regq0["pct_bot"] == pytest.approx((82 + 87 + 92 + 97) / 4)
    assert regq0["pct_reference"] == regq0["pct_bot"]  # the reference is the bot
    # 92 82 97 87 % against the reference's 100 on every episode: -8 -18 -3 -13, mean -10.5
    assert regq0["gain_vs_reference"] == pytest.approx(-10.5)
    assert regq0["mean_return"] == pytest.approx(np.mean(_points([92, 82, 97, 87])), abs=0.01)
    assert (regq0["epoch"], regq0["samples"], regq0["track"]) == (4, 60_000, "default")
    dagger0 = rows[0]
    assert dagger0["gain_vs_pretrained"] is None and dagger0["gain_vs_dagger"] is None


def test_the_summary_row_of_a_config_is_over_its_seeds(bench):
    rows = {r["method"]: r for r in summary_rows(read_evaluations([bench]), reps=REPS)}
    assert set(rows) == {"dagger", "regq"} and rows["regq"]["seed"] == "0 1"
    assert rows["regq"]["gain_vs_dagger"] == rows["regq"]["gain_vs_dagger_hi"] == 2.0
    # 3 points on seed 0, 4 on seed 1: the mean of the seeds' means is 3.5; a resample of
    # whole seeds stays within [3, 4]; the t-interval of 2 seeds is 12.7 SDs / sqrt(2) wide
    g = rows["regq"]
    assert g["gain_vs_pretrained"] == pytest.approx(3.5) and g["seeds"] == 2
    assert 3.0 <= g["gain_vs_pretrained_lo"] <= 3.5 <= g["gain_vs_pretrained_hi"] <= 4.0
    sd = np.std([3.0, 4.0], ddof=1)
    assert g["gain_vs_pretrained_seed_sd"] == pytest.approx(sd, abs=1e-3)
    half = 12.7062 * sd / np.sqrt(2)
    assert (g["gain_vs_pretrained_t_lo"], g["gain_vs_pretrained_t_hi"]) == pytest.approx(
        (3.5 - half, 3.5 + half), abs=1e-3)
    assert g["gain_vs_pretrained_detectable"] > half  # 80% power needs more than the CI
    assert g["interval"] == "2 seeds: mean; whole-seed bootstrap, t beside"


def test_a_seed_without_its_dagger_run_leaves_that_comparison_empty(bench, tmp_path):
    _write(bench, 2, "regq", _points([92.0, 82.0, 97.0, 87.0]))
    evals = read_evaluations([bench])
    row = next(r for r in benchmark_rows(evals, reps=REPS) if r["seed"] == 2)
    assert row["gain_vs_dagger"] is None and row["gain_vs_pretrained"] is None
    summary = next(r for r in summary_rows(evals, reps=REPS) if r["method"] == "regq")
    assert summary["seed"] == "0 1 2" and summary["gain_vs_dagger"] is None


def test_the_command_writes_both_tables_with_the_benchmark_columns(bench, tmp_path, capsys):
    table = tmp_path / "tables" / "bench.csv"
    assert main([str(bench), "--table", str(table), "--reps", str(REPS)]) == 0
    with table.open() as f:
        reader = csv.DictReader(f)
        assert tuple(reader.fieldnames) == COLUMNS
        rows = list(reader)
    assert len(rows) == 4 and rows[0]["gain_vs_pretrained"] == ""  # DAgger keeps none
    summary = (tmp_path / "tables" / "bench_summary.csv").read_text().splitlines()
    assert len(summary) == 3 and "4 evaluations" in capsys.readouterr().out


def test_folders_without_evaluations_and_foreign_files_are_refused(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match=r"no evaluation\.json"):
        read_evaluations([tmp_path / "empty"])
    with pytest.raises(FileNotFoundError, match="no such file or folder"):
        read_evaluations([tmp_path / "nothing"])
    bad = tmp_path / "evaluation.json"
    bad.write_text(json.dumps({"run": "x"}))
    with pytest.raises(UsageError, match="not an evaluation file"):
        read_evaluations([bad])


def test_a_seed_evaluated_twice_in_one_group_is_refused(bench, tmp_path):
    other = tmp_path / "again"
    _write(other, 0, "regq", _points([92.0, 82.0, 97.0, 87.0]))
    with pytest.raises(UsageError, match="appear more than once"):
        summary_rows(read_evaluations([bench, other]), reps=REPS)


A, B, C = "a" * 64, "b" * 64, "c" * 64


def _started(tmp_path, regq_start):
    """Seed 0's committed start A (its pretrained row), DAgger from A, regq from
    ``regq_start``."""
    _write(tmp_path, 0, "pretrained", _points([89.0, 79.0, 94.0, 84.0]), start=A)
    _write(tmp_path, 0, "dagger", _points([90.0, 80.0, 95.0, 85.0]),
           pretrained=_points([89.0, 79.0, 94.0, 84.0]), start=A)
    _write(tmp_path, 0, "regq", _points([92.0, 82.0, 97.0, 87.0]),
           pretrained=_points([88.0, 78.0, 93.0, 83.0]), start=regq_start)
    return read_evaluations([tmp_path])


def test_trials_from_the_seeds_committed_start_are_paired_and_say_so(tmp_path):
    rows = {r["method"]: r for r in benchmark_rows(_started(tmp_path, A), reps=REPS)}
    assert rows["regq"]["start_matches"] == "yes" and rows["regq"]["start_sha256"] == A[:12]
    assert rows["regq"]["gain_vs_dagger"] == pytest.approx(2.0)
    assert rows["pretrained"]["gain_vs_dagger"] == pytest.approx(-1.0)


def test_a_table_refuses_to_pair_trials_whose_starts_differ_naming_both_hashes(tmp_path):
    evals = _started(tmp_path, B)
    with pytest.raises(UsageError, match=f"its start {B} is not seed 0's committed start {A}"):
        benchmark_rows(evals, reps=REPS)
    # the committed start agrees, but the DAgger partner started elsewhere: not paired
    for e in evals:
        if e["method"] == "dagger":
            e["pretrained_sha256"] = C
    with pytest.raises(UsageError, match=f"started from different pretrained actors, {A} and "
                                         f"{C}|its start {C}"):
        summary_rows(evals, reps=REPS)


def test_a_known_re_made_start_is_marked_and_left_unpaired_not_silently_paired(tmp_path):
    evals = _started(tmp_path, B)
    remade = {B: "seed 0's pretraining made again on another machine"}
    rows = {r["method"]: r for r in benchmark_rows(evals, reps=REPS, remade=remade)}
    regq = rows["regq"]
    assert regq["start_matches"] == "no: seed 0" and regq["start_sha256"] == B[:12]
    assert regq["gain_vs_dagger"] is None  # DAgger started from A
    assert regq["gain_vs_pretrained"] == pytest.approx(4.0)  # over its own start, same file
    summary = {r["method"]: r for r in summary_rows(evals, reps=REPS, remade=remade)}
    assert summary["regq"]["start_matches"] == "no: seed 0"
    assert summary["dagger"]["start_matches"] == "yes"


def test_the_remade_starts_file_is_read_and_a_foreign_one_refused(tmp_path):
    from regq_agent.experiments.benchmark import load_remade_starts

    path = tmp_path / "remade_starts.json"
    assert load_remade_starts(path) == {}
    path.write_text(json.dumps({"remade_starts": {B: "re-made"}}))
    assert load_remade_starts(path) == {B: "re-made"}
    path.write_text(json.dumps({"remade_starts": {"b": "short"}}))
    with pytest.raises(UsageError, match="64-hex-digit"):
        load_remade_starts(path)


RESULTS = Path(__file__).resolve().parents[1] / "results" / "racing_benchmark"


def test_the_committed_pixel_trials_from_re_made_starts_are_marked_and_left_unpaired():
    from regq_agent.experiments.benchmark import REMADE_STARTS_FILE, load_remade_starts

    evals = read_evaluations([RESULTS])
    with pytest.raises(UsageError, match=r"its start [0-9a-f]{64} is not seed \d's committed "
                                         r"start [0-9a-f]{64}"):
        benchmark_rows(evals, reps=1)  # without the list of re-made starts: refused
    remade = load_remade_starts(RESULTS / REMADE_STARTS_FILE)
    rows = benchmark_rows(evals, reps=1, remade=remade)
    marked = {(r["reference"], r["seed"], r["method"]) for r in rows
              if r["start_matches"].startswith("no")}
    # the novice-row trials, seeds 0-2
    assert {("novice", s, m) for s in (0, 1, 2) for m in ("td3bc", "qfilter", "ibrl")} <= marked
    for r in rows:
        if r["method"] in ("sb3_sac", "pretrained") or r["reference"] == "bot":
            continue
        if r["method"] != "dagger":  # paired with DAgger exactly where their starts match
            assert (r["gain_vs_dagger"] is None) == (r["start_matches"] != "yes"), r
        assert r["gain_vs_pretrained"] is not None  # over its own start: always kept
