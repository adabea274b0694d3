#!/usr/bin/env bash
# Load benchmark of `bftq serve` (a measurement, not a test: CI does not run
# it). The server runs on one worker pinned to CPU 0, wrk on CPU 1, 64
# connections on loopback; every endpoint is measured against the same server
# in the same run, so that their ratio means something on a noisy machine.
#
#   bash .ci/bench-serve.sh                 5 rounds of 8 s per endpoint, then memory
#   ROUNDS=1 DURATION=3 bash .ci/bench-serve.sh     a quick look
#   BFTQ_BIN=/path/to/bftq bash .ci/bench-serve.sh  another binary (default:
#                                           cargo build --release, target/release/bftq)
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
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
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
    printf 'bench-serve.sh: FAILED: %s\n' "$*" >&2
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
mib() { python3 -c "import sys; print(f'{int(sys.argv[1]) / 1024:.1f}')" "$1"; }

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
taskset -c "$CLIENT_CPU" python3 - "$URL" 1024 "$OUT/episode-act.lua" "$BODY_EPISODE_ACT" <<'EOF' || fail "creating the episodes"
import http.client, json, sys, urllib.parse
url, n, out, body = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
u = urllib.parse.urlsplit(url)
c = http.client.HTTPConnection(u.hostname, u.port, timeout=10)
ids = []
for _ in range(n):
    c.request("POST", "/v1/episodes", body='{"budget": 0.2}', headers={"Content-Type": "application/json"})
    r = c.getresponse()
    answer = r.read()
    if r.status != 201:
        sys.exit(f"POST /v1/episodes answered {r.status}: {answer!r}")
    ids.append(json.loads(answer)["episode_id"])
with open(out, "w") as f:
    f.write("local ids = {\n" + "".join(f'  "{i}",\n' for i in ids) + "}\n")
    # Every request is formatted once, up front: formatting one per call
    # costs wrk more than the server's answer and would measure the client.
    f.write(f"""local body = '{body}'
local headers = {{["Content-Type"] = "application/json"}}
local requests = {{}}
local i = 0
init = function()
  for k, id in ipairs(ids) do
    requests[k] = wrk.format("POST", "/v1/episodes/" .. id .. "/act", headers, body)
  end
end
request = function()
  i = i % #requests + 1
  return requests[i]
end
""")
print(f"{len(ids)} episodes made")
EOF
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
sweep=$(python3 -c "import sys; t=int(sys.argv[1]); print(min(max(t / 10, 1), 30))" "$TTL")
declare -a MEM_ROWS=()
for wave in 1 2; do
    t0=$(date +%s.%N)
    taskset -c "$CLIENT_CPU" python3 - "$URL" "$EPISODES" "$OUT/wave$wave-first-id" <<'EOF' || fail "creating $EPISODES episodes"
# POST /v1/episodes n times, pipelined (HTTP/1.1) on 4 connections in
# batches of 256 each, every answer checked to be a 201.
import socket, sys, urllib.parse
url, n, first_out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
u = urllib.parse.urlsplit(url)
body = b'{"budget": 0.2}'
req = (b"POST /v1/episodes HTTP/1.1\r\nHost: bench\r\nContent-Type: application/json\r\n"
       b"Content-Length: %d\r\n\r\n" % len(body)) + body
conns = [socket.create_connection((u.hostname, u.port), timeout=30) for _ in range(4)]
left, first, batch = n, None, 256
while left:
    sent = []
    for c in conns:
        k = min(batch, left)
        if k:
            c.sendall(req * k)
            sent.append((c, k))
            left -= k
    for c, k in sent:
        buf = b""
        while buf.count(b"HTTP/1.1 ") < k or not buf.endswith(b"}"):
            chunk = c.recv(1 << 20)
            if not chunk:
                sys.exit("the server closed the connection")
            buf += chunk
        if buf.count(b"HTTP/1.1 201 ") != k:
            sys.exit("POST /v1/episodes: not all 201: " + buf.split(b"HTTP/1.1 ")[1][:300].decode())
        if first is None:
            first = buf.split(b'"episode_id":"')[1].split(b'"')[0].decode()
open(first_out, "w").write(first)
EOF
    made_in=$(python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.1f}')" "$t0" "$(date +%s.%N)")
    after_create=$(rss_kib)
    python3 -c "import sys; sys.exit(float(sys.argv[1]) >= float(sys.argv[2]))" "$made_in" "$TTL" ||
        echo "warning: making them took longer than the TTL: some had expired before the last was made"
    live_create=$(live_episodes)
    echo "wave $wave: $EPISODES episodes made in $made_in s (client on CPU $CLIENT_CPU): VmRSS $(mib "$after_create") MiB, live episodes $live_create"
    first_id=$(cat "$OUT/wave$wave-first-id")
    wait_s=$(python3 -c "import sys; print(float(sys.argv[1]) + float(sys.argv[2]) + 1)" "$TTL" "$sweep")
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
python3 - "$OUT" "$ROUNDS" "$DURATION" "$CONNS" "${ROUTES:-}" <<'EOF' >"$OUT/throughput.md"
import re, statistics, sys
out, rounds, duration, conns = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
unit = {"us": 1e-3, "ms": 1.0, "s": 1e3}
def raw_latencies(path):
    """wrk 4 corrects its histogram for coordinated omission before done()
    sees it: every latency n >= 2e (e = duration / (requests / connections),
    in integer µs) also adds one sample at n - e, n - 2e, ... > e. This
    undoes it, from the top down, and checks that one sample per request is
    left."""
    lines = open(path).read().split("\n")
    duration, requests, conns = map(int, lines[0].split())
    hist = {int(v): int(c) for v, c in (l.split() for l in lines[1:] if l)}
    e = duration // (requests // conns)
    top = max(hist)
    raw = {}
    for v in sorted(hist, reverse=True):
        c = hist[v]
        if v > e:
            c -= sum(raw.get(m, 0) for m in range(v + e, top + 1, e))
        raw[v] = c
    if sum(raw.values()) != requests or min(raw.values()) < 0:
        sys.exit(f"{path}: cannot undo wrk's correction ({sum(raw.values())} samples for {requests} requests)")
    def pct(p):
        rank, seen = p / 100 * requests, 0
        for v in sorted(raw):
            seen += raw[v]
            if seen >= rank:
                return v / 1000
    return pct
