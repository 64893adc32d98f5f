"""Every benchmark script and results command starts (imports resolve, flags parse): ``--help``
exits 0. ``results/`` holds data and plots only; its commands live in ``regq_agent.experiments``."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPTS = sorted(s for s in ROOT.glob("benchmarks/*.py") if s.name != "common.py")
#: the commands that regenerate results/ (``python -m regq_agent.experiments.<name>``); the
#: one-off studies' commands (``python -m studies.<name>``) are started by tests/test_imports.py
RESULTS_COMMANDS = ["tables"]
COMMANDS = [[str(s)] for s in SCRIPTS] + [["-m", f"regq_agent.experiments.{name}"]
                                         for name in RESULTS_COMMANDS]


def test_the_scripts_are_found():
    assert {"bench_ddpg.py", "report.py"} <= {s.name for s in SCRIPTS}


def test_results_holds_no_scripts():
    assert sorted(p.name for p in (ROOT / "results").rglob("*.py")) == []


@pytest.mark.parametrize("command", COMMANDS, ids=[Path(c[-1]).name for c in COMMANDS])
def test_script_help_exits_zero(command: list[str]):
    done = subprocess.run([sys.executable, *command, "--help"], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert "usage" in done.stdout.lower()
