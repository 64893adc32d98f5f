"""Compute precision of the racing networks: float32, or bfloat16 matmuls with float32 weights.

``bf16`` runs the forward passes of a module under ``torch.autocast(dtype=torch.bfloat16)``:
matrix multiplications and convolutions take bfloat16 inputs (the CPU's AMX or AVX512-BF16
units where present), while the parameters, their gradients and the optimizer state stay
float32 (the master weights), and every module output is returned as float32, so losses and
targets are computed in float32. ``fp32`` leaves a module exactly as it is. ``auto`` picks
``bf16`` on CPUs that have AMX-BF16 or AVX512-BF16 (``/proc/cpuinfo``), ``fp32`` otherwise.

>>> import torch
>>> lin = set_precision(torch.nn.Linear(4, 2), "bf16")
>>> with compute(lin, torch.zeros(1)):
...     y = lin(torch.ones(3, 4))
>>> y.dtype, lin.weight.dtype
(torch.bfloat16, torch.float32)
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from functools import cache
from pathlib import Path

import torch
from torch import Tensor, nn

__all__ = ["PRECISIONS", "compute", "cpu_has_bf16", "cpu_id", "cpu_id_of", "cpu_model", "resolve",
           "resolve_device", "set_precision"]

#: The names a config may give.
PRECISIONS = ("fp32", "bf16", "auto")


@cache
def cpu_has_bf16() -> bool:
    """Whether this CPU has bfloat16 matrix or vector instructions (AMX-BF16, AVX512-BF16)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
                return bool(flags & {"amx_bf16", "avx512_bf16"})
    except OSError:
        pass
    return False


@cache
def cpu_model() -> str:
    """The CPU's model name from ``/proc/cpuinfo`` (``platform.processor()`` elsewhere), to
    say which machine produced a result."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine() or "unknown"


@cache
def cpu_id() -> str:
    """The CPU's vendor, family, model and stepping from ``/proc/cpuinfo``
    (:func:`cpu_id_of`), which tell apart two CPUs whose model name is the same;
    ``platform.machine()`` where the file has none of them."""
    try:
        found = cpu_id_of(Path("/proc/cpuinfo").read_text())
    except OSError:
        found = None
    if found is None:
        import platform

        return platform.machine() or "unknown"
    return found


def cpu_id_of(cpuinfo: str) -> str | None:
    """``"<vendor_id> family <f> model <m> stepping <s>"`` of the first processor in the text
    of a ``/proc/cpuinfo`` (e.g. ``"AuthenticAMD family 25 model 17 stepping 1"``; a field the
    text lacks is left out, the vendor written ``?``), or None where it has none of them."""
    fields: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if not key and fields:  # the first processor's block ends
            break
        if key in ("vendor_id", "cpu family", "model", "stepping"):
            fields.setdefault(key, value.strip())
    if not fields:
        return None
    return " ".join([fields.get("vendor_id", "?")] + [
        f"{name} {fields[key]}" for key, name in (("cpu family", "family"), ("model", "model"),
                                                  ("stepping", "stepping")) if key in fields])


def resolve(name: str, device: torch.device | str = "cpu") -> str:
    """``"fp32"`` or ``"bf16"`` for a config's ``precision`` on ``device``."""
    if name not in PRECISIONS:
        raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, got {name!r}")
    if name != "auto":
        return name
    if torch.device(device).type == "cuda":
        return "bf16" if torch.cuda.is_bf16_supported() else "fp32"
    return "bf16" if cpu_has_bf16() else "fp32"


def set_precision(module: nn.Module, name: str) -> nn.Module:
    """Record the (resolved) precision on ``module``; its forward passes read it via
    :func:`compute`. Returns ``module``."""
    first = next(module.parameters(), None)
    module.compute_precision = resolve(name, "cpu" if first is None else first.device)
    return module


@contextlib.contextmanager
def compute(module: nn.Module, like: Tensor) -> Iterator[None]:
    """The autocast context of ``module``'s precision on the device of ``like`` (no-op for
    ``fp32``, and inside an enclosing autocast region)."""
    if getattr(module, "compute_precision", "fp32") != "bf16" or torch.is_autocast_enabled(
            like.device.type):
        yield
        return
    with torch.autocast(device_type=like.device.type, dtype=torch.bfloat16):
        yield


def resolve_device(name: str) -> torch.device:
    """``"auto"``: CUDA when available, else the CPU; otherwise the named torch device."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)
