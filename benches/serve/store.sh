#!/usr/bin/env bash
# The episode act with the Redis store against the memory store, in the
# same run (a measurement, not a test: CI does not run it).
#
#   bash benches/serve/store.sh                5 rounds of 8 s per store
#   ROUNDS=2 DURATION=3 bash benches/serve/store.sh    a quick look
#   BFTQ_BIN=/path/to/bftq bash benches/serve/store.sh
#
# Two `bftq serve --workers 1` on CPU 0, one with --store memory, one with
# --store redis:// to a redis-server (Debian's, no persistence) on CPU 1
# beside wrk (a 2-core machine has no third CPU: Redis and the load share
# one; Redis at nice REDIS_NICE, default -10, so that the load generator
# does not starve it). Each has 1024 episodes made beforehand, taken in turn by
# POST /v1/episodes/{id}/act with state [0, 0]; every round runs both, one
# after the other, after a 2 s warm-up of each. The table gives the medians
# over the rounds of req/s and of wrk's p50/p99, and the redis/memory ratio
# of each round's req/s, then its median. Target: the Redis store at >= 50%
# of the memory store's throughput, p99 under 5 ms.
#
# Results: target/bench-serve/store.md (and the raw wrk output beside it).
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
cd "$ROOT"
ROUNDS=${ROUNDS:-5}
DURATION=${DURATION:-8}
CONNS=${CONNS:-64}
# Redis shares its CPU with wrk (a 2-core machine has no third): it runs
# at a higher priority, as it would on a core of its own.
REDIS_NICE=${REDIS_NICE:--10}
OUT=$ROOT/target/bench-serve/store
mkdir -p "$OUT"
fail() {
    printf 'benches/serve/store.sh: FAILED: %s\n' "$*" >&2
    exit 1
}
for tool in wrk redis-server taskset python3 curl; do
    command -v "$tool" >/dev/null || fail "$tool is needed (apt-get install wrk redis-server)"
done
if [[ -z ${BFTQ_BIN:-} ]]; then
    cargo build --release --locked --quiet
    BFTQ_BIN=$ROOT/target/release/bftq
fi
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap cleanup EXIT
port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }

rp=$(port)
nice -n "$REDIS_NICE" taskset -c 1 redis-server --port "$rp" --bind 127.0.0.1 --save '' --appendonly no >"$OUT/redis.log" 2>&1 &
pids+=($!)
for _ in $(seq 1 100); do redis-cli -p "$rp" ping >/dev/null 2>&1 && break; sleep 0.1; done

declare -A URL
for store in memory redis; do
    p=$(port)
    flag=memory
    [[ $store == redis ]] && flag=redis://127.0.0.1:$rp
    taskset -c 0 "$BFTQ_BIN" serve --addr "127.0.0.1:$p" --workers 1 --store "$flag" >"$OUT/server-$store.log" 2>&1 &
    pids+=($!)
    URL[$store]=http://127.0.0.1:$p
    for _ in $(seq 1 100); do curl -fsS -m 1 "${URL[$store]}/ready" >/dev/null 2>&1 && break; sleep 0.1; done
    curl -fsS -m 1 "${URL[$store]}/ready" >/dev/null || fail "the $store server did not start: $(cat "$OUT/server-$store.log")"
    taskset -c 1 python3 "$HERE/episode_act_lua.py" "${URL[$store]}" 1024 "$OUT/$store.lua" '{"state": [0, 0]}' >/dev/null
done

run() { # store, name, seconds
    taskset -c 1 wrk -t1 -c"$CONNS" -d"${3}s" --latency -s "$OUT/$1.lua" "${URL[$1]}/v1/episodes" >"$OUT/$2.txt" 2>&1
    if grep -qE "Non-2xx|Socket errors" "$OUT/$2.txt"; then cat "$OUT/$2.txt"; fail "wrk $2: errors"; fi
}
for store in memory redis; do run "$store" "warmup-$store" 2; done
for r in $(seq 1 "$ROUNDS"); do
    for store in memory redis; do run "$store" "round$r-$store" "$DURATION"; done
    printf 'round %s: memory %s req/s, redis %s req/s\n' "$r" \
        "$(awk '/^Requests\/sec/ {printf "%.0f", $2}' "$OUT/round$r-memory.txt")" \
        "$(awk '/^Requests\/sec/ {printf "%.0f", $2}' "$OUT/round$r-redis.txt")"
done
python3 - "$OUT" "$ROUNDS" "$DURATION" "$CONNS" >"$OUT/../store.md" <<'PY'
import re, statistics, sys
out, rounds, duration, conns = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
def read(name):
    text = open(f"{out}/{name}.txt").read()
    rps = float(re.search(r"Requests/sec:\s+([\d.]+)", text).group(1))
    def pct(p):
        v, unit = re.search(rf"^\s+{p}%\s+([\d.]+)(us|ms|s)", text, re.M).groups()
        return float(v) * {"us": 1e-3, "ms": 1.0, "s": 1e3}[unit]
    return rps, pct(50), pct(99)
rows = {s: [read(f"round{r}-{s}") for r in range(1, rounds + 1)] for s in ("memory", "redis")}
ratio = statistics.median(rows["redis"][r][0] / rows["memory"][r][0] for r in range(rounds))
print(f"POST /v1/episodes/{{id}}/act, {conns} connections, {rounds} rounds of {duration} s, medians:\n")
print("| store | req/s | p50 | p99 |")
print("|---|---:|---:|---:|")
for s in ("memory", "redis"):
    med = [statistics.median(x[i] for x in rows[s]) for i in range(3)]
    print(f"| {s} | {med[0]:,.0f} | {med[1]:.2f} ms | {med[2]:.2f} ms |")
print(f"\nredis/memory throughput (median of the rounds' ratios): {ratio:.0%}")
PY
cat "$OUT/../store.md"
