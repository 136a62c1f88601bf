"""The reduction of lerobot-eval results to the paper's numbers (mean ± std over environments, stages)."""

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from lerobot_scan.protocol.report import (
    format_mean_std,
    summarize_eval_info,
    wilson_interval,
    write_json_atomic,
)


def _eval_info(per_env: dict[int, tuple[list[bool], list[float]]]) -> dict:
    """The shape lerobot-eval's eval_policy_all writes: one per_task entry per environment."""
    return {
        "per_task": [
            {
                "task_group": "ScanPickPlace-v0",
                "task_id": env,
                "metrics": {"successes": s, "sum_rewards": r, "max_rewards": [min(x, 1) for x in r]},
            }
            for env, (s, r) in per_env.items()
        ]
    }


def test_summary_is_mean_and_std_over_environments_not_pooled():
    info = _eval_info(
        {
            0: ([True, True, True, True], [2, 2, 2, 2]),
            1: ([False, False, True, False], [1, 0, 2, 1]),
        }
    )
    summary = summarize_eval_info(info, num_stages=2)
    assert summary["n_envs"] == 2 and summary["n_episodes"] == 8
    assert summary["success_mean"] == pytest.approx((1.0 + 0.25) / 2)
    assert summary["success_std"] == pytest.approx(0.375)  # population std of [1.0, 0.25]
    # stage 1 reached: env0 4/4, env1 3/4; stage 2: env0 4/4, env1 1/4
    assert summary["stage_success_mean"] == pytest.approx([(1 + 0.75) / 2, (1 + 0.25) / 2])
    assert format_mean_std(summary) == "62.50% ± 37.50%"
    lo, hi = summary["success_wilson95"]
    assert 0 < lo < 5 / 8 < hi < 1


def test_summary_rejects_foreign_eval_info():
    with pytest.raises(ValueError, match="per_task"):
        summarize_eval_info({"overall": {}}, num_stages=2)


def test_wilson_interval_edges():
    assert wilson_interval(0, 20)[0] == 0.0
    assert wilson_interval(20, 20)[1] == pytest.approx(1.0)
    lo, hi = wilson_interval(10, 20)
    assert lo == pytest.approx(0.299, abs=1e-3) and hi == pytest.approx(0.701, abs=1e-3)


def test_write_json_atomic_leaves_no_temp(tmp_path):
    path = tmp_path / "sub" / "results.json"
    write_json_atomic(path, {"a": 1})
    assert json.loads(path.read_text()) == {"a": 1}
    assert list(path.parent.iterdir()) == [path]


def test_merged_eval_infos_and_slot_split():
    from lerobot_scan.protocol.fewshot_eval import by_slot, merge_eval_infos

    parts = [_eval_info({1: ([True, False], [2, 1])}), _eval_info({0: ([True, True], [2, 2])})]
    for part, seconds in zip(parts, (3.0, 5.0), strict=True):
        part["overall"] = {"eval_s": seconds}
    merged = merge_eval_infos(parts)
    assert [e["task_id"] for e in merged["per_task"]] == [0, 1]
    assert merged["overall"]["pc_success"] == 75.0 and merged["overall"]["n_episodes"] == 4
    summary = summarize_eval_info(merged, num_stages=2)
    # Base env 0 = (bowl 0, bowl 1): target in front; env 1 = (bowl 0, bowl 2): also front.
    assert by_slot(summary, "base") == {"front": 0.75}
    assert by_slot(summarize_eval_info(_eval_info({10: ([True], [2])}), 2), "base") == {"rear": 1.0}


