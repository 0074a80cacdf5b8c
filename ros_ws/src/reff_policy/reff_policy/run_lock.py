"""One trainer per run folder: an advisory lock held while a run writes its folder.

Two grid commands whose runs folders overlap would otherwise both train (``--resume``) the
same run: the second drops the first's latest metrics rows, writes a new ``metrics.csv``,
and the first goes on writing to the file it had open, which is no longer the folder's.
The lock is ``flock`` on ``<folder>/.lock``: the kernel releases it when its holder exits
however it ends, so a killed run leaves no stale lock behind.
"""

import fcntl
import os
from pathlib import Path


BUSY_EXIT = 3
"""reff_train's exit status when the run folder is another process's (its grid names it)."""


class RunFolderBusy(RuntimeError):
    """Another process is training into the run folder."""


class RunLock:
    """Hold ``<folder>/.lock`` exclusively for the ``with`` block.

    :raises RunFolderBusy: on entry, if another process (or another open of the same lock in
        this process) holds it; the message names the holder's pid.
    """

    def __init__(self, folder: Path) -> None:
        self.path = Path(folder) / '.lock'
        self.descriptor: int | None = None

    def __enter__(self) -> 'RunLock':
        descriptor = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(descriptor, 32, 0).decode(errors='replace').strip() or 'unknown'
            os.close(descriptor)
            raise RunFolderBusy(f'{self.path.parent} is being trained by another process '
                                f'(pid {holder}); wait for it or stop it') from None
        os.ftruncate(descriptor, 0)
        os.pwrite(descriptor, f'{os.getpid()}\n'.encode(), 0)
        self.descriptor = descriptor
        return self

    def __exit__(self, *_: object) -> None:
        if self.descriptor is not None:
            # Closing the descriptor releases the lock; the file stays (removing it would let
            # a process that opened it just before take a lock on an unlinked file).
            os.close(self.descriptor)
            self.descriptor = None
