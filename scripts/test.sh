#!/usr/bin/env bash
# Set-up command 2: install what is needed, then run the whole test suite (unit, verification, FMU, co-simulation).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/bootstrap.sh"
cd "$ROOT"
export OMP_NUM_THREADS=1
exec "$ROOT/.venv/bin/python" -m pytest "$@"
