#!/usr/bin/env bash
# Set-up command 1: install what is needed, then run the main job into results/main/:
#   1. the flagship co-simulation: RABBIT climbing 5 cm stairs for 10 steps, io_nmpc_rabbit.fmu (IO-NMPC, A.12)
#      against plant_rabbit.fmu (Simbody + CVODE hybrid plant), with its plots;
#   2. the same climb with IO-L (A.10), the R9 pair (10 cm ascent, mu = 0.9, torque limit) and the R10 pair
#      (swing-foot bound (A.18) on flat ground);
#   3. ALIP-MPC against the reduced ALIP plant with a friction drop announced at t = 10.1 s (thesis Fig 3.5),
#      and the horizon sweep N_s = 2 vs 8;
#   4. the Appendix A figures and the stick-figure animation of the climb, from these plant runs;
#   5. Cassie walking 0.5 m/s on flat ground for 4 s (plant_cassie.fmu + walking_cassie.fmu +
#      alip_mpc.fmu), the same walk with alip_1step.fmu, their walking figures (velocity, friction ratio, slip,
#      footholds) and a 3D stick-figure GIF of the MPC walk (about 4 min per walk on a loaded 2-core machine);
#   6. the flagship Cassie result R2 (thesis Fig 3.4b): sideways downhill at 0.5 m/s on an 11 deg lateral slope,
#      ALIP-MPC and ALIP-1step, 10 s each (a fall ends a run early; it is a result, not a failed step), with
#      their figures (velocity, footholds) and a 3D stick-figure GIF of the ALIP-MPC walk on the slope;
#   7. the quick tier of the verification report (every check except the long plant runs; `cosim verify` runs
#      them all), printed check by check as it goes, after every result above is written.
# The exit status is non-zero if any step fails; every step still runs.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
STARTED=$SECONDS
bash "$ROOT/scripts/bootstrap.sh" || exit 1
cd "$ROOT"
echo "main: set-up done in $((SECONDS - STARTED)) s"
export OMP_NUM_THREADS=1
OUT=results/main
mkdir -p "$OUT"
COSIM="$ROOT/.venv/bin/cosim"
status=0
step() { echo; echo "== $*"; "$@" || { echo "main: step failed: $*" >&2; status=1; }; }

for s in rabbit_stairs_ascent_h050p0mm_v050_ionmpc rabbit_stairs_ascent_h050p0mm_v050_iol \
         rabbit_stairs_r9_friction_ionmpc rabbit_stairs_r9_friction_iol \
         rabbit_flat_r10_swing_ionmpc rabbit_flat_r10_swing_iol alip_mpc_friction_drop; do
  step "$COSIM" run "$s" --out "$OUT/$s"
  echo "main: $s written to $OUT/$s at $((SECONDS - STARTED)) s"
done
step "$COSIM" sweep cosim/scenarios/sweeps/alip_mpc_horizon.toml --out "$OUT/alip_mpc_horizon"
step "$ROOT/.venv/bin/python" -m experiments.rabbit_plots --out "$OUT/appendix_a" --results "$OUT"
CASSIE_STOP_TIME=4.0
for s in mpc 1step; do
  run="cassie_walk_flat"; [ "$s" = 1step ] && run="cassie_walk_flat_1step"
  step "$COSIM" run "$run" --set scenario.stop_time=$CASSIE_STOP_TIME --out "$OUT/cassie_walk_flat_$s"
  echo "main: $run written to $OUT/cassie_walk_flat_$s at $((SECONDS - STARTED)) s"
done
step "$ROOT/.venv/bin/python" -m experiments.walking_plots "$OUT/cassie_walk_flat_mpc" "$OUT/cassie_walk_flat_1step" \
     --label ALIP-MPC --label ALIP-1step --out "$OUT/cassie_walk_figures"
step "$ROOT/.venv/bin/python" -m experiments.animation "$OUT/cassie_walk_flat_mpc" \
     --out "$OUT/cassie_walk_flat_mpc/cassie_walk.gif"
step "$ROOT/.venv/bin/python" -m experiments.cassie_results --run --only r2 --dir "$OUT/cassie_r" --summary
echo "main: R2 written to $OUT/cassie_r at $((SECONDS - STARTED)) s"
step "$ROOT/.venv/bin/python" -m experiments.animation "$OUT/cassie_r/r2_mpc" --out "$OUT/cassie_r/r2_mpc/cassie_r2.gif"
step "$COSIM" verify --quick --json "$OUT/verify.json"
echo
echo "main: results in $OUT/ (each run: timeseries.csv, events.csv, metrics.json, plots/)"
exit $status
