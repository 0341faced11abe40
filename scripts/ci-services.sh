# shellcheck shell=bash
# Services the tests use beyond PostgreSQL: an S3-compatible object store on loopback (moto's
# server, from PyPI). `source`d by .ci/run before `cargo test`; also usable by hand:
#
#   source scripts/ci-services.sh && cargo test --test scale_out
#
# Installs moto into target/moto-venv if missing, starts `moto_server` on 127.0.0.1 at a free
# port, waits until it answers, and exports
#
#   MESHMEND_TEST_S3_ENDPOINT=http://127.0.0.1:PORT
#   AWS_ACCESS_KEY_ID / AWS_SECRET_ACCESS_KEY / AWS_REGION   (dummy values moto accepts)
#
# It never fails the caller: every wait is bounded, and on any failure it prints why and
# leaves MESHMEND_TEST_S3_ENDPOINT unset (the S3 tests then say they are skipped). The server
# is stopped when the calling shell exits.

MESHMEND_MOTO_VERSION="${MESHMEND_MOTO_VERSION:-5.2.7}"

_mm_ci_services() {
  local venv="${MOTO_VENV:-target/moto-venv}"
  local log="target/moto-server.log"
  mkdir -p target
  if [ ! -x "$venv/bin/moto_server" ]; then
    echo "ci-services: installing moto[server]==$MESHMEND_MOTO_VERSION into $venv"
    if ! timeout 60 python3 -m venv "$venv" >/dev/null 2>&1; then
      echo "ci-services: cannot create a Python venv; S3 tests will be skipped"
      return 1
    fi
    if ! timeout 420 "$venv/bin/pip" install --quiet --disable-pip-version-check \
        "moto[server]==$MESHMEND_MOTO_VERSION" >"target/moto-pip.log" 2>&1; then
      echo "ci-services: pip could not install moto within 7 minutes (target/moto-pip.log); S3 tests will be skipped"
      tail -n 5 target/moto-pip.log 2>/dev/null
      return 1
    fi
  fi
  local port
  port="$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1]); s.close()')" || {
    echo "ci-services: no free port; S3 tests will be skipped"
    return 1
  }
  "$venv/bin/moto_server" -H 127.0.0.1 -p "$port" >"$log" 2>&1 &
  MESHMEND_MOTO_PID=$!
  local url="http://127.0.0.1:$port"
  local ok=""
  for _ in $(seq 1 60); do
    if python3 -c "import urllib.request,sys; urllib.request.urlopen('$url/', timeout=2)" >/dev/null 2>&1; then
      ok=1
      break
    fi
    if ! kill -0 "$MESHMEND_MOTO_PID" 2>/dev/null; then
      break
    fi
    sleep 0.5
  done
  if [ -z "$ok" ]; then
    echo "ci-services: moto_server did not answer on $url within 30 s ($log); S3 tests will be skipped"
    tail -n 5 "$log" 2>/dev/null
    kill "$MESHMEND_MOTO_PID" 2>/dev/null
    unset MESHMEND_MOTO_PID
    return 1
  fi
  export MESHMEND_TEST_S3_ENDPOINT="$url"
  export AWS_ACCESS_KEY_ID="${AWS_ACCESS_KEY_ID:-testing}"
  export AWS_SECRET_ACCESS_KEY="${AWS_SECRET_ACCESS_KEY:-testing}"
  export AWS_REGION="${AWS_REGION:-us-east-1}"
  # Never ask a cloud metadata service for credentials from a test machine.
  export AWS_EC2_METADATA_DISABLED=true
  echo "ci-services: S3-compatible server (moto $MESHMEND_MOTO_VERSION) at $url, pid $MESHMEND_MOTO_PID"
  return 0
}

_mm_stop_services() {
  if [ -n "${MESHMEND_MOTO_PID:-}" ]; then
    kill "$MESHMEND_MOTO_PID" 2>/dev/null
    wait "$MESHMEND_MOTO_PID" 2>/dev/null
  fi
  return 0
}

# Called in an `||` list so that `set -e` in the caller does not apply inside. An endpoint
# given by the caller is kept as it is.
if [ -n "${MESHMEND_TEST_S3_ENDPOINT:-}" ]; then
  echo "ci-services: using the given MESHMEND_TEST_S3_ENDPOINT=$MESHMEND_TEST_S3_ENDPOINT"
elif _mm_ci_services || { echo "ci-services: continuing without the S3-compatible server"; false; }; then
  trap _mm_stop_services EXIT
fi
true
