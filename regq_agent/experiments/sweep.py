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
from pathlib import Path
from typing import Any

import numpy as np

from regq_agent.cli import Parser, UsageError, invoked_as
from regq_agent.experiments.trials import run_trials
from regq_agent.racing.config import RacingConfig
from regq_agent.racing.config_cli import add_config_arguments, config_from_args
from regq_agent.racing.greedy import CHECKPOINT, EpisodeResult, read_metrics
from regq_agent.racing.presets import PRESETS
from regq_agent.racing.sac import read_eval
from regq_agent.runlock import hold_run
from regq_envs.atomic import write_csv, write_json

DEFAULT_ALPHAS = (100.0, 0.25, 0.1, 0.05, 0.01, 0.0)
SWEEP_COLUMNS = ("alpha", "max_R", "pct_max_R", "epoch_max_R", "max_mean_R", "pct_max_mean_R",
                 "epoch_max_mean_R", "max_mean_R_rl", "pct_max_mean_R_rl", "pct_pretrained_mean",
                 "epoch_max_mean_R_rl",
                 "preset", "seeds", "epochs", "samples_per_trial")
EFFICIENCY_COLUMNS = ("method", "alpha", "samples", "seeds", "episodes", "mean_pct_of_bot",
                      "std_pct_of_bot")


#: The ablation of the default (cpu) RL stage: variant -> (what it tests, config changes).
#: Each undoes one deviation from the paper, or adds one option that is off by default;
#: ``faithful`` is the paper's RL stage at the same scale (preset ``cpu_paper``).
ABLATIONS: dict[str, tuple[str, dict[str, Any]]] = {
    "default": ("the cpu preset", {}),
    "faithful": ("the paper's RL stage (preset cpu_paper)", {
        "rho_form": "paper", "alpha": 0.25, "boundary_weight": 1.0,
        "actor_dataset_share": 0.0, "actor_lr": 1e-4}),
    "rho_paper": ("rho of eq. (8) instead of L2 (alpha 0.25, the paper's)", {
        "rho_form": "paper", "alpha": 0.25}),
    "boundary_on": ("with the boundary samples Q(x, +-1) = 0", {"boundary_weight": 1.0}),
    "no_dataset": ("actor batches from the replay only", {"actor_dataset_share": 0.0}),
    "actor_lr_1e-4": ("actor lr 1e-4 (Table I)", {"actor_lr": 1e-4}),
    "alpha_1": ("alpha 1: the Q term about as strong as the regulariser", {"alpha": 1.0}),
    "no_q_term": ("imitation only: w = 1, alpha 1000 (the critic's gradient ~0.1%)", {
        "weight_form": "constant", "alpha": 1000.0}),
    "explore": ("+2 exploration episodes per epoch (steering noise std 0.04)", {
        "explore_episodes": 2}),
    "actor_ema": ("acting actor = EMA of the learner (0.01 per step)", {
        "rl_soft_update": 0.01}),
    "slow_ema": ("acting actor = EMA of the learner (0.001 per step, ~2/3 of an epoch)", {
        "rl_soft_update": 0.001}),
    "explore_slow_ema": ("+2 exploration episodes and the 0.001 EMA together", {
        "explore_episodes": 2, "rl_soft_update": 0.001}),
    "explore_ema": ("+2 exploration episodes and the 0.01 EMA together", {
        "explore_episodes": 2, "rl_soft_update": 0.01}),
    "explore_alpha_1": ("+2 exploration episodes, alpha 1: the critic's term, now fed "
                        "action variation, about as strong as the regulariser", {
                            "explore_episodes": 2, "alpha": 1.0}),
    "keep_best": ("keep the best-tested actor: restore it after a test round below the "
                  "best so far", {"rl_keep_best": True}),
    "explore_keep_best": ("+2 exploration episodes, keeping the best-tested actor", {
        "explore_episodes": 2, "rl_keep_best": True}),
    "explore_lr_1e-4": ("+2 exploration episodes, actor lr 1e-4 (the dataset share kept): a "
                        "step large enough to undo the under-steering", {
                            "explore_episodes": 2, "actor_lr": 1e-4}),
}


def variant_name(alpha: float) -> str:
    """The trial folder name of an alpha of the sweep."""
    return f"alpha{alpha:g}"


def trial_dir(out: Path, alpha: float | str, seed: int) -> Path:
    """``<out>/seed<S>/<name>``; a float names the alpha sweep's trial ``alpha<A>``."""
    name = alpha if isinstance(alpha, str) else variant_name(alpha)
    return out / f"seed{seed}" / name


