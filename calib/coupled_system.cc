#include "calib/coupled_system.h"

#include "fem/elements.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace fastcal::calib {

const char* NodeStatusName(NodeStatus s) {
  switch (s) {
    case NodeStatus::kTracking:
      return "tracking";
    case NodeStatus::kMinTension:
      return "min_down_tension";
    case NodeStatus::kMaxTension:
      return "max_down_tension";
    case NodeStatus::kMinStroke:
      return "min_stroke";
    case NodeStatus::kMaxStroke:
      return "max_stroke";
    case NodeStatus::kMaxMainStress:
      return "max_main_stress";
  }
  return "?";
}

double LimitOf(const models::ModelConfig& cfg, NodeStatus st) {
  switch (st) {
    case NodeStatus::kMinTension:
      return cfg.down_min_tension_n;
    case NodeStatus::kMaxTension:
      return cfg.down_max_tension_n;
    case NodeStatus::kMinStroke:
      return cfg.stroke_min_m;
    case NodeStatus::kMaxStroke:
      return cfg.stroke_max_m;
    case NodeStatus::kMaxMainStress:
      return cfg.main_allowable_stress_pa;
    default:
      return 0.0;
  }
}

ActiveSet ActiveSet::AllTracking(int num_actuators) {
  ActiveSet as;
  as.status.assign(num_actuators, NodeStatus::kTracking);
  as.limit.assign(num_actuators, 0.0);
  as.changes.assign(num_actuators, 0);
  as.cable.assign(num_actuators, -1);
  as.partner.assign(num_actuators, 0);
  return as;
}

void ActiveSet::Change(const models::ModelConfig& cfg, int i, NodeStatus next, int main_cable, bool follows) {
  status[i] = next;
  limit[i] = LimitOf(cfg, next);
  cable[i] = next == NodeStatus::kMaxMainStress ? main_cable : -1;
  partner[i] = next == NodeStatus::kMaxMainStress && follows;
  changes[i]++;
}

CoupledSystem::CoupledSystem(const models::ReflectorModel& model, double shape_weight_n_per_m)
    : model_(model), s_(model.structure()), assembler_(model.structure()), wg_(shape_weight_n_per_m) {
  const fem::Structure& s = s_;
  n_ = assembler_.num_dofs();
  m_ = model.num_nodes();
  const int n = n_, m = m_;
  const int big_n = n + m;
  node_dofs_.resize(m);
  std::vector<int> owner(n, -1);
  for (int i = 0; i < m; ++i)
    for (int k = 0; k < 3; ++k) {
      node_dofs_[i][k] = s.Dof(i, k);
      if (node_dofs_[i][k] < 0) throw std::logic_error("calibration: a net node has a fixed DOF");
      owner[node_dofs_[i][k]] = i;
    }
  std::vector<std::vector<int>> cols(big_n);
  const auto& cp = assembler_.col_ptr();
  const auto& ri = assembler_.row_idx();
  for (int c = 0; c < n; ++c)
    for (int p = cp[c]; p < cp[c + 1]; ++p) {
      cols[c].push_back(ri[p]);
      if (ri[p] != c) cols[ri[p]].push_back(c);
    }
  for (int j = 0; j < n; ++j)
    if (owner[j] >= 0) cols[j].push_back(n + owner[j]);
  for (int i = 0; i < m; ++i) {
    for (int k = 0; k < 3; ++k) cols[n + i].push_back(node_dofs_[i][k]);
    cols[n + i].push_back(n + i);
  }
  main_neighbours_.resize(m);
  for (int c = model.main_begin(); c < model.main_end(); ++c) {
    const int a = s.cables[c].end_a, b = s.cables[c].end_b;
    if (a < 0 || a >= m || b < 0 || b >= m) throw std::logic_error("calibration: a main cable does not join two net nodes");
    main_neighbours_[a].push_back({c, b, {}});
    main_neighbours_[b].push_back({c, a, {}});
    for (int k = 0; k < 3; ++k) {
      cols[node_dofs_[b][k]].push_back(n + a);
      cols[node_dofs_[a][k]].push_back(n + b);
    }
  }
  col_ptr_.assign(big_n + 1, 0);
  for (int c = 0; c < big_n; ++c) {
    std::sort(cols[c].begin(), cols[c].end());
    cols[c].erase(std::unique(cols[c].begin(), cols[c].end()), cols[c].end());
    row_idx_.insert(row_idx_.end(), cols[c].begin(), cols[c].end());
    col_ptr_[c + 1] = static_cast<int>(row_idx_.size());
  }
  auto find = [&](int r, int c) {
    const auto first = row_idx_.begin() + col_ptr_[c], last = row_idx_.begin() + col_ptr_[c + 1];
    const auto it = std::lower_bound(first, last, r);
    if (it == last || *it != r) throw std::logic_error("calibration: entry missing from the pattern");
    return static_cast<int>(it - row_idx_.begin());
  };
  lower_to_full_.resize(ri.size());
  for (int c = 0; c < n; ++c)
    for (int p = cp[c]; p < cp[c + 1]; ++p) lower_to_full_[p] = {find(ri[p], c), ri[p] != c ? find(c, ri[p]) : -1};
  ku_pos_.resize(m);
  gu_pos_.resize(m);
  gs_pos_.resize(m);
  diag_pos_.resize(m);
  for (int i = 0; i < m; ++i) {
    for (int k = 0; k < 3; ++k)
      for (int l = 0; l < 3; ++l) diag_pos_[i][3 * k + l] = find(node_dofs_[i][k], node_dofs_[i][l]);
    for (int k = 0; k < 3; ++k) {
      ku_pos_[i][k] = find(node_dofs_[i][k], n + i);
      gu_pos_[i][k] = find(n + i, node_dofs_[i][k]);
    }
    gs_pos_[i] = find(n + i, n + i);
    for (MainNeighbour& nb : main_neighbours_[i])
      for (int k = 0; k < 3; ++k) nb.pos[k] = find(n + i, node_dofs_[nb.other][k]);
  }
  values_.assign(row_idx_.size(), 0.0);
}

