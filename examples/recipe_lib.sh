# Sourced by the recipes: checks a step makes before it starts any process.

COLLECT_CHECK=
scan_collect() {
  # gym-scan-collect, in check mode (nothing collected) while need_datasets runs the recipe's collect step.
  # `exit`, not set -e: errexit is off in a function called from an `if` or `&&`.
  $BIN/gym-scan-collect "$@" $COLLECT_CHECK || exit $?
}

need_datasets() {
  # Each argument is a dataset folder the step reads; a missing one stops the recipe in one line naming it
  # and the fix (exit 2), where lerobot-train would try the Hub and end in an offline-mode traceback. Then
  # every dataset of the recipe's `collect` step must have been collected with the knobs given now: the
  # first that was not is named by gym-scan-collect --check, with what differs (exit 2).
  local root
  for root in "$@"; do
    if [ ! -f "$root/meta/info.json" ]; then
      echo "$(basename "$0"): $root is not a collected dataset (no meta/info.json): run" \
        "'bash $0 collect' first, with the same knobs" >&2
      exit 2
    fi
  done
  COLLECT_CHECK=--check collect > /dev/null
}

chosen_checkpoint() {
  # The pretrained_model folder of the checkpoint `validate` chose in the training dir $1 (an error if it
  # skipped one).
  local chosen
  chosen=$($BIN/scan-checkpoint-eval --train-dir "$1" --chosen) || return  # $(...) ignores set -e
  echo "${chosen#* }/pretrained_model"
}

train_log_lines() {
  # lerobot-train's INFO lines of each logged step in the log $1 (a queue's log: tqdm bars before them cut off).
  grep -a "ot_train.py:[0-9]* step:" "$1" | sed 's/.*INFO/INFO/'
}

PARKED=${PARKED:-parked}  # in the repo: a run's last checkpoint, committed so a run longer than a session survives it

parked_dir() { echo "$PARKED/${1#outputs/}"; }  # where $1 (a folder below outputs/) is parked

park_run() {
  # Copies the run in $1 (a lerobot-train output dir)'s last checkpoint (weights, optimizer, RNG, demo draws)
  # to $PARKED/<its path below outputs/>/<step>, replacing an older one; written aside, then moved in place.
  # Earlier checkpoints from step $2 on keep their weights too (the candidates of `validate --last`), and
  # their training_step.json, by which scan-checkpoint-eval counts a checkpoint as finished (not the optimizer).
  local train=$1 keep_from=${2:-0} last=$1/checkpoints/last dest step ckpt
  if [ ! -L "$last" ]; then echo "$(basename "$0"): no checkpoint to park in $train" >&2; exit 2; fi
  step=$(readlink "$last") dest=$(parked_dir "$train")
  rm -rf "$dest.tmp" && mkdir -p "$dest.tmp" && cp -r "$train/checkpoints/$step" "$dest.tmp/"
  for ckpt in "$train"/checkpoints/[0-9]*; do
    ckpt=$(basename "$ckpt")
    if [ "$ckpt" != "$step" ] && [ $((10#$ckpt)) -ge "$keep_from" ]; then
      mkdir -p "$dest.tmp/$ckpt/training_state"
      cp -r "$train/checkpoints/$ckpt/pretrained_model" "$dest.tmp/$ckpt/"
      cp "$train/checkpoints/$ckpt/training_state/training_step.json" "$dest.tmp/$ckpt/training_state/"
    fi
  done
  rm -rf "$dest" && mv "$dest.tmp" "$dest"
  echo "parked $(ls "$dest" | tr '\n' ' ')of $train in $dest (step $step resumable): commit it;" \
    "'train' resumes from it on a machine without the run"
}

unpark_run() {
  # The reverse, done by `train` when $1 has no checkpoint and a parked one exists: the checkpoints go back to
  # $1/checkpoints/, `last` pointing at the latest, as lerobot-train left them.
  local train=$1 src step
  src=$(parked_dir "$train")
  [ -d "$src" ] && [ ! -e "$train/checkpoints/last" ] || return 0
  step=$(ls "$src" | sort | tail -1)
  mkdir -p "$train/checkpoints" && cp -r "$src"/* "$train/checkpoints/" && ln -s "$step" "$train/checkpoints/last"
  echo "resuming from the parked step $step ($src)"
}

park_finished_envs() {
  # The environments a per-environment job (scan-finetune-eval's --output-dir $1: k<K>/env<NNN>/eval/) has
  # finished, their eval_info.json only, to $PARKED/<its path below outputs/>, to commit when the job outlives
  # a session; written aside, then moved in place.
  local out=$1 dest f n=0
  dest=$(parked_dir "$out")
  rm -rf "$dest.tmp"
  for f in "$out"/k*/env*/eval/eval_info.json; do
    [ -f "$f" ] || continue
    mkdir -p "$(dirname "$dest.tmp/${f#"$out"/}")" && cp "$f" "$dest.tmp/${f#"$out"/}" && n=$((n + 1))
  done
  if [ "$n" = 0 ]; then echo "$(basename "$0"): no finished environment to park in $out" >&2; exit 2; fi
  rm -rf "$dest" && mv "$dest.tmp" "$dest"
  echo "parked $n finished environments of $out in $dest: commit it; 'finetune' skips them when run again"
}

unpark_finished_envs() {
  # The reverse, before the job runs: parked environments go back into $1, where one finished here is kept.
  local out=$1 src
  src=$(parked_dir "$out")
  [ -d "$src" ] || return 0
  mkdir -p "$out" && cp -rn "$src"/. "$out"/
  echo "reusing $(find "$src" -name eval_info.json | wc -l) parked finished environments ($src)"
}
