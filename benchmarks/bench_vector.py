"""Aggregate agent steps/s of the native racing vector env vs Gymnasium's Sync/AsyncVectorEnv.

    python benchmarks/bench_vector.py [--sizes 8 32] [--steps 8000] [--repeats 3]

Every contender runs ``RegQRacing-v0`` with its default kwargs and random steering: the native
vector env in one process (``num_workers=1``) and over two processes (``num_workers=2``, with
the worker polling between steps, the default, and sleeping at once, ``worker_spin_s=0``), and
``SyncVectorEnv`` / ``AsyncVectorEnv`` (shared memory) of N single envs, each through
``gym.make_vec``. Beside them, the ceiling of two processes on two cores: one single env in
each of two independent processes, stepped at once with no exchange between them (the sum of
their rates). Steady state only: construction and 20 warm-up steps are outside the timer;
the timed window is ``--steps`` agent steps (``steps / N`` vector steps). Contenders alternate,
``--repeats`` times each; the figure is the median (the minimum is printed beside it).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import statistics
import time
from typing import Any

import gymnasium as gym
import numpy as np
from common import Recorder  # benchmarks/common.py (the script's folder is on sys.path)

import regq_envs  # noqa: F401

CONTENDERS = {"native": ("vector_entry_point", {"num_workers": 1}),
              "native, 2 workers": ("vector_entry_point", {"num_workers": 2}),
              "native, 2 workers, no spin": ("vector_entry_point",
                                             {"num_workers": 2, "worker_spin_s": 0.0}),
              "sync": ("sync", {}), "async": ("async", {})}


def agent_steps_per_s(mode: str, extra: dict, n: int, steps: int) -> float:
    envs = gym.make_vec("RegQRacing-v0", num_envs=n, vectorization_mode=mode, **extra)
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (20 + steps // n, *envs.action_space.shape))
    actions = actions.astype(np.float32)
    for a in actions[:20]:
        envs.step(a)
    start = time.perf_counter()
    for a in actions[20:]:
        envs.step(a)
    rate = (len(actions) - 20) * n / (time.perf_counter() - start)
    envs.close()
    return rate


def _lone_env(steps: int, start: Any, out: Any) -> None:
    """One single env stepped ``steps`` times after ``start`` (a barrier); its rate to ``out``."""
    env = gym.make("RegQRacing-v0")
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (20 + steps, 1)).astype(np.float32)
    for a in actions[:20]:
        env.step(a)
    start.wait()
    t0 = time.perf_counter()
    for a in actions[20:]:
        *_, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    out.put(steps / (time.perf_counter() - t0))
    env.close()


def two_lone_envs_steps_per_s(steps: int) -> float:
    """The summed rate of two single envs in two processes that never wait for each other."""
    ctx = mp.get_context()
    start, out = ctx.Barrier(2), ctx.Queue()
    procs = [ctx.Process(target=_lone_env, args=(steps, start, out)) for _ in range(2)]
    for p in procs:
        p.start()
    rates = [out.get() for _ in procs]
    for p in procs:
        p.join()
    return float(sum(rates))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[8, 32])
    p.add_argument("--steps", type=int, default=8000, help="timed agent steps per trial")
    p.add_argument("--repeats", type=int, default=3)
    a = p.parse_args()
    rec = Recorder("vector_env")
    for n in a.sizes:
        rates: dict[str, list[float]] = {c: [] for c in CONTENDERS}
        for r in range(a.repeats):
            for name, (mode, extra) in CONTENDERS.items():
                rates[name].append(agent_steps_per_s(mode, extra, n, a.steps))
                print(f"  N={n} trial {r + 1}: {name:27s} {rates[name][-1]:9.0f}", flush=True)
        if n == a.sizes[0]:
            lone = [two_lone_envs_steps_per_s(a.steps // 2) for _ in range(a.repeats)]
            print(f"two lone single envs, 2 processes (the ceiling): median "
                  f"{statistics.median(lone):9.0f}  min {min(lone):9.0f} agent steps/s")
            rec.add("two lone single envs in 2 processes (ceiling), agent steps/s",
                    statistics.median(lone))
        med = {c: statistics.median(v) for c, v in rates.items()}
        best_peer = max(med["sync"], med["async"])
        for name, v in rates.items():
            print(f"N={n:3d} {name:27s} median {med[name]:9.0f}  min {min(v):9.0f} agent steps/s")
            rec.add(f"N={n} {name}, agent steps/s", med[name])
        for name in ("native", "native, 2 workers", "native, 2 workers, no spin"):
            ratio = med[name] / best_peer
            print(f"N={n:3d} {name} / best of sync, async: {ratio:.2f}x")
            rec.add(f"N={n} ratio {name} / best of sync, async", ratio)
    rec.figures.update(steps=a.steps, repeats=a.repeats)
    rec.save()


if __name__ == "__main__":
    main()
