"""The state track through `lerobot-train` / `lerobot-eval` as subprocesses: every policy type, LeRobot's
accelerate path on 2 CPU processes, and `kill -9` then `--resume=true` against the uninterrupted run (a tiny
state-only dataset collected by `gym-scan-collect`, offline and on CPU). Its own file so pytest-xdist runs it
beside tests/test_lerobot_cli.py."""

import json
import subprocess
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from cli_run import BIN, ENV, run
from safetensors.torch import load_file

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def collected_state(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("data_state") / "pp_novel_panda_state"
    run([str(BIN / "gym-scan-collect"), "--task", "pp", "--split", "novel", "--robot", "panda", "--obs-type",
         "state", "--env-indices", "0,7", "--episodes-per-env", "3", "--workers", "1", "--root", str(root)],
        cwd=root.parent)  # fmt: skip
    return root


@pytest.mark.parametrize("policy_type", ["scan", "bc", "taskemb", "tanet", "metabc-maml", "metabc-daml"])
def test_state_track_trains_and_evaluates_every_type(policy_type, collected_state, tmp_path):
    """The state track through the real CLIs: no camera in the data, none in the eval env."""
    info = json.loads((collected_state / "meta" / "info.json").read_text())
    assert not any(f.get("dtype") in ("image", "video") for f in info["features"].values())
    names = info["features"]["observation.environment_state"]["names"]
    assert names[:4] == ["cube_x", "cube_y", "cube_z", "cube_yaw"] and len(names) == 22
    type_name, _, algorithm = policy_type.partition("-")
    train_dir = tmp_path / "train"
    run([str(BIN / "lerobot-train"), "--dataset.repo_id=local/state", f"--dataset.root={collected_state}",
         f"--policy.type={type_name}", "--policy.obs_type=state", "--policy.device=cpu",
         "--policy.push_to_hub=false", "--policy.n_demos=2", "--steps=2", "--save_freq=2", "--batch_size=2",
         "--num_workers=0", f"--output_dir={train_dir}",
         *([f"--policy.algorithm={algorithm}"] if algorithm else [])], cwd=tmp_path)  # fmt: skip
    ckpt = train_dir / "checkpoints" / "last" / "pretrained_model"
    config = json.loads((ckpt / "config.json").read_text())
    assert config["obs_type"] == "state"
    assert set(config["input_features"]) == {"observation.state", "observation.environment_state"}
    # scan-fewshot-eval picks --env.obs_type=state from the checkpoint; env 7 is env 0 reversed.
    out_dir = tmp_path / "fewshot"
    out = run([str(BIN / "scan-fewshot-eval"), f"--policy-path={ckpt}", f"--demo-root={collected_state}",
               "--shots", "2", "--env-indices=0,7", "--episodes-per-env=1", "--max-episode-steps=3",
               "--render-size=32", "--swap-demos", f"--output-dir={out_dir}"], cwd=tmp_path)  # fmt: skip
    assert "--env.obs_type=state" in out
    results = json.loads((out_dir / "results.json").read_text())
    assert results["shots"]["2"]["n_envs"] == 2 and results["swapped_demos"]
    assert results["policy_type"] == type_name and results["obs_type"] == "state"
    if type_name in ("scan", "tanet"):  # the two that attend: SCAN per demo, TANet over the fused demos
        vis = tmp_path / "vis"
        run([str(BIN / "scan-visualize"), f"--policy-path={ckpt}", f"--demo-root={collected_state}",
             "--n-demos=2", "--env-index=0", "--max-episode-steps=4", f"--output-dir={vis}"],
            cwd=tmp_path)  # fmt: skip
        record = json.loads((vis / "attention.json").read_text())
        assert record["policy_type"] == type_name and (vis / "attention.png").is_file()
        assert len(record["demos"]) == (2 if type_name == "scan" else 1)
        assert (vis / "tsne.png").is_file() == (type_name == "scan")


# meta-BC: a second-order inner loop under DDP.
@pytest.mark.parametrize("policy_type", ["scan", "metabc-daml"])
def test_accelerate_two_processes_train_and_resume(policy_type, collected_state, tmp_path):
    """LeRobot's multi-process path on CPU: `accelerate launch --multi_gpu` (torchrun, gloo) runs 2 ranks,
    each with its own demo stream; the checkpoint resumes under the same launcher."""
    type_name, _, algorithm = policy_type.partition("-")
    launch = [str(BIN / "accelerate"), "launch", "--multi_gpu", "--num_processes=2", "--num_machines=1",
              "--mixed_precision=no", "--dynamo_backend=no", "--main_process_port=0"]  # fmt: skip
    train_dir = tmp_path / "train"
    out = run([*launch, str(BIN / "lerobot-train"), "--dataset.repo_id=local/state",
               f"--dataset.root={collected_state}", f"--policy.type={type_name}", "--policy.obs_type=state",
               *([f"--policy.algorithm={algorithm}"] if algorithm else []),
               "--policy.device=cpu", "--policy.push_to_hub=false", "--policy.n_demos=2", "--steps=2",
               "--policy.ema_decay=0.99", "--save_freq=2", "--batch_size=2", "--num_workers=0",
               f"--output_dir={train_dir}"], cwd=tmp_path)  # fmt: skip
    assert "Effective batch size: 2 x 2 = 4" in out
    last = train_dir / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    out = run([*launch, str(BIN / "lerobot-train"), f"--config_path={last}", "--resume=true", "--steps=4"],
              cwd=tmp_path)  # fmt: skip
    assert "Effective batch size: 2 x 2 = 4" in out
    weights = load_file(train_dir / "checkpoints" / "000004" / "pretrained_model" / "model.safetensors")
    assert weights["ema.updates"].item() == 4  # lerobot-train updates the weights' EMA, and resumes it


def test_kill_9_then_resume_equals_the_uninterrupted_run(collected_state, tmp_path):
    """`kill -9` during lerobot-train, then `--resume=true`: the final weights (and their EMA) are bit for
    bit those of the same run uninterrupted; the demo draws continue from the checkpoint's step count.
    Batches of one keep all 200 steps inside the first epoch (201 frames) wherever the kill lands: LeRobot
    0.6.1 resumes a later epoch with the first epoch's order (accelerate's DataLoaderShard calls
    ``sampler.set_epoch(0)`` after a restart, over the epoch ``EpisodeAwareSampler.load_state_dict`` set;
    docs/reliability.md)."""
    train = [str(BIN / "lerobot-train"), "--dataset.repo_id=local/state",
             f"--dataset.root={collected_state}", "--policy.type=scan", "--policy.obs_type=state",
             "--policy.device=cpu", "--policy.push_to_hub=false", "--policy.n_demos=2",
             "--policy.ema_decay=0.9", "--steps=200", "--save_freq=20", "--batch_size=1", "--num_workers=0",
             "--seed=3"]  # fmt: skip
    frames = json.loads((collected_state / "meta" / "info.json").read_text())["total_frames"]
    assert frames > 200, f"{frames} frames: 200 steps of one sample would leave the first epoch"
    whole, broken = tmp_path / "whole", tmp_path / "broken"
    run([*train, f"--output_dir={whole}"], cwd=tmp_path)
    proc = subprocess.Popen([*train, f"--output_dir={broken}"], cwd=tmp_path, env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    # `last` is linked once a checkpoint is complete: waiting for 000020's files alone could kill the run
    # before the link, leaving nothing to resume from (the recipes' resume reads `last`).
    last = broken / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    while not last.exists() and proc.poll() is None:
        time.sleep(0.05)
    proc.kill()  # SIGKILL: no clean-up of any kind
    proc.wait()
    assert not (broken / "checkpoints" / "000200").exists(), "the run ended before it could be killed"
    run([str(BIN / "lerobot-train"), f"--config_path={last}", "--resume=true"], cwd=tmp_path)
    final = "checkpoints/000200/pretrained_model"
    a, b = load_file(whole / final / "model.safetensors"), load_file(broken / final / "model.safetensors")
    assert a.keys() == b.keys() and any(k.startswith("ema.") for k in a)
    assert all(torch.equal(a[k], b[k]) for k in a), [k for k in a if not torch.equal(a[k], b[k])][:5]
    assert json.loads((broken / final / "demo_draws.json").read_text()) == {"steps": 200}


def test_ending_failed_trials_early_keeps_every_trial_outcome(collected_state, tmp_path):
    """The shipped state SCAN conditioned on the reverse environments' demos puts the cube in the
    distractor: `scan-fewshot-eval` ends those trials there (its default), with the same outcome trial by
    trial (success and stages reached) as playing them to the time limit (`--full-episodes`)."""
    shipped = Path(__file__).resolve().parent.parent / "checkpoints" / "scan_pp_state"
    outcomes = {}
    for full in (False, True):
        out_dir = tmp_path / f"full{int(full)}"
        run([str(BIN / "scan-fewshot-eval"), f"--policy-path={shipped}", f"--demo-root={collected_state}",
             "--shots", "2", "--env-indices=0,7", "--episodes-per-env=3", "--batch-size=3",
             "--videos-per-env=0", "--swap-demos", *(["--full-episodes"] if full else []),
             f"--output-dir={out_dir}"], cwd=tmp_path)  # fmt: skip
        assert json.loads((out_dir / "results.json").read_text())["end_on_failure"] is not full
        info = json.loads((out_dir / "k2" / "eval_info.json").read_text())
        outcomes[full] = [(t["metrics"]["successes"], t["metrics"]["sum_rewards"]) for t in info["per_task"]]
    assert outcomes[False] == outcomes[True]
    assert not any(s for successes, _ in outcomes[True] for s in successes)  # the swap control fails...
    assert any(r >= 1 for _, rewards in outcomes[True] for r in rewards), outcomes  # ...though it picks


def test_lerobots_own_act_is_meta_tested_as_the_demo_blind_peer(collected_state, tmp_path):
    """LeRobot's ACT trained by `lerobot-train` on the same data (no backbone download) goes through
    `scan-fewshot-eval` without the demo flags it does not take; its results name it, and `scan-table` gives
    it a row of its own; `--trained-weights` (our EMA) is refused for it in one line."""
    from lerobot_scan.protocol.table import collect_rows

    train_dir = tmp_path / "train"
    run([str(BIN / "lerobot-train"), "--dataset.repo_id=local/state", f"--dataset.root={collected_state}",
         "--policy.type=act", "--policy.device=cpu", "--policy.push_to_hub=false",
         "--policy.pretrained_backbone_weights=null", "--policy.chunk_size=4", "--policy.n_action_steps=4",
         "--steps=2", "--save_freq=2", "--batch_size=2", "--num_workers=0", f"--output_dir={train_dir}"],
        cwd=tmp_path)  # fmt: skip
    ckpt = train_dir / "checkpoints" / "last" / "pretrained_model"
    out_dir = tmp_path / "fewshot"
    flags = [str(BIN / "scan-fewshot-eval"), f"--policy-path={ckpt}", f"--demo-root={collected_state}",
             "--shots", "5", "--env-indices=0,7", "--episodes-per-env=1", "--max-episode-steps=3",
             "--videos-per-env=0", f"--output-dir={out_dir}"]  # fmt: skip
    out = run(flags, cwd=tmp_path)
    assert "--env.obs_type=state" in out and "--policy.n_demos" not in out
    results = json.loads((out_dir / "results.json").read_text())
    assert results["policy_type"] == "act" and results["obs_type"] == "state" and not results["ema"]
    assert results["shots"]["5"]["n_episodes"] == 2  # K = 5 with 3 demos per env: ACT reads none
    (row,) = collect_rows(out_dir)
    assert (row["method"], row["setting"]) == ("act", "same") and set(row["cells"]) == {"pp_k5"}
    refused = subprocess.run([*flags, "--trained-weights"], cwd=tmp_path, env=ENV, capture_output=True,
                             text=True, timeout=120)  # fmt: skip
    assert refused.returncode == 2 and "--trained-weights is for our policies' EMA" in refused.stderr


def test_lerobot_train_batches_one_task_when_asked(collected_state, tmp_path):
    """`--policy.windows_per_task` = `--batch_size`: every batch lerobot-train hands the policy holds one
    task (the policy logs how many: the mean over the 12 steps). The same run in LeRobot's own order mixes
    the dataset's two tasks (it logs 1.5; the sampler's unit tests check that order)."""
    out = run([str(BIN / "lerobot-train"), "--dataset.repo_id=local/state",
               f"--dataset.root={collected_state}", "--policy.type=scan", "--policy.obs_type=state",
               "--policy.device=cpu", "--policy.push_to_hub=false", "--policy.n_demos=2",
               "--policy.windows_per_task=2", "--steps=12", "--log_freq=12", "--save_freq=12",
               "--batch_size=2", "--num_workers=0",
               f"--output_dir={tmp_path / 'train'}"], cwd=tmp_path)  # fmt: skip
    assert float(out.split(" tasks:")[1].split()[0]) == 1.0


def test_finetune_eval_tunes_a_copy_per_env_on_the_demos_it_is_tested_with(collected_state, tmp_path):
    """`scan-finetune-eval`: per environment, the K demos the meta-test conditions on become a dataset of
    their own (with the start policy's statistics), `lerobot-train` fine-tunes the EMA-baked start on them,
    `lerobot-eval` tests that copy; the results carry `fine_tuned`."""
    from safetensors.torch import load_file as load_weights

    from lerobot_scan.protocol.finetune import eval_demo_episodes, policy_stats

    train_dir = tmp_path / "train"
    run([str(BIN / "lerobot-train"), "--dataset.repo_id=local/state", f"--dataset.root={collected_state}",
         "--policy.type=scan", "--policy.obs_type=state", "--policy.device=cpu", "--policy.ema_decay=0.9",
         "--policy.push_to_hub=false", "--policy.n_demos=2", "--steps=2", "--save_freq=2", "--batch_size=2",
         "--num_workers=0", f"--output_dir={train_dir}"], cwd=tmp_path)  # fmt: skip
    ckpt = train_dir / "checkpoints" / "last" / "pretrained_model"
    out_dir = tmp_path / "finetuned"
    run([str(BIN / "scan-finetune-eval"), f"--policy-path={ckpt}", f"--demo-root={collected_state}",
         "--shots", "2", "--env-indices=0,7", "--episodes-per-env=1", "--max-episode-steps=3", "--steps=3",
         "--train-batch-size=2", "--batch-size=1", "--workers=2", "--keep-checkpoints",
         f"--output-dir={out_dir}"], cwd=tmp_path)  # fmt: skip
    results = json.loads((out_dir / "results.json").read_text())
    assert results["fine_tuned"] and results["fine_tune"]["steps"] == 3 and results["fine_tune"]["ema_start"]
    assert set(results["shots"]["2"]["per_env"]) == {"0", "7"} and results["init_from"] == str(ckpt)
    start = out_dir / "start_policy"  # the average baked in: what the checkpoint evaluates
    assert json.loads((start / "config.json").read_text())["ema_decay"] == 0
    config = json.loads((ckpt / "config.json").read_text())
    for env in (0, 7):
        folder = out_dir / "k2" / f"env{env:03d}"
        demos = folder / "demos"
        stats = json.loads((demos / "meta" / "stats.json").read_text())
        assert stats["action"]["min"] == policy_stats(start)["action"]["min"].tolist()
        tasks = pd.read_parquet(demos / "meta" / "tasks.parquet").index.tolist()
        assert len(tasks) == 1
        # The subset holds the very episodes the policy would draw from the full dataset, frame for frame.
        chosen = eval_demo_episodes(config, collected_state, tasks[0], 2, 1000)
        full, sub = (pd.concat(pd.read_parquet(f) for f in sorted((root / "data").glob("*/*.parquet")))
                     for root in (collected_state, demos))  # fmt: skip
        kept = full[full["episode_index"].isin(chosen)].sort_values(["episode_index", "frame_index"])
        key = "observation.environment_state"
        assert sub["episode_index"].nunique() == 2
        assert np.array_equal(np.stack(sub[key].to_numpy()), np.stack(kept[key].to_numpy()))
        weights = folder / "train" / "checkpoints" / "000003" / "pretrained_model" / "model.safetensors"
        tuned, before = load_weights(weights), load_weights(start / "model.safetensors")
        assert any(not torch.equal(tuned[k], before[k]) for k in before)  # it trained
