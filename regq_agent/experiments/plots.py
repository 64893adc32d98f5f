"""Plots in the style of the paper's Fig. 3 (reward per epoch) and Fig. 6 (MuJoCo curves), and a
DDPG run's evaluation curve. Below every runner: this module imports no trainer and no CLI."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator

from regq_envs.atomic import atomic_write


def _by_epoch(results: Sequence[Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    epochs = sorted({r.epoch for r in results})
    means = np.array([np.mean([r.total_reward for r in results if r.epoch == e]) for e in epochs])
    stds = np.array([np.std([r.total_reward for r in results if r.epoch == e]) for e in epochs])
    return np.array(epochs), means, stds


def plot_epochs(
    path: Path,
    runs: Mapping[str, Sequence[Any]],
    bot: Sequence[Any],
    title: str = "",
    band: bool = False,
    bot_label: str = "bot",
) -> None:
    """Total reward of every test episode per epoch (dots), the epoch means (lines), the bot.

    Args:
        path: PNG file to write.
        runs: label -> test-episode results (objects with ``epoch`` and ``total_reward``).
        bot: the bot's baseline episodes; its mean is drawn as a horizontal line.
        band: shade +- one standard deviation around each mean curve.
        bot_label: the baseline's name in the legend (a run's reference, e.g. ``"novice"``).
    """
    fig, ax = plt.subplots(figsize=(7.5, 4.5), dpi=120)
    for k, (label, results) in enumerate(runs.items()):
        color = f"C{k}"
        ax.scatter([r.epoch for r in results], [r.total_reward for r in results], s=10,
                   color=color, alpha=0.45)
        epochs, means, stds = _by_epoch(results)
        ax.plot(epochs, means, color=color, label=label, lw=1.8)
        if band:
            ax.fill_between(epochs, means - stds, means + stds, color=color, alpha=0.15)
    if bot:
        bot_mean = float(np.mean([r.total_reward for r in bot]))
        ax.axhline(bot_mean, color="k", ls="--", lw=1.2, label=f"{bot_label} (mean {bot_mean:.0f})")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("epoch (0 = pretrained actor)")
    ax.set_ylabel("total reward per test episode")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)


def _save(fig: Any, path: Path, tight: bool = True) -> None:
    """Write ``fig`` to ``path`` atomically (a temporary file, then a rename) and close it;
    ``tight``: lay it out with ``tight_layout`` first."""
    if tight:
        fig.tight_layout()
    try:
        atomic_write(path, lambda f: fig.savefig(f, format="png"))
    finally:
        plt.close(fig)


def plot_sample_efficiency(path: Path, rows: Sequence[Mapping[str, Any]], best: float | None,
                           preset: str, floors: Mapping[str, float],
                           env_id: str = "RegQRacing-v0") -> None:
    """% of the bot against samples learned from (``sweep.sample_efficiency``'s rows).

    Draws SAC, alphas 100, 0.25, 0 and ``best`` (each starting at the pretrained actor), the
    pretrained actor's level, each of ``floors`` (label -> %) and the bot (100%).
    """
    fig, ax = plt.subplots(figsize=(7.5, 4.5), dpi=120)
    curves: dict[str, list[Mapping[str, Any]]] = {}
    pre = [r for r in rows if r["method"].startswith("pretrained")]
    for r in rows:
        if r["method"] == "regularised greedy AC":
            a = float(r["alpha"])
            if a in (100.0, 0.25, 0.0, best):  # the extremes, the paper's best and ours
                tag = {100.0: " (near-supervised)", 0.0: " (pure RL)"}.get(a, "")
                tag += " (best)" if a == best else ""
                curves.setdefault(f"ours, alpha={a:g}{tag}", []).append(r)
        elif r["method"].startswith("SB3"):
            curves.setdefault("SB3 SAC CnnPolicy, from scratch", []).append(r)
    for k, (label, pts) in enumerate(curves.items()):
        pts = sorted(pts, key=lambda r: r["samples"])
        if pre and not label.startswith("SB3"):
            pts = pre + pts  # every alpha starts from the pretrained actor
        x = np.array([p["samples"] for p in pts])
        m = np.array([p["mean_pct_of_bot"] for p in pts])
        sd = np.array([p["std_pct_of_bot"] for p in pts])
        ax.plot(x, m, marker="o", ms=3, color=f"C{k}", label=label)
        ax.fill_between(x, m - sd, m + sd, color=f"C{k}", alpha=0.12)
    if pre:
        ax.axhline(pre[0]["mean_pct_of_bot"], color="grey", ls=":", lw=1.2,
                   label="pretrained actor (supervised only)")
    for k, (label, value) in enumerate(floors.items()):
        ax.axhline(value, color="grey", ls=("-.", "--")[k % 2], lw=1.0,
                   label=f"{label} ({value:.1f}%)")
    ax.axhline(100, color="k", ls="--", lw=1.2, label="bot")
    ax.set_xlabel("environment samples learned from")
    ax.set_ylabel("mean test reward, % of the bot's mean")
    ax.set_title(f"{env_id} sample efficiency, preset {preset}", fontsize=10)
    ax.grid(alpha=0.3)
    low = min([float(r["mean_pct_of_bot"]) for r in rows] + [100.0])
    ax.set_ylim(min(low - 25.0, 50.0), 105.0)  # room for the legend below the curves
    ax.legend(fontsize=7, loc="lower center", ncol=2)
    _save(fig, path)


def plot_task_curves(rows: Sequence[Mapping[str, Any]], png_prefix: str,
                     reference_means: Mapping[str, float | None]) -> list[str]:
    """The paper's Fig. 6: one PNG per task, ``<png_prefix>_<env>.png``.

    Args:
        rows: ``{"env", "variant", "seed", "steps", "eval_return"}`` per evaluation.
        png_prefix: path prefix of the PNGs.
        reference_means: task -> the reference actor's mean return (a dashed line), or None.

    Each variant is drawn as its mean over seeds with a +-1 std band. Returns the paths written.
    """
    labels = {"0": "alpha = 0 (DDPG)", "0.1": "alpha = 0.1", "decay": "alpha: exp. decay"}
    written = []
    for env_id in dict.fromkeys(r["env"] for r in rows):
        env_rows = [r for r in rows if r["env"] == env_id]
        fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
        for variant in dict.fromkeys(r["variant"] for r in env_rows):
            vr = [r for r in env_rows if r["variant"] == variant]
            steps = sorted({r["steps"] for r in vr})
            per_step = [[r["eval_return"] for r in vr if r["steps"] == s] for s in steps]
            mean = np.array([np.mean(v) for v in per_step])
            std = np.array([np.std(v) for v in per_step])
            n_seeds = len({r["seed"] for r in vr})
            ax.plot(steps, mean, label=f"{labels.get(variant, variant)} ({n_seeds} seeds)")
            ax.fill_between(steps, mean - std, mean + std, alpha=0.2)
        ref_mean = reference_means.get(env_id)
        if ref_mean is not None:
            # dashed and beneath the curves: a variant that holds the reference stays visible
            ax.axhline(ref_mean, color="black", lw=1.2, ls="--", zorder=1,
                       label="reference actor")
        ax.set_title(env_id)
        ax.set_xlabel("environment steps")
        ax.set_ylabel("evaluation return")
        ax.legend(loc="best", fontsize=8)
        path = f"{png_prefix}_{env_id}.png"
        _save(fig, Path(path))
        written.append(path)
    return written


def plot_eval(path: Path, rows: Sequence[Mapping[str, Any]], title: str,
              ref_mean: float | None) -> None:
    """A DDPG run's ``eval.png``: the evaluation mean return (+-1 std band) per env step.

    Args:
        path: PNG file to write.
        rows: ``eval.csv`` rows (``step``, ``eval_return_mean``, ``eval_return_std``).
        ref_mean: the reference actor's mean return (a black line), or None.
    """
    steps = np.array([r["step"] for r in rows], dtype=float)
    mean = np.array([r["eval_return_mean"] for r in rows], dtype=float)
    std = np.array([r["eval_return_std"] for r in rows], dtype=float)
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    ax.plot(steps, mean, label="DDPG actor (eval mean)")
    ax.fill_between(steps, mean - std, mean + std, alpha=0.25)
    if ref_mean is not None:
        ax.axhline(ref_mean, color="black", lw=2, label="reference actor")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode return")
    ax.set_title(title)
    ax.legend(loc="best")
    _save(fig, path)


#: The benchmark's methods in the gains figure's order, with their labels.
GAIN_METHODS = {"pretrained": "pretrained actor (BC)", "dagger": "DAgger",
                "regq": "regq (the paper's)", "regq_critic": "regq, stronger critic",
                "td3bc": "TD3+BC (its recipe)", "qfilter": "BC + Q-filter (its recipe)",
                "ibrl": "IBRL (its recipe)", "sb3_sac": "SB3 SAC from scratch (no labels)",
                "sac": "SAC from scratch (no labels)"}
#: The references in the gains figure's order (one panel each).
GAIN_REFERENCES = ("novice", "cautious", "bot")


def _number(value: Any) -> float | None:
    """A summary cell as a float: a CSV's empty string and a missing comparison are None."""
    return None if value is None or value == "" else float(value)


def plot_gains(path: Path, rows: Sequence[Mapping[str, Any]], track: str = "default") -> None:
    """Each method's paired gain over the reference on ``track``, one panel per reference.

    Args:
        path: PNG file to write.
        rows: ``racing_benchmark_summary.csv`` rows (from ``csv.DictReader``, strings, or from
            ``benchmark.summary_rows``, floats): ``reference``, ``method``, ``track``,
            ``pct_bot`` and ``gain_vs_reference`` with ``_lo`` and ``_hi``, in points of the
            default bot's return (its return on the same episode is 100).
        track: the track whose rows are drawn (``default`` is the training track).

    A point is the mean over seeds (the IQM from 10 seeds) of each seed's mean over the
    evaluation episodes of (method - reference) per episode; the thick bar is its 95% CI from a
    bootstrap that resamples whole seeds, the thin line beside it the t-interval (below 10
    seeds, ``gain_vs_reference_t_lo`` and ``_t_hi``, where the rows have them); the caption
    says so. Raises ``ValueError`` when no row of a known reference has a gain on ``track``.
    """
    panels: dict[str, list[tuple[str, float, float, float, float, float, float]]] = {}
    for r in rows:
        gain = _number(r.get("gain_vs_reference"))
        if r["track"] != track or gain is None or r["method"] not in GAIN_METHODS:
            continue
        lo, hi = _number(r["gain_vs_reference_lo"]), _number(r["gain_vs_reference_hi"])
        lo = gain if lo is None else lo
        hi = gain if hi is None else hi
        t_lo, t_hi = (_number(r.get(f"gain_vs_reference_t_{end}")) for end in ("lo", "hi"))
        panels.setdefault(r["reference"], []).append(
            (r["method"], gain, lo, hi, float(r["pct_bot"]),
             lo if t_lo is None else t_lo, hi if t_hi is None else t_hi))
    references = [ref for ref in GAIN_REFERENCES if ref in panels]
    references += sorted(set(panels) - set(GAIN_REFERENCES))
    if not references:
        raise ValueError(f"no row has a gain over its reference on track {track!r}")
    order = list(GAIN_METHODS)
    fig, axes = plt.subplots(1, len(references), figsize=(3.9 * len(references) + 1.6, 4.4),
                             dpi=110, sharey=True, squeeze=False)
    lows = [min(p[2], p[5]) for points in panels.values() for p in points]
    highs = [max(p[3], p[6]) for points in panels.values() for p in points]
    xlim = (min([*lows, 0.0]) - 4.0, max([*highs, 0.0]) + 14.0)  # room for the % labels
    for ax, reference in zip(axes[0], references, strict=True):
        for method, gain, lo, hi, pct, t_lo, t_hi in panels[reference]:
            y = order.index(method)
            color = "C3" if method in ("regq", "regq_critic") else "C0"
            ax.plot([t_lo, t_hi], [y + 0.22, y + 0.22], color=color, lw=0.8, alpha=0.7)
            ax.errorbar(gain, y, xerr=[[gain - lo], [hi - gain]], fmt="o", color=color,
                        ms=5, capsize=3, lw=1.8)
            ax.annotate(f"{pct:.1f}%", (max(hi, t_hi, 0.0), y), xytext=(5, 0),
                        textcoords="offset points", va="center", fontsize=8, color="0.3")
        ax.axvline(0.0, color="k", lw=1.0, ls="--")
        ax.set_xlim(*xlim)
        name = "the bot" if reference == "bot" else reference
        ax.set_title(f"labels from {name}", fontsize=10.5)
        ax.set_xlabel(f"gain over {name} (points of the bot's return)", fontsize=9)
        ax.grid(axis="x", alpha=0.3)
        ax.tick_params(labelsize=9)
    axes[0][0].set_yticks(range(len(order)), [GAIN_METHODS[m] for m in order])
    axes[0][0].invert_yaxis()
    fig.suptitle(f"RegQRacing-v1, {track} track: each method minus the reference it learnt from,"
                 " paired per episode\n(left of 0: below the reference; grey: the method's % of "
                 "the default bot)", fontsize=10)
    fig.text(0.5, 0.01, "point: mean over seeds of each seed's mean over the evaluation "
             "episodes; thick bar: 95% CI from a bootstrap of whole seeds;\nthin line under it: "
             "the 95% t-interval over seeds (with few seeds the bootstrap's is too narrow)",
             ha="center", fontsize=8.5, color="0.25")
    fig.tight_layout(rect=(0, 0.07, 1, 1))  # tight_layout leaves room for the suptitle
    _save(fig, path, tight=False)
