#!/usr/bin/env bash
# terrainctl, timed: runs "$TERRAINCTL_BIN" with the arguments and appends
# "start<TAB>end<TAB>arguments" (epoch seconds) to $DEMO_TIMES when it is set, so that
# `make demo` can print where its minutes went (demo/step_times.py). Exit status unchanged.
set -uo pipefail
start=$EPOCHREALTIME
# shellcheck disable=SC2086  # TERRAINCTL_BIN may be "python -m terrainctl"
${TERRAINCTL_BIN:-.venv/bin/terrainctl} "$@"
rc=$?
if [ -n "${DEMO_TIMES:-}" ]; then
  printf '%s\t%s\t%s\n' "$start" "$EPOCHREALTIME" "$*" >> "$DEMO_TIMES"
fi
exit $rc
