"""One HTML page per run folder: ``report.html``, its plots and videos under ``report/``.

    python -m regq_agent.run report runs/cpu-alpha0.25-seed0            # also mid-run
    python -m regq_agent.run report runs/m --no-video

A racing run's page holds the bot's and the run's headline figures, the result on the fixed
evaluation set where the run folder has an ``evaluation.json`` (or ``evaluation_<track>.json``),
the epoch curve with every test episode as a dot (the paper's Fig. 3 style), the best and the
worst test episode of the last test round as H.264 video (the checkpoint's actor drives them
again from the episodes' seeds; a round of one episode gets one video and a line saying so),
the per-epoch diagnostics in four groups (critic, actor, regulariser, data) over the run's
epochs, the critic's Q(x, a) for the fixed states, the time per stage, the config and the
provenance (command, version, commit). A MuJoCo run's page holds its
evaluation curve, its figures, time, config and provenance. A run still in progress gets the page
of what is there, with a list of what is missing.

The page is self-contained: inline CSS, no script, no server; every link is relative to the run
folder, so the folder can be copied or zipped and opened from anywhere.
"""

from __future__ import annotations

import csv
import html
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from regq_agent.provenance import RECORD_KEYS
from regq_envs.atomic import write_text

__all__ = ["ASSETS", "REPORT", "RunReport", "write_report"]

REPORT = "report.html"
ASSETS = "report"  #: the folder (inside the run folder) of the report's own plots and videos
#: Racing runs: the files a finished run holds, with what each is.
RACING_FILES = {
    "config.json": "config and provenance", "metrics.csv": "test episodes",
    "summary.json": "Table III figures and stage wall-clocks",
    "diagnostics.csv": "per-epoch diagnostics", "critic_q.png": "Q(x, a) of the fixed states",
    "checkpoint.pt": "the latest checkpoint, which drives the videos",
    "done.json": "the mark of a finished run",
}
MUJOCO_FILES = {
    "config.json": "config and provenance", "eval.csv": "evaluations",
    "checkpoint.pt": "the latest checkpoint", "summary.json": "the run's figures",
    "done.json": "the mark of a finished run",
}

CSS = """
body { font: 15px/1.45 system-ui, sans-serif; max-width: 1100px; margin: 2em auto;
       padding: 0 1em; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; margin: .5em 0; }
td, th { border: 1px solid #ddd; padding: .2em .6em; text-align: left; vertical-align: top; }
th { background: #f4f4f4; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
h3 { font-size: 1.05em; margin-bottom: .2em; }
img { max-width: 100%; } .videos { display: flex; gap: 1em; flex-wrap: wrap; }
figure { margin: 0; } figcaption { font-size: .9em; color: #555; max-width: 480px; }
.note { background: #fff8e1; border-left: 4px solid #f0c040; padding: .4em .8em; }
code { background: #f4f4f4; padding: 0 .2em; }
"""


@dataclass
class RunReport:
    """The page being built: its sections' HTML and the notes on what is missing."""

    run: Path
    title: str
    sections: list[str]
    notes: list[str]

    def section(self, heading: str, *parts: str) -> None:
        """Append a ``<h2>`` section made of HTML ``parts``."""
        self.sections.append(f"<h2>{_e(heading)}</h2>\n" + "\n".join(parts))

    def asset(self, name: str) -> Path:
        """The path of a report file ``name`` (created under ``report/``)."""
        (self.run / ASSETS).mkdir(exist_ok=True)
        return self.run / ASSETS / name

    def html(self) -> str:
        """The whole page."""
        notes = "".join(f'<p class="note">{n}</p>\n' for n in self.notes)
        return (f'<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
                f"<title>{_e(self.title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n"
                f"<h1>{_e(self.title)}</h1>\n{notes}" + "\n".join(self.sections)
                + "\n</body>\n</html>\n")


def write_report(run: str | Path, videos: bool = True, video_steps: int | None = None) -> Path:
    """Write ``<run>/report.html`` (and its files under ``<run>/report/``); returns its path.

    Args:
        run: a racing or MuJoCo run folder (finished or not).
        videos: drive the best and the worst test episode of the last round again and embed
            them (racing runs with a checkpoint only).
        video_steps: cut those episodes after this many steps (default: the run's episode
            length, ``l_testing_episodes``).
    """
    run = Path(run)
    if not run.is_dir():
        raise FileNotFoundError(f"{run}: no such run folder")
    config = _read_json(run / "config.json")
    if config is None:
        raise ValueError(f"{run}: not a run folder (no config.json)")
    if "l_testing_episodes" in config:
        report = _racing_report(run, config, videos, video_steps)
    elif "eval_every" in config:
        report = _mujoco_report(run, config)
    else:
        raise ValueError(f"{run}/config.json is neither a racing nor a MuJoCo run's config")
    return write_text(run / REPORT, report.html())


