"""The default paths a newcomer takes run on the benchmark's env, v1, and print no warning.

Gymnasium warns "The environment RegQRacing-v0 is out of date" on every ``gym.make`` of v0;
none of these paths may make v0: the main job's preset, the smoke run, ``regq-play`` and the
README's snippets (tests/test_readme.py runs those).
"""

from __future__ import annotations

import json
import re
import warnings
from pathlib import Path

import pytest

from regq_agent.racing.config import RacingConfig
from regq_agent.racing.presets import DEFAULT_PRESET, PRESETS
from regq_agent.run import main
from regq_envs.registration import RACING_ID, RACING_V1_ID

#: The presets of the committed v0 results (the paper's task); every other preset is on v1.
V0_PRESETS = {"paper", "cpu", "cpu_paper"}

#: The smoke preset at test size (the README's first look, with fewer and shorter episodes).
SMOKE_ARGS = ["--preset", "smoke", "--image-size", "32", "--feature-input-size", "32",
              "--feature-dim", "16", "--dataset-size", "40", "--l-testing-episodes", "12",
              "--epochs", "1", "--n-gd-update-critic", "3", "--n-gd-update-actor", "3",
              "--pretrain-steps", "3", "--actor-hidden", "8", "--critic-hidden", "8",
              "--no-report-videos"]


def _out_of_date(caught: list[warnings.WarningMessage]) -> list[str]:
    return [str(w.message) for w in caught if "out of date" in str(w.message)]


def test_the_main_job_and_the_smoke_preset_are_on_v1_and_only_the_v0_results_presets_on_v0():
    assert RacingConfig().env_id == RACING_V1_ID
    assert PRESETS[DEFAULT_PRESET].env_id == RACING_V1_ID
    for name, cfg in PRESETS.items():
        assert cfg.env_id == (RACING_ID if name in V0_PRESETS else RACING_V1_ID), name
    main_job = PRESETS[DEFAULT_PRESET]
    assert main_job.eval_episodes == 10 and main_job.epochs == 3
    # the main job is the cpu preset's method: only the env, the epochs and the evaluation differ
    assert main_job.replace(env_id=RACING_ID, epochs=10, eval_episodes=0,
                            preset="cpu") == PRESETS["cpu"]


def test_the_smoke_run_makes_no_v0_and_ends_with_the_evaluation_set(tmp_path: Path, capsys):
    out = tmp_path / "smoke"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main([*SMOKE_ARGS, "--out", str(out)]) == 0
    assert _out_of_date(caught) == []
    assert json.loads((out / "config.json").read_text())["env_id"] == RACING_V1_ID
    evaluation = json.loads((out / "evaluation.json").read_text())
    assert evaluation["env_id"] == RACING_V1_ID and len(evaluation["returns"]["actor"]) == 2
    assert evaluation["returns"]["pretrained"] is not None
    printed = capsys.readouterr().out
    assert "evaluation set (2 episodes" in printed and "not over seeds" in printed
    assert "final actor, % of the bot" in printed and "pretrained actor, % of the bot" in printed
    undocumented = {p.name for p in out.iterdir()} - documented_run_files()
    assert not undocumented, f"docs/getting-started.md's run folder table misses {undocumented}"


def documented_run_files() -> set[str]:
    """The names in the first column of getting-started's table of a racing run folder."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "getting-started.md").read_text()
    table = text.split("## Where results land", 1)[1].split("\n\n", 2)[1]
    names = set()
    for row in table.splitlines()[2:]:
        names |= {n.rstrip("/") for n in re.findall(r"`([^`]+)`", row.split("|")[1])}
    return names


def test_regq_play_makes_no_v0(tmp_path: Path):
    from regq_envs.play import main as play

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert play(["--steps", "5", "--no-video", "--out", str(tmp_path)]) == 0
    assert _out_of_date(caught) == []


def test_v0_still_warns_so_the_checks_above_can_fail():
    import gymnasium as gym

    import regq_envs  # noqa: F401  (registers the ids)

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym.make(RACING_ID).close()
    assert _out_of_date(caught)


@pytest.mark.parametrize("flag, value", [("--seed", "-1"), ("--eval-episodes", "-2")])
def test_a_negative_seed_or_count_is_refused_before_any_folder_is_made(tmp_path, capsys, flag,
                                                                         value):
    out = tmp_path / "run"
    assert main(["--preset", "smoke", flag, value, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("regq: error:") and ">= 0" in err[0]
    assert not out.exists()
