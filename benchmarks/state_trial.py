"""Seed-trials per core-hour on the state track, and samples/s against SB3 SAC on one core.

    python benchmarks/state_trial.py                      # regq, the state preset, 200k samples
    python benchmarks/state_trial.py --method residual --samples 100000
    python benchmarks/state_trial.py --sac-samples 2000   # a longer SB3 window

One torch thread throughout, so each figure is one core's. In order:

1. SB3 SAC (its defaults: one gradient step per sample after 100 samples) with ``MlpPolicy`` at
   the state track's widths and batch size, on the same env (``RegQRacing-v1``,
   ``obs_type="state"``, the trial's control and reference): env samples/s over
   ``--sac-samples`` steady-state samples (after a warm-up past ``learning_starts``);
2. one whole seed-trial of ``python -m regq_agent.run racing --preset state`` with
   ``--epochs`` set so that the rounds' samples reach ``--samples``, as a child process: its
   wall-clock (s), CPU time and the run's own time per stage (bot baseline, dataset,
   pretraining, epochs, curve points, the final evaluation set);
3. SB3 SAC again (the contenders alternate), and the mean of both SAC windows;
4. beside each SB3 window, the trainer's own ``--method sac`` (online, one update per sample,
   the same widths and batch) on one env for ``--sac-samples`` samples after a warm-up, through
   the trainer's code (lockstep driver, chunked replay stores, ``update_sac``): SAC against
   SAC at the same updates per sample.

Prints and writes ``benchmarks/results/state_trial_<vendor>.json``: ``trial_wall_s``,
``seed_trials_per_core_hour`` (3600 / the trial's wall-clock on one thread), the epochs'
samples/s (test rounds and updates, the part of a trial that SB3's figure covers), SB3's
samples/s and their ratio, and the trainer's SAC's samples/s and its ratio to SB3's. The
machine must be otherwise quiet: a second job on the cores makes the figures another's.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import gymnasium as gym
import torch
from common import Recorder  # benchmarks/common.py (the script's folder is on sys.path)
from main_job import default_name, measure

import regq_envs  # noqa: F401
from regq_agent.racing.presets import PRESETS


def sac_samples_per_s(control: str, reference: str, hidden: tuple[int, ...], batch: int,
                      samples: int) -> float:
    """SB3 SAC's env samples/s (env step plus its one update per sample) on the state env."""
    from stable_baselines3 import SAC

    env = gym.make("RegQRacing-v1", obs_type="state", control=control, reference=reference)
    model = SAC("MlpPolicy", env, batch_size=batch, learning_starts=100, device="cpu",
                policy_kwargs={"net_arch": list(hidden)}, verbose=0, seed=0)
    model.learn(300)  # past learning_starts, warm
    t0 = time.perf_counter()
    model.learn(samples, reset_num_timesteps=False)
    rate = samples / (time.perf_counter() - t0)
    env.close()
    return rate


