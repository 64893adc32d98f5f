"""report.html per run folder: it parses, every link resolves inside the folder, the videos are
H.264 of the last round, a mid-run page says what is missing; in the slow tier a headless
Chromium loads it without console errors and plays the videos."""

from __future__ import annotations

import csv
import html
import json
import re
import shutil
import subprocess
import tempfile
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlparse

import numpy as np
import pytest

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
                   "fig3.png",
                   "report/diagnostics.png"):
        assert needle in text, needle
    assert "has not finished" not in text


def test_the_provenance_table_shows_every_key_of_the_run_record():
    from regq_agent.provenance import RECORD_KEYS, run_record

    assert tuple(run_record("python -m regq_agent.run")) == RECORD_KEYS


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
