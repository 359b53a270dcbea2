"""Import a script of ``benchmarks/`` or ``scripts/`` by name (the folders are not packages),
once per session."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

REPO = Path(__file__).resolve().parents[1]
BENCHMARKS = REPO / "benchmarks"
SCRIPTS = REPO / "scripts"


def _load(folder: Path, name: str) -> ModuleType:
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, folder / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def load_benchmark(name: str) -> ModuleType:
    """``benchmarks/<name>.py`` as a module (registered under ``name`` in ``sys.modules``)."""
    return _load(BENCHMARKS, name)


def load_script(name: str) -> ModuleType:
    """``scripts/<name>.py`` as a module (registered under ``name`` in ``sys.modules``)."""
    return _load(SCRIPTS, name)
