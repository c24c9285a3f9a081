"""Benchmark of the generated kinematics C (models/kinematics.py, models/kinematics_c.py): what a walking
controller evaluates every control step, side by side with MuJoCo computing the same quantities."""
from __future__ import annotations

import tempfile

import numpy as np

from cosim.benchmarks.registry import Samples, benchmark, time_call

TOES = ("left-toe", "right-toe")


@benchmark("kinematics.cassie_toes_com_c_eval", unit="us")
def cassie_toes_com_c_eval():
    """One call of Cassie's generated C for both toe positions and Jacobians (3 x 32), the CoM and its
    Jacobian, microseconds, timed inside C (30 repeats of 2000 calls at the reference pose). Baseline: MuJoCo
    4 on the generated MJCF, mj_kinematics + mj_comPos + two mj_jacGeom + mj_jacSubtreeCom, called from Python
    (so it carries 5 Python calls)."""
    import mujoco

    from models.kinematics import Kinematics
    from models.kinematics_c import CompiledKinematics
    from models.mjcf import load_mujoco, reference_qpos
    from plant.robot import reference_configuration

    k = Kinematics("cassie")
    outputs = {}
    for toe in TOES:
        outputs[f"p_{toe}"], outputs[f"J_{toe}"] = k.contact_position(toe), k.contact_jacobian(toe)
    f = k.function("toes_com", {**outputs, "com": k.com(), "J_com": k.com_jacobian()})
    q = np.array(reference_configuration(k.data.source, k.coordinate_names))
    with tempfile.TemporaryDirectory() as tmp:
        c_file, _ = k.generate_c([f], tmp, "cassie_bench")
        lib = CompiledKinematics(c_file, "cassie_bench", [f])
        ours = [lib.time_per_call("toes_com", q, calls=2000) * 1e6 for _ in range(30)]

    m, data = load_mujoco("cassie")
    d = mujoco.MjData(m)
    d.qpos[:] = reference_qpos(data)
    geoms = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, t) for t in TOES]
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))

    def mujoco_set():
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        for g in geoms:
            mujoco.mj_jacGeom(m, d, jp, jr, g)
        mujoco.mj_jacSubtreeCom(m, d, jp, 0)

    base = time_call(mujoco_set, repeats=30, inner=2000)
    return Samples(ours, baseline="mujoco mj_kinematics + mj_comPos + 2 mj_jacGeom + mj_jacSubtreeCom (from Python)",
                   baseline_values=base)
