# Sourced by the *-instructions.sh benches: `count_instructions BINARY WORK
# LOAD_ARGS…` serves a fresh SQLite file in WORK under callgrind
# (instrumentation off until the load starts), runs one short flood as the
# warm-up (the calibration and a session's opening are not counted), then
# `BINARY load LOAD_ARGS…` against it with instrumentation on, and prints
# the instructions collected. The load's output is left in WORK/load.txt,
# the server's pid in WORK/server.pid while it runs (for the caller's trap:
# this runs in a command substitution, whose variables the caller never sees).
count_instructions() {
  local bin="$1" work="$2"
  shift 2
  local port=$((51000 + RANDOM % 2000))
  rm -f "$work"/serve.db* "$work"/callgrind.out
  valgrind --tool=callgrind --instr-atstart=no --callgrind-out-file="$work/callgrind.out" \
    "$bin" serve --database "sqlite://$work/serve.db" --listen "127.0.0.1:$port" \
    >"$work/server.log" 2>&1 &
  local server=$!
  echo "$server" >"$work/server.pid"
  for _ in $(seq 1 300); do
    grep -q "gaitq serving" "$work/server.log" && break
    sleep 0.2
  done
  grep -q "gaitq serving" "$work/server.log" || { cat "$work/server.log" >&2; exit 1; }
  "$bin" load --server "http://127.0.0.1:$port" --streams 1 --rate 0 --batch 1000 \
    --max-frames 1000 --duration 60 --patient-prefix warm >/dev/null 2>&1
  callgrind_control -i on "$server" >/dev/null 2>&1
  "$bin" load --server "http://127.0.0.1:$port" "$@" >"$work/load.txt" 2>&1
  callgrind_control -i off "$server" >/dev/null 2>&1
  kill -TERM "$server"
  wait "$server" || true
  rm -f "$work/server.pid"
  grep -m1 "^totals:" "$work/callgrind.out" | awk '{print $2}'
}
