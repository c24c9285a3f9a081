// Impact map: the inelastic impact (A.3) generalised to any set of contacts, with restitution, slipping and
// frictionless impacts and releases (impact_map, which does not change the plant), and its application at a
// touchdown (apply_impact: Zeno detection, post-impact modes, energy log).
#include "hybrid.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace plant {

namespace {
constexpr double kCaptureSpeed = 1e-4;  ///< m/s: capture below this separation speed (see impact_map)
}  // namespace

// ---------------------------------------------------------------------------------------------- impacts
// (A.3) generalised: with D = D(q^-) and the rows A of the constrained directions of the set S,
//   [ D  -F^T ] [ u^+ ]   [ D u^-  ]
//   [ A   0   ] [ P   ] = [ v^+_S  ]       v^+ = -e v^-_n on normal rows, 0 on tangential rows,
// solved as (A D^-1 F^T) P = v^+ - A u^-,  u^+ = u^- + D^-1 F^T P.
//
// The set S is chosen over the whole proximal set K (the impacting points, the points in contact and every armed
// free point touching the terrain) as the solution of the impact complementarity problem
//   0 <= P_n,k  _|_  v^+_n,k + e_k v^-_n,k >= 0     for every k in K,
// with a sticking impulse inside the cone |P_t| <= mu P_n, or a slipping one on it (P_t = -mu P_n s). With sticking
// rows only it is the KKT system of min 1/2 P^T W P + (A u^- - v^+)^T P over P_n >= 0 (W = A D^-1 A^T, the
// post-impact kinetic energy), and S is found by the active-set method of Lawson and Hanson: a point whose
// velocity would violate its row enters, and when a trial solution pulls at some points the step to it is cut at
// the first impulse that reaches zero and that point leaves (the step never makes an impulse negative, so the
// method terminates and never leaves out a point that would penetrate). A sticking impulse outside the cone then
// becomes a slipping impact on the cone, and the set is solved again. Points in contact with release_on_impact
// (assumption (iv) below (A.3)) are left out of K.
ImpactResult HybridPlant::impact_map(const VectorXd& q, const VectorXd& u, const std::vector<int>& impacting,
                                     const std::vector<Mode>& pre, const std::vector<double>& e_eff) {
  const int nc = num_contacts(), nu = model_.nu();
  const bool planar = model_.planar();
  const int ntan = planar ? 1 : 2;
  model_.set_state(q, u);
  const MatrixXd M = model_.mass_matrix();
  Eigen::LLT<MatrixXd> llt(M);
  MatrixXd J; VectorXd Jdotu, pos, vel;
  model_.stations(cbody_, cpos_, J, Jdotu, pos, vel);
  std::vector<Vector3d> n(nc), t1(nc), t2(nc);
  std::vector<double> gap(nc), mu(nc), vn(nc);
  for (int i = 0; i < nc; ++i) {
    const Vector3d p = pos.segment<3>(3 * i);
    int patch = (pre[i] == Mode::Stick) ? cs_[i].patch : terrain_.patch_at(p[0], p[1]);
    terrain_.frame(patch, planar, n[i], t1[i], t2[i]);
    gap[i] = (terrain_.gap(patch, planar, p) - crad_[i]);
    mu[i] = terrain_.mu(patch);
    vn[i] = n[i].dot(vel.segment<3>(3 * i));
  }
  // K (proximal set) and the points that are always in S (bilateral; Zeno and Painleve points are held: e < 0)
  std::vector<char> inK(nc, 0), keep(nc, 0), isImp(nc, 0);
  for (int i : impacting) { inK[i] = 1; isImp[i] = 1; }
  for (int i = 0; i < nc; ++i) {
    if (!enabled_[i]) { inK[i] = 0; continue; }
    const ContactSpec& c = model_.spec().contacts[i];
    if (c.bilateral) inK[i] = keep[i] = 1;
    if (pre[i] != Mode::Free && !c.release_on_impact) inK[i] = 1;
    if (pre[i] == Mode::Free && cs_[i].armed && !c.release_on_impact && std::abs(gap[i]) <= opt_.gap_tol) inK[i] = 1;
    if (inK[i] && e_eff[i] < 0 && (isImp[i] || pre[i] != Mode::Free)) keep[i] = 1;
  }
  std::vector<double> target(nc, 0.0);
  double vscale = 0;
  for (int i = 0; i < nc; ++i) {
    if (isImp[i]) target[i] = -std::max(e_eff[i], 0.0) * vn[i];
    if (inK[i]) vscale = std::max(vscale, std::abs(vn[i]));
  }
  const double vtol = std::max(opt_.vel_tol, 1e-10 * vscale);
  std::vector<char> inS(nc, 0);
  std::vector<Mode> im(nc, Mode::Free);
  std::vector<Vector3d> sdir(nc, Vector3d::Zero());
  for (int i = 0; i < nc; ++i)
    if (keep[i]) { inS[i] = 1; im[i] = Mode::Stick; }
  ImpactResult R;
  R.impulse.assign(nc, Vector3d::Zero());
  MatrixXd JL; VectorXd bL, pL, vL;
  if (!lbody_.empty()) model_.stations(lbody_, lpos_, JL, bL, pL, vL);
  std::vector<double> Pn(nc, 0.0);
  std::vector<Eigen::Vector2d> Pt(nc, Eigen::Vector2d::Zero());
  VectorXd up = u;
  // The equality-constrained impact of the set S (rows of its points and of the loops): Pn, Pt, up.
  auto solve_set = [&]() {
    std::vector<Eigen::RowVectorXd> Ar, Fr;
    std::vector<double> tgt;
    std::vector<std::pair<int, int>> owner;
    for (int i = 0; i < nc; ++i) {
      if (!inS[i]) continue;
      const auto Ji = J.middleRows(3 * i, 3);
      if (im[i] == Mode::Stick) {
        const Vector3d dirs[3] = {n[i], t1[i], t2[i]};
        for (int k = 0; k <= ntan; ++k) {
          Eigen::RowVectorXd r = dirs[k].transpose() * Ji;
          Ar.push_back(r); Fr.push_back(r);
          tgt.push_back(k == 0 ? target[i] : 0.0);
          owner.emplace_back(i, k);
        }
      } else {
        Ar.push_back(n[i].transpose() * Ji);
        Fr.push_back((n[i] - mu[i] * sdir[i]).transpose() * Ji);
        tgt.push_back(target[i]);
        owner.emplace_back(i, 0);
      }
    }
    for (size_t l = 0; l < lbody_.size() / 2; ++l)
      for (int k = 0; k < 3; ++k) {
        if (planar && k == 1) continue;
        Eigen::RowVectorXd r = JL.row(int(6 * l) + k) - JL.row(int(6 * l) + 3 + k);
        Ar.push_back(r); Fr.push_back(r); tgt.push_back(0.0); owner.emplace_back(-1, k);
      }
    const int m = int(Ar.size());
    std::fill(Pn.begin(), Pn.end(), 0.0);
    std::fill(Pt.begin(), Pt.end(), Eigen::Vector2d::Zero());
    up = u;
    if (m == 0) return;
    MatrixXd A(m, nu), F(m, nu);
    VectorXd bb(m);
    for (int r = 0; r < m; ++r) { A.row(r) = Ar[r]; F.row(r) = Fr[r]; bb[r] = tgt[r]; }
    MatrixXd MinvFt = llt.solve(F.transpose());
    VectorXd P = (A * MinvFt).completeOrthogonalDecomposition().solve(bb - A * u);
    up = u + MinvFt * P;
    for (int r = 0; r < m; ++r) {
      const int i = owner[r].first, k = owner[r].second;
      if (i < 0) continue;
      if (k == 0) Pn[i] = P[r]; else Pt[i][k - 1] = P[r];
    }
    std::vector<Vector3d> pc(nc);
    std::vector<Mode> gm(nc, Mode::Free);
    for (int i = 0; i < nc; ++i) {
      pc[i] = pos.segment<3>(3 * i);
      if (inS[i]) gm[i] = im[i];
    }
    redistribute_groups(pc, n, t1, t2, sticking_groups(gm), Pn, Pt);
  };
  auto velocity_n = [&](int i) { return n[i].dot(J.middleRows(3 * i, 3) * up); };
  // The sticking point of S whose impulse lies furthest outside its cone |P_t| <= mu P_n, or -1.
  auto worst_outside_cone = [&]() {
    double scale = 1e-300;
    for (int i = 0; i < nc; ++i) scale = std::max(scale, std::abs(Pn[i]));
    int worst = -1; double ex_w = 0;
    for (int i = 0; i < nc; ++i) {
      if (!inS[i] || im[i] != Mode::Stick || model_.spec().contacts[i].bilateral) continue;
      if (isImp[i] && e_eff[i] <= -2) continue;  // Painleve resolution: sticking impact forced
      const double ex = Pt[i].norm() - mu[i] * Pn[i];
      if (ex > 1e-10 * scale && ex > ex_w) { worst = i; ex_w = ex; }
    }
    return worst;
  };
  // ... becomes a slipping impact on the cone, against its sticking impulse.
  auto slip_on_cone = [&](int i) {
    im[i] = Mode::Slip;
    sdir[i] = -(Pt[i][0] * t1[i] + Pt[i][1] * t2[i]).normalized();
  };
  solve_set();
  std::vector<double> x = Pn;   // the current feasible normal impulses (P_n >= 0 off the kept points)
  std::vector<int> entries(nc, 0);
  // Points that could not enter the current set: with slipping rows the problem is not symmetric and a violated
  // point may pull even when it enters frictionless (its step is then cut at once, alpha = 0, and it leaves again).
  // It is passed over until the set or the modes change, so that another violated point enters; e.g. two corners
  // of a rolling sole edge approach equally fast (a tie within rounding) and only one of them can enter first.
  std::vector<char> blocked(nc, 0);
  const int max_it = 20 * nc + 20;
  for (int it = 0; it < max_it; ++it) {
    R.iterations = it + 1;
    // 1. entering: the point of K outside S whose row is violated most (v^+_n < target)
    int enter = -1; double wv = -vtol;
    for (int i = 0; i < nc; ++i) {
      if (!inK[i] || inS[i] || blocked[i]) continue;
      const double w = velocity_n(i) - target[i];
      if (w < wv) { wv = w; enter = i; }
    }
    if (enter >= 0) {
      inS[enter] = 1;
      if (im[enter] == Mode::Free) im[enter] = Mode::Stick;
      if (++entries[enter] > 4 && im[enter] == Mode::Stick) {
        // cycling through slipping rows (no convexity): the point enters frictionless from here
        im[enter] = Mode::Slip; sdir[enter].setZero();
      }
      x[enter] = 0.0;
    } else {
      // 2. converged normal problem: a sticking impulse outside the cone becomes a slipping impact on it
      const int worst = worst_outside_cone();
      if (worst < 0) break;  // converged
      slip_on_cone(worst);
      std::fill(blocked.begin(), blocked.end(), 0);
    }
    // 3. solve S; while the solution pulls at a point, cut the step from x at the first impulse reaching zero
    for (int inner = 0; inner <= 3 * nc; ++inner) {
      solve_set();
      double scale = 1e-300;
      for (int i = 0; i < nc; ++i) scale = std::max(scale, std::abs(Pn[i]));
      const double tol = 1e-10 * scale;
      if (enter >= 0 && inS[enter] && Pn[enter] < -tol) {
        // the entering point cannot be held without pulling when it sticks: a slipping impact (direction
        // -P_t/|P_t|), then a frictionless one
        if (im[enter] == Mode::Stick && Pt[enter].norm() > 0) { slip_on_cone(enter); continue; }
        if (im[enter] == Mode::Slip && sdir[enter].norm() > 0) { sdir[enter].setZero(); continue; }
      }
      double alpha = 1.0; int leave = -1;
      for (int i = 0; i < nc; ++i) {
        if (!inS[i] || keep[i] || Pn[i] >= -tol) continue;
        const double a = x[i] / (x[i] - Pn[i]);
        if (a < alpha || leave < 0) { alpha = std::min(alpha, a); leave = i; }
      }
      if (leave < 0) { x = Pn; break; }
      for (int i = 0; i < nc; ++i)
        if (inS[i] && !keep[i]) x[i] += alpha * (Pn[i] - x[i]);
      x[leave] = 0.0;
      for (int i = 0; i < nc; ++i)
        if (inS[i] && !keep[i] && x[i] <= tol) { inS[i] = 0; x[i] = 0.0; }
    }
    if (enter >= 0 && !inS[enter]) blocked[enter] = 1;           // it could not enter: try another point
    else if (enter >= 0) std::fill(blocked.begin(), blocked.end(), 0);  // the set changed
  }
  solve_set();
  // Capture: a point of K that the solution leaves out but that separates slower than kCaptureSpeed is held
  // (v^+_n = 0): its impulse is about zero and it barely moves (a degenerate, near-simultaneous strike, or
  // the tail of a rocking sequence: a rebound below the capture velocity is stopped), so that no flight shorter
  // than the integrator's resolution follows. It is held like every point of S: sticking if its impulse is inside
  // the cone, else slipping on it; one held by a pulling impulse (of the size of its effective mass times its
  // separation speed) gets no friction and keeps sliding. (Captured points used to be held sticking whatever the
  // impulse: at the end of a toe-heel rocking burst of Cassie's flat walk a sliding heel captured at 1.2e-4 m/s
  // took an impulse of 0.065 N s, against about 1e-4 N s at the impacts before it, the foot then slid for 30 ms
  // and the walk drifted sideways at 0.3 m/s.) A point already at rest along n (|v^+_n| <= vel_tol, the
  // complementary alternative P_n = 0 of a point in S) needs no row and simply stays closed.
  std::vector<char> closed(nc, 0);
  {
    bool captured = false;
    for (int i = 0; i < nc; ++i) {
      if (!inK[i] || inS[i] || keep[i] || (isImp[i] && e_eff[i] > 0)) continue;
      const double w = velocity_n(i) - target[i];
      if (w <= vtol) { closed[i] = 1; continue; }
      if (w < kCaptureSpeed) {
        inS[i] = 1; im[i] = Mode::Stick; captured = true;
        R.captured.push_back(i);
      }
    }
    if (captured) {
      solve_set();
      for (int pass = 0; pass < 2 * nc; ++pass) {
        // a captured point held by a (small) pulling impulse gets no friction from it: frictionless
        int pull = -1;
        for (int i : R.captured)
          if (Pn[i] < 0 && !(im[i] == Mode::Slip && sdir[i].norm() == 0)) { pull = i; break; }
        if (pull >= 0) { im[pull] = Mode::Slip; sdir[pull].setZero(); solve_set(); continue; }
        const int worst = worst_outside_cone();
        if (worst < 0) break;
        slip_on_cone(worst);
        solve_set();
      }
    }
  }
  for (int i = 0; i < nc; ++i)
    if (!inS[i] && !closed[i] && pre[i] != Mode::Free && enabled_[i]) R.released.push_back(i);
  // Post-impact modes.
  R.u_plus = up;
  R.impact_mode.assign(nc, Mode::Free);
  R.post_mode.assign(nc, Mode::Free);
  for (int i = 0; i < nc; ++i) {
    if (closed[i]) {  // at rest along n without an impulse: closed, sticking or sliding as it moves
      const Vector3d vp = J.middleRows(3 * i, 3) * up;
      R.post_mode[i] = (vp - n[i] * n[i].dot(vp)).norm() > opt_.vel_tol ? Mode::Slip : Mode::Stick;
      continue;
    }
    if (!inS[i]) continue;
    R.impact_mode[i] = im[i];
    R.impulse[i] = (im[i] == Mode::Stick) ? Vector3d(Pn[i] * n[i] + Pt[i][0] * t1[i] + Pt[i][1] * t2[i])
                                          : Vector3d(Pn[i] * (n[i] - mu[i] * sdir[i]));
    // a pushing, sliding point left with a frictionless impulse is the active set's fallback, not a solution of
    // the friction problem: listed so that it is never reported as a slipping impact on the cone
    const bool captured_i = std::find(R.captured.begin(), R.captured.end(), i) != R.captured.end();
    if (im[i] == Mode::Slip && sdir[i].norm() == 0 && Pn[i] > 0 && mu[i] > 0 && !captured_i)
      R.frictionless.push_back(i);
    const Vector3d vp = J.middleRows(3 * i, 3) * up;
    const double vnp = n[i].dot(vp);
    if (isImp[i] && e_eff[i] > 0 && vnp > opt_.vel_tol) { R.post_mode[i] = Mode::Free; continue; }  // rebound
    const Vector3d vt = vp - n[i] * vnp;
    R.post_mode[i] = (im[i] == Mode::Slip && vt.norm() > opt_.vel_tol) ? Mode::Slip : Mode::Stick;
  }
  return R;
}

