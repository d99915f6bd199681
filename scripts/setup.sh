#!/usr/bin/env bash
# Set-up (idempotent): the project's virtualenv at .venv with every dependency and all packages.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
stamp=.venv/.clamp-setup-$(cat requirements.txt src/*/setup.py | sha256sum | cut -c1-16)
if [ ! -f "$stamp" ]; then
  .venv/bin/python -m pip install -q --upgrade pip >/dev/null
  .venv/bin/python -m pip install -q -r requirements.txt
  for pkg in clamp_io clamp_plant clamp_reference clamp_controller clamp_analysis clamp_harness; do
    .venv/bin/python -m pip install -q --no-deps --no-build-isolation -e "src/$pkg"
  done
  rm -f .venv/.clamp-setup-*
  touch "$stamp"
fi
# the 1 kHz modules compiled in place (scripts/build_ext.py: only what changed); a failed build fails the set-up,
# CLAMP_PURE_PYTHON=1 asks for the pure-Python build instead
.venv/bin/python scripts/build_ext.py