def pretrained_dir(out: Path, seed: int) -> Path:
    return out / f"seed{seed}" / "pretrained"


def _finished(run: Path, cfg: RacingConfig) -> bool:
    summary = run / "summary.json"
    if not summary.exists():
        return False
    # a longer run (e.g. the 10-epoch default run in a 4-epoch sweep) holds the shorter one
    return json.loads(summary.read_text()).get("epochs_tested", 0) >= cfg.epochs + 1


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

    from regq_agent.racing.greedy import train

    torch.set_num_threads(cfg.torch_threads)
    run = pretrained_dir(out, cfg.seed)
    if not _pretrained(out, cfg.seed):
        train(cfg.replace(stop_after_pretrain=True), run, resume=(run / CHECKPOINT).exists())
    return str(run)


def run_trial(cfg: RacingConfig, out: Path, name: str | None = None) -> str:
    """One trial (an alpha or a named variant) of one seed from its seed's pretrained actor
    (method ``sac``: from scratch, its own stages); resumes if interrupted, continues if it has
    fewer epochs than ``cfg.epochs``."""
    from regq_agent.racing.greedy import train

    run = trial_dir(out, name or cfg.alpha, cfg.seed)
    if not _finished(run, cfg):
        resume = (run / CHECKPOINT).exists()
        start = None if resume or cfg.method == "sac" else pretrained_dir(out, cfg.seed)
        train(cfg, run, resume=resume, init_from=start)
    return str(run)


def _map(fn: Callable[..., str], jobs: Sequence[tuple[Any, ...]], workers: int,
         ray_address: str | None) -> list[str]:
    threads = jobs[0][0].torch_threads if jobs else 1
    return run_trials(fn, jobs, workers, ray_address, threads_per_trial=threads)


def run_pretraining(base: RacingConfig, seeds: Sequence[int], out: Path, workers: int,
                    ray_address: str | None) -> None:
    """The alpha-free stages of every seed that lacks them."""
    pending = [s for s in seeds if not _pretrained(out, s)]
    pre_threads = base.torch_threads * max(1, workers // max(1, len(pending))) if (
        ray_address is None) else base.torch_threads
    _map(run_pretrained, [(base.replace(seed=s, torch_threads=pre_threads), out)
                          for s in pending], min(workers, max(1, len(pending))), ray_address)


def sweep(base: RacingConfig, alphas: Sequence[float], seeds: Sequence[int], out: Path,
          workers: int = 1, ray_address: str | None = None,
          table: Path | None = None) -> list[dict[str, Any]]:
    """Run every trial (skipping finished ones), then write the table and the plots."""
    out.mkdir(parents=True, exist_ok=True)
    with hold_run(out):  # one sweep per folder; each trial holds its own
        write_json(out / "sweep.json",
                   {"alphas": list(alphas), "seeds": list(seeds), "base": base.to_dict()})
        run_pretraining(base, seeds, out, workers, ray_address)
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
                tests += [r for r in t if r.epoch <= base.epochs]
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
            "pct_pretrained_mean": round(100 * means[0] / bot_mean, 2) if 0 in means else "",
            "epoch_max_mean_R_rl": best_rl if best_rl is not None else "",
            "preset": base.preset,
            "seeds": " ".join(str(s) for s in used), "epochs": max(epochs),
            "samples_per_trial": (max(epochs) + 1) * base.n_testing_episodes
            * base.l_testing_episodes,
        })
    table = table or out / "racing_alpha_sweep.csv"
    write_csv(table, SWEEP_COLUMNS, rows)
    if curves:
        from regq_agent.experiments.plots import plot_epochs

        seeds_used = sorted(bot_by_seed)
        title = f"{base.env_id} alpha sweep, preset {base.preset}, seeds {seeds_used}"
        plot_epochs(table.with_name("racing_alpha_sweep_all.png"), curves, bots, title=title)
        ranked = sorted(rows, key=best_alpha_key)
        largest = max(rows, key=lambda r: r["alpha"])
        pair = {f"alpha={ranked[0]['alpha']:g} (best)": curves[f"alpha={ranked[0]['alpha']:g}"]}
        pair[f"alpha={largest['alpha']:g} (largest)"] = curves[f"alpha={largest['alpha']:g}"]
        plot_epochs(table.with_name("racing_alpha_sweep_best_vs_largest.png"), pair, bots,
                    title=title, band=True)
    return rows


ABLATION_COLUMNS = ("variant", "what", "seeds", "epochs", "pct_pretrained_mean",
                    "pct_best_mean_rl", "gain_best_rl", "gain_best_rl_std", "pct_last_mean",
                    "gain_last", "gain_last_std", "seeds_vs_fixed", "gain_best_vs_fixed",
                    "gain_best_vs_fixed_std", "gain_last_vs_fixed", "gain_last_vs_fixed_std")
