"""The regq command line.

    python -m regq_agent.run                          # the main job: cpu_v1 preset, RegQRacing-v1
    python -m regq_agent.run racing --preset smoke --alpha 0.25 --seed 1 --out runs/x
    python -m regq_agent.run racing --out runs/x --resume
    python -m regq_agent.run evaluate --run runs/x --track technical --video videos/x.mp4
    python -m regq_agent.run report runs/x                # runs/x/report.html, also mid-run
    python -m regq_agent.run evaluate --run runs/sweep/seed0/alpha100 runs/sweep/seed1/alpha100
    python -m regq_agent.run evaluate --run runs/x --noise-floor
    python -m regq_agent.run mujoco --env HalfCheetah-v5 --alpha 0.1 --steps 20000 --out runs/m
    python -m regq_agent.run mujoco --help
    python -m regq_agent.run sweep --alphas 100 0.25 0.1 0.05 0.01 0 --seeds 0 1 --jobs 2
    python -m regq_agent.run matrix --references novice cautious --seeds 0 1 2 --epochs 4
    python -m regq_agent.run peers --methods regq dagger td3bc qfilter ibrl --seeds 0 1 2

``racing`` runs Algorithm 1 end to end (bot baseline, dataset, feature fine-tuning, actor
pretraining, regularised epochs and, with ``--eval-episodes``, the fixed evaluation set) into a
run folder holding ``config.json``, ``metrics.csv``, ``summary.json``, ``fig3.png``,
``checkpoint.pt``, ``evaluation.json`` and ``report.html`` (the run's page, for a browser).
Every field of the racing config is a flag (``racing --help`` lists them with their meaning);
``--preset`` picks the starting values.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from regq_agent.cli import Parser, UsageError, invoked_as, run_command
from regq_agent.racing.config_cli import build_parser, config_from_args
from regq_agent.stats import BOOTSTRAP_REPS
from regq_envs.racing.evaluation import EVALUATION_EPISODES, EVALUATION_SEED

COMMANDS = ("racing", "evaluate", "report", "mujoco", "sweep", "peers", "matrix", "sac")


def racing_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=None,
                        help="run folder (default: runs/<preset>-alpha<alpha>-seed<seed>)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --out from its last checkpoint")
    parser.add_argument("--init-from", type=Path, default=None,
                        help="start the epochs from another run's pretrained actor")
    build_parser(parser)


def evaluate_command(args: argparse.Namespace) -> int:
    """``evaluate``: check the flags, then drive (:mod:`regq_agent.racing.evaluate`)."""
    from regq_agent.racing.evaluate import evaluate, noise_floor

    for run in args.run:
        if not run.is_dir():
            raise UsageError(f"--run {run}: no such run folder")
    for flag, value in (("--episodes", args.episodes), ("--reps", args.reps),
                        ("--steps", args.steps), ("--threads", args.threads)):
        if value is not None and value < 1:
            raise UsageError(f"{flag} must be >= 1, got {value}")
    if args.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {args.seed}")
    if args.noise_floor:
        if args.video is not None:
            raise UsageError("--noise-floor drives no video; drop --video")
        for run in args.run:
            noise_floor(run, args.episodes, args.seed, args.steps, args.track,
                        reps=args.reps, bootstrap_seed=args.bootstrap_seed)
        return 0
    evaluate(args.run, args.episodes, args.seed, args.steps, args.track, args.video,
             args.threads, args.reps, args.bootstrap_seed)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run a regq command; a user error prints one ``regq: error:`` line and returns 2."""
    return run_command(_main, argv)


def _add_evaluate_parser(sub: Any) -> None:
    """The ``evaluate`` command's arguments."""
    ev = sub.add_parser("evaluate", help="a run's actors, paired on the fixed evaluation set "
                        "(mean, IQM and 95%% CIs; evaluation.json)")
    ev.add_argument("--run", type=Path, nargs="+", required=True,
                    help="run folders of `racing`; several (seeds of one config) are "
                         "aggregated over seeds (each its mean over the episodes)")
    ev.add_argument("--track", default=None, help="default: the run's track")
    ev.add_argument("--episodes", type=int, default=EVALUATION_EPISODES,
                    help="K, episodes of the evaluation set (starts spread along the lap)")
    ev.add_argument("--steps", type=int, default=None, help="default: the run's episode length")
    ev.add_argument("--seed", type=int, default=EVALUATION_SEED,
                    help="reset seed of the set's first episode")
    ev.add_argument("--video", type=Path, default=None,
                    help="MP4 of the final actor's first episode (of the first run)")
    ev.add_argument("--threads", type=int, default=None,
                    help="torch intra-op threads (default: the run's torch_threads)")
    ev.add_argument("--reps", type=int, default=BOOTSTRAP_REPS, help="bootstrap replications")
    ev.add_argument("--bootstrap-seed", type=int, default=0, help="the bootstrap's seed")
    ev.add_argument("--noise-floor", action="store_true",
                    help="instead: the pretrained actor (else the final one) twice with 1 "
                         "thread and once with 2 (noise_floor.json)")


