#!/usr/bin/env bash
# Load benchmark of `bftq serve` (a measurement, not a test: CI does not run
# it). The server runs on one worker pinned to CPU 0, wrk on CPU 1, 64
# connections on loopback; every endpoint is measured against the same server
# in the same run, so that their ratio means something on a noisy machine.
#
#   bash benches/serve/run.sh                         5 rounds of 8 s per endpoint, then memory
#   ROUNDS=1 DURATION=3 bash benches/serve/run.sh     a quick look
#   BFTQ_BIN=/path/to/bftq bash benches/serve/run.sh  another binary (default:
#                                                     cargo build --release, target/release/bftq)
#
# Throughput: GET /health, POST /v1/act (stateless, state [0,0], budget 0.2)
# and POST /v1/episodes/{id}/act (state [0,0]) on 1024 episodes made
# beforehand, taken in turn. After a 2 s warm-up of each, every round runs the
# three one after the other. A round is "busy" when another process held the
# server's CPU for more than 2% of a run (/proc/PID/task/*/schedstat); rounds
# go on until ROUNDS quiet ones (at most MAX_ROUNDS), and the tables give the
# medians of those: req/s; p50/p90/p99 of the requests made (from wrk's full
# histogram, with wrk's coordinated-omission correction undone) beside wrk's
# own corrected p99; the server's CPU time per request; its wait for a CPU
# and the hypervisor's steal. The episode-act/health ratio is taken within
# each round, then the median. Target: the episode act at >= 70% of
# /health's req/s, p99 < 5 ms.
#
# Memory: a second server with --episode-ttl $TTL (default 10 s), room for all
# the episodes (--max-episodes 2 x 100,000, so that only the TTL bounds
# them); VmRSS idle, right after 100,000 episodes are created (pipelined on 4
# connections, then abandoned), after the TTL and a sweep (the first one made
# must answer 404 by then), and the same for a second wave: the TTL bounds
# memory if the second wave ends where the first did.
#
# ROUTES=1 adds three requests to every round, to break down what an act
# costs beyond /health: GET /v1/model (a larger answer), POST /health with the
# act's body (a POST with a body and a JSON answer: 405), GET
# /v1/episodes/{id} (the id in the path, the store, a JSON answer); the
# report then gives each one's server CPU per request beyond /health's, the
# median of the rounds' differences.
#
# Results: target/bench-serve/results.md (and the raw wrk output beside it).
# Exit status: 0 when measured (the target is reported, not enforced; set
# STRICT=1 to exit 1 when it is missed). Knobs: ROUNDS MAX_ROUNDS DURATION CONNS
# SERVER_CPU CLIENT_CPU NICE EPISODES TTL BFTQ_BIN ROUTES.
#
# The Python parts are beside this script, each called with its arguments:
# episode_act_lua.py (the 1024 episodes and wrk's script for them),
# create_episodes.py (a memory wave), throughput_report.py (the tables), and
# the arithmetic of kib_to_mib.py, sweep_interval.py, sweep_wait.py,
# elapsed.py and shorter_than.py.
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$PWD
HERE=$ROOT/benches/serve
OUT=$ROOT/target/bench-serve
mkdir -p "$OUT"

ROUNDS=${ROUNDS:-5}
MAX_ROUNDS=${MAX_ROUNDS:-$((ROUNDS * 3))}
DURATION=${DURATION:-8}
CONNS=${CONNS:-64}
# A negative NICE (e.g. -10) gives the server and wrk priority over other
# work on the machine, which then waits while they run.
NICE=${NICE:-0}
SERVER_CPU=${SERVER_CPU:-0}
CLIENT_CPU=${CLIENT_CPU:-1}
EPISODES=${EPISODES:-100000}
TTL=${TTL:-10}
BODY_ACT='{"state": [0, 0], "budget": 0.2}'
BODY_EPISODE_ACT='{"state": [0, 0]}'

step() { printf '\n==> %s\n' "$*"; }
fail() {
    printf 'benches/serve/run.sh: FAILED: %s\n' "$*" >&2
    exit 1
}

SERVER_PID=
stop_server() {
    if [[ -n $SERVER_PID ]]; then
        kill "$SERVER_PID" 2>/dev/null || true
        wait "$SERVER_PID" 2>/dev/null || true
        SERVER_PID=
    fi
}
trap stop_server EXIT

