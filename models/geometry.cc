#include "models/csv.h"
#include "models/reflector_model.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::models {

Geometry LoadGeometry(const ModelConfig& c) {
  Geometry g;
  const double r = c.sphere_radius_m;
  // Nodes.
  const CsvTable nodes = CsvTable::Read(c.nodes_path, {"id", "x", "y", "z"});
  if (nodes.rows.empty()) throw std::runtime_error(fmt::format("{}: no nodes", c.nodes_path));
  for (size_t k = 0; k < nodes.rows.size(); ++k) {
    const std::string& id = nodes.rows[k][0];
    if (id.empty()) throw std::runtime_error(fmt::format("{}: line {}: empty id", c.nodes_path, nodes.line[k]));
    if (!g.index.emplace(id, static_cast<int>(k)).second)
      throw std::runtime_error(fmt::format("{}: line {}: duplicate node id '{}'", c.nodes_path, nodes.line[k], id));
    g.ids.push_back(id);
    Vec3 x(nodes.Number(k, 1), nodes.Number(k, 2), nodes.Number(k, 3));
    const double rad = x.norm();
    if (std::abs(rad - r) > 0.01 * r)
      throw std::runtime_error(
          fmt::format("{}: line {}: node '{}' is at radius {:.4f} m, not on the sphere of "
                      "geometry.sphere_radius = {} m (wrong units?)",
                      c.nodes_path, nodes.line[k], id, rad, r));
    if (c.project_nodes_to_sphere) x *= r / rad;
    g.nodes_m.push_back(x);
  }
  const int n = static_cast<int>(g.ids.size());
  // Actuators: one per node, matched by id.
  const CsvTable act = CsvTable::Read(c.actuators_path, {"id", "lower_x", "lower_y", "lower_z", "upper_x", "upper_y", "upper_z"});
  g.actuator_lower_m.assign(n, Vec3::Zero());
  g.actuator_upper_m.assign(n, Vec3::Zero());
  std::vector<bool> seen(n, false);
  for (size_t k = 0; k < act.rows.size(); ++k) {
    const std::string& id = act.rows[k][0];
    const auto it = g.index.find(id);
    if (it == g.index.end())
      throw std::runtime_error(fmt::format("{}: line {}: actuator for unknown node id '{}'", c.actuators_path, act.line[k], id));
    if (seen[it->second])
      throw std::runtime_error(fmt::format("{}: line {}: second actuator for node '{}'", c.actuators_path, act.line[k], id));
    seen[it->second] = true;
    const Vec3 lo(act.Number(k, 1), act.Number(k, 2), act.Number(k, 3));
    const Vec3 up(act.Number(k, 4), act.Number(k, 5), act.Number(k, 6));
    const double len = (up - lo).norm();
    if (!(len > 1e-3) || len > 100.0)
      throw std::runtime_error(
          fmt::format("{}: line {}: actuator '{}' has length {:.4f} m (expected 1e-3..100 m)", c.actuators_path, act.line[k], id, len));
    const double dl = (g.nodes_m[it->second] - up).norm();
    if (dl > 0.5 * r)
      throw std::runtime_error(
          fmt::format("{}: line {}: actuator '{}' top is {:.1f} m from its node (wrong units?)", c.actuators_path, act.line[k], id, dl));
    g.actuator_lower_m[it->second] = lo;
    g.actuator_upper_m[it->second] = up;
  }
  for (int i = 0; i < n; ++i)
    if (!seen[i]) throw std::runtime_error(fmt::format("{}: node '{}' has no actuator", c.actuators_path, g.ids[i]));
  // Panels.
  const CsvTable pan = CsvTable::Read(c.panels_path, {"node1", "node2", "node3"});
  std::set<std::array<int, 3>> unique_panels;
  std::map<std::array<int, 2>, int> edge_count;
  std::vector<int> node_panels(n, 0);
  for (size_t k = 0; k < pan.rows.size(); ++k) {
    std::array<int, 3> p{};
    for (int j = 0; j < 3; ++j) {
      const auto it = g.index.find(pan.rows[k][j]);
      if (it == g.index.end())
        throw std::runtime_error(
            fmt::format("{}: line {}: panel references unknown node '{}'", c.panels_path, pan.line[k], pan.rows[k][j]));
      p[j] = it->second;
    }
    if (p[0] == p[1] || p[1] == p[2] || p[0] == p[2])
      throw std::runtime_error(fmt::format("{}: line {}: panel repeats a node", c.panels_path, pan.line[k]));
    std::array<int, 3> key = p;
    std::sort(key.begin(), key.end());
    if (!unique_panels.insert(key).second)
      throw std::runtime_error(
          fmt::format("{}: line {}: duplicate panel {},{},{}", c.panels_path, pan.line[k], pan.rows[k][0], pan.rows[k][1], pan.rows[k][2]));
    for (int j = 0; j < 3; ++j) {
      node_panels[p[j]]++;
      const int a = std::min(p[j], p[(j + 1) % 3]), b = std::max(p[j], p[(j + 1) % 3]);
      if (++edge_count[{a, b}] > 2)
        throw std::runtime_error(
            fmt::format("{}: line {}: edge {}-{} belongs to more than two panels", c.panels_path, pan.line[k], g.ids[a], g.ids[b]));
    }
    g.panels.push_back(p);
  }
  for (int i = 0; i < n; ++i)
    if (node_panels[i] == 0) throw std::runtime_error(fmt::format("{}: node '{}' belongs to no panel", c.panels_path, g.ids[i]));
  std::set<int> boundary;
  for (const auto& [e, count] : edge_count) {
    g.main_cables.push_back(e);
    if (count == 1) {
      boundary.insert(e[0]);
      boundary.insert(e[1]);
    }
  }
  g.boundary_nodes.assign(boundary.begin(), boundary.end());
  auto azimuth = [&g](int i) { return std::atan2(g.nodes_m[i].y(), g.nodes_m[i].x()); };
  std::sort(g.boundary_nodes.begin(), g.boundary_nodes.end(), [&](int a, int b) { return azimuth(a) < azimuth(b); });
  if (g.boundary_nodes.size() < 3) throw std::runtime_error(fmt::format("{}: the net has no boundary", c.panels_path));
  return g;
}

}  // namespace fastcal::models
