#!/usr/bin/env bash
# Installs everything the project needs on a fresh Debian 12 machine and is a no-op when it is all there:
#   1. Debian packages (compilers, Simbody, SUNDIALS, Eigen, NLopt, pybind11),
#   2. the Python environment in .venv with the project installed in place (this compiles the C++ plant),
#   3. the FMUs into fmus/ (when the FMU toolchain is present).
# Without root it prints the exact apt-get command to run and stops.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

APT_PACKAGES=(build-essential cmake ninja-build unzip valgrind
              libsimbody-dev libsundials-dev libeigen3-dev libnlopt-cxx-dev libnlopt-dev pybind11-dev
              python3 python3-venv python3-dev)

missing=()
for pkg in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
done
if [ "${#missing[@]}" -gt 0 ]; then
  if [ "$(id -u)" -ne 0 ]; then
    echo "bootstrap: missing Debian packages: ${missing[*]}" >&2
    echo "bootstrap: run this as root, then run this script again:" >&2
    echo "  apt-get update && apt-get install -y ${missing[*]}" >&2
    exit 1
  fi
  echo "bootstrap: installing Debian packages: ${missing[*]}"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
fi

VENV="$ROOT/.venv"
if [ ! -x "$VENV/bin/python" ]; then
  echo "bootstrap: creating the Python environment in .venv"
  python3 -m venv "$VENV"
fi
PY="$VENV/bin/python"

# Re-install only when something that the install depends on changed.
stamp_inputs() {
  cat pyproject.toml CMakeLists.txt
  find plant -type f \( -name '*.cpp' -o -name '*.hpp' -o -name '*.h' -o -name 'CMakeLists.txt' \) -print0 2>/dev/null \
    | sort -z | xargs -0 -r cat
}
STAMP="$VENV/.terrain_cosim_install_stamp"
want="$(stamp_inputs | sha256sum | cut -d' ' -f1)"
have="$(cat "$STAMP" 2>/dev/null || true)"
if [ "$want" != "$have" ]; then
  echo "bootstrap: installing Python dependencies and building the native plant (a few minutes the first time)"
  "$PY" -m pip install -q --upgrade pip
  "$PY" -m pip install -q "scikit-build-core>=0.10" "pybind11>=2.11" "cmake>=3.18" ninja
  "$PY" -m pip install -q --no-build-isolation -e ".[test]"
  echo "$want" > "$STAMP"
fi

# 3. FMUs (each FMU build is itself incremental).
if [ -f "$ROOT/fmus/build.py" ]; then
  echo "bootstrap: building FMUs"
  OMP_NUM_THREADS=1 "$VENV/bin/cosim" fmus build
fi
