"""The matrix's curves: % of the default bot against samples, per reference and method.

Each trial's test rounds (Algorithm 1's own test episodes; their baseline round is the
reference's) are read from ``seed<S>/peer_<method>/metrics.csv`` and scaled by the default
bot's mean on the same seeds (:func:`default_bot_mean`, cached in ``seed<S>/default_bot.json``).
:func:`plot_reference` draws, per method, each seed's mean over its test episodes, their mean
over seeds and a 95% CI band from a bootstrap of whole seeds
(:func:`regq_agent.stats.seed_estimate`), the SAC floor from its own evaluations, and the
reference's level on the same test episodes and on the evaluation set. A method whose trials
started from a pretrained actor other than the seed's committed one (a pretraining re-made on
another machine; each trial's evaluation names it in ``pretrained_sha256``) is labelled so in
the legend: its first point is that start's test round, not the committed ``pretrained`` row's.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from regq_agent.experiments import compare
from regq_agent.experiments import sweep as sw
from regq_agent.experiments.benchmark import read_evaluations
from regq_agent.experiments.compare import PRETRAINED  # also the seed's shared stages' folder
from regq_agent.racing.config import RacingConfig
from regq_agent.stats import BOOTSTRAP_REPS, seed_estimate
from regq_envs.atomic import write_json

__all__ = ["DEFAULT_BOT_FILE", "default_bot_mean", "plot_reference", "reference_on_tests",
           "remade_start"]

#: The SB3 floor's trial folder (SB3 SAC from scratch, on the reward alone).
SAC = "sac"

DEFAULT_BOT_FILE = "default_bot.json"


def default_bot_mean(cfg: RacingConfig, seed_dir: Path) -> float:
    """The default bot's mean return on a trial's test-episode protocol (the seeds of its
    baseline round, its env, track, control and episode length), the yardstick of the curves.

    A trial's own baseline (``metrics.csv``'s epoch -1) is its reference's, which for
    ``novice`` or ``cautious`` is not the bot. The figure is cached in
    ``seed_dir/default_bot.json`` with the protocol it was driven on, and driven again only
    when that protocol differs."""
    from regq_agent.racing.data import episode_seed, run_bot_episodes

    bot_cfg = cfg.replace(reference="bot")
    protocol = {"env_id": bot_cfg.env_id, "track": bot_cfg.track, "control": bot_cfg.control,
                "steer_range": bot_cfg.steer_range, "steps": bot_cfg.l_testing_episodes,
                "seeds": [episode_seed(bot_cfg, -1, k) for k in range(bot_cfg.n_bot_episodes)]}
    path = seed_dir / DEFAULT_BOT_FILE
    if path.exists():
        cached = json.loads(path.read_text())
        if cached.get("protocol") == protocol:
            return float(np.mean(cached["returns"]))
    returns = [r.total_reward for r in run_bot_episodes(bot_cfg)]
    write_json(path, {"protocol": protocol, "returns": returns})
    return float(np.mean(returns))


def _round_scores(run: Path, cfg: RacingConfig) -> dict[int, list[float]]:
    """epoch -> the test round's returns as % of the default bot's, of a trial's metrics."""
    bot_mean = default_bot_mean(cfg, run.parent)
    _, tests = sw.read_metrics(run)
    rounds: dict[int, list[float]] = {}
    for r in tests:
        rounds.setdefault(r.epoch, []).append(100 * r.total_reward / bot_mean)
    return rounds


def reference_on_tests(cell: Path) -> list[float]:
    """Per seed under ``cell``, the mean of its trials' baseline round (``metrics.csv``'s
    epoch -1: the run's reference on the test episodes' seeds) as % of the default bot's
    mean on the same seeds: the reference's level on the curves' own protocol. One trial per
    seed gives it (every trial of a seed drives the same baseline)."""
    levels = []
    for seed_dir in sorted(cell.glob("seed*")):
        runs = sorted(seed_dir.glob(f"{compare.PEER_PREFIX}*"))
        run = next((r for r in runs if (r / "metrics.csv").exists()), None)
        if run is None:
            continue
        cfg = RacingConfig.from_dict(json.loads((run / "config.json").read_text()))
        baseline, _ = sw.read_metrics(run)
        if baseline:
            levels.append(100 * float(np.mean([r.total_reward for r in baseline]))
                          / default_bot_mean(cfg, seed_dir))
    return levels


Curves = dict[str, dict[int, list[list[float]]]]


def remade_start(run: Path) -> bool:
    """Whether the trial in ``run`` started from a pretrained actor other than its seed's
    committed one: an ``evaluation_<track>.json`` whose ``pretrained_sha256`` is not the
    ``actor_sha256`` of the seed's ``pretrained/evaluation_<track>.json``."""
    for path in sorted(run.glob("evaluation*.json")):
        committed = run.parent / PRETRAINED / path.name
        if not committed.exists():
            continue
        start = json.loads(path.read_text()).get("pretrained_sha256")
        if start is not None and start != json.loads(committed.read_text()).get("actor_sha256"):
            return True
    return False


