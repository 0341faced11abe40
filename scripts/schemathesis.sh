#!/usr/bin/env bash
# Contract test: starts `meshmend serve` on a random loopback port with a fresh data folder,
# runs schemathesis (PyPI) against it with openapi.yaml, and stops the server.
#
#   scripts/schemathesis.sh            # bounded run (default 25 examples per operation)
#   ST_MAX_EXAMPLES=200 scripts/schemathesis.sh
#
# Fails on any 5xx answer, schema or content-type violation, undocumented status or header,
# or mis-classified positive/negative data (see scripts/schemathesis.toml for the two
# documented exceptions).
set -euo pipefail
cd "$(dirname "$0")/.."

ST_VERSION="${ST_VERSION:-4.32.5}"
VENV="${ST_VENV:-target/schemathesis-venv}"
if [ ! -x "$VENV/bin/schemathesis" ]; then
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet --disable-pip-version-check "schemathesis==$ST_VERSION"
fi

cargo build --quiet --bin meshmend
BIN="${CARGO_TARGET_DIR:-target}/debug/meshmend"

DATA="$(mktemp -d)"
LOG="$DATA/server.log"
OUT="$DATA/stdout"
MESHMEND_BIND=127.0.0.1:0 MESHMEND_DATA_DIR="$DATA" MESHMEND_WORKERS=1 \
  MESHMEND_MAX_UPLOAD_BYTES=$((8 << 20)) \
  "$BIN" serve >"$OUT" 2>"$LOG" &
PID=$!
cleanup() {
  kill -TERM "$PID" 2>/dev/null || true
  wait "$PID" 2>/dev/null || true
  rm -rf "$DATA"
}
trap cleanup EXIT

BASE=""
for _ in $(seq 1 200); do
  BASE="$(sed -n 's/^meshmend: listening on //p' "$OUT" | head -n1)"
  [ -n "$BASE" ] && break
  if ! kill -0 "$PID" 2>/dev/null; then
    cat "$LOG" >&2
    echo "schemathesis.sh: the server did not start" >&2
    exit 1
  fi
  sleep 0.1
done
[ -n "$BASE" ] || { echo "schemathesis.sh: no listening line from the server" >&2; exit 1; }
echo "schemathesis.sh: server at $BASE (data in $DATA)"

status=0
"$VENV/bin/schemathesis" --config-file scripts/schemathesis.toml run openapi.yaml \
  --url "$BASE" \
  --checks all \
  --exclude-checks use_after_free \
  --max-examples "${ST_MAX_EXAMPLES:-25}" \
  --seed "${ST_SEED:-20261213}" \
  --workers 1 \
  --request-timeout 60 \
  --suppress-health-check too_slow \
  --no-color || status=$?

if [ "$status" -ne 0 ]; then
  echo "---- server log (tail) ----" >&2
  tail -n 50 "$LOG" >&2
fi
exit "$status"
