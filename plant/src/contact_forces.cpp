// Contact forces: the constrained dynamics of the continuous phase for given modes, (A.1)-(A.2) generalised to
// stick, slip and loop rows (solve, dynamics), and the redistribution of the multipliers of statically
// indeterminate sticking sets (a sole's corners) within the null space of the body wrench, shared with the
// impact map.
#include "hybrid.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace plant {

// ---------------------------------------------------------------------------------------------- indeterminate sets
namespace {
// Several sticking points on one rigid body (a flat sole's corners) make the contact problem statically
// indeterminate: only the body's resultant wrench is determined by the dynamics, and the minimum-norm multipliers
// of the complete orthogonal decomposition may pull at one corner while a non-pulling distribution of the same
// wrench exists (the centre of pressure inside the support polygon). Such a corner was released, touched down
// again, was released ... (chattering). Here the forces (or impulses) of one group are redistributed without
// changing the body wrench (so neither udot nor u^+ changes):
// - normal forces N_k: the wrench of a normal distribution is (sum N_k, sum N_k rho_k) with rho_k the in-plane
//   offsets; its null space (one direction for 4 corners of a quadrilateral) is searched for the max-min
//   distribution max_s min_k (N_k + s v_k). It is positive while the centre of pressure is inside the support
//   polygon, reaches zero at the corners of an edge when it arrives at that edge and is negative past it, so the
//   lift-off guard lambda_n of every corner is the physical "the foot starts to roll about an edge" condition.
// - tangential forces (coplanar points only, so that the in-plane moment of the tangential forces is set by
//   their sum): the distribution of least sum |f_k|^2 / N_k with the same resultant and torsion, f_k = N_k (a +
//   b n x rho_k), rho_k about the centre of pressure: equal friction ratios |F_t| / sum N without torsion.
// Points on different bodies are coupled through the joints (no indeterminacy); other groups are left as solved.
void redistribute(const std::vector<int>& idx, const std::vector<Vector3d>& p, const Vector3d& n, const Vector3d& t1,
                  const Vector3d& t2, std::vector<double>& N, std::vector<Eigen::Vector2d>& T) {
  const int m = int(idx.size());
  if (m < 2) return;
  Vector3d c = Vector3d::Zero();
  for (int k = 0; k < m; ++k) c += p[idx[k]] / m;
  MatrixXd E(3, m);
  double hmin = 1e300, hmax = -1e300, scale = 0;
  for (int k = 0; k < m; ++k) {
    const Vector3d r = p[idx[k]] - c;
    E(0, k) = 1.0; E(1, k) = r.dot(t1); E(2, k) = r.dot(t2);
    hmin = std::min(hmin, r.dot(n)); hmax = std::max(hmax, r.dot(n));
    scale = std::max(scale, r.norm());
  }
  if (!(scale > 0)) return;
  if (m == 4) {  // one redundant normal direction (non-collinear quadrilateral)
    Eigen::JacobiSVD<MatrixXd> svd(E, Eigen::ComputeFullV);
    const auto& sv = svd.singularValues();
    if (sv[2] > 1e-6 * sv[0]) {
      const VectorXd v = svd.matrixV().col(3);
      // max over s of min_k (N_k + s v_k): at an intersection of two of the lines
      double best = -1e300, sbest = 0;
      for (int a = 0; a < m; ++a)
        for (int b = a + 1; b < m; ++b) {
          if (std::abs(v[a] - v[b]) < 1e-12) continue;
          const double s = (N[idx[b]] - N[idx[a]]) / (v[a] - v[b]);
          double f = 1e300;
          for (int k = 0; k < m; ++k) f = std::min(f, N[idx[k]] + s * v[k]);
          if (f > best) { best = f; sbest = s; }
        }
      for (int k = 0; k < m; ++k) N[idx[k]] += sbest * v[k];
    }
  }
  if (hmax - hmin > 1e-6 * std::max(scale, 1.0)) return;  // not coplanar: tangential forces left as solved
  double Ns = 0;
  Vector3d cop = Vector3d::Zero();
  for (int k = 0; k < m; ++k) {
    if (N[idx[k]] < 0) return;  // a pulling point: the group is being released, leave it to the mode logic
    Ns += N[idx[k]];
    cop += N[idx[k]] * p[idx[k]];
  }
  if (!(Ns > 0)) return;
  cop /= Ns;
  Vector3d F = Vector3d::Zero();
  double tors = 0, J2 = 0;
  std::vector<Vector3d> rho(m);
  for (int k = 0; k < m; ++k) {
    const Vector3d r = p[idx[k]] - cop;
    rho[k] = r - n * n.dot(r);
    const Vector3d f = T[idx[k]][0] * t1 + T[idx[k]][1] * t2;
    F += f;
    tors += n.dot(rho[k].cross(f));
    J2 += N[idx[k]] * rho[k].squaredNorm();
  }
  if (!(J2 > 1e-12 * Ns * scale * scale)) return;  // the load sits at one point: no torsion arm
  const Vector3d a = F / Ns;
  const double b = tors / J2;
  for (int k = 0; k < m; ++k) {
    const Vector3d f = N[idx[k]] * (a + b * n.cross(rho[k]));
    T[idx[k]] = Eigen::Vector2d(f.dot(t1), f.dot(t2));
  }
}
}  // namespace

