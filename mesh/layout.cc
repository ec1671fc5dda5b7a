#include "mesh/layout.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <utility>

#include "geometry/spherical_geometry.h"

namespace fastcal::mesh {
namespace {
constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;
}

ApexPoint Layout::PointFromDirection(const Eigen::Vector3d& direction) {
  ApexPoint p;
  p.direction = direction.normalized();
  const geometry::AzZen a = geometry::AzZenFromDirection(p.direction);
  p.azimuth_deg = a.azimuth_deg;
  p.zenith_deg = a.zenith_deg;
  return p;
}

ApexPoint Layout::PointFromAzZen(double azimuth_deg, double zenith_deg) {
  ApexPoint p;
  p.azimuth_deg = azimuth_deg;
  p.zenith_deg = zenith_deg;
  p.direction = geometry::DirectionFromAzZen(azimuth_deg, zenith_deg);
  return p;
}

LayoutStats ComputeLayoutStats(const Layout& layout) {
  LayoutStats s;
  const int n = static_cast<int>(layout.points.size());
  s.num_points = n;
  s.num_triangles = static_cast<int>(layout.triangles.size());
  std::vector<char> is_vertex(n, 0), is_mid(n, 0);
  std::map<std::pair<PointId, PointId>, int> edge_use;
  double sum = 0.0, sum2 = 0.0;
  s.edge_min_m = std::numeric_limits<double>::infinity();
  s.edge_max_m = 0.0;
  s.min_corner_angle_deg = 180.0;
  s.max_corner_angle_deg = 0.0;
  for (const TriangleNodes& t : layout.triangles) {
    bool ok = true;
    for (PointId id : t) ok = ok && id >= 0 && id < n;
    if (!ok) continue;
    for (int k = 0; k < 3; ++k) is_vertex[t[k]] = 1;
    for (int k = 3; k < 6; ++k) is_mid[t[k]] = 1;
    const Eigen::Vector3d* v[3];
    for (int k = 0; k < 3; ++k) v[k] = &layout.points[t[k]].direction;
    s.total_area_sr += geometry::SphericalTriangleArea(*v[0], *v[1], *v[2]);
    for (int k = 0; k < 3; ++k) {
      const double ang = geometry::SphericalCornerAngle(*v[k], *v[(k + 1) % 3], *v[(k + 2) % 3]) * kRadToDeg;
      s.min_corner_angle_deg = std::min(s.min_corner_angle_deg, ang);
      s.max_corner_angle_deg = std::max(s.max_corner_angle_deg, ang);
      PointId a = t[k], b = t[(k + 1) % 3];
      if (a > b) std::swap(a, b);
      if (edge_use[{a, b}]++ == 0) {
        const double len = geometry::CentralAngle(layout.points[a].direction, layout.points[b].direction) * layout.trajectory_radius_m;
        sum += len;
        sum2 += len * len;
        s.edge_min_m = std::min(s.edge_min_m, len);
        s.edge_max_m = std::max(s.edge_max_m, len);
      }
    }
  }
  s.num_edges = static_cast<int>(edge_use.size());
  for (const auto& [e, uses] : edge_use) s.num_boundary_edges += (uses == 1);
  for (int i = 0; i < n; ++i) {
    s.num_vertices += is_vertex[i];
    s.num_midpoints += is_mid[i];
  }
  s.euler_characteristic = s.num_vertices - s.num_edges + s.num_triangles;
  if (s.num_edges > 0) {
    s.edge_mean_m = sum / s.num_edges;
    const double var = std::max(0.0, sum2 / s.num_edges - s.edge_mean_m * s.edge_mean_m);
    s.edge_rms_spread = std::sqrt(var) / s.edge_mean_m;
  } else {
    s.edge_min_m = 0.0;
  }
  return s;
}

std::string LayoutStats::Report() const {
  char buf[768];
  std::snprintf(buf, sizeof(buf),
                "points: %d (vertices %d + midpoints %d)\n"
                "triangles: %d\n"
                "edges: %d (boundary %d), Euler characteristic V-E+T = %d\n"
                "edge length [m]: min %.3f  mean %.3f  max %.3f  (std/mean %.4f)\n"
                "corner angles [deg]: min %.2f  max %.2f\n"
                "total triangle area: %.9f sr\n",
                num_points, num_vertices, num_midpoints, num_triangles, num_edges, num_boundary_edges, euler_characteristic, edge_min_m,
                edge_mean_m, edge_max_m, edge_rms_spread, min_corner_angle_deg, max_corner_angle_deg, total_area_sr);
  return buf;
}

}  // namespace fastcal::mesh
