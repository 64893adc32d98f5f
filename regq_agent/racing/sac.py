"""Pure RL with a standard library: Stable-Baselines3 SAC on RegQRacing, from pixels or state.

    python -m regq_agent.run sac --samples 75000 --eval-every 15000 --seed 0 --out runs/sac
    python -m regq_agent.run sac --obs state --out runs/sac_state     # the env's state vector

On pixels SAC uses SB3's ``CnnPolicy``; on the state track (``--obs state``, or a matrix
config with ``obs="state"``) its ``MlpPolicy`` (SB3's default 256 x 256 networks) on the
env's 9-number state vector; :func:`train_sac` picks by the env's observation space.

The env is used exactly as ``gym.make(env_id)`` gives it (the reuse promise; ``--env-id``,
default ``RegQRacing-v1``): SAC learns
steering from 96x96 pixels (or the state vector) and the reward alone;
``info["reference_action"]`` is ignored. Every ``eval_every`` environment samples the
deterministic policy drives ``eval_episodes`` test episodes of the racing protocol (3000
steps), and ``eval.csv`` gets one row per episode (samples, episode, seed, total_reward,
pct_of_bot). Model and replay buffer are saved after every chunk (atomically), so ``--resume``
continues a killed run.

Update budget. SB3's SAC defaults (one gradient step of batch 256 per env sample) cost 0.47 s per
sample with ``CnnPolicy`` on 96x96x3 frames (``python benchmarks/bench_sac_update.py``: one torch
thread, the 2-core dev machine otherwise quiet; 0.12 s at batch 64), i.e. ~10 h for 75,000
samples.
The defaults here give SAC the same gradient budget as our agent's cpu preset instead: one
step of batch 64 every 10 samples (``--train-freq 10 --gradient-steps 1 --batch-size 64``; the
agent makes 1,500 critic and 1,500 actor steps of batch 64 per 15,000 samples). Pass
``--train-freq 1 --batch-size 256`` for SB3's own defaults.

The benchmark matrix's floor (``python -m regq_agent.run matrix --methods sb3_sac``) calls
:func:`train_sac` on the trials' own env (``make_env`` of the matrix's config: ``RegQRacing-v1``,
the run's control, steering range and bot limit), for the trials' sample count, and
:func:`evaluate_sac` drives the final policy on the fixed evaluation set beside the reference
and the default bot, into the trials' ``evaluation_<track>.json`` layout (no pretrained actor).
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import regq_envs  # noqa: F401
from regq_agent.cli import Parser, UsageError, invoked_as
from regq_agent.provenance import run_record
from regq_agent.runlock import hold_run
from regq_envs.atomic import atomic_write, write_csv, write_json
from regq_envs.rollout import reference_policy, run_episode, run_episodes

EVAL_COLUMNS = ("samples", "episode", "seed", "total_reward", "pct_of_bot")
MODEL_FILE = "model.zip"


@dataclass(frozen=True)
class SacSettings:
    """SAC's budget and SB3 arguments (see the module for the update budget)."""

    samples: int = 165_000  #: env samples in all
    eval_every: int = 15_000  #: samples per chunk, each followed by its test episodes
    eval_episodes: int = 5  #: test episodes per chunk
    buffer_size: int = 50_000  #: replay size, frames
    learning_starts: int = 1000
    batch_size: int = 64
    train_freq: int = 10
    gradient_steps: int = 1
    seed: int = 0
    threads: int = 2  #: torch threads


def evaluate_policy(model: Any, env: gym.Env, episodes: int, seed: int) -> list[float]:
    """Total reward of ``episodes`` deterministic episodes of an SB3 model (seeds ``seed + k``)."""
    def policy(obs: Any, info: dict[str, Any]) -> Any:
        return model.predict(obs, deterministic=True)[0]

    return [r.total_reward for r in run_episodes(env, policy, range(seed, seed + episodes))]


