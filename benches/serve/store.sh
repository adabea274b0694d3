#!/usr/bin/env bash
# The episode act with the Redis store against the memory store, in the
# same run (a measurement, not a test: CI does not run it).
#
#   bash benches/serve/store.sh                5 rounds of 8 s per store
#   ROUNDS=2 DURATION=3 bash benches/serve/store.sh    a quick look
#   BFTQ_BIN=/path/to/bftq bash benches/serve/store.sh
#
# The harness is ab.sh: two `bftq serve --workers 1` on CPU 0, one with
# --store memory, one with --store redis:// to a redis-server (Debian's, no
# persistence) on CPU 1 beside wrk (a 2-core machine has no third CPU:
# Redis and the load share one; Redis at nice REDIS_NICE, default -10, so
# that the load generator does not starve it). Target: the Redis store at
# >= 50% of the memory store's throughput, p99 under 5 ms.
#
# Results: target/bench-serve/store.md.
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
REDIS_NICE=${REDIS_NICE:--10}
OUT=$ROOT/target/bench-serve/store
mkdir -p "$OUT"
command -v redis-server >/dev/null || { echo "benches/serve/store.sh: redis-server is needed (apt-get install redis-server)" >&2; exit 1; }
rp=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
nice -n "$REDIS_NICE" taskset -c 1 redis-server --port "$rp" --bind 127.0.0.1 --save '' --appendonly no >"$OUT/redis.log" 2>&1 &
redis=$!
trap 'kill "$redis" 2>/dev/null || true' EXIT
for _ in $(seq 1 100); do redis-cli -p "$rp" ping >/dev/null 2>&1 && break; sleep 0.1; done
bash "$HERE/ab.sh" store memory "--store memory" redis "--store redis://127.0.0.1:$rp"
