// The reflector's geometry tables (the CUMCM 2021-A nodes, actuators and panels),
// read and validated; knows nothing of the FE structure.
#pragma once

#include "models/model_config.h"

#include <Eigen/Core>

#include <array>
#include <string>
#include <unordered_map>
#include <vector>

namespace fastcal::models {

using Vec3 = Eigen::Vector3d;

struct Geometry {
  std::vector<std::string> ids;                          // node ids, row order of nodes.csv
  std::unordered_map<std::string, int> index;            // id -> row
  std::vector<Vec3> nodes_m;                             // base-state node positions (projected if configured)
  std::vector<Vec3> actuator_lower_m, actuator_upper_m;  // by node row
  std::vector<std::array<int, 3>> panels;
  std::vector<std::array<int, 2>> main_cables;  // unique panel edges (i < j), sorted
  std::vector<int> boundary_nodes;              // nodes on boundary edges, by increasing azimuth
};

// Reads and validates the three tables; throws std::runtime_error naming file, line and value.
Geometry LoadGeometry(const ModelConfig& config);

}  // namespace fastcal::models
