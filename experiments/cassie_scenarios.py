"""Generate the bundled Cassie walking scenarios: ``python -m experiments.cassie_scenarios``.

Every scenario runs the plant ``plant_cassie.fmu`` from Cassie's static standing equilibrium on the terrain under
its feet (``controllers/standing.py`` on the plant's own terrain; the values are data computed here), the walking
law ``walking_cassie.fmu`` (1 kHz) and a foot placement, ``alip_mpc.fmu`` (250 Hz, thesis Sect. 3.6) or the
one-step ALIP placement ``alip_1step.fmu`` (the thesis's baseline: it and the walking law are told flat ground, the
slope-aware outputs (3.22)/(3.23) being the ALIP-MPC controller's; its own scenario: the MPC's parameters ``robot``, ``N_s``,
``per_step_terrain`` are not variables of ``alip_1step.fmu``, so ``--controller`` cannot swap it in). The
velocity commands rise from 0 over ``ramp_s`` (a standing start: a step command makes the first foot placement
step backwards and the speed run away, measured with the Python loop).

* ``cassie_walk_flat`` (+ ``_1step``, ``_lateral``, ``_turn``): 0.5 m/s forward on flat ground, the same with the
  one-step placement, lateral 0.3 m/s, turning 0.3 rad/s.
* ``cassie_r1_*``, ..., ``cassie_r5_*``: the thesis results R1-R5 of docs/architecture.md (issue 19), listed in
  :data:`WALKS` with their terrain (the plant's terrain is the scenario's ``[terrain]``, ``terrain_parameters =
  true``; the terrain source, probed at the stance contact, drives the slopes the MPC and the walking law see).

Fall detection (every scenario): the CoM closer than 0.55 m above the stance contact (the plant's ``com_rel_z``,
valid on slopes, where the world height is not), or the pelvis tilted by more than :data:`TILT_RAD` from upright
(the rules on the pelvis quaternion below). Events: impacts, steps, MPC status, and every contact point's change
to slip (``mode_* = 2``, kind ``slip``); the MPC's mu input is logged. Regenerate whenever the robot file or the
equilibrium solver changes; ``tests/test_cosim_scenario.py`` checks that the files equal this generator's output.
"""
from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "cosim" / "scenarios"
STANDING_DATA = Path(__file__).resolve().parents[1] / "models" / "data" / "walking_cassie_standing.toml"

FOOT_PLACEMENT = {
    # name: (FMU, its parameters besides mu and the commands, description in the header)
    "mpc": ("alip_mpc.fmu", "robot = 0, N_s = {N_s}, per_step_terrain = {per_step}, ",
            "alip_mpc.fmu\n# (foot placement (3.16), N_s = {N_s}, 250 Hz)"),
    "1step": ("alip_1step.fmu", "", "alip_1step.fmu\n# (the one-step ALIP foot placement, 250 Hz, told flat ground, as is the walking law: the thesis's baseline ignores the slope)"),
}

#: Tilt of the pelvis (rad) beyond which a run is a fall. With the pelvis quaternion (w, x, y, z), the tilt of its
#: z axis from vertical is 2 asin(sqrt(x^2 + y^2)); the scenario's band rules |x| > sin(TILT_RAD / 2) or |y| >
#: sin(TILT_RAD / 2) therefore never fire below a tilt of TILT_RAD and always fire by 2 asin(sqrt(2) sin(TILT_RAD /
#: 2)) (0.72 rad for 0.5). Walking Cassie keeps the pelvis within 0.1 rad (torso pitch RMS 0.024 rad measured).
TILT_RAD = 0.5
FALL_HEIGHT_M = 0.55   # CoM above the stance contact (the walking height z_H is 0.8 m)

HORIZON = 8            # the MPC's per-step terrain inputs mu_0..mu_7 (fmus/alip_mpc)
T_STEP = 0.3           # s, the nominal step duration (models/data/alip_cassie.toml), for the horizon schedule
RESIDUAL_BOUND = 1e-10  # the equilibrium's residual stated in each header (its last digits vary between runs)


