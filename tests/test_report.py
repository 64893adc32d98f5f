"""report.html per run folder: it parses, every link resolves inside the folder, the videos are
H.264 of the last round's best and worst episode (or one, with the reason), the diagnostics are
grouped and titled over one epoch range, epochs are told apart and ticked as integers, the
evaluation set's result is shown, the command is recorded as typed, a mid-run page says what is
missing; in the slow tier a headless Chromium loads it without console errors and plays the
videos."""

from __future__ import annotations

import csv
import html
import json
import re
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlparse

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from regq_agent.racing.greedy import train
from regq_agent.report import REPORT, write_report
from regq_agent.run import main
from regq_envs.video import probe
from tests.conftest import TINY


class _Links(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.tags: list[str] = []
        self.links: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append(tag)
        self.links += [v for k, v in attrs if k in ("src", "href") and v is not None]


def parse(page: Path) -> _Links:
    parser = _Links()
    parser.feed(page.read_text())
    parser.close()
    return parser


@pytest.fixture(scope="module")
def racing_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "run"
    train(TINY.replace(epochs=1, report_videos=True), out)
    return out


def test_a_finished_run_ends_with_a_page_whose_every_link_is_a_file_in_its_folder(racing_run):
    page = parse(racing_run / REPORT)
    assert {"html", "img", "video", "table"} <= set(page.tags)
    assert "script" not in page.tags and "link" not in page.tags  # no JS, no stylesheet
    assert page.links
    for link in page.links:
        url = urlparse(link)
        assert not url.scheme and not url.netloc and not link.startswith("/"), link
        target = (racing_run / unquote(url.path)).resolve()
        assert target.is_file() and target.is_relative_to(racing_run.resolve()), link


def test_the_videos_are_h264_of_the_last_rounds_best_and_worst_episode(racing_run):
    with (racing_run / "metrics.csv").open() as f:
        last = [r for r in csv.DictReader(f) if r["epoch"] == str(TINY.replace(epochs=1).epochs)]
    rewards = sorted(float(r["total_reward"]) for r in last)
    text = (racing_run / REPORT).read_text()
    for name, reward in (("best", rewards[-1]), ("worst", rewards[0])):
        info = probe(racing_run / "report" / f"{name}.mp4")
        assert (info.codec, info.width, info.height) == ("h264", 480, 480)
        assert info.frames == TINY.l_testing_episodes
        assert f"recorded total reward {reward:.1f}" in text


def test_the_page_holds_the_config_the_provenance_and_the_time_per_stage(racing_run):
    config = json.loads((racing_run / "config.json").read_text())
    text = (racing_run / REPORT).read_text()
    for needle in ("Time per stage", "baseline", "pretrain", "n_testing_episodes",
                   "code_version", html.escape(config["run"]["command"]), "critic_q.png",
                   "<th>cpu_id</th>", html.escape(config["run"]["cpu_id"]),
                   "report/epochs.png", "report/diagnostics_critic.png"):
        assert needle in text, needle
    assert "has not finished" not in text


def test_the_provenance_table_shows_every_key_of_the_run_record():
    from regq_agent.provenance import RECORD_KEYS, run_record

    assert tuple(run_record("python -m regq_agent.run")) == RECORD_KEYS


# ----------------------------------------------------------------------------------------------
# the command as typed
# ----------------------------------------------------------------------------------------------
def _recorded(tmp_path: Path, *command: str) -> str:
    """What ``run_record`` says a process started as ``command`` (in ``tmp_path``) ran."""
    probe_code = ("from regq_agent.provenance import typed_command\n"
                  "print(typed_command())\n")
    (tmp_path / "probe_module.py").write_text(probe_code)
    (tmp_path / "regq").write_text(probe_code)  # a console script: a file without .py
    return subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, check=True,
                          timeout=60).stdout.strip()


def test_a_module_run_records_python_dash_m_and_its_quoted_arguments(tmp_path):
    got = _recorded(tmp_path, sys.executable, "-m", "probe_module", "--out", "my runs/x")
    assert got == "python -m probe_module --out 'my runs/x'"


def test_a_console_script_run_records_its_name_not_its_path(tmp_path):
    got = _recorded(tmp_path, sys.executable, str(tmp_path / "regq"), "racing", "--seed", "1")
    assert got == "regq racing --seed 1"


def test_the_command_of_a_run_folder_is_what_was_typed(racing_run):
    from regq_agent.provenance import typed_command

    command = json.loads((racing_run / "config.json").read_text())["run"]["command"]
    assert command == typed_command()  # this process's (pytest's) command, as typed
    assert "/" not in command.split()[0], command


