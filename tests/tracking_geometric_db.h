// A small database whose strokes are S0 + S_G(P) + beta_a (T - 20): the improved method
// reproduces it exactly (S_C linear in T, zero in space), so speeds have closed forms.
#pragma once

#include "calib/database_header.h"
#include "database/database.h"
#include "geometry/paraboloid.h"
#include "mesh/layout_generator.h"

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

namespace fastcal::tracking {

constexpr int kActuators = 600;

struct GeoDb {
  std::string path;
  std::vector<geometry::Vec3> nodes;
  std::vector<double> s0, beta;
  geometry::ParaboloidParams para;  // the header's defaults
};

// A database on a coarse cap layout (40 deg) whose strokes are S0 + S_G(P) + beta (T - 20).
inline GeoDb MakeGeometricDb(const std::string& name, const std::string& model_text = {}) {
  GeoDb g;
  database::DatabaseHeader h;
  h.software_version = "test";
  h.model_name = "geometric";
  h.model_text = model_text;
  mesh::CapLayoutOptions lo;
  lo.num_vertices = 70;
  lo.num_rim_vertices = 18;
  lo.relaxation_iterations = 100;
  h.layout = mesh::GenerateCapLayout(lo);
  h.temperatures_c = {0, 10, 20, 30};
  for (int a = 0; a < kActuators; ++a) {
    const double th = 0.8 * std::sqrt((a + 0.5) / kActuators), ph = 2.399963 * a;  // spread over the dish (to 46 deg)
    const geometry::Vec3 x = 300.4 * geometry::Vec3(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), -std::cos(th));
    g.nodes.push_back(x);
    h.node_positions_m.insert(h.node_positions_m.end(), {x.x(), x.y(), x.z()});
    g.s0.push_back(-0.01 * (1 + std::sin(0.1 * a)));
    g.beta.push_back(1e-4 * std::cos(0.05 * a));  // m/K, largest |beta| = 1e-4 (a = 0)
    h.s0_m.push_back(g.s0.back());
    h.actuator_ids.push_back("N" + std::to_string(a));
  }
  h.layout_sha256 = calib::LayoutHash(h.layout, h.temperatures_c);
  std::vector<database::EntryRecord> entries;
  std::vector<double> sg(kActuators);
  for (int t = 0; t < 4; ++t)
    for (size_t p = 0; p < h.layout.points.size(); ++p) {
      database::EntryRecord e;
      e.t_index = t;
      e.p_index = static_cast<int>(p);
      e.status = database::EntryStatus::kConverged;
      e.actuator_status.assign(kActuators, 0);
      geometry::GeometricStrokes(geometry::Paraboloid(g.para, h.layout.points[p].direction), g.nodes, sg.data());
      for (int a = 0; a < kActuators; ++a) e.strokes_m.push_back(g.s0[a] + sg[a] + g.beta[a] * (h.temperatures_c[t] - 20));
      entries.push_back(std::move(e));
    }
  g.path = (std::filesystem::temp_directory_path() / (name + std::to_string(::getpid()) + ".h5")).string();
  database::WriteDatabase(g.path, h, entries);
  return g;
}

// The closed-form strokes for source direction u (model frame) and temperature T.
inline Eigen::VectorXd ClosedForm(const GeoDb& g, const Eigen::Vector3d& u, double t_c) {
  std::vector<double> sg(kActuators);
  geometry::GeometricStrokes(geometry::Paraboloid(g.para, -u), g.nodes, sg.data());
  Eigen::VectorXd s(kActuators);
  for (int a = 0; a < kActuators; ++a) s[a] = g.s0[a] + sg[a] + g.beta[a] * (t_c - 20);
  return s;
}

}  // namespace fastcal::tracking
