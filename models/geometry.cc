#include "models/csv.h"
#include "models/reflector_model.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>

namespace fastcal::models {

namespace {

// The net must be a disc: its boundary edges (those of one panel) form one closed loop,
// every boundary node on exactly two of them, and the loop goes once around the
// sphere's axis with the azimuth (so that the ear plates, one per boundary node in the
// order of azimuth, follow the rim). A hole (a missing interior panel) is a second loop.
void CheckBoundaryIsRim(const Geometry& g, const std::map<std::array<int, 2>, int>& edge_count, const std::string& path) {
  std::map<int, std::vector<int>> next;
  for (const auto& [e, count] : edge_count)
    if (count == 1) {
      next[e[0]].push_back(e[1]);
      next[e[1]].push_back(e[0]);
    }
  for (const auto& [node, nb] : next)
    if (nb.size() != 2)
      throw std::runtime_error(fmt::format(
          "{}: node '{}' is on {} boundary edges (panel edges of one panel); the net's boundary must be one simple loop at the rim, "
          "every boundary node on two boundary edges",
          path, g.ids[node], nb.size()));
  // The loops, each with its node count and its mean distance from the axis.
  std::set<int> left;
  for (const auto& [node, nb] : next) left.insert(node);
  struct Loop {
    std::vector<int> nodes;
    double mean_axis_distance_m = 0;
  };
  std::vector<Loop> loops;
  while (!left.empty()) {
    Loop loop;
    int prev = -1, cur = *left.begin();
    while (left.erase(cur)) {
      loop.nodes.push_back(cur);
      const std::vector<int>& nb = next.at(cur);
      const int n = nb[0] != prev ? nb[0] : nb[1];
      prev = cur;
      cur = n;
    }
    for (int i : loop.nodes) loop.mean_axis_distance_m += std::hypot(g.nodes_m[i].x(), g.nodes_m[i].y()) / loop.nodes.size();
    loops.push_back(std::move(loop));
  }
  if (loops.size() > 1) {
    std::sort(loops.begin(), loops.end(), [](const Loop& a, const Loop& b) { return a.mean_axis_distance_m > b.mean_axis_distance_m; });
    const Loop& hole = loops[1];
    std::string ids;
    for (size_t k = 0; k < hole.nodes.size() && k < 6; ++k) ids += (k ? ", " : "") + g.ids[hole.nodes[k]];
    if (hole.nodes.size() > 6) ids += ", ...";
    throw std::runtime_error(fmt::format(
        "{}: the net's boundary is {} loops, not one: besides the rim ({} nodes, {:.1f} m from the axis) a loop of {} "
        "nodes ({}) {:.1f} m from the axis is a hole in the panel mesh (a missing panel?); the boundary must be one loop at "
        "the rim",
        path, loops.size(), loops[0].nodes.size(), loops[0].mean_axis_distance_m, hole.nodes.size(), ids, hole.mean_axis_distance_m));
  }
  // One loop: it must wind once around the axis, in azimuth order.
  const std::vector<int>& loop = loops[0].nodes;
  double turn = 0;
  std::vector<double> steps(loop.size());
  for (size_t k = 0; k < loop.size(); ++k) {
    const Vec3& a = g.nodes_m[loop[k]];
    const Vec3& b = g.nodes_m[loop[(k + 1) % loop.size()]];
    turn += steps[k] = std::atan2(a.x() * b.y() - a.y() * b.x(), a.x() * b.x() + a.y() * b.y());
  }
  if (std::abs(std::abs(turn) - 2 * M_PI) > 1e-6)
    throw std::runtime_error(
        fmt::format("{}: the net's boundary loop ({} nodes) does not go once around the axis (it turns {:.1f} deg): "
                    "the boundary must be one loop at the rim",
                    path, loop.size(), turn * 180 / M_PI));
  for (size_t k = 0; k < loop.size(); ++k)
    if (!(steps[k] * turn > 0))
      throw std::runtime_error(
          fmt::format("{}: the net's boundary turns back in azimuth at node '{}' (the ear plates follow the "
                      "boundary nodes in the order of azimuth): the boundary must be one loop at the rim",
                      path, g.ids[loop[(k + 1) % loop.size()]]));
}

}  // namespace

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
  CheckBoundaryIsRim(g, edge_count, c.panels_path);
  return g;
}

}  // namespace fastcal::models
