"""The layering rule of ARCHITECTURE.md, checked in fresh interpreters."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "stereoviz"
HEAVY = ("viser", "onnxruntime", "open3d", "mcap", "mcap_ros2", "xgboost")


def _modules_after(import_stmt: str) -> set[str]:
    code = "import sys\n" + import_stmt + '\nprint("\\n".join(sorted(sys.modules)))\n'
    out = subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True
    ).stdout
    return set(out.split())


def _pipeline_modules() -> list[str]:
    return sorted(
        f"stereoviz.pipeline.{p.stem}"
        for p in (PKG / "pipeline").glob("*.py")
        if p.stem != "__init__"
    )


def test_pipeline_imports_nothing_heavy() -> None:
    mods = _pipeline_modules()
    stmt = "\n".join(f"import {m}" for m in mods) or "import stereoviz.pipeline"
    loaded = _modules_after(stmt)
    heavy = sorted(m for m in loaded if m.split(".")[0] in HEAVY)
    assert heavy == [], f"stereoviz.pipeline pulled in {heavy}"


def test_cli_help_imports_nothing_heavy() -> None:
    loaded = _modules_after("from stereoviz.cli import build_parser; build_parser()")
    heavy = sorted(
        m for m in loaded if m.split(".")[0] in HEAVY + ("cv2", "scipy", "numpy", "torch")
    )
    assert heavy == [], f"building the CLI parser imported {heavy}"


@pytest.mark.parametrize("sub", ["pipeline", "types", "errors"])
def test_lower_layers_do_not_import_upper(sub: str) -> None:
    paths = [PKG / f"{sub}.py"] if (PKG / f"{sub}.py").exists() else list((PKG / sub).glob("*.py"))
    for path in paths:
        text = path.read_text()
        for upper in (
            "stereoviz.models",
            "stereoviz.io",
            "stereoviz.sim",
            "stereoviz.ui",
            "stereoviz.cli",
        ):
            assert f"import {upper}" not in text and f"from {upper}" not in text, (
                f"{path.name} imports {upper}"
            )
