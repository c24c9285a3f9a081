"""Drops of Cassie and Digit under plain joint PD, with every lift-off classified by the centre of pressure.

The run of issue 18: the robot starts in its free-fall pose (springs at rest, u = 0) ``drop`` m above flat
ground (mu = 1) under the standing joint PD law of ``controllers/standing_pd.py`` about the static equilibrium with
``q_unloaded`` = the free-fall pose (feedforward and targets follow the share of the weight on the ground), torques
recomputed every 1 ms control step and held in between. No landing controller, no force filter.

At every lift-off of a contact point the plant is stopped (``advance(..., stop_on=["liftoff"])``) and the contact
forces of the modes *before* the event are evaluated at the event state (a probe plant restored from the
snapshot with the earlier per-contact block). The centre of pressure (CoP) of the lifted point's foot (the points
on its body) is then compared with the support polygon of that foot's points in contact before the event:

* strictly inside (distance to the boundary above 1e-3 of the foot's size): an artefact of the contact solution
  (forces not unique, or a point released while the rest of the foot still holds it: nothing rolls);
* on an edge: the foot really starts to roll about that edge.

Lift-offs at an impact (``released by the impact``) are counted apart: they are decided by impulses, not forces;
``at_impact`` separate faster than 1e-4 m/s (the foot rocks onto the struck point), ``at_impact_tiny`` slower (the
impulse of the point was zero and the point barely moves: no physical separation), and ``released_into_terrain``
counts points the impact map left out while they moved into the ground (disarmed: they then sink).
"""
from __future__ import annotations

import math
import time

import numpy as np

CONTROL_DT = 1e-3
TINY_SEPARATION = 1e-4  # m/s: a point released by an impact slower than this was not needed (P = 0, v+ ~ 0)
_PUSH_SLOTS, _PUSH_FIELDS, _CONTACT_FIELDS = 8, 11, 13


def _contact_block(p) -> slice:
    """Slice of the per-contact block in a snapshot of ``p`` (layout: plant/src/snapshot.cpp)."""
    start = 4 + p.core.nq + p.core.nu + len(p.actuated_joints) + 1 + _PUSH_SLOTS * _PUSH_FIELDS
    return slice(start, start + _CONTACT_FIELDS * len(p.contact_names))


def _hull(pts: np.ndarray) -> np.ndarray:
    """Convex hull (counter-clockwise) of 2D points (monotone chain)."""
    pts = np.unique(np.round(pts, 12), axis=0)
    if len(pts) <= 2:
        return pts
    pts = pts[np.lexsort((pts[:, 1], pts[:, 0]))]

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    lower, upper = [], []
    for q in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    for q in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    return np.array(lower[:-1] + upper[:-1])


def _segment_distance(x, a, b) -> float:
    d = b - a
    s = 0.0 if not d @ d else min(1.0, max(0.0, float((x - a) @ d / (d @ d))))
    return float(np.linalg.norm(x - a - s * d))


def cop_margin(cop: np.ndarray, support: np.ndarray) -> float:
    """Signed distance (m) of ``cop`` (2D) to the boundary of the convex hull of ``support`` (2D points): > 0 strictly
    inside, <= 0 on or outside it. A segment (two points, a line foot) has no interior: its margin is minus the
    distance to the segment, and "inside" is judged by :func:`cop_on_edge` along the segment."""
    h = _hull(support)
    if len(h) == 1:
        return -float(np.linalg.norm(cop - h[0]))
    if len(h) == 2:
        return -_segment_distance(cop, h[0], h[1])
    dist = min(_segment_distance(cop, h[k], h[(k + 1) % len(h)]) for k in range(len(h)))
    inside = all((h[(k + 1) % len(h)][0] - h[k][0]) * (cop[1] - h[k][1]) -
                 (h[(k + 1) % len(h)][1] - h[k][1]) * (cop[0] - h[k][0]) > 0 for k in range(len(h)))
    return dist if inside else -dist


def classify_cop(cop: np.ndarray, support: np.ndarray, size: float, rel_tol: float = 1e-3) -> str:
    """'inside' (strictly inside the support polygon of the foot's closed points) or 'edge' (on its boundary or
    outside). A line foot (two points): 'inside' when the CoP lies on the segment more than rel_tol * size from both
    ends."""
    tol = rel_tol * size
    h = _hull(support)
    if len(h) == 2:
        a, b = h
        d = b - a
        s = float((cop - a) @ d / (d @ d))
        off = _segment_distance(cop, a, b)
        along = min(s, 1.0 - s) * math.sqrt(d @ d)
        return "inside" if off <= tol and along > tol else "edge"
    if len(h) < 2:
        return "edge"
    return "inside" if cop_margin(cop, support) > tol else "edge"


