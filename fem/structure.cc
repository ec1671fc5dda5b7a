#include "fem/structure.h"

#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::fem {

const char* CableKindName(CableKind kind) {
  switch (kind) {
    case CableKind::kMain:
      return "main";
    case CableKind::kBoundary:
      return "boundary";
    case CableKind::kDown:
      return "down";
  }
  return "?";
}

void Structure::Finalize() {
  const int n = static_cast<int>(nodes.size());
  if (loads_n.empty()) loads_n.assign(n, Vec3::Zero());
  if (initial_forces.empty()) initial_forces.assign(n, Eigen::Matrix<double, 6, 1>::Zero());
  if (static_cast<int>(loads_n.size()) != n || static_cast<int>(initial_forces.size()) != n)
    throw std::invalid_argument("structure: loads/initial_forces size differs from the node count");
  auto check_node = [n](int i, const std::string& what) {
    if (i < 0 || i >= n) throw std::invalid_argument(fmt::format("structure: {} refers to node {} (have {})", what, i, n));
  };
  for (size_t c = 0; c < cables.size(); ++c) {
    const Cable& e = cables[c];
    check_node(e.end_a, fmt::format("cable {} end a", c));
    if (IsAnchorEnd(e.end_b)) {
      if (AnchorOfEnd(e.end_b) >= num_anchors)
        throw std::invalid_argument(fmt::format("structure: cable {} refers to anchor {} (have {})", c, AnchorOfEnd(e.end_b), num_anchors));
    } else {
      check_node(e.end_b, fmt::format("cable {} end b", c));
      if (e.end_b == e.end_a) throw std::invalid_argument(fmt::format("structure: cable {} joins node {} to itself", c, e.end_a));
    }
    if (!(e.ea_n > 0) || !std::isfinite(e.ea_n))
      throw std::invalid_argument(fmt::format("structure: cable {} has EA = {} N (must be > 0)", c, e.ea_n));
    if (!(e.unstressed_length_m > 0) || !std::isfinite(e.unstressed_length_m))
      throw std::invalid_argument(fmt::format("structure: cable {} has L0 = {} m (must be > 0)", c, e.unstressed_length_m));
  }
  for (size_t b = 0; b < beams.size(); ++b) {
    const Beam& e = beams[b];
    check_node(e.node_i, fmt::format("beam {}", b));
    check_node(e.node_j, fmt::format("beam {}", b));
    if (!nodes[e.node_i].has_rotations || !nodes[e.node_j].has_rotations)
      throw std::invalid_argument(fmt::format("structure: beam {} joins a node without rotational DOFs", b));
    if (!(e.e_pa > 0 && e.g_pa > 0 && e.area_m2 > 0 && e.i_y_m4 > 0 && e.i_z_m4 > 0 && e.j_m4 > 0))
      throw std::invalid_argument(fmt::format("structure: beam {} has a non-positive section or modulus", b));
  }
  for (size_t s = 0; s < springs.size(); ++s) check_node(springs[s].node, fmt::format("spring {}", s));

  dof_.assign(6 * n, -1);
  num_free_ = 0;
  for (int i = 0; i < n; ++i) {
    const int ncomp = nodes[i].has_rotations ? 6 : 3;
    for (int c = 0; c < ncomp; ++c)
      if (!nodes[i].fixed[c]) dof_[6 * i + c] = num_free_++;
  }
  finalized_ = true;
}

Vec3 State::Position(const Structure& s, int node) const {
  Vec3 x = s.nodes[node].position_m;
  for (int c = 0; c < 3; ++c) {
    const int d = s.Dof(node, c);
    if (d >= 0) x[c] += u[d];
  }
  return x;
}

}  // namespace fastcal::fem
