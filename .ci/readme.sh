#!/usr/bin/env bash
# Runs the README's commands as printed: the blocks after `<!-- ci:NAME -->`
# markers, and the quick start's `cargo run --release -- serve`.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
export PATH="$root/target/release:$PATH"
work=$(mktemp -d)
server=
# Stop the server if a step failed while it ran (never `kill 0`: that would
# signal this whole process group, CI included).
cleanup() {
  if [ -n "$server" ]; then kill "$server" 2>/dev/null || true; fi
  rm -rf "$work"
}
trap cleanup EXIT

# The fenced block after marker $1 in README.md.
block() {
  awk -v m="<!-- ci:$1 -->" '
    $0 == m { armed = 1; next }
    armed && /^```/ { if (inside) exit; inside = 1; next }
    inside { print }
  ' README.md
}

for name in curl train models loop default-model; do
  [ -n "$(block "$name")" ] || { echo "README block ci:$name is missing"; exit 1; }
done

echo "--- quick start: cargo run --release -- serve"
cargo run --locked --release -- serve > "$work/serve.log" 2>&1 &
server=$!
for _ in $(seq 1 100); do
  curl -sf localhost:8080/health > /dev/null && break
  sleep 0.2
done
curl -sf localhost:8080/health > /dev/null || { cat "$work/serve.log"; exit 1; }

echo "--- README block ci:curl"
block curl > "$work/curl.sh"
(cd "$work" && bash -euo pipefail curl.sh) | tee "$work/curl.out"
for want in '"status":"ok"' '"action":' '"next_budgets":' '"step":1' '204' '"state_dim":2' '"budget_grid":'; do
  grep -q "$want" "$work/curl.out" || { echo "README curl output lacks $want"; exit 1; }
done

echo "--- SIGTERM drains and exits 0"
kill -TERM "$server"
wait "$server"
server=

echo "--- README block ci:train"
block train > "$work/train.sh"
(cd "$work" && bash -euo pipefail train.sh) > "$work/train.out"
tail -n 20 "$work/train.out"

echo "--- README block ci:models (a server with an admin token, the model trained above)"
export T=readme-admin-token-0123456789
BFTQ_ADMIN_TOKEN=$T bftq serve > "$work/serve-admin.log" 2>&1 &
server=$!
for _ in $(seq 1 100); do
  curl -sf localhost:8080/health > /dev/null && break
  sleep 0.2
done
block models > "$work/models.sh"
(cd "$work" && bash -euo pipefail models.sh) | tee "$work/models.out"
fp=$(bftq inspect --model "$work/my.bftq" | python3 -c 'import json,sys; print(json.load(sys.stdin)["fingerprint"])')
for want in '"created":true' '"source":"upload"' "\"active\":\"$fp\""; do
  grep -q "$want" "$work/models.out" || { echo "README models output lacks $want"; exit 1; }
done
[ "$(curl -s localhost:8080/v1/model | python3 -c 'import json,sys; print(json.load(sys.stdin)["fingerprint"])')" = "$fp" ] \
  || { echo "the uploaded model is not active"; exit 1; }
kill -TERM "$server"
wait "$server"
server=

echo "--- README block ci:loop (serve with a log, play, logs to a batch, train, ope)"
block loop > "$work/loop.sh"
(cd "$work" && bash -euo pipefail loop.sh) > "$work/loop.out" 2>&1 || { cat "$work/loop.out"; exit 1; }
cat "$work/loop.out"
for want in 'held out' 'wrote ' ' dr ' ' fqe ' 'pdwis'; do
  grep -q -- "$want" "$work/loop.out" || { echo "README loop output lacks $want"; exit 1; }
done
[ "$(cat "$work"/logs/decisions-*.jsonl | grep -c '"kind":"decision"')" -gt 1000 ] || { echo "the loop's log is short"; exit 1; }

echo "--- README block ci:default-model (must rebuild the embedded model bit for bit)"
block default-model > "$work/model.sh"
got=$(cd "$work" && bash -euo pipefail model.sh)
want=$(bftq inspect --model models/paper-5x5.bftq | grep '"fingerprint"')
echo "rebuilt: $got"
echo "shipped: $want"
[ "$got" = "$want" ] || { echo "the documented command does not rebuild models/paper-5x5.bftq"; exit 1; }

echo "--- experiments and the optimum, small"
bftq optimum --spacing 0.5 --budgets 0,0.1,0.3 --episodes 500
bftq experiment fig6 --runs 1 --episodes 100 --transitions 3000 --optimum-spacing 0.5 --out "$work/results" > /dev/null
bftq experiment fig6 --runs 1 --episodes 100 --transitions 3000 --optimum-spacing 0 --floors 1,2 --out "$work/results-floors" > /dev/null
bftq experiment fig8 --transitions 5000 --out "$work/results" > /dev/null
ls "$work/results/fig6" "$work/results/fig8" "$work/results-floors/fig6"

echo "--- the quality suite, small (docs/quality.md has the full run's command)"
bftq experiment suite --worlds 2 --transitions 3000 --episodes 300 --optimum-spacing 0.5 \
  --budgets 0,0.1,0.3 --seed 2 --out "$work/results" > /dev/null
bftq experiment suite --worlds 2 --transitions 3000 --episodes 300 --optimum-spacing 0.5 \
  --budgets 0.1 --seed 2 --methods bftq-hull --cost-kappa 0.25 --out "$work/results-kappa" > /dev/null
python3 - "$work/results-kappa/suite/points.json" <<'PY'
import json, sys
rows = json.load(open(sys.argv[1]))["rows"]
assert [r["method"] for r in rows] == ["bftq-hull"], rows
assert json.load(open(sys.argv[1]))["config"]["train"]["cost_kappa"] == 0.25
print("suite --methods bftq-hull --cost-kappa 0.25: one method, the bound in its settings")
PY
python3 - "$work/results/suite/points.json" <<'PY'
import json, sys
report = json.load(open(sys.argv[1]))
rows = report["rows"]
assert len(rows) == 5 * 3, f"{len(rows)} rows"
assert {r["method"] for r in rows} == {"bftq-fitted", "bftq-hull", "bftq-floors", "ftq", "lagrange"}
assert all(len(r["per_world"]) == 2 for r in rows)
assert len(report["optimum"]) == 2
opt = report["optimum"]
for r in rows:
    costs = [w["cost_mean"] for w in r["per_world"]]
    j = report["config"]["budgets"].index(r["budget"])
    gap = sum(o["reward_at_budget"][j] - w["reward_mean"] for o, w in zip(opt, r["per_world"])) / 2
    # The table's figures are what the per-world results say.
    assert abs(r["overspend_mean"] - (sum(costs) / 2 - r["budget"])) < 1e-9, r
    assert abs(r["overspend_worst"] - (max(costs) - r["budget"])) < 1e-9, r
    assert abs(r["gap_at_budget"] - gap) < 1e-9, r
    over = sum(w["cost_mean"] - r["budget"] > w["cost_ci95"] for w in r["per_world"])
    assert r["worlds_over_budget"] == over, r
    # A zero budget spends nothing: BFTQ and the Lagrangian model play only
    # their free action there.
    if (r["method"].startswith("bftq") or r["method"] == "lagrange") and r["budget"] == 0:
        assert costs == [0.0, 0.0], r
print("suite: %d rows, consistent with their worlds; BFTQ and lagrange spend nothing at β = 0" % len(rows))
PY

echo "--- examples/bmdp: BFTQ's exact recursion against the LP at β = 0.1 (docs/quality.md)"
# The debug build that `cargo test` already made: no release build of the
# dev-dependencies for it.
out=$(cargo run --quiet --locked --example bmdp -- --budgets 0.1 --grids 0.05:1,0.005:1 --floors 3)
echo "$out"
row=$(grep '^| 0.1 |' <<<"$out")
for v in 0.4529 0.3603 0.3690 0.4426; do
  [[ $row == *"$v"* ]] || { echo "examples/bmdp no longer gives the README's $v at β = 0.1"; exit 1; }
done
echo "README commands: ok"
