"""The alpha x seed sweep of Table III, as local processes or Ray tasks, resumable.

    python -m regq_agent.run sweep --alphas 100 0.25 0.1 0.05 0.01 0 --seeds 0 1 \
        --preset cpu --out runs/sweep --jobs 2
    python -m regq_agent.run sweep ... --ray auto          # each trial a task on a Ray cluster

Per seed, the stages that do not depend on alpha (bot baseline, dataset, feature fine-tuning,
actor pretraining) run once into ``<out>/seed<S>/pretrained``; every (alpha, seed) trial then
starts its epochs from that checkpoint into ``<out>/seed<S>/alpha<A>``. A finished trial (its
``summary.json`` has every epoch) is not rerun; an unfinished one resumes from its checkpoint.
The table and plots are rewritten from the trials' ``metrics.csv`` files by ``aggregate``.
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from regq_agent.cli import Parser
from regq_agent.config import PRESETS, RacingConfig, add_config_arguments, config_from_args
from regq_agent.greedy import CHECKPOINT, EpisodeResult, read_metrics
from regq_envs.atomic import write_csv, write_json

DEFAULT_ALPHAS = (100.0, 0.25, 0.1, 0.05, 0.01, 0.0)
SWEEP_COLUMNS = ("alpha", "max_R", "pct_max_R", "epoch_max_R", "max_mean_R", "pct_max_mean_R",
                 "epoch_max_mean_R", "max_mean_R_rl", "pct_max_mean_R_rl", "epoch_max_mean_R_rl",
                 "preset", "seeds", "epochs", "samples_per_trial")
EFFICIENCY_COLUMNS = ("method", "alpha", "samples", "seeds", "episodes", "mean_pct_of_bot",
                      "std_pct_of_bot")


def trial_dir(out: Path, alpha: float, seed: int) -> Path:
    return out / f"seed{seed}" / f"alpha{alpha:g}"


def pretrained_dir(out: Path, seed: int) -> Path:
    return out / f"seed{seed}" / "pretrained"


def _finished(run: Path, cfg: RacingConfig) -> bool:
    summary = run / "summary.json"
    if not summary.exists():
        return False
    return json.loads(summary.read_text()).get("epochs_tested") == cfg.epochs + 1


def _pretrained(out: Path, seed: int) -> bool:
    """Whether the seed's alpha-free stages are done (its checkpoint stopped after them)."""
    ckpt = pretrained_dir(out, seed) / CHECKPOINT
    if not ckpt.exists():
        return False
    from regq_agent.checkpoint import load_checkpoint

    return load_checkpoint(ckpt)["state"]["stage"] == "pretrain"


def run_pretrained(cfg: RacingConfig, out: Path) -> str:
    """The alpha-free stages of one seed (a trial of its own); returns its folder."""
    import torch

    from regq_agent.greedy import train

    torch.set_num_threads(cfg.torch_threads)
    run = pretrained_dir(out, cfg.seed)
    if not _pretrained(out, cfg.seed):
        train(cfg.replace(stop_after_pretrain=True), run, resume=(run / CHECKPOINT).exists())
    return str(run)


def run_trial(cfg: RacingConfig, out: Path) -> str:
    """One (alpha, seed) trial from its seed's pretrained actor; resumes if interrupted."""
    from regq_agent.greedy import train

    run = trial_dir(out, cfg.alpha, cfg.seed)
    if not _finished(run, cfg):
        resume = (run / CHECKPOINT).exists()
        train(cfg, run, resume=resume, init_from=None if resume else pretrained_dir(out, cfg.seed))
    return str(run)


def _map(fn: Callable[..., str], jobs: Sequence[tuple[RacingConfig, Path]], workers: int,
         ray_address: str | None) -> list[str]:
    if ray_address is not None:
        try:
            import ray
        except ImportError as exc:
            raise SystemExit("--ray needs the ray extra: pip install -e '.[ray]'") from exc
        if not ray.is_initialized():
            ray.init(address=None if ray_address == "local" else ray_address)
        remote = ray.remote(num_cpus=jobs[0][0].torch_threads)(fn) if jobs else None
        return ray.get([remote.remote(c, o) for c, o in jobs]) if remote else []
    if workers <= 1:
        return [fn(c, o) for c, o in jobs]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(fn, *zip(*jobs, strict=True)))


def sweep(base: RacingConfig, alphas: Sequence[float], seeds: Sequence[int], out: Path,
          workers: int = 1, ray_address: str | None = None,
          table: Path | None = None) -> list[dict[str, Any]]:
    """Run every trial (skipping finished ones), then write the table and the plots."""
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "sweep.json",
               {"alphas": list(alphas), "seeds": list(seeds), "base": base.to_dict()})
    # fewer pretraining jobs than workers: they share the idle cores' threads
    pending = [s for s in seeds if not _pretrained(out, s)]
    pre_threads = base.torch_threads * max(1, workers // max(1, len(pending))) if (
        ray_address is None) else base.torch_threads
    _map(run_pretrained, [(base.replace(seed=s, torch_threads=pre_threads), out)
                          for s in pending], min(workers, max(1, len(pending))), ray_address)
    jobs = [(base.replace(alpha=float(a), seed=s), out) for s in seeds for a in alphas]
    _map(run_trial, jobs, workers, ray_address)
    return aggregate(out, table)


