#include "twin/model_update.h"

#include "fem/elements.h"

#include <chrono>
#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::twin {

bool ModelUpdateOptions::Check(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(down_prior_sigma_m > 0)) return fail("down_prior_sigma_m must be > 0");
  if (!(modulus_prior_sigma > 0)) return fail("modulus_prior_sigma must be > 0");
  if (max_iterations < 1) return fail("max_iterations must be >= 1");
  if (num_threads < 1) return fail("num_threads must be >= 1");
  if (!(function_tolerance > 0)) return fail("function_tolerance must be > 0");
  if (dense_max_parameters < 0) return fail("dense_max_parameters must be >= 0");
  std::string e;
  if (!equilibrium.Check(&e)) return fail("equilibrium: " + e);
  return true;
}

std::string ModelUpdateSummary::BriefReport() const {
  return fmt::format("model update: {} ({}), {} iterations, {} Jacobians, cost {:.6g} -> {:.6g}, {:.1f} s",
                     converged ? "converged"
                     : usable  ? "not converged (estimate usable)"
                               : "FAILED",
                     message, iterations, jacobian_evaluations, initial_cost, final_cost, time_s);
}

NetDeviations ModelUpdateResult::AsDeviations(const models::ReflectorModel& nominal) const {
  NetDeviations d = NetDeviations::Zero(nominal);
  d.down_length_m = down_length_m;
  d.ea_scale.setConstant(ea_scale);
  return d;
}

// ---------------------------------------------------------------------------------

StateShapeCost::StateShapeCost(const models::ReflectorModel& nominal, ObservedState state, std::vector<int> down_cables, bool with_modulus,
                               bool with_offset, const fem::EquilibriumOptions& equilibrium)
    : nominal_(nominal), obs_(std::move(state)), down_(std::move(down_cables)), with_modulus_(with_modulus), with_offset_(with_offset) {
  const int n = nominal.num_nodes();
  if (obs_.strokes_m.size() != n || static_cast<int>(obs_.measured_m.size()) != n)
    throw std::invalid_argument(fmt::format("observed state '{}': strokes and measurements need one entry per node", obs_.label));
  if (!(obs_.sigma_m > 0)) throw std::invalid_argument(fmt::format("observed state '{}': sigma must be > 0", obs_.label));
  for (int j : down_)
    if (j < 0 || j >= n) throw std::invalid_argument(fmt::format("model update: actuator index {} out of range", j));
  rows_ = obs_.nodes;
  if (rows_.empty())
    for (int i = 0; i < n; ++i) rows_.push_back(i);
  for (int i : rows_)
    if (i < 0 || i >= n) throw std::invalid_argument(fmt::format("observed state '{}': node index {} out of range", obs_.label, i));
  if (!obs_.weights.empty() && static_cast<int>(obs_.weights.size()) != n)
    throw std::invalid_argument(fmt::format("observed state '{}': weights need one entry per node", obs_.label));
  for (int i : rows_) {
    const double w = obs_.weights.empty() ? 1.0 : obs_.weights[i];
    if (!(w > 0 && w <= 1))
      throw std::invalid_argument(fmt::format("observed state '{}': weight {} of node {} is not in (0, 1]", obs_.label, w, i));
    w_.push_back(std::sqrt(w));
  }
  set_num_residuals(static_cast<int>(rows_.size()));
  if (!down_.empty()) mutable_parameter_block_sizes()->push_back(static_cast<int>(down_.size()));
  if (with_modulus_) mutable_parameter_block_sizes()->push_back(1);
  if (with_offset_) mutable_parameter_block_sizes()->push_back(3);
  radial_.resize(n);
  for (int i = 0; i < n; ++i) radial_[i] = nominal.geometry().nodes_m[i].normalized();
  lc_ = nominal.MakeLoadCase(obs_.strokes_m, obs_.temperature_c);
  structure_ = std::make_unique<fem::Structure>(nominal.structure());
  solver_ = std::make_unique<fem::EquilibriumSolver>(*structure_, equilibrium);
  state_.u = Eigen::VectorXd::Zero(structure_->num_free_dofs());
}

StateShapeCost::~StateShapeCost() = default;

