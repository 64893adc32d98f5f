"""The benchmark matrix: trials per reference, evaluations per track, tables with CIs."""

import csv
import json
import shutil

import pytest

from regq_agent.cli import UsageError
from regq_agent.experiments import matrix as mx
from regq_agent.experiments import matrix_curves as mc
from regq_agent.racing import evaluate
from regq_agent.run import main
from tests.conftest import TINY


def test_bad_matrix_arguments_are_one_line_errors(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["matrix", "--references", "expert"])
    assert exc.value.code == 2
    assert "expert" in capsys.readouterr().err
    assert main(["matrix", "--tables-only", "--results", "/nonexistent/x"]) == 2
    assert "no such folder" in capsys.readouterr().err


@pytest.mark.slow
def test_a_tiny_matrix_runs_evaluates_copies_and_tabulates_then_skips_what_is_done(
        tmp_path, monkeypatch):
    base = TINY.replace(epochs=1)
    out, results = tmp_path / "runs", tmp_path / "results" / "bench"
    rows = mx.matrix(base, ["novice"], "steer_pedals", ["pretrained", "dagger", "regq"], [0],
                     out, results,
                     tracks=(), episodes=2, eval_steps=15, reps=50)
    cell = results / "novice-steer_pedals" / "seed0"
    for trial in ("pretrained", "peer_dagger", "peer_regq"):
        assert (cell / trial / "evaluation_default.json").exists()
        assert not (cell / trial / "checkpoint.pt").exists()  # small files only
    assert (cell / "peer_regq" / "metrics.csv").exists()
    methods = {r["method"] for r in rows}
    assert methods == {"pretrained", "dagger", "regq"}
    with open(results.with_suffix(".csv")) as f:
        table = list(csv.DictReader(f))
    regq = next(r for r in table if r["method"] == "regq")
    assert regq["reference"] == "novice" and regq["control"] == "steer_pedals"
    assert regq["gain_vs_pretrained"] != "" and regq["gain_vs_dagger"] != ""
    # one seed is one value: no interval over seeds, and the row says so
    assert regq["interval"] == "one seed: no interval"
    assert regq["gain_vs_dagger_lo"] == regq["gain_vs_dagger_hi"] == ""
    assert results.with_name("bench_novice-steer_pedals.png").exists()

    # a second call trains and drives nothing: every trial and evaluation is done
    def refuse(*args, **kwargs):
        raise AssertionError("a finished trial or evaluation ran again")

    with monkeypatch.context() as m:
        m.setattr("regq_agent.racing.evaluate.evaluate_run", refuse)
        m.setattr("regq_agent.racing.greedy.train", refuse)
        again = mx.matrix(base, ["novice"], "steer_pedals", ["dagger", "regq"], [0], out,
                          results, tracks=(), episodes=2, eval_steps=15, reps=50)
        assert [r["pct_bot"] for r in again] == [r["pct_bot"] for r in rows]
        # nor on a new machine: the committed small files are enough, with no run folders
        saved = tmp_path / "saved_start"
        shutil.copytree(out / "novice-steer_pedals" / "seed0" / "pretrained", saved)
        shutil.rmtree(out)
        mx.matrix(base, ["novice"], "steer_pedals", ["dagger", "regq"], [0], out, results,
                  tracks=(), episodes=2, eval_steps=15, reps=50)
        assert not (out / "novice-steer_pedals" / "seed0" / "pretrained").exists()

    # one trial lost on a new machine: the seed's start is committed but its checkpoint is
    # not here, and the runner does not make it again
    before = (cell / "pretrained" / "evaluation_default.json").read_text()
    start = json.loads(before)["actor_sha256"]
    assert json.loads((cell / "pretrained" / "start.json").read_text())["sha256"] == start
    shutil.rmtree(cell / "peer_regq")
    with monkeypatch.context() as m:
        m.setattr("regq_agent.racing.greedy.train", refuse)
        with pytest.raises(UsageError, match=f"start {start} exists, but its checkpoint"):
            mx.matrix(base, ["novice"], "steer_pedals", ["regq"], [0], out, results,
                      tracks=(), episodes=2, eval_steps=15, reps=50)

    # with the start's folder restored the trial runs from it, and only regq trains and drives
    shutil.copytree(saved, out / "novice-steer_pedals" / "seed0" / "pretrained")
    driven: list[str | None] = []
    real = evaluate.evaluate_run

    def counting(run, *args, **kwargs):
        driven.append(kwargs.get("method"))
        return real(run, *args, **kwargs)

    monkeypatch.setattr("regq_agent.racing.evaluate.evaluate_run", counting)
    third = mx.matrix(base, ["novice"], "steer_pedals", ["dagger", "regq"], [0], out, results,
                      tracks=(), episodes=2, eval_steps=15, reps=50)
    assert driven == ["regq"]
    assert (cell / "pretrained" / "evaluation_default.json").read_text() == before
    new = json.loads((cell / "peer_regq" / "evaluation_default.json").read_text())
    assert new["pretrained_sha256"] == start
    assert [r["pct_bot"] for r in third] == [r["pct_bot"] for r in rows]

    # a checkpoint of another actor than the committed start is refused, naming both
    committed = json.loads(before)
    committed["actor_sha256"] = "f" * 64
    (cell / "pretrained" / "evaluation_default.json").write_text(json.dumps(committed))
    (cell / "pretrained" / "start.json").unlink()
    shutil.rmtree(cell / "peer_regq")
    with pytest.raises(UsageError, match=f"is {start}, but seed 0's committed start .* is "
                                         f"{'f' * 64}"):
        mx.matrix(base, ["novice"], "steer_pedals", ["regq"], [0], out, results,
                  tracks=(), episodes=2, eval_steps=15, reps=50)


