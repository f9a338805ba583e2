#!/usr/bin/env bash
# Install physcomp into ./.venv on a fresh machine (Debian/Ubuntu, Python >= 3.10).
# CHOLMOD (scikit-sparse) needs SuiteSparse headers and OpenBLAS from the system; when they cannot
# be installed (no root, no apt) physcomp falls back to scipy's sparse solver automatically.
# The gmsh wheel (the default mesher) links the system's X11/GL client libraries.
# The solver's loops are compiled ahead of time with numba.pycc (needs a C compiler: gcc).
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
# the solver's loops compiled ahead of time (physcomp.fem.compiled: no numba at a command's start)
if ! .venv/bin/python -m physcomp.fem.compiled; then
  echo "setup: loops not compiled ahead of time (numba compiles them at the first run)"
fi
# bytecode, as a regular install writes it (an editable one leaves it to the first import,
# which never writes it under PYTHONDONTWRITEBYTECODE)
.venv/bin/python -m compileall -q physcomp pipelines physcomp_cli >/dev/null
.venv/bin/python -c "import physcomp; print('physcomp', physcomp.__version__, 'installed in .venv')"
