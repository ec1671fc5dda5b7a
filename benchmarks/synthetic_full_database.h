// A synthetic database of the full default size for the query and service benchmarks:
// the default layout (4101 paraboloids, 2004 triangles) x 11 temperatures x 2226
// actuators. The strokes are S0 + a smooth function of the apex and temperature +
// noise (building the real database takes hours) but the file, its size and the code
// path are the real ones.
#pragma once

#include "calib/database_header.h"
#include "database/database.h"
#include "mesh/layout_generator.h"

#include <cmath>
#include <random>
#include <string>
#include <vector>

namespace fastcal::bench {

inline void WriteFullSizeSyntheticDatabase(const std::string& path) {
  database::DatabaseHeader h;
  h.software_version = "bench";
  h.model_name = "synthetic full-size database";
  h.layout = mesh::GenerateCapLayout();
  h.temperatures_c = {-10, -5, 0, 5, 10, 15, 20, 25, 30, 35, 40};
  const int na = 2226, np = static_cast<int>(h.layout.points.size()), nt = 11;
  for (int a = 0; a < na; ++a) {
    const double th = 0.97 * a / na, ph = 0.37 * a;
    h.node_positions_m.insert(h.node_positions_m.end(),
                              {300.4 * std::sin(th) * std::cos(ph), 300.4 * std::sin(th) * std::sin(ph), -300.4 * std::cos(th)});
    h.s0_m.push_back(-0.01 * (1 + std::sin(0.1 * a)));
    h.actuator_ids.push_back("N" + std::to_string(a));
  }
  h.layout_sha256 = calib::LayoutHash(h.layout, h.temperatures_c);
  h.stroke_min_m = -0.6, h.stroke_max_m = 0.6;  // FAST's actuator range (checked on open)
  std::vector<database::EntryRecord> entries;
  entries.reserve(static_cast<size_t>(nt) * np);
  std::mt19937 rng(1);
  std::normal_distribution<double> g(0, 1e-3);
  for (int t = 0; t < nt; ++t)
    for (int p = 0; p < np; ++p) {
      database::EntryRecord e;
      e.t_index = t, e.p_index = p, e.status = database::EntryStatus::kConverged;
      e.actuator_status.assign(na, 0);
      e.strokes_m.resize(na);
      const Eigen::Vector3d& d = h.layout.points[p].direction;
      for (int a = 0; a < na; ++a)
        e.strokes_m[a] = h.s0_m[a] + 0.4 * std::sin(3 * d.x() + 0.01 * a) * d.y() + 1e-3 * h.temperatures_c[t] + g(rng);
      entries.push_back(std::move(e));
    }
  database::WriteDatabase(path, h, entries);
}

}  // namespace fastcal::bench
