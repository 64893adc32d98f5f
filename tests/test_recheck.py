"""``python -m studies.recheck``: committed driver rows against a new drive."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("rliable")

from regq_agent.racing.actors import drive_reference
from regq_agent.racing.config import to_dict
from regq_agent.racing.evaluate import estimates, evaluation_record
from regq_envs.racing.evaluation import evaluation_set
from studies.recheck import main, recheck
from tests.conftest import TINY

STEPS = 40
CFG = TINY.replace(reference="novice", control="steer_pedals", env_id="RegQRacing-v1")


@pytest.fixture(scope="module")
def records():
    """The novice's and the bot's records on a 2-episode set, driven once."""
    eval_set = evaluation_set(2)
    ref = drive_reference(CFG, eval_set, STEPS, None, "novice")
    bot = drive_reference(CFG, eval_set, STEPS, None, "bot")
    return {"actor": bot, "pretrained": None, "reference": ref, "bot": bot}


def _run(tmp_path, records, name: str, shift: float = 0.0) -> tuple:
    """A run folder with a config and an evaluation file whose actor is the bot; ``shift``
    moves the reference's return of episode 1."""
    eval_set = evaluation_set(2)
    ev = evaluation_record(CFG, records, eval_set, STEPS, None, 1, 50, 0, [], run=name,
                           method="dagger", stage="epochs", epoch=1, samples=30,
                           pretrained_from=None, actor_sha256="", pretrained_sha256=None)
    truth = ev["returns"]["reference"]
    ev["returns"]["reference"] = [truth[0], truth[1] + shift]
    run = tmp_path / name
    run.mkdir()
    (run / "config.json").write_text(json.dumps(to_dict(CFG)))
    (run / "evaluation_default.json").write_text(json.dumps(ev))
    return run / "evaluation_default.json", truth


def test_rows_that_differ_from_a_new_drive_are_found_and_fixed(tmp_path, records, capsys):
    good, truth = _run(tmp_path, records, "a")
    bad, _ = _run(tmp_path, records, "b", shift=123.0)
    assert recheck([tmp_path]) == [(bad, "reference", [1])]  # the bot's rows agree
    only_reference = [str(tmp_path), "--drivers", "reference"]
    assert main(only_reference) == 1  # found, not fixed
    assert main([*only_reference, "--fix"]) == 0
    fixed = json.loads(bad.read_text())
    assert fixed["returns"]["reference"] == truth
    returns = {k: np.array([v]) for k, v in fixed["returns"].items() if v is not None}
    assert fixed["stats"] == json.loads(json.dumps(estimates(returns, 0, 50)))
    assert "episodes changed: 1 (" in fixed["notes"][-1]
    assert json.loads(good.read_text())["notes"] == []  # the agreeing file is untouched
    assert recheck([tmp_path], drivers=["reference"]) == []
    assert "0 with rows that differ" in capsys.readouterr().out


def test_a_missing_path_is_one_line_and_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        from regq_agent.cli import run_command
        raise SystemExit(run_command(main, [str(tmp_path / "nope")]))
    assert exc.value.code == 2
    assert "no such file or folder" in capsys.readouterr().err


def test_the_tables_name_an_evaluation_whose_driver_rows_differ(capsys):
    from regq_agent.experiments.benchmark import warn_driver_disagreements

    def ev(run, ref, track="default"):
        return {"run": run, "reference": "novice", "control": "steer_pedals",
                "env_id": "RegQRacing-v1", "track": track, "steps": 30,
                "set": {"seeds": [1, 2], "start_progress": [0.0, 0.5]},
                "returns": {"reference": ref, "bot": [5.0, 6.0]}}

    same = [ev("a", [1.0, 2.0]), ev("b", [1.0, 2.0]), ev("c", [9.0, 9.0], track="technical")]
    assert warn_driver_disagreements(same) == []
    lines = warn_driver_disagreements([*same, ev("d", [1.0, 2.5])])
    assert len(lines) == 1 and lines[0].startswith("d (default): the novice rows differ from "
                                                   "a's on episodes [1]")
    assert lines[0] in capsys.readouterr().out
    # another CPU's float rounding (a relative 1e-10 here) is the same drive; 1e-4 is not
    assert warn_driver_disagreements([*same, ev("e", [1.0, 2.0 * (1 + 1e-10)])]) == []
    assert len(warn_driver_disagreements([*same, ev("f", [1.0 * (1 + 1e-4), 2.0])])) == 1
