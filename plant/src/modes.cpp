// Contact modes of the continuous phase: stick_at (anchor a point on the surface), settle (unilateral
// consistency: no pulling normal force, sticking force inside the friction cone, a touching point pressed in
// becomes a contact) and start_slip (stick -> slip with a consistent direction, or jam: Painleve).
#include "hybrid.hpp"

#include <algorithm>
#include <cmath>

namespace plant {

void HybridPlant::stick_at(int i, const Dynamics&) {
  ContactState& c = cs_[i];
  const Vector3d p = model_.station_position(cbody_[i], cpos_[i]);
  c.patch = terrain_.patch_at(p[0], p[1]);
  Vector3d n, t1, t2;
  terrain_.frame(c.patch, model_.planar(), n, t1, t2);
  c.anchor = p - n * (terrain_.gap(c.patch, model_.planar(), p) - crad_[i]);  // foot of the point on the surface
  c.mode = Mode::Stick;
  c.armed = true;
  c.rising = false;
  c.gap_ref = 0;
  c.jammed = false;
}

// ---------------------------------------------------------------------------------------------- modes
// Unilateral consistency of the continuous phase, decided over the whole closed set K (the points in contact and
// every armed free point that touches the terrain at rest along n): the acceleration-level complementarity problem
//   0 <= lambda_n,k  _|_  a_n,k + 2 w v_n,k + w^2 gap_k >= 0      for every k in K (Baumgarte-stabilised rows),
// with sticking forces inside the cone (a sticking force outside it starts a slip, start_slip). A point is released
// only if its force would pull, and it is taken back as soon as it would then accelerate into the terrain, so a
// released point always separates (a_n > 0): a corner whose force reaches zero while the rest of its foot holds it
// (a_n = 0) stays closed. The set is found as in the impact map: first the most pulling point is released until
// no force pulls (a feasible start), then the Lawson-Hanson active-set steps (a violated point enters; a step that
// would make a force negative is cut at the first force reaching zero and that point leaves).
void HybridPlant::settle(double t, const std::vector<int>& not_resting) {
  const int nc = num_contacts();
  const double ftol = 1e-9 * weight_;
  auto unilateral = [&](int i) { return enabled_[i] && !model_.spec().contacts[i].bilateral; };
  auto release = [&](int i, const Dynamics& d, double lam) {
    cs_[i].mode = Mode::Free;
    cs_[i].armed = true;
    cs_[i].rising = true;
    cs_[i].gap_ref = d.gap[i];
    log(t, "liftoff", i, lam, "pulling contact force released");
  };
  std::vector<double> x(nc, 0.0);  // feasible normal forces of the current set (Lawson-Hanson iterate)
  bool feasible = false;
  std::vector<int> entries(nc, 0);
  int entered = -1;  // the point that entered last (its own force is judged first)
  for (int it = 0; it < 24 * nc + 32; ++it) {
    load(t, x_.data());
    Dynamics d = solve(t, modes());
    // 1. a force pulls: before a feasible set is found, release the most pulling point; afterwards cut the step
    int worst = -1; double wv = -ftol;
    for (int i = 0; i < nc; ++i)
      if (cs_[i].mode != Mode::Free && unilateral(i) && d.lambda_n[i] < wv) { worst = i; wv = d.lambda_n[i]; }
    if (worst >= 0) {
      if (!feasible) { release(worst, d, wv); continue; }
      if (entered >= 0 && cs_[entered].mode == Mode::Stick && d.lambda_n[entered] < -ftol &&
          d.lambda_t[entered].norm() > 0) {
        // the entering point cannot stick without pulling: it enters slipping against its sticking force
        const int i = entered;
        const Vector3d ft = d.lambda_t[i][0] * d.t1[i] + d.lambda_t[i][1] * d.t2[i];
        cs_[i].mode = Mode::Slip;
        cs_[i].slip_dir = -ft.normalized();
        entered = -1;
        log(t, "stick_to_slip", i, d.lambda_n[i], "entering contact cannot stick without pulling");
        continue;
      }
      double alpha = 1.0; int leave = -1;
      for (int i = 0; i < nc; ++i) {
        if (cs_[i].mode == Mode::Free || !unilateral(i) || d.lambda_n[i] >= -ftol) continue;
        const double a = x[i] / (x[i] - d.lambda_n[i]);
        if (leave < 0 || a < alpha) { alpha = a; leave = i; }
      }
      for (int i = 0; i < nc; ++i)
        if (cs_[i].mode != Mode::Free && unilateral(i)) x[i] += alpha * (d.lambda_n[i] - x[i]);
      x[leave] = 0.0;
      for (int i = 0; i < nc; ++i)
        if (cs_[i].mode != Mode::Free && unilateral(i) && x[i] <= ftol) { release(i, d, d.lambda_n[i]); x[i] = 0.0; }
      continue;
    }
    feasible = true;
    entered = -1;
    for (int i = 0; i < nc; ++i) x[i] = cs_[i].mode != Mode::Free && unilateral(i) ? d.lambda_n[i] : 0.0;
    // 2. a touching free point at rest along n that would accelerate into the terrain enters (most violated first)
    const double w = opt_.baumgarte_omega;
    wv = -1e-9;
    for (int i = 0; i < nc; ++i) {
      if (cs_[i].mode != Mode::Free || !enabled_[i] || !cs_[i].armed) continue;
      if (std::find(not_resting.begin(), not_resting.end(), i) != not_resting.end()) continue;  // at its apex
      if (!(std::abs(d.gap[i]) <= opt_.gap_tol && std::abs(d.v_n[i]) <= opt_.vel_tol)) continue;
      const double an = d.a_n[i] + 2 * w * d.v_n[i] + w * w * d.gap[i];
      if (an < wv && entries[i] < 10) { wv = an; worst = i; }
    }
    if (worst >= 0) {
      const int i = worst;
      ++entries[i];
      if (d.v_t[i].norm() <= opt_.vel_tol) {
        stick_at(i, d);
      } else {
        cs_[i].mode = Mode::Slip;
        cs_[i].slip_dir = d.v_t[i].normalized();
        cs_[i].rising = false;
      }
      x[i] = 0.0;
      entered = i;
      log(t, "contact", i, d.a_n[i], std::string("resting contact starts as ") + mode_name(cs_[i].mode));
      continue;
    }
    // 3. sticking outside the cone -> slip
    wv = 0;
    for (int i = 0; i < nc; ++i) {
      if (cs_[i].mode != Mode::Stick || !unilateral(i) || cs_[i].jammed) continue;
      const double ex = d.lambda_t[i].norm() - terrain_.mu(d.patch[i]) * d.lambda_n[i];
      if (ex > ftol && ex > wv) { worst = i; wv = ex; }
    }
    if (worst >= 0) {
      if (start_slip(t, worst, d, "sticking force outside the friction cone")) { feasible = false; continue; }
      return;  // held in stick (no consistent slip direction): logged
    }
    return;
  }
  log(t, "warning", -1, 0, "mode consistency did not converge; modes kept as they are");
}

bool HybridPlant::start_slip(double t, int i, const Dynamics& d, const char* why) {
  const Vector3d ft = d.lambda_t[i][0] * d.t1[i] + d.lambda_t[i][1] * d.t2[i];
  const Vector3d s0 = ft.norm() > 0 ? Vector3d(-ft.normalized()) : d.t1[i];
  const double ratio = d.lambda_t[i].norm() / std::max(d.lambda_n[i], 1e-300);
  for (double sign : {1.0, -1.0}) {
    cs_[i].mode = Mode::Slip;
    cs_[i].slip_dir = sign * s0;
    load(t, x_.data());
    Dynamics ds = solve(t, modes());
    // consistent: the point accelerates along s (or already slides along it) and the slipping normal problem is
    // well posed (positive Delassus term: no Painleve paradox); a slipping force that would pull is left to the
    // complementarity pass of settle (the point is then released)
    if (ds.delassus_n[i] * model_.total_mass() > 2e-3 &&
        (ds.a_t[i].dot(cs_[i].slip_dir) >= 0 || ds.v_t[i].dot(cs_[i].slip_dir) > 0)) {
      log(t, "stick_to_slip", i, ratio, sign > 0 ? why : std::string(why) + "; slips against -lambda_t");
      return true;
    }
  }
  stick_at(i, d);
  cs_[i].jammed = true;
  log(t, "jam", i, ratio, "no consistent slip direction at the friction limit (Painleve); held in stick until "
                          "the friction ratio is inside the cone again");
  return false;
}

}  // namespace plant