def pd_drop(robot: str, duration: float, drop: float = 0.05, mu: float = 1.0, order=None, wall_limit=math.inf,
            settle_ke: float = 1e-3, law: str = "load_scaled"):
    """Drop ``robot`` from ``drop`` m under the standing PD law (module docstring) for ``duration`` s.

    ``law``: one of the joint PD laws of ``controllers.standing_pd.DROP_LAWS`` (default: the issue's law, module
    docstring). ``order``: a permutation of the robot's contact points (the robot file's [[contact]] tables listed
    in that order), to check that the outcome does not depend on it. Returns a dict of the measured figures: impacts,
    Zeno events, lift-offs split by the CoP ('inside' / 'edge' / 'at_impact'), slips, the deepest penetration, the
    time from which the kinetic energy stays below ``settle_ke``, lift-offs after the feet settled, energy changes
    across impacts (the worst in J and the worst relative to the kinetic energy before the impact), per-point
    impact counts, wall time."""
    import plant
    from controllers.standing import standing_guess
    from controllers.standing_pd import drop_controller

    from .plant_3d_contact_checks import equilibrium
    spec = None
    if order is not None:
        spec = plant.load_robot(robot)
        spec.contacts = [spec.contacts[k] for k in order]
    p, eq = equilibrium(robot, 0.0, mu)
    if spec is not None:  # the same equilibrium (it does not depend on the order), another contact order
        p = plant.Plant(spec, terrain=p.terrain)
    probe = plant.Plant(spec if spec is not None else robot, terrain=p.terrain)
    q0 = standing_guess(p, robot)
    q0[p.core.coordinate_names.index("z")] += drop
    ctl = drop_controller(p, robot, eq, q0, law)
    p.set_torques(ctl.torques(q0, np.zeros(p.core.nu)))
    p.set_state(q0, np.zeros(p.core.nu))
    p.core.clear_event_log()
    names = p.contact_names
    body = [c.body for c in p.spec.contacts]
    block = _contact_block(p)
    sizes = {}
    for b in set(body):
        pts = np.array([p.contact_position(c, q0)[:2] for c, bb in zip(names, body) if bb == b])
        sizes[b] = float(max(np.linalg.norm(x - y) for x in pts for y in pts))
    lifts = []
    depth, t_rest, t0 = 0.0, None, time.perf_counter()
    # stop at every lift-off, and right after every impact map (defer_settle, inputs unchanged: the same run) so
    # that a lift-off of the post-impact settle is judged with the post-impact modes
    stop_kinds = ["liftoff", "impact"]
    while p.t < duration - 1e-9 and time.perf_counter() - t0 < wall_limit:
        p.set_torques(ctl.torques(p.q, p.u))
        t_end = p.t + CONTROL_DT
        while p.t < t_end - 1e-12:
            before = p.save()
            n_log = len(p.core.event_log)
            p.advance(t_end, stop_on=stop_kinds, defer_settle=True)
            new = p.core.event_log[n_log:]
            for e in new:
                if e.kind != "liftoff":
                    continue
                lifts.append(_classify_liftoff(p, probe, before, block, e, names, body, sizes))
        d = p.core.dynamics()
        depth = max(depth, -min(d["gap"]))
        down = all(m != "free" for m in p.modes().values())
        if p.kinetic_energy() < settle_ke and down:
            t_rest = p.t if t_rest is None else t_rest
        else:
            t_rest = None
        if p.q[p.core.coordinate_names.index("z")] < 0.5 * q0[p.core.coordinate_names.index("z")]:
            break
    log = p.event_log
    kinds = [e.kind for e in log]
    impacts_per_point = [0] * len(names)
    for e in log:
        if e.kind == "impact" and e.contact >= 0:
            impacts_per_point[e.contact] += 1
    dE = [tp - tm for _, tm, tp in p.core.impact_energies]
    dE_rel = [(tp - tm) / tm for _, tm, tp in p.core.impact_energies if tm > 0]
    split = {k: sum(1 for x in lifts if x["class"] == k) for k in ("inside", "edge", "at_impact", "at_impact_tiny")}
    split["released_into_terrain"] = sum(1 for e in log if e.kind == "disarm" and "released" in e.detail)
    return {
        "robot": robot, "law": law, "drop_m": drop, "simulated_s": p.t, "wall_s": time.perf_counter() - t0,
        "impact_resets": p.impact_count, "frictionless_fallback_impacts": p.frictionless_fallback_count,
        "impacts_per_point": dict(zip(names, impacts_per_point)),
        "zeno_events": kinds.count("zeno"), "liftoffs": len(lifts), "liftoff_cop_split": split,
        "liftoffs_after_rest": sum(1 for x in lifts if t_rest is not None and x["t"] >= t_rest),
        "slips": kinds.count("stick_to_slip"), "deepest_penetration_m": depth,
        "time_to_rest_s": t_rest, "final_kinetic_energy_J": p.kinetic_energy(),
        "worst_energy_change_at_impact_J": max(dE) if dE else 0.0,
        "worst_relative_energy_change_at_impact": max(dE_rel) if dE_rel else 0.0,
        "final_modes": p.modes(), "final_q": p.q.tolist(), "liftoff_log": lifts,
        "fell": bool(p.q[p.core.coordinate_names.index("z")] < 0.5 * q0[p.core.coordinate_names.index("z")]),
    }


def _classify_liftoff(p, probe, before, block, e, names, body, sizes) -> dict:
    i = e.contact
    rec = {"t": e.t, "point": names[i], "detail": e.detail}
    if "impact" in e.detail:  # value: the normal velocity after the impact (m/s)
        rec["class"] = "at_impact" if e.value > TINY_SEPARATION else "at_impact_tiny"
        rec["v_n_plus"] = e.value
        return rec
    snap = p.save()
    pre = np.asarray(before)[block].reshape(len(names), _CONTACT_FIELDS)
    pre_modes = pre[:, 0].astype(int)
    snap[block] = np.asarray(before)[block]
    probe.restore(snap)
    d = probe.core.dynamics()
    foot = [k for k in range(len(names)) if body[k] == body[i] and pre_modes[k] != 0]
    pos = np.array([probe.contact_position(names[k])[:2] for k in foot])
    N = np.array([d["lambda_n"][k] for k in foot])
    rec.update({"foot_points": [names[k] for k in foot], "normal_forces_N": N.round(6).tolist()})
    if N.sum() <= 0:
        rec["class"] = "edge"  # the whole foot unloaded: it leaves the ground
        rec["cop_margin_m"] = None
        return rec
    cop = (N[:, None] * pos).sum(axis=0) / N.sum()
    rec["class"] = classify_cop(cop, pos, sizes[body[i]])
    rec["cop_margin_m"] = cop_margin(cop, pos)
    return rec
