#!/usr/bin/env bash
# Install physcomp into ./.venv on a fresh machine (Debian/Ubuntu, Python >= 3.10).
# CHOLMOD (scikit-sparse) needs SuiteSparse headers and OpenBLAS from the system; when they cannot
# be installed (no root, no apt) physcomp falls back to scipy's sparse solver automatically.
# The gmsh wheel (the default mesher) links the system's X11/GL client libraries.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
  PKGS="libsuitesparse-dev libopenblas0-pthread libglu1-mesa libxcursor1 libxft2 libxinerama1 libgomp1"
  if ! dpkg -s $PKGS >/dev/null 2>&1; then
    apt-get update -qq && apt-get install -y -qq $PKGS >/dev/null
  fi
fi
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip 2>&1 | grep -v '^WARNING: Location' || true
if ! .venv/bin/python -m pip install -q -e ".[cholmod,dask,test]" 2>&1 | grep -v '^WARNING: Location'; then :; fi
if ! .venv/bin/python -c "import physcomp, sksparse" 2>/dev/null; then
  echo "setup: CHOLMOD unavailable, installing without it (scipy fallback)"
  .venv/bin/python -m pip install -q -e ".[dask,test]" 2>&1 | grep -v '^WARNING: Location' || true
fi
.venv/bin/python -c "import physcomp; print('physcomp', physcomp.__version__, 'installed in .venv')"
