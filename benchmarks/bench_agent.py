"""Training throughput of the racing agent (Algorithm 1) on this machine.

    python benchmarks/bench_agent.py [--threads 2] [--hidden 2002]

Prints: feature-network images/s (batch 1, 5 and 32, frozen, channels_last), fine-tuning
images/s (batch 32), critic and actor Adam updates/s at batch 64 with the given widths (Table I:
2002 / 2005), env steps/s of lockstep test episodes (5 envs, features + actor per step), the
feature buffer's bytes per step and the paper preset's buffer size, and the peak RSS.
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np
import torch
from common import Recorder  # benchmarks/common.py (the script's folder is on sys.path)

from regq_agent.buffer import FeatureReplayBuffer
from regq_agent.losses import supervised_loss
from regq_agent.networks import Actor, Critic
from regq_agent.racing.config import PRESETS
from regq_agent.racing.features import FeatureNet
from regq_agent.racing.greedy import make_env, run_test_episodes, update_actor, update_critic


def rate(fn, n: int, per_call: int = 1) -> float:
    fn()
    start = time.perf_counter()
    for _ in range(n):
        fn()
    return n * per_call / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--hidden", type=int, default=2002, help="actor width (critic +3)")
    parser.add_argument("--episode-steps", type=int, default=200)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    frames = np.random.default_rng(0).integers(0, 256, (32, 96, 96, 3), dtype=np.uint8)

    net = FeatureNet(1)
    opt = torch.optim.SGD(net.parameters(), lr=1e-4, momentum=0.9)

    def finetune() -> None:
        loss = supervised_loss(net(frames), torch.zeros(32, 1))
        opt.zero_grad()
        loss.backward()
        opt.step()

    rec = Recorder("agent")
    r = rate(finetune, 3, 32)
    rec.add("feature fine-tuning, images/s (batch 32)", r)
    print(f"feature fine-tuning (batch 32): {r:8.1f} images/s")
    net.freeze()
    for b in (1, 5, 32):
        r = rate(lambda b=b: net.features(frames[:b]), max(3, 64 // b), b)
        rec.add(f"features, frozen, images/s (batch {b})", r)
        print(f"features, frozen, batch {b:2d}:     {r:8.1f} images/s")

    cfg = PRESETS["cpu"]
    buffer = FeatureReplayBuffer(20_000, 1001, 1)
    rng = np.random.default_rng(0)
    buffer.add_episode(rng.normal(size=(5001, 1001)), rng.uniform(-1, 1, (5000, 1)),
                       rng.uniform(-1, 1, (5000, 1)), rng.uniform(0, 40, 5000))
    actor = Actor(1001, 1, (args.hidden, args.hidden))
    critic = Critic(1001, 1, (args.hidden + 3, args.hidden + 3))
    gen = torch.Generator().manual_seed(0)
    c_opt = torch.optim.Adam(critic.parameters(), lr=1e-5, fused=True)
    a_opt = torch.optim.Adam(actor.parameters(), lr=1e-4, fused=True)
    n = 40
    bench_cfg = cfg.replace(n_gd_update_critic=n, n_gd_update_actor=n, batch_size=64)
    start = time.perf_counter()
    update_critic(bench_cfg, critic, actor, buffer, c_opt, gen)
    r = n / (time.perf_counter() - start)
    rec.add(f"critic updates/s (batch 64, width {args.hidden + 3})", r)
    print(f"critic updates (batch 64, width {args.hidden + 3}): {r:8.1f} /s")
    start = time.perf_counter()
    update_actor(bench_cfg, actor, critic, buffer, a_opt, gen)
    r = n / (time.perf_counter() - start)
    rec.add(f"actor updates/s (batch 64, width {args.hidden})", r)
    print(f"actor updates  (batch 64, width {args.hidden}): {r:8.1f} /s")

    ep_cfg = cfg.replace(l_testing_episodes=args.episode_steps)
    envs = [make_env(ep_cfg) for _ in range(ep_cfg.n_testing_episodes)]
    start = time.perf_counter()
    run_test_episodes(ep_cfg, envs, net, actor, buffer, epoch=0)
    steps = ep_cfg.l_testing_episodes * len(envs)
    r = steps / (time.perf_counter() - start)
    rec.add(f"test episodes, env steps/s ({len(envs)} envs in lockstep)", r)
    print(f"test episodes ({len(envs)} envs in lockstep): {r:8.1f} env steps/s")

    print(f"feature buffer: {buffer.bytes_per_step} bytes per step; paper preset's buffer "
          f"({PRESETS['paper'].replay_capacity} steps): "
          f"{PRESETS['paper'].replay_capacity * buffer.bytes_per_step / 2**20:.0f} MiB")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak RSS: {peak:.0f} MiB")
    rec.add("peak RSS, MiB", peak)
    rec.save()


if __name__ == "__main__":
    main()
