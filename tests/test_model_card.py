"""Model cards, checked offline by rendering them: LeRobot's ``push_model_to_hub`` (what
``lerobot-train --policy.push_to_hub=true`` calls) with the upload intercepted, and ``scan-export --results``.
Both name the training data; the exported card carries the measured meta-test."""

from __future__ import annotations

import json
import shutil
import types
from pathlib import Path

import pytest
from huggingface_hub import ModelCard

from lerobot_scan.checksums import verify

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = ROOT / "checkpoints" / "scan_pp_state"
RESULTS = ROOT / "results" / "state_track" / "pp" / "ema" / "test_scan_ur5e_step2000" / "results.json"


@pytest.fixture(scope="module")
def tiny_state_dataset(tmp_path_factory) -> Path:
    from gym_scan.collect import main as collect

    root = tmp_path_factory.mktemp("card") / "tiny"
    assert collect(["--task", "pp", "--split", "base", "--robot", "panda", "--obs-type", "state",
                    "--env-indices", "0", "--episodes-per-env", "1", "--workers", "1", "--root", str(root),
                    "--repo-id", "local/tiny_state"]) == 0  # fmt: skip
    return root


def test_push_to_hub_card_names_the_training_data(tiny_state_dataset, tmp_path, monkeypatch):
    import lerobot.policies.pretrained as pretrained
    from lerobot.configs.default import DatasetConfig
    from lerobot.configs.train import TrainPipelineConfig
    from lerobot.datasets import LeRobotDatasetMetadata

    from lerobot_scan.policies.scan.modeling_scan import ScanPolicy

    uploaded = tmp_path / "uploaded"

    def upload_folder(self, repo_id: str, folder_path: Path, **kwargs):
        shutil.copytree(folder_path, uploaded)
        return types.SimpleNamespace(repo_url=types.SimpleNamespace(url=f"https://huggingface.co/{repo_id}"))

    # The network edge only: repo creation, upload and the Hub's YAML validation endpoint.
    monkeypatch.setattr(
        pretrained.HfApi, "create_repo", lambda self, repo_id, **kw: types.SimpleNamespace(repo_id=repo_id)
    )
    monkeypatch.setattr(pretrained.HfApi, "upload_folder", upload_folder)
    monkeypatch.setattr(pretrained.ModelCard, "validate", lambda self, *args, **kwargs: None)
    policy = ScanPolicy.from_pretrained(SHIPPED)
    policy.config.repo_id = "me/scan_pp_state"
    policy.config.demo_repo_id = "local/scan_pp_base_ur5e_state"
    meta = LeRobotDatasetMetadata("local/tiny_state", root=tiny_state_dataset)
    cfg = TrainPipelineConfig(
        dataset=DatasetConfig(repo_id="local/tiny_state", root=str(tiny_state_dataset)),
        policy=policy.config,
        output_dir=tmp_path / "out",
    )
    policy.push_model_to_hub(cfg, dataset_meta=meta)

    assert {"README.md", "config.json", "model.safetensors"} <= {p.name for p in uploaded.iterdir()}
    card = ModelCard.load(uploaded / "README.md")
    assert card.data.library_name == "lerobot" and "few-shot-imitation" in card.data.tags
    assert "- Playouts: `local/tiny_state`, 1 episodes" in card.text
    assert "`local/scan_pp_base_ur5e_state` (a separate demo dataset: different expert)" in card.text
    assert "`observation.environment_state` + `observation.state` (state track)" in card.text
    assert "--env.task=ScanPickPlace-v0 --env.split=novel --env.obs_type=state" in card.text
    assert "## Meta-test\n\nNot measured when this card was written." in card.text


def test_scan_export_card_carries_the_measured_meta_test(tmp_path, capsys):
    from lerobot_scan.protocol.export import main as export

    dst = tmp_path / "scan_pp_state"
    assert export([str(SHIPPED), str(dst), "--results", str(RESULTS)]) == 0
    text = (dst / "README.md").read_text()
    summary = json.loads(RESULTS.read_text())["shots"]["5"]
    assert (
        f"- K = 5: success {100 * summary['success_mean']:.2f} % ± {100 * summary['success_std']:.2f} %"
        in text
    )
    assert "(mean ± std over 56 environments x 20 trials); by target slot: front" in text
    assert ModelCard(text).data.library_name == "lerobot"
    provenance = json.loads((dst / "provenance.json").read_text())  # what results.json records of it
    assert provenance["policy_type"] == "scan" and provenance["checkpoint_step"] == 2000
    sums = (dst / "SHA256SUMS").read_text()  # every tensor file, in sha256sum's format
    assert sorted(line.split()[1] for line in sums.splitlines()) == sorted(
        p.name for p in dst.glob("*.safetensors")
    )
    assert export([str(SHIPPED), str(tmp_path / "x"), "--results", str(tmp_path / "missing.json")]) == 2
    assert "missing.json" in capsys.readouterr().err and not (tmp_path / "x").exists()


def test_usage_gives_bc_no_demo_flags_and_takes_the_environments():
    from lerobot_scan.policies.common.card import usage

    assert "--policy.demo_root" in usage({"type": "scan", "n_demos": 5}, None)
    bc = usage({"type": "bc"}, "ScanPickPlace-v0", "--env.split=base --env.env_indices='[0]'")
    assert "demo_root" not in bc and "--env.split=base --env.env_indices='[0]'" in bc


@pytest.mark.parametrize("folder", sorted(p.name for p in (ROOT / "checkpoints").iterdir() if p.is_dir()))
def test_shipped_folders_hold_no_training_machine_path(folder):
    """A shipped folder names no dataset, output folder or home of the machine it was trained on."""
    config = json.loads((ROOT / "checkpoints" / folder / "config.json").read_text())
    assert config.get("pretrained_path") is None and config.get("demo_root") is None
    texts = [p.read_text() for p in (ROOT / "checkpoints" / folder).glob("*.json")]
    for marker in ('"outputs/', '"data/', "/tmp/", "/root/", "/home/", "/work/"):
        assert not any(marker in text for text in texts), f"{folder} holds a path with {marker}"
    verify(ROOT / "checkpoints" / folder)  # and its tensor files are the ones exported
    assert "model.safetensors" in (ROOT / "checkpoints" / folder / "SHA256SUMS").read_text()
