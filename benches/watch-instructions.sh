#!/usr/bin/env bash
# What one watcher per stream costs the server, in instructions: BINARY
# serves a fresh SQLite file under callgrind (instrumentation off until
# the load starts), STREAMS sessions send FRAMES frames each at 60 Hz, one
# frame per message, first with no watcher, then with WATCHERS per stream
# at the default 30 Hz; the instructions collected while they streamed
# are printed for each, and their ratio. Instruction counts do not drift
# with the host's speed (docs/PERFORMANCE.md).
#
#   benches/watch-instructions.sh target/release/gaitq [STREAMS] [FRAMES] [WATCHERS]
set -euo pipefail
bin="$(realpath "${1:?usage: $0 BINARY [STREAMS] [FRAMES] [WATCHERS]}")"
streams="${2:-10}"
frames="${3:-600}"
watchers="${4:-1}"
command -v valgrind >/dev/null || { echo "valgrind is needed (apt-get install valgrind)" >&2; exit 1; }

. "$(dirname "$0")/callgrind-serve.sh"
work="$(mktemp -d)"
trap '[ -f "$work/server.pid" ] && kill "$(cat "$work/server.pid")" 2>/dev/null; rm -rf "$work"' EXIT
count() {
  count_instructions "$bin" "$work" --streams "$streams" --rate 60 --batch 1 \
    --max-frames "$frames" --duration 120 --watchers-per-stream "$1" --patient-prefix "w$1"
}
none=$(count 0)
with=$(count "$watchers")
echo "no watcher: $none instructions for $streams streams x $frames frames"
echo "$watchers watcher(s) per stream: $with instructions"
awk -v a="$none" -v b="$with" 'BEGIN { printf "ratio: %.3f\n", b / a }'
grep -h "watch" "$work/load.txt" | head -5 || true