def test_a_committed_start_without_its_checkpoint_is_not_made_again(tmp_path, monkeypatch):
    dest = tmp_path / "results" / "novice-steer_pedals"
    (dest / "seed0" / "pretrained").mkdir(parents=True)
    (dest / "seed0" / "pretrained" / "evaluation_default.json").write_text(
        json.dumps({"actor_sha256": "a" * 64}))
    monkeypatch.setattr("regq_agent.experiments.sweep.run_pretrained",
                        lambda *a, **k: pytest.fail("a committed start was made again"))
    cell = tmp_path / "runs" / "novice-steer_pedals"
    with pytest.raises(UsageError, match=f"seed 0's start {'a' * 64} exists, but its "
                                         "checkpoint is not in"):
        mx._pretrained_stage(TINY.replace(seed=0), cell, ("default",), 2, 0, 15, dest)
    # two starts committed for one seed: refused, both named
    (dest / "seed0" / "pretrained" / "start.json").write_text(json.dumps({"sha256": "b" * 64}))
    with pytest.raises(UsageError, match=f"{'a' * 64}, {'b' * 64}"):
        mx.committed_start(dest / "seed0" / "pretrained")


def test_a_state_start_is_committed_and_reused_on_a_new_machine(tmp_path, monkeypatch):
    cfg = TINY.replace(seed=0, obs="state", epochs=1, eval_episodes=0)
    dest = tmp_path / "results" / "novice-steer_pedals-state"
    first = tmp_path / "runs" / "novice-steer_pedals-state"
    sha = mx._pretrained_stage(cfg, first, ("default",), 1, 0, 15, dest)
    committed = dest / "seed0" / "pretrained" / mx.STATE_START_FILE
    assert committed.stat().st_size < 2_000_000  # small enough to commit
    monkeypatch.setattr("regq_agent.racing.greedy.train",
                        lambda *a, **k: pytest.fail("a committed start was made again"))
    fresh = tmp_path / "new_machine" / "novice-steer_pedals-state"  # no runs folder
    assert mx._pretrained_stage(cfg, fresh, ("default",), 1, 0, 15, dest) == sha


@pytest.mark.slow
def test_the_sac_floor_trains_on_the_trials_env_and_is_evaluated_beside_them(tmp_path):
    pytest.importorskip("stable_baselines3")
    base = TINY.replace(epochs=1, image_size=40)  # SB3's NatureCNN needs 36 px at least
    out, results = tmp_path / "runs", tmp_path / "results" / "bench"
    rows = mx.matrix(base, ["novice"], "steer_pedals", ["dagger", "sb3_sac"], [0], out, results,
                     tracks=(), episodes=2, eval_steps=15, reps=50)
    sac = results / "novice-steer_pedals" / "seed0" / "sac"
    ev = json.loads((sac / "evaluation_default.json").read_text())
    assert (ev["method"], ev["env_id"], ev["control"], ev["reference"]) == (
        "sb3_sac", "RegQRacing-v1", "steer_pedals", "novice")
    assert ev["returns"]["pretrained"] is None and len(ev["returns"]["actor"]) == 2
    assert ev["samples"] == base.epochs * base.n_testing_episodes * base.l_testing_episodes
    assert (sac / "eval.csv").exists() and not (sac / "model.zip").exists()
    assert ev["wall_s"] > 0
    assert json.loads((sac / "summary.json").read_text())["timings_s"]["train"] > 0
    row = next(r for r in rows if r["method"] == "sb3_sac")
    assert row.get("gain_vs_pretrained") is None and row["gain_vs_dagger"] is not None