void HybridPlant::apply_impact(double t, const std::vector<int>& touching, const std::vector<int>& forced) {
  const int nc = num_contacts();
  load(t, x_.data());
  const VectorXd q = model_.q(), u = model_.u();
  std::vector<double> e(nc, 0.0);
  bool zeno = false;
  MatrixXd J; VectorXd Jdotu, pos, vel;
  model_.stations(cbody_, cpos_, J, Jdotu, pos, vel);
  for (int i : touching) {
    ContactState& c = cs_[i];
    const Vector3d p = pos.segment<3>(3 * i);
    c.patch = terrain_.patch_at(p[0], p[1]);
    Vector3d n, t1, t2;
    terrain_.frame(c.patch, model_.planar(), n, t1, t2);
    const double vn = n.dot(vel.segment<3>(3 * i));
    log(t, "touchdown", i, -vn);
    // Zeno: an impact slower than zeno_speed, or too many impacts of this point in zeno_window, is made
    // plastic, so the chattering sequence ends in sustained contact instead of an infinite series.
    c.impact_times.push_back(t);
    while (!c.impact_times.empty() && c.impact_times.front() < t - opt_.zeno_window) c.impact_times.pop_front();
    e[i] = model_.spec().contacts[i].restitution;
    const bool slow = -vn < opt_.zeno_speed && e[i] > 0;
    if (slow || int(c.impact_times.size()) >= opt_.zeno_count) {
      std::ostringstream s;
      s << "chattering contact: impact speed " << -vn << " m/s, " << c.impact_times.size()
        << " impacts in the window; sustained contact from here";
      log(t, "zeno", i, -vn, s.str());
      e[i] = -1;  // plastic, and kept in contact by the impact map
      zeno = true;
    }
  }
  // A chattering sequence (possibly rocking between several points): the points already in contact are
  // kept too, so the sequence ends in sustained multi-point contact instead of alternating releases.
  if (zeno)
    for (int i = 0; i < nc; ++i)
      if (cs_[i].mode != Mode::Free) e[i] = -1;
  for (int i : forced) e[i] = -2;  // sticking impact without the cone check (Painleve resolution)
  const double T_minus = model_.kinetic_energy();
  ImpactResult R = impact_map(q, u, touching, modes(), e);
  ++impacts_;
  if (!R.frictionless.empty()) ++fallback_impacts_;
  x_.tail(model_.nu()) = R.u_plus;
  load(t, x_.data());
  impact_energy_.push_back({t, T_minus, model_.kinetic_energy()});
  model_.stations(cbody_, cpos_, J, Jdotu, pos, vel);
  for (int i = 0; i < nc; ++i) {
    const bool was = cs_[i].mode != Mode::Free;
    // the fallback of the active set is logged as such (an impact whose impulse is frictionless, and an event
    // of its own kind for counting), never as a slipping impact on the cone
    const bool fallback = std::find(R.frictionless.begin(), R.frictionless.end(), i) != R.frictionless.end();
    if (R.impact_mode[i] != Mode::Free)
      log(t, "impact", i, R.impulse[i].norm(), fallback ? std::string("impulse frictionless (fallback)")
                                                       : std::string("impulse mode ") + mode_name(R.impact_mode[i]));
    if (fallback)
      log(t, "frictionless_impact", i, R.impulse[i].norm(),
          "fallback: no slipping impulse on the friction cone found; the impulse is frictionless");
    if (std::find(R.released.begin(), R.released.end(), i) != R.released.end())
      log(t, "release", i, 0, "pulling impulse: released");
    const Mode pm = R.post_mode[i];
    if (pm == Mode::Stick) {
      stick_at(i, Dynamics());
    } else if (pm == Mode::Slip) {
      Vector3d n, t1, t2;
      const Vector3d p = pos.segment<3>(3 * i);
      cs_[i].patch = terrain_.patch_at(p[0], p[1]);
      terrain_.frame(cs_[i].patch, model_.planar(), n, t1, t2);
      const Vector3d v = vel.segment<3>(3 * i);
      cs_[i].mode = Mode::Slip;
      cs_[i].armed = true;
      cs_[i].rising = false;
      cs_[i].slip_dir = (v - n * n.dot(v)).normalized();
    } else {
      if (was && !model_.spec().contacts[i].bilateral) {
        Vector3d n, t1, t2;
        terrain_.frame(cs_[i].patch, model_.planar(), n, t1, t2);
        const double vnp = n.dot(vel.segment<3>(3 * i));
        cs_[i].mode = Mode::Free;
        // Released while moving into the terrain (assumption (iv)): disarm until it comes out again.
        cs_[i].armed = vnp >= -opt_.vel_tol && !model_.spec().contacts[i].ignore_scuffing;
        cs_[i].rising = cs_[i].armed;
        cs_[i].gap_ref = (terrain_.gap(cs_[i].patch, model_.planar(), pos.segment<3>(3 * i)) - crad_[i]);
        if (!cs_[i].armed)
          log(t, "disarm", i, vnp, model_.spec().contacts[i].ignore_scuffing
                                       ? "released; terrain ignored until it passes the stance point"
                                       : "released point moves into the terrain; ignored until it leaves");
        else log(t, "liftoff", i, vnp, "released by the impact");
      }
      if (std::find(touching.begin(), touching.end(), i) != touching.end()) {  // rebound
        cs_[i].mode = Mode::Free;
        cs_[i].armed = true;
        cs_[i].rising = true;
        cs_[i].gap_ref = (terrain_.gap(cs_[i].patch, model_.planar(), pos.segment<3>(3 * i)) - crad_[i]);
      }
    }
  }
}

}  // namespace plant