def test_scan_table_reads_a_results_folder(tmp_path: Path) -> None:
    """Table 1 from the results.json under a folder (here the committed state-track results), each placed by
    its provenance fields, with the paper's numbers beside ours and the swap control."""
    import shutil

    from lerobot_scan.protocol.table import main

    root = tmp_path / "results"
    shutil.copytree(Path(__file__).resolve().parent.parent / "results" / "state_track", root)
    assert main([str(root)]) == 0
    table = (root / "table1.md").read_text()
    scan = next(line for line in table.splitlines() if line.startswith("| state | differ | SCAN |"))
    assert "88.04% ± 06.59%" in scan and "60.89 ± 14.70" in scan  # ours, then the paper's PP 1-shot
    tanet = next(line for line in table.splitlines() if line.startswith("| state | differ | TANet |"))
    assert "63.12% ± 10.20% (f/r 70/57; 56x20, shared)" in tanet  # K = 5 of the _t20 run: more trials
    assert "78.21% ± 18.24%" in tanet  # K = 1 only in pp/test_tanet_ur5e
    ema = next(line for line in table.splitlines() if line.startswith("| state | same, EMA | SCAN |"))
    assert "91.07% ± 16.05%" in ema and "47.86 ± 13.69" in ema  # its own row, the paper's same-expert numbers
    assert json.loads((root / "table1.json").read_text())["rows"]
    assert main([str(tmp_path / "empty")]) == 2


def test_scan_table_places_results_by_provenance_not_by_path(tmp_path: Path) -> None:
    """A results.json lands in its cell by its fields wherever it sits; base-env runs, cube-colour
    diagnostics, an ablation and a K that is no column of Table 1 are no cell (nor an empty row); of two
    runs of one cell with as many trials, the pair-keyed one wins; tracks get their own rows."""
    from lerobot_scan.protocol.table import SETTINGS, collect_rows

    committed = Path(__file__).resolve().parent.parent / "results" / "state_track" / "pp" / "test_scan_ur5e"
    results = json.loads((committed / "results.json").read_text())

    def put(folder: str, **fields: Any) -> None:
        write_json_atomic(tmp_path / folder / "results.json", {**results, **fields})

    put("test_bc_panda")  # misleading name: provenance says SCAN, UR5e demos
    put("elsewhere/a", split="base", scenes="pair")
    put("elsewhere/b", scenes="pair", obs_type="images")
    put("elsewhere/c", obs_type="images")
    put("elsewhere/d", demo_robot="panda")  # UR5e-trained, tested with Panda demos
    put("elsewhere/e", demo_robot="panda", train_demo_robot="panda", cube_rgba=[1, 0, 0, 1])  # a diagnostic
    put("elsewhere/f", obs_type="images", demo_robot="panda", shots={"4": results["shots"]["5"]})  # no column
    put("elsewhere/g", demo_robot="panda", train_demo_robot="panda", ablations=["inverse_model"])  # Table 5
    put("elsewhere/h", demo_robot="panda", train_demo_robot="panda", ema=True, fine_tuned=True)  # tuned
    rows = {(r["track"], r["setting"], r["method"]): r for r in collect_rows(tmp_path)}
    assert set(rows) == {
        ("state", "differ", "scan"),
        ("images", "differ", "scan"),
        ("state", "differ, Panda demos at test", "scan"),
        ("state", "same, EMA, fine-tuned", "scan"),
    }
    assert rows[("state", "same, EMA, fine-tuned", "scan")]["paper"][1] == "85.00 ± 10.69"
    assert rows[("state", "differ", "scan")]["cells"]["pp_k5"]["run"].endswith("test_bc_panda")
    assert rows[("images", "differ", "scan")]["cells"]["pp_k5"]["scenes"] == "pair"
    assert rows[("state", "differ", "scan")]["paper"] and not rows[("state", SETTINGS[2], "scan")]["paper"]


