"""The one trial runner of every comparison (the alpha sweep, the ablation, Fig. 6).

A trial is a picklable function call that is resumable on its own (it skips itself when its run
folder says it is finished and continues from its checkpoint otherwise). :func:`run_trials`
runs a list of them in this process, in local worker processes, or as Ray tasks.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

from tqdm import tqdm

__all__ = ["run_trials"]


def run_trials(fn: Callable[..., str], jobs: Sequence[tuple[Any, ...]], workers: int = 1,
               ray_address: str | None = None, threads_per_trial: int = 1,
               desc: str = "trials") -> list[str]:
    """Call ``fn(*job)`` for every job; returns their results (run folders) in job order.

    Args:
        fn: a module-level function (it is pickled for worker processes and Ray).
        jobs: argument tuples.
        workers: local processes (1: run here, one after another). Workers start with
            ``spawn``, so no torch thread pool or open file is inherited.
        ray_address: run as Ray tasks instead: ``'auto'``, a cluster address, or ``'local'``
            for a fresh local ``ray.init()`` (needs the ``ray`` extra).
        threads_per_trial: CPUs a Ray task asks for.
        desc: progress bar label.
    """
    if not jobs:
        return []
    if ray_address is not None:
        try:
            import ray
        except ImportError as exc:
            raise SystemExit("--ray needs the ray extra: pip install -e '.[ray]'") from exc
        if not ray.is_initialized():
            ray.init(address=None if ray_address == "local" else ray_address)
        remote = ray.remote(num_cpus=threads_per_trial)(fn)
        return ray.get([remote.remote(*job) for job in jobs])
    if workers <= 1:
        return [fn(*job) for job in tqdm(jobs, desc=desc, disable=len(jobs) < 2)]
    results: list[str] = [""] * len(jobs)
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as pool:
        futures = {pool.submit(fn, *job): k for k, job in enumerate(jobs)}
        for fut in tqdm(as_completed(futures), total=len(futures), desc=desc):
            results[futures[fut]] = fut.result()
    return results
