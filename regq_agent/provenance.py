"""Where a run came from: the command line, the package version and the git commit, recorded in
every run folder's ``config.json`` (racing, MuJoCo and SAC runs alike)."""

from __future__ import annotations

import platform
import shlex
import sys
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

__all__ = ["RECORD_KEYS", "code_version", "run_record", "typed_command"]

#: The keys of :func:`run_record`, in its order (the run page's Provenance table shows these).
RECORD_KEYS = ("command", "regq_version", "code_version", "python", "torch", "gymnasium",
               "machine", "cpu_id")


def code_version() -> str | None:
    """``git describe``-like id of the regq source tree (``+dirty`` if edited), if in a checkout."""
    import subprocess

    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--",
                                "regq_agent", "regq_envs"], capture_output=True, text=True,
                               timeout=5, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("+dirty" if dirty else "")


def typed_command(argv: Sequence[str] | None = None, module: str | None = None) -> str:
    """The command line as the user typed it: ``regq ...`` through the console script,
    ``python -m regq_agent.run ...`` for a module, ``python path/to/script.py ...`` otherwise;
    each argument ``shlex``-quoted.

    ``sys.argv[0]`` holds neither spelling: it is the path of the console script
    (``.../bin/regq``) or, under ``python -m``, of the module's file (``.../regq_agent/run.py``).

    Args:
        argv: the arguments, ``argv[0]`` the program (default: ``sys.argv``).
        module: the module run with ``-m`` (default: ``__main__``'s, ``None`` when a file or
            a console script was run).
    """
    if argv is None:
        argv = sys.argv
        spec = getattr(sys.modules.get("__main__"), "__spec__", None)
        module = module or (spec.name if spec is not None else None)
    program, args = (argv[0], list(argv[1:])) if argv else ("", [])
    if module:  # a package run as ``python -m pkg`` has the spec of ``pkg.__main__``
        head = ["python", "-m", module.removesuffix(".__main__")]
    elif program.endswith(".py") or program in ("", "-c"):
        head = ["python", *([program] if program else [])]
    else:  # a console script; on Windows its launcher is ``regq.exe``
        head = [Path(program).name.removesuffix(".exe")]
    return shlex.join([*head, *args])


def run_record(command: str | None = None) -> dict[str, Any]:
    """``{"command", "regq_version", "code_version", "python", "torch", "gymnasium",
    "machine", "cpu_id"}``: ``machine`` is the CPU's model name and ``cpu_id`` its family,
    model and stepping (:mod:`regq_agent.precision`), since two CPUs of one model name can
    train a seed to other weights.

    Args:
        command: the command line to record (default: this process's, as typed:
            :func:`typed_command`).
    """
    import gymnasium
    import torch

    from regq_agent.precision import cpu_id, cpu_model

    try:
        version: str | None = metadata.version("regq")
    except metadata.PackageNotFoundError:
        version = None
    return {"command": command or typed_command(),
            "regq_version": version, "code_version": code_version(),
            "python": platform.python_version(), "torch": torch.__version__,
            "gymnasium": gymnasium.__version__, "machine": cpu_model(), "cpu_id": cpu_id()}