def our_sac_samples_per_s(control: str, reference: str, samples: int) -> float:
    """The trainer's method ``sac`` (online, one update per sample) on one env: env samples/s
    over ``samples`` samples after a 300-sample warm-up, in a throw-away run folder."""
    import tempfile

    from regq_agent.racing.data import make_env, run_test_episodes
    from regq_agent.racing.epoch import OnlineUpdates
    from regq_agent.racing.greedy import Run

    timed = PRESETS["state"].replace(method="sac", control=control, reference=reference,
                                     n_testing_episodes=1, l_testing_episodes=samples)
    warm = timed.replace(l_testing_episodes=300)
    with tempfile.TemporaryDirectory() as tmp:
        run = Run(timed, Path(tmp))
        run.start_targets()
        envs = [make_env(timed)]
        run_test_episodes(warm, envs, run.net, run.acting, run.buffer, 0,
                          online=OnlineUpdates(run, 0))
        t0 = time.perf_counter()
        run_test_episodes(timed, envs, run.net, run.acting, run.buffer, 1,
                          online=OnlineUpdates(run, 1))
        rate = samples / (time.perf_counter() - t0)
        envs[0].close()
    return rate


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("runs/state_trial"),
                   help="the trial's run folder (must not hold a run)")
    p.add_argument("--samples", type=int, default=200_000, help="env samples the trial learns from")
    p.add_argument("--method", default="regq")
    p.add_argument("--control", default="steer_pedals")
    p.add_argument("--reference", default="novice")
    p.add_argument("--sac-samples", type=int, default=1000, help="SB3's timed samples per window")
    p.add_argument("--name", default=None, help="results file stem (default: by CPU vendor)")
    args = p.parse_args(argv)
    if (args.out / "config.json").exists():
        p.error(f"{args.out} holds a run already; time a fresh trial in a new --out")
    if args.samples < 1 or args.sac_samples < 1:
        p.error("--samples and --sac-samples must be >= 1")
    torch.set_num_threads(1)
    cfg = PRESETS["state"]
    per_round = cfg.n_testing_episodes * cfg.l_testing_episodes
    epochs = math.ceil(args.samples / per_round)
    rec = Recorder(args.name or default_name().replace("main_job", "state_trial"))
    sac = [sac_samples_per_s(args.control, args.reference, cfg.critic_hidden, cfg.batch_size,
                             args.sac_samples)]
    print(f"SB3 SAC: {sac[0]:.1f} samples/s")
    mine = [our_sac_samples_per_s(args.control, args.reference, args.sac_samples)]
    print(f"the trainer's SAC: {mine[0]:.1f} samples/s")
    command = [sys.executable, "-m", "regq_agent.run", "racing", "--preset", "state",
               "--method", args.method, "--control", args.control, "--reference",
               args.reference, "--epochs", str(epochs), "--torch-threads", "1",
               "--no-report-videos", "--out", str(args.out)]
    rec.info["trial"] = " ".join(["python", *command[1:]])
    figures = measure(command, sample_s=30.0)
    if figures["exit_code"] != 0:
        print(f"state_trial.py: the trial exited with {figures['exit_code']}; nothing written")
        return 1
    sac.append(sac_samples_per_s(args.control, args.reference, cfg.critic_hidden,
                                 cfg.batch_size, args.sac_samples))
    print(f"SB3 SAC again: {sac[1]:.1f} samples/s")
    mine.append(our_sac_samples_per_s(args.control, args.reference, args.sac_samples))
    print(f"the trainer's SAC again: {mine[1]:.1f} samples/s")
    summary = json.loads((args.out / "summary.json").read_text())
    timings = summary.get("timings_s", {})
    learned = epochs * per_round
    ours = learned / timings["epochs"]
    sac_rate = sum(sac) / len(sac)
    for key, value in figures.items():
        rec.add(f"trial_{key}", value)
    rec.add("samples_learned", learned)
    rec.add("epochs", epochs)
    rec.add("seed_trials_per_core_hour", round(3600 / figures["wall_s"], 2))
    rec.add("epochs_samples_per_s", round(ours, 1))
    rec.add("sac_samples_per_s", [round(s, 1) for s in sac])
    rec.add("ratio_to_sac", round(ours / sac_rate, 2))
    rec.add("our_sac_samples_per_s", [round(s, 1) for s in mine])
    rec.add("our_sac_ratio_to_sb3", round(sum(mine) / len(mine) / sac_rate, 2))
    for stage, seconds in timings.items():
        rec.add(f"stage_{stage}_s", seconds)
    ev = json.loads((args.out / "evaluation.json").read_text())["returns"]
    for name in ("actor", "pretrained", "reference"):
        if ev.get(name) is not None:
            pct = [100 * a / b for a, b in zip(ev[name], ev["bot"], strict=True)]
            rec.add(f"eval_{name}_pct_bot", round(sum(pct) / len(pct), 1))
    print(f"one seed-trial of {learned} samples: {figures['wall_s'] / 60:.1f} min on one thread"
          f" = {3600 / figures['wall_s']:.1f} seed-trials per core-hour; its epochs "
          f"{ours:.0f} samples/s against SB3 SAC's {sac_rate:.1f} ({ours / sac_rate:.1f}x)")
    rec.save()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
