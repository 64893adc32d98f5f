"""What every benchmark records beside its figures, and where: ``benchmarks/results/<name>.json``.

Machines of this project's kind differ (and share their cores with other guests), so each
result file names the CPU model, the core and torch thread counts, the library versions and the
share of CPU time the hypervisor took ("steal") while the benchmark ran; ``report.py`` turns the
files into the speed tables of ``docs/benchmarks.md``.
"""

from __future__ import annotations

import platform
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from regq_agent.precision import cpu_model
from regq_envs.atomic import write_json

RESULTS = Path(__file__).resolve().parent / "results"


def cpu_features() -> str:
    """The matrix and vector extensions a benchmark's figures depend on, from ``/proc/cpuinfo``
    (``amx_bf16``, ``avx512_bf16``, ``avx512f``, ``avx2``), space-separated; ``""`` elsewhere."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
                return " ".join(f for f in ("amx_bf16", "avx512_bf16", "avx512f", "avx2")
                                if f in flags)
    except OSError:
        pass
    return ""


def _cpu_times() -> tuple[int, int] | None:
    """(total, steal) jiffies of all CPUs from ``/proc/stat``, if readable."""
    try:
        fields = [int(x) for x in Path("/proc/stat").read_text().split("\n")[0].split()[1:]]
    except (OSError, ValueError):
        return None
    return sum(fields), fields[7] if len(fields) > 7 else 0


class Recorder:
    """Collects a benchmark's figures and writes them with the machine's description.

    >>> rec = Recorder("example")  # doctest: +SKIP
    >>> rec.add("ours_steps_per_s", 123.0)  # doctest: +SKIP
    >>> rec.save()  # doctest: +SKIP
    """

    def __init__(self, name: str) -> None:
        import gymnasium
        import numpy

        self.name = name
        self.figures: dict[str, Any] = {}
        self.info: dict[str, Any] = {
            "cpu_model": cpu_model(), "cpu_features": cpu_features(),
            "cores": __import__("os").cpu_count(),
            "python": platform.python_version(), "numpy": numpy.__version__,
            "gymnasium": gymnasium.__version__,
            "command": shlex.join([Path(sys.executable).name, *sys.argv]),
            "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        }
        try:
            import torch

            self.info.update(torch=torch.__version__, torch_threads=torch.get_num_threads())
        except ImportError:
            pass
        self._start = _cpu_times()
        print("machine: " + ", ".join(f"{k} {v}" for k, v in self.info.items()
                                      if k not in ("command", "date")))

    def add(self, key: str, value: Any) -> None:
        self.figures[key] = value

    def save(self) -> Path:
        """Write ``benchmarks/results/<name>.json``; prints and returns its path."""
        end = _cpu_times()
        if self._start and end and end[0] > self._start[0]:
            self.info["cpu_steal_share"] = round((end[1] - self._start[1])
                                                 / (end[0] - self._start[0]), 3)
            print(f"CPU time taken by the hypervisor (steal) during the run: "
                  f"{100 * self.info['cpu_steal_share']:.1f}%")
        path = write_json(RESULTS / f"{self.name}.json", {**self.info, "figures": self.figures})
        print(f"wrote {path}")
        return path
