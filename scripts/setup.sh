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
# the message package clamp_interfaces (src/clamp_interfaces: .msg files generated from clamp_io.topics) built with
# CMake + rosidl and installed into the venv's prefix, where the ROS wheels are (.venv/lib: the typesupport
# libraries, on the LD_LIBRARY_PATH the wheels' bootstrapper sets; site-packages: the Python classes;
# share/ament_index: found with AMENT_PREFIX_PATH=.venv). Rebuilt when its files change; a failed build fails the
# set-up with the build's log
ifaces_stamp=.venv/.clamp-interfaces-$(cat src/clamp_interfaces/package.xml src/clamp_interfaces/CMakeLists.txt \
  src/clamp_interfaces/msg/*.msg | sha256sum | cut -c1-16)
if [ ! -f "$ifaces_stamp" ]; then
  venv=$(pwd)/.venv
  log=build/clamp_interfaces.log
  mkdir -p build
  echo "setup: building clamp_interfaces (2-6 min here; log: $log)"
  started=$(date +%s)
  rm -rf build/clamp_interfaces
  if ! { AMENT_PREFIX_PATH="$venv" CMAKE_PREFIX_PATH="$venv" PATH="$venv/bin:$PATH" \
           .venv/bin/cmake -S src/clamp_interfaces -B build/clamp_interfaces -DCMAKE_INSTALL_PREFIX="$venv" \
             -DPython3_EXECUTABLE="$venv/bin/python" -DBUILD_TESTING=OFF \
         && PATH="$venv/bin:$PATH" .venv/bin/cmake --build build/clamp_interfaces -j "$(nproc)" \
         && .venv/bin/cmake --install build/clamp_interfaces; } > "$log" 2>&1; then
    tail -n 40 "$log" >&2
    echo "setup: FAILED to build clamp_interfaces (full log: $log)" >&2
    exit 1
  fi
  if ! .venv/bin/python -c 'import clamp_interfaces.msg as m; m.PlantAnalog()' >> "$log" 2>&1; then
    tail -n 20 "$log" >&2
    echo "setup: FAILED: clamp_interfaces was built but the venv's Python cannot load it (log: $log)" >&2
    exit 1
  fi
  rm -f .venv/.clamp-interfaces-*
  touch "$ifaces_stamp"
  echo "setup: clamp_interfaces built in $(( $(date +%s) - started )) s"
fi
# the 1 kHz modules compiled in place (scripts/build_ext.py: only what changed); a failed build fails the set-up,
# CLAMP_PURE_PYTHON=1 asks for the pure-Python build instead
.venv/bin/python scripts/build_ext.py
