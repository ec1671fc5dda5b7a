// Checks of a query method shared by the interp tests (interp_query_test,
// interp_edge_model_test) on a synthetic database (tests/synthetic_database.h).
#pragma once

#include "interp/interpolator.h"
#include "tests/synthetic_database.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

namespace fastcal::interp {

// The largest |query - stored| [m] over every entry of `s`, queried with method `m` at its
// own standard paraboloid and temperature. A refused query is a test failure (with its
// message) and makes the result infinite.
inline double LargestErrorAtStandardParaboloids(const Interpolator& ip, const SyntheticDb& s, Method m) {
  double worst = 0;
  for (const auto& e : s.entries) {
    const QueryResult r = ip.QueryAxis(s.header.layout.points[e.p_index].direction, s.header.temperatures_c[e.t_index], m);
    if (!r.ok()) {
      ADD_FAILURE() << MethodName(m) << ": entry (" << e.t_index << ", " << e.p_index << "): " << r.message;
      return std::numeric_limits<double>::infinity();
    }
    for (int a = 0; a < ip.num_actuators(); ++a) worst = std::max(worst, std::abs(r.strokes_m[a] - e.strokes_m[a]));
  }
  return worst;
}

struct EdgeJump {
  int edge_points = 0;  // points on shared triangle edges that were compared
  double largest_m = 0;  // the largest stroke difference [m] (max norm) across the edge
};

// Five random points (seeded) on each edge of each triangle of `layout`, queried with method
// `m` at `temperature_c` 1e-10 to either side of the edge; the points where the two sides
// fall in different triangles (shared edges, both answered) are compared.
inline EdgeJump LargestJumpAcrossSharedEdges(const Interpolator& ip, const mesh::Layout& layout, double temperature_c, Method m) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0.05, 0.95);
  EdgeJump jump;
  for (size_t t = 0; t < layout.triangles.size(); ++t)
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d a = layout.points[layout.triangles[t][k]].direction,
                            b = layout.points[layout.triangles[t][(k + 1) % 3]].direction;
      const Eigen::Vector3d n = a.cross(b).normalized();
      for (int rep = 0; rep < 5; ++rep) {
        const Eigen::Vector3d on = (a + u(rng) * (b - a)).normalized();
        const QueryResult r1 = ip.QueryAxis((on + 1e-10 * n).normalized(), temperature_c, m);
        const QueryResult r2 = ip.QueryAxis((on - 1e-10 * n).normalized(), temperature_c, m);
        if (!r1.ok() || !r2.ok() || r1.triangle == r2.triangle) continue;  // boundary edge
        jump.largest_m = std::max(jump.largest_m, (r1.strokes_m - r2.strokes_m).lpNorm<Eigen::Infinity>());
        ++jump.edge_points;
      }
    }
  return jump;
}

}  // namespace fastcal::interp