def test_scan_table_keeps_the_first_training_seed_and_shows_the_others(tmp_path: Path) -> None:
    """Runs of one cell from models trained with other seeds do not replace the cell's model (the lowest
    seed; unknown counts as the recipes' 1), even with more trials; they stand beside it in the cell."""
    from lerobot_scan.protocol.table import collect_rows, markdown

    committed = Path(__file__).resolve().parent.parent / "results" / "state_track" / "pp" / "test_scan_ur5e"
    results = json.loads((committed / "results.json").read_text())
    more = {
        **results["shots"]["5"],
        "success_mean": 0.5,
        "n_episodes": 10 * results["shots"]["5"]["n_episodes"],
    }
    write_json_atomic(tmp_path / "seed1" / "results.json", results)  # no train_seed: from before it was kept
    write_json_atomic(tmp_path / "seed2" / "results.json", {**results, "train_seed": 2, "shots": {"5": more}})
    (row,) = collect_rows(tmp_path)
    cell = row["cells"]["pp_k5"]
    assert cell["run"].endswith("seed1") and cell["success_mean"] == results["shots"]["5"]["success_mean"]
    assert set(cell["other_seeds"]) == {"2"} and cell["other_seeds"]["2"]["success_mean"] == 0.5
    assert "; seed 2: 50.00%" in markdown([row]) and not row["cells"]["pp_k1"]["other_seeds"]


def test_scan_table_shows_the_runs_checkpoint_spread_beside_its_cell(tmp_path: Path) -> None:
    """A `tools/checkpoint_spread.py` JSON beside a meta-test (same K and trials, its checkpoint among them)
    puts the mean and range of the run's checkpoints in the K = 5 cell; not in K = 1, the swap control, or a
    cell whose checkpoint it does not cover."""
    from lerobot_scan.protocol.table import collect_rows, markdown

    committed = Path(__file__).resolve().parent.parent / "results" / "image_track" / "tanet_pp"
    spread = json.loads((committed / "checkpoint_spread.json").read_text())
    for name in ("test_ur5e", "test_ur5e_k1", "test_ur5e_swapped"):
        results = json.loads((committed / name / "results.json").read_text())
        write_json_atomic(tmp_path / "run" / name / "results.json", results)
        write_json_atomic(tmp_path / "elsewhere" / name / "results.json", {**results, "checkpoint_step": 1})
    write_json_atomic(tmp_path / "run" / "checkpoint_spread.json", spread)
    write_json_atomic(tmp_path / "elsewhere" / "checkpoint_spread.json", spread)
    (row,) = collect_rows(tmp_path / "run")
    assert row["cells"]["pp_k5"]["spread"]["mean"] == spread["mean"] and spread["checkpoints"] == 4
    assert row["cells"]["pp_k1"]["spread"] is None and row["cells"]["pp_k5_swapped"]["spread"] is None
    text = f"; last 4 checkpoints: {100 * spread['mean']:05.2f}% ({100 * spread['min']:.1f}-"
    assert markdown([row]).count(text) == 1
    (other,) = collect_rows(tmp_path / "elsewhere")
    assert other["cells"]["pp_k5"]["spread"] is None and "last 4" not in markdown([other])


def test_scan_table_writes_table5_beside_table1_when_ablations_were_run(tmp_path: Path) -> None:
    """Ablations are no Table 1 cell but Table 5's rows, each with the paper's figure, the full model's
    row beside them; a swapped-demos run and another track without ablations make no row."""
    from lerobot_scan.protocol.table import main

    committed = Path(__file__).resolve().parent.parent / "results" / "state_track" / "pp" / "test_scan_ur5e"
    results = json.loads((committed / "results.json").read_text())
    no_sa = {"obs_type": "images", "ablations": ["visual_self_attention"]}
    for folder, fields in {
        "full": {"obs_type": "images"},
        "no_inv": {"obs_type": "images", "ablations": ["inverse_model"]},
        "no_sa": no_sa,
        "no_sa_swapped": {**no_sa, "swapped_demos": True},
        "state": {},
    }.items():
        write_json_atomic(tmp_path / folder / "results.json", {**results, **fields})
    assert main([str(tmp_path)]) == 0
    table1 = json.loads((tmp_path / "table1.json").read_text())["rows"]
    assert {r["track"] for r in table1} == {"images", "state"}
    assert all(not cell["run"].endswith(("no_inv", "no_sa")) for r in table1 for cell in r["cells"].values())
    rows = json.loads((tmp_path / "table5.json").read_text())["rows"]
    assert [(r["track"], r["without"], r["paper"]) for r in rows] == [
        ("images", [], "65.27 ± 13.74"),
        ("images", ["inverse_model"], "31.96 ± 17.87"),
        ("images", ["visual_self_attention"], "12.41 ± 13.98"),
    ]
    assert rows[2]["cell"]["run"].endswith("no_sa") and "12.41" in (tmp_path / "table5.md").read_text()


