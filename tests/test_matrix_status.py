"""The matrix's done and missing trials, and their measured cost."""

import csv
import json

from regq_agent.experiments import matrix_status as ms
from regq_agent.run import main


def _trial(results, reference, control, seed, folder, timings=None, epochs_tested=5,
           tracks=ms.TRACKS, machine="AMD EPYC", wall_s=None):
    dest = results / f"{reference}-{control}" / f"seed{seed}" / folder
    dest.mkdir(parents=True)
    for track in tracks:
        record = {"machine": machine} if wall_s is None else {"machine": machine,
                                                               "wall_s": wall_s}
        (dest / ms.evaluation_name(track)).write_text(json.dumps(record))
    if timings is not None:
        (dest / "summary.json").write_text(json.dumps({"epochs_tested": epochs_tested,
                                                       "timings_s": timings}))


PLAN = (ms.Cell("novice", "steer_pedals", ("pretrained", "dagger", "sb3_sac")),
        ms.Cell("bot", "steer", ("pretrained", "dagger")))


def test_done_and_missing_trials_with_the_median_cost_of_their_method(tmp_path):
    results = tmp_path / "bench"
    pre = {"features": 600.0, "pretrain": 300.0, "epochs": 0.0}
    for seed in (0, 1, 2):
        _trial(results, "novice", "steer_pedals", seed, "pretrained", pre)
    for seed, minutes in ((0, 10), (1, 30)):
        _trial(results, "novice", "steer_pedals", seed, "peer_dagger",
               {"features": 1e6, "pretrain": 1e6, "epochs": 60.0 * minutes})
    # seed 2's DAgger stopped before its last epoch, and lacks one track: not done
    _trial(results, "novice", "steer_pedals", 2, "peer_dagger", {"epochs": 1.0},
           epochs_tested=3, tracks=("default",))
    _trial(results, "novice", "steer_pedals", 0, "sac")  # SAC records no time
    rows = {(r["reference"], r["method"]): r for r in ms.cell_rows(results, PLAN, epochs=4)}
    pretrained = rows["novice", "pretrained"]
    assert (pretrained["seeds_done"], pretrained["seeds_missing"]) == ("0 1 2", "")
    assert pretrained["minutes_each"] == 15.0 and pretrained["missing_minutes"] == 0
    assert pretrained["machine"] == "AMD EPYC"
    dagger = rows["novice", "dagger"]
    assert (dagger["seeds_done"], dagger["seeds_missing"]) == ("0 1", "2")
    assert dagger["minutes_each"] == 20.0 and dagger["missing_minutes"] == 20.0
    sac = rows["novice", "sb3_sac"]
    assert (sac["seeds_done"], sac["minutes_each"], sac["missing_minutes"]) == ("0", "", "")
    assert dagger["eval_minutes_each"] == ""  # these evaluations record no wall_s
    # another control's row borrows the method's cost from the control that has one
    assert rows["bot", "dagger"]["missing_minutes"] == 60.0
    assert rows["bot", "pretrained"]["missing_minutes"] == 45.0
    text = ms.format_rows(list(rows.values()))
    # 1 DAgger + 2 SAC + 3 + 3 on the bot row; 20 + 60 + 45 timed minutes
    assert text.splitlines()[-1] == ("9 trials missing: 2.1 core-hours of timed stages and "
                                     "evaluations, and untimed: novice/sb3_sac")


def test_the_sac_floor_and_the_evaluations_are_timed_where_their_files_record_it(tmp_path):
    results = tmp_path / "bench"
    # three tracks of 60 s each: 3 minutes of evaluation per trial
    _trial(results, "novice", "steer_pedals", 0, "sac", {"train": 1800.0}, wall_s=60.0)
    _trial(results, "novice", "steer_pedals", 1, "sac", {"train": 3000.0}, wall_s=120.0)
    _trial(results, "novice", "steer_pedals", 0, "peer_dagger", {"epochs": 600.0})
    # one track without wall_s: the trial's evaluations are untimed
    _trial(results, "novice", "steer_pedals", 1, "peer_dagger", {"epochs": 600.0},
           tracks=("default",), wall_s=30.0)
    dest = results / "novice-steer_pedals" / "seed1" / "peer_dagger"
    for track in ms.TRACKS[1:]:
        (dest / ms.evaluation_name(track)).write_text(json.dumps({"machine": "AMD EPYC"}))
    assert ms.evaluation_cost_s(results / "novice-steer_pedals" / "seed0" / "sac") == 180.0
    assert ms.evaluation_cost_s(dest) is None
    plan = (ms.Cell("novice", "steer_pedals", ("dagger", "sb3_sac")),)
    rows = {r["method"]: r for r in ms.cell_rows(results, plan, epochs=4)}
    sac = rows["sb3_sac"]
    assert (sac["minutes_each"], sac["eval_minutes_each"]) == (40.0, 4.5)
    assert sac["missing_minutes"] == 44.5  # seed 2: the medians of training and evaluation
    assert (rows["dagger"]["eval_minutes_each"], rows["dagger"]["missing_minutes"]) == ("", 10.0)


def test_the_trials_epoch_count_decides_done(tmp_path):
    results = tmp_path / "bench"
    _trial(results, "novice", "steer_pedals", 0, "peer_dagger", {"epochs": 60.0},
           epochs_tested=3)
    plan = (ms.Cell("novice", "steer_pedals", ("dagger",), seeds=(0,)),)
    assert ms.cell_rows(results, plan, epochs=2)[0]["seeds_done"] == "0"
    assert ms.cell_rows(results, plan, epochs=4)[0]["seeds_missing"] == "0"


def test_the_status_command_prints_the_plan_and_the_tables_write_it(tmp_path, capsys):
    results = tmp_path / "bench"
    _trial(results, "novice", "steer_pedals", 0, "pretrained",
           {"features": 60.0, "pretrain": 60.0})
    assert main(["matrix", "--status", "--results", str(results)]) == 0
    out = capsys.readouterr().out
    assert "novice    steer_pedals pretrained   0      1 2" in out
    assert main(["matrix", "--status", "--results", str(tmp_path / "none")]) == 2
    path = ms.write_cells(results, ms.cell_rows(results))
    with open(path) as f:
        table = list(csv.DictReader(f))
    assert path.name == "bench_cells.csv"
    assert [r["method"] for r in table[:2]] == ["pretrained", "dagger"]
    assert len(table) == sum(len(c.methods) for c in ms.PLANNED)
