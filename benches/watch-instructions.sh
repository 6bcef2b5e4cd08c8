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

work="$(mktemp -d)"
server=""
trap '[ -n "$server" ] && kill "$server" 2>/dev/null; rm -rf "$work"' EXIT
count() {
  local per="$1" port=$((52000 + RANDOM % 1000))
  rm -f "$work"/w.db* "$work"/callgrind.out
  valgrind --tool=callgrind --instr-atstart=no --callgrind-out-file="$work/callgrind.out" \
    "$bin" serve --database "sqlite://$work/w.db" --listen "127.0.0.1:$port" \
    >"$work/server.log" 2>&1 &
  server=$!
  for _ in $(seq 1 300); do
    grep -q "gaitq serving" "$work/server.log" && break
    sleep 0.2
  done
  grep -q "gaitq serving" "$work/server.log" || { cat "$work/server.log" >&2; exit 1; }
  "$bin" load --server "http://127.0.0.1:$port" --streams 1 --rate 0 --batch 1000 \
    --max-frames 1000 --duration 60 --patient-prefix warm >/dev/null 2>&1
  callgrind_control -i on "$server" >/dev/null 2>&1
  "$bin" load --server "http://127.0.0.1:$port" --streams "$streams" --rate 60 --batch 1 \
    --max-frames "$frames" --duration 120 --watchers-per-stream "$per" \
    --patient-prefix "w$per" >"$work/load-$per.txt" 2>&1
  callgrind_control -i off "$server" >/dev/null 2>&1
  kill -TERM "$server"
  wait "$server" || true
  server=""
  grep -m1 "^totals:" "$work/callgrind.out" | awk '{print $2}'
}
none=$(count 0)
with=$(count "$watchers")
echo "no watcher: $none instructions for $streams streams x $frames frames"
echo "$watchers watcher(s) per stream: $with instructions"
awk -v a="$none" -v b="$with" 'BEGIN { printf "ratio: %.3f\n", b / a }'
grep -h "watch" "$work"/load-*.txt | head -5 || true
