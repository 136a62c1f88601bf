# Sourced by the recipes: checks a step makes before it starts any process.

need_datasets() {
  # Each argument is a dataset folder the step reads; a missing one stops the recipe in one line naming it
  # and the fix (exit 2), where lerobot-train would try the Hub and end in an offline-mode traceback.
  local root
  for root in "$@"; do
    if [ ! -f "$root/meta/info.json" ]; then
      echo "$(basename "$0"): $root is not a collected dataset (no meta/info.json): run" \
        "'bash $0 collect' first, with the same knobs" >&2
      exit 2
    fi
  done
}