def parse(path):
    text = open(path).read()
    rps = float(re.search(r"Requests/sec:\s+([\d.]+)", text).group(1))
    m = re.search(r"^\s+99%\s+([\d.]+)(us|ms|s)\s*$", text, re.M)
    wrk99 = float(m.group(1)) * unit[m.group(2)]
    pct = raw_latencies(path[:-4] + ".hist")
    done = int(re.search(r"(\d+) requests in", text).group(1))
    c0, w0, s0, c1, w1, s1, hz = map(int, open(path[:-4] + ".sched").read().split())
    return (rps, pct(50), pct(90), pct(99), wrk99, (c1 - c0) / hz / done * 1e6,
            (w1 - w0) / 1e6, (s1 - s0) / hz * 1e3)
names = {"health": "GET /health", "act": "POST /v1/act (stateless)", "episode-act": "POST /v1/episodes/{id}/act"}
extra = {"model": ("GET /v1/model", "a larger answer"),
         "post-health": ("POST /health with the act's body (405)", "a POST with a body, a JSON answer"),
         "get-episode": ("GET /v1/episodes/{id}", "the id in the path, the episode store, a JSON answer")}
routes = bool(sys.argv[5])
if routes:
    names.update({e: name for e, (name, _) in extra.items()})
med = {}
verdicts = [l.split() for l in open(f"{out}/rounds").read().splitlines()]
chosen = [int(r) for r, v in verdicts if v == "quiet"][:rounds]
busy = sum(v == "busy" for _, v in verdicts)
if len(chosen) < rounds:
    chosen = [int(r) for r, _ in verdicts]
    taken = f"all {len(chosen)} rounds (too few quiet ones: other work had the server's CPU)"
else:
    taken = f"{len(chosen)} quiet rounds" + (f" ({busy} busy ones left out)" if busy else "")
print(f"Median of {taken}, {duration} s per endpoint and round, {conns} connections, "
      f"wrk -t1 on one CPU, the server (--workers 1) on the other.\n")
print("| endpoint | req/s | p50 (ms) | p90 (ms) | p99 (ms) | wrk's p99 (ms) | server CPU per request (µs) "
      "| server waiting for its CPU (ms) | steal (ms) | req/s of each round |")
print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---|")
for e, name in names.items():
    runs = [parse(f"{out}/round{r}-{e}.txt") for r in chosen]
    rps, p50, p90, p99, wrk99, cpu, wait, steal = (statistics.median(x[i] for x in runs) for i in range(8))
    med[e] = (rps, p50, p99, cpu, wrk99)
    each = ", ".join(f"{x[0]:,.0f}" for x in runs)
    print(f"| {name} | {rps:,.0f} | {p50:.2f} | {p90:.2f} | {p99:.2f} | {wrk99:.2f} | {cpu:.1f} | {wait:.0f} | {steal:.0f} | {each} |")
print(f"\np50, p90, p99: the latencies of the requests made. wrk's p99 is corrected for coordinated omission "
      f"(a stall counts as if requests had kept coming at the measured rate), so a few stalls of the machine "
      f"lift it far above what the requests saw. Waiting and steal: time the server was runnable but "
      f"another process had its CPU, and time the hypervisor took from the two CPUs, per run.")
if routes:
    print("\nWhat each request costs the server beyond GET /health: the median of the rounds' differences "
          "of server CPU per request, and their range.\n")
    print("| request | what it adds to GET /health | server CPU beyond /health (µs) | range (µs) |")
    print("|---|---|---:|---|")
    for e, what in [*((e, w) for e, (_, w) in extra.items()),
                    ("act", "a POST, the policy, the decision's answer"), ("episode-act", "all of the above")]:
        d = [parse(f"{out}/round{r}-{e}.txt")[5] - parse(f"{out}/round{r}-health.txt")[5] for r in chosen]
        print(f"| {names[e]} | {what} | {statistics.median(d):+.1f} | {min(d):+.1f} to {max(d):+.1f} |")
# The ratio of each round (same moment, same machine), then their median.
ratio = statistics.median(parse(f"{out}/round{r}-episode-act.txt")[0] / parse(f"{out}/round{r}-health.txt")[0]
                          for r in chosen)
ok = ratio >= 0.70 and med["episode-act"][2] < 5.0
print(f"\nEpisode act / health: {ratio:.0%} of the throughput (target >= 70%), "
      f"p99 {med['episode-act'][2]:.2f} ms (wrk's: {med['episode-act'][4]:.2f} ms; target < 5 ms): "
      f"{'target met' if ok else 'TARGET MISSED'}.")
open(f"{out}/target", "w").write("met" if ok else "missed")
EOF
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
