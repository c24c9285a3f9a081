// Terrain: piecewise-planar patches z = z0 + k_x x + k_y y, each with its friction coefficient; the patch under a
// point, its frame (n, t1, t2) and the signed gap along n (see hybrid.hpp).
#include "hybrid.hpp"

#include <cmath>

namespace plant {

// ---------------------------------------------------------------------------------------------- terrain
Terrain::Terrain(const TerrainSpec& spec) : spec_(spec) {
  if (spec_.patches.empty()) throw std::invalid_argument("terrain: at least one patch is required");
  for (const PatchSpec& p : spec_.patches)
    if (!(p.mu >= 0) || !std::isfinite(p.z0) || !std::isfinite(p.k_x) || !std::isfinite(p.k_y))
      throw std::invalid_argument("terrain: patch with non-finite plane or negative mu");
}

int Terrain::patch_at(double x, double y) const {
  for (size_t i = 0; i < spec_.patches.size(); ++i) {
    const PatchSpec& p = spec_.patches[i];
    if (x >= p.x_min && x < p.x_max && y >= p.y_min && y < p.y_max) return int(i);
  }
  return int(spec_.patches.size()) - 1;  // outside every patch: the last one extends
}

void Terrain::frame(int i, bool planar, Vector3d& n, Vector3d& t1, Vector3d& t2) const {
  const PatchSpec& p = spec_.patches[i];
  const double ky = planar ? 0.0 : p.k_y;  // a planar robot sees the section y = 0 of the plane
  n = Vector3d(-p.k_x, -ky, 1.0).normalized();
  t1 = Vector3d(1.0, 0.0, p.k_x).normalized();
  t2 = n.cross(t1);
}

double Terrain::gap(int i, bool planar, const Vector3d& x) const {
  const PatchSpec& p = spec_.patches[i];
  const double ky = planar ? 0.0 : p.k_y;
  return (x[2] - p.z0 - p.k_x * x[0] - ky * x[1]) / std::sqrt(1.0 + p.k_x * p.k_x + ky * ky);
}

}  // namespace plant