void CoupledSystem::Multiply(const Eigen::VectorXd& x, Eigen::VectorXd* y_out) const {
  Eigen::VectorXd& y = *y_out;
  y.setZero(x.size());
  for (int c = 0; c < static_cast<int>(x.size()); ++c) {
    const double xc = x[c];
    if (xc == 0) continue;
    for (int p = col_ptr_[c]; p < col_ptr_[c + 1]; ++p) y[row_idx_[p]] += values_[p] * xc;
  }
}

namespace {

// Residual of the condition row of node i (scaled to newtons) and its derivatives.
struct ConditionRow {
  double value = 0;
  Vec3 d_x = Vec3::Zero();
  double d_s = 0;
};

}  // namespace

CoupledSystem::Norms CoupledSystem::Evaluate(const BlendedTarget& target, double temperature_c, const ActiveSet& set,
                                             const Eigen::VectorXd& uu, const Eigen::VectorXd& ss, bool jac, Eigen::VectorXd* f_out,
                                             std::vector<double>* tension) {
  const std::vector<NodeStatus>& status = set.status;
  const std::vector<double>& limit = set.limit;
  const models::ReflectorModel& mdl = model_;
  const auto& cfg = mdl.config();
  const int n = n_, m = m_;
  const double wg = wg_;
  Eigen::VectorXd& r = r_;
  Eigen::VectorXd& f = *f_out;
  f.resize(n + m);
  if (tension) tension->resize(m);

  const fem::LoadCase lc = mdl.MakeLoadCase(ss, temperature_c);
  assembler_.Evaluate(lc, uu, &r, jac ? &k_lower_ : nullptr, nullptr);
  Norms nm;
  f.head(n) = r;
  nm.eq = r.lpNorm<Eigen::Infinity>();
  if (jac) {
    std::fill(values_.begin(), values_.end(), 0.0);
    for (size_t p = 0; p < k_lower_.size(); ++p) {
      values_[lower_to_full_[p][0]] += k_lower_[p];
      if (lower_to_full_[p][1] >= 0) values_[lower_to_full_[p][1]] += k_lower_[p];
    }
  }
  fem::State st;
  st.u = uu;
  for (int i = 0; i < m; ++i) {
    const fem::Cable& dc = s_.cables[mdl.down_begin() + i];
    const Vec3 x = st.Position(s_, i);
    const Vec3& axis = mdl.actuator_axis(i);
    const double l0 = fem::UnstressedLengthAt(dc, temperature_c, s_.reference_temperature_c);
    const fem::CableResponse cr = fem::EvaluateCable(x, lc.anchors_m[i], dc.ea_n, l0);
    if (tension) (*tension)[i] = cr.tension_n;
    ConditionRow row;
    switch (status[i]) {
      case NodeStatus::kTracking: {
        Vec3 g;
        const double e = target.ShapeError(i, x, &g);
        row.value = wg * e;
        row.d_x = wg * g;
        nm.shape = std::max(nm.shape, std::abs(e));
        break;
      }
      case NodeStatus::kMinTension:
      case NodeStatus::kMaxTension: {
        const Vec3 e = (lc.anchors_m[i] - x).normalized();
        const double k = dc.ea_n / l0;
        // A slack cable gets the value of its taut branch, k (L - l0) < 0, to go with
        // the taut-branch Jacobian below: Newton then pulls it taut in one step
        // instead of creeping (the tension is flat, zero, while it is slack). At a
        // solution the cable is taut, so the solutions are unchanged.
        row.value = (cr.slack ? k * ((lc.anchors_m[i] - x).norm() - l0) : cr.tension_n) - limit[i];
        row.d_x = -k * e;
        row.d_s = k * e.dot(axis);
        nm.lim = std::max(nm.lim, std::abs(row.value));
        break;
      }
      case NodeStatus::kMinStroke:
      case NodeStatus::kMaxStroke:
        row.value = wg * (ss[i] - limit[i]);
        row.d_s = wg;
        nm.lim = std::max(nm.lim, std::abs(ss[i] - limit[i]) * wg);
        break;
      case NodeStatus::kMaxMainStress: {
        const fem::Cable& mc = s_.cables[set.cable[i]];
        const int o = mc.end_a == i ? mc.end_b : mc.end_a;
        const auto nb = std::find_if(main_neighbours_[i].begin(), main_neighbours_[i].end(),
                                     [&](const MainNeighbour& q) { return q.cable == set.cable[i]; });
        if (set.partner[i]) {
          // Follows the other end: equal shape errors, g_i - g_o = 0 (scaled).
          Vec3 gi, go;
          const double e = target.ShapeError(i, x, &gi) - target.ShapeError(o, st.Position(s_, o), &go);
          row.value = wg * e;
          row.d_x = wg * gi;
          nm.lim = std::max(nm.lim, std::abs(row.value));
          if (jac)
            for (int c = 0; c < 3; ++c) values_[nb->pos[c]] = -wg * go[c];
          break;
        }
        // The main cable's tension held at A sigma_allow (A = EA / E); the taut
        // branch k (L - l0) throughout, as for the down cables above.
        const Vec3 d = x - st.Position(s_, o);
        const double len = d.norm();
        const double l0m = fem::UnstressedLengthAt(mc, temperature_c, s_.reference_temperature_c);
        const double k = mc.ea_n / l0m;
        row.value = k * (len - l0m) - mc.ea_n / cfg.e_pa * limit[i];
        row.d_x = k / len * d;
        nm.lim = std::max(nm.lim, std::abs(row.value));
        if (jac)
          for (int c = 0; c < 3; ++c) values_[nb->pos[c]] = -row.d_x[c];
        break;
      }
    }
    f[n + i] = row.value;
    if (jac) {
      // d R_node / d s_i = -k_bb a_i. A slack down cable gets the tangent of its taut
      // branch (in the node block too), a one-sided Jacobian that lets Newton pull
      // it taut instead of losing the stroke's influence.
      fem::Mat3 kbb = cr.k_bb;
      if (cr.slack) {
        const Vec3 e = (lc.anchors_m[i] - x).normalized();
        kbb = dc.ea_n / l0 * e * e.transpose();
        for (int k = 0; k < 3; ++k)
          for (int l = 0; l < 3; ++l) values_[diag_pos_[i][3 * k + l]] += kbb(k, l);
      }
      const Vec3 col = -kbb * axis;
      for (int c = 0; c < 3; ++c) {
        values_[ku_pos_[i][c]] = col[c];
        values_[gu_pos_[i][c]] = row.d_x[c];
      }
      values_[gs_pos_[i]] = row.d_s;
    }
  }
  nm.merit = f.squaredNorm();
  return nm;
}

}  // namespace fastcal::calib
