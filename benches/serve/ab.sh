#!/usr/bin/env bash
# The episode act on two `bftq serve` setups, A and B, in the same run: the
# harness of models.sh and decision_log.sh (a measurement, not a test).
#
#   bash benches/serve/ab.sh NAME LABEL_A "FLAGS_A" LABEL_B "FLAGS_B"
#   ROUNDS=2 DURATION=3 ...    a quick look (default 5 rounds of 8 s)
#   BFTQ_BIN=/path/to/bftq ... another build
#
# Both servers run with --workers 1 on CPU 0, wrk on CPU 1 (64 connections).
# Each has 1024 episodes made beforehand, taken in turn by POST
# /v1/episodes/{id}/act with state [0, 0]; every round runs both, one after
# the other, after a 2 s warm-up of each. Then each server's /metrics is
# saved and the server stopped by SIGTERM (and waited for). The table gives
# the medians over the rounds of req/s and of wrk's p50/p99, and the B/A
# ratio of each round's req/s, then its median.
#
# Results: target/bench-serve/NAME.md; raw output, metrics and server logs
# in target/bench-serve/NAME/.
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
cd "$ROOT"
NAME=$1
LABELS=("$2" "$4")
declare -A FLAGS=(["$2"]=$3 ["$4"]=$5)
ROUNDS=${ROUNDS:-5}
DURATION=${DURATION:-8}
CONNS=${CONNS:-64}
OUT=${OUT:-$ROOT/target/bench-serve/$NAME}
mkdir -p "$OUT"
fail() {
    printf 'benches/serve/%s: FAILED: %s\n' "$NAME" "$*" >&2
    exit 1
}
for tool in wrk taskset python3 curl; do
    command -v "$tool" >/dev/null || fail "$tool is needed (apt-get install wrk)"
done
if [[ -z ${BFTQ_BIN:-} ]]; then
    cargo build --release --locked --quiet
    BFTQ_BIN=$ROOT/target/release/bftq
fi
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap cleanup EXIT
port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }

declare -A URL PID
for setup in "${LABELS[@]}"; do
    p=$(port)
    # shellcheck disable=SC2086 # the flags are words
    taskset -c 0 "$BFTQ_BIN" serve --addr "127.0.0.1:$p" --workers 1 ${FLAGS[$setup]} >"$OUT/server-$setup.log" 2>&1 &
    pids+=($!)
    PID[$setup]=$!
    URL[$setup]=http://127.0.0.1:$p
    for _ in $(seq 1 100); do curl -fsS -m 1 "${URL[$setup]}/ready" >/dev/null 2>&1 && break; sleep 0.1; done
    curl -fsS -m 1 "${URL[$setup]}/ready" >/dev/null || fail "the $setup server did not start: $(cat "$OUT/server-$setup.log")"
    taskset -c 1 python3 "$HERE/episode_act_lua.py" "${URL[$setup]}" 1024 "$OUT/$setup.lua" '{"state": [0, 0]}' >/dev/null
done

run() { # setup, name, seconds
    taskset -c 1 wrk -t1 -c"$CONNS" -d"${3}s" --latency -s "$OUT/$1.lua" "${URL[$1]}/v1/episodes" >"$OUT/$2.txt" 2>&1
    if grep -qE "Non-2xx|Socket errors" "$OUT/$2.txt"; then cat "$OUT/$2.txt"; fail "wrk $2: errors"; fi
}
for setup in "${LABELS[@]}"; do run "$setup" "warmup-$setup" 2; done
for r in $(seq 1 "$ROUNDS"); do
    line="round $r:"
    for setup in "${LABELS[@]}"; do
        run "$setup" "round$r-$setup" "$DURATION"
        line+=" $setup $(awk '/^Requests\/sec/ {printf "%.0f", $2}' "$OUT/round$r-$setup.txt") req/s"
    done
    echo "$line"
done
for setup in "${LABELS[@]}"; do
    curl -fsS "${URL[$setup]}/metrics" >"$OUT/metrics-$setup.txt"
    # CPU seconds per thread (utime + stime), for what a thread costs.
    for t in /proc/"${PID[$setup]}"/task/*; do
        printf '%s %s\n' "$(tr ' ' _ <"$t/comm")" "$(awk -v hz="$(getconf CLK_TCK)" '{print ($14 + $15) / hz}' "$t/stat")"
    done >"$OUT/threads-$setup.txt"
    kill -TERM "${PID[$setup]}"
    wait "${PID[$setup]}" || fail "the $setup server did not stop cleanly: $(tail -3 "$OUT/server-$setup.log")"
done
pids=()
python3 - "$OUT" "$ROUNDS" "$DURATION" "$CONNS" "${LABELS[@]}" >"$OUT/../$NAME.md" <<'PY'
import re, statistics, sys
out, rounds, duration, conns, a, b = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4], sys.argv[5], sys.argv[6]
def read(name):
    text = open(f"{out}/{name}.txt").read()
    rps = float(re.search(r"Requests/sec:\s+([\d.]+)", text).group(1))
    def pct(p):
        v, unit = re.search(rf"^\s+{p}%\s+([\d.]+)(us|ms|s)", text, re.M).groups()
        return float(v) * {"us": 1e-3, "ms": 1.0, "s": 1e3}[unit]
    return rps, pct(50), pct(99)
rows = {s: [read(f"round{r}-{s}") for r in range(1, rounds + 1)] for s in (a, b)}
ratios = [rows[b][r][0] / rows[a][r][0] for r in range(rounds)]
print(f"POST /v1/episodes/{{id}}/act, {conns} connections, {rounds} rounds of {duration} s, medians:\n")
print("| setup | req/s | p50 | p99 |")
print("|---|---:|---:|---:|")
for s in (a, b):
    med = [statistics.median(x[i] for x in rows[s]) for i in range(3)]
    print(f"| {s} | {med[0]:,.0f} | {med[1]:.2f} ms | {med[2]:.2f} ms |")
print(f"\n{b}/{a} throughput: median {statistics.median(ratios):.1%} (rounds: {', '.join(f'{x:.1%}' for x in ratios)})")
PY
cat "$OUT/../$NAME.md"