def test_the_plot_draws_the_sac_floor_per_sample_count_over_seeds(tmp_path):
    cell = tmp_path / "novice-steer_pedals"
    for seed, pcts in ((0, {5: [10.0, 20.0], 10: [30.0, 40.0]}), (1, {5: [12.0, 22.0]})):
        path = cell / f"seed{seed}" / "sac" / "eval.csv"
        path.parent.mkdir(parents=True)
        with path.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["samples", "episode", "seed", "total_reward", "pct_of_bot"])
            for samples, values in pcts.items():
                for k, v in enumerate(values):
                    w.writerow([samples, k, seed, v, v])
    curves = mc._sac_curves(cell)
    assert curves == {"SB3 SAC (from scratch)": {5: [[10.0, 20.0], [12.0, 22.0]],
                                             10: [[30.0, 40.0]]}}
    assert mc._sac_curves(tmp_path / "empty") == {}
    png = tmp_path / "plot.png"
    assert mc.plot_reference(cell, png, reps=50) == png and png.stat().st_size > 0


def test_the_curves_yardstick_is_the_default_bot_on_the_trials_own_protocol(tmp_path,
                                                                             monkeypatch):
    from regq_agent.racing.data import run_bot_episodes

    cfg = TINY.replace(reference="novice", control="steer_pedals", env_id="RegQRacing-v1",
                       n_bot_episodes=2)
    mean = mc.default_bot_mean(cfg, tmp_path)
    bot = run_bot_episodes(cfg.replace(reference="bot"))
    novice = run_bot_episodes(cfg)  # the trial's own baseline: its reference's
    assert mean == pytest.approx(sum(r.total_reward for r in bot) / 2)
    assert mean != pytest.approx(sum(r.total_reward for r in novice) / 2)
    cached = json.loads((tmp_path / mc.DEFAULT_BOT_FILE).read_text())
    assert cached["protocol"]["seeds"] == [r.seed for r in bot]

    def refuse(*args, **kwargs):
        raise AssertionError("the cached baseline was driven again")

    with monkeypatch.context() as m:
        m.setattr("regq_agent.racing.data.run_bot_episodes", refuse)
        assert mc.default_bot_mean(cfg, tmp_path) == mean
    # another protocol (a longer episode) is driven again
    assert mc.default_bot_mean(cfg.replace(l_testing_episodes=20), tmp_path) != mean


def test_the_reference_line_on_the_curves_protocol_is_its_baseline_round(tmp_path, monkeypatch):
    cell = tmp_path / "novice-steer_pedals"
    bot_means = {}
    for seed, novice, bot in ((0, [60.0, 80.0], 100.0), (1, [90.0, 90.0], 120.0)):
        run = cell / f"seed{seed}" / "peer_dagger"
        run.mkdir(parents=True)
        (run / "config.json").write_text(json.dumps(TINY.replace(seed=seed).to_dict()))
        with (run / "metrics.csv").open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["epoch", "episode", "seed", "total_reward", "steps", "recoveries", "laps"])
            for k, r in enumerate(novice):
                w.writerow([-1, k, k, r, 10, 0, 0])
            w.writerow([0, 0, 5, 1.0, 10, 0, 0])  # a test round, not the baseline
        bot_means[run.parent] = bot
    monkeypatch.setattr(mc, "default_bot_mean", lambda cfg, seed_dir: bot_means[seed_dir])
    # seed 0: 70 of 100; seed 1: 90 of 120
    assert mc.reference_on_tests(cell) == pytest.approx([70.0, 75.0])
    assert mc.reference_on_tests(tmp_path / "empty") == []


def test_a_trial_from_a_re_made_start_is_named_on_the_curves(tmp_path, monkeypatch):
    cell = tmp_path / "novice-steer_pedals"
    for seed, start in ((0, "aaa"), (1, "bbb")):  # seed 1's trial started from another actor
        pre, run = cell / f"seed{seed}" / "pretrained", cell / f"seed{seed}" / "peer_td3bc"
        pre.mkdir(parents=True)
        run.mkdir()
        (pre / "evaluation_default.json").write_text(json.dumps({"actor_sha256": "aaa"}))
        (run / "evaluation_default.json").write_text(json.dumps({"pretrained_sha256": start}))
        (run / "config.json").write_text(json.dumps(TINY.replace(seed=seed).to_dict()))
        with (run / "metrics.csv").open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["epoch", "episode", "seed", "total_reward", "steps", "recoveries", "laps"])
            w.writerow([0, 0, 5, 50.0, 10, 0, 0])
    monkeypatch.setattr(mc, "default_bot_mean", lambda cfg, seed_dir: 100.0)
    assert not mc.remade_start(cell / "seed0" / "peer_td3bc")
    assert mc.remade_start(cell / "seed1" / "peer_td3bc")
    assert list(mc._trial_curves(cell)) == ["td3bc (seed 1: from a re-made start)"]
    assert mc._trial_curves(cell)["td3bc (seed 1: from a re-made start)"] == {0: [[50.0], [50.0]]}


