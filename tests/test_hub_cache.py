"""Hub-style loading as users do it, offline: the shipped state-track checkpoint laid out in a Hugging Face
cache (``$HF_HOME/hub/models--<org>--<name>/snapshots/<rev>/``) loads by repo id with
``ScanPolicy.from_pretrained`` and with ``lerobot-eval --policy.path=<org>/<name>``; every shipped folder
loads without training paths, the shipped image BC grasps and the shipped image SCANs read their demos."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from cli_run import BIN, run

SHIPPED = Path(__file__).resolve().parent.parent / "checkpoints" / "scan_pp_state"
REPO_ID = "scan-lerobot/scan_pp_state"
REVISION = "0123456789abcdef0123456789abcdef01234567"
# Per shipped demo-conditioned image policy: its task (collector's name, env id), a novel environment with a
# rear-slot target and that environment's reverse (same bowls, other target), whose demos make the swap
# control (PPP: a pair it succeeds on in both orders, results/image_track/ppp_task_ema/test_ur5e/
# success_by_bowl.json).
IMAGE_POLICIES = {
    "scan_pp_image": ("pp", "ScanPickPlace-v0", 14, 1),
    "scan_ppp_image": ("ppp", "ScanPickPlacePush-v0", 29, 10),
    "taskemb_pp_image": ("pp", "ScanPickPlace-v0", 14, 1),
    "tanet_pp_image": ("pp", "ScanPickPlace-v0", 14, 1),
}


def make_hub_cache(folder: Path, repo_id: str, hf_home: Path) -> Path:
    """Lay ``folder`` out as the Hub cache does after a download of ``repo_id`` at ``main``."""
    repo = hf_home / "hub" / f"models--{repo_id.replace('/', '--')}"
    snapshot = repo / "snapshots" / REVISION
    shutil.copytree(folder, snapshot)
    (repo / "refs").mkdir(parents=True)
    (repo / "refs" / "main").write_text(REVISION)
    return snapshot


@pytest.fixture
def hub_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    if not (SHIPPED / "model.safetensors").exists():
        pytest.fail(f"{SHIPPED} is missing: it is part of the repository")
    home = tmp_path / "hf_home"
    make_hub_cache(SHIPPED, REPO_ID, home)
    monkeypatch.setenv("HF_HOME", str(home))
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    return home


def test_from_pretrained_by_repo_id_offline(hub_home: Path) -> None:
    import huggingface_hub.constants as hub_constants

    from lerobot_scan.policies.scan.modeling_scan import ScanPolicy

    # huggingface_hub reads HF_HOME at import; point its cache at the test's.
    original = hub_constants.HF_HUB_CACHE
    hub_constants.HF_HUB_CACHE = str(hub_home / "hub")
    try:
        policy = ScanPolicy.from_pretrained(REPO_ID)
    finally:
        hub_constants.HF_HUB_CACHE = original
    assert policy.config.obs_type == "state" and policy.config.type == "scan"
    local = ScanPolicy.from_pretrained(SHIPPED)
    for (name, a), (_, b) in zip(policy.state_dict().items(), local.state_dict().items(), strict=True):
        assert a.equal(b), name


def test_lerobot_eval_with_a_repo_id(hub_home: Path, tmp_path: Path) -> None:
    demos = tmp_path / "demos"
    bin_dir = Path(sys.executable).parent
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    subprocess.run([str(bin_dir / "gym-scan-collect"), "--task", "pp", "--split", "novel", "--robot", "ur5e",
                    "--obs-type", "state", "--env-indices", "3", "--episodes-per-env", "2", "--workers", "1",
                    "--root", str(demos)], check=True, env=env, capture_output=True, timeout=300)  # fmt: skip
    out = tmp_path / "eval"
    proc = subprocess.run([str(bin_dir / "lerobot-eval"), f"--policy.path={REPO_ID}", "--policy.device=cpu",
                           f"--policy.demo_root={demos}", "--policy.n_demos=2", "--env.type=scan",
                           "--env.obs_type=state", "--env.split=novel", "--env.env_indices=[3]",
                           "--env.render_size=32", "--eval.n_episodes=1", "--eval.batch_size=1",
                           "--eval.use_async_envs=false", f"--output_dir={out}"],
                          env=env, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    info = json.loads((out / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1


@pytest.mark.parametrize("name", ["scan_pp_state", "scan_ppp_state"])
def test_shipped_checkpoints_load_without_training_paths(name: str) -> None:
    from lerobot_scan.policies.scan.modeling_scan import ScanPolicy

    folder = SHIPPED.parent / name
    policy = ScanPolicy.from_pretrained(folder)
    assert policy.config.obs_type == "state" and policy.config.demo_root is None
    assert (
        "Meta-test" in (folder / "README.md").read_text()
        and "/work/" not in (folder / "config.json").read_text()
    )


def test_shipped_image_bc_grasps_in_lerobot_eval(tmp_path: Path) -> None:
    """`checkpoints/bc_pp_image` (images only, rung (a) of results/perception) picks and places through the
    real `lerobot-eval` on two of its environments, with trial seeds of its held-out test."""
    from lerobot_scan.policies.bc.modeling_bc import BCPolicy

    folder = SHIPPED.parent / "bc_pp_image"
    policy = BCPolicy.from_pretrained(folder)
    assert policy.config.obs_type == "images" and policy.config.aux_state_weight > 0
    assert "/work/" not in (folder / "config.json").read_text()
    assert "96.25" in (folder / "README.md").read_text()
    out = tmp_path / "eval"
    run([str(BIN / "lerobot-eval"), f"--policy.path={folder}", "--policy.device=cpu", "--env.type=scan",
         "--env.split=base", "--env.env_indices=[0,63]", "--env.render_size=32", "--eval.n_episodes=2",
         "--eval.batch_size=2", "--eval.use_async_envs=false", "--seed=1000",
         "--env.scenes=shared",  # the scenes of that test (made before the pair keying)
         f"--output_dir={out}"], cwd=tmp_path)  # fmt: skip
    overall = json.loads((out / "eval_info.json").read_text())["overall"]
    assert overall["n_episodes"] == 4 and overall["pc_success"] == 100.0


@pytest.fixture(scope="module")
def novel_demos(tmp_path_factory: pytest.TempPathFactory):
    """Five fresh UR5e image demos of a novel environment and of its reverse, collected once per (task,
    environment) by the real `gym-scan-collect` and shared by the policies tested there."""
    folders: dict[tuple[str, int, int], Path] = {}

    def collect(task: str, env_index: int, reverse: int) -> Path:
        key = (task, env_index, reverse)
        if key not in folders:
            root = tmp_path_factory.mktemp(f"demos_{task}_{env_index}") / "demos"
            run([str(BIN / "gym-scan-collect"), "--task", task, "--split", "novel", "--robot", "ur5e",
                 "--env-indices", f"{env_index},{reverse}", "--episodes-per-env", "5", "--seed", "100",
                 "--workers", "1", "--root", str(root)], cwd=root.parent)  # fmt: skip
            folders[key] = root
        return folders[key]

    return collect


@pytest.mark.parametrize("name", sorted(IMAGE_POLICIES))
def test_shipped_image_policy_reads_its_demos_in_lerobot_eval(name: str, novel_demos, tmp_path: Path) -> None:
    """`checkpoints/scan_pp_image`, `scan_ppp_image`, `taskemb_pp_image` and `tanet_pp_image` (images only,
    results/image_track/) succeed on a novel environment they never saw from 5 fresh UR5e image demos, and
    fail when the demos are the reverse environment's (same scene, other bowl): they read them. The real
    `scan-fewshot-eval` and `lerobot-eval`."""
    from lerobot.policies.factory import get_policy_class

    import lerobot_scan

    lerobot_scan.register()  # what LeRobot's plugin discovery does in its CLIs
    task, gym_id, env_index, reverse = IMAGE_POLICIES[name]
    folder = SHIPPED.parent / name
    policy_type = json.loads((folder / "config.json").read_text())["type"]
    assert policy_type == name.split("_")[0]
    policy = get_policy_class(policy_type).from_pretrained(folder)
    assert policy.config.obs_type == "images" and policy.config.demo_root is None
    assert "/work/" not in (folder / "config.json").read_text()
    demos = novel_demos(task, env_index, reverse)
    successes, picks = {}, {}
    for swap in (False, True):
        out = tmp_path / f"eval_swap{int(swap)}"
        run([str(BIN / "scan-fewshot-eval"), "--policy-path", str(folder), "--task", gym_id,
             "--demo-root", str(demos), "--shots", "5", "--env-indices", str(env_index),
             "--episodes-per-env", "2", "--batch-size", "2", "--render-size", "32",
             "--output-dir", str(out),
             *(["--swap-demos"] if swap else [])], cwd=tmp_path)  # fmt: skip
        summary = json.loads((out / "results.json").read_text())["shots"]["5"]
        successes[swap], picks[swap] = summary["success_mean"], summary["stage_success_mean"][0]
    # Two trials of the meta-test's scenes (keyed on the bowl pair): the right demos complete the task in at
    # least one, the reverse's never, though the policy still picks the cube.
    assert successes[False] >= 0.5 and successes[True] == 0.0 and picks[True] >= 0.5, (successes, picks)
