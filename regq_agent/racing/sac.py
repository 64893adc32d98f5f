"""Pure RL from pixels with a standard library: Stable-Baselines3 SAC (CnnPolicy) on RegQRacing-v0.

    python -m regq_agent.run sac --samples 75000 --eval-every 15000 --seed 0 --out runs/sac

The env is used exactly as ``gym.make("RegQRacing-v0")`` gives it (the reuse promise): SAC learns
steering from 96x96 pixels and the reward alone; ``info["reference_action"]`` is ignored. Every
``eval_every`` environment samples the deterministic policy drives ``eval_episodes`` test
episodes of the racing protocol (3000 steps), and ``eval.csv`` gets one row per episode
(samples, episode, seed, total_reward, pct_of_bot). Model and replay buffer are saved after every
chunk (atomically), so ``--resume`` continues a killed run.

Update budget. SB3's SAC defaults (one gradient step of batch 256 per env sample) cost 0.47 s per
sample with ``CnnPolicy`` on 96x96x3 frames (``python benchmarks/bench_sac_update.py``: one torch
thread, the 2-core dev machine otherwise quiet; 0.12 s at batch 64), i.e. ~10 h for 75,000
samples.
The defaults here give SAC the same gradient budget as our agent's cpu preset instead: one
step of batch 64 every 10 samples (``--train-freq 10 --gradient-steps 1 --batch-size 64``; the
agent makes 1,500 critic and 1,500 actor steps of batch 64 per 15,000 samples). Pass
``--train-freq 1 --batch-size 256`` for SB3's own defaults.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import regq_envs  # noqa: F401
from regq_agent.cli import Parser
from regq_agent.provenance import run_record
from regq_envs.atomic import atomic_write, write_csv, write_json
from regq_envs.rollout import reference_policy, run_episode, run_episodes

EVAL_COLUMNS = ("samples", "episode", "seed", "total_reward", "pct_of_bot")

def evaluate_policy(model: Any, env: gym.Env, episodes: int, seed: int) -> list[float]:
    """Total reward of ``episodes`` deterministic episodes of an SB3 model (seeds ``seed + k``)."""
    def policy(obs: Any, info: dict[str, Any]) -> Any:
        return model.predict(obs, deterministic=True)[0]

    return [r.total_reward for r in run_episodes(env, policy, range(seed, seed + episodes))]


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="python -m regq_agent.run sac",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=165_000, help="env samples in all")
    parser.add_argument("--eval-every", type=int, default=15_000, help="samples per chunk")
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--episode-steps", type=int, default=3000)
    parser.add_argument("--buffer-size", type=int, default=50_000, help="replay size, frames")
    parser.add_argument("--learning-starts", type=int, default=1000)
    parser.add_argument("--batch-size", type=int, default=64,
                        help="replay samples per gradient step (SB3's default: 256)")
    parser.add_argument("--train-freq", type=int, default=10,
                        help="env samples between training phases (SB3's default: 1)")
    parser.add_argument("--gradient-steps", type=int, default=1,
                        help="gradient steps per training phase (SB3's default: 1)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--track", default="default")
    parser.add_argument("--threads", type=int, default=2, help="torch threads")
    parser.add_argument("--out", type=Path, default=Path("runs/sac"))
    parser.add_argument("--resume", action="store_true")
    args = parser.parse_args(argv)
    for name in ("samples", "eval_every", "batch_size", "train_freq", "gradient_steps"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    try:
        import torch
        from stable_baselines3 import SAC
    except ImportError as exc:
        raise SystemExit("the SAC baseline needs stable-baselines3 (the test extra)") from exc

    torch.set_num_threads(args.threads)
    out = args.out
    model_file, buffer_file, csv_file = out / "model.zip", out / "replay.pkl", out / "eval.csv"
    if model_file.exists() and not args.resume:
        raise SystemExit(f"{out} already holds a run; pass --resume or another --out")
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "config.json", {**vars(args), "run": run_record()})

    def make() -> gym.Env:
        return gym.make("RegQRacing-v0", track=args.track, max_episode_steps=args.episode_steps)

    env, eval_env = make(), make()
    bot = [run_episode(eval_env, reference_policy, 10_000 + k).total_reward
           for k in range(args.eval_episodes)]
    bot_mean = float(np.mean(bot))
    if model_file.exists():
        model = SAC.load(model_file, env=env, device="cpu")
        if buffer_file.exists():
            model.load_replay_buffer(buffer_file)
    else:
        model = SAC("CnnPolicy", env, buffer_size=args.buffer_size, seed=args.seed,
                    learning_starts=args.learning_starts, batch_size=args.batch_size,
                    train_freq=args.train_freq, gradient_steps=args.gradient_steps,
                    optimize_memory_usage=True,
                    replay_buffer_kwargs={"handle_timeout_termination": False},
                    device="cpu", verbose=0)
    rows = []
    if csv_file.exists():  # a resumed run: keep the evaluations up to the saved model
        with csv_file.open(newline="") as f:
            rows = [r for r in csv.DictReader(f) if int(r["samples"]) <= model.num_timesteps]
    while model.num_timesteps < args.samples:
        chunk = min(args.eval_every, args.samples - model.num_timesteps)
        model.learn(total_timesteps=chunk, reset_num_timesteps=False)
        totals = evaluate_policy(model, eval_env, args.eval_episodes, seed=args.seed * 1000)
        rows += [{"samples": model.num_timesteps, "episode": k, "seed": args.seed * 1000 + k,
                  "total_reward": round(total, 2), "pct_of_bot": round(100 * total / bot_mean, 2)}
                 for k, total in enumerate(totals)]
        for target, save in ((model_file, model.save), (buffer_file, model.save_replay_buffer)):
            atomic_write(target, save)
        write_csv(csv_file, EVAL_COLUMNS, rows)
        print(f"{model.num_timesteps} samples: mean test reward {np.mean(totals):.0f} "
              f"({100 * np.mean(totals) / bot_mean:.1f}% of the bot)", flush=True)
    last = [float(r["pct_of_bot"]) for r in rows if int(r["samples"]) == model.num_timesteps]
    write_json(out / "summary.json", {"seed": args.seed, "samples": model.num_timesteps,
                                      "bot_mean_return": bot_mean,
                                      "final_mean_pct_of_bot": float(np.mean(last))})
    write_json(out / "done.json", {"samples": model.num_timesteps})
    return 0
