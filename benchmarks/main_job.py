"""Wall-clock and peak memory of the main job: ``python -m regq_agent.run`` on its defaults.

    python benchmarks/main_job.py [--out runs/main_job] [--name main_job_xeon] [-- RACING FLAGS]

Runs ``python -m regq_agent.run racing --out OUT`` (the README's first command without the
install; flags after ``--`` are passed on, e.g. ``-- --preset smoke``) as one child process and
records its wall-clock (s), its peak resident set (MiB, from ``wait4``'s ``ru_maxrss``: the
largest process of the job), its user and system CPU time (s), the run's own wall-clock per
stage (``summary.json``'s ``timings_s``) and the 1-minute load average sampled every
``--sample`` seconds while it ran. The job's own threads count in the load: on two cores a
load well above 2 means other work shared the cores, and the figures are then not the job's
alone. ``OUT`` must not hold a run already, since a resumed run would time only its remainder.
Writes ``benchmarks/results/<name>.json`` (default: ``main_job_`` and the CPU's vendor).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from common import Recorder  # benchmarks/common.py (the script's folder is on sys.path)

from regq_agent.precision import cpu_model


def _load_1min() -> float:
    return os.getloadavg()[0]


def measure(argv: list[str], sample_s: float = 30.0) -> dict[str, Any]:
    """Run ``argv`` to its end; its exit code, wall-clock (s), peak RSS (MiB), user and system
    CPU time (s), and the mean and max 1-minute load average over the samples taken every
    ``sample_s`` seconds (and at the start)."""
    loads = [_load_1min()]
    stop = threading.Event()

    def sample() -> None:
        while not stop.wait(sample_s):
            loads.append(_load_1min())

    sampler = threading.Thread(target=sample, daemon=True)
    t0 = time.perf_counter()
    child = subprocess.Popen(argv)
    sampler.start()
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - t0
    stop.set()
    sampler.join()
    child.returncode = os.waitstatus_to_exitcode(status)
    return {"exit_code": child.returncode, "wall_s": round(wall, 1),
            "peak_rss_mib": round(usage.ru_maxrss / 1024, 1),  # Linux: KiB
            "user_s": round(usage.ru_utime, 1), "system_s": round(usage.ru_stime, 1),
            "load_1min_mean": round(sum(loads) / len(loads), 2),
            "load_1min_max": round(max(loads), 2)}


def default_name() -> str:
    """``main_job_`` and the CPU's vendor word (``main_job_xeon``, ``main_job_amd_epyc``)."""
    model = cpu_model().lower()
    for key, name in (("xeon", "xeon"), ("epyc", "amd_epyc"), ("amd", "amd")):
        if key in model:
            return f"main_job_{name}"
    return "main_job"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("runs/main_job"),
                   help="the run folder (must not hold a run)")
    p.add_argument("--name", default=None, help="results file stem (default: by CPU vendor)")
    p.add_argument("--sample", type=float, default=30.0, help="load-average period, s")
    p.add_argument("racing_flags", nargs=argparse.REMAINDER,
                   help="after --: flags for `python -m regq_agent.run racing`")
    args = p.parse_args(argv)
    flags = args.racing_flags[1:] if args.racing_flags[:1] == ["--"] else args.racing_flags
    if (args.out / "config.json").exists() or (args.out / "checkpoint.pt").exists():
        p.error(f"{args.out} holds a run already; time a fresh run in a new --out")
    rec = Recorder(args.name or default_name())
    command = [sys.executable, "-m", "regq_agent.run", "racing", "--out", str(args.out), *flags]
    rec.info["job"] = " ".join(["python", *command[1:]])
    figures = measure(command, args.sample)
    if figures["exit_code"] != 0:
        print(f"main_job.py: the job exited with {figures['exit_code']}; nothing written")
        return 1
    summary = json.loads((args.out / "summary.json").read_text())
    for key, value in figures.items():
        rec.add(key, value)
    rec.add("wall_min", round(figures["wall_s"] / 60, 1))
    for stage, seconds in summary.get("timings_s", {}).items():
        rec.add(f"stage_{stage}_s", seconds)
    print(f"wall-clock {figures['wall_s'] / 60:.1f} min, peak RSS {figures['peak_rss_mib']:.0f} "
          f"MiB, load average {figures['load_1min_mean']} (mean), {figures['load_1min_max']} "
          "(max)")
    rec.save()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
