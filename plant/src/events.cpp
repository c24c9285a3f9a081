// Events: the guards as CVODE root functions (roots: touchdown / apex / re-arm for free points, lift-off and
// friction cone for stick, lift-off, Painleve and sliding stops for slip; see hybrid.hpp) and the mode changes
// at a located root (handle_roots, which calls the impact map for touchdowns).
#include "hybrid.hpp"

#include <algorithm>
#include <cmath>

namespace plant {

namespace {
constexpr double kHysteresis = 1e-13;  ///< m, touchdown guard offset (see roots())
}  // namespace

int HybridPlant::roots(double t, const double* x, double* g) {
  try {
    load(t, x);
    const Dynamics& d = solve(t, modes());  // no copy: nothing else is solved before d is used
    guard_t_ = t;
    guard_udot_ = d.udot;
    for (int i = 0; i < num_contacts(); ++i) {
      double ga = 1.0, gb = 1.0;
      const ContactState& c = cs_[i];
      const bool bil = model_.spec().contacts[i].bilateral;
      if (enabled_[i] && !bil) {
        const double mu = terrain_.mu(d.patch[i]);
        switch (c.mode) {
          case Mode::Free:
            // touchdown: gap below the level it left at, with a hysteresis kHysteresis so that the guard never
            // starts at exactly zero (CVODE would take the sign of its first move as reference and miss a
            // point that sinks at once); apex (while rising): v_n; disarmed: -gap (re-arm when it comes out)
            ga = !c.armed ? -d.gap[i] : d.gap[i] - c.gap_ref + kHysteresis;
            gb = (c.armed && c.rising) ? d.v_n[i] : 1.0;
            if (!c.armed && model_.spec().contacts[i].ignore_scuffing) {
              // re-arm when it passes the stance point along the walking direction t1
              for (int j = 0; j < num_contacts(); ++j)
                if (cs_[j].mode == Mode::Stick) {
                  ga = -d.t1[j].dot(d.pos.segment<3>(3 * i) - d.pos.segment<3>(3 * j));
                  break;
                }
            }
            break;
          case Mode::Stick:
            ga = d.lambda_n[i] / weight_;                                  // lift-off
            gb = (mu * d.lambda_n[i] - d.lambda_t[i].norm()) / weight_;    // friction ratio reaches mu
            if (c.jammed) gb = -gb;                                        // jammed: back inside the cone
            break;
          case Mode::Slip:
            // lift-off, or the slipping contact losing consistency (Painleve: the normal Delassus term -> 0)
            // or the normal force running away (dynamic jam: lambda_n reaching 10 m g)
            ga = std::min({d.lambda_n[i] / weight_, d.delassus_n[i] * model_.total_mass() - 1e-3,
                           1.0 - d.lambda_n[i] / (10.0 * weight_)});
            gb = d.v_t[i].dot(c.slip_dir);                                 // sliding speed reaches zero
            break;
        }
      }
      g[2 * i] = ga;
      g[2 * i + 1] = gb;
    }
    return 0;
  } catch (const std::exception& e) {
    cb_error_ = e.what();
    return -1;
  }
}

bool HybridPlant::handle_roots(double t, const int* found, bool defer_settle) {
  load(t, x_.data());
  Dynamics d = solve(t, modes());
  std::vector<int> touching, apex, forced;
  for (int i = 0; i < num_contacts(); ++i) {
    const bool ra = found[2 * i] != 0, rb = found[2 * i + 1] != 0;
    if (!ra && !rb) continue;
    ContactState& c = cs_[i];
    switch (c.mode) {
      case Mode::Free:
        if (!c.armed) {
          c.armed = true;
          c.rising = !model_.spec().contacts[i].ignore_scuffing;
          c.gap_ref = model_.spec().contacts[i].ignore_scuffing ? std::min(0.0, d.gap[i]) : 0.0;
          log(t, "rearm", i, d.gap[i]);
          break;
        }
        if (rb && !ra && c.rising) {  // apex
          c.rising = false;
          const bool flat = d.gap[i] - c.gap_ref <= kHysteresis;  // the apex is not above the level it left at
          if (flat && model_.spec().contacts[i].restitution > 0) {
            // A rebound below the integrator's resolution: the accumulation point of a chattering (Zeno) sequence
            // of rebounds. Sustained contact from here.
            stick_at(i, d);
            log(t, "zeno", i, d.gap[i], "apex not above the terrain; sustained contact from here");
          }
          // A plastic contact (e = 0) does not rebound: its flight began at a release (a point released with a
          // separating acceleration that another point's mode change turned round a few ns later). If its apex is
          // not above the level it left at, it never left the terrain: touching and at rest along n, it is judged
          // by the settle below as a resting contact (it enters if it would accelerate into the terrain, with the
          // force the complementarity problem gives it; a pulling force releases it again only if it then
          // separates). Any other apex keeps the point free until its touchdown impact.
          if (!flat) apex.push_back(i);
          break;
        }
        if (d.gap[i] < -1e3 * opt_.gap_tol - 1e-6) {  // jumped inside (patch edge crossed from the side)
          c.armed = false;
          log(t, "disarm", i, d.gap[i], "entered the terrain through a patch edge");
          break;
        }
        if (d.v_n[i] >= 0) break;  // not approaching: a spurious crossing right after a rebound, no impact
        touching.push_back(i);
        break;
      case Mode::Stick:
        if (ra) {
          c.mode = Mode::Free; c.armed = true; c.rising = true; c.gap_ref = d.gap[i];
          log(t, "liftoff", i, d.lambda_n[i]);
        }
        else if (c.jammed) {
          c.jammed = false;
          log(t, "unjam", i, d.lambda_t[i].norm() / std::max(d.lambda_n[i], 1e-300), "back inside the friction cone");
        } else {
          start_slip(t, i, d, "friction ratio reached mu");
        }
        break;
      case Mode::Slip:
        if (ra && (d.delassus_n[i] * model_.total_mass() <= 2e-3 || d.lambda_n[i] < -1e3 * weight_ ||
                   d.lambda_n[i] > 5.0 * weight_)) {
          // lambda_n went through a pole, not a zero: the slipping contact has become inconsistent (Painleve
          // paradox, n.J D^-1 J^T (n - mu s) -> 0). Resolved by an impact (tangential impulse) at this point.
          log(t, "painleve", i, d.lambda_n[i], "inconsistent slipping contact resolved by a sticking impact");
          c.mode = Mode::Free;
          touching.push_back(i);
          forced.push_back(i);
          break;
        }
        if (ra) {
          c.mode = Mode::Free; c.armed = true; c.rising = true; c.gap_ref = d.gap[i];
          log(t, "liftoff", i, d.lambda_n[i]);
        }
        else { stick_at(i, d); log(t, "slip_to_stick", i, d.v_t[i].norm()); }
        break;
    }
  }
  if (!touching.empty()) {
    // Simultaneous impacts: every other armed free point touching and approaching joins the impact.
    for (int i = 0; i < num_contacts(); ++i)
      if (cs_[i].mode == Mode::Free && cs_[i].armed && enabled_[i] &&
          std::find(touching.begin(), touching.end(), i) == touching.end() &&
          std::abs(d.gap[i]) <= opt_.gap_tol && d.v_n[i] < 0)
        touching.push_back(i);
    apply_impact(t, touching, forced);
    if (defer_settle) {
      pending_apex_ = apex;
      return true;
    }
  }
  settle(t, apex);
  return !touching.empty();
}

}  // namespace plant