def train_sac(make: Callable[[], gym.Env], out: Path, settings: SacSettings,
              config: dict[str, Any], resume: bool = False,
              make_bot: Callable[[], gym.Env] | None = None) -> dict[str, Any]:
    """SB3 SAC (``CnnPolicy`` on image observations, else ``MlpPolicy``) on envs of ``make``
    into ``out``, resumable; returns the summary.
    ``pct_of_bot`` is against the reference of ``make_bot``'s env (default ``make``'s) on
    ``eval_episodes`` episodes (reset seeds 10000 + k): give it the default bot's env where
    ``make``'s reference is another.

    ``out`` gets ``config.json`` (``config`` and the run record), ``model.zip``,
    ``replay.pkl`` and ``timings.json`` (the seconds spent in the saved chunks, learning and
    their test episodes, summed over resumes) after every chunk (atomically), ``eval.csv`` (a
    row per test episode of each chunk), then ``summary.json`` (its ``timings_s``: ``train``,
    those seconds) and ``done.json``. The folder is held for the whole run.
    """
    import torch
    from stable_baselines3 import SAC

    torch.set_num_threads(settings.threads)
    model_file, buffer_file, csv_file = out / MODEL_FILE, out / "replay.pkl", out / "eval.csv"
    timings_file = out / "timings.json"
    with hold_run(out):
        if model_file.exists() and not resume:
            raise FileExistsError(f"{out} already holds a run; pass --resume or another --out")
        write_json(out / "config.json", {**config, "run": run_record()})
        env, eval_env = make(), make()
        bot_env = eval_env if make_bot is None else make_bot()
        bot = [run_episode(bot_env, reference_policy, 10_000 + k).total_reward
               for k in range(settings.eval_episodes)]
        if bot_env is not eval_env:
            bot_env.close()
        bot_mean = float(np.mean(bot))
        if model_file.exists():
            model = SAC.load(model_file, env=env, device="cpu")
            if buffer_file.exists():
                model.load_replay_buffer(buffer_file)
        else:
            policy = "CnnPolicy" if len(env.observation_space.shape or ()) == 3 else "MlpPolicy"
            model = SAC(policy, env, buffer_size=settings.buffer_size, seed=settings.seed,
                        learning_starts=settings.learning_starts,
                        batch_size=settings.batch_size, train_freq=settings.train_freq,
                        gradient_steps=settings.gradient_steps, optimize_memory_usage=True,
                        replay_buffer_kwargs={"handle_timeout_termination": False},
                        device="cpu", verbose=0)
        rows = []
        if csv_file.exists():  # a resumed run: keep the evaluations up to the saved model
            with csv_file.open(newline="") as f:
                rows = [r for r in csv.DictReader(f)
                        if int(r["samples"]) <= model.num_timesteps]
        seed0 = settings.seed * 1000
        train_s = (float(json.loads(timings_file.read_text())["train"])
                   if model_file.exists() and timings_file.exists() else 0.0)
        while model.num_timesteps < settings.samples:
            start = time.perf_counter()
            chunk = min(settings.eval_every, settings.samples - model.num_timesteps)
            model.learn(total_timesteps=chunk, reset_num_timesteps=False)
            totals = evaluate_policy(model, eval_env, settings.eval_episodes, seed=seed0)
            rows += [{"samples": model.num_timesteps, "episode": k, "seed": seed0 + k,
                      "total_reward": round(total, 2),
                      "pct_of_bot": round(100 * total / bot_mean, 2)}
                     for k, total in enumerate(totals)]
            for target, save in ((model_file, model.save),
                                 (buffer_file, model.save_replay_buffer)):
                atomic_write(target, save)
            write_csv(csv_file, EVAL_COLUMNS, rows)
            train_s += time.perf_counter() - start
            write_json(timings_file, {"train": round(train_s, 1)})
            print(f"{model.num_timesteps} samples: mean test reward {np.mean(totals):.0f} "
                  f"({100 * np.mean(totals) / bot_mean:.1f}% of the bot)", flush=True)
        last = [float(r["pct_of_bot"]) for r in rows
                if int(r["samples"]) == model.num_timesteps]
        summary = {"seed": settings.seed, "samples": model.num_timesteps,
                   "bot_mean_return": bot_mean, "final_mean_pct_of_bot": float(np.mean(last)),
                   "timings_s": {"train": round(train_s, 1)}}
        write_json(out / "summary.json", summary)
        write_json(out / "done.json", {"samples": model.num_timesteps})
        env.close()
        eval_env.close()
    return summary


class SB3BatchPolicy:
    """An SB3 model as a :func:`regq_envs.rollout.run_lockstep` batch policy: observations
    ``(N, H, W, 3)`` uint8 (or states ``(N, S)``) -> its deterministic actions ``(N, d)``
    float32."""

    def __init__(self, model: Any) -> None:
        self.model = model

    def __call__(self, obs: NDArray[np.uint8], infos: list[dict[str, Any]]) -> NDArray[Any]:
        return np.asarray(self.model.predict(obs, deterministic=True)[0], dtype=np.float32)


def read_eval(run: Path) -> dict[int, list[float]]:
    """A SAC run's ``eval.csv``: samples trained on -> its test episodes' % of the bot."""
    by_samples: dict[int, list[float]] = {}
    with (run / "eval.csv").open(newline="") as f:
        for row in csv.DictReader(f):
            by_samples.setdefault(int(row["samples"]), []).append(float(row["pct_of_bot"]))
    return by_samples


