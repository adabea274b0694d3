#!/usr/bin/env bash
# The episode act on a server with three models loaded against one with
# one, in the same run (a measurement, not a test: CI does not run it).
#
#   bash benches/serve/models.sh                 5 rounds of 8 s per server
#   ROUNDS=2 DURATION=3 bash benches/serve/models.sh    a quick look
#   BFTQ_BIN=/path/to/bftq bash benches/serve/models.sh
#
# The harness is ab.sh: two `bftq serve --workers 1` on CPU 0, memory
# store: one with the default model (models/paper-5x5.bftq), one with it
# active and two more models loaded beside it (trained here from `bftq
# generate` batches of the built-in world, other seeds); episodes all on
# the default model. Target: no slower beyond noise.
#
# Results: target/bench-serve/models.md.
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
OUT=$ROOT/target/bench-serve/models
mkdir -p "$OUT"
if [[ -z ${BFTQ_BIN:-} ]]; then
    (cd "$ROOT" && cargo build --release --locked --quiet)
    export BFTQ_BIN=$ROOT/target/release/bftq
fi
for seed in 2 3; do
    if [[ ! -s $OUT/m$seed.bftq ]]; then
        "$BFTQ_BIN" generate --transitions 15000 --seed "$seed" --out "$OUT/b$seed.csv"
        "$BFTQ_BIN" train --data "$OUT/b$seed.csv" --out "$OUT/m$seed.bftq" --seed "$seed" --quiet \
            --action-names move_right,move_bottom,dont_move
    fi
done
one="--model $ROOT/models/paper-5x5.bftq"
bash "$HERE/ab.sh" models one "$one" three "$one --model $OUT/m2.bftq --model $OUT/m3.bftq"
