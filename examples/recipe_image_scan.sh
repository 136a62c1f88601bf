#!/usr/bin/env bash
# Image SCAN on 2 CPU cores: the recipe of image BC that grasps (examples/recipe_image_bc.sh: auxiliary
# position loss, vision lr 1e-3, no dropout, windows of 8) on all 110 base environments with UR5e demos, for
# pick & place (TASK=pp, the default) or pick & place & push (TASK=ppp),
# validated on base and novel environments, meta-tested on the 56 novel ones with scenes keyed on each
# environment's bowl pair. The defaults are the run of checkpoints/scan_pp_image (10 playouts per env, each
# with a cube of its own colour, batches of one task, the EMA of the weights, 8,000 steps, step 7,000 chosen;
# 92.77 % on 56 x 20; TASK_BATCHES=0 EMA=0 STEPS=6000 is the run before it, 84.55 %): with the split's red cube in every
# playout (CUBES=split, 4,000 steps) the policy finds the cube by its colour and misses the novel yellow one
# (70.98 %); recipe v2 (EMA=0.999 EPISODES=20) fits the base envs better and generalises worse
# (results/image_track/). Every step resumes; a DATA folder collected with other knobs is refused, not reused.
# Every method of the paper trains on the same recipe (TYPE=scan|bc|taskemb|tanet|metabc: the same data,
# steps, knobs and checkpoint choice; meta-BC as DAML, the different-expert variant), and so does LeRobot's
# own ACT (TYPE=act: demo-blind, the peer a LeRobot user would pick; no EMA, LeRobot's sample order).
# Run it whole, or one step:
#   bash examples/recipe_image_scan.sh [collect|train|validate|test|all|finetune|park|park-finetune]
# (park: the run's last checkpoint, and the weights of the last VAL_LAST of STEPS that exist, into parked/,
# to commit when a training outlives a session; `train` resumes from it on a machine that lacks the run;
# park-finetune: the environments `finetune` has finished, which it skips when run again.)
# Knobs: TYPE (policy type, scan by default), TASK, DEMOS (the demos' arm: ur5e, the different expert, by
# default; panda: the same expert, whose demos carry the agent's own actions, so `finetune` can run the
# paper's fine-tuned rows: every novel env's K demos, 100 steps at lr 2e-5, then its meta-test; POLICY: the
# folder it starts from, the checkpoint `validate` chose by default, e.g. a cell's exported results/.../policy), OUT, DATA, STEPS, EPISODES (playouts per base env), EMA (decay of the weights' average),
# TRIALS (test trials per novel env, paper: 20), CONTROL_TRIALS (for the swap and K = 1), BATCH (trials per
# lerobot-eval batch), WATCH=1 (validate while training), VAL_LAST (validate and choose among the last N
# checkpoints, 4 by default, as the EMA runs of results/image_track/ chose; 0 = all), EXTRA (lerobot-train flags), SEED (lerobot-train's, 1: every run so far), HUE (e.g. 0.15: hue and
# saturation jitter of the playouts' images with LeRobot's image transforms; 0 = none, the default), CUBES
# (random, the default: each playout's cube painted a colour of its own, gym-scan-collect --cube-colours, into
# its own playout folder; split: the split's colour; the demos keep the split's colours either way),
# CROP_JITTER (e.g. 0.5: each crop-camera playout frame's colour channels scaled by gains in [0.5, 1.5] in
# training, so the release cannot key on the bowl's colour, results/image_track/ppp_dark_bowls/; 0 = none,
# the default; set OUT for such a run), EXTRA=--policy.demo_grad=false (the demo frames through the visual head
# without gradient in training: 1.24x SCAN's training speed, as good on PP, results/image_track/scan_pp_demo_nograd/,
# 6-19 points worse on PPP, results/image_track/scan_ppp_demo_nograd/; set OUT),
# TASK_BATCHES (1: every batch of 8 windows from one task, one draw of demos per step, paper Algorithm 1;
# 3.7x SCAN's training speed, results/benchmarks/train_task_batches.txt, the default; 0 = LeRobot's mixed
# order; without the EMA one-task batches swing, results/image_track/task_batches/; BC and meta-BC ran in the
# mixed order whatever it said until session 48, so TASK_BATCHES=0 reruns their cells; meta-BC 3.6x faster
# on one-task batches, results/benchmarks/train_metabc_task_s48.txt), TRAIN_THREADS and
# LOADER_WORKERS (lerobot-train's torch threads and --num_workers, 1 and 1 by default; keep them across a
# resume: another thread count changes the float sums, so the continuation is not the same run to the bit).
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1 OMP_NUM_THREADS=1  # one thread a process: 2 processes share 2 cores
BIN=.venv/bin
source examples/recipe_lib.sh
TASK=${TASK:-pp}
case "$TASK" in pp) GYM_ID=ScanPickPlace-v0 ;; ppp) GYM_ID=ScanPickPlacePush-v0 ;;
  *) echo "TASK must be pp or ppp, not $TASK" >&2; exit 2 ;; esac
