"""`scan-report`: a self-contained HTML page of a results folder, loaded in a real headless Chromium.

The results come from the real commands: `scan-fewshot-eval` of the shipped state-track checkpoint on one
novel environment, conditioned on demos collected here. The page must embed every asset (no file or network
reference), and Chromium must render it; the screenshot is kept in the test's folder."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

BIN = Path(sys.executable).parent
SHIPPED = Path(__file__).resolve().parent.parent / "checkpoints" / "scan_pp_state"
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}


def run(args: list[str]) -> None:
    proc = subprocess.run(args, env=ENV, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"{args[0]} failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"


def test_report_page_renders_in_chromium(tmp_path: Path) -> None:
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    assert chromium, "Chromium is missing: .ci/run installs it (apt-get install chromium)"
    demos = tmp_path / "demos"
    run([str(BIN / "gym-scan-collect"), "--task", "pp", "--split", "novel", "--robot", "ur5e", "--obs-type",
         "state", "--env-indices", "3", "--episodes-per-env", "5", "--workers", "1", "--seed", "100",
         "--root", str(demos)])  # fmt: skip
    results = tmp_path / "results"
    run([str(BIN / "scan-fewshot-eval"), f"--policy-path={SHIPPED}", f"--demo-root={demos}", "--shots", "5",
         "--env-indices=3", "--episodes-per-env=2", "--render-size=64",
         f"--output-dir={results / 'pp' / 'test_scan_ur5e'}"])  # fmt: skip
    run([str(BIN / "scan-report"), str(results)])
    page = (results / "report.html").read_text()
    assert "<table>" in page and "<video" in page and "Table 1" in page
    references = re.findall(r'(?:src|href)="([^"]*)"', page)
    assert references and all(ref.startswith("data:") for ref in references), "a non-embedded asset"
    shot = tmp_path / "report.png"
    proc = subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--window-size=1200,1600",
                           f"--screenshot={shot}", (results / "report.html").as_uri()],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0 and shot.stat().st_size > 20_000, proc.stderr[-2000:]
