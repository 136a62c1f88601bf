#!/usr/bin/env bash
# Image BC that grasps (issue 14, rung (a); results/perception/): BC from the 64 px cameras alone (front RGB +
# depth, crop), with the auxiliary position loss, on 4 base environments without reverse pairs, trained on
# 2 CPU cores, tested on held-out seeds. Every step resumes. Run it whole, or one step:
#   bash examples/recipe_image_bc.sh [collect|train|select|test|all]
# Knobs: STEPS, OUT, DATA, EPISODES (playouts per env), TRIALS (test trials per env), EXTRA (lerobot-train flags).
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1
BIN=.venv/bin
source examples/recipe_lib.sh
ENVS=0,21,46,63
EPISODES=${EPISODES:-250}
DATA=${DATA:-data/images/pp_4env${EPISODES}_panda_dart}
REPO=local/scan_pp_4env${EPISODES}_panda_dart
OUT=${OUT:-outputs/images/bc_4env${EPISODES}_aux_vlr}
STEPS=${STEPS:-4000}
TRIALS=${TRIALS:-20}
EXTRA=${EXTRA:-}

collect() {
  # Noise-injected Panda playouts (DART: executed expert + N(0, 1 cm), 1 % gripper flips). Every episode draws
  # its own cube position: 1,000 of them, where 160 gave the probe 2.0 cm on held-out episodes.
  scan_collect --task pp --split base --robot panda --env-indices $ENVS --episodes-per-env "$EPISODES" \
    --action-noise 0.01 --gripper-flip 0.01 --seed 0 --workers 2 --root "$DATA" --repo-id $REPO
}

train() {
  need_datasets "$DATA"
  local last=$OUT/checkpoints/last/pretrained_model/train_config.json
  if [ -f "$OUT/checkpoints/$(printf %06d "$STEPS")/pretrained_model/config.json" ]; then return; fi
  if [ -f "$last" ]; then
    $BIN/lerobot-train --config_path="$last" --resume=true --steps="$STEPS"
  else
    # The aux loss regresses the objects' positions from the embeddings (training only); the visual heads
    # learn at 5x the actor's rate, without dropout; windows of 8 so a batch spans 8 episodes.
    # shellcheck disable=SC2086
    $BIN/lerobot-train --policy.type=bc --policy.device=cpu --policy.push_to_hub=false \
      --policy.aux_state_weight=1.0 --policy.vision_lr=1e-3 --policy.dropout=0.0 --policy.train_window=8 $EXTRA \
      --dataset.repo_id=$REPO --dataset.root="$DATA" --batch_size=8 --num_workers=1 --steps="$STEPS" \
      --save_freq=1000 --log_freq=50 --seed=1 --output_dir="$OUT"
  fi
}

select_checkpoint() {
  # Closed-loop success of every checkpoint on the 4 environments, 5 trials each, seeds apart from the test's.
  $BIN/scan-checkpoint-eval --train-dir "$OUT" --set base="$DATA:$ENVS" --shots 5 --episodes-per-env 5 \
    --seed 2000
}

test_chosen() {
  local step=${CKPT:?set CKPT to the chosen step, e.g. CKPT=003000}
  $BIN/scan-fewshot-eval --policy-path "$OUT/checkpoints/$step/pretrained_model" --split base \
    --env-indices $ENVS --demo-root "$DATA" --shots 5 --episodes-per-env "$TRIALS" --workers 2 \
    --render-size 64 --output-dir "$OUT/test_base_$step"
}

case "${1:-all}" in
  collect) collect ;;
  train) train ;;
  select) select_checkpoint ;;
  test) test_chosen ;;
  all) collect; train; select_checkpoint ;;
  *) echo "usage: bash examples/recipe_image_bc.sh [collect|train|select|test|all]" >&2; exit 2 ;;
esac
