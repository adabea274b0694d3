#!/usr/bin/env bash
# Schemathesis: property-based tests of openapi/openapi.yaml against a live
# `bftq serve` (the release binary, built before by .ci/run). Installs its
# own pinned schemathesis (and openapi-spec-validator, which checks the
# document first) in a venv under target/, starts the server on a free port,
# runs every check but one, stops the server. Exits non-zero on any failure.
#
# Checks: all, except `use_after_free`: it expects a GET after a DELETE to
# answer 404, but DELETE *ends* an episode (docs/formats.md §4): GET shows it with
# `ended: true`, and acting on it answers 409 `episode_ended`.
# `positive_data_acceptance` also accepts 422 on the two act operations: a
# state's length must be the served model's `state_dim`, and a stateless
# act's `floor` one of its price floors, which a static spec cannot fix;
# every other operation gets the check unchanged.
#
# Environment: SCHEMATHESIS_SEED (default 1), SCHEMATHESIS_MAX_EXAMPLES
# (default 100 per operation).
set -euo pipefail
cd "$(dirname "$0")/.."

version=4.32.5
validator_version=0.9.0
venv=target/ci-venv
bin=target/release/bftq
seed=${SCHEMATHESIS_SEED:-1}
examples=${SCHEMATHESIS_MAX_EXAMPLES:-100}

if [[ ! -x $bin ]]; then
    echo "schemathesis.sh: $bin is missing: run cargo build --release first" >&2
    exit 1
fi

installed=$("$venv/bin/pip" freeze 2>/dev/null || true)
if [[ $installed != *"schemathesis==$version"* || $installed != *"openapi-spec-validator==$validator_version"* ]]; then
    echo "installing schemathesis $version and openapi-spec-validator $validator_version in $venv"
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet --disable-pip-version-check \
        "schemathesis==$version" "openapi-spec-validator==$validator_version"
fi

# The document itself first: valid OpenAPI 3.1.
"$venv/bin/openapi-spec-validator" openapi/openapi.yaml

work=$(mktemp -d target/schemathesis.XXXXXX)
server_pid=
cleanup() {
    if [[ -n $server_pid ]] && kill -0 "$server_pid" 2>/dev/null; then
        kill -TERM "$server_pid" 2>/dev/null || true
        wait "$server_pid" 2>/dev/null || true
    fi
    rm -rf "$work"
}
trap cleanup EXIT

# No persistent cache: each run starts from the same state (and writes
# nothing into the work tree).
cat >"$work/schemathesis.toml" <<'EOF'
[cache]
enabled = false

[[operations]]
include-name = ["POST /v1/act", "POST /v1/episodes/{id}/act"]
checks.positive_data_acceptance.expected-statuses = ["2xx", "3xx", "401", "403", "404", "409", "422", "429", "5xx"]
EOF

# Port 0: the server picks a free port and prints it.
"$bin" serve --addr 127.0.0.1:0 >"$work/server.out" 2>"$work/server.err" &
server_pid=$!
addr=
for _ in $(seq 1 100); do
    addr=$(sed -n 's|^listening on http://\([^ ]*\).*|\1|p' "$work/server.out")
    [[ -n $addr ]] && break
    if ! kill -0 "$server_pid" 2>/dev/null; then
        echo "schemathesis.sh: the server did not start:" >&2
        cat "$work/server.err" >&2
        exit 1
    fi
    sleep 0.1
done
if [[ -z $addr ]]; then
    echo "schemathesis.sh: the server printed no address in 10 s" >&2
    exit 1
fi
python3 - "$addr" <<'EOF'
import sys, time, urllib.request
for _ in range(100):
    try:
        with urllib.request.urlopen(f"http://{sys.argv[1]}/health", timeout=1) as r:
            if r.status == 200:
                sys.exit(0)
    except OSError:
        time.sleep(0.1)
sys.exit("schemathesis.sh: /health did not answer 200 in 10 s")
EOF
echo "server on $addr (pid $server_pid)"

status=0
"$venv/bin/schemathesis" --config-file "$work/schemathesis.toml" run openapi/openapi.yaml \
    --url "http://$addr" \
    --checks all --exclude-checks use_after_free \
    --seed "$seed" --max-examples "$examples" || status=$?

if ! kill -0 "$server_pid" 2>/dev/null; then
    echo "schemathesis.sh: the server died during the run:" >&2
    cat "$work/server.err" >&2
    status=1
fi
exit "$status"
