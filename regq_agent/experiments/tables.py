"""Regenerate every table and plot in results/README.md from the committed CSV files.

    python -m regq_agent.experiments.tables     # prints the markdown tables, rewrites the PNGs

Inputs (all in results/): ``mujoco_fig6.csv`` (Fig. 6; ``mujoco_fig6_100k.csv``, the earlier
100k-step run, is tabled beside it), every ``racing_*_seed*/`` and
``racing_paper_preset/*/`` run folder (``metrics.csv`` + ``config.json``, copied from
``runs/``) and the diagnostic runs in
``racing_probes/`` (the same files; each folder's ``config.json`` is its whole command), the
ablation's and the peers' trial folders (``racing_ablation/``, ``racing_peers/``: the layout
of ``--out``, with its ``ablation.json`` / ``peers.json``).
"""

from __future__ import annotations

import argparse
import csv
import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from regq_agent.experiments.compare import aggregate_peers, summarise
from regq_agent.experiments.fig6 import plot_fig6
from regq_agent.experiments.plots import plot_epochs
from regq_agent.experiments.sweep import (
    aggregate,
    aggregate_ablation,
    best_alpha_key,
    fixed_baseline_applies,
    fixed_rounds,
    sample_efficiency,
)
from regq_agent.mujoco.env import reference_mean_return
from regq_agent.racing.greedy import read_metrics

#: the repository's results folder, where the commands run from the repository root
RESULTS = Path("results")
VARIANTS = {"0": "alpha = 0 (DDPG)", "0.1": "alpha = 0.1", "decay": "alpha decay"}


def mujoco_table(path: Path, last_k: int = 3, plot: bool = True,
                 up_to: int | None = None) -> str:
    """Per task and variant: mean +- std over seeds of the mean of the last ``last_k`` evals
    (only those at or before ``up_to`` env steps, if given; and, with ``plot``, the Fig. 6
    PNGs rewritten from ``path``)."""
    rows = [r for r in csv.DictReader(path.open()) if up_to is None or int(r["steps"]) <= up_to]
    by: dict[tuple[str, str, int], list[tuple[int, float]]] = defaultdict(list)
    for r in rows:
        key = (r["env"], r["variant"], int(r["seed"]))
        by[key].append((int(r["steps"]), float(r["eval_return"])))
    envs = list(dict.fromkeys(r["env"] for r in rows))
    lines = ["| task | reference | " + " | ".join(VARIANTS.values()) + " |",
             "|---|---:|" + "---:|" * len(VARIANTS)]
    for env in envs:
        cells = []
        for variant in VARIANTS:
            finals = []
            for (e, v, _seed), curve in by.items():
                if e == env and v == variant:
                    curve.sort()
                    finals.append(np.mean([ret for _, ret in curve[-last_k:]]))
            cells.append("-" if not finals else f"{finals[0]:.0f} (1)" if len(finals) == 1
                         else f"{np.mean(finals):.0f} +- {np.std(finals):.0f} ({len(finals)})")
        ref = reference_mean_return(env)
        lines.append(f"| {env} | {ref:.0f} | " + " | ".join(cells) + " |")
    steps = max(int(r["steps"]) for r in rows)
    if plot:
        plot_fig6(path, str(path.parent / "mujoco_fig6"))
    return (f"Mean over the last {last_k} evaluations (up to {steps} env steps), mean +- std "
            f"over seeds (number of seeds):\n\n" + "\n".join(lines))