#: A seed's pretrained actor, unchanged, driven on every epoch's episode seeds (written by
#: ``python -m studies.output_gain --run <out>/seed<S>/pretrained --gains 1
#: --epochs 0 1 ... --out <out>/seed<S>/pretrained_rounds.csv``): the same-seeds baseline of each
#: epoch.
PRETRAINED_ROUNDS = "pretrained_rounds.csv"


def fixed_rounds(seed_dir: Path) -> dict[int, list[float]]:
    """Epoch -> the episode returns of a seed's unchanged pretrained actor on that epoch's
    episode seeds, from ``seed_dir``'s :data:`PRETRAINED_ROUNDS` ({} without one)."""
    path = seed_dir / PRETRAINED_ROUNDS
    if not path.exists():
        return {}
    rounds: dict[int, list[float]] = {}
    with path.open(newline="") as f:
        for r in csv.DictReader(f):
            if float(r["gain"]) == 1.0:
                rounds.setdefault(int(r["epoch"]), []).append(float(r["total_reward"]))
    return rounds


def fixed_baseline_applies(rounds: dict[int, list[float]],
                           returns: dict[int, list[float]]) -> bool:
    """Whether ``rounds`` (:func:`fixed_rounds`) is the baseline of a trial with per-epoch
    episode ``returns``: it covers every epoch, and its epoch-0 round is the trial's own,
    episode for episode (the same pretrained actor)."""
    return (all(e in rounds for e in returns) and len(rounds[0]) == len(returns[0])
            and bool(np.allclose(sorted(rounds[0]), sorted(returns[0]), atol=0.1)))


def _mean_std(values: list[float]) -> tuple[float | str, float | str]:
    """Mean and std over seeds of per-seed ``values``; the std is ``""`` for one seed (a
    spread over seeds needs two), both ``""`` for none."""
    if not values:
        return "", ""
    std: float | str = round(float(np.std(values)), 2) if len(values) > 1 else ""
    return round(float(np.mean(values)), 2), std


def ablate(base: RacingConfig, variants: Sequence[str], seeds: Sequence[int], out: Path,
           workers: int = 1, ray_address: str | None = None,
           table: Path | None = None) -> list[dict[str, Any]]:
    """Run the :data:`ABLATIONS` variants named in ``variants`` on ``base`` for every seed
    (resumable, sharing each seed's pretraining with the sweep in ``out``), then write the table
    of :func:`aggregate_ablation`."""
    unknown = sorted(set(variants) - set(ABLATIONS))
    if unknown:
        raise UsageError(f"unknown ablation variants {unknown}; known: {sorted(ABLATIONS)}")
    out.mkdir(parents=True, exist_ok=True)
    with hold_run(out):  # one sweep per folder; each trial holds its own
        write_json(out / "ablation.json",
                   {"variants": list(variants), "seeds": list(seeds), "base": base.to_dict()})
        run_pretraining(base, seeds, out, workers, ray_address)
        jobs = [(base.replace(seed=s, **ABLATIONS[v][1]), out, f"ablation_{v}") for s in seeds
                for v in variants]
        _map(run_trial, jobs, workers, ray_address)
        return aggregate_ablation(out, table)


