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

. "$(dirname "$0")/callgrind-serve.sh"
work="$(mktemp -d)"
trap '[ -f "$work/server.pid" ] && kill "$(cat "$work/server.pid")" 2>/dev/null; rm -rf "$work"' EXIT
for run in $(seq 1 "$runs"); do
  collected=$(count_instructions "$bin" "$work" --streams 1 --rate 0 --batch 1000 \
    --max-frames "$frames" --duration 600 --patient-prefix flood)
  echo "run $run: $collected instructions for $frames flooded frames"
done
