#!/usr/bin/env bash
# The episode act on a server with three models loaded against one with
# one, in the same run (a measurement, not a test: CI does not run it).
#
#   bash benches/serve/models.sh                 5 rounds of 8 s per server
#   ROUNDS=2 DURATION=3 bash benches/serve/models.sh    a quick look
#   BFTQ_BIN=/path/to/bftq bash benches/serve/models.sh
#
# Two `bftq serve --workers 1` on CPU 0, memory store: one with the default
# model (models/paper-5x5.bftq), one with it active and two more models
# loaded beside it (trained here from `bftq generate` batches of the
# built-in world, other seeds). Each has 1024 episodes made beforehand (all
# on the default model), taken in turn by POST /v1/episodes/{id}/act with
# state [0, 0] by wrk on CPU 1; every round runs both, one after the other,
# after a 2 s warm-up of each. The table gives the medians over the rounds
# of req/s and of wrk's p50/p99, and the three/one ratio of each round's
# req/s, then its median. Target: no slower beyond noise.
#
# Results: target/bench-serve/models.md (and the raw wrk output beside it).
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
cd "$ROOT"
ROUNDS=${ROUNDS:-5}
DURATION=${DURATION:-8}
CONNS=${CONNS:-64}
OUT=$ROOT/target/bench-serve/models
mkdir -p "$OUT"
fail() {
    printf 'benches/serve/models.sh: FAILED: %s\n' "$*" >&2
    exit 1
}
for tool in wrk taskset python3 curl; do
    command -v "$tool" >/dev/null || fail "$tool is needed (apt-get install wrk)"
done
if [[ -z ${BFTQ_BIN:-} ]]; then
    cargo build --release --locked --quiet
    BFTQ_BIN=$ROOT/target/release/bftq
fi
for seed in 2 3; do
    if [[ ! -s $OUT/m$seed.bftq ]]; then
        "$BFTQ_BIN" generate --transitions 15000 --seed "$seed" --out "$OUT/b$seed.csv"
        "$BFTQ_BIN" train --data "$OUT/b$seed.csv" --out "$OUT/m$seed.bftq" --seed "$seed" --quiet \
            --action-names move_right,move_bottom,dont_move
    fi
done
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap cleanup EXIT
port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }

declare -A URL
for setup in one three; do
    p=$(port)
    flags=(--model "$ROOT/models/paper-5x5.bftq")
    [[ $setup == three ]] && flags+=(--model "$OUT/m2.bftq" --model "$OUT/m3.bftq")
    taskset -c 0 "$BFTQ_BIN" serve --addr "127.0.0.1:$p" --workers 1 "${flags[@]}" >"$OUT/server-$setup.log" 2>&1 &
    pids+=($!)
    URL[$setup]=http://127.0.0.1:$p
    for _ in $(seq 1 100); do curl -fsS -m 1 "${URL[$setup]}/ready" >/dev/null 2>&1 && break; sleep 0.1; done
    curl -fsS -m 1 "${URL[$setup]}/ready" >/dev/null || fail "the $setup server did not start: $(cat "$OUT/server-$setup.log")"
    loaded=$(curl -fsS "${URL[$setup]}/v1/model" | python3 -c 'import json, sys; print(len(json.load(sys.stdin)["models"]))')
    printf '%s: %s model(s) loaded\n' "$setup" "$loaded"
    taskset -c 1 python3 "$HERE/episode_act_lua.py" "${URL[$setup]}" 1024 "$OUT/$setup.lua" '{"state": [0, 0]}' >/dev/null
done

run() { # setup, name, seconds
    taskset -c 1 wrk -t1 -c"$CONNS" -d"${3}s" --latency -s "$OUT/$1.lua" "${URL[$1]}/v1/episodes" >"$OUT/$2.txt" 2>&1
    if grep -qE "Non-2xx|Socket errors" "$OUT/$2.txt"; then cat "$OUT/$2.txt"; fail "wrk $2: errors"; fi
}
for setup in one three; do run "$setup" "warmup-$setup" 2; done
for r in $(seq 1 "$ROUNDS"); do
    for setup in one three; do run "$setup" "round$r-$setup" "$DURATION"; done
    printf 'round %s: one model %s req/s, three models %s req/s\n' "$r" \
        "$(awk '/^Requests\/sec/ {printf "%.0f", $2}' "$OUT/round$r-one.txt")" \
        "$(awk '/^Requests\/sec/ {printf "%.0f", $2}' "$OUT/round$r-three.txt")"
done
python3 - "$OUT" "$ROUNDS" "$DURATION" "$CONNS" >"$OUT/../models.md" <<'PY'
import re, statistics, sys
out, rounds, duration, conns = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
def read(name):
    text = open(f"{out}/{name}.txt").read()
    rps = float(re.search(r"Requests/sec:\s+([\d.]+)", text).group(1))
    def pct(p):
        v, unit = re.search(rf"^\s+{p}%\s+([\d.]+)(us|ms|s)", text, re.M).groups()
        return float(v) * {"us": 1e-3, "ms": 1.0, "s": 1e3}[unit]
    return rps, pct(50), pct(99)
rows = {s: [read(f"round{r}-{s}") for r in range(1, rounds + 1)] for s in ("one", "three")}
ratios = [rows["three"][r][0] / rows["one"][r][0] for r in range(rounds)]
print(f"POST /v1/episodes/{{id}}/act, {conns} connections, {rounds} rounds of {duration} s, medians:\n")
print("| models loaded | req/s | p50 | p99 |")
print("|---|---:|---:|---:|")
for s in ("one", "three"):
    med = [statistics.median(x[i] for x in rows[s]) for i in range(3)]
    print(f"| {s} | {med[0]:,.0f} | {med[1]:.2f} ms | {med[2]:.2f} ms |")
print(f"\nthree/one throughput: median {statistics.median(ratios):.1%} (rounds: {', '.join(f'{x:.1%}' for x in ratios)})")
PY
cat "$OUT/../models.md"