def test_report_page_shows_experiment_2(tmp_path: Path) -> None:
    """A `scan-robustness` run (here the committed image PP one) is a section of the page: success of every
    policy by number of sub-optimal demos, and its curves embedded."""
    import shutil

    from lerobot_scan.protocol.html_report import build_report

    committed = Path(__file__).resolve().parent.parent / "results" / "image_track" / "robustness_pp"
    run = tmp_path / "robustness_pp"
    for name in ("results.json", "results.png"):
        (run / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(committed / name, run / name)
    page = build_report(tmp_path)
    section = page[page.index("<h2>Experiment 2: robustness_pp</h2>") :]
    assert "<tr><td>scan</td><td>87.5%</td><td>86.2%</td>" in section  # n = 0, 1 of results.json
    assert "<tr><td>tanet</td><td>100.0%</td>" in section and 'src="data:image/png;base64,' in section


def test_chosen_checkpoint_refuses_a_selection_that_skipped_a_checkpoint(tmp_path: Path) -> None:
    """best.json names the steps it chose among; a checkpoint finished after it (or an interrupted selection,
    which writes none) must not pass for a choice (the layout lerobot-train writes)."""
    from lerobot_scan.protocol.checkpoints import chosen_checkpoint

    def finish(step: int) -> None:
        state = tmp_path / "checkpoints" / f"{step:06d}" / "training_state"
        state.mkdir(parents=True)
        (state / "training_step.json").write_text(json.dumps({"step": step}))

    with pytest.raises(FileNotFoundError, match="run scan-checkpoint-eval"):
        chosen_checkpoint(tmp_path)
    finish(1000), finish(2000)
    write_json_atomic(tmp_path / "val" / "best.json",
                      {"step": 1000, "checkpoint": "checkpoints/001000", "steps": [1000, 2000]})  # fmt: skip
    assert chosen_checkpoint(tmp_path) == (1000, tmp_path / "checkpoints" / "001000")
    finish(3000)
    with pytest.raises(ValueError, match=r"not every finished checkpoint \[1000, 2000, 3000\]"):
        chosen_checkpoint(tmp_path)


def test_checkpoint_eval_last_n_chooses_among_the_newest_only(tmp_path: Path, monkeypatch) -> None:
    """--last 2 evaluates the two newest finished checkpoints, chooses the better of them even where an
    older one scored higher, and records the rule, so a checkpoint finished later makes the choice stale."""
    from lerobot_scan.protocol import checkpoints

    for step in (1000, 2000, 3000, 4000):
        state = tmp_path / "checkpoints" / f"{step:06d}" / "training_state"
        state.mkdir(parents=True)
        (state / "training_step.json").write_text(json.dumps({"step": step}))
    score = {1000: 1.0, 2000: 0.9, 3000: 0.7, 4000: 0.5}  # the oldest is the best, and not a candidate
    evaluated: list[int] = []

    def evaluate(args, step: int, checkpoint: Path) -> dict:
        evaluated.append(step)
        result = {"success_mean": score[step], "success_std": 0.0, "stage_success_mean": [score[step]]}
        return {"step": step, "states": step, "sets": {"base": result}}

    monkeypatch.setattr(checkpoints, "check_checkpoint", lambda path, types: None)
    monkeypatch.setattr(checkpoints, "evaluate", evaluate)
    monkeypatch.setattr(checkpoints, "plot_curve", lambda *a: None)
    argv = [f"--train-dir={tmp_path}", f"--set=base={tmp_path}:0", "--last=2"]
    assert checkpoints.main(argv) == 0 and evaluated == [3000, 4000]
    best = json.loads((tmp_path / "val" / "best.json").read_text())
    assert best == {"step": 3000, "checkpoint": "checkpoints/003000", "steps": [3000, 4000], "last": 2,
                    "chosen_by": "base"}  # fmt: skip
    assert checkpoints.chosen_checkpoint(tmp_path)[0] == 3000
    state = tmp_path / "checkpoints" / "005000" / "training_state"
    state.mkdir(parents=True)
    (state / "training_step.json").write_text(json.dumps({"step": 5000}))
    with pytest.raises(ValueError, match=r"not the last 2 finished checkpoints \[4000, 5000\]"):
        checkpoints.chosen_checkpoint(tmp_path)
    with pytest.raises(SystemExit):
        checkpoints.main([*argv, "--watch"])


def test_checkpoint_choice_is_the_first_sets_alone(tmp_path: Path, monkeypatch) -> None:
    """Ties on the first (base) set go to the earliest step, whatever the other (novel) set says: a novel
    validation subset shares its environments with the meta-test and must not choose."""
    from lerobot_scan.protocol import checkpoints

    for step in (1000, 2000, 3000):
        state = tmp_path / "checkpoints" / f"{step:06d}" / "training_state"
        state.mkdir(parents=True)
        (state / "training_step.json").write_text(json.dumps({"step": step}))
    base = {1000: (0.5, 0.5), 2000: (1.0, 1.0), 3000: (1.0, 1.0)}  # 2000 and 3000 tie on success and stages
    novel = {1000: 1.0, 2000: 0.5, 3000: 1.0}  # the later of the tie is better on the novel subset

    def evaluate(args, step: int, checkpoint: Path) -> dict:
        (success, stage), other = base[step], novel[step]
        sets = {
            "base": {"success_mean": success, "success_std": 0.0, "stage_success_mean": [stage]},
            "novel": {"success_mean": other, "success_std": 0.0, "stage_success_mean": [other]},
        }
        return {"step": step, "states": step, "sets": sets}

    monkeypatch.setattr(checkpoints, "check_checkpoint", lambda path, types: None)
    monkeypatch.setattr(checkpoints, "evaluate", evaluate)
    monkeypatch.setattr(checkpoints, "plot_curve", lambda *a: None)
    argv = [f"--train-dir={tmp_path}", f"--set=base={tmp_path}:0", f"--set=novel={tmp_path}:1"]
    assert checkpoints.main(argv) == 0
    best = json.loads((tmp_path / "val" / "best.json").read_text())
    assert (best["step"], best["chosen_by"]) == (2000, "base")
    base[3000] = (1.0, 1.5)  # a higher stage success on base breaks the tie
    (tmp_path / "val" / "curve.json").unlink()
    assert checkpoints.main(argv) == 0
    assert json.loads((tmp_path / "val" / "best.json").read_text())["step"] == 3000


def test_checkpoint_spread_summarises_one_runs_checkpoints(tmp_path: Path, capsys) -> None:
    """tools/checkpoint_spread.py: each checkpoint's meta-test beside its validation, the mean and range over
    them; meta-tests of other seeds (other scenes) or without a recorded step are refused."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "spread", Path(__file__).parent.parent / "tools/checkpoint_spread.py"
    )
    spread = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(spread)

    def run(step: int | None, success: float, seed: int = 1000) -> Path:
        summary = {"success_mean": success, "success_std": 0.1, "n_episodes": 40}
        head = {"seed": seed, "scenes": "pair", "episodes_per_env": 20, "checkpoint_step": step}
        write_json_atomic(tmp_path / f"{step}_{seed}" / "results.json", {**head, "shots": {"5": summary}})
        return tmp_path / f"{step}_{seed}"

    curve = tmp_path / "curve.json"
    sets = {s: {"base": {"success_mean": 1.0}, "novel": {"success_mean": v}} for s, v in ((7, 0.5), (8, 1.0))}
    write_json_atomic(curve, {"rows": [{"step": s, "sets": v} for s, v in sets.items()]})
    out = tmp_path / "spread"
    assert spread.main([str(run(8, 0.9)), str(run(7, 0.8)), "--curve", str(curve), "--out", str(out)]) == 0
    result = json.loads(Path(f"{out}.json").read_text())
    assert [r["step"] for r in result["rows"]] == [7, 8] and result["rows"][0]["validation"]["novel"] == 0.5
    assert (result["min"], result["max"]) == (0.8, 0.9) and abs(result["mean"] - 0.85) < 1e-9
    assert "| 7 | 80.00 % ± 10.00 % | 100.0 % | 50.0 % |" in capsys.readouterr().out
    assert Path(f"{out}.png").stat().st_size > 0
    assert spread.main([str(run(8, 0.9)), str(run(7, 0.8, seed=7)), "--out", str(out)]) == 2
    assert spread.main([str(run(None, 0.9)), "--out", str(out)]) == 2


def test_paired_trials_compare_two_meta_tests_on_the_same_trials(tmp_path: Path) -> None:
    """summarize_eval_info records each trial's outcome; tools/paired_trials.py counts the four outcomes on
    the first common trials and refuses runs whose trial i is not the same scene."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "paired", Path(__file__).parent.parent / "tools/paired_trials.py"
    )
    paired = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(paired)

    def run(name: str, per_env: dict[int, list[bool]], seed: int = 1000, swapped: bool = False) -> Path:
        info = _eval_info({e: (s, [2.0 * x for x in s]) for e, s in per_env.items()})
        summary = summarize_eval_info(info, num_stages=2)
        assert summary["per_env"]["0"]["successes"] == per_env[0]
        head = {"seed": seed, "scenes": "pair", "split": "novel", "task": "ScanPickPlace-v0"}
        write_json_atomic(
            tmp_path / name / "results.json", {**head, "swapped_demos": swapped, "shots": {"5": summary}}
        )
        return tmp_path / name

    a = run("a", {0: [True, True, False, True], 1: [True, False]})
    b = run("b", {0: [True, False, False], 1: [False, False], 2: [True]})
    result = paired.compare(paired.trials(a, "5")[0], paired.trials(b, "5")[0])
    assert (result["envs"], result["trials"]) == (2, 5)  # env 2 only in b; env 0 on its first 3 trials
    assert (result["both"], result["only_a"], result["only_b"], result["neither"]) == (1, 2, 0, 2)
    assert result["mcnemar_p"] == 0.5  # 2 discordant trials, both one way: 2 * (1/2)^2
    assert paired.main([str(a), str(b)]) == 0
    assert paired.main([str(a), str(run("c", {0: [True]}, seed=7))]) == 2  # other seeds: other scenes
    swap = run("swap", {0: [True, True], 1: [False, True]}, swapped=True)  # its swap control
    assert paired.main([str(a), str(swap)]) == 2  # other demos, refused unless asked for
    assert paired.main([str(a), str(swap), "--swap-control", "--out", str(tmp_path / "ctl")]) == 0
    record = json.loads((tmp_path / "ctl.json").read_text())
    counts = (record["both"], record["only_a"], record["only_b"], record["swapped_demos"])
    assert counts == (2, 1, 1, [False, True])
    assert paired.main([str(swap), str(a), "--swap-control"]) == 2  # the control goes second