def _floor_eval(reference, method, seed, actor, ref, bot, control="steer_pedals"):
    return {"run": f"runs/{reference}-{control}/seed{seed}/{method}", "reference": reference,
            "control": control, "method": method, "seed": seed, "epoch": 4,
            "samples": 60000, "track": "default", "steps": 10, "env_id": "RegQRacing-v1",
            "set": {"seeds": [1, 2, 3], "start_progress": [0, 1 / 3, 2 / 3]},
            "returns": {"actor": actor, "pretrained": None if "sac" in method else actor,
                        "reference": ref, "bot": bot}, "notes": []}


def test_a_controls_sac_floor_is_shared_with_its_other_references_and_pairs_with_theirs(
        capsys):
    from regq_agent.experiments.benchmark import benchmark_rows

    bot = [100.0, 200.0, 400.0]
    novice, cautious = [b * 0.6 for b in bot], [b * 0.8 for b in bot]
    floor = _floor_eval("novice", "sac", 0, [b * 0.4 for b in bot], novice, bot)
    evals = [floor, _floor_eval("novice", "dagger", 0, novice, novice, bot),
             _floor_eval("cautious", "dagger", 0, [b * 0.7 for b in bot], cautious, bot),
             _floor_eval("bot", "td3bc", 0, bot, bot, bot, control="steer")]
    (copy,) = mx.shared_floors(evals)
    assert (copy["reference"], copy["method"], copy["seed"]) == ("cautious", "sac", 0)
    assert copy["returns"]["reference"] == cautious and copy["returns"]["actor"] == \
        floor["returns"]["actor"] and floor["returns"]["reference"] == novice
    assert "novice-steer_pedals" in copy["run"] and "cautious" in copy["notes"][-1]
    row = next(r for r in benchmark_rows([*evals, copy], reps=50)
               if r["reference"] == "cautious" and r["method"] == "sac")
    # 40% of the bot on every episode: 40 points under cautious (80), 30 under its DAgger (70)
    assert row["pct_bot"] == pytest.approx(40.0) and row["pct_reference"] == pytest.approx(50.0)
    assert row["gain_vs_reference"] == pytest.approx(-40.0)
    assert row["gain_vs_dagger"] == pytest.approx(-30.0)
    assert row["gain_vs_pretrained"] is None
    # a reference with a floor of its own for that seed keeps it
    own = _floor_eval("cautious", "sac", 0, [b * 0.5 for b in bot], cautious, bot)
    assert mx.shared_floors([*evals, own]) == []
    # a floor whose bot drove other returns is not shared, and is named
    other = _floor_eval("cautious", "dagger", 0, novice, cautious, [b + 1 for b in bot])
    assert mx.shared_floors([floor, other]) == []
    assert "not shared with cautious" in capsys.readouterr().out


def test_a_cell_without_a_floor_plots_its_controls_floor_under_that_cells_name(tmp_path):
    novice, cautious = tmp_path / "novice-steer_pedals", tmp_path / "cautious-steer_pedals"
    path = novice / "seed0" / "sac" / "eval.csv"
    path.parent.mkdir(parents=True)
    cautious.mkdir()
    path.write_text("samples,episode,seed,total_reward,pct_of_bot\n5,0,0,10.0,10.0\n")
    assert mc._sac_curves(cautious, [novice]) == {
        "SB3 SAC (from scratch; the novice-steer_pedals floor)": {5: [[10.0]]}}
    assert mc._sac_curves(novice, [cautious]) == {"SB3 SAC (from scratch)": {5: [[10.0]]}}
    assert mc._sac_curves(cautious) == {}


def test_sac_from_scratch_has_no_gain_over_a_start_even_where_it_records_its_first_actor():
    from regq_agent.experiments.benchmark import benchmark_rows

    bot = [100.0, 200.0, 400.0]
    ours = _floor_eval("novice", "sac", 0, [b * 0.9 for b in bot], [b * 0.7 for b in bot], bot)
    ours["returns"]["pretrained"] = [0.0, 0.0, 0.0]  # the trainer's sac: its initial actor
    dagger = _floor_eval("novice", "dagger", 0, [b * 0.7 for b in bot], [b * 0.7 for b in bot],
                         bot)
    row = next(r for r in benchmark_rows([ours, dagger], reps=50) if r["method"] == "sac")
    assert row["gain_vs_pretrained"] is None and row["gain_vs_dagger"] == pytest.approx(20.0)