void StateShapeCost::SetParameters(double const* const* p) const {
  int b = 0;
  const double* c = down_.empty() ? nullptr : p[b++];
  const double theta = with_modulus_ ? p[b++][0] : 1.0;
  const auto& nom = nominal_.structure().cables;
  for (size_t k = 0; k < nom.size(); ++k) {
    structure_->cables[k].unstressed_length_m = nom[k].unstressed_length_m;
    structure_->cables[k].ea_n = nom[k].ea_n * theta;
  }
  for (size_t j = 0; j < down_.size(); ++j) structure_->cables[nominal_.down_begin() + down_[j]].unstressed_length_m += c[j];
}

bool StateShapeCost::Evaluate(double const* const* p, double* residuals, double** jacobians) const {
  SetParameters(p);
  const double theta = with_modulus_ ? p[down_.empty() ? 0 : 1][0] : 1.0;
  if (!(theta > 0.2 && theta < 5)) return false;
  const fem::EquilibriumSummary sum = solver_->Solve(lc_, lc_, &state_);
  if (!sum.converged) {
    fem::State fresh;
    fresh.u = Eigen::VectorXd::Zero(structure_->num_free_dofs());
    if (!solver_->Solve(nominal_.BaseLoadCase(), lc_, &fresh).converged) return false;
    state_ = fresh;
  }
  Vec3 t = Vec3::Zero();
  if (with_offset_) t = Vec3(p[parameter_block_sizes().size() - 1]);
  const fem::Structure& s = *structure_;
  double ss = 0;
  const int nr = static_cast<int>(rows_.size());
  for (int q = 0; q < nr; ++q) {
    const int i = rows_[q];
    const double d = radial_[i].dot(state_.Position(s, i) + t - obs_.measured_m[i]);
    residuals[q] = d / obs_.sigma_m * w_[q];
    ss += d * d;
  }
  last_rms_m_ = std::sqrt(ss / nr);
  if (!jacobians) return true;
  int b = 0;
  double* j_down = down_.empty() ? nullptr : jacobians[b++];
  double* j_theta = with_modulus_ ? jacobians[b++] : nullptr;
  double* j_t = with_offset_ ? jacobians[b++] : nullptr;
  if (j_t)
    for (int q = 0; q < nr; ++q)
      for (int k = 0; k < 3; ++k) j_t[3 * q + k] = radial_[rows_[q]][k] / obs_.sigma_m * w_[q];
  if (!j_down && !j_theta) return true;
  // The equilibrium tangent at the solution, factorised.
  const fem::Assembler& as = solver_->assembler();
  Eigen::VectorXd r;
  std::vector<double> tangent;
  as.Evaluate(lc_, state_.u, &r, &tangent);
  if (!cholesky_) {
    cholesky_ = std::make_unique<linalg::SparseCholesky>();
    cholesky_->Analyze(as.num_dofs(), as.col_ptr(), as.row_idx());
  }
  if (!cholesky_->Factorize(tangent)) return false;
  const int nd = as.num_dofs();
  const double dt = lc_.temperature_c - s.reference_temperature_c;
  // du = -K^-1 dR/dp; column of d(residual)/dp = r_i . du_i / sigma.
  Eigen::VectorXd rhs(nd), du(nd);
  auto radial_column = [&](const Eigen::VectorXd& duv, double* jac, int stride, int col) {
    for (int q = 0; q < nr; ++q) {
      const int i = rows_[q];
      double v = 0;
      for (int k = 0; k < 3; ++k)
        if (const int d = s.Dof(i, k); d >= 0) v += radial_[i][k] * duv[d];
      jac[q * stride + col] = v / obs_.sigma_m * w_[q];
    }
  };
  // A cable's axial response at the solution: tension N and unit vector e (a to b).
  auto cable_state = [&](int k, double* tension, Vec3* e, double* length) {
    const fem::Cable& c = s.cables[k];
    const Vec3 xa = as.EndPosition(lc_, state_.u, c.end_a), xb = as.EndPosition(lc_, state_.u, c.end_b);
    const fem::CableResponse cr =
        fem::EvaluateCable(xa, xb, c.ea_n, fem::UnstressedLengthAt(c, lc_.temperature_c, s.reference_temperature_c));
    *length = cr.length_m;
    *e = (xb - xa) / cr.length_m;
    *tension = cr.slack ? 0.0 : cr.tension_n;
    return !cr.slack;
  };
  if (j_down) {
    const int kk = static_cast<int>(down_.size());
    for (int jj = 0; jj < kk; ++jj) {
      const int k = nominal_.down_begin() + down_[jj];
      const fem::Cable& c = s.cables[k];
      double tension, len;
      Vec3 e;
      rhs.setZero();
      if (cable_state(k, &tension, &e, &len)) {
        // N = EA (L - L0') / L0', L0' = L0 (1 + alpha dT) (fem::UnstressedLengthAt, written out here
        // because the derivative needs the factor f): dN/dL0 = -EA L (1 + alpha dT) / L0'^2.
        const double f = 1 + c.alpha_per_k * dt, l0p = c.unstressed_length_m * f;
        const double dn = -c.ea_n * len * f / (l0p * l0p);
        // Internal force at end a is -N e (at end b, +N e).
        const auto& dofs = as.CableDofs(k);
        for (int q = 0; q < 3; ++q) {
          if (dofs[q] >= 0) rhs[dofs[q]] += -dn * e[q];
          if (dofs[3 + q] >= 0) rhs[dofs[3 + q]] += dn * e[q];
        }
      }
      cholesky_->Solve(rhs.data(), du.data());
      du = -du;
      radial_column(du, j_down, kk, jj);
    }
  }
  if (j_theta) {
    rhs.setZero();
    for (size_t k = 0; k < s.cables.size(); ++k) {
      double tension, len;
      Vec3 e;
      if (!cable_state(static_cast<int>(k), &tension, &e, &len)) continue;
      const double dn = tension / theta;
      const auto& dofs = as.CableDofs(static_cast<int>(k));
      for (int q = 0; q < 3; ++q) {
        if (dofs[q] >= 0) rhs[dofs[q]] += -dn * e[q];
        if (dofs[3 + q] >= 0) rhs[dofs[3 + q]] += dn * e[q];
      }
    }
    cholesky_->Solve(rhs.data(), du.data());
    du = -du;
    radial_column(du, j_theta, 1, 0);
  }
  return true;
}

