#!/usr/bin/env bash
# The server's instructions for a fixed flood: BINARY serves a fresh
# SQLite file under callgrind (instrumentation off until the load starts),
# one stream sends FRAMES frames in messages of 1,000 as fast as the server
# takes them, and the count collected while it streamed is printed.
# Instruction counts do not drift with the host's speed, so two builds
# compare on any day; docs/PERFORMANCE.md has the figures.
#
#   benches/flood-instructions.sh target/dist/gaitq [FRAMES] [RUNS]
set -euo pipefail
bin="$(realpath "${1:?usage: $0 BINARY [FRAMES] [RUNS]}")"
frames="${2:-200000}"
runs="${3:-1}"
command -v valgrind >/dev/null || { echo "valgrind is needed (apt-get install valgrind)" >&2; exit 1; }

work="$(mktemp -d)"
trap 'kill "$server" 2>/dev/null || true; rm -rf "$work"' EXIT
for run in $(seq 1 "$runs"); do
  port=$((51000 + RANDOM % 1000))
  rm -f "$work"/flood.db* "$work"/callgrind.out
  valgrind --tool=callgrind --instr-atstart=no --callgrind-out-file="$work/callgrind.out" \
    "$bin" serve --database "sqlite://$work/flood.db" --listen "127.0.0.1:$port" \
    >"$work/server.log" 2>&1 &
  server=$!
  for _ in $(seq 1 300); do
    grep -q "gaitq serving" "$work/server.log" && break
    sleep 0.2
  done
  grep -q "gaitq serving" "$work/server.log" || { cat "$work/server.log" >&2; exit 1; }
  # The calibration and the session's opening are not counted: the load
  # generator's own warm-up is one short stream first.
  "$bin" load --server "http://127.0.0.1:$port" --streams 1 --rate 0 --batch 1000 \
    --max-frames 1000 --duration 60 --patient-prefix warm >/dev/null 2>&1
  callgrind_control -i on "$server" >/dev/null 2>&1
  "$bin" load --server "http://127.0.0.1:$port" --streams 1 --rate 0 --batch 1000 \
    --max-frames "$frames" --duration 600 --patient-prefix flood >/dev/null 2>&1
  callgrind_control -i off "$server" >/dev/null 2>&1
  kill -TERM "$server"
  wait "$server" || true
  collected=$(grep -m1 "^totals:" "$work/callgrind.out" | awk '{print $2}')
  echo "run $run: $collected instructions for $frames flooded frames"
done
