"""The racing benchmark's matrix: graded references x methods x seeds, on the evaluation set.

    python -m regq_agent.run matrix --references novice cautious --control steer_pedals \
        --methods dagger regq regq_critic td3bc qfilter ibrl --seeds 0 1 2 --epochs 4 \
        --out runs/matrix --results results/racing_benchmark --jobs 2
    python -m regq_agent.run matrix ... --ray auto      # each trial a task on a Ray cluster

For each reference ``R`` the trials run in ``<out>/<R>-<control>/`` with the peer comparison's
layout (:mod:`regq_agent.experiments.compare`), on ``RegQRacing-v1`` with the reference's
labels. Each (method, seed) is one job of the sweep runner (:func:`run_matrix_trial`), which
does, in order:

1. the seed's shared stages (bot baseline, dataset, features, pretraining) into
   ``seed<S>/pretrained`` unless they are done (never again where the seed's start is
   committed), under a lock the seed's other jobs wait on, and that pretrained actor's
   evaluation (the ``pretrained`` rows);
2. the method's epochs from it into ``seed<S>/peer_<method>`` (resumable);
3. the final actor on the fixed evaluation set (:mod:`regq_agent.racing.evaluate`: K episodes
   with starts spread along the lap, beside the reference, the default bot and the pretrained
   actor on the same episodes) on the training track and each held-out track, into
   ``evaluation_<track>.json``;
4. its small files (no checkpoint) into ``<results>/<R>-<control>/seed<S>/<trial>/``, ready
   to commit while the rest run.

``--methods sb3_sac`` adds the floor: SB3 SAC from scratch (:mod:`regq_agent.racing.sac`) on the
trials' env and reward and sample count, into ``seed<S>/sac``, evaluated alike (its rows pair
with DAgger's). Its env and reward are the reference's only through the labels it never reads,
so one floor per control serves every reference of that control: the tables copy it onto the
control's other references (:func:`shared_floors`), beside their own reference and DAgger.

A job whose small files are in ``<results>`` is skipped, even on a new machine with no
``<out>``. A seed's start (its pretrained actor, per reference and control) is made once,
recorded with its sha256 (``start.json``, beside the checkpoint and in ``<results>``) and
reused by every method of the seed; each trial's evaluation records the start it was paired
with (``pretrained_sha256``), which must be that one. The runner never makes a start again:
where the seed's start is committed but its checkpoint is not in ``<out>`` (a new machine), or
is another actor, it stops with an error naming the hashes; copy the seed's pretrained folder
into ``<out>`` to go on.

The tables are rebuilt from every evaluation under ``<results>``
(:mod:`regq_agent.experiments.benchmark`; evaluations whose reference or bot rows differ from
the others' are named): ``<results>.csv`` per run and track, ``<results>_summary.csv`` over
seeds (per seed the mean over the evaluation set; over seeds the mean, IQM from 10 seeds, with
a whole-seed bootstrap 95% CI and a t-interval beside it; gains paired per episode against the
pretrained actor and DAgger), and ``<results>_<R>-<control>.png`` per reference: % of the
default bot against samples over the trials' test rounds (Algorithm 1's own test episodes;
their baseline round is the reference's, and the default bot's on the same seeds is cached in
``seed<S>/default_bot.json``), the mean over seeds with a whole-seed CI band per method, the
SAC floor from its own evaluations, and the reference's level on the same test episodes and on
the evaluation set.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from regq_agent.checkpoint import CHECKPOINT
from regq_agent.checkpoint import PRETRAINED as PRETRAINED_FILE
from regq_agent.cli import Parser, UsageError, invoked_as
from regq_agent.experiments import compare
from regq_agent.experiments import sweep as sw
from regq_agent.experiments.benchmark import (
    REMADE_STARTS_FILE,
    SB3_SAC,
    benchmark_rows,
    differing_episodes,
    drive_key,
    evaluation_order,
    load_remade_starts,
    read_evaluations,
    summary_rows,
    warn_driver_disagreements,
    write_table,
)
from regq_agent.experiments.matrix_curves import (
    DEFAULT_BOT_FILE,
    PRETRAINED,
    SAC,
    default_bot_mean,
    plot_reference,
    reference_on_tests,
)
from regq_agent.experiments.matrix_status import (
    DEFAULT_METHODS,
    PLANNED_EPOCHS,
    cell_rows,
    evaluation_name,
    format_rows,
    trial_done,
    write_cells,
)
from regq_agent.experiments.plots import plot_gains
from regq_agent.experiments.trials import run_trials
from regq_agent.racing.config import CONTROLS, REFERENCES, RacingConfig
from regq_agent.racing.config_cli import add_config_arguments, config_from_args
from regq_agent.racing.presets import PRESETS
from regq_agent.runlock import hold_run
from regq_agent.stats import BOOTSTRAP_REPS
from regq_envs.atomic import write_json
from regq_envs.racing.evaluation import EVALUATION_EPISODES, EVALUATION_SEED

__all__ = ["DEFAULT_BOT_FILE", "SMALL_FILES", "cell_dir", "default_bot_mean", "evaluate_trial",
           "evaluation_name", "matrix", "plot_reference", "reference_on_tests",
           "run_matrix_trial", "shared_floors", "tables", "trial_done"]

#: The benchmark's env: wrong-way driving is recovered and earns nothing.
ENV_ID = "RegQRacing-v1"
#: A trial's files that are copied to the results folder (no checkpoint, no dataset).
SMALL_FILES = ("config.json", "metrics.csv", "summary.json", "diagnostics.csv", "done.json",
               "fig3.png", "eval.csv", "start.json", "curve.csv")
#: What ``--methods`` takes: the comparison's methods and variants, and ``pretrained`` (each
#: seed's shared stages and their evaluation alone, which every other job also runs first).
METHOD_CHOICES = (PRETRAINED, *compare.CHOICES, SB3_SAC)
#: The methods that learn from scratch on reward alone: no seed start, one per control.
FROM_SCRATCH = ("sac", SB3_SAC)


def cell_dir(out: Path, reference: str, control: str, obs: str = "pixels") -> Path:
    """``<out>/<reference>-<control>``: one reference's trials (or their small files);
    ``<reference>-<control>-state`` on the state track, apart from the pixel trials."""
    return out / f"{reference}-{control}{'' if obs == 'pixels' else '-' + obs}"


def evaluate_trial(run: str, tracks: tuple[str, ...], episodes: int, seed: int,
                   steps: int | None, method: str | None, threads: int) -> str:
    """``run``'s final actor on the evaluation set of each track, into
    ``evaluation_<track>.json`` (an evaluation already written is skipped); returns ``run``."""
    import torch

    from regq_agent.racing.evaluate import EnvPool, evaluate_run

    torch.set_num_threads(threads)
    pool = EnvPool()
    try:
        for track in tracks:
            name = evaluation_name(track)
            if not (Path(run) / name).exists():
                evaluate_run(Path(run), episodes, seed, steps, track, threads=threads,
                             pool=pool, out_name=name, method=method)
    finally:
        pool.close()
    return run


def _copy_small_files(run: Path, dest: Path) -> None:
    dest.mkdir(parents=True, exist_ok=True)
    for path in sorted(run.iterdir()):
        if path.is_file() and (path.name in SMALL_FILES or (
                path.name.startswith(("evaluation", "curve_")) and path.suffix == ".json")):
            shutil.copy2(path, dest / path.name)


#: A seed's start record, beside its pretraining and its committed small files.
START_FILE = "start.json"


def committed_start(pre_dest: Path) -> str | None:
    """The sha256 of the seed's committed start in ``pre_dest`` (``<results>/<cell>/seed<S>/
    pretrained``): its :data:`START_FILE`, else the ``actor_sha256`` of its evaluations;
    ``None`` where nothing is committed.

    Raises:
        UsageError: the committed files name two starts (both named).
    """
    shas = set()
    if (pre_dest / START_FILE).exists():
        shas.add(json.loads((pre_dest / START_FILE).read_text())["sha256"])
    for path in sorted(pre_dest.glob("evaluation*.json")):
        sha = json.loads(path.read_text()).get("actor_sha256")
        if sha is not None:
            shas.add(sha)
    if len(shas) > 1:
        raise UsageError(f"{pre_dest}: the committed files name {len(shas)} starts "
                         f"({', '.join(sorted(shas))}); one start per seed")
    return next(iter(shas), None)


def _restore_evaluations(dest: Path, run: Path, sha: str) -> None:
    """Copy the committed evaluations in ``dest`` of the start ``sha`` back into the run
    folder ``run`` (one that lost them), so that neither it nor its seed's trials drive it
    again."""
    for path in sorted(dest.glob("evaluation_*.json")):
        if not (run / path.name).exists() and json.loads(
                path.read_text()).get("actor_sha256") == sha:
            shutil.copy2(path, run / path.name)


def _pretrained_stage(cfg: RacingConfig, cell: Path, tracks: tuple[str, ...], episodes: int,
                      eval_seed: int, eval_steps: int | None, dest_cell: Path) -> str:
    """Step 1 of :func:`run_matrix_trial`: the seed's start, made once. Under a lock the
    seed's other jobs wait on: its pretraining (only where no start of the seed exists), its
    sha256 in :data:`START_FILE`, its evaluation on every track and its small files. Returns
    the start's sha256.

    Raises:
        UsageError: the seed's start is committed but its checkpoint is not in ``cell``, or
            the checkpoint there is another actor (both hashes named): a start is never made
            again, since another pretraining is another actor and its trials would not pair
            with the seed's others.
    """
    from regq_agent.racing.actors import actor_fingerprint, load_actor

    pre = sw.pretrained_dir(cell, cfg.seed)
    pre_dest = dest_cell / f"seed{cfg.seed}" / PRETRAINED
    with hold_run(cell / f"seed{cfg.seed}", wait=True):  # one pretraining per seed
        committed = committed_start(pre_dest)
        if cfg.obs == "state" and committed is not None:
            _restore_state_start(pre_dest, pre)
        if committed is not None and not sw._pretrained(cell, cfg.seed):
            raise UsageError(f"{pre_dest}: seed {cfg.seed}'s start {committed} exists, but its "
                             f"checkpoint is not in {pre}: copy that pretrained folder there. "
                             "The runner does not make a start again (it would be another "
                             "actor, unpaired with the seed's other trials)")
        sw.run_pretrained(cfg, cell)
        sha = actor_fingerprint(load_actor(pre / CHECKPOINT))
        if committed is not None and sha != committed:
            raise UsageError(f"{pre}: its pretrained actor is {sha}, but seed {cfg.seed}'s "
                             f"committed start ({pre_dest}) is {committed}: restore the "
                             "committed start's checkpoint there")
        write_json(pre / START_FILE, {"sha256": sha, "checkpoint": str(pre / CHECKPOINT)})
        _restore_evaluations(pre_dest, pre, sha)
        evaluate_trial(str(pre), tracks, episodes, eval_seed, eval_steps, PRETRAINED,
                       cfg.torch_threads)
        _copy_small_files(pre, pre_dest)
        if cfg.obs == "state":  # a state start is small (about 0.6 MB): it is committed too
            shutil.copy2(pre / CHECKPOINT, pre_dest / STATE_START_FILE)
    return sha


#: The committed checkpoint of a state-track start, beside its small files.
STATE_START_FILE = "start.pt"


def _restore_state_start(pre_dest: Path, pre: Path) -> None:
    """Put a committed state-track start (``pre_dest/start.pt``) in the seed's pretrained
    folder ``pre`` where that has no checkpoint (a new machine), so that it is reused and not
    made again; its hash is checked against the committed one after."""
    source = pre_dest / STATE_START_FILE
    if source.exists() and not (pre / CHECKPOINT).exists():
        pre.mkdir(parents=True, exist_ok=True)
        shutil.copy2(source, pre / CHECKPOINT)
        shutil.copy2(source, pre / PRETRAINED_FILE)


def _check_start(run: Path, start: str) -> None:
    """Refuse a trial whose evaluations were paired with another start than ``start``."""
    for path in sorted(run.glob("evaluation*.json")):
        got = json.loads(path.read_text()).get("pretrained_sha256")
        if got != start:
            raise UsageError(f"{path}: paired with the start {got}, not the seed's {start}")


def _sac_trial(cfg: RacingConfig, cell: Path, tracks: tuple[str, ...], episodes: int,
               eval_seed: int, eval_steps: int | None, dest_cell: Path) -> str:
    """The floor: SB3 SAC from scratch on the trials' env, for their samples, evaluated on
    every track; its small files into ``dest_cell/seed<S>/sac`` (skipped when there)."""
    from regq_agent.racing.data import make_env
    from regq_agent.racing.sac import MODEL_FILE, SacSettings, evaluate_sac, train_sac

    run, dest = cell / f"seed{cfg.seed}" / SAC, dest_cell / f"seed{cfg.seed}" / SAC
    if trial_done(dest, tracks, None) and (dest / "done.json").exists():
        return str(run)
    per_round = compare._samples_per_round(cfg)
    settings = SacSettings(samples=cfg.epochs * per_round, eval_every=per_round,
                           eval_episodes=cfg.n_testing_episodes, seed=cfg.seed,
                           threads=cfg.torch_threads)
    if not (run / "done.json").exists():
        train_sac(lambda: make_env(cfg), run, settings,
                  {"racing_config": cfg.to_dict(), "sac": asdict(settings)},
                  resume=(run / MODEL_FILE).exists(),
                  make_bot=lambda: make_env(cfg.replace(reference="bot")))
    for track in tracks:
        name = evaluation_name(track)
        if not (run / name).exists():
            evaluate_sac(run, cfg, episodes, eval_seed, eval_steps, track, cfg.torch_threads,
                         out_name=name)
    _copy_small_files(run, dest)
    return str(run)


def run_matrix_trial(cfg: RacingConfig, cell: Path, method: str, tracks: tuple[str, ...],
                     episodes: int, eval_seed: int, eval_steps: int | None,
                     dest_cell: Path) -> str:
    """One (method, seed) cell of the matrix, start to end, for ``cfg.seed``; returns its run
    folder. Skipped when ``dest_cell`` already holds its small files (a committed trial).
    ``method`` ``"pretrained"`` is step 1 alone; ``"sb3_sac"`` is the floor (:func:`_sac_trial`),
    which needs no pretraining; ``"sac"`` (the trainer's) runs from scratch too: no seed start
    and no pairing with it.

    1. The seed's shared stages into ``cell/seed<S>/pretrained`` unless done, under a lock
       that other trials of the seed wait on, then its evaluation on every track and its
       small files into ``dest_cell/seed<S>/pretrained``.
    2. The method's epochs from that actor into ``cell/seed<S>/peer_<method>`` (resumable).
    3. Its evaluation on every track (the pretrained actor's records reused), and its small
       files into ``dest_cell/seed<S>/peer_<method>``.
    """
    seed = cfg.seed
    if method == SB3_SAC:
        return _sac_trial(cfg, cell, tracks, episodes, eval_seed, eval_steps, dest_cell)
    if method == PRETRAINED:
        if not trial_done(dest_cell / f"seed{seed}" / PRETRAINED, tracks, None):
            _pretrained_stage(cfg, cell, tracks, episodes, eval_seed, eval_steps, dest_cell)
        return str(sw.pretrained_dir(cell, seed))
    mcfg = compare.method_config(cfg, method, seed)
    name = compare.trial_name(mcfg, method)
    run, dest = sw.trial_dir(cell, name, seed), dest_cell / f"seed{seed}" / name
    if trial_done(dest, tracks, mcfg.epochs):
        return str(run)
    scratch = mcfg.method == "sac"  # from scratch: no seed start to share or pair with
    start = None if scratch else _pretrained_stage(cfg, cell, tracks, episodes, eval_seed,
                                                   eval_steps, dest_cell)
    compare.run_peer(mcfg, cell, method)
    evaluate_trial(str(run), tracks, episodes, eval_seed, eval_steps, method,
                   cfg.torch_threads)
    if start is not None:
        _check_start(run, start)
    _copy_small_files(run, dest)
    return str(run)


def matrix(base: RacingConfig, references: Sequence[str], control: str,
           methods: Sequence[str], seeds: Sequence[int], out: Path, results: Path,
           workers: int = 1, ray_address: str | None = None,
           tracks: Sequence[str] = compare.HELD_OUT, episodes: int = EVALUATION_EPISODES,
           eval_seed: int = EVALUATION_SEED, eval_steps: int | None = None,
           reps: int = BOOTSTRAP_REPS) -> list[dict[str, Any]]:
    """Run, evaluate and copy every (reference, method, seed) trial, one job each
    (:func:`run_matrix_trial`), then rebuild the tables; returns the summary rows.

    The jobs go reference by reference, method by method and, within a method, seed by seed,
    so that parallel workers pretrain different seeds and a row's first method (DAgger, the
    comparison's partner) lands first. Each job copies its small files to ``results`` as it
    ends, so finished trials can be committed while the rest run.
    """
    unknown = sorted(set(methods) - set(METHOD_CHOICES))
    if unknown:
        raise UsageError(f"unknown methods {unknown}; known: {', '.join(METHOD_CHOICES)}")
    bad = sorted(set(references) - set(REFERENCES))
    if bad:
        raise UsageError(f"unknown references {bad}; known: {', '.join(REFERENCES)}")
    if control not in CONTROLS:
        raise UsageError(f"control must be one of {', '.join(CONTROLS)}, got {control!r}")
    all_tracks = (base.track, *[t for t in tracks if t != base.track])
    jobs: list[tuple[Any, ...]] = []
    for reference in references:
        # eval_episodes=0: the matrix drives its own evaluation set, on every track
        cfg = base.replace(reference=reference, control=control, env_id=ENV_ID, eval_episodes=0)
        cell = cell_dir(out, reference, control, base.obs)
        cell.mkdir(parents=True, exist_ok=True)
        write_json(cell / "peers.json", {"methods": list(methods), "seeds": list(seeds),
                                         "tracks": list(tracks), "base": cfg.to_dict()})
        jobs += [(cfg.replace(seed=s), cell, m, all_tracks, episodes, eval_seed, eval_steps,
                  cell_dir(results, reference, control, base.obs)) for m in methods for s in seeds]
    run_trials(run_matrix_trial, jobs, workers, ray_address,
               threads_per_trial=base.torch_threads, desc="matrix trials")
    return tables(results, reps)


def shared_floors(evals: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The evaluations of SAC from scratch (the SB3 floor's and the trainer's, each a method of
    its own) of each control, copied onto that control's other references that have none of
    their own for the seed and episodes: they read no labels.

    A copy keeps the floor's actor and bot returns, takes the other reference's own drives of
    the same episodes as its ``reference`` returns (from any of that reference's evaluations
    on the same control, env, track, steps and set), and names both in its ``run`` and
    ``notes``; it pairs with that reference's DAgger like any row. A floor whose bot returns
    differ from the other reference's evaluation (:func:`differing_episodes`) drove other
    episodes and is not copied (a line names it)."""
    own = {(e["method"], e["reference"], e["seed"], drive_key(e)) for e in evals
           if e["method"] in FROM_SCRATCH}
    drives: dict[tuple[str, str], dict[str, Any]] = {}
    for e in evals:
        if e["returns"].get("reference") is not None:
            drives.setdefault((e["reference"], drive_key(e)), e)
    copies = []
    for floor in (e for e in evals if e["method"] in FROM_SCRATCH):
        for (reference, key), other in drives.items():
            if (reference == floor["reference"] or key != drive_key(floor)
                    or (floor["method"], reference, floor["seed"], key) in own):
                continue
            if differing_episodes(floor["returns"]["bot"], other["returns"]["bot"]):
                print(f"{floor['run']} ({floor['track']}): its bot rows differ from "
                      f"{other['run']}'s; the floor is not shared with {reference}")
                continue
            source = f"{floor['reference']}-{floor['control']}"
            copies.append({**floor, "reference": reference,
                           "run": f"{floor['run']} (the {floor['control']} floor of {source})",
                           "returns": {**floor["returns"],
                                       "reference": other["returns"]["reference"]},
                           "notes": [*floor.get("notes", []),
                                     f"the {source} floor; {reference}'s returns from "
                                     f"{other['run']}"]})
    return copies


def tables(results: Path, reps: int = BOOTSTRAP_REPS) -> list[dict[str, Any]]:
    """The benchmark's tables and plots, rebuilt from every evaluation under ``results``
    (with each control's SAC floor shared, :func:`shared_floors`; trials from the re-made starts
that ``<results>/remade_starts.json`` names marked and left unpaired with trials of another
start, any other start that differs refused): ``<results>.csv``,
    ``<results>_summary.csv``, ``<results>_<R>-<control>.png``, ``<results>_gains.png``
    (:func:`~regq_agent.experiments.plots.plot_gains`, the README's figure) and the plan's done and
    missing trials, ``<results>_cells.csv`` (:mod:`regq_agent.experiments.matrix_status`)."""
    evals = read_evaluations([results])
    warn_driver_disagreements(evals)
    evals = sorted([*evals, *shared_floors(evals)], key=evaluation_order)
    remade = load_remade_starts(results / REMADE_STARTS_FILE)
    write_table(results.with_suffix(".csv"), benchmark_rows(evals, reps, remade=remade))
    summary = summary_rows(evals, reps, remade=remade)
    write_table(results.with_name(f"{results.name}_summary.csv"), summary)
    plot_gains(results.with_name(f"{results.name}_gains.png"), summary)
    cells = sorted(p for p in results.iterdir() if p.is_dir())
    for cell in cells:
        control = cell.name.partition("-")[2]
        plot_reference(cell, results.with_name(f"{results.name}_{cell.name}.png"), reps,
                       [c for c in cells if c != cell and c.name.partition("-")[2] == control])
    write_cells(results, cell_rows(results))
    return summary


def main(argv: list[str] | None = None) -> int:
    """``python -m regq_agent.run matrix``."""
    parser = Parser(prog=f"{invoked_as()} matrix", description=__doc__.splitlines()[0])
    parser.add_argument("--references", nargs="+", default=["novice", "cautious"],
                        choices=REFERENCES)
    parser.add_argument("--control", default="steer_pedals", choices=CONTROLS)
    parser.add_argument("--methods", nargs="+", default=list(DEFAULT_METHODS),
                        choices=METHOD_CHOICES,
                        help="'pretrained' alone: only each seed's pretraining and its rows; "
                             "'sb3_sac': the floor, SB3 SAC from scratch on the trials' env "
                             "and samples (needs stable-baselines3); it reads no labels, so "
                             "one per control serves that control's other references in the "
                             "tables; 'sac': the trainer's own SAC from scratch (obs state)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--preset", choices=sorted(PRESETS), default="cpu")
    parser.add_argument("--out", type=Path, default=Path("runs/matrix"),
                        help="the trials' run folders (with checkpoints)")
    parser.add_argument("--results", type=Path, default=Path("results/racing_benchmark"),
                        help="the trials' small files, and the tables beside them "
                             "(<results>.csv, <results>_summary.csv, plots)")
    parser.add_argument("--tracks", nargs="*", default=list(compare.HELD_OUT),
                        help="held-out tracks the final actors are also evaluated on")
    parser.add_argument("--eval-episodes", type=int, default=EVALUATION_EPISODES,
                        help="K, episodes of the evaluation set")
    parser.add_argument("--eval-steps", type=int, default=None,
                        help="steps per evaluation episode (default: the run's)")
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                        help="local worker processes (each runs one trial at a time)")
    parser.add_argument("--ray", default=None, metavar="ADDRESS",
                        help="run trials as Ray tasks ('auto', an address, or 'local')")
    parser.add_argument("--tables-only", action="store_true",
                        help="only rebuild the tables and plots from --results")
    parser.add_argument("--status", action="store_true",
                        help="only print the plan's done and missing trials in --results "
                             "(a method's trial done at --epochs, default "
                             f"{PLANNED_EPOCHS}), with their measured cost in minutes")
    add_config_arguments(parser, RacingConfig,
                         skip=("preset", "seed", "method", "reference", "control", "env_id",
                               "eval_episodes"))
    args = parser.parse_args(argv)
    if vars(args).get("obs") == "state" and args.results == Path("results/racing_benchmark"):
        args.results = Path("results/racing_benchmark_state")  # the state track's own tables
    if args.eval_episodes < 1:
        raise UsageError(f"--eval-episodes must be >= 1, got {args.eval_episodes}")
    if (args.tables_only or args.status) and not args.results.is_dir():
        raise UsageError(f"--results {args.results}: no such folder")
    if args.status:
        print(format_rows(cell_rows(args.results,
                                    epochs=vars(args).get("epochs", PLANNED_EPOCHS))))
        return 0
    if args.tables_only:
        rows = tables(args.results)
    else:
        base = config_from_args(args)
        if "torch_threads" not in vars(args):  # one trial per core by default
            base = base.replace(torch_threads=max(1, (os.cpu_count() or 1) // max(args.jobs, 1)))
        rows = matrix(base, args.references, args.control, args.methods, args.seeds, args.out,
                      args.results, args.jobs, args.ray, args.tracks, args.eval_episodes,
                      eval_steps=args.eval_steps)
    for r in rows:
        line = (f"{r['reference']:8s} {r['method']:12s} {r['track']:10s} "
                f"{r['pct_bot']:6.1f}% of the bot")
        for name in ("gain_vs_pretrained", "gain_vs_dagger", "gain_vs_reference"):
            if r.get(name) is not None:
                line += f"; {name} {r[name]:+.1f}"
                for lo, hi, label in (("_lo", "_hi", ""), ("_t_lo", "_t_hi", "t ")):
                    if r.get(name + lo) is not None:
                        line += f" {label}[{r[name + lo]:+.1f}, {r[name + hi]:+.1f}]"
        print(f"{line} ({r['interval']})")
    return 0
