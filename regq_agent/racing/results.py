"""A racing run's results: test-episode rows, ``metrics.csv``, ``summary.json`` (Table III's
columns) and the Fig. 3 plot."""

from __future__ import annotations

import csv
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from regq_agent.racing.config import RacingConfig
from regq_envs.atomic import write_csv, write_json


@dataclass(frozen=True)
class EpisodeResult:
    """One test episode's outcome (a row of ``metrics.csv``)."""

    epoch: int
    episode: int
    seed: int
    total_reward: float
    steps: int
    recoveries: int
    laps: int


def summarise(cfg: RacingConfig, bot: list[EpisodeResult], tests: list[EpisodeResult],
              timings: dict[str, float], stage_info: dict[str, Any] | None = None
              ) -> dict[str, Any]:
    """Table III columns from the test episodes, as percentages of the bot's (as the paper:
    ``max_R`` over the bot's best episode, ``max_mean_R`` over the bot's mean).

    ``bot`` is Table II's baseline: the run's reference on the baseline round's seeds, which is
    the default bot only for ``reference="bot"``; ``baseline_actor`` names it."""
    bot_returns = np.array([r.total_reward for r in bot])
    by_epoch: dict[int, list[float]] = {}
    for r in tests:
        by_epoch.setdefault(r.epoch, []).append(r.total_reward)
    summary: dict[str, Any] = {
        "preset": cfg.preset, "alpha": cfg.alpha, "seed": cfg.seed, "track": cfg.track,
        "baseline_actor": cfg.reference,
        "bot_mean_return": float(bot_returns.mean()) if len(bot) else None,
        "bot_max_return": float(bot_returns.max()) if len(bot) else None,
        "epochs_tested": len(by_epoch),
        "samples": sum(r.steps for r in tests),
        "explore_samples": int((stage_info or {}).get("explore_samples", 0)),
        "timings_s": {k: round(v, 1) for k, v in timings.items()},
        "stages": stage_info or {},
    }
    if by_epoch and len(bot):
        best = max(tests, key=lambda r: r.total_reward)
        means = {e: float(np.mean(v)) for e, v in by_epoch.items()}
        best_mean_epoch = max(means, key=lambda e: means[e])
        ref = summary["bot_mean_return"]
        summary.update({
            "max_R": best.total_reward, "epoch_max_R": best.epoch,
            # Table III: max_R against the bot's best episode, the best mean against its mean
            "pct_max_R": 100.0 * best.total_reward / summary["bot_max_return"],
            "max_mean_R": means[best_mean_epoch], "epoch_max_mean_R": best_mean_epoch,
            "pct_max_mean_R": 100.0 * means[best_mean_epoch] / ref,
            "pretrained_mean_R": means.get(0), "final_mean_R": means[max(means)],
            "pct_pretrained_mean_R": 100.0 * means[0] / ref if 0 in means else None,
            "pct_final_mean_R": 100.0 * means[max(means)] / ref,
        })
    return summary


def read_metrics(run: Path) -> tuple[list[EpisodeResult], list[EpisodeResult]]:
    """A run's ``metrics.csv`` as (bot episodes, test episodes)."""
    with (Path(run) / "metrics.csv").open() as f:
        rows = [EpisodeResult(int(r["epoch"]), int(r["episode"]), int(r["seed"]),
                              float(r["total_reward"]), int(r["steps"]), int(r["recoveries"]),
                              int(r["laps"])) for r in csv.DictReader(f)]
    return [r for r in rows if r.epoch < 0], [r for r in rows if r.epoch >= 0]


def write_results(out: Path, cfg: RacingConfig, bot: list[EpisodeResult],
                  tests: list[EpisodeResult], timings: dict[str, float],
                  stage_info: dict[str, Any] | None = None, plot: bool = True) -> dict[str, Any]:
    """Write metrics.csv, summary.json and (``plot``) fig3.png, each replaced atomically."""
    write_csv(out / "metrics.csv", [f.name for f in fields(EpisodeResult)],
              [asdict(r) for r in bot + tests])
    summary = summarise(cfg, bot, tests, timings, stage_info)
    write_json(out / "summary.json", summary)
    if tests and plot:
        from regq_agent.experiments.plots import plot_epochs

        plot_epochs(out / "fig3.png", {f"alpha={cfg.alpha:g}": tests}, bot,
                    title=f"{cfg.env_id} ({cfg.track}), preset {cfg.preset}, seed {cfg.seed}",
                    bot_label=cfg.reference)
    return summary


def episode_rows(rows: list[dict[str, Any]]) -> list[EpisodeResult]:
    """Test-episode rows as a checkpoint stores them (dicts) -> :class:`EpisodeResult`."""
    return [EpisodeResult(**r) for r in rows]


