"""Where regq's data files live: ``assets/``, installed as the package ``regq_assets``."""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path


def assets_dir() -> Path:
    """Return the folder holding ``cars/``, ``tracks/`` and ``references/``.

    ``REGQ_ASSETS`` overrides it (a folder laid out the same way).
    """
    override = os.environ.get("REGQ_ASSETS")
    if override:
        return Path(override)
    return Path(str(resources.files("regq_assets")))


def resolve_asset(kind: str, name_or_path: str | os.PathLike[str], suffix: str) -> Path:
    """Turn a shipped asset name (``"default"``) or a file path into an existing path.

    Args:
        kind: sub-folder of the assets dir, e.g. ``"tracks"``.
        name_or_path: a shipped name (without suffix) or a path to a user file.
        suffix: file suffix of shipped assets, e.g. ``".json"``.

    Raises:
        FileNotFoundError: naming both the path tried and the shipped names.
    """
    path = Path(name_or_path)
    if path.suffix and path.exists():
        return path
    shipped = assets_dir() / kind / f"{name_or_path}{suffix}"
    if shipped.exists():
        return shipped
    if path.exists():
        return path
    names = sorted(p.stem for p in (assets_dir() / kind).glob(f"*{suffix}"))
    raise FileNotFoundError(
        f"no {kind[:-1]} file {str(name_or_path)!r}: not a file, and not one of the shipped "
        f"{kind} {names}"
    )


def shipped_names(kind: str, suffix: str) -> list[str]:
    """Names of the shipped assets of one kind, sorted."""
    return sorted(p.stem for p in (assets_dir() / kind).glob(f"*{suffix}"))