# ----------------------------------------------------------------------------------------------
# racing runs
# ----------------------------------------------------------------------------------------------
def _racing_report(run: Path, config: dict[str, Any], videos: bool,
                   video_steps: int | None) -> RunReport:
    from regq_agent.experiments.plots import plot_epochs
    from regq_agent.racing.results import read_metrics

    summary = _read_json(run / "summary.json") or {}
    env_id = config.get("env_id", "RegQRacing-v0")  # folders from before v1 name no env
    title = (f"{env_id} run {run.name}: preset {config.get('preset')}, alpha "
             f"{config.get('alpha')}, seed {config.get('seed')}, track {config.get('track')}")
    report = RunReport(run, title, [], _status(run, RACING_FILES, "done.json"))
    bot, tests = read_metrics(run) if (run / "metrics.csv").is_file() else ([], [])
    report.section("Results", _racing_figures(summary, bot, tests), _file_links(run))
    evaluations = _evaluations(run)
    if evaluations:
        report.section("The fixed evaluation set", *evaluations)
    if tests:
        # drawn again from metrics.csv, so a folder whose fig3.png predates the plot's
        # integer epoch ticks gets them too
        plot_epochs(report.asset("epochs.png"), {f"alpha={config.get('alpha')}": tests}, bot,
                    title="total reward of each test episode (dots) and the epoch means",
                    bot_label=str(config.get("reference", "bot")))
        report.section("Reward per epoch (the paper's Fig. 3)",
                       _img("epochs.png", "total reward per test episode and epoch"),
                       "<p>Epoch 0 is the pretrained actor; the dashed line the mean of the "
                       f"run's reference ({config.get('reference', 'bot')}) over its baseline "
                       "episodes.</p>")
        if videos:
            report.section("The last round's best and worst test episode",
                           _racing_videos(report, tests, video_steps))
    epochs = sorted({r.epoch for r in tests})
    diagnostics = _diagnostics(report, _read_csv(run / "diagnostics.csv"), epochs)
    if diagnostics:
        report.section("Diagnostics per epoch", *diagnostics)
    q_plot = _q_plot(report, config)
    if q_plot:
        report.section("Q(x, a) of the fixed states", q_plot)
    report.section("Time per stage", _racing_times(summary))
    report.section("Config", _table(sorted((k, v) for k, v in config.items() if k != "run")))
    report.section("Provenance", _provenance(config.get("run", {})))
    return report


def _diagnostics(report: RunReport, rows: Sequence[Mapping[str, str]],
                 epochs: Sequence[int]) -> list[str]:
    """One ``<h3>`` and plot per group of ``diagnostics.csv``'s columns, each over the run's
    ``epochs`` (those of its test rounds and diagnostics rows alike)."""
    from regq_agent.racing import diagnostics as diag

    if not rows:
        return []
    parts = ["<p>Measured after each epoch's test round and updates. A point missing from a "
             "panel is an epoch without that value: the training means (critic loss, the "
             "actor's Q term, the regulariser) come from the updates, which the last epoch "
             "does not have. Q units are the critic's: discounted reward times "
             "<code>reward_scale</code>.</p>"]
    (report.run / ASSETS / "diagnostics.png").unlink(missing_ok=True)  # a former page's panels
    for group, columns in diag.grouped_columns(list(rows[0])).items():
        about = diag.GROUPS.get(group, "columns of diagnostics.csv this page does not know")
        diag.plot_diagnostics(report.asset(f"diagnostics_{group}.png"), rows, columns, epochs)
        parts += [f"<h3>{_e(group.capitalize())}: {_e(about)}</h3>",
                  _img(f"diagnostics_{group}.png", f"{group} diagnostics per epoch")]
    return parts


