"""The ALIP-family ports that the ALIP FMUs (alip_model, impact_map, alip_1step, alip_mpc) declare alike
(docs/architecture.md, "Conventions"): the state names and units of ``x = [x_c, y_c, L_x, L_y]`` and the robot
parameters and slope inputs with the same meaning in each."""
from fmus.toolchain import Integer, Real

STATE = ("x_c", "y_c", "L_x", "L_y")
UNIT = {"x_c": "m", "y_c": "m", "L_x": "kg.m2/s", "L_y": "kg.m2/s"}

MASS = Real("m", "parameter", "total mass", "kg", start=31.8852, min=1e-6)
COM_HEIGHT = Real("z_H", "parameter", "CoM height above the ground plane (3.7)", "m", start=0.8, min=1e-6)
STEP_DURATION = Real("T_s", "parameter", "step duration", "s", start=0.3, min=1e-6)
GRAVITY = Real("g", "parameter", "gravitational acceleration", "m/s2", start=9.81, min=1e-6)
IMPACT_MODEL = Integer("impact_model", "parameter", "impact map: 0 = (3.12), 1 = slope-aware (4.12)", start=0,
                       min=0, max=1, allowed=(0, 1))
SLOPES = (Real("k_x", "input", "ground slope tan(alpha_x), sagittal", "1", start=0.0),
          Real("k_y", "input", "ground slope tan(alpha_y), lateral", "1", start=0.0))