def racing_table(run: Path) -> str:
    """Table II (bot) and Table III (this run) from a run's metrics.csv; rewrites its fig3."""
    bot, tests = read_metrics(run)
    bot_mean = float(np.mean([r.total_reward for r in bot]))
    out = ["Bot (Table II): " + ", ".join(f"{r.total_reward:.0f}" for r in bot)
           + f"; mean {bot_mean:.0f}, max {max(r.total_reward for r in bot):.0f}", "",
           "| epoch | episodes' total reward | mean | % of bot | recoveries |",
           "|---:|---|---:|---:|---:|"]
    for e in sorted({r.epoch for r in tests}):
        ep = [r for r in tests if r.epoch == e]
        mean = float(np.mean([r.total_reward for r in ep]))
        out.append(f"| {e} | " + ", ".join(f"{r.total_reward:.0f}" for r in ep)
                   + f" | {mean:.0f} | {100 * mean / bot_mean:.1f} | "
                   + f"{sum(r.recoveries for r in ep)} |")
    best = max(tests, key=lambda r: r.total_reward)
    means = {e: np.mean([r.total_reward for r in tests if r.epoch == e])
             for e in {r.epoch for r in tests}}
    e_best = max(means, key=lambda e: means[e])
    bot_max = max(r.total_reward for r in bot)
    out += ["", f"max_R {best.total_reward:.0f} ({100 * best.total_reward / bot_max:.2f}% of "
            f"the bot's best, epoch {best.epoch}); max_mean_R {means[e_best]:.0f} "
            f"({100 * means[e_best] / bot_mean:.2f}%, epoch {e_best})"]
    cfg = json.loads((run / "config.json").read_text())
    plot_epochs(run / "fig3.png", {f"alpha={cfg['alpha']:g}": tests}, bot,
                title=f"{cfg.get('env_id', 'RegQRacing-v0')} ({cfg['track']}), preset "
                      f"{cfg['preset']}, seed {cfg['seed']}", bot_label=cfg.get("reference", "bot"))
    return "\n".join(out)


# fields that tell the probes apart, with the value runs made before the field existed
PROBE_FIELDS = {"steer_range": 0.25, "dataset_size": None, "dataset_steer_noise": None,
                "dataset_noise_corr_s": 0.0, "alpha": None, "actor_lr": None, "critic_lr": None,
                "rho_eps": None, "supervised_eps": None, "dataset_in_replay": False,
                "n_gd_update_critic": None, "n_gd_update_actor": None, "rho_form": "paper",
                "weight_form": "q_ref", "boundary_weight": 1.0, "actor_dataset_share": 0.0,
                "rl_soft_update": 1.0}


def _cell(value: object) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    return value if isinstance(value, str) else f"{value:g}"


def probes_table(folder: Path) -> str:
    """One row per diagnostic run: its distinguishing settings and each epoch's mean test
    reward as % of the bot's mean (epoch 0 = the pretrained actor)."""
    lines = ["| run | " + " | ".join(PROBE_FIELDS) + " | % of bot per epoch (0: pretrained) |",
             "|---|" + "---:|" * len(PROBE_FIELDS) + "---|"]
    for run in sorted(p for p in folder.iterdir() if (p / "metrics.csv").exists()):
        cfg = json.loads((run / "config.json").read_text())
        bot, tests = read_metrics(run)
        bot_mean = float(np.mean([r.total_reward for r in bot]))
        per_epoch = [100 * float(np.mean([r.total_reward for r in tests if r.epoch == e]))
                     / bot_mean for e in sorted({r.epoch for r in tests})]
        cells = [_cell(cfg.get(k, default)) for k, default in PROBE_FIELDS.items()]
        lines.append(f"| {run.name} | " + " | ".join(cells) + " | "
                     + ", ".join(f"{v:.1f}" for v in per_epoch) + " |")
    return "\n".join(lines)