# ----------------------------------------------------------------------------------------------
# videos, diagnostics, Q curves, the evaluation set
# ----------------------------------------------------------------------------------------------
def _last_round_of_one_episode(racing_run: Path, dest: Path) -> None:
    """``racing_run`` copied to ``dest`` with all but the best episode of the last round
    dropped from metrics.csv."""
    shutil.copytree(racing_run, dest, ignore=shutil.ignore_patterns("report*"))
    with (dest / "metrics.csv").open(newline="") as f:
        reader = csv.DictReader(f)
        fields, rows = reader.fieldnames, list(reader)
    last = max(r["epoch"] for r in rows)
    best = max((r for r in rows if r["epoch"] == last), key=lambda r: float(r["total_reward"]))
    with (dest / "metrics.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fields)
        writer.writeheader()
        writer.writerows(r for r in rows if r["epoch"] != last or r is best)


def test_a_round_of_one_episode_gets_one_video_and_a_line_saying_why(racing_run, tmp_path):
    one = tmp_path / "one"
    _last_round_of_one_episode(racing_run, one)
    (one / "report").mkdir()
    (one / "report" / "worst.mp4").write_bytes(b"a former page's video")
    write_report(one, video_steps=5)
    page = parse(one / REPORT)
    assert page.tags.count("video") == 1
    assert not (one / "report" / "worst.mp4").exists()
    text = (one / REPORT).read_text()
    assert "One video: the last test round (epoch 1) has a single test episode" in text


def test_both_videos_are_shown_and_no_line_says_one(racing_run):
    page = parse(racing_run / REPORT)
    assert page.tags.count("video") == 2
    assert "One video" not in (racing_run / REPORT).read_text()


def _figure(monkeypatch: pytest.MonkeyPatch, draw: Callable[[], None]) -> Figure:
    """The matplotlib figure ``draw()`` saves, kept open for the test to read."""
    import regq_agent.experiments.plots as plots

    saved = []
    monkeypatch.setattr(plots, "_save", lambda fig, path, tight=True: saved.append(fig))
    draw()
    assert len(saved) == 1
    return saved[0]


def _integer_ticks(ax: Axes) -> bool:
    lo, hi = ax.get_xlim()
    ticks = [t for t in ax.get_xticks() if lo <= t <= hi]
    return bool(ticks) and all(float(t).is_integer() for t in ticks)


def test_every_diagnostic_column_has_a_group_a_title_and_a_unit():
    from regq_agent.racing.diagnostics import GROUPS, column_info, diagnostic_columns

    columns = [c for c in diagnostic_columns(("steer", "pedal")) if c != "epoch"]
    for column in columns:
        info = column_info(column)
        assert info.group in GROUPS and info.title != column and info.unit, column
    titles = [column_info(c).title for c in columns]
    assert len(set(titles)) == len(titles)
    assert {column_info(c).group for c in columns} == set(GROUPS)


def test_the_diagnostics_page_has_the_four_groups_in_words(racing_run):
    text = (racing_run / REPORT).read_text()
    for group in ("Critic", "Actor", "Regulariser", "Data"):
        assert f"<h3>{group}: " in text, group
        assert f"report/diagnostics_{group.lower()}.png" in text
    assert "dqda_rel" not in text.split("Diagnostics per epoch")[1].split("<h2>")[0]


def test_every_diagnostics_panel_spans_the_runs_epochs_with_gaps_for_missing_values(
        monkeypatch, tmp_path):
    from regq_agent.racing.diagnostics import plot_diagnostics

    rows = [{"epoch": "0", "critic_loss": "2.0", "td_error_rms": "1.0"},
            {"epoch": "1", "critic_loss": "1.5", "td_error_rms": "0.5"},
            {"epoch": "2", "critic_loss": "", "td_error_rms": "0.25"}]  # no updates after 2
    fig = _figure(monkeypatch, lambda: plot_diagnostics(
        tmp_path / "d.png", rows, ["critic_loss", "td_error_rms"], epochs=range(4)))
    axes = [ax for ax in fig.axes if ax.lines]
    assert len(axes) == 2 and len({ax.get_xlim() for ax in axes}) == 1
    lo, hi = axes[0].get_xlim()
    assert lo < 0 < 3 < hi  # epoch 3 has no diagnostics row yet: still on the axis
    assert all(_integer_ticks(ax) for ax in axes)
    loss = axes[0].lines[0].get_ydata()
    assert loss[:2].tolist() == [2.0, 1.5] and np.isnan(loss[2:]).all()
    assert axes[0].get_title() == "critic loss, mean over the epoch's updates"


def test_the_epoch_curve_ticks_whole_epochs(monkeypatch, tmp_path):
    from regq_agent.experiments.plots import plot_epochs
    from regq_agent.racing.results import EpisodeResult

    tests = [EpisodeResult(epoch=e, episode=k, seed=10 * e + k, total_reward=float(e + k),
                           steps=5, recoveries=0, laps=0) for e in range(3) for k in range(2)]
    fig = _figure(monkeypatch, lambda: plot_epochs(tmp_path / "f.png", {"a": tests}, []))
    assert _integer_ticks(fig.axes[0])


def test_the_q_plot_tells_every_epoch_apart_and_names_an_epoch_that_repeats_another(
        monkeypatch, tmp_path):
    from regq_agent.racing.diagnostics import plot_q_curves

    actions = np.linspace(-1, 1, 11)
    rows = [{"epoch": e, "state": s, "ref_action": 0.2, "actor_action": 0.0, "action": a,
             "q": (min(e, 1) + 1) * (1 - a * a) + s}  # epoch 2's critic is epoch 1's
            for e in range(3) for s in range(2) for a in actions]
    fig = _figure(monkeypatch, lambda: plot_q_curves(tmp_path / "q.png", rows))
    for ax in fig.axes:
        curves = [ln for ln in ax.lines if len(ln.get_xdata()) == len(actions)]
        assert len(curves) == 3
        looks = {(ln.get_color() if isinstance(ln.get_color(), str) else
                  tuple(ln.get_color()), ln.get_linestyle()) for ln in curves}
        assert len(looks) == 3
        # a later epoch is drawn on top, thinner, so an epoch it covers still shows
        assert [ln.get_zorder() for ln in curves] == sorted(ln.get_zorder() for ln in curves)
        assert curves[1].get_linewidth() > curves[2].get_linewidth()
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[:3] == ["epoch 0", "epoch 1", "epoch 2 (= epoch 1)"]


def test_the_page_shows_the_evaluation_sets_result_with_its_ci_over_the_runs_episodes(
        racing_run, tmp_path):
    from regq_agent.racing.evaluate import evaluate_run

    run = tmp_path / "evaluated"
    shutil.copytree(racing_run, run, ignore=shutil.ignore_patterns("report*"))
    ev = evaluate_run(run, episodes=3, steps=5, reps=200)
    write_report(run, videos=False)
    text = (run / REPORT).read_text()
    assert "The fixed evaluation set" in text and '<a href="evaluation.json">' in text
    for key in ("actor_pct_bot", "pretrained_pct_bot", "reference_pct_bot",
                "gain_vs_pretrained", "gain_vs_reference"):
        s = ev["stats"][key]
        assert f"{s['iqm']:.1f} [{s['iqm_lo']:.1f}, {s['iqm_hi']:.1f}]" in text, key
    assert f"{np.mean(ev['returns']['bot']):.1f}" in text
    assert "over this one run's 3 evaluation episodes" in text and "not over seeds" in text
    for link in parse(run / REPORT).links:
        assert (run / link).is_file(), link


def test_a_page_without_an_evaluation_has_no_such_section(racing_run, tmp_path):
    run = tmp_path / "unevaluated"
    shutil.copytree(racing_run, run, ignore=shutil.ignore_patterns("report*", "evaluation*"))
    write_report(run, videos=False)
    assert "The fixed evaluation set" not in (run / REPORT).read_text()


def test_a_mid_run_page_without_a_checkpoint_says_what_is_missing(racing_run, tmp_path, capsys):
    mid = tmp_path / "mid"
    shutil.copytree(racing_run, mid, ignore=shutil.ignore_patterns(
        "done.json", "checkpoint.pt", "diagnostics.csv", "report*"))
    assert main(["report", str(mid)]) == 0
    assert str(mid / REPORT) in capsys.readouterr().out
    page = parse(mid / REPORT)
    assert "video" not in page.tags
    text = (mid / REPORT).read_text()
    assert "has not finished" in text and "no checkpoint.pt" in text
    assert "<code>diagnostics.csv</code>" in text and "<code>checkpoint.pt</code>" in text
    for link in page.links:
        assert (mid / link).is_file(), link


def test_no_video_leaves_the_videos_out(racing_run, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(racing_run, copy, ignore=shutil.ignore_patterns("report*"))
    assert main(["report", str(copy), "--no-video"]) == 0
    assert "video" not in parse(copy / REPORT).tags
    assert not (copy / "report" / "best.mp4").exists()


def test_a_folder_that_is_no_run_is_a_one_line_usage_error(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nowhere")]) == 2
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"regq: error: report {tmp_path / 'nowhere'}: no such run folder",
                   f"regq: error: {tmp_path}: not a run folder (no config.json)"]


def test_a_mujoco_run_folder_gets_its_evaluation_curve(tmp_path):
    run = tmp_path / "m"
    run.mkdir()
    (run / "config.json").write_text(json.dumps(
        {"env": "HalfCheetah-v5", "alpha": "0.1", "seed": 0, "eval_every": 100,
         "command": "python -m regq_agent.mujoco --steps 200", "code_version": "abc1234"}))
    with (run / "eval.csv").open("w") as f:
        f.write("step,eval_return_mean,eval_return_std,wall_s\n0,-1.5,0.5,1.0\n"
                "100,2.0,0.25,3.0\n200,4.0,0.5,5.0\n")
    page = parse(write_report(run))
    assert "img" in page.tags and "video" not in page.tags
    for link in page.links:
        assert (run / link).is_file(), link
    text = (run / REPORT).read_text()
    assert "has not finished" in text and "abc1234" in text and "Time" in text


def test_a_finished_ddpg_run_ends_with_its_page(tmp_path):
    pytest.importorskip("mujoco")
    from regq_agent.mujoco.commands import main as mujoco_main

    out = tmp_path / "hc"
    assert mujoco_main(["--env", "HalfCheetah-v5", "--alpha", "0.1", "--steps", "200",
                        "--eval-every", "100", "--eval-episodes", "1", "--out", str(out),
                        "--no-progress"]) == 0
    page = parse(out / REPORT)
    assert "img" in page.tags
    for link in page.links:
        assert (out / link).is_file(), link
    text = (out / REPORT).read_text()
    assert "has not finished" not in text and "regq_agent.mujoco" in text


# ----------------------------------------------------------------------------------------------
# slow tier: a real browser
# ----------------------------------------------------------------------------------------------
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync")


def chromium(*args: str) -> subprocess.CompletedProcess[str]:
    """Run headless Chromium (a fresh profile) with ``args``; console messages go to stderr."""
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("no Chromium installed (docs/reports.md says how to install one)")
    with tempfile.TemporaryDirectory() as profile:
        return subprocess.run([browser, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
                               "--enable-logging=stderr", "--v=0", *args],
                              capture_output=True, text=True, timeout=120, check=True)


@pytest.mark.slow
def test_chromium_loads_the_page_without_console_errors_and_draws_it(racing_run, tmp_path):
    import cv2

    url = (racing_run / REPORT).resolve().as_uri()
    dom = chromium("--virtual-time-budget=5000", "--dump-dom", url)
    assert "<video" in dom.stdout and "Time per stage" in dom.stdout
    assert ":CONSOLE" not in dom.stderr, dom.stderr
    shot = tmp_path / "shot.png"
    chromium("--window-size=1200,2400", f"--screenshot={shot}", url)
    image = cv2.imread(str(shot))
    assert image is not None and image.shape[:2] == (2400, 1200)
    assert image.std() > 20 and len(np.unique(image.reshape(-1, 3), axis=0)) > 100


@pytest.mark.slow
def test_chromium_plays_the_videos_with_a_duration_over_zero(racing_run, tmp_path):
    # the report has no script, so a probe page beside it asks the browser for the durations
    videos = [(racing_run / "report" / f"{n}.mp4").resolve().as_uri() for n in ("best", "worst")]
    probe_page = tmp_path / "probe.html"
    probe_page.write_text(
        "<!DOCTYPE html><html><body>"
        + "".join(f'<video src="{v}" preload="auto" muted></video>' for v in videos)
        + "<script>for (const v of document.querySelectorAll('video')) {"
          "v.onloadedmetadata = () => document.body.insertAdjacentHTML("
          "'beforeend', '<p class=d>' + v.duration + '</p>');"
          "v.onerror = () => document.body.insertAdjacentHTML('beforeend', '<p class=e></p>');"
          "}</script></body></html>")
    dom = chromium("--virtual-time-budget=10000", "--allow-file-access-from-files",
                   "--dump-dom", probe_page.as_uri()).stdout
    durations = [float(d) for d in re.findall(r'<p class="d">([0-9.eE+-]+)</p>', dom)]
    assert 'class="e"' not in dom
    assert len(durations) == 2 and min(durations) > 0
