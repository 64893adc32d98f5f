"""One process per run folder: an exclusive lock on ``<run>/.lock``, held for the whole run.

    with hold_run(out):          # a second process gets RunFolderBusy, naming this one's pid
        ...                      # the run: checkpoints, metrics, plots

The lock is ``flock(2)`` on the file, and the file holds the holder's pid. The OS drops the lock
when its process dies, however it dies, so a killed run leaves a ``.lock`` with a dead pid in it
that blocks nobody: ``--resume`` takes the lock over. A run that ends releases the lock and
empties the file. The file is never deleted (a process that opened it before the deletion would
lock an orphan beside the next one's new file), nor replaced: the lock lives on its inode.
Where ``fcntl`` does not exist (Windows) the lock is not taken.

Nested folders lock apart: a sweep holds its folder while each of its trials holds its own.
The same folder taken twice in one process refuses like a second process would (``flock``
locks belong to the open file).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from regq_agent.cli import UsageError

try:
    import fcntl
except ImportError:  # Windows: no flock
    fcntl = None  # type: ignore[assignment]

__all__ = ["LOCK_NAME", "RunFolderBusy", "hold_run"]

LOCK_NAME = ".lock"


class RunFolderBusy(UsageError):
    """Another process holds the run folder (a user error: one ``regq: error:`` line, exit 2).

    Attributes:
        folder: the run folder.
        pid: the holder's pid as its lock file names it (``None``: not readable yet).
    """

    def __init__(self, folder: Path, pid: int | None) -> None:
        self.folder, self.pid = folder, pid
        who = f"process {pid}" if pid is not None else "another process"
        super().__init__(f"{folder} is in use by {who} (it holds {folder / LOCK_NAME}); wait "
                         f"for it to end, or choose another --out")


def _holder(fd: int) -> int | None:
    """The pid written in the lock file open as ``fd``, or ``None`` if it holds none."""
    text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
    return int(text) if text.isdigit() else None


@contextlib.contextmanager
def hold_run(folder: Path | str, wait: bool = False) -> Iterator[Path]:
    """Hold ``folder``'s lock for the ``with`` block (the folder is made if missing).

    Args:
        folder: the folder to lock.
        wait: block until the holder lets go instead of refusing (a shared stage that
            several trials need, such as a seed's pretraining in the benchmark matrix).

    Yields:
        the lock file's path.

    Raises:
        RunFolderBusy: another process (or another ``hold_run`` of this one) holds it, and
            ``wait`` is false.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / LOCK_NAME
    if fcntl is None:
        yield path
        return
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            raise RunFolderBusy(folder, _holder(fd)) from None
        # written in place, not through an atomic rename: the lock is on this inode
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        try:
            yield path
        finally:
            os.ftruncate(fd, 0)
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)
