"""Learning curves from one trial: the acting actor on the fixed evaluation set at the config's
``curve_samples``.

The epoch loop (:mod:`regq_agent.racing.greedy`) calls :func:`due_points` after each epoch and
:func:`evaluate_points` where some are due: a point ``N`` is due once the samples the actor
has learned from (the test and exploration steps of the rounds its updates read,
``min(epoch + 1, epochs) * per_round``) first reach ``N``. Each point's evaluation is
:func:`~regq_agent.racing.evaluate.evaluate_run` on the checkpoint just written, saved as
``curve_<N>.json`` with ``curve_point`` N beside the exact ``samples``; ``curve.csv`` has one
row per point (the means over the set's episodes, in % of the default bot). Points already
saved are not evaluated again on ``--resume``, and an actor that an earlier point drove (the
pretrained one) is read back from that point's file instead of driving again.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from regq_agent.racing.actors import EnvPool
from regq_agent.racing.config import RacingConfig
from regq_agent.racing.evaluate import evaluate_run
from regq_agent.stats import paired_gain, pct_of
from regq_envs.atomic import write_csv, write_json
from regq_envs.racing.evaluation import EVALUATION_EPISODES, EVALUATION_SEED

__all__ = ["CURVE_COLUMNS", "CURVE_FILE", "curve_file", "curve_rows", "due_points",
           "evaluate_points", "samples_learned", "samples_per_round", "written"]

CURVE_FILE = "curve.csv"
#: ``curve.csv``'s columns: the point, the exact samples, and per actor the mean % of the bot.
CURVE_COLUMNS = ("curve_point", "samples", "episodes", "actor_pct_bot", "pretrained_pct_bot",
                 "reference_pct_bot", "gain_vs_reference", "gain_vs_pretrained", "actor_sha256")


def curve_file(point: int) -> str:
    """The file name of curve point ``point`` (samples) in the run folder."""
    return f"curve_{point}.json"


def samples_per_round(cfg: RacingConfig) -> int:
    """Env samples one epoch's round collects: its test and exploration episodes' steps."""
    return (cfg.n_testing_episodes + cfg.explore_episodes) * cfg.l_testing_episodes


def samples_learned(cfg: RacingConfig, epoch: int) -> int:
    """The env samples the acting actor has learned from once ``epoch`` has finished: the
    steps of test rounds 0 .. epoch (the last round, ``epoch == epochs``, adds none: no
    update reads it)."""
    return min(epoch + 1, cfg.epochs) * samples_per_round(cfg)


def due_points(cfg: RacingConfig, epoch: int, done: Sequence[int]) -> list[int]:
    """The curve points reached by the end of ``epoch`` and not yet in ``done``."""
    learned = samples_learned(cfg, epoch)
    return [m for m in cfg.curve_samples if m not in done and learned >= m]


def evaluate_points(out: Path, cfg: RacingConfig, points: Sequence[int],
                    pool: EnvPool | None = None) -> None:
    """Drive ``out``'s checkpoint (its acting actor) on the fixed set once, and save it as
    each of ``points``; then rewrite ``curve.csv``."""
    episodes = cfg.eval_episodes or EVALUATION_EPISODES
    result = evaluate_run(out, episodes, EVALUATION_SEED, threads=cfg.torch_threads, pool=pool,
                          out_name=curve_file(points[0]), reuse=written(out, cfg))
    for m in points:
        write_json(out / curve_file(m), {**result, "curve_point": m})
    write_csv(out / CURVE_FILE, CURVE_COLUMNS, curve_rows(out))


def written(out: Path, cfg: RacingConfig) -> list[Path]:
    """The run's curve files written so far, latest point first (what a later evaluation of
    the same actors may reuse)."""
    paths = [out / curve_file(m) for m in reversed(cfg.curve_samples)]
    return [p for p in paths if p.exists()]


def _mean(values: Any) -> float | None:
    return None if values is None else round(float(np.mean(values)), 3)


def curve_rows(out: Path) -> list[dict[str, Any]]:
    """``curve.csv``'s rows from the run's ``curve_<N>.json`` files, by point."""
    rows = []
    for path in out.glob("curve_*.json"):
        ev = json.loads(path.read_text())
        returns, bot = ev["returns"], ev["returns"]["bot"]

        def pct(name: str, returns: dict[str, Any] = returns, bot: Any = bot) -> Any:
            return None if returns.get(name) is None else pct_of([returns[name]], bot)

        def gain(name: str, returns: dict[str, Any] = returns, bot: Any = bot) -> Any:
            return None if returns.get(name) is None else paired_gain(
                [returns["actor"]], [returns[name]], bot)

        rows.append({
            "curve_point": ev["curve_point"], "samples": ev["samples"],
            "episodes": len(bot), "actor_pct_bot": _mean(pct("actor")),
            "pretrained_pct_bot": _mean(pct("pretrained")),
            "reference_pct_bot": _mean(pct("reference")),
            "gain_vs_reference": _mean(gain("reference")),
            "gain_vs_pretrained": _mean(gain("pretrained")),
            "actor_sha256": ev.get("actor_sha256")})
    return sorted(rows, key=lambda r: r["curve_point"])
