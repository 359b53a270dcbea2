"""Run the ``stereoviz`` command line in a subprocess, as a user's shell would."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def run_cli(
    *args: str, timeout: float = 300, cwd: str | Path | None = None
) -> subprocess.CompletedProcess[str]:
    """``python -m stereoviz ARGS`` with this interpreter; stdout and stderr captured as text."""
    return subprocess.run(
        [sys.executable, "-m", "stereoviz", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
    )