@dataclass(frozen=True)
class Walk:
    """One bundled walk: commands, terrain (``[[terrain.patches]]`` entries), foot placement."""

    name: str
    title: str                       # what the header says
    v_x: float = 0.0
    v_y: float = 0.0
    turn_rate: float = 0.0
    patches: tuple = ({"mu": 1.0},)  # TOML tables: k_x, k_y, z_0, mu, x, y
    foot_placement: str = "mpc"
    N_s: int = 4
    mu_told: float | None = 1.0      # the MPC's mu (a constant input); None: the terrain's mu at the stance foot
    friction_ahead: tuple | None = None  # (x_drop, mu after): the MPC's horizon told by a time schedule
    stop_time: float = 10.0
    ramp_s: float | None = None      # default: 1.5 s per 0.5 m/s, at least 1.5 s
    mpc_settings: tuple = ()         # further alip_mpc.fmu parameters, (name, value) pairs
    notes: tuple = field(default_factory=tuple)

    def ramp(self) -> float:
        return self.ramp_s if self.ramp_s is not None else max(1.5, 3.0 * math.hypot(self.v_x, self.v_y))


def _deg(a: float) -> float:
    return math.tan(math.radians(a))


def _incline(axis: str, start: float, deg: float, mu: float = 1.0) -> tuple:
    """Flat ground up to ``axis = start``, then a ``deg`` incline rising along ``axis`` (continuous at start)."""
    k = _deg(deg)
    return ({"mu": mu, axis: [-math.inf, start]},
            {f"k_{axis}": k, "z_0": -k * start, "mu": mu, axis: [start, math.inf]})


#: R4's ground friction. Chosen by measurement with the walking law's desired heading frame (session 9,
#: docs/walking.md, "Session 9"): the law's own stance friction demand is high (on flat ground the stance foot's
#: largest point ratio is 0.40 p95, twice the ALIP's 0.19-0.22: its line foot's toe slips in yaw), so the ground
#: must leave the law room to start and walk, and the 1 m/s lateral gait of an MPC told mu = 1.0 must exceed it.
#: Measured (10 s, told the true mu / told 1.0, both with the margin below): 0.6 walks / walks (no contrast); 0.55
#: walks / falls at 1.155 s; 0.5 falls at 3.444 s / 2.306 s; 0.45 falls at 6.857 s / 2.417 s. So 0.55, the one
#: value where the thesis's contrast shows, 0.05 above a ground on which the true-mu run falls too. The 1 m/s
#: lateral ALIP gait (alip_closed_loop_flat, v_y_des = 1.0) keeps |y_c| <= 0.316 m, an ALIP ratio 0.40: with the
#: margin, told 0.55 bounds the ALIP ratio by 0.31 and binds it, told 1.0 (0.56) does not.
R4_MU = 0.55

#: The plant FMU's integrator in every walk (plant FMU parameter ``method``: 2 = ARKODE's explicit Runge-Kutta pair
#: dp5, a one-step method; docs/plant.md, "A one-step method"). Measured on a 2 s replay of the flat walk's plant
#: inputs against an Adams run at rtol 1e-11: error 2.1e-4 at 2 s against the default Adams' 0.087, with 1.75 times
#: fewer solves (the walking law's torques jump at every 1 ms input, and Adams restarts at order 1 after each).
PLANT_METHOD = 2

#: The ALIP-MPC's friction margin in R3 and R4 (alip_mpc.fmu ``mu_margin``: the slip bounds (3.20) use mu / 1.8),
#: the under-approximated mu the thesis recommends after (3.20), sized by measurement: on the flat walk
#: (cassie_walk_flat, 10 s, single support 50 ms after each touchdown on) the stance foot's largest point friction
#: ratio, the one that decides a slip, is 0.387 at its 95th percentile where the ALIP's (3.18) demand at the same
#: samples is 0.217 (1.78 times; docs/walking.md, "Friction demand").
FRICTION_MARGIN = 1.8

#: R5's foot-placement bounds (alip_mpc.fmu ``u_x_max``, ``x_com_max``). The data file's |u_x| <= 0.25 m (the
#: public controller passes ufp_x_max / 2 = 0.25 m) caps the periodic speed at u_x / T_s = 0.83 m/s at T_s = 0.3 s,
#: below the thesis's Cassie walks at the same T_s (Sect. 3.7: 1.5 m/s up 6 deg, Sect. 3.7.1; up to 2.1 m/s, Fig
#: 3.6c; 1.0 m/s up 22 deg and onto 13 deg), which need |u_x| >= 0.45 m and |x_c| up to 0.225 m. R5 takes the
#: public code's ufp_x_max = 0.5 m itself (its comment: "max is 0.8 with ratio = 1") and its mechanical rule
#: x_c,max = ufp_max / 2 (formulate_alip_mpc_fp_opt.m) = 0.25 m; the default stays 0.25 m, the bound under which
#: the thesis's Fig 3.5 restricts the 2-step horizon (mpc.friction_drop_horizon).
R5_BOUNDS = (("u_x_max", 0.5), ("x_com_max", 0.25))

