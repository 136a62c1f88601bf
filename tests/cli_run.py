"""Running the project's and LeRobot's CLIs as a user does, for the end-to-end tests."""

import os
import subprocess
import sys
from pathlib import Path

BIN = Path(sys.executable).parent
# One OpenMP thread: tiny steps, and a shared 2-core machine otherwise thrashes.
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}


def run(args: list[str], cwd: Path) -> str:
    """Run a CLI to completion (10 min at most); its output, or a failure showing its last lines."""
    proc = subprocess.run(args, cwd=cwd, env=ENV, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"{args[0]} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"
    return proc.stdout + proc.stderr