def _q_plot(report: RunReport, config: Mapping[str, Any]) -> str:
    """The critic's Q(x, a) curves, drawn again from ``critic_q.csv`` where the folder has it
    (a folder's own ``critic_q.png`` may predate the plot's telling epochs apart)."""
    from regq_agent.racing import diagnostics as diag
    from regq_agent.racing.config import ACTION_NAMES

    rows = _read_csv(report.run / "critic_q.csv")
    if rows:
        names = [{"steer": "steering"}.get(n, n)
                 for n in ACTION_NAMES.get(str(config.get("control", "steer")), ("steer",))]
        diag.plot_q_curves(report.asset("critic_q.png"), rows, names=names,
                           title="Q(x, a) of four fixed states after each epoch's updates, "
                                 f"alpha {config.get('alpha')}, seed {config.get('seed')}")
        src = f"{ASSETS}/critic_q.png"
    elif (report.run / "critic_q.png").is_file():
        src = "critic_q.png"
    else:
        return ""
    return (f'<p><img src="{src}" alt="Q(x, a) of the fixed states"></p>\n<p>The paper\'s '
            "Figs. 4-5: the critic's Q over one action for four states of a replay sample "
            "spread over the reference's steering (hard left to hard right). Each epoch has a "
            "colour, dark to light, and a line style; the dotted vertical line is the "
            "reference's action, a dot the actor's. The last epoch has no updates after its "
            "test round, so its curves are those of the epoch before; the legend says so.</p>")


def _racing_figures(summary: Mapping[str, Any], bot: Sequence[Any],
                    tests: Sequence[Any]) -> str:
    ref = summary.get("baseline_actor", "bot")  # Table II's baseline: the run's reference
    rows = [(f"{ref} episodes", len(bot)), ("test episodes", len(tests)),
            ("test rounds", summary.get("epochs_tested")),
            (f"{ref} mean return", summary.get("bot_mean_return"))]
    for key, label in (("pct_max_R", f"best episode, % of the {ref}'s best"),
                       ("pct_max_mean_R", f"best epoch mean, % of the {ref}'s mean"),
                       ("pct_pretrained_mean_R", f"pretrained actor, % of the {ref}'s mean"),
                       ("pct_final_mean_R", f"final actor, % of the {ref}'s mean")):
        if summary.get(key) is not None:
            rows.append((label, summary[key]))
    return _table(rows)


def _racing_times(summary: Mapping[str, Any]) -> str:
    timings = summary.get("timings_s")
    if not timings:
        return "<p>No stage has finished yet (summary.json has no wall-clocks).</p>"
    rows: list[tuple[str, Any]] = [(k, v) for k, v in timings.items()]
    rows.append(("total", round(sum(timings.values()), 1)))
    log = summary.get("stages", {}).get("epoch_log", [])
    for key, label in (("test_s", "test episodes"), ("critic_s", "critic updates"),
                       ("actor_s", "actor updates")):
        values = [e[key] for e in log if key in e]
        if values:
            rows.append((f"per epoch: {label} (mean of {len(values)})",
                         round(float(np.mean(values)), 2)))
    return _table(rows, header=("stage", "wall-clock, s"))


def _racing_videos(report: RunReport, tests: Sequence[Any], video_steps: int | None) -> str:
    """Drive the last round's best and worst test episode again with the checkpoint's actor,
    each from its recorded seed, into ``report/best.mp4`` and ``report/worst.mp4``."""
    import torch

    from regq_agent.racing.actors import SiameseActorPolicy, load_policy
    from regq_agent.racing.data import make_env
    from regq_envs.rollout import run_episode
    from regq_envs.video import VideoWriter

    run = report.run
    if not (run / "checkpoint.pt").is_file():
        report.notes.append("No videos: the run folder has no checkpoint.pt.")
        return "<p>No checkpoint, no videos.</p>"
    try:
        cfg, net, actor, stage = load_policy(run)
    except ValueError as e:
        report.notes.append(f"No videos: {_e(str(e))}.")
        return "<p>No trained actor yet, no videos.</p>"
    torch.set_num_threads(cfg.torch_threads)
    last = max(r.epoch for r in tests)
    ranked = sorted((r for r in tests if r.epoch == last), key=lambda r: r.total_reward)
    picks, why_one = _video_picks(ranked)
    steps = video_steps or cfg.l_testing_episodes
    env = make_env(cfg, steps=steps, render_mode="rgb_array")
    policy = SiameseActorPolicy(net, actor)
    figures = []
    (run / ASSETS / "worst.mp4").unlink(missing_ok=True)  # a former page's, if there is one
    for label, row in picks:
        with VideoWriter(report.asset(f"{label}.mp4"), fps=env.metadata["render_fps"]) as video:
            rec = run_episode(env, policy, row.seed, max_steps=steps, on_frame=video.write)
        figures.append(
            f'<figure><video src="{ASSETS}/{label}.mp4" controls muted preload="metadata" '
            f'width="480" height="480"></video><figcaption>{label}: epoch {row.epoch}, episode '
            f"{row.episode}, seed {row.seed}; recorded total reward {row.total_reward:.1f}, "
            f"driven again {rec.total_reward:.1f} over {rec.steps} steps</figcaption></figure>")
    env.close()
    one = f'<p class="note">One video: {_e(why_one)}.</p>\n' if why_one else ""
    return (f'{one}<div class="videos">{"".join(figures)}</div>\n<p>Driven again by the actor '
            f"of the latest checkpoint (stage {_e(stage)}), one episode at a time; the test "
            "rounds drive their episodes in a batch, so the returns can differ in the last "
            "digits. Mid-run, the checkpoint's actor may be newer than the round shown.</p>")