WALKS = (
    Walk("cassie_walk_flat", "forward at 0.5 m/s on flat ground", v_x=0.5, stop_time=4.5),
    Walk("cassie_walk_flat_1step", "forward at 0.5 m/s on flat ground", v_x=0.5, foot_placement="1step",
         stop_time=4.5),
    Walk("cassie_walk_flat_lateral", "sideways at 0.3 m/s on flat ground", v_y=0.3, stop_time=4.5),
    Walk("cassie_walk_flat_turn", "forward at 0.5 m/s turning at 0.3 rad/s on flat ground", v_x=0.5,
         turn_rate=0.3, stop_time=4.5),
    # R1 (Fig 3.4a): 5 deg lateral slope, zero command
    Walk("cassie_r1_lateral_slope5", "in place (zero command) on a 5 deg lateral slope (R1, Fig 3.4a)",
         patches=({"k_y": _deg(5.0), "mu": 1.0},)),
    Walk("cassie_r1_lateral_slope5_1step", "in place (zero command) on a 5 deg lateral slope (R1, Fig 3.4a)",
         patches=({"k_y": _deg(5.0), "mu": 1.0},), foot_placement="1step"),
    # R2 (Fig 3.4b): 11 deg lateral slope, walking downhill sideways at 0.5 m/s
    Walk("cassie_r2_lateral_slope11", "sideways downhill at 0.5 m/s on an 11 deg lateral slope (R2, Fig 3.4b)",
         v_y=-0.5, patches=({"k_y": _deg(11.0), "mu": 1.0},)),
    Walk("cassie_r2_lateral_slope11_1step",
         "sideways downhill at 0.5 m/s on an 11 deg lateral slope (R2, Fig 3.4b)",
         v_y=-0.5, patches=({"k_y": _deg(11.0), "mu": 1.0},), foot_placement="1step"),
    # R3 (Fig 3.5): the friction drops to 0.2 ahead; N_s = 8 here, N_s = 2 by --set
    Walk("cassie_r3_friction_drop",
         "forward at 0.5 m/s on flat ground onto mu = 0.2 from x = 3 m (R3, Fig 3.5)", v_x=0.5,
         patches=({"mu": 1.0, "x": [-math.inf, 3.0]}, {"mu": 0.2, "x": [3.0, math.inf]}), N_s=8,
         mu_told=None, friction_ahead=(3.0, 0.2), mpc_settings=(("mu_margin", FRICTION_MARGIN),),
         notes=("N_s = 2: --set components.controller.parameters.N_s=2",)),
    # R4 (Figs 3.14/3.15): 1 m/s lateral on low friction; the MPC told the true mu here, mu = 1.0 by --set
    Walk("cassie_r4_low_friction", f"sideways at 1.0 m/s on flat ground with mu = {R4_MU} (R4, Figs 3.14/3.15)",
         v_y=1.0, patches=({"mu": R4_MU},), mu_told=R4_MU, mpc_settings=(("mu_margin", FRICTION_MARGIN),),
         notes=("the MPC told mu = 1.0: --set components.controller.parameters.mu=1.0",)),
    # R5 (Sect. 3.7.1, Figs 3.10-3.13): steep walks
    Walk("cassie_r5_forward_slope6", "forward uphill at 1.5 m/s on a 6 deg incline (R5)", v_x=1.5,
         patches=({"k_x": _deg(6.0), "mu": 1.0},), mpc_settings=R5_BOUNDS),
    Walk("cassie_r5_lateral_slope13", "sideways uphill at 0.5 m/s on a 13 deg lateral incline (R5)", v_y=0.5,
         patches=({"k_y": _deg(13.0), "mu": 1.0},), mpc_settings=R5_BOUNDS),
    Walk("cassie_r5_forward_slope22", "forward uphill at 1.0 m/s on a 22 deg incline (R5)", v_x=1.0,
         patches=({"k_x": _deg(22.0), "mu": 1.0},), mpc_settings=R5_BOUNDS),
    Walk("cassie_r5_lateral_slope22", "sideways uphill at 0.3 m/s on a 22 deg lateral incline (R5)", v_y=0.3,
         patches=({"k_y": _deg(22.0), "mu": 1.0},), mpc_settings=R5_BOUNDS),
    Walk("cassie_r5_forward_onto_slope13",
         "forward at 1.0 m/s from flat ground onto a 13 deg incline at x = 2 m (R5, Figs 3.10/3.11)", v_x=1.0,
         patches=_incline("x", 2.0, 13.0), mpc_settings=R5_BOUNDS),
    Walk("cassie_r5_lateral_onto_slope13",
         "sideways at 0.5 m/s from flat ground onto a 13 deg lateral incline at y = 1.5 m (R5, Figs 3.12/3.13)",
         v_y=0.5, patches=_incline("y", 1.5, 13.0), mpc_settings=R5_BOUNDS),
)