def aggregate(out: Path, table: Path | None = None) -> list[dict[str, Any]]:
    """Table III from the trials' metrics: per alpha, over every seed's test episodes.

    ``max_R`` is the best single test episode, as % of the bot's best episode; ``max_mean_R`` the
    best epoch mean over all seeds' episodes of that epoch, as % of the bot's mean (Table III).
    ``max_mean_R_rl`` is the same over epochs >= 1 only: epoch 0 is the same pretrained actor
    for every alpha, so where it is every alpha's best epoch, this column tells them apart and
    picks the "best" alpha of the second plot.
    """
    spec = json.loads((out / "sweep.json").read_text())
    base = RacingConfig.from_dict(spec["base"])
    # read every trial first: the bot's numbers pool each seed's baseline once, for all alphas
    trials: dict[float, tuple[list[int], list[EpisodeResult]]] = {}
    bot_by_seed: dict[int, list[EpisodeResult]] = {}
    for alpha in spec["alphas"]:
        used, tests = [], []
        for seed in spec["seeds"]:
            run = trial_dir(out, alpha, seed)
            if (run / "metrics.csv").exists():
                bot, t = read_metrics(run)
                bot_by_seed.setdefault(seed, bot)
                used.append(seed)
                tests += t
        if tests:
            trials[alpha] = (used, tests)
    bots = [b for seed in sorted(bot_by_seed) for b in bot_by_seed[seed]]
    bot_mean = float(np.mean([b.total_reward for b in bots])) if bots else float("nan")
    bot_max = float(max(b.total_reward for b in bots)) if bots else float("nan")
    rows: list[dict[str, Any]] = []
    curves: dict[str, list[EpisodeResult]] = {}
    for alpha, (used, tests) in trials.items():
        curves[f"alpha={alpha:g}"] = tests
        best = max(tests, key=lambda r: r.total_reward)
        epochs = sorted({r.epoch for r in tests})
        means = {e: float(np.mean([r.total_reward for r in tests if r.epoch == e]))
                 for e in epochs}
        best_epoch = max(means, key=lambda e: means[e])
        rl = [e for e in epochs if e >= 1]
        best_rl = max(rl, key=lambda e: means[e]) if rl else None
        rows.append({
            "alpha": alpha, "max_R": round(best.total_reward, 1),
            "pct_max_R": round(100 * best.total_reward / bot_max, 2),
            "epoch_max_R": best.epoch, "max_mean_R": round(means[best_epoch], 1),
            "pct_max_mean_R": round(100 * means[best_epoch] / bot_mean, 2),
            "epoch_max_mean_R": best_epoch,
            "max_mean_R_rl": round(means[best_rl], 1) if best_rl is not None else "",
            "pct_max_mean_R_rl": round(100 * means[best_rl] / bot_mean, 2)
            if best_rl is not None else "",
            "epoch_max_mean_R_rl": best_rl if best_rl is not None else "",
            "preset": base.preset,
            "seeds": " ".join(str(s) for s in used), "epochs": max(epochs),
            "samples_per_trial": (max(epochs) + 1) * base.n_testing_episodes
            * base.l_testing_episodes,
        })
    table = table or out / "racing_alpha_sweep.csv"
    write_csv(table, SWEEP_COLUMNS, rows)
    if curves:
        from regq_agent.plots import plot_epochs

        seeds_used = sorted(bot_by_seed)
        title = f"RegQRacing-v0 alpha sweep, preset {base.preset}, seeds {seeds_used}"
        plot_epochs(table.with_name("racing_alpha_sweep_all.png"), curves, bots, title=title)
        ranked = sorted(rows, key=best_alpha_key)
        largest = max(rows, key=lambda r: r["alpha"])
        pair = {f"alpha={ranked[0]['alpha']:g} (best)": curves[f"alpha={ranked[0]['alpha']:g}"]}
        pair[f"alpha={largest['alpha']:g} (largest)"] = curves[f"alpha={largest['alpha']:g}"]
        plot_epochs(table.with_name("racing_alpha_sweep_best_vs_largest.png"), pair, bots,
                    title=title, band=True)
    return rows


def best_alpha_key(row: dict[str, Any]) -> tuple[float, float]:
    """Sort key, best first: the best epoch mean after epoch 0, then the best overall."""
    rl = row["max_mean_R_rl"]
    return (-(rl if rl != "" else -np.inf), -row["max_mean_R"])


