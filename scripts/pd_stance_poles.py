"""Issue 18 diagnosis: how fast can the standing joint PD law bring Cassie or Digit to rest once its feet are down?

The stance dynamics of the plant about the flat-ground equilibrium (q*, tau*) with every contact point held in
stick, linearised on the constraint manifold (``controllers.landing.StanceModel``: x = (delta, nu), u = N nu,
xdot = A x + B dtau), closed by a joint PD law of ``controllers.standing_pd.DROP_LAWS`` at full load (s = 1:
``full_feedforward``; the load-scaled law equals it once the whole weight is on the ground). The law's gain
K = d tau / d x comes from central differences (1e-6) of the law's own torques. Printed: the slowest closed-loop
poles (largest real parts) and the speeds that dominate their modes. A mode with real part sigma loses its
kinetic energy as exp(2 sigma t): from the about 15 J left right after the landing to 1e-3 J within the 0.9 s the
check leaves takes sigma below about -5.3 1/s in every excited mode.

With ``--search`` also the slowest pole over a grid of gain multipliers (toe motors' kp x 1-8 and kd x 1-30, the
other joints' kd x 1-4), still a diagonal joint PD law.

Usage: python scripts/pd_stance_poles.py [cassie|digit ...] [--law LAW] [--search]
"""
from __future__ import annotations

import argparse
import itertools

import numpy as np


def closed_loop(robot: str, law: str = "full_feedforward"):
    """(stance model, PD law, K, a function giving the closed-loop poles for gain arrays kp, kd)."""
    import plant
    from controllers.landing import StanceModel
    from controllers.standing import standing_guess
    from controllers.standing_pd import drop_controller
    from cosim.verification.plant_3d_contact_checks import equilibrium

    p, eq = equilibrium(robot, 0.0, 1.0)
    stance = StanceModel(plant.Plant(robot, terrain=p.terrain), eq.q, eq.tau, p.contact_names)
    ctl = drop_controller(p, robot, eq, standing_guess(p, robot), law)
    ctl.load_scaled = False  # at full load (s = 1): the contact forces of the controller's plant are not read
    m, h = stance.m, 1e-6

    def gain():
        K = np.empty((len(eq.tau), 2 * m))
        for k in range(2 * m):
            e = np.zeros(2 * m)
            e[k] = h
            K[:, k] = (ctl.torques(stance.retract(e[:m]), stance.N @ e[m:]) -
                       ctl.torques(stance.retract(-e[:m]), stance.N @ -e[m:])) / (2 * h)
        return K

    def poles(kp, kd):
        ctl.kp[:], ctl.kd[:] = kp, kd
        return np.linalg.eigvals(stance.A + stance.B @ gain())
    return p, stance, ctl, gain, poles


def main() -> None:
    from controllers.standing_pd import DROP_LAWS, TOE_MOTORS
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("robots", nargs="*", default=["cassie", "digit"])
    ap.add_argument("--law", default="full_feedforward", choices=DROP_LAWS)
    ap.add_argument("--search", action="store_true", help="also search a grid of gain multipliers")
    args = ap.parse_args()
    for robot in args.robots:
        p, stance, ctl, gain, poles = closed_loop(robot, args.law)
        kp0, kd0 = ctl.kp.copy(), ctl.kd.copy()
        w, V = np.linalg.eig(stance.A + stance.B @ gain())
        order = np.argsort(-w.real)
        sn = p.core.speed_names
        print(f"{robot} ({args.law}, {stance.m} stance DoF): slowest poles (1/s) and their dominant speeds")
        for j in order[:6:2]:
            v = stance.N @ V[stance.m:, j]
            v = np.abs(v) / np.abs(v).max()
            print(f"  {w[j].real:8.3f} {abs(w[j].imag):+8.3f}j  " +
                  ", ".join(f"{sn[k]} {v[k]:.2f}" for k in np.argsort(-v)[:5]))
        if args.search:
            toes = np.array([j.endswith(TOE_MOTORS[robot]) for j in p.actuated_joints])
            best = []
            for fk, fd, dk in itertools.product([1, 2, 4, 8], [1, 3, 10, 30], [1, 2, 4]):
                kp, kd = kp0.copy(), kd0.copy()
                kp[toes] *= fk
                kd[toes] *= fd
                kd[~toes] *= dk
                best.append((float(np.max(poles(kp, kd).real)), fk, fd, dk))
            s, fk, fd, dk = min(best)
            print(f"  best of the grid: slowest real part {s:.3f} 1/s at toe kp x {fk}, toe kd x {fd}, "
                  f"other kd x {dk}")


if __name__ == "__main__":
    main()