def _patch_contains(patch: dict, x: float, y: float) -> bool:
    bx, by = patch.get("x", [-math.inf, math.inf]), patch.get("y", [-math.inf, math.inf])
    return bx[0] <= x <= bx[1] and by[0] <= y <= by[1]


def _plant_terrain(patches: tuple) -> dict:
    """The plant's terrain dict (``plant.Plant(terrain=...)``) of the scenario's patches."""
    rows = []
    for p in patches:
        bx, by = p.get("x", [-1e300, 1e300]), p.get("y", [-1e300, 1e300])
        rows.append({"x_min": max(bx[0], -1e300), "x_max": min(bx[1], 1e300), "y_min": max(by[0], -1e300),
                     "y_max": min(by[1], 1e300), "z0": p.get("z_0", 0.0), "k_x": p.get("k_x", 0.0),
                     "k_y": p.get("k_y", 0.0), "mu": p.get("mu", 1.0)})
    return {"kind": "patches", "patch": rows}


@lru_cache(maxsize=None)
def standing_on(k_x: float, k_y: float):
    """(plant, static equilibrium) of Cassie standing upright on the plane z = k_x x + k_y y
    (``controllers.standing.cassie_standing_on_plane``), solved once per plane for all the walks that start on it."""
    from controllers.standing import cassie_standing_on_plane

    return cassie_standing_on_plane(k_x, k_y)


def _fmt(v) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return repr(float(v))


def _nominal_x(t: float, v: float, ramp: float) -> float:
    """Distance walked at time t by a command ramped from 0 to v over ``ramp`` s, then held."""
    return v * t * t / (2.0 * ramp) if t < ramp else v * ramp / 2.0 + v * (t - ramp)


def horizon_schedule(w: Walk) -> list[tuple[float, str, float]]:
    """(time, variable, value) of the MPC's per-step friction inputs mu_j when the friction drops ahead: during
    nominal step k (t in [k T_s, (k + 1) T_s)) the foot placement u_j lands at the end of step k + j, at the
    nominal CoM position then plus half a nominal step; mu_j is the low value if that point is past the drop.
    The horizon is told by time (the thesis informs the controller at t = 10.1 s, Fig 3.5); the real steps end
    on touchdown (about 0.30 s measured), so the schedule runs a few ms per step behind a slower walk. Only
    changes are scheduled, at most one input per step (the start values are parameters: each input set is one
    MPC solve, tests/test_mpc_solve_count.py)."""
    x_drop, mu_low = w.friction_ahead
    ramp, out, current = w.ramp(), [], [w.patches[0]["mu"]] * HORIZON   # the start values (horizon_start)
    for k in range(int(w.stop_time / T_STEP) + 1):
        for j in range(HORIZON):
            t_land = (k + j + 1) * T_STEP
            x = _nominal_x(t_land, w.v_x, ramp) + w.v_x * T_STEP / 2.0
            mu = mu_low if x >= x_drop else w.patches[0]["mu"]
            if mu != current[j]:
                out.append((round(k * T_STEP, 6), f"controller.mu_{j}", mu))
                current[j] = mu
    return out


