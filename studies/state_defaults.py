"""What does a state-track default cost in score? One method's trials under two configs (for
example the default batch of 64 against 256), paired per seed from the same start.

    python -m studies.state_defaults \\
        --a results/racing_benchmark_state/novice-steer_pedals-state --label-a "batch 64" \\
        --b results/racing_state_defaults/batch256/novice-steer_pedals-state \\
        --label-b "batch 256" --method regq --out results/racing_state_defaults.csv

For each seed in both cells, the method's ``evaluation_<track>.json`` of each config: the
score (% of the default bot, the mean over the fixed set) and the paired difference ``b - a``
per episode, averaged over the set. Over the seeds: the mean difference with its whole-seed
bootstrap and t-intervals, the seed SD and the difference a paired t-test detects with 80%
power (:func:`regq_agent.stats.seed_estimate`), and each config's epochs time per trial
(``summary.json``). Seeds pair only when both trials started from the same pretrained actor
(their ``pretrained_sha256``). Where every seed's starts differ (a config that changes
pretraining: its batch size is the RL stage's too), the seeds of each config are independent
samples and the difference of the means gets Welch's t-interval instead.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from regq_agent.cli import UsageError, run_command
from regq_agent.stats import paired_gain, pct_of, seed_estimate
from regq_envs.atomic import write_csv

COLUMNS = ("track", "seeds", "a", "b", "a_pct_bot", "b_pct_bot", "b_minus_a", "ci_lo", "ci_hi",
           "t_lo", "t_hi", "seed_sd", "detectable_diff", "per_seed_a", "per_seed_b",
           "a_epochs_min", "b_epochs_min", "starts")


def trials(cell: Path, method: str) -> dict[int, Path]:
    """``{seed: trial folder}`` of ``method`` (``seed<S>/peer_<method>``) in ``cell``."""
    found = {int(p.parent.name.removeprefix("seed")): p
             for p in sorted(cell.glob(f"seed*/peer_{method}")) if p.is_dir()}
    if not found:
        raise UsageError(f"{cell}: no seed*/peer_{method} trials")
    return found


def _evaluation(trial: Path, track: str) -> dict[str, Any]:
    path = trial / f"evaluation_{track}.json"
    if not path.exists():
        raise UsageError(f"{path}: missing (evaluate the trial first)")
    return json.loads(path.read_text())


def _epochs_min(trial: Path) -> float:
    return round(json.loads((trial / "summary.json").read_text())["timings_s"]["epochs"] / 60, 1)


def welch(a: np.ndarray, b: np.ndarray, power: float = 0.8) -> dict[str, float]:
    """``mean(b) - mean(a)`` of two independent sets of seed means with Welch's 95%
    t-interval, the pooled seed SD and the difference Welch's test detects with ``power``."""
    from scipy.stats import t as student

    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    se = float(np.sqrt(va + vb))
    df = (va + vb) ** 2 / (va ** 2 / (len(a) - 1) + vb ** 2 / (len(b) - 1)) if se > 0 else 1.0
    diff, q = float(b.mean() - a.mean()), float(student.ppf(0.975, df))
    return {"b_minus_a": diff, "t_lo": diff - q * se, "t_hi": diff + q * se,
            "seed_sd": float(np.sqrt((a.var(ddof=1) + b.var(ddof=1)) / 2)),
            "detectable_diff": (q + float(student.ppf(power, df))) * se}


