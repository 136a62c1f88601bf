#!/usr/bin/env bash
# The state track (observation.environment_state + agent_pos, no images) on 2 CPU cores: collect, train every
# policy type, validate, meta-test (the paper's Table 1 in the state track; results/state_track/).
# Every step resumes: collections skip what is staged, lerobot-train resumes from its last checkpoint,
# scan-fewshot-eval reuses finished pieces. Run it whole, or one step:
#   bash examples/recipe_state.sh [collect|train|select|test|all]
# Knobs: TASK=pp|ppp, TYPES="scan bc ..." (policy types), STEPS, OUT, DATA; for test: TRIALS (per novel
# env, paper: 20), SHOTS ("5 1"), EXPERTS ("ur5e panda"), SWAP (1 = run the swapped-demos control), WORKERS,
# BATCH (trials of an env stepped together);
# DEMOS=ur5e|panda: the training demos' arm (ur5e: different expert, the default; panda: same expert, then
# put OUT elsewhere, e.g. OUT=outputs/state_track/pp_same EXPERTS=panda); EMA: decay of the weights' moving
# average that evaluation runs (0.999; EMA=0 evaluates the trained weights, as the runs before it did).
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1 OMP_NUM_THREADS=1
BIN=.venv/bin
source examples/recipe_lib.sh
TASK=${TASK:-pp}
DATA=${DATA:-data/state}
OUT=${OUT:-outputs/state_track/$TASK}
STEPS=${STEPS:-6000}
TRIALS=${TRIALS:-20}
SHOTS=${SHOTS:-"5 1"}
EXPERTS=${EXPERTS-"ur5e panda"}  # EXPERTS="" runs no K-shot test (e.g. only the swap control)
SWAP=${SWAP:-1}
WORKERS=${WORKERS:-2}
BATCH=${BATCH:-10}  # trials of an env stepped together by lerobot-eval (the runs before it: 1)
EXTRA=${EXTRA:-}  # extra lerobot-train flags, e.g. "--policy.appearance_noise=0"
EMA=${EMA:-0.999}  # the trained weights swing from checkpoint to checkpoint; their average does far less
TYPES=${TYPES:-"scan bc taskemb tanet metabc"}
DEMOS=${DEMOS:-ur5e}
GYM_ID=$([ "$TASK" = ppp ] && echo ScanPickPlacePush-v0 || echo ScanPickPlace-v0)
BASE_VAL=0,10,21,23,46,63,77,98  # base envs for checkpoint choice (held-out trial seeds): 4 front, 4 rear, one pair
COLLECT="scan_collect --task $TASK --obs-type state --env-indices all --workers 2"

collect() {
  # Panda playouts of all 110 base envs, noise-injected (DART: execute expert + N(0, 1 cm), 1 % gripper flip).
  $COLLECT --split base --robot panda --episodes-per-env 16 --seed 0 --action-noise 0.01 --gripper-flip 0.01 \
    --root $DATA/${TASK}_base_panda_dart --repo-id local/scan_${TASK}_base_panda_dart_state
  # Clean demos: UR5e and Panda of the base envs (training demos: different and same expert), UR5e and Panda
  # of the novel envs.
  $COLLECT --split base --robot ur5e --episodes-per-env 6 --seed 0 \
    --root $DATA/${TASK}_base_ur5e --repo-id local/scan_${TASK}_base_ur5e_state
  $COLLECT --split base --robot panda --episodes-per-env 6 --seed 0 \
    --root $DATA/${TASK}_base_panda --repo-id local/scan_${TASK}_base_panda_state
  $COLLECT --split novel --robot ur5e --episodes-per-env 6 --seed 100 \
    --root $DATA/${TASK}_novel_ur5e --repo-id local/scan_${TASK}_novel_ur5e_state
  $COLLECT --split novel --robot panda --episodes-per-env 6 --seed 100 \
    --root $DATA/${TASK}_novel_panda --repo-id local/scan_${TASK}_novel_panda_state
}

