"""The peer comparison: every method of :mod:`regq_agent.peers` in the same racing trainer.

    python -m regq_agent.run peers --methods regq dagger td3bc qfilter ibrl --seeds 0 1 2 \
        --epochs 2 --out runs/peers --table results/racing_peers.csv --jobs 2

Each (method, seed) trial starts its epochs from the seed's shared pretrained actor (the
sweep's layout: ``<out>/seed<S>/pretrained``) into ``<out>/seed<S>/peer_<method>``. Features,
test episodes, samples and update counts are the base config's for every method; each method
trains with its published critic and rules (``peer_recipe``, :data:`regq_agent.peers.RECIPES`)
or, with ``--peer-recipe shared``, with the paper's critic (only the learning rule differs: the
old peers table). Besides the methods, ``--methods`` takes the named flag sets of
:data:`regq_agent.peers.VARIANTS` (``regq_critic``: regq with the stronger critic). A finished
trial is skipped, an unfinished one resumes.

After its epochs each trial's final actor drives the same test protocol on the held-out tracks
(``--tracks``, default ``technical flowing``), beside the bot on the same episode seeds; the
result is cached in the trial folder (``tracks.json``).

The table (one row per method x seed x epoch on the training track, plus one per method x
seed x held-out track at the last epoch) has columns ``method, seed, epoch, samples, track,
mean_return, pct_bot_mean, recoveries``; ``samples`` counts the env steps collected before the
actor that drove the row was trained (epoch 0: none, the shared pretrained actor). The plot
shows % of the bot's mean against samples, the mean over seeds with a band of +- one std.
"""

from __future__ import annotations

import json
import os
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from regq_agent.cli import Parser, UsageError, invoked_as
from regq_agent.experiments import sweep as sw
from regq_agent.experiments.trials import run_trials
from regq_agent.peers import METHODS, VARIANTS
from regq_agent.racing.config import RacingConfig
from regq_agent.racing.config_cli import add_config_arguments, config_from_args
from regq_agent.racing.presets import PRESETS
from regq_envs.atomic import write_csv, write_json

COLUMNS = ("method", "seed", "epoch", "samples", "track", "mean_return", "pct_bot_mean",
           "recoveries")
HELD_OUT = ("technical", "flowing")
#: The table's row for each seed's shared pretrained actor (epoch 0, and the held-out tracks).
PRETRAINED = "pretrained"
TRACKS_FILE = "tracks.json"


#: What ``--methods`` accepts: the methods and the named variants.
CHOICES = (*METHODS, *VARIANTS)


#: The prefix of a method's trial folder under ``seed<S>/``: ``peer_<method>``.
PEER_PREFIX = "peer_"


def trial_name(cfg: RacingConfig, name: str | None = None) -> str:
    """The trial folder's name, ``peer_<name>`` (default the config's method)."""
    return f"{PEER_PREFIX}{name or cfg.method}"


def method_config(base: RacingConfig, name: str, seed: int) -> RacingConfig:
    """``base`` for method or variant ``name`` (:data:`CHOICES`) and ``seed``."""
    changes = VARIANTS.get(name, {"method": name})
    return base.replace(seed=seed, **changes)


def run_peer(cfg: RacingConfig, out: Path, name: str | None = None) -> str:
    """One (method, seed) trial's epochs (resumable); returns its folder."""
    return sw.run_trial(cfg, out, trial_name(cfg, name))


def run_tracks(run: str, tracks: Sequence[str], threads: int,
               episode_epoch: int | None = None) -> str:
    """Drive the final actor of ``run`` on ``tracks`` (cached in ``tracks.json``).

    The episodes are the test episodes of ``episode_epoch`` (default: the run's last tested
    epoch, whose actor it is), so that an actor of another epoch, such as a seed's pretrained
    one, drives the same episodes as the trials' final actors.
    """
    import torch

    from regq_agent.racing.data import make_env, run_bot_episodes, run_test_episodes
    from regq_agent.racing.greedy import CHECKPOINT, Run

    path = Path(run) / TRACKS_FILE
    done = json.loads(path.read_text()) if path.exists() else {}
    todo = [t for t in tracks if t not in done]
    if not todo:
        return run
    torch.set_num_threads(threads)
    cfg = RacingConfig.from_dict(json.loads((Path(run) / "config.json").read_text()))
    state = Run(cfg, Path(run))
    state.restore(Path(run) / CHECKPOINT, same_run=True)
    epoch = max(state.state.epoch - 1, 0)  # the last tested epoch: its actor is the final one
    seeds_of = epoch if episode_epoch is None else episode_epoch
    for track in todo:
        tcfg = cfg.replace(track=track)
        envs = [make_env(tcfg) for _ in range(cfg.n_testing_episodes)]
        round_ = run_test_episodes(tcfg, envs, state.net, state.acting, None, seeds_of,
                                   state.chooser())
        bot = run_bot_episodes(tcfg, seeds_of, cfg.n_testing_episodes)  # the same seeds
        done[track] = {"epoch": epoch, "episode_epoch": seeds_of,
                       "actor": [asdict(r) for r in round_.results],
                       "bot": [asdict(r) for r in bot]}
        write_json(path, done)
    return run


