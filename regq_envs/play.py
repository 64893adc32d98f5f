"""Drive ``RegQRacing-v1`` with the bot or random actions; record MP4 video and PNG views.

    python -m regq_envs.play                      # bot, default track, 3000 steps -> videos/
    python -m regq_envs.play --env RegQRacing-v0  # v0's rules (the bot drives the same)
    python -m regq_envs.play --policy random --steps 600 --track technical
    python -m regq_envs.play --episodes 5 --no-video   # the bot's Table-II-style returns

Writes ``<out>/<name>.mp4`` (the 480x480 view for people, 20 fps, H.264 through
:mod:`regq_envs.video`), ``<out>/<name>_view.png``
(that view at the last step) and ``<out>/<name>_obs.png`` (the agent's 96x96 observation,
upscaled 4x), and prints each episode's total reward, laps, best lap time and recoveries.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np

import regq_envs  # noqa: F401  (registers the ids)
from regq_envs.atomic import write_json
from regq_envs.registration import RACING_ID, RACING_V1_ID
from regq_envs.rollout import RandomPolicy, reference_policy, run_episode
from regq_envs.video import VideoWriter


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", choices=(RACING_V1_ID, RACING_ID), default=RACING_V1_ID,
                        help="the racing id (default: the benchmark's, %(default)s)")
    parser.add_argument("--policy", choices=("bot", "random"), default="bot")
    parser.add_argument("--track", default="default",
                        help="shipped name, track file or procedural:SEED")
    parser.add_argument("--control", choices=("steer", "steer_pedals"), default="steer")
    parser.add_argument("--steps", type=int, default=3000, help="steps per episode")
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    parser.add_argument("--out", type=Path, default=Path("videos"))
    parser.add_argument("--no-video", action="store_true", help="only print the returns")
    parser.add_argument("--json", type=Path, default=None, help="also write the returns here")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.episodes < 1:
        parser.error("--steps and --episodes must be >= 1")

    env = gym.make(args.env, track=args.track, control=args.control,
                   max_episode_steps=args.steps, render_mode="rgb_array")
    track_name = env.unwrapped.track.name
    name = f"{args.policy}_{Path(str(track_name)).stem.replace(':', '_')}"
    results = []
    for k in range(args.episodes):
        writer = None
        if not args.no_video:
            args.out.mkdir(parents=True, exist_ok=True)
            video = args.out / (f"{name}.mp4" if args.episodes == 1 else f"{name}_{k}.mp4")
            writer = VideoWriter(video, fps=env.metadata["render_fps"])
        policy = reference_policy if args.policy == "bot" else RandomPolicy(env.action_space)
        on_frame = None if writer is None else writer.write
        rec = run_episode(env, policy, args.seed + k, on_frame=on_frame, progress=True)
        if writer is not None:
            writer.close()
            cv2.imwrite(str(args.out / f"{name}_view.png"),
                        cv2.cvtColor(env.render(), cv2.COLOR_RGB2BGR))
            big = cv2.resize(rec.last_obs, None, fx=4, fy=4, interpolation=cv2.INTER_NEAREST)
            cv2.imwrite(str(args.out / f"{name}_obs.png"), cv2.cvtColor(big, cv2.COLOR_RGB2BGR))
            print(f"wrote {video}")
        res = {"seed": rec.seed, "total_reward": round(rec.total_reward, 2), "steps": rec.steps,
               "laps": rec.laps, "lap_times_s": list(rec.lap_times_s),
               "recoveries": rec.recoveries}
        results.append(res)
        print(json.dumps(res))
    totals = np.array([r["total_reward"] for r in results])
    summary = {"env": args.env, "policy": args.policy, "track": str(track_name),
               "steps": args.steps, "episodes": results, "mean": round(float(totals.mean()), 2),
               "max": round(float(totals.max()), 2)}
    print(f"total reward over {len(results)} episode(s): mean {summary['mean']:.1f}, "
          f"max {summary['max']:.1f}")
    if args.json is not None:
        write_json(args.json, summary)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
