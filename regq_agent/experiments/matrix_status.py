"""Which trials of the racing benchmark's matrix are done, and what the missing ones cost.

    python -m regq_agent.run matrix --status --results results/racing_benchmark

The plan (:data:`PLANNED`) is the benchmark's: the ``novice`` and ``cautious`` references with
``steer_pedals`` for every method, and the ``bot`` reference with ``steer`` for the methods
whose recipe changed, each on seeds 0-2 beside each seed's pretrained actor, and the SAC floor
once per control: its env and reward do not read the labels, so ``novice``'s ``steer_pedals``
floor is ``cautious``'s too (the tables copy it there:
:func:`regq_agent.experiments.matrix.shared_floors`). A trial counts as done when its
committed small files hold an evaluation on every track (:func:`trial_done`), and a method's
trial also its last epoch.

Its cost is the wall-clock of its own stages as its ``summary.json`` records them
(``timings_s``, seconds): the feature fine-tune and the pretraining for a seed's
``pretrained`` trial, the epochs for a method's, the training for the SAC floor's (older SAC
trials record none). Its evaluations on the fixed set cost the ``wall_s`` that their files
record (older files record none), shown apart. A missing trial's cost is the median of the
same method's done trials under the same control (any reference), else under any control,
its evaluations' cost likewise; a cost is left empty where no trial records it. Costs are of
the machine named in the trials' evaluations (``machine``), with whatever else ran beside
them.

The rows (:data:`COLUMNS`) go to ``<results>_cells.csv`` whenever the tables are rebuilt.
"""

from __future__ import annotations

import json
import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from regq_agent.experiments.benchmark import SB3_SAC
from regq_agent.experiments.compare import PEER_PREFIX
from regq_agent.experiments.matrix_curves import PRETRAINED, SAC
from regq_envs.atomic import write_csv

__all__ = ["COLUMNS", "DEFAULT_METHODS", "PLANNED", "PLANNED_EPOCHS", "Cell", "cell_rows",
           "evaluation_cost_s", "evaluation_name", "format_rows", "trial_cost_s", "trial_done",
           "trial_folder", "write_cells"]

#: The methods of a full row (the ``pretrained`` rows come with every seed).
DEFAULT_METHODS = ("dagger", "regq", "regq_critic", "td3bc", "qfilter", "ibrl")
#: The epochs of a method's trial in the plan (60,000 samples after pretraining on ``cpu``).
PLANNED_EPOCHS = 4
#: The training track and the held-out tracks every final actor is evaluated on.
TRACKS = ("default", "technical", "flowing")
COLUMNS = ("reference", "control", "method", "seeds_done", "seeds_missing", "machine",
           "minutes_each", "eval_minutes_each", "missing_minutes")


@dataclass(frozen=True)
class Cell:
    """One row of the matrix: a reference and a control, its trials' methods and seeds."""

    reference: str
    control: str
    methods: tuple[str, ...]
    seeds: tuple[int, ...] = (0, 1, 2)


#: The benchmark's matrix, in the order its rows land.
PLANNED = (
    Cell("novice", "steer_pedals", (PRETRAINED, *DEFAULT_METHODS, SB3_SAC)),
    Cell("cautious", "steer_pedals", (PRETRAINED, *DEFAULT_METHODS)),  # novice's floor
    Cell("bot", "steer", (PRETRAINED, "td3bc", "qfilter", "ibrl", "regq_critic", SB3_SAC)),
)


def evaluation_name(track: str) -> str:
    """The evaluation file of ``track`` (a name or a track file) in a run folder."""
    return f"evaluation_{Path(track).stem}.json"


def trial_done(dest: Path, tracks: Sequence[str], epochs: int | None) -> bool:
    """Whether the committed small files ``dest`` hold a finished trial: every track's
    evaluation and (for a method's trial, ``epochs`` given) a summary with its epochs tested."""
    if not all((dest / evaluation_name(t)).exists() for t in tracks):
        return False
    if epochs is None:
        return True
    summary = dest / "summary.json"
    return summary.exists() and json.loads(summary.read_text()).get(
        "epochs_tested", 0) >= epochs + 1


def trial_folder(method: str) -> str:
    """A method's trial folder under ``seed<S>/``: ``pretrained``, ``sac`` (the SB3 floor,
    ``sb3_sac``) or ``peer_<method>``."""
    return {PRETRAINED: PRETRAINED, SB3_SAC: SAC}.get(method, f"{PEER_PREFIX}{method}")


def trial_cost_s(dest: Path, method: str) -> float | None:
    """The seconds the trial in ``dest`` spent in its own stages (see the module's doc), or
    None where its summary records none."""
    summary = dest / "summary.json"
    if not summary.exists():
        return None
    timings = json.loads(summary.read_text()).get("timings_s") or {}
    stages = {PRETRAINED: ("features", "pretrain"), SB3_SAC: ("train",)}.get(method,
                                                                      ("epochs",))
    if not all(s in timings for s in stages):
        return None
    return float(sum(timings[s] for s in stages))