policy_args() {
  # metabc: DAML (learned inner loss) with different-expert demos, MAML with same-expert ones, as in the paper.
  case "$1/$DEMOS" in metabc/ur5e) echo "--policy.algorithm=daml" ;; metabc/*) echo "--policy.algorithm=maml" ;; *) echo "" ;; esac
}

train() {
  need_datasets $DATA/${TASK}_base_panda_dart $DATA/${TASK}_base_$DEMOS
  local type
  for type in $TYPES; do
    local run=$OUT/train_$type last=$OUT/train_$type/checkpoints/last/pretrained_model/train_config.json
    if [ -f "$run/checkpoints/$(printf %06d "$STEPS")/pretrained_model/config.json" ]; then continue; fi
    if [ -f "$last" ]; then
      $BIN/lerobot-train --config_path="$last" --resume=true --steps="$STEPS"  # STEPS may extend a finished run
    else
      # shellcheck disable=SC2046
      $BIN/lerobot-train --policy.type=$type --policy.obs_type=state --policy.device=cpu \
        --policy.push_to_hub=false --policy.ema_decay="$EMA" $(policy_args "$type") $EXTRA \
        --policy.demo_root=$DATA/${TASK}_base_$DEMOS --policy.demo_repo_id=local/scan_${TASK}_base_${DEMOS}_state \
        --dataset.repo_id=local/scan_${TASK}_base_panda_dart_state --dataset.root=$DATA/${TASK}_base_panda_dart \
        --batch_size=8 --num_workers=0 --steps="$STEPS" --save_freq=1000 --log_freq=100 --seed=1 \
        --output_dir="$run"
    fi
  done
}

select_ckpts() {
  # Closed-loop success of every checkpoint on base envs with the training demos' arm (held-out seeds);
  # training oscillates from checkpoint to checkpoint, so `test` takes the best one (train_<type>/val/best.json).
  local type
  for type in $TYPES; do
    $BIN/scan-checkpoint-eval --train-dir "$OUT/train_$type" --task $GYM_ID \
      --set base=$DATA/${TASK}_base_$DEMOS:$BASE_VAL --shots 5 --episodes-per-env 3 --seed 2000
  done
}

test_all() {
  # The paper's protocol on all 56 novel envs: K-shot with UR5e demos (different expert) and Panda demos
  # (same expert), and the swapped-demos control (each env conditioned on its reverse env's demos).
  # After `select`, the chosen checkpoint is tested and its step names the folders (test_<type>_<arm>_step<N>).
  local type ckpt expert tag best step chosen
  for type in $TYPES; do
    ckpt=$OUT/train_$type/checkpoints/last/pretrained_model tag=""
    best=$OUT/train_$type/val/best.json
    if [ -f "$best" ]; then
      chosen=$($BIN/scan-checkpoint-eval --train-dir "$OUT/train_$type" --chosen)  # fails if it skipped one
      read -r step ckpt <<<"$chosen"
      ckpt=$ckpt/pretrained_model tag=_step$step
    fi
    for expert in $EXPERTS; do
      # shellcheck disable=SC2086
      $BIN/scan-fewshot-eval --policy-path "$ckpt" --task $GYM_ID --demo-root $DATA/${TASK}_novel_$expert \
        --shots $SHOTS --env-indices all --episodes-per-env "$TRIALS" --workers "$WORKERS" --render-size 64 \
        --batch-size "$BATCH" --output-dir "$OUT/test_${type}_$expert$tag"
    done
    if [ "$SWAP" = 1 ]; then
      $BIN/scan-fewshot-eval --policy-path "$ckpt" --task $GYM_ID --demo-root $DATA/${TASK}_novel_ur5e \
        --shots 5 --env-indices all --episodes-per-env "$TRIALS" --workers "$WORKERS" --render-size 64 \
        --batch-size "$BATCH" --swap-demos --output-dir "$OUT/test_${type}_ur5e${tag}_swapped"
    fi
  done
}

case "${1:-all}" in
  collect) collect ;;
  train) train ;;
  select) select_ckpts ;;
  test) test_all ;;
  all) collect; train; select_ckpts; test_all ;;
  *) echo "usage: bash examples/recipe_state.sh [collect|train|select|test|all]" >&2; exit 2 ;;
esac
