#include "calib/chain_predictor.h"

#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::calib {

CalibrationResult ExtrapolateAlongTemperature(const fem::Structure& structure, const std::vector<const CalibrationResult*>& previous,
                                              double temperature_c) {
  if (previous.empty()) throw std::invalid_argument("ExtrapolateAlongTemperature: no previous entry");
  const CalibrationResult& last = *previous.back();
  const int k = static_cast<int>(previous.size());
  const Eigen::Index m = last.strokes_m.size(), n = last.state.u.size();
  if (last.status.size() != static_cast<size_t>(m))
    throw std::invalid_argument(fmt::format("ExtrapolateAlongTemperature: the latest entry has {} strokes and {} statuses", m, last.status.size()));
  // Lagrange weights of the entries at temperature_c.
  std::vector<double> weight(k, 1.0);
  for (int a = 0; a < k; ++a) {
    const CalibrationResult& ra = *previous[a];
    if (ra.strokes_m.size() != m || ra.state.u.size() != n || ra.status.size() != static_cast<size_t>(m))
      throw std::invalid_argument(fmt::format("ExtrapolateAlongTemperature: entry {} has {} strokes, {} displacements, {} statuses; the latest {}, {}, {}",
                                              a, ra.strokes_m.size(), ra.state.u.size(), ra.status.size(), m, n, m));
    for (int b = 0; b < k; ++b) {
      if (b == a) continue;
      const double d = ra.temperature_c - previous[b]->temperature_c;
      if (d == 0)
        throw std::invalid_argument(fmt::format("ExtrapolateAlongTemperature: entries {} and {} are both at {} degC", a, b, ra.temperature_c));
      weight[a] *= (temperature_c - previous[b]->temperature_c) / d;
    }
  }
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
    bool same = last.status[i] != NodeStatus::kMinStroke && last.status[i] != NodeStatus::kMaxStroke;
    for (int a = 0; a + 1 < k && same; ++a) same = previous[a]->status[i] == last.status[i];
    if (same) continue;
    start.strokes_m[i] = last.strokes_m[i];
    for (int c = 0; c < 3; ++c) {
      const int dof = structure.Dof(static_cast<int>(i), c);
      if (dof >= 0) start.state.u[dof] = last.state.u[dof];
    }
  }
  return start;
}

}  // namespace fastcal::calib
