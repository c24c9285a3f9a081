#!/usr/bin/env bash
# Set-up command 1: install what is needed, then run the main job into results/main/.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/bootstrap.sh"
cd "$ROOT"
export OMP_NUM_THREADS=1
mkdir -p results/main
"$ROOT/.venv/bin/cosim" verify --json results/main/verify.json
"$ROOT/.venv/bin/cosim" bench --json results/main/bench.json
