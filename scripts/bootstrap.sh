#!/usr/bin/env bash
# Idempotent setup used by `make run` and `make test`: a Python 3.11 venv with the pinned
# dependencies (ROS 2 Kilted pip wheels included), rswa_msgs built into the venv, and the
# rswa Python packages installed editable. Each step is skipped when its inputs are
# unchanged, so a second run takes seconds.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
VENV=${RSWA_VENV:-$ROOT/.venv}
PY=${RSWA_PYTHON:-python3.11}
STAMPS=$VENV/.rswa-stamps

log() { printf '[bootstrap] %s\n' "$*"; }
digest() { cat "$@" | sha256sum | cut -c1-16; }
up_to_date() { [ -f "$STAMPS/$1" ] && [ "$(cat "$STAMPS/$1")" = "$2" ]; }
mark() { mkdir -p "$STAMPS"; printf '%s' "$2" >"$STAMPS/$1"; }

if [ ! -x "$VENV/bin/python" ]; then
  command -v "$PY" >/dev/null || { echo "bootstrap: $PY not found; rswa needs Python 3.11 (the ROS 2 Kilted wheels are cp311)" >&2; exit 1; }
  log "creating venv $VENV"
  "$PY" -m venv "$VENV"
fi
PIP=("$VENV/bin/python" -m pip --disable-pip-version-check -q)

key=$(digest requirements.txt constraints.txt)
if ! up_to_date deps "$key"; then
  log "installing pinned dependencies (first run: a few minutes)"
  # pip warns for every missing local index directory; those lines are noise.
  "${PIP[@]}" install -r requirements.txt -c constraints.txt 2> >(grep -v "is ignored: it is neither a file nor a directory" >&2)
  mark deps "$key"
fi

key=$(digest src/rswa_msgs/CMakeLists.txt src/rswa_msgs/package.xml src/rswa_msgs/msg/*.msg)
if ! up_to_date msgs "$key" || [ ! -d "$VENV/lib/python3.11/site-packages/rswa_msgs" ]; then
  log "building rswa_msgs into the venv"
  build=$ROOT/build/rswa_msgs
  mkdir -p "$ROOT/build"
  rm -rf "$build"
  export PATH=$VENV/bin:$PATH
  cmake -S src/rswa_msgs -B "$build" -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF \
    -DCMAKE_INSTALL_PREFIX="$VENV" -DCMAKE_PREFIX_PATH="$VENV" -DPython3_EXECUTABLE="$VENV/bin/python" \
    >"$ROOT/build/rswa_msgs.log" 2>&1 || { tail -40 "$ROOT/build/rswa_msgs.log"; exit 1; }
  { cmake --build "$build" -j"$(nproc)" && cmake --install "$build"; } >>"$ROOT/build/rswa_msgs.log" 2>&1 \
    || { tail -40 "$ROOT/build/rswa_msgs.log"; exit 1; }
  mark msgs "$key"
fi

PKGS=(); for setup in src/*/setup.py; do PKGS+=("$(basename "$(dirname "$setup")")"); done  # every Python package
SETUPS=(); for p in "${PKGS[@]}"; do SETUPS+=("src/$p/setup.py"); done
key=$(digest "${SETUPS[@]}")
if ! up_to_date pkgs "$key"; then
  log "installing ${PKGS[*]} (editable)"
  "${PIP[@]}" install --no-deps --no-build-isolation "${PKGS[@]/#/-esrc/}" \
    2> >(grep -v "is ignored: it is neither a file nor a directory" >&2)
  mark pkgs "$key"
fi
# Debian's docker-compose validates docker/compose.yaml offline in the tests (no engine needed).
if ! command -v docker-compose >/dev/null && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  log "installing docker-compose (Debian) for the compose-file test"
  { DEBIAN_FRONTEND=noninteractive apt-get install -y -q docker-compose >/dev/null 2>&1 ||
    { apt-get update -q >/dev/null 2>&1 && DEBIAN_FRONTEND=noninteractive apt-get install -y -q docker-compose >/dev/null 2>&1; }; } ||
    log "docker-compose could not be installed; its test will be skipped"
fi
log "ready: $VENV"