def sample_efficiency(out: Path, sac_runs: Sequence[Path], table: Path,
                      best_alpha: float | None = None,
                      floors: dict[str, float] | None = None) -> list[dict[str, Any]]:
    """Mean test reward (% of the bot) against environment samples, for every method.

    Samples count every environment step the method had learned from before the measured
    episodes: for the sweep's actors ``dataset_size`` bot frames plus ``n_testing_episodes x
    l_testing_episodes`` per earlier epoch (the epoch-0 row is the pretrained actor, pure
    supervised learning); for SAC the steps it trained on (``eval.csv``'s ``samples``). The
    rows are written to ``table`` (CSV, ``EFFICIENCY_COLUMNS``) and plotted beside it (PNG).

    Args:
        out: a sweep folder (``sweep.json``, ``seed*/alpha*/metrics.csv``).
        sac_runs: folders of ``python -m regq_agent.run sac`` (``eval.csv``, ``config.json``).
        table: the CSV file to write.
        best_alpha: the sweep's best alpha (``aggregate``'s rows sorted by ``best_alpha_key``),
            marked in the plot.
        floors: label -> % of the bot of a trivial policy (e.g. never steering), drawn as
            horizontal lines.
    """
    spec = json.loads((out / "sweep.json").read_text())
    base = RacingConfig.from_dict(spec["base"])
    per_epoch = base.n_testing_episodes * base.l_testing_episodes
    points: dict[tuple[str, float | str, int], list[tuple[int, float]]] = {}

    def add(method: str, alpha: float | str, samples: int, seed: int, value: float) -> None:
        points.setdefault((method, alpha, samples), []).append((seed, value))

    for seed in spec["seeds"]:
        pre_done = False
        for alpha in spec["alphas"]:
            run = trial_dir(out, alpha, seed)
            if not (run / "metrics.csv").exists():
                continue
            bot, tests = read_metrics(run)
            bot_mean = float(np.mean([b.total_reward for b in bot]))
            for r in tests:
                value = 100.0 * r.total_reward / bot_mean
                if r.epoch == 0:
                    if not pre_done:  # the same actor in every alpha's epoch 0
                        add("pretrained actor (supervised)", "", base.dataset_size, seed, value)
                    continue
                add("regularised greedy AC", alpha, base.dataset_size + r.epoch * per_epoch,
                    seed, value)
            pre_done = True
    for run in sac_runs:
        seed = int(json.loads((run / "config.json").read_text())["seed"])
        with (run / "eval.csv").open() as f:
            for row in csv.DictReader(f):
                add("SB3 SAC CnnPolicy (pixels, reward only)", "", int(row["samples"]), seed,
                    float(row["pct_of_bot"]))
    rows = []
    for (m, a, n), pts in sorted(points.items(), key=lambda kv: (kv[0][0], str(kv[0][1]),
                                                                 kv[0][2])):
        values = [v for _, v in pts]
        rows.append({"method": m, "alpha": a, "samples": n,
                     "seeds": " ".join(map(str, sorted({s for s, _ in pts}))),
                     "episodes": len(values), "mean_pct_of_bot": round(float(np.mean(values)), 2),
                     "std_pct_of_bot": round(float(np.std(values)), 2)})
    write_csv(table, EFFICIENCY_COLUMNS, rows)
    from regq_agent.plots import plot_sample_efficiency

    plot_sample_efficiency(table.with_suffix(".png"), rows, best_alpha, base.preset, floors or {})
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="python -m regq_agent.run sweep",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--alphas", type=float, nargs="+", default=list(DEFAULT_ALPHAS))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--preset", choices=sorted(PRESETS), default="cpu")
    parser.add_argument("--out", type=Path, default=Path("runs/sweep"))
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                        help="local worker processes (each runs one trial at a time)")
    parser.add_argument("--ray", default=None, metavar="ADDRESS",
                        help="run trials as Ray tasks on this cluster ('auto', an address, or "
                             "'local' for a fresh local ray.init())")
    parser.add_argument("--table", type=Path, default=None,
                        help="where the CSV goes (default <out>/racing_alpha_sweep.csv)")
    parser.add_argument("--aggregate-only", action="store_true",
                        help="only rebuild the table and plots from finished trials")
    add_config_arguments(parser, RacingConfig, skip=("preset", "alpha", "seed"))
    args = parser.parse_args(argv)
    if args.aggregate_only:
        rows = aggregate(args.out, args.table)
    else:
        base = config_from_args(args)
        if "torch_threads" not in vars(args):  # one trial per core by default
            base = base.replace(torch_threads=max(1, (os.cpu_count() or 1) // max(args.jobs, 1)))
        rows = sweep(base, args.alphas, args.seeds, args.out, args.jobs, args.ray, args.table)
    for row in rows:
        print(json.dumps(row))
    return 0
