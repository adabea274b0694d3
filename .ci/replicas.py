"""A controller through the load balancer of docker/haproxy.cfg, as run by
.ci/replicas.sh: episodes whose acts go round robin to two bftq replicas
sharing one Redis, one replica killed (SIGKILL) half way; every act that
fails is retried with its step, and every episode keeps one budget chain.

    python3 .ci/replicas.py LB_URL REPLICA_1_URL REPLICA_2_URL PID_OF_REPLICA_1
"""

import json
import os
import signal
import sys
import time
import urllib.error
import urllib.request

LB, R1, R2, PID1 = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
STATES = [[0.0, 0.0], [1.0, 0.2], [1.1, 1.3], [2.0, 2.5], [3.2, 2.9], [3.9, 3.1]]


def parse(raw):
    try:
        return json.loads(raw or b"null")
    except ValueError:  # the balancer's own error pages are HTML
        return raw.decode(errors="replace")


def call(method, url, body=None):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, method=method, headers={"content-type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            return r.status, parse(r.read())
    except urllib.error.HTTPError as e:
        return e.code, parse(e.read())
    except (urllib.error.URLError, ConnectionError, TimeoutError) as e:
        return 0, str(e)


def until_ok(method, url, body=None, tries=100):
    """Retries an idempotent call (an act with its step) until it succeeds."""
    for _ in range(tries):
        status, answer = call(method, url, body)
        if status in (200, 201):
            return answer, status
        time.sleep(0.1)
    sys.exit(f"{method} {url}: still failing: {status} {answer}")


def decisions(base):
    with urllib.request.urlopen(base + "/metrics", timeout=5) as r:
        text = r.read().decode()
    return sum(float(l.rsplit(" ", 1)[1]) for l in text.splitlines() if l.startswith("bftq_decisions_total{"))


for _ in range(100):
    if call("GET", LB + "/ready")[0] == 200:
        break
    time.sleep(0.1)
else:
    sys.exit("the balancer never answered /ready")

episodes = []
for seed in range(20):
    created, _ = until_ok("POST", LB + "/v1/episodes", {"budget": 0.3, "seed": seed})
    episodes.append({"id": created["episode_id"], "budget": 0.3, "step": 0})

served_by_2_before = None
for rnd in range(12):
    if rnd == 6:
        served_by_2_before = decisions(R2)
        before = decisions(R1)
        os.kill(PID1, signal.SIGKILL)
        print(f"replica 1 killed after {before:.0f} of its decisions")
    for e in episodes:
        body = {"state": STATES[e["step"] % len(STATES)], "step": e["step"]}
        d, _ = until_ok("POST", f"{LB}/v1/episodes/{e['id']}/act", body)
        assert d["step"] == e["step"], d
        assert d["budget"] == e["budget"], (d, e)
        e["budget"], e["step"] = d["next_budget"], e["step"] + 1

for e in episodes:
    view, _ = until_ok("GET", f"{LB}/v1/episodes/{e['id']}")
    assert view["step"] == 12 and view["budget"] == e["budget"], (view, e)
after = decisions(R2)
assert after > served_by_2_before > 0, (served_by_2_before, after)
print(f"20 episodes x 12 acts through the balancer, one budget chain each; "
      f"replica 2 made {served_by_2_before:.0f} decisions before the kill, {after:.0f} in all")