def aggregate_ablation(out: Path, table: Path | None = None) -> list[dict[str, Any]]:
    """One row per variant: the RL stage's gain over the pretrained actor, in points of the
    bot's mean, per seed then mean and std over seeds (each seed against its own epoch 0 on the
    same episode seeds; no std from one seed): at the best epoch after epoch 0 and at the last
    epoch. Only trials with all of the base's epochs count; longer trials count up to the
    base's epochs.

    Where ``<out>/seed<S>/pretrained_rounds.csv`` holds the seed's unchanged pretrained actor
    driven on every epoch's episode seeds (:data:`PRETRAINED_ROUNDS`), the ``*_vs_fixed``
    columns give each epoch's gain over that actor on the same episodes instead of over epoch 0
    (which took other episode seeds), for the trials whose epoch 0 it reproduces."""
    spec = json.loads((out / "ablation.json").read_text())
    base = RacingConfig.from_dict(spec["base"])
    rows = []
    fixed = {seed: fixed_rounds(out / f"seed{seed}") for seed in spec["seeds"]}
    for v in spec["variants"]:
        pre, best, last, used = [], [], [], []
        fixed_seeds, best_fixed, last_fixed = [], [], []
        for seed in spec["seeds"]:
            run = trial_dir(out, f"ablation_{v}", seed)
            if not (run / "metrics.csv").exists():
                continue
            bot, tests = read_metrics(run)
            bot_mean = float(np.mean([b.total_reward for b in bot]))
            returns = {e: [r.total_reward for r in tests if r.epoch == e]
                       for e in sorted({r.epoch for r in tests if r.epoch <= base.epochs})}
            means = {e: 100 * float(np.mean(x)) / bot_mean for e, x in returns.items()}
            if len(means) < base.epochs + 1:  # unfinished: left out until it has every epoch
                continue
            used.append(seed)
            pre.append(means[0])
            best.append(max(m for e, m in means.items() if e >= 1))
            last.append(means[max(means)])
            rounds = fixed[seed]
            if fixed_baseline_applies(rounds, returns):
                diff = {e: m - 100 * float(np.mean(rounds[e])) / bot_mean
                        for e, m in means.items()}
                fixed_seeds.append(seed)
                best_fixed.append(max(d for e, d in diff.items() if e >= 1))
                last_fixed.append(diff[max(diff)])
        if not used:
            continue
        gain_best = _mean_std(list(np.subtract(best, pre)))
        gain_last = _mean_std(list(np.subtract(last, pre)))
        best_vs_fixed, last_vs_fixed = _mean_std(best_fixed), _mean_std(last_fixed)
        rows.append({
            "variant": v, "what": ABLATIONS.get(v, ("?",))[0],
            "seeds": " ".join(map(str, used)), "epochs": base.epochs,
            "pct_pretrained_mean": round(float(np.mean(pre)), 2),
            "pct_best_mean_rl": round(float(np.mean(best)), 2),
            "gain_best_rl": gain_best[0], "gain_best_rl_std": gain_best[1],
            "pct_last_mean": round(float(np.mean(last)), 2),
            "gain_last": gain_last[0], "gain_last_std": gain_last[1],
            "seeds_vs_fixed": " ".join(map(str, fixed_seeds)),
            "gain_best_vs_fixed": best_vs_fixed[0],
            "gain_best_vs_fixed_std": best_vs_fixed[1],
            "gain_last_vs_fixed": last_vs_fixed[0],
            "gain_last_vs_fixed_std": last_vs_fixed[1],
        })
    write_csv(table or out / "racing_ablation.csv", ABLATION_COLUMNS, rows)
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
        for samples, pcts in read_eval(run).items():
            for pct in pcts:
                add("SB3 SAC CnnPolicy (pixels, reward only)", "", samples, seed, pct)
    rows = []
    for (m, a, n), pts in sorted(points.items(), key=lambda kv: (kv[0][0], str(kv[0][1]),
                                                                 kv[0][2])):
        values = [v for _, v in pts]
        rows.append({"method": m, "alpha": a, "samples": n,
                     "seeds": " ".join(map(str, sorted({s for s, _ in pts}))),
                     "episodes": len(values), "mean_pct_of_bot": round(float(np.mean(values)), 2),
                     "std_pct_of_bot": round(float(np.std(values)), 2)})
    write_csv(table, EFFICIENCY_COLUMNS, rows)
    from regq_agent.experiments.plots import plot_sample_efficiency

    plot_sample_efficiency(table.with_suffix(".png"), rows, best_alpha, base.preset, floors or {},
                           base.env_id)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog=f"{invoked_as()} sweep",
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
    parser.add_argument("--ablation", nargs="*", default=None, metavar="VARIANT",
                        help="run the ablation of the default RL stage instead of the alphas: "
                             f"these variants (none given: all of {', '.join(ABLATIONS)})")
    add_config_arguments(parser, RacingConfig, skip=("preset", "alpha", "seed"))
    args = parser.parse_args(argv)
    if args.ablation is not None and args.aggregate_only:
        rows = aggregate_ablation(args.out, args.table)
    elif args.aggregate_only:
        rows = aggregate(args.out, args.table)
    elif args.ablation is not None:
        base = config_from_args(args)
        if "torch_threads" not in vars(args):
            base = base.replace(torch_threads=max(1, (os.cpu_count() or 1) // max(args.jobs, 1)))
        rows = ablate(base, args.ablation or list(ABLATIONS), args.seeds, args.out, args.jobs,
                      args.ray, args.table)
    else:
        base = config_from_args(args)
        if "torch_threads" not in vars(args):  # one trial per core by default
            base = base.replace(torch_threads=max(1, (os.cpu_count() or 1) // max(args.jobs, 1)))
        rows = sweep(base, args.alphas, args.seeds, args.out, args.jobs, args.ray, args.table)
    for row in rows:
        print(json.dumps(row))
    return 0
