"""Pre-flight checks: bad checkpoints and demo datasets that do not cover the request stop the protocol
commands in one line with exit 2, before any `lerobot-eval` starts."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest
from cli_run import BIN, ENV

from lerobot_scan.protocol.checkpoints import finished_checkpoints
from lerobot_scan.protocol.preflight import check_checkpoint, check_demos

ROOT = Path(__file__).resolve().parent.parent
STATE_CKPT = ROOT / "checkpoints" / "scan_pp_state"
IMAGE_CKPT = ROOT / "checkpoints" / "scan_pp_image"


@pytest.fixture(scope="module")
def state_demos(tmp_path_factory) -> Path:
    """2 state-track UR5e demos of novel environments 0, 7 (0's reverse) and 12."""
    from gym_scan.collect import main as collect

    root = tmp_path_factory.mktemp("preflight") / "demos"
    assert collect(["--task", "pp", "--split", "novel", "--robot", "ur5e", "--obs-type", "state",
                    "--env-indices", "0,7,12", "--episodes-per-env", "2", "--workers", "1",
                    "--root", str(root), "--repo-id", "local/preflight"]) == 0  # fmt: skip
    return root


def test_demos_must_cover_every_environment_with_k(state_demos):
    config = check_checkpoint(STATE_CKPT)
    check_demos(config, state_demos, "ScanPickPlace-v0", "novel", [0, 7], 2)
    with pytest.raises(ValueError, match=r"fewer than K=5 .* novel/00 \(2\), novel/07 \(2\)"):
        check_demos(config, state_demos, "ScanPickPlace-v0", "novel", [0, 7], 5)
    with pytest.raises(ValueError, match=r"novel/03 \(0\)"):
        check_demos(config, state_demos, "ScanPickPlace-v0", "novel", [0, 3], 1)
    with pytest.raises(ValueError, match="has no 'observation.images.front'"):  # an image policy, state demos
        check_demos(check_checkpoint(IMAGE_CKPT), state_demos, "ScanPickPlace-v0", "novel", [0], 1)
    with pytest.raises(ValueError, match="is not a LeRobotDataset"):
        check_demos(config, state_demos / "meta", "ScanPickPlace-v0", "novel", [0], 1)


def test_bad_checkpoints_are_named(tmp_path):
    bad = tmp_path / "ckpt"
    shutil.copytree(STATE_CKPT, bad)
    weights = (bad / "model.safetensors").read_bytes()
    (bad / "model.safetensors").write_bytes(weights[:100])  # truncated inside the header
    with pytest.raises(ValueError, match="not a readable safetensors file"):
        check_checkpoint(bad)
    config = json.loads((STATE_CKPT / "config.json").read_text())
    (bad / "config.json").write_text(json.dumps({**config, "type": "act"}))
    with pytest.raises(ValueError, match="is a 'act' policy"):
        check_checkpoint(bad)
    with pytest.raises(ValueError, match="not a pretrained_model folder"):
        check_checkpoint(tmp_path)


def test_tampered_weights_are_refused_by_the_checks_and_by_every_load(tmp_path):
    """Values changed, header intact: the file still parses, only the exported folder's SHA256SUMS tells."""
    from lerobot_scan.policies.scan.modeling_scan import ScanPolicy

    bad = tmp_path / "ckpt"
    shutil.copytree(STATE_CKPT, bad)
    weights = bytearray((bad / "model.safetensors").read_bytes())
    weights[-1] ^= 0xFF  # the last byte of the last tensor
    (bad / "model.safetensors").write_bytes(bytes(weights))
    with pytest.raises(ValueError, match=r"model.safetensors does not match its SHA-256 in .*SHA256SUMS"):
        check_checkpoint(bad)
    with pytest.raises(ValueError, match=r"model.safetensors does not match its SHA-256"):
        ScanPolicy.from_pretrained(bad)
    (bad / "policy_preprocessor_step_3_normalizer_processor.safetensors").unlink()
    (bad / "model.safetensors").write_bytes((STATE_CKPT / "model.safetensors").read_bytes())
    with pytest.raises(ValueError, match=r"normalizer_processor.safetensors is missing"):
        check_checkpoint(bad)
    ScanPolicy.from_pretrained(bad)  # the weights themselves are intact again


def test_missing_demos_stop_the_meta_test_in_one_line(state_demos, tmp_path):
    proc = subprocess.run(
        [str(BIN / "scan-fewshot-eval"), f"--policy-path={STATE_CKPT}", f"--demo-root={state_demos}",
         "--env-indices=0,3", "--shots", "1", f"--output-dir={tmp_path / 'eval'}"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "novel/03 (0)" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "eval").exists()


@pytest.mark.parametrize("command", ["scan-visualize", "scan-robustness"])
def test_the_other_protocol_commands_check_before_they_start(command, state_demos, tmp_path):
    """scan-visualize (demos of its env) and scan-robustness (the checkpoints; it collects its own demos)."""
    out = tmp_path / "out"
    args = {
        "scan-visualize": [f"--policy-path={STATE_CKPT}", f"--demo-root={state_demos}", "--env-index=3",
                           "--n-demos=1", f"--output-dir={out}"],
        "scan-robustness": [f"--policy=scan={STATE_CKPT}", f"--policy=bad={tmp_path}", "--k=1",
                            f"--output-dir={out}"],
    }[command]  # fmt: skip
    proc = subprocess.run([str(BIN / command), *args], capture_output=True, text=True, timeout=120)
    expected = "novel/03 (0)" if command == "scan-visualize" else "not a pretrained_model folder"
    assert proc.returncode == 2 and expected in proc.stderr, proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and not out.exists()


def test_a_truncated_or_missing_data_file_is_named(state_demos, tmp_path):
    config = check_checkpoint(STATE_CKPT)
    bad = tmp_path / "demos"
    shutil.copytree(state_demos, bad)
    data = sorted((bad / "data").rglob("*.parquet"))[0]
    data.write_bytes(data.read_bytes()[:-100])  # the footer is gone
    with pytest.raises(ValueError, match="is not a readable parquet file"):
        check_demos(config, bad, "ScanPickPlace-v0", "novel", [0], 1)
    data.unlink()
    with pytest.raises(ValueError, match=r"lacks data/chunk-000/file-000\.parquet"):
        check_demos(config, bad, "ScanPickPlace-v0", "novel", [0], 1)


def test_a_truncated_or_missing_video_file_is_named(tmp_path):
    """Video demos (AV1 MP4): a copy cut short loses its index, one with its tail gone its last frames, and a
    missing one is named; each a one-line error before any lerobot-eval starts."""
    from gym_scan.collect import main as collect

    root = tmp_path / "video"
    assert collect(["--task", "pp", "--split", "novel", "--robot", "ur5e", "--env-indices", "0",
                    "--episodes-per-env", "2", "--image-size", "32", "--video", "--workers", "1",
                    "--root", str(root), "--repo-id", "local/preflight_video"]) == 0  # fmt: skip
    config = check_checkpoint(IMAGE_CKPT)
    check_demos(config, root, "ScanPickPlace-v0", "novel", [0], 2)  # the intact copy passes
    video = sorted((root / "videos" / "observation.images.front").rglob("*.mp4"))[0]
    intact = video.read_bytes()
    video.write_bytes(intact[: len(intact) // 2])
    with pytest.raises(ValueError, match="is not a readable video|ends before"):
        check_demos(config, root, "ScanPickPlace-v0", "novel", [0], 2)
    video.unlink()
    with pytest.raises(ValueError, match=r"lacks videos/observation\.images\.front/chunk-000/file-000\.mp4"):
        check_demos(config, root, "ScanPickPlace-v0", "novel", [0], 2)


def test_a_killed_worker_leaves_no_result_and_the_rerun_equals_a_clean_run(state_demos, tmp_path):
    """More lerobot-eval workers than the machine's 2 cores (3), one killed with SIGKILL: the meta-test fails
    without a results.json or a finished K folder, and its rerun gives the clean run's results."""
    import signal
    import time

    base = [str(BIN / "scan-fewshot-eval"), f"--policy-path={STATE_CKPT}", f"--demo-root={state_demos}",
            "--env-indices=0,7,12", "--shots", "2", "--episodes-per-env=2", "--max-episode-steps=20",
            "--workers=3", "--render-size=32"]  # fmt: skip
    clean, killed = tmp_path / "clean", tmp_path / "killed"
    subprocess.run([*base, f"--output-dir={clean}"], env=ENV, check=True, capture_output=True, timeout=600)
    proc = subprocess.Popen([*base, f"--output-dir={killed}"], env=ENV, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    pattern = f"output_dir={killed}/k2.partial/part1"
    deadline, victim = time.monotonic() + 120, None
    while victim is None and time.monotonic() < deadline:
        found = subprocess.run(["pgrep", "-f", pattern], capture_output=True, text=True).stdout.split()
        victim = int(found[0]) if found else None
        time.sleep(0.2)
    assert victim is not None, "the second of three lerobot-eval workers never started"
    os.kill(victim, signal.SIGKILL)
    _, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 1 and "exited with -9; rerun the same command" in stderr.splitlines()[-1]
    assert not (killed / "results.json").exists() and not (killed / "k2").exists()
    subprocess.run([*base, f"--output-dir={killed}"], env=ENV, check=True, capture_output=True, timeout=600)
    ours, theirs = (json.loads((d / "results.json").read_text())["shots"]["2"] for d in (killed, clean))
    assert ours["per_env"] == theirs["per_env"] and ours["success_mean"] == theirs["success_mean"]


@pytest.mark.parametrize("recipe", ["recipe_image_scan", "recipe_image_bc", "recipe_state", "recipe_pp"])
def test_recipes_stop_before_training_on_data_not_collected(recipe, tmp_path):
    """`train` on a DATA folder that was never collected: one line naming it and the fix, exit 2, before
    lerobot-train starts (it would try the Hub and end in an offline-mode traceback)."""
    env = {**os.environ, "DATA": str(tmp_path / "none"), "OUT": str(tmp_path / "out")}
    run = subprocess.run(["bash", str(ROOT / "examples" / f"{recipe}.sh"), "train"], env=env,
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert run.returncode == 2 and run.stderr.count("\n") == 1, run.stderr
    assert f"{tmp_path / 'none'}" in run.stderr and f"bash {ROOT}/examples/{recipe}.sh collect" in run.stderr
    assert not (tmp_path / "out").exists()


def test_image_recipe_refuses_an_unknown_policy_type(tmp_path):
    """Every method trains on the image recipe (TYPE=...); a type it does not know stops it in one line."""
    env = {**os.environ, "TYPE": "acts", "OUT": str(tmp_path / "out")}
    run = subprocess.run(["bash", str(ROOT / "examples" / "recipe_image_scan.sh"), "train"], env=env,
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    expected = "TYPE must be scan, bc, taskemb, tanet, metabc or act, not acts\n"
    assert run.returncode == 2 and run.stderr == expected
    assert not (tmp_path / "out").exists()


def test_image_recipe_same_expert_knob(tmp_path):
    """DEMOS picks the demos' arm: an unknown arm stops the recipe in one line; DEMOS=panda reads the Panda
    demos (the folder it names when they were never collected); `finetune` refuses the other arm's demos,
    whose actions are not the agent's, before it reads anything."""
    recipe = str(ROOT / "examples" / "recipe_image_scan.sh")

    def run(step: str, **knobs: str) -> subprocess.CompletedProcess:
        env = {**os.environ, "OUT": str(tmp_path / "out"), **knobs}
        return subprocess.run(["bash", recipe, step], env=env, capture_output=True, text=True, timeout=60)

    bad = run("train", DEMOS="kuka")
    assert bad.returncode == 2 and bad.stderr == "DEMOS must be ur5e or panda, not kuka\n"
    data = tmp_path / "none"
    (data / "pp_base_panda_dart_random_cubes" / "meta").mkdir(parents=True)
    (data / "pp_base_panda_dart_random_cubes" / "meta" / "info.json").write_text("{}")
    same = run("train", DEMOS="panda", DATA=str(data))
    assert same.returncode == 2 and f"{data}/pp_base_panda is not a collected dataset" in same.stderr
    other = run("finetune", DEMOS="ur5e", DATA=str(data))
    assert other.returncode == 2 and other.stderr.startswith(
        "finetune needs the same expert's demos (DEMOS=panda)"
    )
    assert not (tmp_path / "out").exists()


def test_recipes_stop_before_training_on_data_collected_with_other_knobs(tmp_path):
    """`train` on a DATA folder collected with other knobs (here 1 playout of 1 env, where the recipe's are
    250 of each of 4): gym-scan-collect --check names what differs in one line, exit 2, before lerobot-train
    starts. With the knobs it was collected with, --check passes; on a folder not collected, it fails."""
    from gym_scan.collect import main as collect

    data = tmp_path / "bc_data"
    knobs = ["--task", "pp", "--split", "base", "--robot", "panda", "--obs-type", "state", "--env-indices",
             "0", "--episodes-per-env", "1", "--repo-id", "local/scan_pp_4env250_panda_dart"]  # fmt: skip
    assert collect([*knobs, "--workers", "1", "--root", str(data)]) == 0
    env = {**os.environ, "DATA": str(data), "OUT": str(tmp_path / "out")}
    run = subprocess.run(["bash", str(ROOT / "examples" / "recipe_image_bc.sh"), "train"], env=env,
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert run.returncode == 2 and run.stderr.count("\n") == 1, run.stderr
    assert f"{data} was created with different arguments" in run.stderr
    assert "env_indices: existing=[0] requested=[0, 21, 46, 63]" in run.stderr
    assert "episodes_per_env: existing=1 requested=250" in run.stderr
    assert not (tmp_path / "out").exists()
    assert collect([*knobs, "--check", "--root", str(data)]) == 0
    assert collect([*knobs, "--check", "--root", str(tmp_path / "none")]) == 2
    assert not (tmp_path / "none").exists()


def test_protocol_commands_exit_with_their_code_and_output_but_no_teardown():
    """The console scripts end in `os._exit` (Arrow's thread pools can abort the interpreter's teardown):
    the exit code and everything printed or logged come through; atexit handlers (the teardown) do not run."""
    code = (
        "import atexit, logging, sys\n"
        "from lerobot_scan.protocol.cli import exit_without_teardown\n"
        "atexit.register(lambda: print('teardown'))\n"
        "def main():\n"
        "    print('out', end='')\n"
        "    logging.getLogger('x').warning('logged')\n"
        "    print('err', file=sys.stderr)\n"
        "    return 3\n"
        "exit_without_teardown(main)()\n"
    )
    proc = subprocess.run([str(BIN / "python"), "-c", code], capture_output=True, text=True, timeout=60)
    assert (proc.returncode, proc.stdout) == (3, "out") and "logged" in proc.stderr and "err" in proc.stderr
    installed = (BIN / "scan-fewshot-eval").read_text()
    assert "import cli" in installed  # the entry point (pyproject.toml) is the exiting one


def test_a_parked_checkpoint_resumes_on_a_machine_without_the_run(tmp_path):
    """`park` copies a run's last checkpoint, and the weights of the validation's candidates (the last
    VAL_LAST checkpoints of STEPS), into the repo, to commit when a training outlives a session; the
    recipe's `train` puts them back, `last` link included, where the run's folder is missing."""
    train = tmp_path / "out" / "train"
    for step in ("001000", "002000", "003000"):
        for part in ("pretrained_model/model.safetensors", "training_state/training_step.json"):
            (train / "checkpoints" / step / part).parent.mkdir(parents=True, exist_ok=True)
            (train / "checkpoints" / step / part).write_text(f"{step}/{part}")
    (train / "checkpoints" / "last").symlink_to("003000")
    env = {**os.environ, "OUT": str(tmp_path / "out"), "PARKED": str(tmp_path / "parked"), "STEPS": "4000",
           "VAL_LAST": "3"}  # fmt: skip
    recipe = str(ROOT / "examples" / "recipe_image_scan.sh")
    run = subprocess.run(["bash", recipe, "park"], env=env, capture_output=True, text=True, timeout=60)
    parked = Path(f"{tmp_path}/parked/{train}")
    assert run.returncode == 0, run.stderr
    assert sorted(str(p.relative_to(parked)) for p in parked.rglob("*.*")) == [
        "002000/pretrained_model/model.safetensors",  # a candidate of validate --last 3 at 4,000 steps
        "002000/training_state/training_step.json",  # its marker of a finished checkpoint, no optimizer
        "003000/pretrained_model/model.safetensors",
        "003000/training_state/training_step.json",
    ]
    shutil.rmtree(tmp_path / "out")
    unpark = f"source {ROOT}/examples/recipe_lib.sh && unpark_run {train} && unpark_run {train}"
    run = subprocess.run(["bash", "-c", unpark], env=env, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0 and run.stdout.count("resuming from the parked step 003000") == 1, run.stderr
    assert os.readlink(train / "checkpoints" / "last") == "003000"
    assert (train / "checkpoints" / "002000" / "pretrained_model" / "model.safetensors").read_text() == (
        "002000/pretrained_model/model.safetensors"
    )
    assert [step for step, _ in finished_checkpoints(train)] == [2000, 3000]  # validate --last sees both
    run = subprocess.run(["bash", recipe, "park"], env={**env, "OUT": str(tmp_path / "none")},
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert run.returncode == 2 and "no checkpoint to park" in run.stderr


def test_park_finetune_keeps_the_finished_environments_and_the_rerun_skips_them(tmp_path):
    """`park-finetune` copies the eval_info.json of every environment `finetune` has finished (none of an
    unfinished one, no fine-tuned weights) into the repo; `finetune` puts them back first, where an
    environment finished on this machine is kept, so scan-finetune-eval skips them."""
    job = tmp_path / "out" / "test_ur5e_finetuned"
    done = job / "k5" / "env003" / "eval" / "eval_info.json"
    done.parent.mkdir(parents=True)
    done.write_text('{"env": 3}')
    (job / "k5" / "env004" / "train").mkdir(parents=True)  # fine-tuning, not yet evaluated
    env = {**os.environ, "OUT": str(tmp_path / "out"), "PARKED": str(tmp_path / "parked")}
    recipe = str(ROOT / "examples" / "recipe_image_scan.sh")
    run = subprocess.run(
        ["bash", recipe, "park-finetune"], env=env, capture_output=True, text=True, timeout=60
    )
    parked = Path(f"{tmp_path}/parked/{job}")
    assert run.returncode == 0 and "parked 1 finished environments" in run.stdout, run.stderr
    assert [str(p.relative_to(parked)) for p in parked.rglob("*.*")] == ["k5/env003/eval/eval_info.json"]
    shutil.rmtree(tmp_path / "out")
    here = job / "k1" / "env003" / "eval" / "eval_info.json"
    here.parent.mkdir(parents=True)
    here.write_text('{"here": true}')
    (parked / "k1" / "env003" / "eval").mkdir(parents=True)
    (parked / "k1" / "env003" / "eval" / "eval_info.json").write_text('{"parked": true}')
    unpark = f"source {ROOT}/examples/recipe_lib.sh && unpark_finished_envs {job}"
    run = subprocess.run(["bash", "-c", unpark], env=env, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0 and "reusing 2 parked finished environments" in run.stdout, run.stderr
    assert done.read_text() == '{"env": 3}' and here.read_text() == '{"here": true}'
    run = subprocess.run(["bash", recipe, "park-finetune"], env={**env, "OUT": str(tmp_path / "none")},
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert run.returncode == 2 and "no finished environment to park" in run.stderr


def test_same_losses_compares_the_losses_of_two_train_logs_not_their_timings(tmp_path):
    """tools/same_losses.sh: a retrained seeded run is told apart from another by its loss lines alone."""
    line = ("INFO 2026-12-22 {t} ot_train.py:641 step:{s} smpl:400 ep:6 epch:0.01 loss:{loss} grdn:67.032 "
            "lr:2.0e-04 updt_s:{u} data_s:0.119 smp/s:14 l_pos_act:5.688 l_g_act:0.634\n")  # fmt: skip
    logs = {}
    for name, t, u, last in (("a", "06:16:12", 0.454, -3.365), ("b", "12:12:32", 0.439, -3.365),
                             ("c", "12:12:32", 0.439, -3.366)):  # fmt: skip
        path = logs[name] = tmp_path / f"{name}.log"  # a tqdm bar before the INFO line, as a queue's log has
        path.write_text("Training: 5%|\r" + line.format(t=t, s=50, loss=18.138, u=u)
                        + line.format(t=t, s=100, loss=last, u=u))  # fmt: skip

    def same(a: Path, b: Path) -> subprocess.CompletedProcess:
        return subprocess.run(["bash", str(ROOT / "tools" / "same_losses.sh"), str(a), str(b)],
                              capture_output=True, text=True, timeout=60)  # fmt: skip

    agree, differ = same(logs["a"], logs["b"]), same(logs["a"], logs["c"])
    assert agree.returncode == 0 and "2 logged steps compared (step:100): 0 differ" in agree.stdout
    assert differ.returncode == 1 and "1 differ" in differ.stdout
    empty = tmp_path / "empty.log"
    empty.write_text("no training here\n")
    run = same(empty, logs["a"])
    assert run.returncode == 2 and f"no lerobot-train loss lines in {empty}" in run.stderr
