"""benchmarks/main_job.py: the main job's wall-clock and peak memory, measured on a child."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _main_job():
    sys.path.insert(0, str(ROOT / "benchmarks"))  # the script imports its folder's common.py
    try:
        path = ROOT / "benchmarks" / "main_job.py"
        spec = importlib.util.spec_from_file_location("main_job", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    return module


def test_measure_reports_the_childs_peak_memory_wall_clock_and_exit_code():
    job = _main_job()
    # 300 MiB touched, then 0.5 s asleep: the peak RSS is the child's, not this process's
    code = "import time; b = bytearray(300 * 2**20); time.sleep(0.5); raise SystemExit(3)"
    out = job.measure([sys.executable, "-c", code], sample_s=0.1)
    assert out["exit_code"] == 3
    assert 300 <= out["peak_rss_mib"] < 600
    assert 0.5 <= out["wall_s"] < 30
    assert out["user_s"] + out["system_s"] > 0
    assert 0 <= out["load_1min_mean"] <= out["load_1min_max"]


def test_a_folder_that_holds_a_run_is_refused(tmp_path, capsys):
    (tmp_path / "config.json").write_text("{}")
    with pytest.raises(SystemExit) as err:
        _main_job().main(["--out", str(tmp_path)])
    assert err.value.code == 2
    assert "holds a run already" in capsys.readouterr().err


@pytest.mark.parametrize(("model", "name"), [
    ("Intel(R) Xeon(R) Processor", "main_job_xeon"), ("AMD EPYC 7B13", "main_job_amd_epyc"),
    ("Apple M2", "main_job")])
def test_the_results_file_is_named_by_the_cpu(monkeypatch, model, name):
    job = _main_job()
    monkeypatch.setattr(job, "cpu_model", lambda: model)
    assert job.default_name() == name


def test_main_writes_the_jobs_figures_and_its_stage_timings(tmp_path, monkeypatch):
    job = _main_job()
    out = tmp_path / "run"
    seen = []

    def fake_measure(argv, sample_s):
        seen.append(argv)
        out.mkdir()
        (out / "summary.json").write_text('{"timings_s": {"features": 300.7, "epochs": 5049.1}}')
        return {"exit_code": 0, "wall_s": 5550.0, "peak_rss_mib": 1704.3, "user_s": 10074.8,
                "system_s": 76.5, "load_1min_mean": 2.1, "load_1min_max": 2.6}

    monkeypatch.setattr(job, "measure", fake_measure)
    monkeypatch.setattr(sys.modules["common"], "RESULTS", tmp_path / "results")
    assert job.main(["--out", str(out), "--name", "t", "--", "--preset", "smoke"]) == 0
    assert seen[0][1:] == ["-m", "regq_agent.run", "racing", "--out", str(out), "--preset",
                           "smoke"]
    data = json.loads((tmp_path / "results" / "t.json").read_text())
    assert data["job"] == f"python -m regq_agent.run racing --out {out} --preset smoke"
    assert data["figures"]["wall_min"] == 92.5
    assert data["figures"]["peak_rss_mib"] == 1704.3
    assert data["figures"]["stage_epochs_s"] == 5049.1


def test_a_failed_job_writes_nothing(tmp_path, monkeypatch):
    job = _main_job()
    monkeypatch.setattr(job, "measure", lambda argv, sample_s: {"exit_code": 2})
    monkeypatch.setattr(sys.modules["common"], "RESULTS", tmp_path / "results")
    assert job.main(["--out", str(tmp_path / "run")]) == 1
    assert not (tmp_path / "results").exists()
