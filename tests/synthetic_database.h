// A synthetic database on a small layout for the query and open tests.
#pragma once

#include "calib/database_header.h"
#include "database/database.h"
#include "mesh/layout_generator.h"

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

namespace fastcal::interp {

// A synthetic database on a small layout: strokes = S0 + S_G(P) + a smooth function
// of the apex and temperature + per-entry noise (so that interpolation is non-trivial).
struct SyntheticDb {
  database::DatabaseHeader header;
  std::vector<database::EntryRecord> entries;
  std::string path;
};

inline SyntheticDb MakeSynthetic(const std::string& name, int fail_t = -1, int fail_p = -1, const database::WriteOptions& write = {}) {
  SyntheticDb s;
  database::DatabaseHeader& h = s.header;
  const int na = 2226;
  h.software_version = "test";
  h.model_name = "synthetic";
  h.layout = mesh::SmallLayout(30.0, 15.0, 12.4, 2);
  h.temperatures_c = {0, 10, 20, 30};
  std::mt19937 rng(42);
  std::normal_distribution<double> g(0, 1);
  for (int a = 0; a < na; ++a) {
    const double th = 0.8 * a / na, ph = 0.37 * a;
    const Eigen::Vector3d x = 300.4 * Eigen::Vector3d(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), -std::cos(th));
    h.node_positions_m.insert(h.node_positions_m.end(), {x.x(), x.y(), x.z()});
    h.s0_m.push_back(-0.01 * (1 + std::sin(0.1 * a)));
    h.actuator_ids.push_back("N" + std::to_string(a));
  }
  h.layout_sha256 = calib::LayoutHash(h.layout, h.temperatures_c);
  const int np = static_cast<int>(h.layout.points.size());
  for (int t = 0; t < 4; ++t)
    for (int p = 0; p < np; ++p) {
      database::EntryRecord e;
      e.t_index = t;
      e.p_index = p;
      e.status = (t == fail_t && p == fail_p) ? database::EntryStatus::kFailed : database::EntryStatus::kConverged;
      e.actuator_status.assign(na, 0);
      e.strokes_m.resize(na);
      const Eigen::Vector3d& d = h.layout.points[p].direction;
      for (int a = 0; a < na; ++a) e.strokes_m[a] = 0.3 * d.x() * std::sin(0.01 * a) + 0.2 * d.y() + 1e-3 * t * d.z() + 0.01 * g(rng);
      if (e.status == database::EntryStatus::kFailed) e.strokes_m.assign(na, NAN);
      if (p == 1 && t == 2) e.actuator_status[7] = 1;  // a released node
      s.entries.push_back(e);
    }
  s.path = (std::filesystem::temp_directory_path() / (name + std::to_string(::getpid()) + ".h5")).string();
  database::WriteDatabase(s.path, h, s.entries, write);
  return s;
}

}  // namespace fastcal::interp