def scenario_text(w: Walk) -> str:
    """TOML text of the walk ``w``."""
    from fmus.walking_cassie.declaration import fmu_name

    start = next(p for p in w.patches if _patch_contains(p, 0.0, 0.0))
    mu0 = start.get("mu", 1.0)
    p, eq = standing_on(start.get("k_x", 0.0), start.get("k_y", 0.0))
    if not eq.residual < RESIDUAL_BOUND:
        raise RuntimeError(f"{w.name}: the standing equilibrium's residual {eq.residual:.2e} is not below "
                           f"{RESIDUAL_BOUND:.0e}")
    q0 = ", ".join(f"q0_{fmu_name(n)} = {float(v)!r}" for n, v in zip(p.core.coordinate_names, eq.q))
    flat = len(w.patches) == 1 and not w.patches[0].get("k_x") and not w.patches[0].get("k_y")
    plant_terrain = f"terrain_kind = 0, mu = {mu0!r}, " if flat else ""
    fp_fmu, fp_params, fp_doc = FOOT_PLACEMENT[w.foot_placement]
    per_step = 1 if w.friction_ahead else 0
    fp_params = fp_params.format(N_s=w.N_s, per_step=per_step)
    fp_params += "".join(f"{k} = {v!r}, " for k, v in w.mpc_settings)
    fp_doc = fp_doc.format(N_s=w.N_s)
    mu_param = f"mu = {w.mu_told!r}, " if w.mu_told is not None else ""
    if w.friction_ahead:
        mu_param += "".join(f"mu_{j} = {w.patches[0]['mu']!r}, " for j in range(HORIZON))
    ramp_s = w.ramp()
    commands = [(target, goal) for target, goal in
                (("controller.v_x_des", w.v_x), ("controller.v_y_des", w.v_y), ("walking.turn_rate", w.turn_rate))
                if goal != 0.0]
    schedule = [(0.1 * k, target, goal * 0.1 * k / ramp_s) for target, goal in commands
                for k in range(1, int(round(ramp_s / 0.1)) + 1)]
    schedule += horizon_schedule(w) if w.friction_ahead else []
    sched = "\n".join(f"[[schedule]]\ntime = {t:.3f}\nset = \"{target}\"\nvalue = {value!r}\n"
                      for t, target, value in schedule)
    patches = "\n".join("[[terrain.patches]]\n" + "\n".join(f"{k} = {_fmt(v)}" for k, v in pt.items()) + "\n"
                        for pt in w.patches)
    # the one-step baseline of [8] is told flat ground, foot placement and virtual constraints alike (thesis
    # Sect. 3.5, Fig 3.4: "the lack of slope information in the ALIP-1step controller"; the slope-aware outputs
    # (3.22)/(3.23) are the ALIP-MPC controller's): the k_x, k_y of alip_1step.fmu and of the walking law stay 0
    slope_conn = ('[[connections]]\nfrom = "terrain"\nto = "walking"\nmatch = "k_*"\n'
                  '[[connections]]\nfrom = "terrain"\nto = "controller"\nmatch = "k_*"\n'
                  if w.foot_placement == "mpc" else "")
    # the walk summaries read the ground's mu (terrain.mu); with nothing connected to the terrain (the 1-step
    # baseline told mu) it is logged by name
    log_terrain = ', "terrain.mu"' if w.foot_placement != "mpc" else ""
    mu_conn = "" if w.mu_told is not None else ('[[connections]]\nfrom = "terrain.mu"\nto = "controller.mu"\n')
    told = (f"the MPC is told mu = {w.mu_told}" if w.mu_told is not None else
            "the MPC reads mu under the stance foot from the terrain source")
    if w.friction_ahead:
        told += (f" and the friction of each horizon step (per_step_terrain = 1, mu_j by a time schedule from the"
                 f"\n# nominal gait: mu = {w.friction_ahead[1]} where a step lands past x = {w.friction_ahead[0]} m)")
    settings_note = {"mu_margin": "the slip bounds (3.20) use mu / {v} (a measured margin)",
                     "u_x_max": "|u_x| <= {v} m", "x_com_max": "|x_c| <= {v} m"}
    notes = "".join(f"\n# {n}." for n in w.notes)
    if w.mpc_settings:
        notes += "\n# The ALIP-MPC: " + ", ".join(settings_note[k].format(v=v) for k, v in w.mpc_settings) + "."
    sin_half = math.sin(TILT_RAD / 2.0)
    slip_events = "".join(f'[[events]]\nsignal = "plant.mode_{c}"\nkind = "slip"\non = "equals"\nvalue = 2.0\n'
                          for c in ("left_toe", "left_heel", "right_toe", "right_heel"))
    return f"""# Cassie walks {w.title}: plant_cassie.fmu (Simbody + ARKODE dp5, 1 kHz
# communication), walking_cassie.fmu (virtual constraints (3.22)/(3.23), IK, joint PD; 1 kHz) and {fp_doc}. Gauss-Seidel order MPC -> walking -> plant: the MPC reads the walking
# law's ALIP state of the last base step, the law uses the newest foot placement. The plant starts at the static standing equilibrium on
# its terrain (residual below {RESIDUAL_BOUND:.0e}); the commands ramp from 0 over {ramp_s} s; {told}.
# Fall: CoM below {FALL_HEIGHT_M} m above the stance contact, or the pelvis tilted more than {TILT_RAD} rad (|q_qx| or |q_qy| >
# sin({TILT_RAD} / 2)).{notes}
# Generated by experiments/cassie_scenarios.py; do not edit by hand.

[scenario]
description = "Cassie (plant_cassie.fmu) walking {w.title}: walking_cassie.fmu + {fp_fmu}"
robot = "cassie"
stop_time = {w.stop_time!r}
step = 0.001
algorithm = "gauss-seidel"
order = ["controller", "walking", "plant"]

[components.plant]
fmu = "plant_cassie.fmu"
role = "plant"
terrain_parameters = {"false" if flat else "true"}
parameters = {{ {plant_terrain}method = {PLANT_METHOD}, {q0} }}

[components.walking]
fmu = "walking_cassie.fmu"
role = "walking_controller"

[components.controller]
fmu = "{fp_fmu}"
role = "foot_placement"
step = 0.004
parameters = {{ {fp_params}{mu_param}v_x_des = 0.0, v_y_des = 0.0 }}

# connection groups (docs/scenarios.md): outputs drive the inputs of the same name
[[connections]]
from = "plant"
to = "walking"
match = "q_*"
[[connections]]
from = "plant"
to = "walking"
match = "qd_*"
[[connections]]
from = "plant"
to = "walking"
match = "mode_*"
[[connections]]
from = "walking"
to = "plant"
match = "tau_*"
[[connections]]
from = "walking"
to = "controller"
[[connections]]
from = "controller"
to = "walking"
match = "u_*"
{slope_conn}{mu_conn}
[terrain]
probe_x = "p_st_x"
probe_y = "p_st_y"

{patches}
[signals]
x_c = "walking.x_c"
y_c = "walking.y_c"
L_x = "walking.L_x"
L_y = "walking.L_y"
u_x = "controller.u_x"
u_y = "controller.u_y"
stance = "walking.stance"
status = "controller.status"
p_st_x = "plant.p_st_x"
p_st_y = "plant.p_st_y"
v_x = "plant.com_vx"
v_y = "plant.com_vy"
v_x_des = "controller.v_x_des"
v_y_des = "controller.v_y_des"
com_z = "plant.com_z"
com_rel_z = "plant.com_rel_z"
pelvis_qx = "plant.q_qx"
pelvis_qy = "plant.q_qy"
friction_ratio = "plant.friction_ratio"
impact_count = "plant.impact_count"
steps = "walking.steps"
ik_residual = "walking.ik_residual"

[[stop]]
signal = "com_rel_z"
below = {FALL_HEIGHT_M!r}
reason = "Cassie fell: CoM below {FALL_HEIGHT_M} m above the stance contact"
[[stop]]
signal = "pelvis_qx"
below = {-sin_half!r}
above = {sin_half!r}
reason = "Cassie fell: pelvis tilted more than {TILT_RAD} rad (quaternion x)"
[[stop]]
signal = "pelvis_qy"
below = {-sin_half!r}
above = {sin_half!r}
reason = "Cassie fell: pelvis tilted more than {TILT_RAD} rad (quaternion y)"

[[events]]
signal = "impact_count"
kind = "impact"
on = "rise"
[[events]]
signal = "steps"
kind = "step"
on = "rise"
[[events]]
signal = "status"
kind = "status"
on = "nonzero"
{slip_events}
[logging]
variables = ["*", "controller.mu"{log_terrain}]

[metrics]
settle_time = {ramp_s + 1.0!r}

{sched}"""


def standing_text() -> str:
    """TOML text of ``models/data/walking_cassie_standing.toml``: the standing equilibrium by coordinate name
    (the start of the walking FMU's test cases; the declaration must not import cosim)."""
    p, eq = standing_on(0.0, 0.0)
    rows = "\n".join(f'"{n}" = {float(v)!r}' for n, v in zip(p.core.coordinate_names, eq.q))
    return ("# Cassie's static standing equilibrium on flat ground (controllers/standing.py, mu = 1), coordinates by\n"
            "# name. Generated by experiments/cassie_scenarios.py; do not edit by hand.\n[q]\n" + rows + "\n")


def generated_scenarios() -> dict[Path, str]:
    """Every file this generator writes and its text."""
    out = {SCENARIO_DIR / f"{w.name}.toml": scenario_text(w) for w in WALKS}
    out[STANDING_DATA] = standing_text()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.parse_args(argv)
    for path, text in generated_scenarios().items():
        path.write_text(text)
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
