"""The driver rows of committed evaluations, driven again on new envs and compared.

    python -m studies.recheck results/racing_benchmark          # check
    python -m studies.recheck results/racing_benchmark --fix    # and repair

Every ``evaluation*.json`` under the given folders (:mod:`regq_agent.racing.evaluate`) holds
the rows of two drivers that need no network: the run's ``reference`` and the default
``bot``. Runs of one env config and evaluation set must hold the same rows. They are driven
here once per env config, track and set on new envs (nothing driven before on them), and each
file's rows are compared exactly, per episode (return, recoveries, laps).

``--fix`` rewrites a file whose rows differ: those rows (returns, recoveries, laps,
recovery causes) become the new drive's, its ``stats`` are recomputed from its returns as
``evaluate`` computes them, and a note names the episodes that changed. The actors' rows are
left as they are (driving them needs the run's checkpoint). The exit status is 1 when rows
differ and were not fixed, else 0.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from regq_agent.cli import Parser, UsageError, run_command
from regq_agent.racing.actors import drive_reference
from regq_agent.racing.config import RacingConfig, from_dict
from regq_agent.racing.data import run_env_kwargs
from regq_agent.racing.evaluate import estimates, record_rows
from regq_agent.stats import BOOTSTRAP_REPS
from regq_envs.atomic import write_json
from regq_envs.racing.evaluation import evaluation_set

__all__ = ["DRIVERS", "recheck"]

#: the rows checked: the run's reference and the default bot
DRIVERS = ("reference", "bot")


def _config(file: Path) -> RacingConfig:
    """The racing config of the run an evaluation file belongs to (its folder's
    ``config.json``; a SAC run's keeps it under ``racing_config``)."""
    path = file.parent / "config.json"
    if not path.is_file():
        raise UsageError(f"{file}: no config.json beside it, so its env is not known")
    raw = json.loads(path.read_text())
    return from_dict(raw.get("racing_config", raw))


def _key(cfg: RacingConfig, ev: dict[str, Any], driver: str) -> str:
    """What the driver's rows depend on: the env (as the driver's own), track, steps, set."""
    env = run_env_kwargs(cfg.replace(reference=ev["reference"] if driver == "reference"
                                     else "bot"))
    env["track"] = ev["track"]
    return repr((ev.get("env_id"), sorted(env.items()), ev["steps"], ev["set"]["seeds"],
                 ev["set"]["start_progress"]))


def _differing(ev: dict[str, Any], driver: str, new: dict[str, list[Any]]) -> list[int]:
    """Episodes whose return, recoveries or laps differ from ``new``'s."""
    k = len(new["returns"])
    old = {f: ev[f][driver] or [None] * k for f in ("returns", "recoveries", "laps")}
    return [i for i in range(k) if any(old[f][i] != new[f][i] for f in old)]


def _fixed(ev: dict[str, Any], driver: str, new: dict[str, list[Any]],
           episodes: list[int]) -> dict[str, Any]:
    """``ev`` with ``driver``'s rows replaced by ``new`` and its statistics recomputed."""
    out = json.loads(json.dumps(ev))
    for field, rows in new.items():
        out.setdefault(field, {})[driver] = rows
    returns = {k: np.array([v]) for k, v in out["returns"].items() if v is not None}
    boot = out.get("bootstrap", {})
    out["stats"] = estimates(returns, int(boot.get("seed", 0)),
                             int(boot.get("reps", BOOTSTRAP_REPS)))
    changes = ", ".join(f"{i} ({ev['returns'][driver][i]:.1f} -> {new['returns'][i]:.1f})"
                        for i in episodes)
    out.setdefault("notes", []).append(
        f"{driver}: rows driven again on new envs (python -m studies.recheck "
        f"--fix); episodes changed: {changes}")
    return out


def recheck(paths: Sequence[Path], fix: bool = False,
            drivers: Sequence[str] = DRIVERS) -> list[tuple[Path, str, list[int]]]:
    """Drive each driver once per env config, track and set on new envs and compare every
    evaluation file's rows under ``paths``; with ``fix``, rewrite the files that differ.

    Returns:
        ``(file, driver, episodes)`` for every file whose rows differed (fixed or not).
    """
    files = sorted({f for p in map(Path, paths)
                    for f in ([p] if p.is_file() else p.rglob("evaluation*.json"))})
    if not files:
        raise UsageError(f"no evaluation files under {', '.join(map(str, paths))}")
    groups: dict[str, list[tuple[Path, dict[str, Any]]]] = {}
    configs: dict[str, tuple[RacingConfig, dict[str, Any], str]] = {}
    for f in files:
        ev = json.loads(f.read_text())
        if "returns" not in ev or "set" not in ev:
            continue  # not an evaluation record (e.g. a noise floor)
        cfg = _config(f)
        for driver in drivers:
            if ev["returns"].get(driver) is None:
                continue
            key = _key(cfg, ev, driver)
            groups.setdefault(key, []).append((f, ev))
            configs.setdefault(key, (cfg, ev, driver))
    found: list[tuple[Path, str, list[int]]] = []
    for key, members in groups.items():
        cfg, ev, driver = configs[key]
        s = ev["set"]
        eval_set = evaluation_set(len(s["seeds"]), s["seeds"][0])
        if [e.options["start_progress"] for e in eval_set] != s["start_progress"]:
            raise UsageError(f"{members[0][0]}: an evaluation set this version does not build")
        reference = ev["reference"] if driver == "reference" else "bot"
        new = record_rows(drive_reference(cfg, eval_set, ev["steps"], ev["track"], reference))
        print(f"{driver} ({reference}) on {ev['track']}, {len(members)} files:")
        for f, member in members:
            episodes = _differing(member, driver, new)
            if not episodes:
                continue
            found.append((f, driver, episodes))
            print(f"  {f}: episodes {episodes} differ" + (", fixed" if fix else ""))
            if fix:
                write_json(f, _fixed(json.loads(f.read_text()), driver, new, episodes))
    print(f"{len(files)} files; {len(found)} with rows that differ from a drive on new envs")
    return found


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m studies.recheck PATH ... [--fix]``."""
    parser = Parser(prog="python -m studies.recheck",
                    description=__doc__.splitlines()[0])
    parser.add_argument("paths", type=Path, nargs="+",
                        help="evaluation files or folders searched for them")
    parser.add_argument("--fix", action="store_true",
                        help="rewrite the rows that differ (and the files' statistics)")
    parser.add_argument("--drivers", nargs="+", choices=DRIVERS, default=list(DRIVERS),
                        help="which rows to check")
    args = parser.parse_args(argv)
    for p in args.paths:
        if not p.exists():
            raise UsageError(f"{p}: no such file or folder")
    found = recheck(args.paths, args.fix, args.drivers)
    return 1 if found and not args.fix else 0


if __name__ == "__main__":
    raise SystemExit(run_command(main))
