"""Files the viewer touches on behalf of a browser, kept inside their directories.

A browser only ever sends names (a recording picked from a list, a layout name typed in a box);
these helpers turn a name into a path and refuse anything that would leave the directory:
absolute paths, ``..`` components, and symbolic links that resolve outside it. Written files go
through :func:`atomic_write_bytes`, so a reader never sees half a file.
"""

from __future__ import annotations

import os
import re
from pathlib import Path, PurePosixPath

from stereoviz.errors import ConfigError
from stereoviz.files import mkstemp_beside

_SAFE_CHARS = re.compile(r"[^A-Za-z0-9._-]+")


def sanitize_filename(name: str, *, default: str = "export", max_len: int = 80) -> str:
    """A file name made of ``[A-Za-z0-9._-]`` only, with no leading dot, of at most ``max_len``
    characters; ``default`` when nothing usable is left (``"../../etc"`` → ``"etc"``)."""
    cleaned = _SAFE_CHARS.sub("_", name.strip())
    cleaned = re.sub(r"[._-]*_[._-]*", "_", cleaned)  # "_.._" from "/../" → "_"
    cleaned = re.sub(r"\.{2,}", ".", cleaned)  # no '..' anywhere
    cleaned = cleaned.lstrip("._-")[:max_len].rstrip("._-")
    return cleaned or default


def _inside(path: Path, root: Path) -> bool:
    try:
        path.relative_to(root)
    except ValueError:
        return False
    return True


def confined_path(root: Path, name: str, *, must_exist: bool = True) -> Path:
    """``root / name`` resolved, provided it stays inside ``root``.

    ``name``: a relative POSIX-style path as the browser sent it. Raises ConfigError for an
    empty, absolute or ``..``-containing name, for one that resolves (through symbolic links)
    outside ``root``, and, with ``must_exist``, for one that does not exist.
    """
    if not isinstance(name, str) or not name or "\x00" in name or "\\" in name:
        raise ConfigError(f"{root}: invalid file name {name!r}; expected a relative name")
    pure = PurePosixPath(name)
    if pure.is_absolute() or name.startswith("~") or re.match(r"^[A-Za-z]:", name):
        raise ConfigError(f"{root}: absolute path {name!r} refused; expected a name inside it")
    if any(part == ".." for part in pure.parts):
        raise ConfigError(f"{root}: path {name!r} refused: '..' would leave the directory")
    root_resolved = root.resolve()
    resolved = (root_resolved / pure).resolve()
    if not _inside(resolved, root_resolved):
        raise ConfigError(f"{root}: path {name!r} refused: it resolves outside the directory")
    if must_exist and not resolved.exists():
        raise ConfigError(f"{root}: {name!r} not found")
    return resolved


def list_files(root: Path, suffix: str, *, max_depth: int = 2) -> list[str]:
    """Relative POSIX names of the files ending in ``suffix`` under ``root`` (depth ≤
    ``max_depth``), sorted; hidden entries and anything resolving outside ``root`` left out."""
    root_resolved = root.resolve()
    if not root_resolved.is_dir():
        return []
    found: list[str] = []
    for dirpath, dirnames, filenames in os.walk(root_resolved, followlinks=False):
        here = Path(dirpath)
        depth = len(here.relative_to(root_resolved).parts)
        dirnames[:] = sorted(d for d in dirnames if not d.startswith(".") and depth + 1 < max_depth)
        for fn in filenames:
            if fn.startswith(".") or not fn.endswith(suffix):
                continue
            full = here / fn
            if not _inside(full.resolve(), root_resolved) or not full.resolve().is_file():
                continue
            found.append(full.relative_to(root_resolved).as_posix())
    return sorted(found)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so readers see the old file or the new one, never a part."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = mkstemp_beside(path)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
