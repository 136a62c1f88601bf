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