def peers(base: RacingConfig, methods: Sequence[str], seeds: Sequence[int], out: Path,
          workers: int = 1, ray_address: str | None = None, table: Path | None = None,
          tracks: Sequence[str] = HELD_OUT) -> list[dict[str, Any]]:
    """Run every (method, seed) trial and its held-out tracks, then write the table and plot."""
    unknown = sorted(set(methods) - set(CHOICES))
    if unknown:
        raise UsageError(f"unknown methods {unknown}; known: {', '.join(CHOICES)}")
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "peers.json", {"methods": list(methods), "seeds": list(seeds),
                                    "tracks": list(tracks), "base": base.to_dict()})
    sw.run_pretraining(base, seeds, out, workers, ray_address)
    jobs = [(method_config(base, m, s), out, m) for s in seeds for m in methods]
    runs = sw._map(run_peer, jobs, workers, ray_address)
    if tracks:
        # each seed's pretrained actor too, on the final actors' episodes: the start line
        pre = [(str(sw.pretrained_dir(out, s)), tuple(tracks), base.torch_threads, base.epochs)
               for s in seeds]
        run_trials(run_tracks, [(r, tuple(tracks), base.torch_threads) for r in runs] + pre,
                   workers, ray_address, threads_per_trial=base.torch_threads)
    return aggregate_peers(out, table)


def _samples_per_round(cfg: RacingConfig) -> int:
    """Env samples one epoch's round collects: its test and exploration episodes' steps."""
    return (cfg.n_testing_episodes + cfg.explore_episodes) * cfg.l_testing_episodes


def _rows_of(run: Path, method: str, seed: int, cfg: RacingConfig) -> list[dict[str, Any]]:
    bot, tests = sw.read_metrics(run)
    bot_mean = float(np.mean([b.total_reward for b in bot]))
    per_round = _samples_per_round(cfg)
    rows = []
    for e in sorted({r.epoch for r in tests if r.epoch <= cfg.epochs}):
        eps = [r for r in tests if r.epoch == e]
        mean = float(np.mean([r.total_reward for r in eps]))
        rows.append({"method": method, "seed": seed, "epoch": e, "samples": e * per_round,
                     "track": cfg.track, "mean_return": round(mean, 1),
                     "pct_bot_mean": round(100 * mean / bot_mean, 2),
                     "recoveries": round(float(np.mean([r.recoveries for r in eps])), 2)})
    return rows + _track_rows(run, method, seed, per_round)


def _track_rows(run: Path, method: str, seed: int, per_round: int) -> list[dict[str, Any]]:
    """The rows of ``run``'s ``tracks.json``: its actor on each held-out track, as % of the
    bot's mean on the same episodes."""
    rows = []
    path = run / TRACKS_FILE
    for track, res in (json.loads(path.read_text()) if path.exists() else {}).items():
        mean = float(np.mean([r["total_reward"] for r in res["actor"]]))
        bot_track = float(np.mean([r["total_reward"] for r in res["bot"]]))
        recoveries = float(np.mean([r["recoveries"] for r in res["actor"]]))
        rows.append({"method": method, "seed": seed, "epoch": res["epoch"],
                     "samples": res["epoch"] * per_round, "track": track,
                     "mean_return": round(mean, 1),
                     "pct_bot_mean": round(100 * mean / bot_track, 2),
                     "recoveries": round(recoveries, 2)})
    return rows