def _video_picks(ranked: Sequence[Any]) -> tuple[list[tuple[str, Any]], str]:
    """The ``("best", row)`` and ``("worst", row)`` of a round's episodes ranked by return
    (worst first), and why there is only one where there is (else ``""``)."""
    best, worst = ranked[-1], ranked[0]
    if len(ranked) == 1:
        return [("best", best)], (f"the last test round (epoch {best.epoch}) has a single "
                                  "test episode, which is both its best and its worst "
                                  "(n_testing_episodes = 1)")
    if best.seed == worst.seed:  # driven again from one seed, they are one episode
        return [("best", best)], (f"the best and the worst test episode of epoch {best.epoch} "
                                  f"start from the same seed ({best.seed}), so they are the "
                                  "same episode")
    return [("best", best), ("worst", worst)], ""


# ----------------------------------------------------------------------------------------------
# the fixed evaluation set
# ----------------------------------------------------------------------------------------------
#: ``evaluation.json``'s actors, with their names on the page (``{}``: the reference's name).
EVALUATED = (("actor", "final actor"), ("pretrained", "pretrained actor"),
             ("reference", "reference ({})"), ("bot", "bot"))
#: ``evaluation.json``'s paired gains, with their names on the page.
GAINS = (("gain_vs_pretrained", "final actor minus the pretrained actor"),
         ("gain_vs_reference", "final actor minus the reference ({})"))


def _evaluations(run: Path) -> list[str]:
    """A table per ``evaluation.json`` / ``evaluation_<track>.json`` of ``run`` (written by
    :func:`regq_agent.racing.evaluate.evaluate_run`): each actor's mean return and % of the
    bot, the paired gains, each with its 95% CI over the run's own episodes."""
    paths = [run / "evaluation.json", *sorted(run.glob("evaluation_*.json"))]
    parts = []
    for path in (p for p in paths if p.is_file()):
        ev = _read_json(path) or {}
        stats, returns = ev.get("stats", {}), ev.get("returns", {})
        ref = str(ev.get("reference", "bot"))
        evset = ev.get("set", {})
        k = evset.get("episodes", len(returns.get("actor") or []))
        boot = ev.get("bootstrap", {})
        rows = []
        for key, label in EVALUATED:
            mean = None if returns.get(key) is None else float(np.mean(returns[key]))
            pct = {"iqm": 100.0, "iqm_lo": 100.0, "iqm_hi": 100.0, "mean": 100.0} if (
                key == "bot") else stats.get(f"{key}_pct_bot")
            name = label.format(ref) + (f", epoch {ev['epoch']}" if key == "actor"
                                        and "epoch" in ev else "")
            rows.append([name, _number(mean, ".1f"), _interval(pct), _number(
                None if pct is None else pct["mean"], ".1f")])
        gains = [[label.format(ref), _interval(stats.get(key)),
                  _number(stats[key]["mean"], "+.1f") if key in stats else "-"]
                 for key, label in GAINS]
        notes = "".join(f"<li>{_e(str(n))}</li>" for n in ev.get("notes", []))
        parts += [
            f"<h3><a href=\"{_e(path.name)}\">{_e(path.name)}</a>: track "
            f"{_e(str(ev.get('track')))}, {k} episodes from seed {evset.get('seed')}, "
            f"{ev.get('steps')} steps each</h3>",
            _grid(("actor", f"mean return over the {k} episodes",
                   "% of the bot: IQM [95% CI]", "% of the bot: mean"), rows),
            _grid(("paired gain, points of the bot's return", "IQM [95% CI]", "mean"), gains),
            f"<p>Each episode is scored against the bot's return on the same start (the bot "
            f"is 100). The 95% CIs are over this one run's {k} evaluation episodes (a "
            f"bootstrap of {boot.get('reps', '?')} resamples of the episodes), not over seeds: "
            "they say how closely these episodes pin down this seed's actor, not how another "
            "seed would do.</p>" + (f"<ul>{notes}</ul>" if notes else "")]
    return parts


def _interval(est: Mapping[str, float] | None) -> str:
    if est is None:
        return "-"
    return f"{est['iqm']:.1f} [{est['iqm_lo']:.1f}, {est['iqm_hi']:.1f}]"