// ---------------------------------------------------------------------------------------------- min-norm solve
namespace {
// Minimum-norm solution of Del lambda = c for a symmetric positive semidefinite Delassus matrix (every row's force
// direction is its constraint direction, Del = Y^T Y): pivoted Cholesky P^T Del P = R^T R, stopped when the largest
// remaining pivot is at most m eps times the largest diagonal entry (the rank rule of the complete orthogonal
// decomposition, |r_kk| <= m eps |r_00|, applied to Del = R^T R), then lambda = Del^+ c = P R^T (R R^T)^-2 R P^T c
// (R has full row rank r). The same multipliers as the complete orthogonal decomposition, at a third of its cost.
VectorXd min_norm_psd_solve(const MatrixXd& Del, const VectorXd& c) {
  const int m = int(Del.rows());
  std::vector<int> perm(m);
  VectorXd dg = Del.diagonal();
  for (int i = 0; i < m; ++i) perm[i] = i;
  const double tol = m * std::numeric_limits<double>::epsilon() * std::max(dg.maxCoeff(), 0.0);
  MatrixXd R = MatrixXd::Zero(m, m);  // row k: pivot k, columns in pivoted order
  int r = 0;
  for (; r < m; ++r) {
    int p = r;
    for (int j = r + 1; j < m; ++j)
      if (dg[j] > dg[p]) p = j;
    if (!(dg[p] > tol)) break;
    if (p != r) {
      std::swap(perm[p], perm[r]);
      std::swap(dg[p], dg[r]);
      R.col(p).swap(R.col(r));
    }
    const double rkk = std::sqrt(dg[r]);
    R(r, r) = rkk;
    for (int j = r + 1; j < m; ++j) {
      double v = Del(perm[r], perm[j]);
      for (int i = 0; i < r; ++i) v -= R(i, r) * R(i, j);
      R(r, j) = v / rkk;
      dg[j] -= R(r, j) * R(r, j);
    }
  }
  VectorXd lam = VectorXd::Zero(m);
  if (r == 0) return lam;
  VectorXd cp(m);
  for (int j = 0; j < m; ++j) cp[j] = c[perm[j]];
  const auto Rr = R.topRows(r);
  const Eigen::LLT<MatrixXd> G(Rr * Rr.transpose());
  const VectorXd z = G.solve(G.solve(Rr * cp));
  const VectorXd lp = Rr.transpose() * z;
  for (int j = 0; j < m; ++j) lam[perm[j]] = lp[j];
  return lam;
}
}  // namespace

std::vector<char> HybridPlant::sticking_groups(const std::vector<Mode>& modes) const {
  const int nc = num_contacts();
  std::vector<char> out(nc, 0);
  for (int i = 0; i < nc; ++i) {
    if (modes[i] != Mode::Stick || !enabled_[i] || model_.spec().contacts[i].bilateral) continue;
    bool mixed = false;  // a slipping point on the same body couples its normal force to a tangential one
    for (int j = 0; j < nc; ++j) mixed = mixed || (cbody_[j] == cbody_[i] && enabled_[j] && modes[j] == Mode::Slip);
    out[i] = !mixed;
  }
  return out;
}

