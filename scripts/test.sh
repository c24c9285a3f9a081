#!/usr/bin/env bash
# Set-up command 2: install what is needed, then run the whole test suite (unit, verification, FMU, co-simulation)
# on every core (pytest-xdist, work stealing), printing the 30 slowest tests at the end.
# Arguments go to pytest after these defaults, so they override them: `-n 0` runs in one process,
# `-m "not slow"` leaves out the long plant runs, `--full` runs every check at its full length.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/bootstrap.sh"
cd "$ROOT"
export OMP_NUM_THREADS=1
exec "$ROOT/.venv/bin/python" -m pytest -n "${PYTEST_WORKERS:-auto}" --dist worksteal --durations=30 "$@"
