"""Temporary files beside a target, for atomic writes (write the temporary file, then
``os.replace`` it onto the target: readers see the old file or the new one, never a part).

``tempfile.mkstemp`` creates its file with mode 0600, which would leave every exported map,
layout and model readable by its owner alone (a map_server in another container or under another
user could not open it). :func:`mkstemp_beside` gives the file the mode a plain ``open()`` would
(0666 less the process umask) before anything is written to it.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["current_umask", "mkstemp_beside"]


def current_umask() -> int:
    """The process umask. Read from ``/proc/self/status`` where Linux offers it (no change to
    process state, so safe beside other threads); elsewhere by setting and restoring it."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def mkstemp_beside(target: str | os.PathLike[str], *, suffix: str = ".tmp") -> tuple[int, Path]:
    """A new, hidden, uniquely named file in ``target``'s folder (the same file system, so
    ``os.replace`` onto ``target`` is atomic), with the mode ``open()`` would give it.

    Returns ``(fd, path)``; the caller closes ``fd``. ``OSError`` from creating it propagates.
    """
    target = Path(target)
    fd, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=suffix)
    try:
        mode = 0o666 & ~current_umask()
        if hasattr(os, "fchmod"):
            os.fchmod(fd, mode)
        else:  # pragma: no cover - Windows before Python 3.13
            os.chmod(name, mode)
    except BaseException:
        os.close(fd)
        Path(name).unlink(missing_ok=True)
        raise
    return fd, Path(name)
