#!/usr/bin/env bash
# The batch-RL loop end to end (docs/loop.md), on the built-in world:
#
#   1. model A (the embedded model) serves with --decision-log and
#      --explore; `bftq play` is the controller: it plays episodes at mixed
#      budgets over HTTP and sends each step's feedback;
#   2. the log becomes a batch (`bftq logs to-batch`), half of the episodes
#      held out;
#   3. model B is trained on the other half;
#   4. `bftq ope` estimates B's reward and cost at three budgets from the
#      held-out episodes A played, before B serves one;
#   5. `bftq eval` gives B's simulated truth, which must lie inside the
#      doubly robust estimate's 95% interval for reward and cost at each
#      budget (the fitted-Q and importance-sampling rows are shown beside).
#
#   bash examples/loop.sh                     the docs' run: 1000 episodes per budget
#   EPISODES=200 bash examples/loop.sh        CI's small run
#
# Deterministic: the seeds are fixed, so a run gives the same figures.
set -euo pipefail
cd "$(dirname "$0")/.."
EPISODES=${EPISODES:-1000}
EXPLORE=${EXPLORE:-0.2}
BOOTSTRAP=${BOOTSTRAP:-20}
SEED=${SEED:-7}
TRUTH=${TRUTH:-20000}
BUDGETS=0.05,0.1,0.3
bftq=${BFTQ_BIN:-target/release/bftq}
[[ -x $bftq ]] || cargo build --release --locked --quiet
work=$(mktemp -d)
server=
cleanup() {
    if [[ -n $server ]]; then kill "$server" 2>/dev/null || true; fi
    rm -rf "$work"
}
trap cleanup EXIT
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')

echo "--- 1. model A serves, the controller plays $EPISODES episodes per budget and sends feedback"
"$bftq" serve --addr "127.0.0.1:$port" --decision-log "$work/log" --explore "$EXPLORE" >"$work/serve.log" 2>&1 &
server=$!
for _ in $(seq 1 100); do "$bftq" health --addr "127.0.0.1:$port" >/dev/null 2>&1 && break; sleep 0.1; done
"$bftq" play --server "http://127.0.0.1:$port" --episodes "$EPISODES" --budgets 0,0.05,0.1,0.2,0.3,0.5 --seed "$SEED"
kill -TERM "$server"
wait "$server"
server=

echo "--- 2. the log as a batch, half of the episodes held out"
"$bftq" logs to-batch --logs "$work/log" --out "$work/train.csv" --holdout 0.5 --holdout-out "$work/held.csv"

echo "--- 3. model B trained on the other half"
"$bftq" train --data "$work/train.csv" --out "$work/B.bftq" --quiet

echo "--- 4. off-policy estimates of B from A's held-out episodes"
"$bftq" ope --model "$work/B.bftq" --data "$work/held.csv" --budgets "$BUDGETS" --bootstrap "$BOOTSTRAP" --json >"$work/ope.json"

echo "--- 5. B's simulated truth ($TRUTH episodes per budget)"
"$bftq" eval --model "$work/B.bftq" --budgets "$BUDGETS" --episodes "$TRUTH" --seed 3 --json >"$work/truth.json"

python3 - "$work/ope.json" "$work/truth.json" <<'PY'
import json, sys
ope = json.load(open(sys.argv[1]))
truth = {round(r["budget"], 9): r for r in json.load(open(sys.argv[2]))}
print("| β | method | reward [95%] | B's true reward | cost [95%] | B's true cost | ESS |")
print("|---|---|---|---|---|---|---:|")
missed = []
for r in ope:
    t = truth[round(r["budget"], 9)]
    inside = lambda lo, x, hi: lo <= x <= hi
    ok_r = inside(r["reward_low"], t["reward_mean"], r["reward_high"])
    ok_c = inside(r["cost_low"], t["cost_mean"], r["cost_high"])
    mark = lambda ok: "" if ok else " ✗"
    print(f"| {r['budget']} | {r['method']} | {r['reward']:.3f} [{r['reward_low']:.3f}, {r['reward_high']:.3f}] | "
          f"{t['reward_mean']:.3f}{mark(ok_r)} | {r['cost']:.3f} [{r['cost_low']:.3f}, {r['cost_high']:.3f}] | "
          f"{t['cost_mean']:.3f}{mark(ok_c)} | {r['ess']:.0f} |")
    if r["method"] == "dr" and not (ok_r and ok_c):
        missed.append(r["budget"])
if missed:
    sys.exit(f"FAILED: B's truth is outside the doubly robust estimate's interval at {missed}")
print("\nB's truth is inside the doubly robust estimate's 95% interval, for reward and cost, at every budget")
PY
