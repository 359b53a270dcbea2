"""Exports from the viewer: the costmap snapshot zip and files in the export directory.

The snapshot of one costmap layer at one instant is :func:`stereoviz.io.export.export_snapshot`'s
set of files (map_server YAML + PGM in trinary and raw modes, RViz-palette PNG, raw ``.npy``, a
JSON of grid, stamp and parameters), written under the export directory and packed into one zip
for the browser download. Every file is written atomically, under a sanitised name.
"""

from __future__ import annotations

import io
import zipfile
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from stereoviz.pipeline.costmap import GridSpec
from stereoviz.ui.paths import atomic_write_bytes, confined_path, sanitize_filename


def costmap_snapshot(
    export_dir: Path,
    costs: np.ndarray,
    grid: GridSpec,
    *,
    base: str,
    layer: str,
    stamp_ns: int,
    recording: str,
    params: Any,
) -> tuple[bytes, Path]:
    """Write one layer's snapshot under ``export_dir/<base>/`` and return (zip bytes, folder).

    The folder (and the zip) hold ``<layer>_<stamp_ns>.yaml``/``.pgm`` (map_server, trinary),
    ``_raw.yaml``/``_raw.pgm`` (raw costs), ``.png`` (RViz colours), ``.npy`` and ``.json``.
    ``costs``: (H, W) uint8 nav2 costs, row 0 at ``grid.origin_y``; a ``diff`` layer (DIFF_*
    codes) goes out as costs, lethal where only stereo sees an obstacle (what the LiDAR misses).
    """
    from stereoviz.io.export import export_snapshot
    from stereoviz.pipeline.costmap import DIFF_STEREO_ONLY, diff_to_costs

    values = np.asarray(costs, dtype=np.uint8)
    meta: dict[str, Any] = {"viewer": _as_dict(params), "recording": recording}
    if layer == "diff":
        values = diff_to_costs(values, DIFF_STEREO_ONLY)
        meta["diff"] = "lethal where stereo sees an obstacle and the LiDAR does not"
    folder = confined_path(Path(export_dir), sanitize_filename(base), must_exist=False)
    folder.mkdir(parents=True, exist_ok=True)
    files = export_snapshot(folder, layer, values, grid, meta, int(stamp_ns))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for f in (
            files.yaml,
            files.pgm,
            files.raw_yaml,
            files.raw_pgm,
            files.png,
            files.npy,
            files.json,
        ):
            zf.write(f, arcname=f.name)
    return buf.getvalue(), folder


def _as_dict(params: Any) -> dict[str, Any]:
    if hasattr(params, "__dataclass_fields__"):
        return dict(asdict(params))
    return dict(params or {})


def write_export(export_dir: Path, filename: str, data: bytes) -> Path:
    """Write ``data`` as ``export_dir/<sanitised filename>`` atomically; returns the path."""
    stem, dot, ext = filename.rpartition(".")
    safe = sanitize_filename(stem if dot else filename)
    if dot:
        safe = f"{safe}.{sanitize_filename(ext, default='bin', max_len=8)}"
    export_dir.mkdir(parents=True, exist_ok=True)
    path = confined_path(export_dir, safe, must_exist=False)
    atomic_write_bytes(path, data)
    return path
