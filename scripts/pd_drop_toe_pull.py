"""Issue 18 diagnosis: what pulls the front contact points right after the flat landing of the PD drop.

The 5 cm drop of ``cosim/verification/plant_pd_drop.py`` (free-fall pose, mu = 1, the standing joint PD law with
q_unloaded = the free-fall pose) is stopped right after its first impact (``defer_settle``: every point struck and
sticking). The contact forces of that all-sticking state are then evaluated with the torques held from the flight,
at the same pose at rest with zero torques, with the law recomputed at the post-impact state, and with that law
without its damping term; finally the plant's own mode selection (settle) with the held torques.

Usage: python scripts/pd_drop_toe_pull.py [cassie|digit ...]
"""
from __future__ import annotations

import argparse

import numpy as np


def toe_pull(robot: str) -> dict:
    import plant
    from controllers.standing import standing_guess
    from controllers.standing_pd import standing_controller
    from cosim.verification.plant_3d_contact_checks import equilibrium

    p, eq = equilibrium(robot, 0.0, 1.0)
    q0 = standing_guess(p, robot)
    q0[p.core.coordinate_names.index("z")] += 0.05
    ctl = standing_controller(p, robot, eq, q_unloaded=q0)
    p.set_torques(ctl.torques(q0, np.zeros(p.core.nu)))
    p.set_state(q0, np.zeros(p.core.nu))
    tau_held = ctl.torques(p.q, p.u)
    while p.impact_count == 0:
        tau_held = ctl.torques(p.q, p.u)
        p.set_torques(tau_held)
        p.advance(p.t + 1e-3, stop_on=["impact"], defer_settle=True)
    snap, q, u = p.save(), p.q, p.u
    nq, nu = p.core.nq, p.core.nu
    probe = plant.Plant(robot, terrain=p.terrain)

    def normal_forces(tau, at_rest=False):
        s = np.array(snap)
        if at_rest:
            s[4 + nq:4 + nq + nu] = 0.0  # the speeds of the snapshot (layout: plant/src/snapshot.cpp)
        probe.restore(s)
        probe.set_torques(tau)
        assert all(m == "stick" for m in probe.modes().values())
        return dict(zip(p.contact_names, np.round(probe.core.dynamics()["lambda_n"], 2).tolist()))

    zero = np.zeros(len(p.actuated_joints))
    out = {"t_impact_s": p.t, "kinetic_energy_J": p.kinetic_energy(),
           "pelvis_vz_m_s": float(u[p.core.speed_names.index("vz")]),
           "max_actuated_joint_speed_rad_s": float(max(abs(u[p.core.speed_names.index(j)]) for j in p.actuated_joints)),
           "max_held_torque_N_m": float(np.max(np.abs(tau_held))),
           "held_torques": normal_forces(tau_held),
           "at_rest_zero_torques": normal_forces(zero, at_rest=True),
           "pd_at_post_impact_state": normal_forces(ctl.torques(q, u)),
           "pd_without_damping": normal_forces(ctl.torques(q, np.zeros_like(u)))}
    probe.restore(snap)
    probe.set_torques(tau_held)
    probe.advance(probe.t)  # the consistency pass (settle) with the held torques
    d = probe.core.dynamics()
    out["settle_modes"] = probe.modes()
    out["settle_a_n_of_released"] = {c: round(a, 3) for c, a, m in zip(p.contact_names, d["a_n"], probe.modes().values())
                                     if m == "free"}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("robots", nargs="*", default=["cassie", "digit"])
    for robot in ap.parse_args().robots:
        print(robot)
        for k, v in toe_pull(robot).items():
            print(f"  {k}: {v}")


if __name__ == "__main__":
    main()