def _trial_curves(cell: Path) -> Curves:
    """method -> samples after pretraining -> per seed, the test round's % of the default
    bot (:func:`default_bot_mean`). A method with trials from a re-made start
    (:func:`remade_start`) is named with those seeds."""
    curves: Curves = {}
    remade: dict[str, list[str]] = {}
    for run in sorted(cell.glob(f"seed*/{compare.PEER_PREFIX}*")):
        if not (run / "metrics.csv").exists():
            continue
        method = run.name.removeprefix(compare.PEER_PREFIX)
        cfg = RacingConfig.from_dict(json.loads((run / "config.json").read_text()))
        per_round = compare._samples_per_round(cfg)
        for epoch, pcts in _round_scores(run, cfg).items():
            curves.setdefault(method, {}).setdefault(epoch * per_round, []).append(pcts)
        if remade_start(run):
            remade.setdefault(method, []).append(run.parent.name.removeprefix("seed"))
    return {_label(m, remade.get(m, [])): c for m, c in curves.items()}


def _label(method: str, remade: list[str]) -> str:
    """A method's legend label, naming the seeds whose trials are from a re-made start."""
    if not remade:
        return method
    seeds = f"seed{'s' if len(remade) > 1 else ''} {', '.join(remade)}"
    return f"{method} ({seeds}: from a re-made start)"


def _sac_curves(cell: Path, shared: Sequence[Path] = ()) -> Curves:
    """``{"sac": samples -> per seed, the test episodes' % of the bot}`` from each seed's
    ``sac/eval.csv`` (samples from scratch; empty when no SAC trial is there). Without one in
    ``cell``, the first of the ``shared`` cells (the same control's) that has one stands in,
    named in the label."""
    from regq_agent.racing.sac import read_eval

    for source in (cell, *shared):
        by_samples: dict[int, list[list[float]]] = {}
        for path in sorted(source.glob(f"seed*/{SAC}/eval.csv")):
            for samples, pcts in read_eval(path.parent).items():
                by_samples.setdefault(samples, []).append(pcts)
        if by_samples:
            label = "" if source == cell else f"; the {source.name} floor"
            return {f"SB3 SAC (from scratch{label})": by_samples}
    return {}


def plot_reference(cell: Path, path: Path, reps: int = BOOTSTRAP_REPS,
                   shared_floors: Sequence[Path] = ()) -> Path | None:
    """% of the default bot against samples for one reference's trials under ``cell``
    (``seed<S>/peer_<method>/metrics.csv``, and the SAC floor's ``seed<S>/sac/eval.csv``, or
    that of the first of ``shared_floors``, the same control's other cells, that has one):
    the mean over seeds of each seed's mean over its test episodes with a whole-seed 95% CI
    band per method, and the reference's
    own level as lines: on the same test episodes (:func:`reference_on_tests`) and on the
    evaluation set."""
    from regq_agent.experiments.plots import _save, plt

    curves = {**_trial_curves(cell), **_sac_curves(cell, shared_floors)}
    if not curves:
        return None
    configs = sorted(cell.glob(f"seed*/{PRETRAINED}/config.json"))
    track = RacingConfig.from_dict(json.loads(configs[0].read_text())).track if configs else \
        RacingConfig().track
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for method, by_samples in curves.items():
        xs, mid, lo, hi = [], [], [], []
        for samples in sorted(by_samples):
            seeds = by_samples[samples]
            k = min(len(s) for s in seeds)
            est = seed_estimate(np.array([s[:k] for s in seeds]), reps=reps)
            xs.append(samples)
            mid.append(est.point)
            lo.append(est.point if est.lo is None else est.lo)  # one seed: no band
            hi.append(est.point if est.hi is None else est.hi)
        (line,) = ax.plot(xs, mid, marker="o", label=method)
        ax.fill_between(xs, lo, hi, color=line.get_color(), alpha=0.15)
    levels = [np.mean(np.array(e["returns"]["reference"]) / np.array(e["returns"]["bot"]))
              for e in (read_evaluations([cell]) if any(cell.rglob("evaluation*.json")) else [])
              if e["track"] == track and e["returns"].get("reference") is not None]
    name = cell.name.split("-")[0]
    on_tests = reference_on_tests(cell)
    if on_tests:
        ax.axhline(float(np.mean(on_tests)), color="k", ls="--", lw=1,
                   label=f"reference ({name}), the same test episodes")
    if levels:
        ax.axhline(100 * float(np.mean(levels)), color="0.5", ls=":", lw=1,
                   label=f"reference ({name}), evaluation set")
    ax.set_xlabel("env samples after pretraining (SAC: from scratch)")
    ax.set_ylabel("% of the default bot's return")
    ax.set_title(f"{cell.name}: per seed the mean of its test episodes; mean over seeds, "
                 "band: 95% CI resampling whole seeds", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)
    return path