def compare(a: dict[int, Path], b: dict[int, Path], track: str, label_a: str,
            label_b: str) -> dict[str, Any]:
    """The row of ``track`` over the seeds both configs have (see the module's doc): paired
    per seed where every seed's two trials share their start, else (every start differs, as
    when the config changes pretraining) the two configs' seeds as independent samples."""
    seeds = sorted(set(a) & set(b))
    if len(seeds) < 2:
        raise UsageError(f"{len(seeds)} seed(s) in both: a comparison needs 2 or more")
    ev = {s: (_evaluation(a[s], track), _evaluation(b[s], track)) for s in seeds}
    same = [ea["pretrained_sha256"] == eb["pretrained_sha256"] for ea, eb in ev.values()]
    if any(same) and not all(same):
        s = seeds[same.index(False)]
        raise UsageError(f"seed {s}: {a[s]} started from {ev[s][0]['pretrained_sha256']}, "
                         f"{b[s]} from {ev[s][1]['pretrained_sha256']}, while other seeds "
                         "share their start: pair all seeds or none")
    for s, (ea, eb) in ev.items():
        if ea["returns"]["bot"] != eb["returns"]["bot"]:
            raise UsageError(f"seed {s}: the bot's returns differ: not the same episodes")
    bot = np.array([ev[s][0]["returns"]["bot"] for s in seeds])
    ra = np.array([ev[s][0]["returns"]["actor"] for s in seeds])
    rb = np.array([ev[s][1]["returns"]["actor"] for s in seeds])
    pa, pb = pct_of(ra, bot).mean(axis=1), pct_of(rb, bot).mean(axis=1)
    row: dict[str, Any] = {"track": track, "seeds": " ".join(map(str, seeds)), "a": label_a,
                           "b": label_b, "a_pct_bot": pa.mean(), "b_pct_bot": pb.mean()}
    if all(same):
        est = seed_estimate(paired_gain(rb, ra, bot))
        row |= {"b_minus_a": est.point, "ci_lo": est.lo, "ci_hi": est.hi, "t_lo": est.t_lo,
                "t_hi": est.t_hi, "seed_sd": est.seed_sd, "detectable_diff": est.detectable,
                "starts": "same (pretrained_sha256): paired per seed"}
    else:
        row |= {**welch(pa, pb), "ci_lo": None, "ci_hi": None,
                "starts": "differ (the config changes pretraining): independent seeds, Welch"}
    row = {k: round(float(v), 1) if isinstance(v, float | np.floating) else v
           for k, v in row.items()}
    return {**row, "per_seed_a": " ".join(f"{x:.1f}" for x in pa),
            "per_seed_b": " ".join(f"{x:.1f}" for x in pb),
            "a_epochs_min": " ".join(str(_epochs_min(a[s])) for s in seeds),
            "b_epochs_min": " ".join(str(_epochs_min(b[s])) for s in seeds)}


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m studies.state_defaults``."""
    parser = argparse.ArgumentParser(prog="python -m studies.state_defaults",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--a", type=Path, required=True, help="the first config's matrix cell")
    parser.add_argument("--b", type=Path, required=True, help="the second config's cell")
    parser.add_argument("--label-a", default="a")
    parser.add_argument("--label-b", default="b")
    parser.add_argument("--method", default="regq")
    parser.add_argument("--tracks", nargs="+", default=["default", "technical", "flowing"])
    parser.add_argument("--out", type=Path, default=Path("results/racing_state_defaults.csv"))
    args = parser.parse_args(argv)

    def body(_: Sequence[str] | None) -> int:
        a, b = trials(args.a, args.method), trials(args.b, args.method)
        rows = [compare(a, b, t, args.label_a, args.label_b) for t in args.tracks]
        write_csv(args.out, COLUMNS, rows)
        for r in rows:
            print(f"{r['track']:>9}: {r['a']} {r['a_pct_bot']}, {r['b']} {r['b_pct_bot']} "
                  f"(% of the bot); {r['b']} - {r['a']} {r['b_minus_a']:+} points, t 95% CI "
                  f"[{r['t_lo']}, {r['t_hi']}], seed SD {r['seed_sd']}, detectable "
                  f"{r['detectable_diff']} ({r['seeds'].count(' ') + 1} seeds)")
        print(f"wrote {args.out}")
        return 0

    return run_command(body)


if __name__ == "__main__":
    raise SystemExit(main())