def test_scene_orders_tell_a_demo_reader_from_a_scene_driven_choice(tmp_path: Path) -> None:
    """tools/scene_orders.py pairs each environment's trial i with its reverse's (the same scene, the other
    bowl the target) and counts scenes won in both orders, one or neither; shared scenes are refused."""
    import importlib.util

    from gym_scan.bowls import ENVIRONMENTS, reverse_environment

    spec = importlib.util.spec_from_file_location(
        "orders", Path(__file__).parent.parent / "tools/scene_orders.py"
    )
    orders = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(orders)
    envs = ENVIRONMENTS["novel"]
    rev = envs.index(reverse_environment(envs[0]))
    per_env = {"0": {"successes": [True, True, False]}, str(rev): {"successes": [True, False, False]}}
    results = {"scenes": "pair", "split": "novel", "shots": {"5": {"per_env": per_env}}}
    assert orders.scene_orders(results) == {"both": 1, "one": 1, "neither": 1}
    with pytest.raises(ValueError, match="not keyed on the bowl pair"):
        orders.scene_orders({**results, "scenes": "shared"})
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "results.json").write_text(json.dumps(results))
    assert orders.main([str(tmp_path / "run"), "--out", str(tmp_path / "o.json")]) == 0
    assert json.loads((tmp_path / "o.json").read_text())["both"] == 1


