"""The project's one atomic file writer.

Every file regq writes (checkpoints, datasets, CSV and JSON results, plots, reference actors,
tracks) goes through :func:`atomic_write`: the content goes to a temporary file in the target's
folder, is flushed and fsynced, then renamed over the target (``os.replace`` is atomic on POSIX
and Windows) and the folder is fsynced. A process killed at any moment leaves the old file or
the new one, never a half-written one.

>>> import json, tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "a.json"
>>> _ = write_json(path, {"x": 1})
>>> json.loads(path.read_text())
{'x': 1}
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import tempfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

__all__ = ["atomic_write", "write_csv", "write_json", "write_text"]


def _fsync_dir(directory: Path) -> None:
    # Makes the rename itself durable; not supported on every platform or filesystem.
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write(path: str | os.PathLike[str], write: Callable[[IO[Any]], Any],
                 binary: bool = True) -> Path:
    """Call ``write(f)`` on a temporary file beside ``path``, then rename it to ``path``.

    The parent folder is created if needed. If ``write`` raises (or the process is
    interrupted) the temporary file is removed and an existing ``path`` is left untouched.

    Args:
        path: destination file.
        write: writes the whole content to the open file it is given.
        binary: open the temporary file in ``"wb"`` (else ``"w"``, UTF-8, ``newline=""``).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    tmp = Path(tmp_name)
    try:
        with (os.fdopen(fd, "wb") if binary else
              os.fdopen(fd, "w", encoding="utf-8", newline="")) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    _fsync_dir(path.parent)
    return path


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Atomically write ``text`` (UTF-8) to ``path``."""
    return atomic_write(path, lambda f: f.write(text), binary=False)


def write_json(path: str | os.PathLike[str], data: Any, indent: int = 2) -> Path:
    """Atomically write ``data`` as indented JSON plus a final newline."""
    return write_text(path, json.dumps(data, indent=indent, default=str) + "\n")


def write_csv(path: str | os.PathLike[str], columns: Sequence[str],
              rows: Iterable[Mapping[str, Any]], lineterminator: str = "\r\n") -> Path:
    """Atomically write ``rows`` (dicts; keys beyond ``columns`` are ignored) as CSV."""
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=list(columns), extrasaction="ignore",
                            lineterminator=lineterminator)
    writer.writeheader()
    writer.writerows(rows)
    return write_text(path, text.getvalue())
