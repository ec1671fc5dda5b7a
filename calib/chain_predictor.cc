#include "calib/chain_predictor.h"

#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::calib {

namespace {

// The Lagrange weights of the entries at temperature_c (throws for repeated temperatures).
std::vector<double> LagrangeWeights(const std::vector<const CalibrationResult*>& previous, double temperature_c) {
  const int k = static_cast<int>(previous.size());
  std::vector<double> weight(k, 1.0);
  for (int a = 0; a < k; ++a)
    for (int b = 0; b < k; ++b) {
      if (b == a) continue;
      const double d = previous[a]->temperature_c - previous[b]->temperature_c;
      if (d == 0)
        throw std::invalid_argument(
            fmt::format("ExtrapolateAlongTemperature: entries {} and {} are both at {} degC", a, b, previous[a]->temperature_c));
      weight[a] *= (temperature_c - previous[b]->temperature_c) / d;
    }
  return weight;
}

// True where ExtrapolateAlongTemperature keeps the latest entry's values for node i.
bool KeepsLatest(const std::vector<const CalibrationResult*>& previous, Eigen::Index i) {
  const CalibrationResult& last = *previous.back();
  if (last.status[i] == NodeStatus::kMinStroke || last.status[i] == NodeStatus::kMaxStroke) return true;
  for (size_t a = 0; a + 1 < previous.size(); ++a)
    if (previous[a]->status[i] != last.status[i]) return true;
  return false;
}

}  // namespace

CalibrationResult ExtrapolateAlongTemperature(const fem::Structure& structure, const std::vector<const CalibrationResult*>& previous,
                                              double temperature_c) {
  if (previous.empty()) throw std::invalid_argument("ExtrapolateAlongTemperature: no previous entry");
  const CalibrationResult& last = *previous.back();
  const int k = static_cast<int>(previous.size());
  const Eigen::Index m = last.strokes_m.size(), n = last.state.u.size();
  if (last.status.size() != static_cast<size_t>(m))
    throw std::invalid_argument(fmt::format("ExtrapolateAlongTemperature: the latest entry has {} strokes and {} statuses", m, last.status.size()));
  for (int a = 0; a < k; ++a) {
    const CalibrationResult& ra = *previous[a];
    if (ra.strokes_m.size() != m || ra.state.u.size() != n || ra.status.size() != static_cast<size_t>(m))
      throw std::invalid_argument(fmt::format("ExtrapolateAlongTemperature: entry {} has {} strokes, {} displacements, {} statuses; the latest {}, {}, {}",
                                              a, ra.strokes_m.size(), ra.state.u.size(), ra.status.size(), m, n, m));
  }
  // Lagrange weights of the entries at temperature_c.
  const std::vector<double> weight = LagrangeWeights(previous, temperature_c);
  CalibrationResult start = last;
  start.report = CalibrationReport();
  start.temperature_c = temperature_c;
  if (k == 1) return start;
  start.strokes_m.setZero();
  start.state.u.setZero();
  for (int a = 0; a < k; ++a) {
    start.strokes_m += weight[a] * previous[a]->strokes_m;
    start.state.u += weight[a] * previous[a]->state.u;
  }
  // Nodes where the polynomial would cross a status change, or held at a stroke limit:
  // the latest entry's values.
  for (Eigen::Index i = 0; i < m; ++i) {
    if (!KeepsLatest(previous, i)) continue;
    start.strokes_m[i] = last.strokes_m[i];
    for (int c = 0; c < 3; ++c) {
      const int dof = structure.Dof(static_cast<int>(i), c);
      if (dof >= 0) start.state.u[dof] = last.state.u[dof];
    }
  }
  return start;
}

CalibrationResult ExtrapolateWithOldChain(const fem::Structure& structure, const std::vector<const CalibrationResult*>& previous,
                                          const std::vector<const double*>& old_strokes_m, const std::vector<const std::int8_t*>& old_status,
                                          double temperature_c) {
  CalibrationResult start = ExtrapolateAlongTemperature(structure, previous, temperature_c);
  const int k = static_cast<int>(previous.size());
  if (old_strokes_m.size() != previous.size() + 1 || old_status.size() != previous.size() + 1)
    throw std::invalid_argument(fmt::format("ExtrapolateWithOldChain: {} entries need {} old stroke and status rows, got {} and {}", k, k + 1,
                                            old_strokes_m.size(), old_status.size()));
  for (size_t a = 0; a < old_strokes_m.size(); ++a)
    if (!old_strokes_m[a] || !old_status[a]) throw std::invalid_argument(fmt::format("ExtrapolateWithOldChain: old row {} is null", a));
  const CalibrationResult& last = *previous.back();
  const std::vector<double> weight = LagrangeWeights(previous, temperature_c);
  const double* o_now = old_strokes_m[k];
  const double* o_last = old_strokes_m[k - 1];
  const std::int8_t* st_now = old_status[k];
  const std::int8_t* st_last = old_status[k - 1];
  const bool cables = start.stress_cable.size() == start.status.size() && start.stress_follows.size() == start.status.size();
  for (Eigen::Index i = 0; i < start.strokes_m.size(); ++i) {
    bool old_same = true;
    for (int a = 0; a < k && old_same; ++a) old_same = old_status[a][i] == st_now[i];
    double move = 0;
    if (old_same && !KeepsLatest(previous, i)) {
      move = o_now[i];
      for (int a = 0; a < k; ++a) move -= weight[a] * old_strokes_m[a][i];
    } else {
      // The latest entry's values (ExtrapolateAlongTemperature may have extrapolated
      // them) plus the old change since it.
      start.strokes_m[i] = last.strokes_m[i];
      for (int c = 0; c < 3; ++c) {
        const int dof = structure.Dof(static_cast<int>(i), c);
        if (dof >= 0) start.state.u[dof] = last.state.u[dof];
      }
      if (st_now[i] != st_last[i] && static_cast<NodeStatus>(st_now[i]) != NodeStatus::kMaxMainStress) {
        start.status[i] = static_cast<NodeStatus>(st_now[i]);
        if (cables) start.stress_cable[i] = -1, start.stress_follows[i] = 0;
      }
      const bool held = start.status[i] == NodeStatus::kMinStroke || start.status[i] == NodeStatus::kMaxStroke;
      move = held ? 0.0 : o_now[i] - o_last[i];
    }
    if (move == 0) continue;
    start.strokes_m[i] += move;
    // A tracking node stays where the extrapolation put it (on the target, which does not
    // change with the temperature); a released node follows its actuator.
    if (start.status[i] == NodeStatus::kTracking) continue;
    // The node's radial direction (from the sphere's centre, the frame's origin).
    const Vec3 radial = last.state.Position(structure, static_cast<int>(i)).normalized();
    for (int c = 0; c < 3; ++c) {
      const int dof = structure.Dof(static_cast<int>(i), c);
      if (dof >= 0) start.state.u[dof] -= move * radial[c];
    }
  }
  return start;
}

}  // namespace fastcal::calib