@pytest.mark.parametrize(("split", "fine_tuned"), [("base", False), ("novel", True)])
def test_provenance_tells_a_continuation_from_the_papers_fine_tuning(tmp_path, split, fine_tuned):
    """Started from another policy: on base data it is a continuation (``init_from``), on the novel
    environments' data the paper's fine-tuning; a resumed run (its own checkpoint) is neither."""
    from lerobot_scan.protocol.provenance import checkpoint_provenance

    data = tmp_path / "data"
    write_json_atomic(data / "meta" / "scan_collection.json", {"args": {"split": split}})
    ckpt = tmp_path / "run" / "checkpoints" / "000250" / "pretrained_model"
    write_json_atomic(ckpt / "config.json", {"type": "scan", "demo_root": str(tmp_path / "pp_base_ur5e")})
    train = {"dataset": {"repo_id": "local/x", "root": str(data)}, "output_dir": str(tmp_path / "run"),
             "policy": {"pretrained_path": "checkpoints/scan_pp_image"}, "seed": 2}  # fmt: skip
    write_json_atomic(ckpt / "train_config.json", train)
    found = checkpoint_provenance(ckpt)
    assert found["init_from"] == "checkpoints/scan_pp_image" and found["fine_tuned"] is fine_tuned
    assert found["train_seed"] == 2  # lerobot-train's --seed: other seeds are other models of one cell
    assert found["checkpoint_step"] == 250 and found["train_demo_robot"] == "ur5e"
    train["policy"]["pretrained_path"] = str(ckpt)
    write_json_atomic(ckpt / "train_config.json", train)  # a resumed run
    resumed = checkpoint_provenance(ckpt)
    assert resumed["init_from"] is None and resumed["fine_tuned"] is False
    assert resumed["ablations"] == []  # the full model
    write_json_atomic(ckpt / "config.json", {"type": "scan", "inverse_model": False})
    assert checkpoint_provenance(ckpt)["ablations"] == ["inverse_model"]