#: The commands whose own module parses their arguments (its ``main(argv)``).
DELEGATES = {
    "mujoco": "regq_agent.mujoco.commands",
    "sweep": "regq_agent.experiments.sweep",
    "peers": "regq_agent.experiments.compare",
    "matrix": "regq_agent.experiments.matrix",
    "sac": "regq_agent.racing.sac",
}


def _main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in (*COMMANDS, "-h", "--help"):
        argv = ["racing", *argv]
    if argv[0] in DELEGATES:  # commands with parsers of their own
        return importlib.import_module(DELEGATES[argv[0]]).main(argv[1:])

    parser = Parser(prog=invoked_as(),
                                     description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 1)[1])
    sub = parser.add_subparsers(dest="command", required=True)
    racing_parser(sub.add_parser("racing", help="Algorithm 1 on RegQRacing (the default "
                                 "command)",
                                 formatter_class=argparse.RawDescriptionHelpFormatter))
    _add_evaluate_parser(sub)
    rep = sub.add_parser("report", help="write RUN/report.html for a racing or MuJoCo run folder")
    rep.add_argument("run", type=Path, help="a run folder (finished or still running)")
    rep.add_argument("--no-video", action="store_true",
                     help="leave out the videos of the last round's best and worst episode")
    rep.add_argument("--video-steps", type=int, default=None,
                     help="cut those episodes after this many steps (default: the run's length)")
    sub.add_parser("mujoco", help="regularised DDPG on a MuJoCo task (see `mujoco --help`)")
    sub.add_parser("sweep", help="the alpha x seed sweep of Table III (see `sweep --help`)")
    sub.add_parser("peers", help="DAgger, TD3+BC, Q-filter, IBRL beside ours on the same labels "
                   "(see `peers --help`)")
    sub.add_parser("matrix", help="the racing benchmark: graded references x methods x seeds "
                   "on the evaluation set, with CIs (see `matrix --help`)")
    sub.add_parser("sac", help="pure RL baseline: SB3 SAC from pixels (see `sac --help`)")
    args = parser.parse_args(argv)

    if args.command == "evaluate":
        return evaluate_command(args)

    if args.command == "report":
        return _report(args.run, not args.no_video, args.video_steps)

    from regq_agent.racing.evaluate import EVALUATION_FILE, format_stats
    from regq_agent.racing.greedy import train

    cfg = config_from_args(args)
    track = "-state" if cfg.obs == "state" and not cfg.preset.startswith("state") else ""
    out = args.out or Path("runs") / f"{cfg.preset}{track}-alpha{cfg.alpha:g}-seed{cfg.seed}"
    if args.resume and not out.is_dir():
        raise UsageError(f"--resume: no run folder {out}")
    if args.init_from is not None and not args.init_from.is_dir():
        raise UsageError(f"--init-from {args.init_from}: no such run folder")
    summary = train(cfg, out, resume=args.resume, init_from=args.init_from)
    if "pct_max_R" in summary:
        print(f"{out}: test rounds (start line): best episode {summary['max_R']:.0f} = "
              f"{summary['pct_max_R']:.1f}% of the bot; best epoch mean "
              f"{summary['pct_max_mean_R']:.1f}%; pretrained actor "
              f"{summary['pct_pretrained_mean_R']:.1f}%, final {summary['pct_final_mean_R']:.1f}%")
    evaluation = out / EVALUATION_FILE
    if cfg.eval_episodes and evaluation.exists():
        stats = json.loads(evaluation.read_text())["stats"]
        print(format_stats(stats, f"evaluation set ({cfg.eval_episodes} episodes, starts spread "
                                  "along the lap; one run: the 95% CIs are over this run's "
                                  "episodes, not over seeds)"))
    print(f"results in {out}/ (report.html, summary.json, metrics.csv, fig3.png, checkpoint.pt"
          f"{', evaluation.json' if evaluation.exists() else ''})")
    return 0


def _report(run: Path, videos: bool, video_steps: int | None) -> int:
    from regq_agent.report import write_report

    if not run.is_dir():
        raise UsageError(f"report {run}: no such run folder")
    if video_steps is not None and video_steps < 1:
        raise UsageError(f"--video-steps must be >= 1, got {video_steps}")
    try:
        path = write_report(run, videos=videos, video_steps=video_steps)
    except ValueError as e:
        raise UsageError(str(e)) from e
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