def default_runs_table(runs: list[Path]) -> str:
    """The default runs of several seeds: each seed's pretrained actor (epoch 0), its best epoch
    mean after epoch 0 and its last epoch, as % of the bot's mean, and the RL stage's gain."""
    lines = ["| run | seed | epochs | pretrained (epoch 0) | best after epoch 0 (epoch) | "
             "gain, points | last epoch | last - pretrained |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    gains = []
    for run in runs:
        bot, tests = read_metrics(run)
        bot_mean = float(np.mean([r.total_reward for r in bot]))
        means = {e: 100 * float(np.mean([r.total_reward for r in tests if r.epoch == e]))
                 / bot_mean for e in sorted({r.epoch for r in tests})}
        if len(means) < 2:
            continue
        best = max((e for e in means if e >= 1), key=lambda e: means[e])
        last = max(means)
        gains.append(means[best] - means[0])
        seed = json.loads((run / "config.json").read_text())["seed"]
        lines.append(f"| {run.name} | {seed} | {last} | {means[0]:.1f} | {means[best]:.1f} "
                     f"({best}) | {means[best] - means[0]:+.1f} | {means[last]:.1f} | "
                     f"{means[last] - means[0]:+.1f} |")
    if len(gains) > 1:
        lines.append(f"\nGain at the best epoch after epoch 0: {np.mean(gains):+.1f} +- "
                     f"{np.std(gains):.1f} points (std over {len(gains)} seeds).")
    elif gains:
        lines.append(f"\nGain at the best epoch after epoch 0: {gains[0]:+.1f} points (one "
                     "seed: no spread over seeds).")
    return "\n".join(lines)


def epochs_table(runs: list[Path]) -> str:
    """Each trial's mean per epoch (% of the bot's mean) and, where its seed folder has the
    unchanged pretrained actor's rounds (``sweep.fixed_rounds``, the same episode seeds), each
    epoch's difference from it in points."""
    lines = ["| trial | seed | % of the bot per epoch (0, 1, ...) | minus the unchanged "
             "pretrained actor on the same episodes |", "|---|---:|---|---|"]
    for run in runs:
        bot, tests = read_metrics(run)
        bot_mean = float(np.mean([r.total_reward for r in bot]))
        returns = {e: [r.total_reward for r in tests if r.epoch == e]
                   for e in sorted({r.epoch for r in tests})}
        means = {e: 100 * float(np.mean(x)) / bot_mean for e, x in returns.items()}
        fixed = fixed_rounds(run.parent)
        diffs = (", ".join(f"{m - 100 * np.mean(fixed[e]) / bot_mean:+.1f}"
                           for e, m in means.items() if e >= 1)
                 if fixed_baseline_applies(fixed, returns) else "")
        seed = json.loads((run / "config.json").read_text())["seed"]
        lines.append(f"| {run.name} | {seed} | "
                     + ", ".join(f"{m:.1f}" for m in means.values()) + f" | {diffs} |")
    return "\n".join(lines)


def plus_minus(mean: float, std: float | str) -> str:
    """``"+m +- s"``, a mean over seeds with its std over seeds; ``"+m (one seed)"`` where there
    is no std (one seed has no spread over seeds to show)."""
    return f"{mean:+} +- {std}" if std != "" else f"{mean:+} (one seed)"


def ablation_table(rows: list[dict]) -> str:
    """The ablation of the default RL stage, from ``aggregate_ablation``'s rows."""
    lines = ["| variant | what | seeds | pretrained | best after epoch 0 | gain (+- std) | "
             "last epoch | last - pretrained (+- std) | same episodes: seeds, best gain, "
             "last gain |", "|---|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        fixed = (f"{r['seeds_vs_fixed']}: "
                 f"{plus_minus(r['gain_best_vs_fixed'], r['gain_best_vs_fixed_std'])}, "
                 f"{plus_minus(r['gain_last_vs_fixed'], r['gain_last_vs_fixed_std'])}"
                 if r["seeds_vs_fixed"] else "")
        lines.append(f"| {r['variant']} | {r['what']} | {r['seeds']} | "
                     f"{r['pct_pretrained_mean']} | {r['pct_best_mean_rl']} | "
                     f"{plus_minus(r['gain_best_rl'], r['gain_best_rl_std'])} | "
                     f"{r['pct_last_mean']} | "
                     f"{plus_minus(r['gain_last'], r['gain_last_std'])} | {fixed} |")
    return "\n".join(lines)


def sweep_table(rows: list[dict]) -> str:
    """Table III of the sweep, from ``aggregate``'s rows (which rewrote
    ``racing_alpha_sweep.csv`` and the two Fig. 3 plots from ``racing_sweep/seed*/alpha*/``)."""
    cols = ["alpha", "max_R", "pct_max_R", "epoch_max_R", "max_mean_R", "pct_max_mean_R",
            "epoch_max_mean_R", "pct_max_mean_R_rl", "epoch_max_mean_R_rl", "seeds", "epochs"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---:|" * len(cols)]
    lines += ["| " + " | ".join(str(r[c]) for c in cols) + " |" for r in rows]
    return "\n".join(lines)


def efficiency_table(sweep: Path, rows: list[dict], verbose: bool = False) -> str:
    """The sample-efficiency comparison: sweep trials + ``racing_sac/seed*`` SAC runs (both in
    the sweep's parent folder); rewrites ``racing_sample_efficiency.csv`` and its PNG there."""
    results = sweep.parent
    best = sorted(rows, key=best_alpha_key)[0]["alpha"] if rows else None
    sac = sorted(p for p in (results / "racing_sac").glob("seed*") if (p / "eval.csv").exists())
    floors = {}
    sens = results / "racing_steering_sensitivity.csv"
    if sens.exists():  # python -m studies.sensitivity
        rows_s = list(csv.DictReader(sens.open()))
        zero = [float(r["pct_of_bot"]) for r in rows_s
                if r["kind"] == "gain" and float(r["gain"]) == 0.0]
        if zero:
            floors["never steering (bot's pedals)"] = float(np.mean(zero))
    eff = sample_efficiency(sweep, sac, results / "racing_sample_efficiency.csv", best, floors)
    cols = ["method", "alpha", "samples", "seeds", "episodes", "mean_pct_of_bot",
            "std_pct_of_bot"]
    lines = [f"best alpha (best epoch mean after epoch 0): {best:g}"]
    if verbose:  # every row of the CSV
        lines += ["", "| " + " | ".join(cols) + " |", "|---|" + "---:|" * (len(cols) - 1)]
        lines += ["| " + " | ".join(str(r[c]) for c in cols) + " |" for r in eff]
    # the same numbers as one row per method, one column per sample count
    samples = sorted({int(r["samples"]) for r in eff})
    methods = list(dict.fromkeys((r["method"], r["alpha"]) for r in eff))
    order = {"pretrained": 0, "regularised": 1, "SB3": 2}
    methods.sort(key=lambda m: (order.get(m[0].split()[0], 3), -float(m[1] or 0)))
    cell = {(r["method"], r["alpha"], int(r["samples"])): r["mean_pct_of_bot"] for r in eff}
    pivot = ["| method | " + " | ".join(f"{n:,}" for n in samples) + " |",
             "|---|" + "---:|" * len(samples)]
    for m, a in methods:
        name = f"ours, alpha {float(a):g}" if m.startswith("regularised") else m
        pivot.append(f"| {name} | " + " | ".join(
            f"{cell[(m, a, n)]:.1f}" if (m, a, n) in cell else "" for n in samples) + " |")
    return "\n".join([*lines, "", "Mean % of the bot by samples learned from:", "", *pivot])


def peers_table(rows: list[dict]) -> str:
    """The peer comparison from ``aggregate_peers``'s rows: % of the bot's mean (mean +- std
    over seeds) per method at each sample count on the training track, the held-out tracks at
    the last epoch, and the methods ranked by their best mean after epoch 0."""
    stats = summarise(rows)
    train = sorted({r["track"] for r in rows if int(r["epoch"]) == 0})
    track = train[0] if train else "default"
    samples = sorted({s for (_, t, s) in stats if t == track})
    held = sorted({t for (_, t, _) in stats if t != track})
    methods = list(dict.fromkeys(r["method"] for r in rows))
    last = {m: max(s for (me, t, s) in stats if me == m and t == track) for m in methods}
    head = (["method"] + [f"{n:,} samples" for n in samples]
            + [f"{t} (last epoch)" for t in held] + ["seeds"])
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    ranked = []
    for m in methods:
        cells = []
        for n in samples:
            got = stats.get((m, track, n))
            cells.append(f"{got[0]:.1f} +- {got[1]:.1f}" if got else "")
        for t in held:
            got = stats.get((m, t, last[m]))
            cells.append(f"{got[0]:.1f} +- {got[1]:.1f}" if got else "")
        seeds = " ".join(sorted({str(r["seed"]) for r in rows if r["method"] == m}))
        lines.append(f"| {m} | " + " | ".join(cells) + f" | {seeds} |")
        rl = [stats[(m, track, n)][0] for n in samples if n > 0 and (m, track, n) in stats]
        if rl:
            ranked.append((max(rl), m))
    ranking = ", ".join(f"{m} {v:.1f}" for v, m in sorted(ranked, reverse=True))
    return "\n".join([*lines, "", f"Best mean after epoch 0, ranked: {ranking}."])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m regq_agent.experiments.tables",
                                description=(__doc__ or "").splitlines()[0])
    p.add_argument("--results", type=Path, default=RESULTS,
                   help="the folder read and rewritten (default: results/)")
    here = p.parse_args(argv).results
    fig6 = here / "mujoco_fig6.csv"
    print("## MuJoCo (Fig. 6)\n")
    print(mujoco_table(fig6) if fig6.exists() else f"({fig6} missing)")
    for at in (100_000, 270_000) if fig6.exists() else ():
        # the earlier horizon; the paper's Hopper discussion
        print(f"\n## MuJoCo (Fig. 6), the same trials at {at:,} env steps\n")
        print(mujoco_table(fig6, plot=False, up_to=at))
    earlier = here / "mujoco_fig6_100k.csv"
    if earlier.exists():
        print("\n## MuJoCo (Fig. 6), the earlier 100k-step run (mujoco_fig6_100k.csv)\n")
        print(mujoco_table(earlier, plot=False))
    for run in sorted(here.glob("racing_*_seed*")):
        print(f"\n## Racing, {run.name}\n")
        print(racing_table(run))
    for run in sorted(p.parent for p in here.glob("racing_paper_preset/*/metrics.csv")):
        print(f"\n## Racing, the paper preset (Table I), {run.name}\n")
        print(racing_table(run))
    defaults = sorted(here.glob("racing_cpu_alpha100_seed*"))
    if defaults:
        print("\n## Racing, the default config on every seed run so far\n")
        print(default_runs_table(defaults))
    if (here / "racing_ablation" / "ablation.json").exists():
        print("\n## Racing, ablation of the default RL stage (-> racing_ablation.csv)\n")
        print(ablation_table(aggregate_ablation(here / "racing_ablation",
                                                here / "racing_ablation.csv")))
        spec = json.loads((here / "racing_ablation" / "ablation.json").read_text())
        epochs = spec["base"]["epochs"]
        longer = sorted(p for p in (here / "racing_ablation").glob("seed*/ablation_*")
                        if max(r.epoch for r in read_metrics(p)[1]) > epochs)
        if longer:
            print(f"\n## Racing, ablation trials run past {epochs} epochs\n")
            print(epochs_table(longer))
    if (here / "racing_peers" / "peers.json").exists():
        print("\n## Racing, peers on the same labels (racing_peers/ -> racing_peers.csv + "
              "png)\n")
        print(peers_table(aggregate_peers(here / "racing_peers", here / "racing_peers.csv")))
    sweep = here / "racing_sweep"
    if (sweep / "sweep.json").exists():
        print("\n## Racing, alpha sweep (racing_sweep/ -> racing_alpha_sweep.csv + plots)\n")
        rows = aggregate(sweep, here / "racing_alpha_sweep.csv")
        print(sweep_table(rows))
        print("\n## Racing, sample efficiency (-> racing_sample_efficiency.csv + .png)\n")
        print(efficiency_table(sweep, rows))
    if (here / "racing_probes").is_dir():
        print("\n## Racing, diagnostic runs (racing_probes/)\n")
        print(probes_table(here / "racing_probes"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
