#include "fem/assembler.h"

#include <algorithm>
#include <array>
#include <stdexcept>
#include <utility>

namespace fastcal::fem {

namespace {

int FindEntry(const std::vector<int>& col_ptr, const std::vector<int>& row_idx, int row, int col) {
  const auto first = row_idx.begin() + col_ptr[col];
  const auto last = row_idx.begin() + col_ptr[col + 1];
  const auto it = std::lower_bound(first, last, row);
  if (it == last || *it != row) throw std::logic_error("assembler: entry missing from the pattern");
  return static_cast<int>(it - row_idx.begin());
}

// The 21 local pairs (p, q), p <= q, of a cable's 6x6 tangent [k -k; -k k]: the
// entry of the 3x3 block k (xx xy xz yy yz zz) and the sign of each.
struct CablePair {
  int p, q, k, sign;
};
constexpr int kSym[3][3] = {{0, 1, 2}, {1, 3, 4}, {2, 4, 5}};
constexpr std::array<CablePair, 21> MakeCablePairs() {
  std::array<CablePair, 21> pairs{};
  int at = 0;
  for (int p = 0; p < 6; ++p)
    for (int q = p; q < 6; ++q) pairs[at++] = {p, q, kSym[p % 3][q % 3], (p < 3) == (q < 3) ? 1 : -1};
  return pairs;
}
constexpr std::array<CablePair, 21> kCablePairs = MakeCablePairs();

}  // namespace

Assembler::Assembler(const Structure& s) : structure_(s) {
  if (!s.finalized()) throw std::logic_error("Assembler: structure not finalized");
  const int n = s.num_free_dofs();
  std::vector<std::vector<int>> cols(n);
  auto add_block = [&cols](const int* dofs, int m) {
    for (int p = 0; p < m; ++p)
      for (int q = 0; q < m; ++q) {
        const int r = dofs[p], c = dofs[q];
        if (r >= 0 && c >= 0 && r >= c) cols[c].push_back(r);
      }
  };
  for (int d = 0; d < n; ++d) cols[d].push_back(d);

  cable_dofs_.resize(s.cables.size());
  for (size_t e = 0; e < s.cables.size(); ++e) {
    const Cable& c = s.cables[e];
    auto& d = cable_dofs_[e];
    for (int k = 0; k < 3; ++k) {
      d[k] = s.Dof(c.end_a, k);
      d[3 + k] = IsAnchorEnd(c.end_b) ? -1 : s.Dof(c.end_b, k);
    }
    add_block(d.data(), 6);
  }
  beam_dofs_.resize(s.beams.size());
  for (size_t e = 0; e < s.beams.size(); ++e) {
    const Beam& b = s.beams[e];
    for (int k = 0; k < 6; ++k) {
      beam_dofs_[e][k] = s.Dof(b.node_i, k);
      beam_dofs_[e][6 + k] = s.Dof(b.node_j, k);
    }
    add_block(beam_dofs_[e].data(), 12);
    const Vec3& xi = s.nodes[b.node_i].position_m;
    const Vec3& xj = s.nodes[b.node_j].position_m;
    beam_k_.push_back(BeamStiffness(b, xi, xj));
    beam_thermal_unit_.push_back(BeamThermalForce(b, xi, xj, 1.0));
  }
  spring_dofs_.resize(s.springs.size());
  for (size_t e = 0; e < s.springs.size(); ++e) {
    for (int k = 0; k < 3; ++k) spring_dofs_[e][k] = s.Dof(s.springs[e].node, k);
    add_block(spring_dofs_[e].data(), 3);
  }

  col_ptr_.assign(n + 1, 0);
  row_idx_.clear();
  for (int c = 0; c < n; ++c) {
    auto& v = cols[c];
    std::sort(v.begin(), v.end());
    v.erase(std::unique(v.begin(), v.end()), v.end());
    row_idx_.insert(row_idx_.end(), v.begin(), v.end());
    col_ptr_[c + 1] = static_cast<int>(row_idx_.size());
  }
  auto positions = [this](const int* dofs, int m, int* pos) {
    for (int p = 0; p < m; ++p)
      for (int q = 0; q < m; ++q) {
        const int r = dofs[p], c = dofs[q];
        pos[p * m + q] = (r >= 0 && c >= 0 && r >= c) ? FindEntry(col_ptr_, row_idx_, r, c) : -1;
      }
  };
  cable_dofs_padded_.resize(s.cables.size());
  for (size_t e = 0; e < s.cables.size(); ++e)
    for (int k = 0; k < 6; ++k) cable_dofs_padded_[e][k] = cable_dofs_[e][k] >= 0 ? cable_dofs_[e][k] : n;
  cable_pos_.resize(s.cables.size());
  cable_chord_ref_.resize(s.cables.size());
  cable_anchor_.resize(s.cables.size());
  for (size_t e = 0; e < s.cables.size(); ++e) {
    const auto& d = cable_dofs_[e];
    for (size_t k = 0; k < kCablePairs.size(); ++k) {
      const int r = std::max(d[kCablePairs[k].p], d[kCablePairs[k].q]), c = std::min(d[kCablePairs[k].p], d[kCablePairs[k].q]);
      cable_pos_[e][k] = c >= 0 ? FindEntry(col_ptr_, row_idx_, r, c) : -1;
    }
    const Cable& c = s.cables[e];
    const Vec3& xa = s.nodes[c.end_a].position_m;
    cable_anchor_[e] = IsAnchorEnd(c.end_b) ? AnchorOfEnd(c.end_b) : -1;
    cable_chord_ref_[e] = IsAnchorEnd(c.end_b) ? Vec3(-xa) : Vec3(s.nodes[c.end_b].position_m - xa);
  }
  // Frames and springs are linear: their tangent is assembled once.
  linear_tangent_.assign(row_idx_.size(), 0.0);
  std::vector<int> pos(144);
  for (size_t e = 0; e < s.beams.size(); ++e) {
    positions(beam_dofs_[e].data(), 12, pos.data());
    for (int p = 0; p < 12; ++p)
      for (int q = 0; q < 12; ++q)
        if (pos[p * 12 + q] >= 0) linear_tangent_[pos[p * 12 + q]] += beam_k_[e](p, q);
  }
  for (size_t e = 0; e < s.springs.size(); ++e) {
    positions(spring_dofs_[e].data(), 3, pos.data());
    const Mat3& k = s.springs[e].k_n_per_m;
    for (int p = 0; p < 3; ++p)
      for (int q = 0; q < 3; ++q)
        if (pos[p * 3 + q] >= 0) linear_tangent_[pos[p * 3 + q]] += k(p, q);
  }

  linear_col_ptr_.assign(n + 1, 0);
  for (int c = 0; c < n; ++c) {
    for (int q = col_ptr_[c]; q < col_ptr_[c + 1]; ++q)
      if (linear_tangent_[q] != 0.0) linear_row_idx_.push_back(row_idx_[q]), linear_values_.push_back(linear_tangent_[q]);
    linear_col_ptr_[c + 1] = static_cast<int>(linear_row_idx_.size());
  }

  constant_force_ = Eigen::VectorXd::Zero(n);
  for (size_t i = 0; i < s.nodes.size(); ++i)
    for (int k = 0; k < 6; ++k) {
      const int d = s.Dof(static_cast<int>(i), k);
      if (d < 0) continue;
      constant_force_[d] += s.initial_forces[i][k];
      if (k < 3) constant_force_[d] -= s.loads_n[i][k];
    }
}

Vec3 Assembler::EndPosition(const LoadCase& lc, const Eigen::VectorXd& u, int end) const {
  if (IsAnchorEnd(end)) return lc.anchors_m[AnchorOfEnd(end)];
  Vec3 x = structure_.nodes[end].position_m;
  for (int k = 0; k < 3; ++k) {
    const int d = structure_.Dof(end, k);
    if (d >= 0) x[k] += u[d];
  }
  return x;
}

Vec3 Assembler::CableChord(const LoadCase& lc, const Eigen::VectorXd& u, int e) const {
  const auto& d = cable_dofs_[e];
  Vec3 chord = cable_chord_ref_[e];
  if (cable_anchor_[e] >= 0) chord += lc.anchors_m[cable_anchor_[e]];
  for (int k = 0; k < 3; ++k) {
    if (d[k] >= 0) chord[k] -= u[d[k]];
    if (d[3 + k] >= 0) chord[k] += u[d[3 + k]];
  }
  return chord;
}

double Assembler::Evaluate(const LoadCase& lc, const Eigen::VectorXd& u, Eigen::VectorXd* residual, std::vector<double>* tangent,
                           int* slack_cables, std::vector<std::uint8_t>* cable_slack) const {
  return EvaluateImpl(lc, u, residual, tangent, nullptr, slack_cables, cable_slack);
}

double Assembler::Evaluate(const LoadCase& lc, const Eigen::VectorXd& u, Eigen::VectorXd* residual, ElementTangent* tangent,
                           int* slack_cables, std::vector<std::uint8_t>* cable_slack) const {
  return EvaluateImpl(lc, u, residual, nullptr, tangent, slack_cables, cable_slack);
}

void Assembler::Assemble(const ElementTangent& t, std::vector<double>* values) const {
  if (t.cable_k.size() != structure_.cables.size()) throw std::invalid_argument("Assembler::Assemble: tangent of another structure");
  *values = linear_tangent_;
  double* val = values->data();
  for (size_t e = 0; e < t.cable_k.size(); ++e) ScatterCable(static_cast<int>(e), t.cable_k[e], val);
}

void Assembler::ScatterCable(int e, const std::array<double, 6>& k6, double* values) const {
  const auto& pos = cable_pos_[e];
  for (size_t k = 0; k < kCablePairs.size(); ++k)
    if (pos[k] >= 0) values[pos[k]] += kCablePairs[k].sign * k6[kCablePairs[k].k];
}

void Assembler::TangentTimes(const ElementTangent& t, const Eigen::VectorXd& x_in, Eigen::VectorXd* y_out) const {
  Eigen::VectorXd& y = *y_out;
  const int n = num_dofs();
  y.setZero(n);
  const double* x = x_in.data();
  double* yy = y.data();
  for (int j = 0; j < n; ++j) {  // frames and springs: symmetric, lower triangle stored
    const double xj = x[j];
    double acc = 0;
    for (int p = linear_col_ptr_[j]; p < linear_col_ptr_[j + 1]; ++p) {
      const int i = linear_row_idx_[p];
      const double v = linear_values_[p];
      if (i == j) {
        acc += v * xj;
      } else {
        yy[i] += v * xj;
        acc += v * x[i];
      }
    }
    yy[j] += acc;
  }
  // Cables: f_b = k (x_b - x_a) = -f_a. Fixed DOFs and anchors index a padding entry
  // (x = 0 there, y discarded), so that the loop has no branches.
  thread_local std::vector<double> xp, yp;
  xp.assign(x, x + n);
  xp.push_back(0.0);
  yp.assign(n + 1, 0.0);
  const double* xs = xp.data();
  double* ys = yp.data();
  const int m = static_cast<int>(t.cable_k.size());
  for (int e = 0; e < m; ++e) {
    const double* k = t.cable_k[e].data();
    const int* d = cable_dofs_padded_[e].data();
    const double dx0 = xs[d[3]] - xs[d[0]], dx1 = xs[d[4]] - xs[d[1]], dx2 = xs[d[5]] - xs[d[2]];
    const double f0 = k[0] * dx0 + k[1] * dx1 + k[2] * dx2;
    const double f1 = k[1] * dx0 + k[3] * dx1 + k[4] * dx2;
    const double f2 = k[2] * dx0 + k[4] * dx1 + k[5] * dx2;
    ys[d[0]] -= f0, ys[d[1]] -= f1, ys[d[2]] -= f2;
    ys[d[3]] += f0, ys[d[4]] += f1, ys[d[5]] += f2;
  }
  for (int i = 0; i < n; ++i) yy[i] += ys[i];
}

double Assembler::EvaluateImpl(const LoadCase& lc, const Eigen::VectorXd& u, Eigen::VectorXd* residual, std::vector<double>* tangent,
                               ElementTangent* element_tangent, int* slack_cables, std::vector<std::uint8_t>* cable_slack) const {
  const Structure& s = structure_;
  if (static_cast<int>(lc.anchors_m.size()) != s.num_anchors)
    throw std::invalid_argument("assembler: load case has the wrong number of anchors");
  Eigen::VectorXd& r = *residual;
  r = constant_force_;
  double energy = constant_force_.dot(u);
  if (tangent) *tangent = linear_tangent_;
  double* val = tangent ? tangent->data() : nullptr;
  const double dt = lc.temperature_c - s.reference_temperature_c;
  int slack = 0;
  if (cable_slack) cable_slack->assign(s.cables.size(), 0);
  if (element_tangent) element_tangent->cable_k.resize(s.cables.size());
  const double* uu = u.data();
  double* rr = r.data();

  for (size_t e = 0; e < s.cables.size(); ++e) {
    const Cable& c = s.cables[e];
    const auto& d = cable_dofs_[e];
    const Vec3 chord = CableChord(lc, u, static_cast<int>(e));
    const double l0 = UnstressedLengthAt(c, lc.temperature_c, s.reference_temperature_c);
    const CableResponse cr = EvaluateCableChord(chord, c.ea_n, l0);
    if (cr.slack) {
      ++slack;
      if (cable_slack) (*cable_slack)[e] = 1;
      if (element_tangent) element_tangent->cable_k[e].fill(0.0);
      continue;
    }
    energy += cr.energy_j;
    for (int k = 0; k < 3; ++k) {
      if (d[k] >= 0) rr[d[k]] -= cr.force_b[k];
      if (d[3 + k] >= 0) rr[d[3 + k]] += cr.force_b[k];
    }
    if (element_tangent || val) {
      const Mat3& kb = cr.k_bb;
      const std::array<double, 6> k6 = {kb(0, 0), kb(0, 1), kb(0, 2), kb(1, 1), kb(1, 2), kb(2, 2)};
      if (element_tangent) element_tangent->cable_k[e] = k6;
      if (val) ScatterCable(static_cast<int>(e), k6, val);
    }
  }
  for (size_t e = 0; e < s.beams.size(); ++e) {
    const auto& d = beam_dofs_[e];
    Vec12 ue;
    for (int k = 0; k < 12; ++k) ue[k] = d[k] >= 0 ? uu[d[k]] : 0.0;
    // Less node i's translation (a rigid motion: K and the thermal force are blind to
    // it), so that K ue sums terms of the size of the element's deformation, not of
    // the ring's whole thermal movement (round-off ~1e-6 N otherwise).
    for (int k = 0; k < 3; ++k) {
      const double t = ue[k];
      ue[k] -= t;
      ue[6 + k] -= t;
    }
    const Vec12 ku = beam_k_[e] * ue;
    const Vec12 f = ku - dt * beam_thermal_unit_[e];
    energy += 0.5 * ue.dot(ku) - dt * beam_thermal_unit_[e].dot(ue);
    for (int k = 0; k < 12; ++k)
      if (d[k] >= 0) rr[d[k]] += f[k];
  }
  for (size_t e = 0; e < s.springs.size(); ++e) {
    const auto& d = spring_dofs_[e];
    const Mat3& k = s.springs[e].k_n_per_m;
    Vec3 ue;
    for (int c = 0; c < 3; ++c) ue[c] = d[c] >= 0 ? uu[d[c]] : 0.0;
    const Vec3 f = k * ue;
    energy += 0.5 * ue.dot(f);
    for (int c = 0; c < 3; ++c)
      if (d[c] >= 0) rr[d[c]] += f[c];
  }
  if (slack_cables) *slack_cables = slack;
  return energy;
}

}  // namespace fastcal::fem
