// Snapshot: the complete hybrid state as plain doubles (serialize) and back (deserialize), so that a restored
// plant continues bit-identically (plant.Plant.save/restore, plant_get_state/plant_set_state, FMU state).
#include "hybrid.hpp"

namespace plant {

// ---------------------------------------------------------------------------------------------- snapshot
namespace {
constexpr double kSnapshotVersion = 1.0;
constexpr int kMaxPushes = 8;
constexpr int kPushFields = 11;    // per push slot: body, point, force, rate, t0 (serialize)
constexpr int kCounterFields = 3;  // the last values: impacts_, fallback_impacts_, max_drift_ (serialize)
}  // namespace

std::vector<double> HybridPlant::continuation_key() const {
  std::vector<double> d = serialize();
  const auto inputs = d.begin() + 4 + x_.size();  // after version, sizes, t, x: torques, pushes
  d.erase(inputs, inputs + tau_.size() + 1 + kMaxPushes * kPushFields);
  d.resize(d.size() - kCounterFields);
  return d;
}

std::vector<double> HybridPlant::serialize() const {
  std::vector<double> d;
  d.push_back(kSnapshotVersion);
  d.push_back(double(x_.size()));
  d.push_back(double(num_contacts()));
  d.push_back(t_);
  d.insert(d.end(), x_.data(), x_.data() + x_.size());
  d.insert(d.end(), tau_.data(), tau_.data() + tau_.size());
  if (ext_.size() > size_t(kMaxPushes)) throw std::runtime_error("serialize: more than 8 external forces");
  d.push_back(double(ext_.size()));
  for (int k = 0; k < kMaxPushes; ++k) {
    const ExternalForce e = k < int(ext_.size()) ? ext_[k] : ExternalForce();
    d.push_back(e.body);
    for (int r = 0; r < 3; ++r) d.push_back(e.point[r]);
    for (int r = 0; r < 3; ++r) d.push_back(e.force[r]);
    for (int r = 0; r < 3; ++r) d.push_back(e.rate[r]);
    d.push_back(e.t0);
  }
  for (int i = 0; i < num_contacts(); ++i) {
    const ContactState& c = cs_[i];
    d.push_back(double(int(c.mode)));
    d.push_back(c.armed ? 1.0 : 0.0);
    d.push_back(c.rising ? 1.0 : 0.0);
    d.push_back(enabled_[i] ? 1.0 : 0.0);
    for (int r = 0; r < 3; ++r) d.push_back(c.anchor[r]);
    for (int r = 0; r < 3; ++r) d.push_back(c.slip_dir[r]);
    d.push_back(c.patch);
    d.push_back(c.gap_ref);
    d.push_back(c.jammed ? 1.0 : 0.0);
  }
  for (const PatchSpec& p : terrain_.spec().patches) d.push_back(p.mu);
  d.push_back(double(next_fc_));
  d.push_back(double(impacts_));
  d.push_back(double(fallback_impacts_));
  d.push_back(max_drift_);
  return d;
}

void HybridPlant::deserialize(const std::vector<double>& d) {
  const size_t n = serialize().size();
  if (d.size() != n || d[0] != kSnapshotVersion || d[1] != double(x_.size()) || d[2] != double(num_contacts()))
    throw std::invalid_argument("deserialize: not a snapshot of this model (expected " + std::to_string(n) +
                                " values, version 1)");
  pending_apex_.clear();  // a snapshot carries no deferred post-impact settle
  history_key_.clear();   // nor CVODE's history: the next advance restarts it
  size_t k = 3;
  t_ = d[k++];
  for (int i = 0; i < x_.size(); ++i) x_[i] = d[k++];
  for (int i = 0; i < tau_.size(); ++i) tau_[i] = d[k++];
  const int ne = int(d[k++]);
  ext_.clear();
  for (int e = 0; e < kMaxPushes; ++e) {
    ExternalForce f;
    f.body = int(d[k++]);
    for (int r = 0; r < 3; ++r) f.point[r] = d[k++];
    for (int r = 0; r < 3; ++r) f.force[r] = d[k++];
    for (int r = 0; r < 3; ++r) f.rate[r] = d[k++];
    f.t0 = d[k++];
    if (e < ne) ext_.push_back(f);
  }
  for (int i = 0; i < num_contacts(); ++i) {
    ContactState& c = cs_[i];
    c.mode = Mode(int(d[k++]));
    c.armed = d[k++] != 0;
    c.rising = d[k++] != 0;
    enabled_[i] = d[k++] != 0;
    for (int r = 0; r < 3; ++r) c.anchor[r] = d[k++];
    for (int r = 0; r < 3; ++r) c.slip_dir[r] = d[k++];
    c.patch = int(d[k++]);
    c.gap_ref = d[k++];
    c.jammed = d[k++] != 0;
    c.impact_times.clear();
  }
  for (PatchSpec& p : terrain_.spec().patches) p.mu = d[k++];
  next_fc_ = size_t(d[k++]);
  impacts_ = long(d[k++]);
  fallback_impacts_ = long(d[k++]);
  max_drift_ = d[k++];
  load(t_, x_.data());
}

}  // namespace plant