def aggregate_peers(out: Path, table: Path | None = None) -> list[dict[str, Any]]:
    """The table (``<out>/racing_peers.csv`` unless ``table``) and its plot, from the trials."""
    spec = json.loads((out / "peers.json").read_text())
    base = RacingConfig.from_dict(spec["base"])
    rows: list[dict[str, Any]] = []
    for seed in spec["seeds"]:
        for method in spec["methods"]:
            cfg = method_config(base, method, seed)
            run = sw.trial_dir(out, trial_name(cfg, method), seed)
            if (run / "metrics.csv").exists():
                rows += _rows_of(run, method, seed, cfg)
        # the shared pretrained actor: epoch 0's row (the same in every trial of the seed) and
        # the held-out tracks on the final actors' episodes
        pre = sw.pretrained_dir(out, seed)
        start = [dict(r, method=PRETRAINED) for r in rows
                 if r["seed"] == seed and r["epoch"] == 0 and r["track"] == base.track][:1]
        if start and (pre / TRACKS_FILE).exists():
            rows += start + _track_rows(pre, PRETRAINED, seed, _samples_per_round(base))
    table = table or out / "racing_peers.csv"
    write_csv(table, COLUMNS, rows)
    if rows:
        plot_peers(table.with_suffix(".png"), rows, base.track, base.env_id)
    return rows


def summarise(rows: Sequence[dict[str, Any]]) -> dict[tuple[str, str, int], tuple[float, float,
                                                                                    int]]:
    """(method, track, samples) -> (mean, std, n) of ``pct_bot_mean`` over seeds."""
    groups: dict[tuple[str, str, int], list[float]] = defaultdict(list)
    for r in rows:
        groups[(r["method"], r["track"], int(r["samples"]))].append(float(r["pct_bot_mean"]))
    return {k: (float(np.mean(v)), float(np.std(v)), len(v)) for k, v in groups.items()}


def plot_peers(path: Path, rows: Sequence[dict[str, Any]], track: str,
               env_id: str = "RegQRacing-v0") -> None:
    """% of the bot's mean against samples on the training track, a curve and band per method."""
    from regq_agent.experiments.plots import _save, plt

    stats = summarise([r for r in rows if r["track"] == track and r["method"] != PRETRAINED])
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for method in dict.fromkeys(r["method"] for r in rows):
        pts = sorted((s, m, sd) for (me, _, s), (m, sd, _) in stats.items() if me == method)
        if not pts:
            continue
        x, m, sd = (np.array(v, dtype=float) for v in zip(*pts, strict=True))
        ax.plot(x, m, marker="o", label=method)
        ax.fill_between(x, m - sd, m + sd, alpha=0.15)
    ax.set_xlabel("env samples after pretraining")
    ax.set_ylabel("% of the bot's mean return")
    ax.set_title(f"Peers on {env_id} ({track} track), mean +- std over seeds")
    ax.grid(alpha=0.3)
    ax.legend()
    _save(fig, path)


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog=f"{invoked_as()} peers", description=__doc__.splitlines()[0])
    parser.add_argument("--methods", nargs="+", choices=CHOICES,
                        default=[m for m in METHODS if m != "residual"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--preset", choices=sorted(PRESETS), default="cpu")
    parser.add_argument("--out", type=Path, default=Path("runs/sweep"))
    parser.add_argument("--tracks", nargs="*", default=list(HELD_OUT),
                        help="held-out tracks the final actors also drive")
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                        help="local worker processes (each runs one trial at a time)")
    parser.add_argument("--ray", default=None, metavar="ADDRESS",
                        help="run trials as Ray tasks ('auto', an address, or 'local')")
    parser.add_argument("--table", type=Path, default=None,
                        help="where the CSV goes (default <out>/racing_peers.csv)")
    parser.add_argument("--aggregate-only", action="store_true",
                        help="only rebuild the table and plot from finished trials")
    add_config_arguments(parser, RacingConfig, skip=("preset", "seed", "method"))
    args = parser.parse_args(argv)
    if args.aggregate_only:
        rows = aggregate_peers(args.out, args.table)
    else:
        base = config_from_args(args)
        if "torch_threads" not in vars(args):  # one trial per core by default
            base = base.replace(torch_threads=max(1, (os.cpu_count() or 1) // max(args.jobs, 1)))
        rows = peers(base, args.methods, args.seeds, args.out, args.jobs, args.ray, args.table,
                     args.tracks)
    stats = summarise(rows)
    for (method, track, samples), (m, sd, n) in sorted(stats.items()):
        print(f"{method:8s} {track:10s} samples {samples:7d}: {m:6.1f} +- {sd:4.1f}% "
              f"of the bot (n={n})")
    return 0