def evaluate_sac(run: Path, cfg: Any, episodes: int, seed: int, steps: int | None,
                 track: str | None, threads: int, reps: int | None = None,
                 out_name: str = "evaluation.json", pool: Any = None) -> dict[str, Any]:
    """The SAC run ``run``'s final policy on the evaluation set of ``episodes`` episodes (first
    reset seed ``seed``), beside ``cfg``'s reference and the default bot on the same episodes,
    on ``cfg``'s env (``make_env``; ``track``: another track); written to ``run/out_name``
    in :func:`regq_agent.racing.evaluate.evaluate_run`'s layout, method ``sac``, with no
    pretrained actor. ``cfg``: the :class:`~regq_agent.racing.config.RacingConfig` whose env
    SAC trained on."""
    import torch
    from stable_baselines3 import SAC

    from regq_agent.racing.actors import EnvPool
    from regq_agent.racing.evaluate import evaluation_record
    from regq_agent.stats import BOOTSTRAP_REPS
    from regq_envs.racing.evaluation import evaluation_set
    from regq_envs.rollout import run_lockstep

    torch.set_num_threads(threads)
    model = SAC.load(run / MODEL_FILE, device="cpu")
    steps = steps or cfg.l_testing_episodes
    eval_set = evaluation_set(episodes, seed)
    own = pool is None
    pool = pool or EnvPool()
    start = time.perf_counter()
    try:
        records: dict[str, Any] = {"actor": run_lockstep(
            pool.get(cfg, len(eval_set), steps, track), SB3BatchPolicy(model),
            [e.seed for e in eval_set], steps, desc="SAC on the evaluation set",
            options=[e.options for e in eval_set]), "pretrained": None}
        records["bot"] = pool.bot(cfg, eval_set, steps, track)
        records["reference"] = pool.reference(cfg, eval_set, steps, track)
        wall_s = round(time.perf_counter() - start, 1)
    finally:
        if own:
            pool.close()
    result = evaluation_record(
        cfg, records, eval_set, steps, track, threads, reps or BOOTSTRAP_REPS, 0,
        [f"SB3 SAC from {getattr(cfg, 'obs', 'pixels')} and the reward alone: no pretrained "
         "actor"], run=str(run),
        method="sb3_sac", stage="sac", epoch=cfg.epochs, samples=int(model.num_timesteps),
        pretrained_from=None, actor_sha256=None, pretrained_sha256=None, wall_s=wall_s)
    write_json(run / out_name, result)
    return result


def main(argv: list[str] | None = None) -> int:
    """``python -m regq_agent.run sac``."""
    parser = Parser(prog=f"{invoked_as()} sac", description=__doc__.splitlines()[0])
    defaults = SacSettings()
    parser.add_argument("--samples", type=int, default=defaults.samples, help="env samples in all")
    parser.add_argument("--eval-every", type=int, default=defaults.eval_every,
                        help="samples per chunk")
    parser.add_argument("--eval-episodes", type=int, default=defaults.eval_episodes)
    parser.add_argument("--episode-steps", type=int, default=3000)
    parser.add_argument("--buffer-size", type=int, default=defaults.buffer_size,
                        help="replay size, frames")
    parser.add_argument("--learning-starts", type=int, default=defaults.learning_starts)
    parser.add_argument("--batch-size", type=int, default=defaults.batch_size,
                        help="replay samples per gradient step (SB3's default: 256)")
    parser.add_argument("--train-freq", type=int, default=defaults.train_freq,
                        help="env samples between training phases (SB3's default: 1)")
    parser.add_argument("--gradient-steps", type=int, default=defaults.gradient_steps,
                        help="gradient steps per training phase (SB3's default: 1)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--env-id", default="RegQRacing-v1",
                        choices=("RegQRacing-v0", "RegQRacing-v1"),
                        help="the registered racing env (RegQRacing-v0 for the paper's rules)")
    parser.add_argument("--track", default="default")
    parser.add_argument("--obs", default="pixels", choices=("pixels", "state"),
                        help="what SAC observes: 96x96 frames (CnnPolicy) or the env's state "
                             "vector (MlpPolicy)")
    parser.add_argument("--threads", type=int, default=defaults.threads, help="torch threads")
    parser.add_argument("--out", type=Path, default=Path("runs/sac"))
    parser.add_argument("--resume", action="store_true")
    args = parser.parse_args(argv)
    for name in ("samples", "eval_every", "batch_size", "train_freq", "gradient_steps"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    try:
        import stable_baselines3  # noqa: F401
    except ImportError as exc:
        raise UsageError(
            "the SAC baseline needs stable-baselines3: pip install 'regq[test]'") from exc
    settings = SacSettings(
        samples=args.samples, eval_every=args.eval_every, eval_episodes=args.eval_episodes,
        buffer_size=args.buffer_size, learning_starts=args.learning_starts,
        batch_size=args.batch_size, train_freq=args.train_freq,
        gradient_steps=args.gradient_steps, seed=args.seed, threads=args.threads)

    def make() -> gym.Env:
        return gym.make(args.env_id, track=args.track, max_episode_steps=args.episode_steps,
                        **({"obs_type": "state"} if args.obs == "state" else {}))

    train_sac(make, args.out, settings, vars(args), resume=args.resume)
    return 0