def _number(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def _grid(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """A table of text cells under ``header``; the first column is the rows' names."""
    head = "".join(f"<th>{_e(h)}</th>" for h in header)
    body = "".join("<tr><th>" + _e(r[0]) + "</th>"
                   + "".join(f'<td class="num">{_e(c)}</td>' for c in r[1:]) + "</tr>"
                   for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


# ----------------------------------------------------------------------------------------------
# MuJoCo runs
# ----------------------------------------------------------------------------------------------
def _mujoco_report(run: Path, config: dict[str, Any]) -> RunReport:
    from regq_agent.experiments.plots import plot_eval

    title = (f"{config.get('env')} run {run.name}: regularised DDPG, alpha {config.get('alpha')}"
             f", seed {config.get('seed')}")
    report = RunReport(run, title, [], _status(run, MUJOCO_FILES, "done.json"))
    rows = _read_csv(run / "eval.csv")
    summary = _read_json(run / "summary.json") or {}
    figures: list[tuple[str, Any]] = [("evaluations", len(rows))]
    if rows:
        last = rows[-1]
        figures += [("env steps", last["step"]),
                    ("last eval return (mean)", last["eval_return_mean"])]
    figures += [(k.replace("_", " "), v) for k, v in summary.items()
                if k not in ("env", "alpha", "seed", "steps")]
    report.section("Results", _table(figures), _file_links(run))
    if rows:
        plot_eval(report.asset("eval.png"), [{k: float(v) for k, v in r.items()
                                              if k in ("step", "eval_return_mean",
                                                       "eval_return_std")} for r in rows],
                  title=f"{config.get('env')}  alpha={config.get('alpha')}",
                  ref_mean=summary.get("reference_mean_return"))
        report.section("Evaluation return per env step (the paper's Fig. 6 style)",
                       _img("eval.png", "evaluation return"),
                       "<p>Videos are made for racing runs only.</p>")
    done = _read_json(run / "done.json") or {}
    times = [("wall-clock of the run so far, s", rows[-1].get("wall_s") if rows else None)]
    if "steps_per_second_this_session" in done:
        times.append(("env steps per second (last session)",
                      done["steps_per_second_this_session"]))
    report.section("Time", _table(times))
    report.section("Config", _table(sorted((k, v) for k, v in config.items()
                                           if k not in RECORD_KEYS)))
    report.section("Provenance", _provenance(config))
    return report


# ----------------------------------------------------------------------------------------------
# pieces
# ----------------------------------------------------------------------------------------------
def _status(run: Path, expected: Mapping[str, str], done: str) -> list[str]:
    """Notes: whether the run has finished, and which expected files are not there yet."""
    notes = [] if (run / done).is_file() else [
        f"This run has not finished ({done} is missing): the page shows what is there now."]
    missing = [f"<code>{_e(name)}</code> ({_e(what)})" for name, what in expected.items()
               if name != done and not (run / name).is_file()]
    if missing:
        notes.append("Missing: " + ", ".join(missing) + ".")
    return notes


def _file_links(run: Path) -> str:
    names = [p.name for p in sorted(run.iterdir())
             if p.suffix in (".csv", ".json", ".png") and p.is_file()]
    links = ", ".join(f'<a href="{_e(n)}">{_e(n)}</a>' for n in names)
    return f"<p>Files: {links}</p>" if names else ""


def _provenance(record: Mapping[str, Any]) -> str:
    return _table([(k, record.get(k)) for k in RECORD_KEYS])


def _img(name: str, alt: str) -> str:
    return f'<p><img src="{ASSETS}/{_e(name)}" alt="{_e(alt)}"></p>'


def _table(rows: Iterable[tuple[str, Any]], header: tuple[str, str] | None = None) -> str:
    head = f"<tr><th>{_e(header[0])}</th><th>{_e(header[1])}</th></tr>" if header else ""
    body = "".join(f"<tr><th>{_e(str(k))}</th>{_cell(v)}</tr>" for k, v in rows)
    return f"<table>{head}{body}</table>"


def _cell(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return f"<td>{_e(str(value))}</td>"
    if isinstance(value, float):
        return f'<td class="num">{value:.4g}</td>'
    if isinstance(value, int):
        return f'<td class="num">{value}</td>'
    if isinstance(value, dict | list | tuple):
        return f"<td><code>{_e(json.dumps(value, default=str))}</code></td>"
    return f"<td>{_e(str(value))}</td>"


def _e(text: str) -> str:
    return html.escape(text, quote=True)


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        return None


def _read_csv(path: Path) -> list[dict[str, str]]:
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))