void HybridPlant::redistribute_groups(const std::vector<Vector3d>& p, const std::vector<Vector3d>& n,
                                      const std::vector<Vector3d>& t1, const std::vector<Vector3d>& t2,
                                      const std::vector<char>& sticking, std::vector<double>& N,
                                      std::vector<Eigen::Vector2d>& T) const {
  const int nc = num_contacts();
  std::vector<char> done(nc, 0);
  for (int i = 0; i < nc; ++i) {
    if (done[i] || !sticking[i]) continue;
    std::vector<int> idx;
    bool ok = true;
    for (int j = i; j < nc; ++j)
      if (cbody_[j] == cbody_[i] && !done[j] && sticking[j]) {
        done[j] = 1;
        idx.push_back(j);
        ok = ok && (n[j] - n[i]).norm() < 1e-12 && crad_[j] == crad_[i];
      }
    if (ok) redistribute(idx, p, n[i], t1[i], t2[i], N, T);
  }
}

// ---------------------------------------------------------------------------------------------- dynamics
// Constrained dynamics for the given modes (A.1)-(A.2), generalised:
//   D qdd + h = B tau + Q_ext + F^T lambda,     A qdd + Adot u = -2 w (A u) - w^2 phi   (Baumgarte)
// with one row per constrained direction: stick rows n, t1 (, t2); slip row n whose force direction is
// n - mu s (Coulomb friction opposing the sliding direction s); loop rows e_k (p_a - p_b).
void HybridPlant::solve_key(double t, const std::vector<Mode>& modes, std::vector<double>& key) const {
  key.clear();
  key.push_back(t);
  key.insert(key.end(), model_.q().data(), model_.q().data() + model_.nq());
  key.insert(key.end(), model_.u().data(), model_.u().data() + model_.nu());
  key.insert(key.end(), tau_.data(), tau_.data() + tau_.size());
  for (const ExternalForce& e : ext_) {
    key.push_back(e.body);
    key.push_back(e.t0);
    for (int r = 0; r < 3; ++r) key.insert(key.end(), {e.point[r], e.force[r], e.rate[r]});
  }
  for (int i = 0; i < num_contacts(); ++i) {
    const ContactState& c = cs_[i];
    key.insert(key.end(), {double(int(modes[i])), enabled_[i] ? 1.0 : 0.0, double(c.patch)});
    for (int r = 0; r < 3; ++r) key.insert(key.end(), {c.anchor[r], c.slip_dir[r]});
  }
  for (const auto& patch : terrain_.spec().patches) key.push_back(patch.mu);
}

const Dynamics& HybridPlant::solve(double t, const std::vector<Mode>& modes) {
  solve_key(t, modes, key_);
  for (int k = 0; k < kMemo; ++k)
    if (key_.size() == memo_key_[k].size() &&
        std::memcmp(key_.data(), memo_key_[k].data(), key_.size() * sizeof(double)) == 0) {
      ++stats_.solve_reuses;
      return memo_[k];
    }
  const int k = memo_next_;
  memo_next_ = (memo_next_ + 1) % kMemo;
  memo_[k] = compute_dynamics(t, modes);
  memo_key_[k].swap(key_);
  return memo_[k];
}

