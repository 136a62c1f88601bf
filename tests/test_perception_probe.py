"""`benchmarks/perception.py` on a real image collection: fresh heads trained on the probe labels, and the
frozen encoders of a checkpoint written by the real `lerobot-train`."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

BIN = Path(sys.executable).parent
PROBE = Path(__file__).resolve().parent.parent / "benchmarks" / "perception.py"
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}


def run(args: list[str], cwd: Path) -> None:
    proc = subprocess.run(args, cwd=cwd, env=ENV, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"{args[:2]} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"


@pytest.fixture(scope="module")
def images(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("probe") / "pp_images"
    run([str(BIN / "gym-scan-collect"), "--task", "pp", "--split", "base", "--robot", "panda",
         "--env-indices", "0,21", "--episodes-per-env", "3", "--workers", "1", "--root", str(root),
         "--repo-id", "local/probe"], cwd=root.parent)  # fmt: skip
    return root


def check(result: Path, sources: set[str]) -> dict:
    errors = json.loads(result.read_text())["errors_cm"]
    assert set(errors) == {"mean"} | sources
    for source in errors.values():
        for target in ("cube", "front bowl", "rear bowl", "cube near"):  # every playout nears the cube
            assert math.isfinite(source[target]) and 0 <= source[target] < 50
        assert "cube by bowls" in source  # NaN when no held-out cube started in that quarter
    assert errors["mean"]["cube"] > 0.5  # the cube moves between episodes: the mean is no answer
    return errors


def test_fresh_heads(images, tmp_path):
    out = tmp_path / "fresh.json"
    run([sys.executable, str(PROBE), "--root", str(images), "--repo-id", "local/probe", "--holdout", "3",
         "--steps", "3", "--batch-size", "8", "--json", str(out)], cwd=tmp_path)  # fmt: skip
    assert "3 steps" in json.loads(out.read_text())["mode"]
    check(out, {"front", "crop"})


def test_frozen_encoders_of_a_checkpoint(images, tmp_path):
    train = tmp_path / "train"
    run([str(BIN / "lerobot-train"), "--dataset.repo_id=local/probe", f"--dataset.root={images}",
         "--policy.type=scan", "--policy.device=cpu", "--policy.push_to_hub=false", "--policy.n_demos=2",
         "--steps=1", "--save_freq=1", "--batch_size=2", "--num_workers=0", f"--output_dir={train}"],
        cwd=tmp_path)  # fmt: skip
    out = tmp_path / "frozen.json"
    ckpt = train / "checkpoints" / "last" / "pretrained_model"
    run([sys.executable, str(PROBE), "--root", str(images), "--repo-id", "local/probe", "--holdout", "3",
         "--policy-path", str(ckpt), "--json", str(out)], cwd=tmp_path)  # fmt: skip
    check(out, {"front", "crop"})
