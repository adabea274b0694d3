"""The throughput report: `python3 throughput_report.py OUT ROUNDS DURATION
CONNS ROUTES` reads the runs in OUT (round{r}-{endpoint}.txt, .hist, .sched
and the rounds' verdicts in OUT/rounds), prints the Markdown tables of the
medians over the quiet rounds (and, when ROUTES is not empty, what each
request costs beyond GET /health), and writes "met" or "missed" to
OUT/target."""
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
