#!/usr/bin/env bash
# docker/compose.yaml's `replicas` profile without containers (no image can
# be pulled here): Debian's redis-server and haproxy (2.6) with
# docker/haproxy.cfg, its two server addresses and its port mapped to
# loopback, in front of two release `bftq serve --store redis://...`; then
# .ci/replicas.py plays episodes through the balancer and kills a replica
# half way. Run by .ci/run after the release build.
set -euo pipefail
cd "$(dirname "$0")/.."
BFTQ=${BFTQ_BIN:-target/release/bftq}
for tool in redis-server haproxy; do
  command -v "$tool" > /dev/null || { apt-get update -qq && apt-get install -y -qq redis-server haproxy > /dev/null; }
done
work=$(mktemp -d)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT
port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
rp=$(port); p1=$(port); p2=$(port); pl=$(port)

redis-server --port "$rp" --bind 127.0.0.1 --save '' --appendonly no > "$work/redis.log" 2>&1 &
pids+=($!)
for _ in $(seq 1 100); do redis-cli -p "$rp" ping > /dev/null 2>&1 && break; sleep 0.1; done

for p in "$p1" "$p2"; do
  "$BFTQ" serve --addr "127.0.0.1:$p" --workers 1 --store "redis://127.0.0.1:$rp" > "$work/bftq-$p.log" 2>&1 &
  pids+=($!)
done
pid1=${pids[1]}

sed -e "s/bftq-1:8080/127.0.0.1:$p1/" -e "s/bftq-2:8080/127.0.0.1:$p2/" -e "s/\*:8080/127.0.0.1:$pl/" \
  docker/haproxy.cfg > "$work/haproxy.cfg"
haproxy -c -f "$work/haproxy.cfg" > /dev/null
haproxy -db -f "$work/haproxy.cfg" > "$work/haproxy.log" 2>&1 &
pids+=($!)

python3 .ci/replicas.py "http://127.0.0.1:$pl" "http://127.0.0.1:$p1" "http://127.0.0.1:$p2" "$pid1" ||
  { tail -n 20 "$work"/*.log; exit 1; }
echo "replicas behind haproxy: ok"