def test_exported_provenance_names_no_training_machine_folder():
    from lerobot_scan.protocol.provenance import portable_init_from

    assert portable_init_from("checkpoints/scan_pp_image") == "checkpoints/scan_pp_image"  # shipped here
    long = "/work/main/outputs/images/scan_pp_cubes/train/checkpoints/004000/pretrained_model"
    assert portable_init_from(long) == "scan_pp_cubes" and portable_init_from(None) is None


def test_videos_per_env_flag_is_split_from_lerobot_evals_and_checked(tmp_path: Path, capsys) -> None:
    """`--videos-per-env=N` is ours: taken off the command line before LeRobot parses it (LeRobot's 10 when
    absent); a negative count stops scan-fewshot-eval in one line before any process starts."""
    from lerobot_scan.protocol.eval_videos import split_flag
    from lerobot_scan.protocol.fewshot_eval import main

    assert split_flag(["--videos-per-env=3", "--eval.n_episodes=5"]) == (3, ["--eval.n_episodes=5"])
    assert split_flag(["--eval.n_episodes=5"]) == (10, ["--eval.n_episodes=5"])
    with pytest.raises(SystemExit, match="takes a count >= 0"):
        split_flag(["--videos-per-env=-1"])
    args = ["--policy-path", str(tmp_path), "--demo-root", str(tmp_path), "--videos-per-env", "-1"]
    assert main(args) == 2 and "--videos-per-env must be >= 0, not -1" in capsys.readouterr().err


