"""`lerobot-train --policy.type=scan` and `lerobot-eval --policy.path=... --env.type=scan` as subprocesses, on
a tiny dataset collected by `gym-scan-collect`, offline and on CPU."""

import json
import shutil
import subprocess
from pathlib import Path

import pytest
from cli_run import BIN, ENV, run

from lerobot_scan.protocol.provenance import FIELDS as PROVENANCE

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def collected(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("data") / "pp_novel_panda"
    run([str(BIN / "gym-scan-collect"), "--task", "pp", "--split", "novel", "--robot", "panda",
         "--env-indices", "0,7", "--episodes-per-env", "2", "--workers", "1", "--root", str(root)],
        cwd=root.parent)  # fmt: skip
    return root


def test_train_then_eval(collected, tmp_path):
    train_dir = tmp_path / "train"
    run([str(BIN / "lerobot-train"), "--dataset.repo_id=local/scan_pp_novel_panda",
         f"--dataset.root={collected}", "--policy.type=scan", "--policy.device=cpu",
         "--policy.push_to_hub=false", "--policy.image_size=32", "--policy.n_demos=1", "--steps=2",
         "--save_freq=2", "--log_freq=1", "--batch_size=2", "--num_workers=0", f"--output_dir={train_dir}",
         "--env.type=scan", "--env.split=novel", "--env.env_indices=[0]", "--env.max_episode_steps=3",
         "--env_eval_freq=2", "--eval.n_episodes=1", "--eval.batch_size=1", "--eval.use_async_envs=false"],
        cwd=tmp_path)  # fmt: skip
    assert list((train_dir / "eval").rglob("*.mp4"))  # the train-time evaluation ran
    ckpt = train_dir / "checkpoints" / "last" / "pretrained_model"
    config = json.loads((ckpt / "config.json").read_text())
    assert config["type"] == "scan" and config["demo_root"] == str(collected) and config["fps"] == 10
    assert (ckpt / "policy_preprocessor.json").exists()

    eval_dir = tmp_path / "eval"
    run([str(BIN / "lerobot-eval"), f"--policy.path={ckpt}", "--policy.device=cpu",
         f"--policy.demo_root={collected}", "--env.type=scan", "--env.split=novel", "--env.env_indices=[0]",
         "--env.max_episode_steps=3", "--eval.n_episodes=1", "--eval.batch_size=1",
         "--eval.use_async_envs=false", f"--output_dir={eval_dir}"], cwd=tmp_path)  # fmt: skip
    info = json.loads((eval_dir / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1
    assert [entry["task_id"] for entry in info["per_task"]] == [0]

    # The paper's protocol on top of the same checkpoint: K-shot meta-test through lerobot-eval, resumable.
    fewshot_dir = tmp_path / "fewshot"
    fewshot = [str(BIN / "scan-fewshot-eval"), f"--policy-path={ckpt}", f"--demo-root={collected}",
               "--shots", "1", "--env-indices=0", "--episodes-per-env=2", "--max-episode-steps=3",
               f"--output-dir={fewshot_dir}"]  # fmt: skip
    out = run(fewshot, cwd=tmp_path)
    results = json.loads((fewshot_dir / "results.json").read_text())
    summary = results["shots"]["1"]
    assert summary["n_envs"] == 1 and summary["n_episodes"] == 2 and 0.0 <= summary["success_mean"] <= 1.0
    assert len(summary["stage_success_mean"]) == 2 and (fewshot_dir / "results.png").stat().st_size > 0
    assert "reusing" in run(fewshot, cwd=tmp_path) and "K=1: success" in out  # a rerun reuses finished K
    more = [a.replace("--episodes-per-env=2", "--episodes-per-env=3") for a in fewshot]  # not a 2-trial run
    proc = subprocess.run(more, cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=600)
    assert proc.returncode != 0 and "holds 2 episodes, not 3" in proc.stderr
    assert results["scenes"] == "pair"  # the default: each trial's scene keyed on the env's bowl pair
    robot = json.loads((collected / "meta" / "info.json").read_text())["robot_type"]
    assert {k: results[k] for k in PROVENANCE} == {  # what a reader needs, without parsing paths
        "policy_type": "scan", "obs_type": "images", "demo_robot": robot, "train_demo_robot": robot,
        "checkpoint_step": 2,
        "ema": False, "train_dataset": "local/scan_pp_novel_panda", "fine_tuned": False,
    }  # fmt: skip
    shared = [*fewshot, "--scenes=shared"]  # a rerun under the old scenes must not reuse this one
    proc = subprocess.run(shared, cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "played with --scenes pair, not shared" in proc.stderr
    other = tmp_path / "other_checkpoint"  # e.g. a validation rerun that chose another step
    shutil.copytree(ckpt, other)
    moved = [a.replace(f"--policy-path={ckpt}", f"--policy-path={other}") for a in fewshot]
    proc = subprocess.run(moved, cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and f"played with --policy-path {Path(ckpt).resolve()}, not" in proc.stderr

    # Two lerobot-eval workers over disjoint envs, merged; and the swap control (env 7 is env 0 reversed).
    swap_dir = tmp_path / "swap"
    run([*fewshot[:3], "--shots", "1", "--env-indices=0,7", "--episodes-per-env=2", "--max-episode-steps=3",
         "--workers=2", "--swap-demos", "--videos-per-env=1", f"--output-dir={swap_dir}"],
        cwd=tmp_path)  # fmt: skip
    swapped = json.loads((swap_dir / "results.json").read_text())
    assert swapped["swapped_demos"] and swapped["shots"]["1"]["n_envs"] == 2
    videos = [v for e in json.loads((swap_dir / "k1" / "eval_info.json").read_text())["per_task"]
              for v in e["metrics"]["video_paths"]]  # fmt: skip
    assert len(videos) == 2 and all(Path(v).exists() for v in videos)  # each env's first trial only
    assert set(swapped["shots"]["1"]["success_by_slot"]) == {"front", "rear"}
    assert (swap_dir / "swapped_demos" / "meta" / "info.json").exists()

    # Closed-loop validation curve over the run's checkpoints.
    val = [str(BIN / "scan-checkpoint-eval"), f"--train-dir={train_dir}", f"--set=novel={collected}:0",
           "--shots=1", "--episodes-per-env=1", "--max-episode-steps=3"]  # fmt: skip
    assert "best step 2" in run(val, cwd=tmp_path)
    curve = json.loads((train_dir / "val" / "curve.json").read_text())
    assert [row["step"] for row in curve["rows"]] == [2] and curve["rows"][0]["states"] == 2 * 2 * 16
    assert (train_dir / "val" / "curve.png").exists()
    best = json.loads((train_dir / "val" / "best.json").read_text())
    assert best == {"step": 2, "checkpoint": "checkpoints/000002", "steps": [2], "chosen_by": "novel"}

    # A shippable folder: no training-machine path left, loads and evaluates with demos given at eval time.
    shipped = tmp_path / "shipped"
    run([str(BIN / "scan-export"), str(ckpt), str(shipped)], cwd=tmp_path)
    config = json.loads((shipped / "config.json").read_text())
    assert config["demo_root"] is None and not (shipped / "train_config.json").exists()
    assert str(tmp_path) not in "".join(p.read_text() for p in shipped.glob("*.json"))
    assert "library_name: lerobot" in (shipped / "README.md").read_text()
    run([str(BIN / "lerobot-eval"), f"--policy.path={shipped}", "--policy.device=cpu",
         f"--policy.demo_root={collected}", "--env.type=scan", "--env.split=novel", "--env.env_indices=[7]",
         "--env.max_episode_steps=2", "--eval.n_episodes=1", "--eval.batch_size=1",
         "--eval.use_async_envs=false", f"--output_dir={tmp_path / 'shipped_eval'}"],
        cwd=tmp_path)  # fmt: skip

    # Attention maps and t-SNE of the contexts of one recorded playout.
    vis_dir = tmp_path / "vis"
    run([str(BIN / "scan-visualize"), f"--policy-path={ckpt}", f"--demo-root={collected}", "--n-demos=2",
         "--env-index=0", "--max-episode-steps=4", f"--output-dir={vis_dir}"], cwd=tmp_path)  # fmt: skip
    record = json.loads((vis_dir / "attention.json").read_text())
    attention = record["attention"]  # (T, K, L): a distribution over each demo's frames at every step
    assert len(attention) == record["length"] and len(attention[0]) == 2
    assert all(abs(sum(row) - 1) < 1e-4 for step in attention for row in step)
    assert {d["episode"] for d in record["demos"]} == {0, 1}
    for name in ("attention.png", "tsne.png", "rollout.mp4"):
        assert (vis_dir / name).stat().st_size > 1000

    # Experiment 2 of the paper: K demos of which n = 0..K are sub-optimal, collected and evaluated.
    robust_dir = tmp_path / "robust"
    robust_args = [str(BIN / "scan-robustness"), f"--policy=scan={ckpt}", "--k=1", "--episodes=1",
                   "--max-episode-steps=3", "--detours=3", f"--output-dir={robust_dir}"]  # fmt: skip
    run([*robust_args, "--env-indices=0,1"], cwd=tmp_path)
    robust = json.loads((robust_dir / "results.json").read_text())
    assert set(robust["success"]["scan"]) == {"0", "1"} and (robust_dir / "results.png").exists()
    assert set(robust["per_env"]["scan"]["1"]) == {"0", "1"} and robust["env_indices"] == [0, 1]
    provenance = robust["policies"]["scan"]  # what each curve was measured with, as every results.json has
    assert (provenance["policy_type"], provenance["demo_robot"]) == ("scan", "ur5e")
    assert provenance["fine_tuned"] is False and provenance["checkpoint_step"] is not None
    episodes = [json.loads(line) for line in (robust_dir / "demos/sub1/meta/scan_episodes.jsonl").open()]
    assert [(e["suboptimal"], e["detours"]) for e in episodes] == [(True, 3), (True, 3)]  # K = 1 per env
    # The length bias is recorded: n = 0 has only optimal demos, n = K only (longer) sub-optimal ones.
    assert robust["detours"] == 3 and robust["demo_length"]["0"]["suboptimal"] is None
    assert robust["demo_length"]["1"]["optimal"] is None
    assert robust["demo_length"]["1"]["suboptimal"] > robust["demo_length"]["0"]["optimal"]
    # A rerun over other environments into the same folder is refused, not mixed with the first's demos.
    rerun = subprocess.run(
        [*robust_args, "--env-indices=2"], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert rerun.returncode == 2 and "different arguments" in rerun.stderr, rerun.stderr[-2000:]

    # Fine-tuning (same expert, demos with actions) is one lerobot-train from the checkpoint at lr 2e-5.
    ft_dir = tmp_path / "finetune"
    run([str(BIN / "lerobot-train"), f"--policy.path={ckpt}", "--policy.lr=2e-5", "--policy.device=cpu",
         "--policy.push_to_hub=false", "--policy.demo_root=null", "--policy.demo_repo_id=null",
         "--dataset.repo_id=local/scan_pp_novel_panda", f"--dataset.root={collected}", "--steps=1",
         "--save_freq=1", "--batch_size=2", "--num_workers=0", f"--output_dir={ft_dir}"],
        cwd=tmp_path)  # fmt: skip
    tuned = json.loads((ft_dir / "checkpoints/last/pretrained_model/config.json").read_text())
    assert tuned["lr"] == 2e-5 and tuned["demo_root"] == str(collected)


def test_lerobots_act_trains_on_the_cameras_alone_and_is_meta_tested(collected, tmp_path):
    """Image ACT as `TYPE=act` in the image recipe trains it: `--policy.input_features` keeps the cameras
    and the arm state (the dataset also holds the objects' privileged state, which ACT would otherwise
    read), nothing is downloaded, and `scan-fewshot-eval` meta-tests it on camera observations."""
    image = {"type": "VISUAL", "shape": [3, 64, 64]}
    features = {f"observation.images.{k}": image for k in ("front", "crop", "depth")}
    features["observation.state"] = {"type": "STATE", "shape": [4]}
    info = json.loads((collected / "meta" / "info.json").read_text())["features"]
    assert "observation.environment_state" in info and set(features) <= set(info)
    train_dir = tmp_path / "train"
    run([str(BIN / "lerobot-train"), "--dataset.repo_id=local/scan_pp_novel_panda",
         f"--dataset.root={collected}", "--policy.type=act", "--policy.device=cpu",
         "--policy.push_to_hub=false", "--policy.pretrained_backbone_weights=null", "--policy.chunk_size=4",
         "--policy.n_action_steps=4",
         f"--policy.input_features={json.dumps(features)}", "--steps=1", "--save_freq=1", "--batch_size=2",
         "--num_workers=0", f"--output_dir={train_dir}"], cwd=tmp_path)  # fmt: skip
    ckpt = train_dir / "checkpoints" / "last" / "pretrained_model"
    assert set(json.loads((ckpt / "config.json").read_text())["input_features"]) == set(features)
    out_dir = tmp_path / "fewshot"
    run([str(BIN / "scan-fewshot-eval"), f"--policy-path={ckpt}", f"--demo-root={collected}", "--shots", "5",
         "--env-indices=0", "--episodes-per-env=1", "--max-episode-steps=3", "--videos-per-env=0",
         f"--output-dir={out_dir}"], cwd=tmp_path)  # fmt: skip
    results = json.loads((out_dir / "results.json").read_text())
    assert (results["policy_type"], results["obs_type"], results["ema"]) == ("act", "images", False)
    assert results["shots"]["5"]["n_episodes"] == 1
