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
// Unilateral consistency of the continuous phase: no pulling normal force, tangential force inside the
// cone, and a touching free point that is pressed into the terrain becomes a contact.
void HybridPlant::settle(double t, const std::vector<int>& not_resting) {
  const int nc = num_contacts();
  for (int it = 0; it < 4 * nc + 8; ++it) {
    load(t, x_.data());
    Dynamics d = solve(t, modes());
    const double ftol = 1e-9 * weight_;
    int worst = -1; double wv = 0;
    for (int i = 0; i < nc; ++i)  // 1. pulling contacts are released, most negative first
      if (cs_[i].mode != Mode::Free && !model_.spec().contacts[i].bilateral && d.lambda_n[i] < -ftol && d.lambda_n[i] < wv) {
        worst = i; wv = d.lambda_n[i];
      }
    if (worst >= 0) {
      cs_[worst].mode = Mode::Free;
      cs_[worst].armed = true;
      cs_[worst].rising = true;
      cs_[worst].gap_ref = d.gap[worst];
      log(t, "liftoff", worst, wv, "pulling contact force released");
      continue;
    }
    wv = 0;
    for (int i = 0; i < nc; ++i) {  // 2. sticking outside the cone -> slip
      if (cs_[i].mode != Mode::Stick || model_.spec().contacts[i].bilateral || cs_[i].jammed) continue;
      const double ex = d.lambda_t[i].norm() - terrain_.mu(d.patch[i]) * d.lambda_n[i];
      if (ex > ftol && ex > wv) { worst = i; wv = ex; }
    }
    if (worst >= 0) {
      if (start_slip(t, worst, d, "sticking force outside the friction cone")) continue;
      return;  // held in stick (no consistent slip direction): logged
    }
    for (int i = 0; i < nc; ++i) {  // 3. touching, at rest along n and pressed in -> contact
      if (cs_[i].mode != Mode::Free || !enabled_[i] || !cs_[i].armed || cs_[i].rising) continue;
      if (std::find(not_resting.begin(), not_resting.end(), i) != not_resting.end()) continue;  // at its apex
      if (std::abs(d.gap[i]) <= opt_.gap_tol && std::abs(d.v_n[i]) <= opt_.vel_tol && d.a_n[i] < -1e-9) {
        worst = i;
        break;
      }
    }
    if (worst >= 0) {
      const int i = worst;
      if (d.v_t[i].norm() <= opt_.vel_tol) {
        stick_at(i, d);
      } else {
        cs_[i].mode = Mode::Slip;
        cs_[i].slip_dir = d.v_t[i].normalized();
      }
      log(t, "contact", i, d.a_n[i], std::string("resting contact starts as ") + mode_name(cs_[i].mode));
      continue;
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
    // consistent: the point accelerates along s (or already slides along it) and is still pressed
    // and the slipping normal problem is well posed (positive Delassus term: no Painleve paradox)
    if (ds.lambda_n[i] >= 0 && ds.delassus_n[i] * model_.total_mass() > 2e-3 &&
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