def evaluation_cost_s(dest: Path, tracks: Sequence[str] = TRACKS) -> float | None:
    """The seconds the evaluations of ``tracks`` in ``dest`` drove for (their ``wall_s``), or
    None where one of them records none."""
    total = 0.0
    for track in tracks:
        path = dest / evaluation_name(track)
        wall = json.loads(path.read_text()).get("wall_s") if path.exists() else None
        if wall is None:
            return None
        total += float(wall)
    return total


def _median(values: Sequence[float]) -> float | None:
    return statistics.median(values) if values else None


def _machine(dest: Path) -> str | None:
    for path in sorted(dest.glob("evaluation_*.json")):
        machine = json.loads(path.read_text()).get("machine")
        if machine:
            return str(machine)
    return None


def _minutes(seconds: float | None) -> float | str:
    return "" if seconds is None else round(seconds / 60, 1)


def cell_rows(results: Path, planned: Sequence[Cell] = PLANNED, epochs: int = PLANNED_EPOCHS,
              tracks: Sequence[str] = TRACKS) -> list[dict[str, Any]]:
    """One row per (reference, control, method) of ``planned`` (:data:`COLUMNS`), from the
    small files under ``results/<reference>-<control>/seed<S>/``; a method's trial is done at
    ``epochs`` epochs."""
    found: list[dict[str, Any]] = []
    costs: dict[tuple[str, str], list[float]] = {}
    eval_costs: dict[tuple[str, str], list[float]] = {}
    for cell in planned:
        for method in cell.methods:
            done, missing, machines = [], [], set()
            for seed in cell.seeds:
                dest = results / f"{cell.reference}-{cell.control}" / f"seed{seed}" / \
                    trial_folder(method)
                if trial_done(dest, tracks, None if method in (PRETRAINED, SB3_SAC) else epochs):
                    done.append(seed)
                    cost = trial_cost_s(dest, method)
                    if cost is not None:
                        costs.setdefault((cell.control, method), []).append(cost)
                    cost = evaluation_cost_s(dest, tracks)
                    if cost is not None:
                        eval_costs.setdefault((cell.control, method), []).append(cost)
                    machines.add(_machine(dest) or "")
                else:
                    missing.append(seed)
            found.append({"reference": cell.reference, "control": cell.control,
                          "method": method, "done": done, "missing": missing,
                          "machine": " / ".join(sorted(m for m in machines if m))})
    def median_cost(by: dict[tuple[str, str], list[float]], r: dict[str, Any]) -> float | None:
        return _median(by.get((r["control"], r["method"])) or [
            c for (_, m), cs in by.items() if m == r["method"] for c in cs])

    rows = []
    for r in found:
        each, evals = median_cost(costs, r), median_cost(eval_costs, r)
        rows.append({"reference": r["reference"], "control": r["control"],
                     "method": r["method"], "seeds_done": " ".join(map(str, r["done"])),
                     "seeds_missing": " ".join(map(str, r["missing"])),
                     "machine": r["machine"], "minutes_each": _minutes(each),
                     "eval_minutes_each": _minutes(evals),
                     "missing_minutes": 0 if not r["missing"] else _minutes(
                         None if each is None else (each + (evals or 0.0)) * len(r["missing"]))})
    return rows


def write_cells(results: Path, rows: Sequence[dict[str, Any]]) -> Path:
    """``rows`` into ``<results>_cells.csv``; returns its path."""
    path = results.with_name(f"{results.name}_cells.csv")
    write_csv(path, COLUMNS, rows)
    return path


def format_rows(rows: Sequence[dict[str, Any]]) -> str:
    """``rows`` as lines for the console, and a last line with the missing trials' total."""
    lines = [f"{'reference':9s} {'control':12s} {'method':12s} {'done':6s} {'missing':8s} "
             f"{'min each':>8s} {'eval min':>8s} {'min left':>8s}"]
    total, unknown = 0.0, []
    for r in rows:
        lines.append(f"{r['reference']:9s} {r['control']:12s} {r['method']:12s} "
                     f"{r['seeds_done'] or '-':6s} {r['seeds_missing'] or '-':8s} "
                     f"{r['minutes_each']!s:>8s} {r['eval_minutes_each']!s:>8s} "
                     f"{r['missing_minutes']!s:>8s}")
        if r["seeds_missing"]:
            if r["missing_minutes"] == "":
                unknown.append(f"{r['reference']}/{r['method']}")
            else:
                total += float(r["missing_minutes"])
    missing = sum(len(r["seeds_missing"].split()) for r in rows)
    lines.append(f"{missing} trials missing: {total / 60:.1f} core-hours of timed stages and "
                 f"evaluations"
                 + (f", and untimed: {', '.join(unknown)}" if unknown else ""))
    return "\n".join(lines)