Dynamics HybridPlant::compute_dynamics(double t, const std::vector<Mode>& modes) {
  const int nu = model_.nu(), nc = num_contacts();
  const bool planar = model_.planar();
  ++stats_.solves;
  Dynamics d;
  VectorXd rhs = model_.actuation(tau_) + model_.spring_force() - model_.bias();
  for (const ExternalForce& e : ext_) {
    // A zero push adds nothing (the plant FMUs hold one on the base at every step when their push inputs are 0):
    // no station Jacobian for it.
    if (e.force.isZero(0.0) && e.rate.isZero(0.0)) continue;
    const Vector3d F = e.force + e.rate * (t - e.t0);
    rhs += model_.station_jacobian(e.body, e.point).transpose() * F;
  }
  VectorXd Jdotu;
  model_.stations(cbody_, cpos_, d.J, Jdotu, d.pos, d.vel);
  d.lambda_n.assign(nc, 0.0);
  d.lambda_t.assign(nc, Eigen::Vector2d::Zero());
  d.force.assign(nc, Vector3d::Zero());
  d.gap.assign(nc, 0.0); d.v_n.assign(nc, 0.0); d.a_n.assign(nc, 0.0); d.delassus_n.assign(nc, 1.0);
  d.v_t.assign(nc, Vector3d::Zero());
  d.n.resize(nc); d.t1.resize(nc); d.t2.resize(nc); d.patch.assign(nc, 0);
  const int ntan = planar ? 1 : 2;
  const double w = opt_.baumgarte_omega;

  // Rows.
  std::vector<Eigen::RowVectorXd> Arows, Frows;
  std::vector<double> b;
  std::vector<std::pair<int, int>> owner;  // (contact, 0 normal / 1,2 tangents); contact -1 for loops
  for (int i = 0; i < nc; ++i) {
    const Vector3d p = d.pos.segment<3>(3 * i), v = d.vel.segment<3>(3 * i);
    const Mode m = modes[i];
    int patch = (m == Mode::Stick) ? cs_[i].patch : terrain_.patch_at(p[0], p[1]);
    d.patch[i] = patch;
    terrain_.frame(patch, planar, d.n[i], d.t1[i], d.t2[i]);
    d.gap[i] = (terrain_.gap(patch, planar, p) - crad_[i]);
    d.v_n[i] = d.n[i].dot(v);
    d.v_t[i] = v - d.n[i] * d.v_n[i];
    if (!enabled_[i] || m == Mode::Free) continue;
    const auto Ji = d.J.middleRows(3 * i, 3);
    const auto ai = Jdotu.segment<3>(3 * i);
    const double mu = terrain_.mu(patch);
    if (m == Mode::Stick) {
      const Vector3d dirs[3] = {d.n[i], d.t1[i], d.t2[i]};
      for (int k = 0; k <= ntan; ++k) {
        const Vector3d& e = dirs[k];
        Eigen::RowVectorXd r = e.transpose() * Ji;
        Arows.push_back(r); Frows.push_back(r);
        b.push_back(-e.dot(ai) - 2 * w * e.dot(v) - w * w * e.dot(p - cs_[i].anchor));
        owner.emplace_back(i, k);
      }
    } else {  // slip
      const Vector3d& e = d.n[i];
      Arows.push_back(e.transpose() * Ji);
      Frows.push_back((e - mu * cs_[i].slip_dir).transpose() * Ji);
      b.push_back(-e.dot(ai) - 2 * w * e.dot(v) - w * w * d.gap[i]);
      owner.emplace_back(i, 0);
    }
  }
  if (!lbody_.empty()) {
    MatrixXd JL; VectorXd bL, pL, vL;
    model_.stations(lbody_, lpos_, JL, bL, pL, vL);
    for (size_t l = 0; l < lbody_.size() / 2; ++l) {
      const int a0 = int(6 * l), b0 = a0 + 3;
      if (llen_[l] > 0) {
        // Distance loop (massless rod): phi = |d| - L, d = p_a - p_b, e = d / |d|. Row e^T (J_a - J_b);
        // phi_dd = e . (a_a - a_b) + (|v|^2 - (e . v)^2) / |d| with v = v_a - v_b.
        const Vector3d dv = pL.segment<3>(a0) - pL.segment<3>(b0), vv = vL.segment<3>(a0) - vL.segment<3>(b0);
        const double dn = dv.norm();
        if (!(dn > 0)) throw std::runtime_error("distance loop: the two points coincide");
        const Vector3d e = dv / dn;
        const double ev = e.dot(vv);
        Eigen::RowVectorXd r = e.transpose() * (JL.middleRows(a0, 3) - JL.middleRows(b0, 3));
        Arows.push_back(r); Frows.push_back(r);
        b.push_back(-e.dot(bL.segment<3>(a0) - bL.segment<3>(b0)) - (vv.squaredNorm() - ev * ev) / dn -
                    2 * w * ev - w * w * (dn - llen_[l]));
        owner.emplace_back(-1, 0);
        continue;
      }
      for (int k = 0; k < 3; ++k) {
        if (planar && k == 1) continue;  // y rows vanish identically for planar models
        const int ra = a0 + k, rb = b0 + k;
        Eigen::RowVectorXd r = JL.row(ra) - JL.row(rb);
        Arows.push_back(r); Frows.push_back(r);
        b.push_back(-(bL[ra] - bL[rb]) - 2 * w * (vL[ra] - vL[rb]) - w * w * (pL[ra] - pL[rb]));
        owner.emplace_back(-1, k);
      }
    }
  }
  // Schur complement with the tree factorisation D = L^T L (model.cpp): Y = L^-T F^T, the Delassus matrix
  // A D^-1 F^T = (L^-T A^T)^T Y, the free accelerations u0 = L^-1 L^-T rhs, udot = L^-1 (L^-T rhs + Y lambda).
  const int m = int(Arows.size());
  model_.factor_mass();
  VectorXd y = rhs;
  model_.solve_lt(y.data());
  VectorXd u0 = y;
  model_.solve_l(u0.data());
  if (m == 0) {
    d.udot = u0;
  } else {
    MatrixXd A(m, nu), YF(nu, m);
    VectorXd bb(m);
    for (int r = 0; r < m; ++r) {
      A.row(r) = Arows[r]; bb[r] = b[r];
      YF.col(r) = Frows[r].transpose();
      model_.solve_lt(YF.col(r).data());
    }
    MatrixXd YA = YF;
    for (int r = 0; r < m; ++r)
      if (owner[r].first >= 0 && modes[owner[r].first] == Mode::Slip) {  // slip row: force direction n - mu s
        YA.col(r) = Arows[r].transpose();
        model_.solve_lt(YA.col(r).data());
      }
    const MatrixXd Del = YA.transpose() * YF;
    // Minimum-norm multipliers when rows are redundant: pivoted Cholesky when Del is symmetric (no slip row),
    // else the complete orthogonal decomposition.
    bool slip = false;
    for (int r = 0; r < m; ++r) slip = slip || (owner[r].first >= 0 && modes[owner[r].first] == Mode::Slip);
    const VectorXd c = bb - A * u0;
    VectorXd lam = slip ? VectorXd(Del.completeOrthogonalDecomposition().solve(c)) : min_norm_psd_solve(Del, c);

    y += YF * lam;
    model_.solve_l(y.data());
    d.udot = y;
    for (int r = 0; r < m; ++r) {
      const int i = owner[r].first, k = owner[r].second;
      if (i < 0) continue;
      if (k == 0 && modes[i] == Mode::Slip) d.delassus_n[i] = Del(r, r);
      if (k == 0) d.lambda_n[i] = lam[r];
      else d.lambda_t[i][k - 1] = lam[r];
    }
    std::vector<Vector3d> pc(nc);
    for (int i = 0; i < nc; ++i) pc[i] = d.pos.segment<3>(3 * i);
    redistribute_groups(pc, d.n, d.t1, d.t2, sticking_groups(modes), d.lambda_n, d.lambda_t);
    for (int i = 0; i < nc; ++i) {
      if (modes[i] == Mode::Stick)
        d.force[i] = d.lambda_n[i] * d.n[i] + d.lambda_t[i][0] * d.t1[i] + d.lambda_t[i][1] * d.t2[i];
      else if (modes[i] == Mode::Slip) {
        const double mu = terrain_.mu(d.patch[i]);
        d.force[i] = d.lambda_n[i] * (d.n[i] - mu * cs_[i].slip_dir);
        d.lambda_t[i][0] = d.force[i].dot(d.t1[i]);
        d.lambda_t[i][1] = d.force[i].dot(d.t2[i]);
      }
    }
  }
  d.a_t.assign(nc, Vector3d::Zero());
  for (int i = 0; i < nc; ++i) {
    const Vector3d a = d.J.middleRows(3 * i, 3) * d.udot + Jdotu.segment<3>(3 * i);
    d.a_n[i] = d.n[i].dot(a);
    d.a_t[i] = a - d.n[i] * d.a_n[i];
  }
  return d;
}

Dynamics HybridPlant::dynamics() {
  load(t_, x_.data());
  return solve(t_, modes());
}

}  // namespace plant