# --- tools and binary ----------------------------------------------------------
if ! command -v wrk >/dev/null; then
    echo "apt-get install wrk"
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq wrk >/dev/null 2>&1 ||
        { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq wrk >/dev/null; } ||
        fail "apt-get install wrk"
fi
for tool in taskset python3 curl; do
    command -v "$tool" >/dev/null || fail "$tool is needed"
done
if [[ -z ${BFTQ_BIN:-} ]]; then
    cargo build --release --locked --bin bftq
    BFTQ_BIN=$ROOT/target/release/bftq
fi
[[ -x $BFTQ_BIN ]] || fail "no binary at $BFTQ_BIN"
(($(nproc) >= 2)) || echo "warning: $(nproc) CPU: server and client share it"

# Starts `bftq serve` on a free port pinned to SERVER_CPU, one worker, with
# the extra flags given; sets SERVER_PID and URL.
start_server() {
    local log=$1
    shift
    # Emptied here, not by the redirection below: that happens in the
    # background process, maybe after the first look at the file.
    : >"$log"
    : >"$log.err"
    nice -n "$NICE" taskset -c "$SERVER_CPU" "$BFTQ_BIN" serve --addr 127.0.0.1:0 --workers 1 "$@" >"$log" 2>"$log.err" &
    SERVER_PID=$!
    for _ in $(seq 1 100); do
        if [[ -s $log ]]; then
            break
        fi
        kill -0 "$SERVER_PID" 2>/dev/null || fail "the server did not start: $(cat "$log.err")"
        sleep 0.1
    done
    local line
    line=$(head -1 "$log")
    [[ $line == "listening on http://"* ]] || fail "unexpected first line: $line"
    URL=${line#listening on }
    URL=${URL%% *}
    echo "$line (pid $SERVER_PID)"
    for _ in $(seq 1 20); do
        curl -fsS -m 2 "$URL/health" >/dev/null 2>&1 && return 0
        sleep 0.1
    done
    fail "GET $URL/health: no answer (stdout: $(cat "$log"); stderr: $(cat "$log.err"))"
}

# bftq_live_episodes from GET /metrics, or "?" (a server without it).
live_episodes() {
    curl -fsS -m 5 "$URL/metrics" 2>/dev/null | awk '/^bftq_live_episodes[ {]/ {v = $NF} END {print (v == "" ? "?" : v)}'
}
rss_kib() { awk '/^VmRSS:/ {print $2}' "/proc/$SERVER_PID/status"; }
hwm_kib() { awk '/^VmHWM:/ {print $2}' "/proc/$SERVER_PID/status"; }
mib() { python3 "$HERE/kib_to_mib.py" "$1"; }

{
    echo "machine: $(nproc) CPUs, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')"
    echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg); server and wrk at nice $NICE"
    echo "binary: $BFTQ_BIN ($("$BFTQ_BIN" --version), $(file -b "$BFTQ_BIN" 2>/dev/null | cut -d, -f1-2 || echo '?'))"
    echo "wrk: $(wrk -v 2>&1 | head -1 | cut -d' ' -f1-2)"
} | tee "$OUT/machine.txt"

# --- throughput ----------------------------------------------------------------
step "throughput: server on CPU $SERVER_CPU (--workers 1), wrk on CPU $CLIENT_CPU, $CONNS connections, $ROUNDS x ${DURATION} s"
start_server "$OUT/server.log"

# Every run's script ends with done(), which writes wrk's whole latency
# histogram (value in µs, count) to $WRK_HIST, so that the report can also
# give the latencies the requests really had (see below).
cat >"$OUT/done.lua" <<'EOF'
done = function(summary, latency, requests)
  local f = assert(io.open(os.getenv("WRK_HIST"), "w"))
  f:write(string.format("%d %d %d\n", summary.duration, summary.requests, tonumber(os.getenv("WRK_CONNS"))))
  for i = 1, #latency do
    local value, count = latency(i)
    f:write(string.format("%d %d\n", value, count))
  end
  f:close()
end
EOF
cp "$OUT/done.lua" "$OUT/health.lua"
cat - "$OUT/done.lua" >"$OUT/act.lua" <<EOF
wrk.method = "POST"
wrk.body = '$BODY_ACT'
wrk.headers["Content-Type"] = "application/json"
EOF