namespace {

// r_j = c_j / sigma (the prior of the down-cable corrections).
class DownPriorCost : public ceres::CostFunction {
 public:
  DownPriorCost(int k, double sigma) : k_(k), sigma_(sigma) {
    set_num_residuals(k);
    mutable_parameter_block_sizes()->push_back(k);
  }
  bool Evaluate(double const* const* p, double* r, double** jac) const override {
    for (int j = 0; j < k_; ++j) r[j] = p[0][j] / sigma_;
    if (jac && jac[0]) {
      std::fill(jac[0], jac[0] + static_cast<size_t>(k_) * k_, 0.0);
      for (int j = 0; j < k_; ++j) jac[0][j * k_ + j] = 1 / sigma_;
    }
    return true;
  }

 private:
  int k_;
  double sigma_;
};

class ModulusPriorCost : public ceres::SizedCostFunction<1, 1> {
 public:
  explicit ModulusPriorCost(double sigma) : sigma_(sigma) {}
  bool Evaluate(double const* const* p, double* r, double** jac) const override {
    r[0] = (p[0][0] - 1) / sigma_;
    if (jac && jac[0]) jac[0][0] = 1 / sigma_;
    return true;
  }

 private:
  double sigma_;
};

}  // namespace

ModelUpdateResult UpdateModel(const models::ReflectorModel& nominal, const std::vector<ObservedState>& states,
                              const ModelUpdateOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  std::string why;
  if (!o.Check(&why)) throw std::invalid_argument("ModelUpdateOptions: " + why);
  if (states.empty()) throw std::invalid_argument("model update: no observed states");
  const int n = nominal.num_nodes();
  ModelUpdateResult res;
  res.down_cables = o.down_cables;
  if (res.down_cables.empty())
    for (int i = 0; i < n; ++i) res.down_cables.push_back(i);
  const int k = static_cast<int>(res.down_cables.size());
  std::vector<double> c(k, 0.0);
  double theta = 1.0;
  double t[3] = {0, 0, 0};
  ceres::Problem::Options popt;
  popt.cost_function_ownership = ceres::TAKE_OWNERSHIP;
  ceres::Problem problem(popt);
  std::vector<double*> blocks;
  if (k > 0) blocks.push_back(c.data());
  if (o.estimate_modulus) blocks.push_back(&theta);
  if (o.estimate_reference_offset) blocks.push_back(t);
  std::vector<StateShapeCost*> costs;
  for (const ObservedState& st : states) {
    auto* cost = new StateShapeCost(nominal, st, res.down_cables, o.estimate_modulus, o.estimate_reference_offset, o.equilibrium);
    costs.push_back(cost);
    problem.AddResidualBlock(cost, nullptr, blocks);
  }
  if (k > 0) problem.AddResidualBlock(new DownPriorCost(k, o.down_prior_sigma_m), nullptr, c.data());
  if (o.estimate_modulus) problem.AddResidualBlock(new ModulusPriorCost(o.modulus_prior_sigma), nullptr, &theta);
  const int np = k + (o.estimate_modulus ? 1 : 0) + (o.estimate_reference_offset ? 3 : 0);
  if (np == 0) throw std::invalid_argument("model update: nothing to estimate");

  // Initial residual RMS per state.
  {
    std::vector<double> r(n);
    std::vector<const double*> pb(blocks.begin(), blocks.end());
    for (auto* cost : costs) {
      if (!cost->Evaluate(pb.data(), r.data(), nullptr)) throw std::runtime_error("model update: the nominal forward solve failed");
      res.summary.initial_rms_m.push_back(cost->last_rms_m());
    }
  }
  ceres::Solver::Options so;
  so.max_num_iterations = o.max_iterations;
  so.function_tolerance = o.function_tolerance;
  so.gradient_tolerance = 1e-12;
  so.parameter_tolerance = 1e-10;
  so.num_threads = o.num_threads;
  so.logging_type = ceres::SILENT;
  if (np <= o.dense_max_parameters) {
    so.linear_solver_type = ceres::DENSE_QR;
  } else {
    so.linear_solver_type = ceres::CGNR;
    so.preconditioner_type = ceres::JACOBI;
    so.max_linear_solver_iterations = 200;
  }
  ceres::Solver::Summary cs;
  ceres::Solve(so, &problem, &cs);
  ModelUpdateSummary& sum = res.summary;
  sum.ceres_report = cs.BriefReport();
  sum.iterations = static_cast<int>(cs.iterations.size()) - 1;
  sum.jacobian_evaluations = cs.num_jacobian_evaluations;
  sum.residual_evaluations = cs.num_residual_evaluations;
  sum.initial_cost = cs.initial_cost;
  sum.final_cost = cs.final_cost;
  sum.converged = cs.termination_type == ceres::CONVERGENCE;
  sum.usable = cs.IsSolutionUsable();
  sum.message = cs.termination_type == ceres::NO_CONVERGENCE ? "iteration limit reached" : cs.message;
  {
    std::vector<double> r(n);
    std::vector<const double*> pb(blocks.begin(), blocks.end());
    for (size_t q = 0; q < costs.size(); ++q) {
      costs[q]->Evaluate(pb.data(), r.data(), nullptr);
      sum.final_rms_m.push_back(costs[q]->last_rms_m());
      const std::vector<int>& rows = costs[q]->measured_nodes();
      Eigen::VectorXd e(static_cast<Eigen::Index>(rows.size()));
      for (size_t j = 0; j < rows.size(); ++j) {
        const double w = states[q].weights.empty() ? 1.0 : states[q].weights[rows[j]];
        e[static_cast<Eigen::Index>(j)] = r[j] / std::sqrt(w);
      }
      res.residual_nodes.push_back(rows);
      res.normalized_residuals.push_back(e);
    }
  }
  res.down_length_m = Eigen::VectorXd::Zero(n);
  for (int j = 0; j < k; ++j) res.down_length_m[res.down_cables[j]] = c[j];
  res.ea_scale = theta;
  res.reference_offset_m = Vec3(t[0], t[1], t[2]);
  if (o.compute_covariance && cs.IsSolutionUsable()) {
    ceres::Covariance::Options co;
    co.algorithm_type = ceres::DENSE_SVD;
    co.null_space_rank = -1;
    ceres::Covariance cov(co);
    std::vector<std::pair<const double*, const double*>> pairs;
    for (double* b : blocks) pairs.emplace_back(b, b);
    if (cov.Compute(pairs, &problem)) {
      if (k > 0) {
        std::vector<double> m(static_cast<size_t>(k) * k);
        cov.GetCovarianceBlock(c.data(), c.data(), m.data());
        res.down_length_sigma_m = Eigen::VectorXd::Zero(n);
        for (int j = 0; j < k; ++j) res.down_length_sigma_m[res.down_cables[j]] = std::sqrt(m[static_cast<size_t>(j) * k + j]);
      }
      if (o.estimate_modulus) {
        double v;
        cov.GetCovarianceBlock(&theta, &theta, &v);
        res.ea_scale_sigma = std::sqrt(v);
      }
      if (o.estimate_reference_offset) {
        double m[9];
        cov.GetCovarianceBlock(t, t, m);
        res.reference_offset_sigma_m = Vec3(std::sqrt(m[0]), std::sqrt(m[4]), std::sqrt(m[8]));
      }
    }
  }
  sum.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

RobustModelUpdate RobustUpdateModel(const models::ReflectorModel& nominal, std::vector<ObservedState> states,
                                    const ModelUpdateOptions& options, double huber_k, int rounds) {
  if (!(huber_k > 0) || rounds < 1) throw std::invalid_argument("robust model update: huber_k must be > 0 and rounds >= 1");
  RobustModelUpdate out;
  for (int round = 0; round < rounds; ++round) {
    out.result = UpdateModel(nominal, states, options);
    out.rounds = round + 1;
    if (!out.result.summary.usable) break;
    bool changed = false;
    out.outliers.clear();
    for (size_t q = 0; q < states.size(); ++q) {
      ObservedState& st = states[q];
      if (st.weights.empty()) st.weights.assign(static_cast<size_t>(nominal.num_nodes()), 1.0);
      const auto& rows = out.result.residual_nodes[q];
      const Eigen::VectorXd& e = out.result.normalized_residuals[q];
      for (size_t j = 0; j < rows.size(); ++j) {
        const double a = std::abs(e[static_cast<Eigen::Index>(j)]);
        const double w = a <= huber_k ? 1.0 : huber_k / a;  // Huber's weight
        if (std::abs(w - st.weights[rows[j]]) > 1e-3 * st.weights[rows[j]]) changed = true;
        st.weights[rows[j]] = w;
        if (w < 1) out.outliers.push_back({static_cast<int>(q), rows[j], e[static_cast<Eigen::Index>(j)], w});
      }
    }
    if (!changed) break;
  }
  return out;
}

Eigen::VectorXd EffectiveDownLengthTruth(Twin* twin) {
  const models::ReflectorModel& m = twin->nominal();
  const TwinResponse rest = twin->Apply(m.base_strokes(), m.config().reference_temperature_c);
  const fem::LoadCase lc =
      twin->as_built().MakeLoadCase(m.base_strokes() + twin->truth().actuator_offset_m, m.config().reference_temperature_c);
  const int n = m.num_nodes();
  Eigen::VectorXd c(n);
  for (int i = 0; i < n; ++i) {
    const Vec3 e = (rest.positions_m[i] - lc.anchors_m[i]).normalized();  // from the actuator top to the node
    c[i] = twin->truth().down_length_m[i] + twin->truth().actuator_offset_m[i] * e.dot(m.actuator_axis(i));
  }
  return c;
}

ObservedState ObservationOf(const std::string& label, const SiteCalibrationResult& result, double temperature_c, const TwinConfig& twin,
                            int repeats) {
  ObservedState st;
  st.label = label;
  st.strokes_m = result.strokes_m;
  st.temperature_c = temperature_c;
  st.measured_m = result.measured_m;
  st.sigma_m = MeasurementSigma(twin, repeats);
  return st;
}

}  // namespace fastcal::twin