DATA=${DATA:-data/images}
CUBES=${CUBES:-random}
SUFFIX=$([ "$CUBES" = split ] || echo "_${CUBES}_cubes")
PLAYOUTS=$DATA/${TASK}_base_panda_dart$SUFFIX PLAYOUT_ID=local/scan_${TASK}_base_panda_dart$SUFFIX
TYPE=${TYPE:-scan}
DEMOS=${DEMOS:-ur5e}
case "$DEMOS" in ur5e|panda) ;; *) echo "DEMOS must be ur5e or panda, not $DEMOS" >&2; exit 2 ;; esac
# meta-BC adapts on the demos' actions: DAML learns a loss for another arm's demos, MAML clones the same arm's.
case "$TYPE/$DEMOS" in scan/*|bc/*|taskemb/*|tanet/*|act/*) TYPE_ARGS=() ;; metabc/ur5e) TYPE_ARGS=(--policy.algorithm=daml) ;;
  metabc/panda) TYPE_ARGS=(--policy.algorithm=maml) ;;
  *) echo "TYPE must be scan, bc, taskemb, tanet, metabc or act, not $TYPE" >&2; exit 2 ;; esac
SAME=$([ "$DEMOS" = ur5e ] || echo "_same")  # same-expert runs get folders of their own
OUT=${OUT:-outputs/images/${TYPE}_$TASK$SAME}
STEPS=${STEPS:-8000}
EPISODES=${EPISODES:-10}
EMA=${EMA:-0.999}  # >0: train an EMA of the weights and evaluate it (0: the trained weights; see above)
if [ "$TYPE" = act ]; then EMA=0; fi  # LeRobot's ACT keeps no average of its weights
TRIALS=${TRIALS:-20}
CONTROL_TRIALS=${CONTROL_TRIALS:-5}
BATCH=${BATCH:-10}
VAL_LAST=${VAL_LAST:-4}
SAVE_FREQ=1000  # checkpoints: validate chooses among them, park keeps the candidates
EXTRA=${EXTRA:-}
SEED=${SEED:-1}
HUE=${HUE:-0}
CROP_JITTER=${CROP_JITTER:-0}
TASK_BATCHES=${TASK_BATCHES:-1}
TRAIN_THREADS=${TRAIN_THREADS:-1}
LOADER_WORKERS=${LOADER_WORKERS:-1}
AUG=()
# = --batch_size below; ACT (LeRobot's) samples in LeRobot's own order
if [ "$TASK_BATCHES" = 1 ] && [ "$TYPE" != act ]; then AUG+=(--policy.windows_per_task=8); fi
if [ "$CROP_JITTER" != 0 ]; then AUG+=(--policy.crop_colour_jitter="$CROP_JITTER"); fi
if [ "$HUE" != 0 ]; then
  # Hue and saturation only: both leave the grey depth image as it is (brightness and contrast would not).
  AUG+=(--dataset.image_transforms.enable=true --dataset.image_transforms.max_num_transforms=2
       "--dataset.image_transforms.tfs={\"hue\": {\"type\": \"ColorJitter\", \"kwargs\": {\"hue\": [-$HUE, $HUE]}}, \"saturation\": {\"type\": \"ColorJitter\", \"kwargs\": {\"saturation\": [0.5, 1.5]}}}")
fi
NOVEL_VAL=3,7,18,22,33,37,48,52  # one novel env per target bowl, 4 front + 4 rear targets
BASE_VAL=0,10,21,23,46,63,77,98  # base envs of training (held-out trial seeds): 4 front, 4 rear, one pair
COLLECT="scan_collect --task $TASK --env-indices all --workers 2"

collect() {
  # Panda playouts of all 110 base envs (both orders of every bowl pair), noise-injected (DART), one cube
  # position per episode; clean UR5e demos of the base envs (training) and of the novel envs (meta-test).
  $COLLECT --split base --robot panda --episodes-per-env "$EPISODES" --seed 0 --action-noise 0.01 \
    --gripper-flip 0.01 --cube-colours "$CUBES" --root "$PLAYOUTS" --repo-id "$PLAYOUT_ID"
  $COLLECT --split base --robot "$DEMOS" --episodes-per-env 6 --seed 0 \
    --root $DATA/${TASK}_base_$DEMOS --repo-id local/scan_${TASK}_base_$DEMOS
  $COLLECT --split novel --robot "$DEMOS" --episodes-per-env 6 --seed 100 \
    --root $DATA/${TASK}_novel_$DEMOS --repo-id local/scan_${TASK}_novel_$DEMOS
}

train() {
  need_datasets "$PLAYOUTS" $DATA/${TASK}_base_$DEMOS
  local last=$OUT/train/checkpoints/last/pretrained_model/train_config.json
  unpark_run "$OUT/train"
  if [ -f "$last" ]; then
    OMP_NUM_THREADS=$TRAIN_THREADS $BIN/lerobot-train --config_path="$last" --resume=true --steps="$STEPS"
  else
    local -a policy
    if [ "$TYPE" = act ]; then
      # LeRobot's own ACT, demo-blind: the cameras and the arm state only (the playouts also hold the
      # objects' privileged state), no ImageNet download (random init, as our heads), chunks of 2 s at 10 fps
      # executed for 1 s.
      local img='{"type": "VISUAL", "shape": [3, 64, 64]}' key features="{"
      for key in front crop depth; do features+="\"observation.images.$key\": $img, "; done
      features+='"observation.state": {"type": "STATE", "shape": [4]}}'
      policy=(--policy.type=act --policy.pretrained_backbone_weights=null --policy.chunk_size=20
              --policy.n_action_steps=10 "--policy.input_features=$features")
    else
      policy=(--policy.type="$TYPE" "${TYPE_ARGS[@]}" --policy.n_demos=5 --policy.aux_state_weight=1.0
              --policy.vision_lr=1e-3 --policy.dropout=0.0 --policy.train_window=8 --policy.ema_decay="$EMA"
              --policy.demo_root=$DATA/${TASK}_base_$DEMOS --policy.demo_repo_id=local/scan_${TASK}_base_$DEMOS)
    fi
    # Every type on the same playouts, steps, batch and checkpoints.
    # shellcheck disable=SC2086
    OMP_NUM_THREADS=$TRAIN_THREADS $BIN/lerobot-train "${policy[@]}" --policy.device=cpu --policy.push_to_hub=false \
      "${AUG[@]}" $EXTRA --dataset.repo_id="$PLAYOUT_ID" --dataset.root="$PLAYOUTS" \
      --batch_size=8 --num_workers="$LOADER_WORKERS" --steps="$STEPS" --save_freq=$SAVE_FREQ --log_freq=50 --seed="$SEED" \
      --output_dir=$OUT/train
  fi
}

validate() {
  # Checkpoint choice on base envs (held-out seeds) beside generalisation on novel validation envs, for the
  # evaluated weights (val/); with the EMA on, the same checkpoints' trained weights too (val_trained/).
  need_datasets $DATA/${TASK}_base_$DEMOS $DATA/${TASK}_novel_$DEMOS
  local val="$BIN/scan-checkpoint-eval --train-dir $OUT/train --task $GYM_ID \
    --set base=$DATA/${TASK}_base_$DEMOS:$BASE_VAL --set novel=$DATA/${TASK}_novel_$DEMOS:$NOVEL_VAL --shots 5 --episodes-per-env 3 --seed 2000 --batch-size 3"
  local last=(); if [ "$VAL_LAST" != 0 ]; then last=(--last "$VAL_LAST"); fi
  if [ -n "${WATCH:-}" ]; then
    $val --watch --until-step "$STEPS"; last=()  # every checkpoint was evaluated as it came
  else
    $val --workers 2 "${last[@]}"
  fi
  if [ "$EMA" != 0 ]; then $val --workers 2 --trained-weights "${last[@]}"; fi
}

test_best() {
  # All 56 novel envs at K = 5, then the swapped-demos control (each env gets its reverse's) and K = 1 at
  # CONTROL_TRIALS per env, at the checkpoint `validate` chose. BATCH trials of an env step together.
  need_datasets $DATA/${TASK}_novel_$DEMOS
  local ckpt; ckpt=$(chosen_checkpoint "$OUT/train")
  local run_eval="$BIN/scan-fewshot-eval --policy-path $ckpt --task $GYM_ID --demo-root $DATA/${TASK}_novel_$DEMOS \
    --env-indices all --workers 2 --batch-size $BATCH --render-size 64"
  $run_eval --shots 5 --episodes-per-env "$TRIALS" --output-dir $OUT/test_$DEMOS
  case "$TYPE" in bc|act) return ;; esac  # they read no demos: the swap and K = 1 would repeat K = 5
  $run_eval --shots 5 --episodes-per-env "$CONTROL_TRIALS" --swap-demos --output-dir $OUT/test_${DEMOS}_swapped
  $run_eval --shots 1 --episodes-per-env "$CONTROL_TRIALS" --output-dir $OUT/test_${DEMOS}_k1
}

finetune() {
  # The fine-tuned rows: the chosen checkpoint fine-tuned on each novel env's K = 5 and K = 1 demos, then
  # meta-tested there on TRIALS trials (scan-finetune-eval; the paper's lr 2e-5, 100 steps).
  if [ "$DEMOS" != panda ]; then
    echo "finetune needs the same expert's demos (DEMOS=panda): the UR5e demos carry another arm's actions" >&2
    exit 2
  fi
  need_datasets $DATA/${TASK}_novel_$DEMOS
  local ckpt=${POLICY:-}; [ -n "$ckpt" ] || ckpt=$(chosen_checkpoint "$OUT/train")
  unpark_finished_envs $OUT/test_${DEMOS}_finetuned
  $BIN/scan-finetune-eval --policy-path "$ckpt" --task $GYM_ID --demo-root $DATA/${TASK}_novel_$DEMOS \
    --shots 5 1 --env-indices all --episodes-per-env "$TRIALS" --workers 2 --batch-size "$BATCH" \
    --render-size 64 --output-dir $OUT/test_${DEMOS}_finetuned
}

case "${1:-all}" in
  collect) collect ;;
  train) train ;;
  validate) validate ;;
  test) test_best ;;
  finetune) finetune ;;
  park) park_run "$OUT/train" $((STEPS - (VAL_LAST - 1) * SAVE_FREQ)) ;;
  park-finetune) park_finished_envs $OUT/test_${DEMOS}_finetuned ;;
  all) collect; train; validate; test_best ;;
  *) echo "usage: bash examples/recipe_image_scan.sh [collect|train|validate|test|all|finetune|park|park-finetune]" >&2; exit 2 ;;
esac
