"""The run-folder lock: one ``sandflow run`` writes into a folder at a time.

An advisory lock (``fcntl.flock``, exclusive, non-blocking) on DIR/.sandflow.lock
(``folder.LOCK_NAME``), held while the run writes. The operating system releases it when the
process ends however it ends (a SIGKILL included), so a stale lock cannot block a resume. Where
``fcntl`` does not exist (Windows) the run goes on unlocked.
"""
from __future__ import annotations

import os
from pathlib import Path

from .folder import LOCK_NAME

try:
    import fcntl
except ImportError:                 # pragma: no cover - not on POSIX
    fcntl = None


class FolderInUse(RuntimeError):
    """Another process holds the run folder's lock."""


class RunFolderLock:
    """``with RunFolderLock(out):`` holds DIR's lock or raises FolderInUse (naming the holder's
    process id when it wrote one)."""

    def __init__(self, out_dir: str | Path):
        self.path = Path(out_dir) / LOCK_NAME
        self._fd: int | None = None

    def acquire(self) -> None:
        if fcntl is None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.read(fd, 32).decode(errors="replace").strip()
            os.close(fd)
            raise FolderInUse(f"{self.path.parent} is in use by another sandflow run"
                              + (f" (process {holder})" if holder.isdigit() else "")) from None
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        self._fd = fd

    def release(self) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        self.acquire()
        return self

    def __exit__(self, *exc):
        self.release()
        return False
