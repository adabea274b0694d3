#!/usr/bin/env bash
# The episode act with the decision log on against off, in the same run,
# and a check that the log holds every decision of the load (a
# measurement, not a test: CI does not run it).
#
#   bash benches/serve/decision_log.sh                 5 rounds of 8 s per server
#   ROUNDS=2 DURATION=3 bash benches/serve/decision_log.sh    a quick look
#
# The harness is ab.sh: two `bftq serve --workers 1` on CPU 0 with the
# default model, one without a log ("off"), one with --decision-log on a
# directory of target/ ("on"); wrk on CPU 1. The log's writer thread shares
# CPU 0 with the server. After the rounds, the logging server is stopped
# by SIGTERM, and its log's decision lines must equal its
# bftq_decisions_total (the warm-up and the episodes' creation included),
# with nothing dropped. Target: "on" at >= 85% of "off".
#
# Results: target/bench-serve/decision_log.md.
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
LOG=$ROOT/target/bench-serve/decision_log/log
rm -rf "$LOG"
bash "$HERE/ab.sh" decision_log off "" on "--decision-log $LOG"
OUT=$ROOT/target/bench-serve/decision_log
python3 - "$OUT" "$LOG" <<'PY' | tee -a "$OUT/../decision_log.md"
import glob, re, sys
out, log = sys.argv[1], sys.argv[2]
metrics = open(f"{out}/metrics-on.txt").read()
decided = sum(float(v) for v in re.findall(r"^bftq_decisions_total\{[^}]*\} (\S+)$", metrics, re.M))
dropped = sum(float(v) for v in re.findall(r"^bftq_decision_log_dropped_total (\S+)$", metrics, re.M))
lines = 0
for path in glob.glob(f"{log}/decisions-*.jsonl"):
    with open(path, "rb") as f:
        lines += sum(1 for _ in f)
writer = sum(float(l.split()[1]) for l in open(f"{out}/threads-on.txt") if l.startswith("decision-log"))
print(f"\nthe log's writer thread: {writer:.2f} CPU s for {lines:,} lines, {1e6 * writer / max(lines, 1):.2f} µs a line (at most {lines / max(writer, 1e-9):,.0f} lines/s on one core)")
print(f"\nlog: {lines:,} lines in {len(glob.glob(f'{log}/*.jsonl'))} files; bftq_decisions_total {decided:,.0f}; dropped {dropped:,.0f}")
if lines != decided or dropped:
    sys.exit("FAILED: the log does not hold every decision")
PY
