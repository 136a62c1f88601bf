#!/usr/bin/env bash
# SCAN's learning recipe for pick & place on 2 CPU cores (the run of results/recipe_pp/), step by step.
# Every step resumes: collections skip what is staged, lerobot-train resumes from its last checkpoint,
# scan-checkpoint-eval and scan-fewshot-eval reuse finished pieces. Run it whole, or one step:
#   bash examples/recipe_pp.sh [collect|train|gripper|validate|test|all]
# Environment knobs: OUT (run folder), DATA (datasets), STEPS, SAVE_FREQ; RUN=train_gripper (and
# UNTIL=2000) validates/tests the gripper-weighted continuation; WATCH=1 validates while training.
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1 OMP_NUM_THREADS=1
BIN=.venv/bin
source examples/recipe_lib.sh
DATA=${DATA:-data}
OUT=${OUT:-outputs/recipe_pp}
STEPS=${STEPS:-8000}
SAVE_FREQ=${SAVE_FREQ:-500}
NOVEL_VAL=3,7,18,22,33,37,48,52           # one novel env per target bowl, 4 front + 4 rear targets
BASE_VAL=0,10,21,23,46,63,77,98           # base envs of training (held-out trial seeds): 4 front, 4 rear, one pair

collect() {
  # Novel-split UR5e demos: what the policy is conditioned on at meta-test (different expert).
  scan_collect --task pp --split novel --robot ur5e --env-indices all --episodes-per-env 6 \
    --seed 100 --root $DATA/pp_novel_ur5e --repo-id local/scan_pp_novel_ur5e --workers 2
  # Panda playouts of all 110 base envs (both orders of every bowl pair), noise-injected (DART): the env
  # executes the expert's action + N(0, 1 cm) and a 1 % gripper flip, the dataset records the expert's.
  scan_collect --task pp --split base --robot panda --env-indices all --episodes-per-env 16 \
    --seed 0 --action-noise 0.01 --gripper-flip 0.01 --root $DATA/pp_base_panda_dart \
    --repo-id local/scan_pp_base_panda_dart --workers 2
  # Clean UR5e demos of the same base envs: the training-time demonstrations (different expert).
  scan_collect --task pp --split base --robot ur5e --env-indices all --episodes-per-env 6 \
    --seed 0 --root $DATA/pp_base_ur5e --repo-id local/scan_pp_base_ur5e --workers 2
}

train() {
  need_datasets $DATA/pp_base_panda_dart $DATA/pp_base_ur5e
  local last=$OUT/train/checkpoints/last/pretrained_model/train_config.json
  if [ -f "$last" ]; then
    $BIN/lerobot-train --config_path="$last" --resume=true
  else
    $BIN/lerobot-train --policy.type=scan --policy.preset=cpu --policy.device=cpu --policy.push_to_hub=false \
      --policy.train_window=16 --policy.random_shift=0 --policy.n_demos=5 \
      --policy.demo_root=$DATA/pp_base_ur5e --policy.demo_repo_id=local/scan_pp_base_ur5e \
      --dataset.repo_id=local/scan_pp_base_panda_dart --dataset.root=$DATA/pp_base_panda_dart \
      --batch_size=4 --num_workers=1 --steps="$STEPS" --save_freq="$SAVE_FREQ" --log_freq=50 --seed=1 \
      --output_dir=$OUT/train
  fi
}

gripper() {
  # Continue from step 7000 with the gripper-change weight (the copycat fix, docs/design.md), new optimiser.
  local last=$OUT/train_gripper/checkpoints/last/pretrained_model/train_config.json
  if [ -f "$last" ]; then
    $BIN/lerobot-train --config_path="$last" --resume=true
  else
    $BIN/lerobot-train --policy.path=$OUT/train/checkpoints/007000/pretrained_model \
      --policy.gripper_change_weight=10 --policy.push_to_hub=false \
      --dataset.repo_id=local/scan_pp_base_panda_dart --dataset.root=$DATA/pp_base_panda_dart \
      --batch_size=4 --num_workers=1 --steps="${GRIPPER_STEPS:-2000}" --save_freq=500 --log_freq=50 --seed=2 \
      --output_dir=$OUT/train_gripper
  fi
}

validate() {
  # Closed-loop success of every checkpoint: novel validation envs (choose by these) and base envs.
  $BIN/scan-checkpoint-eval --train-dir $OUT/${RUN:-train} --task ScanPickPlace-v0 \
    --set novel=$DATA/pp_novel_ur5e:$NOVEL_VAL --set base=$DATA/pp_base_ur5e:$BASE_VAL \
    --episodes-per-env 2 --seed 2000 ${WATCH:+--watch --until-step "${UNTIL:-$STEPS}"}
}

test_best() {
  # Meta-test of the chosen checkpoint on all 56 novel envs (trial seeds 1000+, apart from validation's).
  local ckpt chosen  # the checkpoint `validate` chose (an error if it skipped one)
  chosen=$($BIN/scan-checkpoint-eval --train-dir "$OUT/${RUN:-train}" --chosen)
  ckpt=${chosen#* }/pretrained_model
  $BIN/scan-fewshot-eval --policy-path "$ckpt" --task ScanPickPlace-v0 --demo-root $DATA/pp_novel_ur5e \
    --shots 5 1 --env-indices all --episodes-per-env 5 --workers 2 --output-dir $OUT/test
  $BIN/scan-fewshot-eval --policy-path "$ckpt" --task ScanPickPlace-v0 --demo-root $DATA/pp_novel_ur5e \
    --shots 5 --env-indices all --episodes-per-env 5 --workers 2 --swap-demos --output-dir $OUT/test_swapped
}

case "${1:-all}" in
  collect) collect ;;
  train) train ;;
  gripper) gripper ;;
  validate) validate ;;
  test) test_best ;;
  all) collect; train; validate; gripper; RUN=train_gripper UNTIL=2000 validate; RUN=train_gripper test_best ;;
  *) echo "usage: bash examples/recipe_pp.sh [collect|train|gripper|validate|test|all]" >&2; exit 2 ;;
esac