# 1024 episodes, made with one keep-alive connection; wrk takes them in turn.
taskset -c "$CLIENT_CPU" python3 "$HERE/episode_act_lua.py" "$URL" 1024 "$OUT/episode-act.lua" "$BODY_EPISODE_ACT" ||
    fail "creating the episodes"
cat "$OUT/done.lua" >>"$OUT/episode-act.lua"
cat - "$OUT/done.lua" >"$OUT/post-health.lua" <<EOF
wrk.method = "POST"
wrk.body = '$BODY_EPISODE_ACT'
wrk.headers["Content-Type"] = "application/json"
EOF
EPISODE_ID=$(awk -F'"' '/^  "/ {print $2; exit}' "$OUT/episode-act.lua")
[[ -n $EPISODE_ID ]] || fail "no episode id in $OUT/episode-act.lua"

# $1 name, $2 duration, then wrk's arguments after the URL's path. Beside
# wrk's output, $OUT/$name.sched gets what the machine did to the run:
# - the server's CPU time (utime + stime, clock ticks): CPU per request is
#   the figure that other load on the machine moves least;
# - how long the server's threads were runnable but waiting for a CPU
#   (/proc/PID/task/*/schedstat, ns): other processes on its CPU;
# - the steal time of the two CPUs (/proc/stat, ticks): the hypervisor.
sched_now() {
    local cpu wait steal
    cpu=$(awk '{print $14 + $15}' "/proc/$SERVER_PID/stat")
    wait=$(cat /proc/"$SERVER_PID"/task/*/schedstat | awk '{s += $2} END {printf "%.0f", s}')
    steal=$(awk -v a="cpu$SERVER_CPU" -v b="cpu$CLIENT_CPU" '$1 == a || $1 == b {s += $9} END {printf "%.0f", s}' /proc/stat)
    echo "$cpu $wait $steal"
}
run_wrk() {
    local name=$1 duration=$2 path=$3 before allowed='Non-2xx|'
    shift 3
    # POST /health is measured for its 405.
    [[ $name == *post-health ]] && allowed=''
    before=$(sched_now)
    WRK_HIST=$OUT/$name.hist WRK_CONNS=$CONNS nice -n "$NICE" taskset -c "$CLIENT_CPU" wrk -t1 -c"$CONNS" -d"${duration}s" --latency "$@" "$URL$path" >"$OUT/$name.txt" 2>&1 ||
        fail "wrk $name: $(cat "$OUT/$name.txt")"
    if grep -qE "${allowed}Socket errors" "$OUT/$name.txt"; then
        cat "$OUT/$name.txt"
        fail "wrk $name: errors or non-2xx answers"
    fi
    echo "$before $(sched_now) $(getconf CLK_TCK)" >"$OUT/$name.sched"
}

declare -A PATHS=([health]=/health [act]=/v1/act [episode-act]=/v1/episodes
    [model]=/v1/model [post-health]=/health [get-episode]=/v1/episodes/$EPISODE_ID)
declare -A ARGS=([health]="-s $OUT/health.lua" [act]="-s $OUT/act.lua" [episode-act]="-s $OUT/episode-act.lua"
    [model]="-s $OUT/health.lua" [post-health]="-s $OUT/post-health.lua" [get-episode]="-s $OUT/health.lua")
ENDPOINTS=(health act episode-act)
if [[ -n ${ROUTES:-} ]]; then
    ENDPOINTS+=(model post-health get-episode)
fi

echo "warm-up: 2 s each"
for e in "${ENDPOINTS[@]}"; do
    # shellcheck disable=SC2086 # ARGS holds words
    run_wrk "warmup-$e" 2 "${PATHS[$e]}" ${ARGS[$e]}
done
# A round is quiet when the server waited for its CPU (another process had
# it) less than 2% of each of its runs. Rounds go on until ROUNDS quiet ones,
# or MAX_ROUNDS in all; the tables take the quiet ones (all, if too few).
: >"$OUT/rounds"
quiet=0
r=0
while ((quiet < ROUNDS && r < MAX_ROUNDS)); do
    r=$((r + 1))
    for e in "${ENDPOINTS[@]}"; do
        # shellcheck disable=SC2086
        run_wrk "round$r-$e" "$DURATION" "${PATHS[$e]}" ${ARGS[$e]}
    done
    verdict=quiet
    for e in "${ENDPOINTS[@]}"; do
        read -r _ w0 _ _ w1 _ _ <"$OUT/round$r-$e.sched"
        (((w1 - w0) / 1000000 < DURATION * 20)) || verdict=busy
    done
    [[ $verdict == quiet ]] && quiet=$((quiet + 1))
    echo "$r $verdict" >>"$OUT/rounds"
    printf 'round %s (%s):' "$r" "$verdict"
    for e in "${ENDPOINTS[@]}"; do
        printf ' %s %s req/s;' "$e" "$(awk '/^Requests\/sec/ {printf "%.0f", $2}' "$OUT/round$r-$e.txt")"
    done
    echo
done
idle_after=$(rss_kib)
stop_server

# --- memory ----------------------------------------------------------------------
step "memory: --episode-ttl $TTL, $EPISODES episodes created and abandoned, twice"
start_server "$OUT/server-memory.log" --episode-ttl "$TTL" --max-episodes $((EPISODES * 2))
sleep 1
mem_idle=$(rss_kib)
mem_live=$(live_episodes)
# Sweeps run every TTL/10 (1 s to 30 s): wait for the TTL, one sweep and 1 s.
sweep=$(python3 "$HERE/sweep_interval.py" "$TTL")
declare -a MEM_ROWS=()
for wave in 1 2; do
    t0=$(date +%s.%N)
    taskset -c "$CLIENT_CPU" python3 "$HERE/create_episodes.py" "$URL" "$EPISODES" "$OUT/wave$wave-first-id" ||
        fail "creating $EPISODES episodes"
    made_in=$(python3 "$HERE/elapsed.py" "$t0" "$(date +%s.%N)")
    after_create=$(rss_kib)
    python3 "$HERE/shorter_than.py" "$made_in" "$TTL" ||
        echo "warning: making them took longer than the TTL: some had expired before the last was made"
    live_create=$(live_episodes)
    echo "wave $wave: $EPISODES episodes made in $made_in s (client on CPU $CLIENT_CPU): VmRSS $(mib "$after_create") MiB, live episodes $live_create"
    first_id=$(cat "$OUT/wave$wave-first-id")
    wait_s=$(python3 "$HERE/sweep_wait.py" "$TTL" "$sweep")
    sleep "$wait_s"
    after_sweep=$(rss_kib)
    live_sweep=$(live_episodes)
    code=$(curl -s -o /dev/null -w '%{http_code}' "$URL/v1/episodes/$first_id")
    echo "wave $wave: after ${wait_s} s (TTL $TTL s + a sweep): VmRSS $(mib "$after_sweep") MiB, live episodes $live_sweep; its first episode answers $code"
    [[ $code == 404 ]] || fail "an abandoned episode is still there after its TTL (GET answered $code)"
    MEM_ROWS+=("| wave $wave: right after $EPISODES episodes created | $(mib "$after_create") | $live_create |")
    MEM_ROWS+=("| wave $wave: after the TTL and a sweep (the first one made answers 404) | $(mib "$after_sweep") | $live_sweep |")
done
mem_hwm=$(hwm_kib)
stop_server

# --- report ------------------------------------------------------------------------
step "results"
python3 "$HERE/throughput_report.py" "$OUT" "$ROUNDS" "$DURATION" "$CONNS" "${ROUTES:-}" >"$OUT/throughput.md"
{
    echo
    echo "Memory (VmRSS of the server, --episode-ttl $TTL, --workers 1):"
    echo
    echo "| when | VmRSS (MiB) | live episodes (/metrics) |"
    echo "|---|---:|---:|"
    echo "| idle, just started | $(mib "$mem_idle") | $mem_live |"
    printf '%s\n' "${MEM_ROWS[@]}"
    echo "| peak (VmHWM) | $(mib "$mem_hwm") | |"
    echo
    echo "(The throughput server, after its runs on 1024 episodes: $(mib "$idle_after") MiB.)"
} >"$OUT/memory.md"
cat "$OUT/machine.txt" "$OUT/throughput.md" "$OUT/memory.md" | tee "$OUT/results.md"
echo
echo "raw wrk output and these tables: $OUT/"
if [[ -n ${STRICT:-} && $(cat "$OUT/target") != met ]]; then
    exit 1
fi