def test_lerobot_eval_parses_the_same_config_without_reading_help_text(monkeypatch, tmp_path: Path) -> None:
    """The eval wrapper skips draccus' help-text search (most of the flag parse): the parsed config is the
    same and the search does not run; with ``--help`` on the command line nothing is patched."""
    from draccus.wrappers import docstring
    from lerobot.configs import parser
    from lerobot.configs.eval import EvalPipelineConfig

    import lerobot_scan
    from lerobot_scan.protocol.eval_videos import help_text_only_for_help

    def parsed(cfg: EvalPipelineConfig) -> EvalPipelineConfig:
        return cfg

    lerobot_scan.register()
    # output_dir fixed: its default names the second the config was parsed
    argv = ["--policy.path=checkpoints/scan_pp_state", "--env.type=scan", f"--output_dir={tmp_path}"]
    monkeypatch.setattr("sys.argv", ["lerobot-eval", *argv])
    searched: list[tuple] = []
    original = docstring.get_attribute_docstring
    monkeypatch.setattr(docstring, "get_attribute_docstring", lambda *a: searched.append(a) or original(*a))
    plain = parser.wrap()(parsed)()
    assert searched
    searched.clear()
    with help_text_only_for_help(argv):
        fast = parser.wrap()(parsed)()
    assert not searched and fast == plain
    with help_text_only_for_help([*argv, "--help"]):
        docstring.get_attribute_docstring(EvalPipelineConfig, "seed")
    assert searched


def test_compare_by_bowl_orders_the_bowls_by_luminance_and_counts_every_trial(tmp_path: Path) -> None:
    """tools/compare_by_bowl.py on two committed PPP meta-tests: the novel bowls darkest first, each bowl's
    trials as a target (both slots) and success as in tools/success_by_bowl.py, a figure beside the JSON."""
    tool = Path(__file__).parent.parent / "tools" / "compare_by_bowl.py"
    image = Path(__file__).parent.parent / "results" / "image_track"
    runs = [f"scan={image / 'ppp_task_ema/test_ur5e'}", f"bc={image / 'bc_ppp/test_ur5e'}"]
    proc = subprocess.run([sys.executable, str(tool), *runs, "--out", str(tmp_path / "b")],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    table = json.loads((tmp_path / "b.json").read_text())
    names = [b["bowl"] for b in table["bowls"]]
    assert names[0] == "black square" and len(names) == 8
    assert [b["luminance"] for b in table["bowls"]] == sorted(b["luminance"] for b in table["bowls"])
    by_bowl = json.loads((image / "bc_ppp/test_ur5e/success_by_bowl.json").read_text())["by_target"]
    assert table["runs"]["bc"]["success"] == {name: by_bowl[name] for name in names}
    assert sum(v["episodes"] for v in table["runs"]["scan"]["success"].values()) == 1120
    assert (tmp_path / "b.png").stat().st_size > 10_000
    bad = subprocess.run([sys.executable, str(tool), "scan", "--out", str(tmp_path / "c")],
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert bad.returncode == 2 and "is not label=eval_dir" in bad.stderr
