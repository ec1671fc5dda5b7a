#include "fem/equilibrium.h"

#include <chrono>
#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::fem {

bool EquilibriumOptions::Check(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(force_tolerance_n > 0)) return fail(fmt::format("force_tolerance_n must be > 0 (is {})", force_tolerance_n));
  if (!(step_tolerance_m > 0)) return fail(fmt::format("step_tolerance_m must be > 0 (is {})", step_tolerance_m));
  if (max_iterations < 1) return fail(fmt::format("max_iterations must be >= 1 (is {})", max_iterations));
  if (min_iterations < 0 || min_iterations > max_iterations)
    return fail(fmt::format("min_iterations must be in [0, max_iterations] (is {})", min_iterations));
  if (max_step_halvings < 0) return fail(fmt::format("max_step_halvings must be >= 0 (is {})", max_step_halvings));
  if (max_line_search_steps < 1) return fail("max_line_search_steps must be >= 1");
  if (max_cg_iterations < 1) return fail(fmt::format("max_cg_iterations must be >= 1 (is {})", max_cg_iterations));
  if (!(cg_relative_tolerance > 0 && cg_relative_tolerance < 1))
    return fail(fmt::format("cg_relative_tolerance must be in (0, 1) (is {})", cg_relative_tolerance));
  if (!(cg_loosest_relative_tolerance >= cg_relative_tolerance && cg_loosest_relative_tolerance < 1))
    return fail(fmt::format("cg_loosest_relative_tolerance must be in [cg_relative_tolerance, 1) (is {})", cg_loosest_relative_tolerance));
  if (max_factor_modifications < 0) return fail(fmt::format("max_factor_modifications must be >= 0 (is {})", max_factor_modifications));
  if (!(predictor_step > 0 && predictor_step <= 1e-2))
    return fail(fmt::format("predictor_step must be in (0, 1e-2] (is {})", predictor_step));
  std::string cholesky_why;
  if (!cholesky.Check(&cholesky_why)) return fail("cholesky: " + cholesky_why);
  return true;
}

std::string EquilibriumSummary::BriefReport() const {
  return fmt::format(
      "equilibrium: {} ({}), {} iterations ({} factorizations, {} factor modifications, {} CG{}), {} load steps, "
      "|R|max {:.3g} -> {:.3g} N, {} slack cables, {:.1f} ms",
      converged ? "converged" : "FAILED", message, iterations, factorizations, factor_modifications, cg_iterations,
      predictor_used ? ", linear predictor" : "", load_steps, initial_residual_n, final_residual_n, slack_cables, 1e3 * time_s);
}

bool SameLoadCase(const LoadCase& a, const LoadCase& b) {
  if (a.temperature_c != b.temperature_c || a.anchors_m.size() != b.anchors_m.size()) return false;
  for (size_t k = 0; k < a.anchors_m.size(); ++k)
    if (a.anchors_m[k] != b.anchors_m[k]) return false;
  return true;
}

LoadCase Blend(const LoadCase& from, const LoadCase& to, double t) {
  LoadCase lc;
  lc.temperature_c = from.temperature_c + t * (to.temperature_c - from.temperature_c);
  lc.anchors_m.resize(to.anchors_m.size());
  for (size_t k = 0; k < to.anchors_m.size(); ++k) lc.anchors_m[k] = from.anchors_m[k] + t * (to.anchors_m[k] - from.anchors_m[k]);
  return lc;
}

EquilibriumSolver::EquilibriumSolver(const Structure& structure, const EquilibriumOptions& options)
    : structure_(structure), options_(options), assembler_(structure), cholesky_(options.cholesky) {
  std::string why;
  if (!options_.Check(&why)) throw std::invalid_argument("EquilibriumOptions: " + why);
  cholesky_.Analyze(assembler_.num_dofs(), assembler_.col_ptr(), assembler_.row_idx());
}

bool EquilibriumSolver::Newton(const LoadCase& lc, Eigen::VectorXd* u_io, EquilibriumSummary* sum, const Evaluation* start) {
  Eigen::VectorXd& u = *u_io;
  const int n = assembler_.num_dofs();
  Eigen::VectorXd r(n), r_trial(n), du(n), u_trial(n);
  double energy = 0;
  if (start) {
    energy = start->energy;
    r = start->residual;
    sum->slack_cables = start->slack_cables;
  } else {
    energy = assembler_.Evaluate(lc, u, &r, &tangent_, &sum->slack_cables, &cable_slack_);
  }
  bool have_tangent = true;
  double rmax = r.lpNorm<Eigen::Infinity>();
  if (sum->load_steps == 0 && sum->iterations == 0 && !sum->predictor_used) sum->initial_residual_n = rmax;
  double prev_rmax = INFINITY;
  for (int it = 0; it < options_.max_iterations; ++it) {
    sum->final_residual_n = rmax;
    if (!std::isfinite(rmax)) {
      sum->message = "non-finite residual";
      return false;
    }
    const bool may_stop = it >= options_.min_iterations;
    if (may_stop && rmax <= options_.force_tolerance_n) {
      sum->message = "residual below tolerance";
      return true;
    }
    if (may_stop && it > 0 && sum->last_step_m <= options_.step_tolerance_m && rmax >= 0.5 * prev_rmax) {
      sum->message = "step below tolerance, residual at round-off";
      return true;
    }
    if (!have_tangent) assembler_.Evaluate(lc, u, &r, &tangent_, nullptr, &cable_slack_);
    // Inexact Newton: the inner CG tolerance follows the outer convergence
    // (Eisenstat-Walker, choice 2), between the two options.
    const double eta_max = options_.cg_loosest_relative_tolerance;
    double eta = eta_max;
    if (it > 0 && prev_rmax < INFINITY) eta = std::min(eta_max, 0.9 * (rmax / prev_rmax) * (rmax / prev_rmax));
    // No tighter than needed for the linear part of the next residual to be a tenth of
    // the force tolerance (|.|max <= |.|2 <= eta |r|2).
    eta = std::min(eta_max, std::max(eta, 0.1 * options_.force_tolerance_n / r.norm()));
    eta = std::max(eta, options_.cg_relative_tolerance);
    // The linear solve may stop once it leaves a quarter of the force tolerance.
    if (!SolveTangent(lc, u, r, &du, eta, 0.25 * options_.force_tolerance_n, sum)) {
      sum->message = "tangent could not be factorised";
      return false;
    }
    du = -du;
    const double slope = r.dot(du);  // directional derivative of the energy (< 0)
    double t = 1.0;
    bool accepted = false;
    for (int ls = 0; ls < options_.max_line_search_steps; ++ls, t *= 0.5) {
      u_trial = u + t * du;
      const bool with_tangent = (ls == 0);
      const double e_trial = assembler_.Evaluate(lc, u_trial, &r_trial, with_tangent ? &tangent_ : nullptr, &sum->slack_cables,
                                                 with_tangent ? &cable_slack_ : nullptr);
      const double rt = r_trial.lpNorm<Eigen::Infinity>();
      const bool armijo = e_trial <= energy + 1e-4 * t * slope + 1e-13 * std::abs(energy);
      if (std::isfinite(e_trial) && (armijo || rt < rmax)) {
        have_tangent = with_tangent;
        energy = e_trial;
        accepted = true;
        break;
      }
    }
    if (!accepted) {
      sum->message = "line search failed to reduce the energy";
      return false;
    }
    sum->iterations++;
    sum->last_step_m = (t * du).lpNorm<Eigen::Infinity>();
    u = u_trial;
    r = r_trial;
    prev_rmax = rmax;
    rmax = r.lpNorm<Eigen::Infinity>();
  }
  sum->final_residual_n = rmax;
  if (rmax <= options_.force_tolerance_n) {
    sum->message = "residual below tolerance";
    return true;
  }
  sum->message = fmt::format("no convergence in {} iterations", options_.max_iterations);
  return false;
}

bool EquilibriumSolver::SolveTangent(const LoadCase& lc, const Eigen::VectorXd& u, const Eigen::VectorXd& b, Eigen::VectorXd* x,
                                     double tolerance, double max_norm_tolerance, EquilibriumSummary* sum) {
  if (options_.reuse_factorization && have_factor_ && (!options_.modify_factor || SyncFactor(lc, u, sum)) &&
      PreconditionedCg(b, x, tolerance, max_norm_tolerance, sum))
    return true;
  if (!FactorizeTangent(lc, u, sum)) return false;
  // With the new factor of this very tangent CG converges in an iteration or two,
  // which costs less than CHOLMOD's double solve (its first after a factorisation,
  // ~1-3 ms here). Not with a shifted factor (a singular tangent): the shift's solve is
  // the step then.
  if (use_rounded_ && !factor_shifted_ && PreconditionedCg(b, x, tolerance, max_norm_tolerance, sum, kFreshFactorCgIterations)) return true;
  cholesky_.Solve(b.data(), x->data());
  return true;
}

Vec3 EquilibriumSolver::CableMaterialVector(const LoadCase& lc, const Eigen::VectorXd& u, int e) const {
  const Cable& c = structure_.cables[e];
  const double l0 = UnstressedLengthAt(c, lc.temperature_c, structure_.reference_temperature_c);
  const Vec3 d = assembler_.CableChord(lc, u, e);
  const double len = d.norm();
  if (!(len > 0)) return Vec3::Zero();
  return std::sqrt(c.ea_n / l0) / len * d;
}

linalg::SparseColumn EquilibriumSolver::CableColumn(int e, const Vec3& w) const {
  linalg::SparseColumn col;
  const auto& dofs = assembler_.CableDofs(e);
  for (int k = 0; k < 6; ++k) {
    if (dofs[k] < 0) continue;
    col.rows.push_back(dofs[k]);
    col.values.push_back(k < 3 ? -w[k] : w[k - 3]);
  }
  return col;
}

bool EquilibriumSolver::SyncFactor(const LoadCase& lc, const Eigen::VectorXd& u, EquilibriumSummary* sum) {
  if (cable_slack_.size() != structure_.cables.size()) return false;
  std::vector<int> up, down;
  for (size_t e = 0; e < cable_slack_.size(); ++e) {
    if (factor_has_cable_[e] && cable_slack_[e]) down.push_back(static_cast<int>(e));
    if (!factor_has_cable_[e] && !cable_slack_[e]) up.push_back(static_cast<int>(e));
  }
  if (up.empty() && down.empty()) return true;
  if (static_cast<int>(up.size() + down.size()) > options_.max_factor_modifications) return false;
  // Updates first, so that the matrix stays positive definite between the two calls.
  std::vector<linalg::SparseColumn> cols;
  for (const int e : up) {
    factor_cable_w_[e] = CableMaterialVector(lc, u, e);
    factor_has_cable_[e] = 1;
    cols.push_back(CableColumn(e, factor_cable_w_[e]));
  }
  // The kept factor: the single-precision copy, or CHOLMOD's with a simplicial analysis.
  auto modify = [this](bool update, const std::vector<linalg::SparseColumn>& c) {
    return use_rounded_ ? rounded_.Modify(update, c) : cholesky_.Modify(update, c);
  };
  bool ok = modify(true, cols);
  cols.clear();
  for (const int e : down) {
    factor_has_cable_[e] = 0;
    cols.push_back(CableColumn(e, factor_cable_w_[e]));
  }
  ok = ok && modify(false, cols);
  if (sum) sum->factor_modifications += static_cast<int>(up.size() + down.size());
  if (!ok) have_factor_ = false;
  return ok;
}

bool EquilibriumSolver::FactorizeTangent(const LoadCase& lc, const Eigen::VectorXd& u, EquilibriumSummary* sum) {
  const int n = assembler_.num_dofs();
  assembler_.Assemble(tangent_, &tangent_values_);
  bool ok = cholesky_.Factorize(tangent_values_);
  factor_shifted_ = !ok;
  // Not positive definite (a node held only by slack cables): shift the diagonal,
  // growing the shift until it factorises.
  if (!ok) {
    double dmax = 0;
    for (int c = 0; c < n; ++c) dmax = std::max(dmax, tangent_values_[assembler_.col_ptr()[c]]);
    double shift = 1e-10 * dmax;
    for (int k = 0; k < 12 && !ok; ++k, shift *= 10) ok = cholesky_.Factorize(tangent_values_, shift);
    if (sum) sum->regularized_factorizations++;
  }
  have_factor_ = ok;
  // The preconditioner: the single-precision copy, unless the analysis is simplicial.
  use_rounded_ = ok && options_.reuse_factorization && rounded_.Assign(cholesky_);
  if (ok && options_.modify_factor) {
    const size_t m = structure_.cables.size();
    factor_has_cable_.assign(m, 0);
    factor_cable_w_.resize(m);
    for (size_t e = 0; e < m; ++e) {
      if (cable_slack_.size() == m && cable_slack_[e]) continue;
      factor_has_cable_[e] = 1;
      factor_cable_w_[e] = CableMaterialVector(lc, u, static_cast<int>(e));
    }
  }
  return ok;
}

void EquilibriumSolver::Precondition(const Eigen::VectorXd& r, Eigen::VectorXd* z) const {
  if (use_rounded_)
    rounded_.Solve(r.data(), z->data());
  else
    cholesky_.Solve(r.data(), z->data());
}

void EquilibriumSolver::TangentTimes(const Eigen::VectorXd& x, Eigen::VectorXd* y) const { assembler_.TangentTimes(tangent_, x, y); }

bool EquilibriumSolver::PreconditionedCg(const Eigen::VectorXd& b, Eigen::VectorXd* x_out, double tolerance, double max_norm_tolerance,
                                         EquilibriumSummary* sum, int max_iterations) {
  const int n = static_cast<int>(b.size());
  Eigen::VectorXd& x = *x_out;
  Eigen::VectorXd r = b, z(n), p(n), q(n);
  x.setZero(n);
  const double bnorm = b.norm();
  if (bnorm == 0) return true;
  Precondition(r, &z);
  p = z;
  double rz = r.dot(z);
  if (max_iterations <= 0) max_iterations = options_.max_cg_iterations;
  for (int it = 0; it < max_iterations; ++it) {
    TangentTimes(p, &q);
    const double pq = p.dot(q);
    if (!(pq > 0)) return false;  // not positive definite along p
    const double alpha = rz / pq;
    x += alpha * p;
    r -= alpha * q;
    sum->cg_iterations++;
    if (r.norm() <= tolerance * bnorm || r.lpNorm<Eigen::Infinity>() <= max_norm_tolerance) return true;
    Precondition(r, &z);
    const double rz_new = r.dot(z);
    p = z + (rz_new / rz) * p;
    rz = rz_new;
  }
  return false;
}

bool EquilibriumSolver::Prepare(const LoadCase& lc, const State& state) {
  Eigen::VectorXd r;
  Eigen::VectorXd u = state.u.size() == assembler_.num_dofs() ? state.u : Eigen::VectorXd::Zero(assembler_.num_dofs());
  tangent_is_prepared_ = false;
  assembler_.Evaluate(lc, u, &r, &tangent_, nullptr, &cable_slack_);
  if (!FactorizeTangent(lc, u, nullptr)) return false;
  tangent_is_prepared_ = true;
  prepared_case_ = lc;
  prepared_u_ = u;
  prepared_residual_ = r;
  // A prepared solver's factor is kept in step with slack cables by low-rank
  // modifications: put it in the form they need now rather than in the first solve.
  if (options_.reuse_factorization && options_.modify_factor && !use_rounded_) cholesky_.MakeModifiable();
  return true;
}

void EquilibriumSolver::DropFactor() {
  have_factor_ = false;
  use_rounded_ = false;
  factor_shifted_ = false;
  tangent_is_prepared_ = false;
}

bool EquilibriumSolver::Predict(const LoadCase& from, const LoadCase& target, Eigen::VectorXd* u_io, EquilibriumSummary* sum,
                                Evaluation* at_prediction, bool prepared) {
  const Eigen::VectorXd& u = *u_io;
  Eigen::VectorXd r0, r1, du(u.size());
  if (prepared && SameLoadCase(from, prepared_case_) && (u.array() == prepared_u_.array()).all())
    r0 = prepared_residual_;  // tangent_ and cable_slack_ are those of this state
  else
    assembler_.Evaluate(from, u, &r0, &tangent_, nullptr, &cable_slack_);
  const double h = options_.predictor_step;
  assembler_.Evaluate(Blend(from, target, h), u, &r1, nullptr);
  // R(target, u + du) ~ R(from, u) + dR/dt + K du = 0.
  const Eigen::VectorXd rhs = r0 + (r1 - r0) / h;
  if (!std::isfinite(rhs.squaredNorm()) || !SolveTangent(from, u, rhs, &du, 1e-4, 0.0, sum)) return false;
  const Eigen::VectorXd u_pred = u - du;
  const double e_start = assembler_.Evaluate(target, u, &r0, nullptr);
  sum->initial_residual_n = r0.lpNorm<Eigen::Infinity>();
  // With the tangent: Newton starts here if the prediction is taken.
  Evaluation& at = *at_prediction;
  at.energy = assembler_.Evaluate(target, u_pred, &at.residual, &tangent_, &at.slack_cables, &cable_slack_);
  if (!(std::isfinite(at.energy) && at.energy < e_start)) return false;
  *u_io = u_pred;
  sum->predictor_used = true;
  return true;
}

EquilibriumSummary EquilibriumSolver::Solve(const LoadCase& from, const LoadCase& target, State* state) {
  const auto t0 = std::chrono::steady_clock::now();
  EquilibriumSummary sum;
  const int n = assembler_.num_dofs();
  if (state->u.size() != n) state->u = Eigen::VectorXd::Zero(n);
  if (from.anchors_m.size() != target.anchors_m.size()) throw std::invalid_argument("Solve: load cases differ in anchor count");
  Eigen::VectorXd u = state->u;
  const int factor_before = cholesky_.num_factorizations();
  const bool same = SameLoadCase(from, target);
  // Whatever follows overwrites the tangent of the last Prepare.
  const bool prepared = tangent_is_prepared_;
  tangent_is_prepared_ = false;
  Evaluation at_prediction;
  const bool predicted = options_.linear_predictor && !same && Predict(from, target, &u, &sum, &at_prediction, prepared);
  // Direct attempt.
  bool ok = Newton(target, &u, &sum, predicted ? &at_prediction : nullptr);
  sum.load_steps = 1;
  if (ok) {
    state->u = u;
  } else {
    // Continuation from `from` to `target`.
    double lambda = 0.0, step = 0.5;
    Eigen::VectorXd u_conv = state->u;
    int halvings = 0;
    std::string last_msg = sum.message;
    while (lambda < 1.0) {
      const double next = std::min(1.0, lambda + step);
      u = u_conv;
      EquilibriumSummary sub;
      sub.load_steps = 1;  // keep initial residual from the direct attempt
      const bool sub_ok = Newton(Blend(from, target, next), &u, &sub);
      sum.iterations += sub.iterations;
      sum.load_steps++;
      sum.regularized_factorizations += sub.regularized_factorizations;
      sum.cg_iterations += sub.cg_iterations;
      sum.factor_modifications += sub.factor_modifications;
      sum.final_residual_n = sub.final_residual_n;
      sum.last_step_m = sub.last_step_m;
      sum.slack_cables = sub.slack_cables;
      if (sub_ok) {
        lambda = next;
        u_conv = u;
        step = std::min(2 * step, 1.0);
      } else {
        last_msg = sub.message;
        step *= 0.5;
        if (++halvings > options_.max_step_halvings) break;
      }
    }
    state->u = u_conv;
    ok = lambda >= 1.0;
    sum.message = ok ? "converged with load stepping" : fmt::format("load stepping stalled at {:.4f} of the load: {}", lambda, last_msg);
  }
  sum.converged = ok;
  sum.factorizations = cholesky_.num_factorizations() - factor_before;
  sum.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return sum;
}

std::vector<CableResponse> CableResponses(const Structure& s, const LoadCase& lc, const State& state) {
  std::vector<CableResponse> out(s.cables.size());
  auto pos = [&](int end) -> Vec3 {
    if (IsAnchorEnd(end)) return lc.anchors_m[AnchorOfEnd(end)];
    return state.Position(s, end);
  };
  for (size_t e = 0; e < s.cables.size(); ++e) {
    const Cable& c = s.cables[e];
    out[e] = EvaluateCable(pos(c.end_a), pos(c.end_b), c.ea_n, UnstressedLengthAt(c, lc.temperature_c, s.reference_temperature_c));
  }
  return out;
}

}  // namespace fastcal::fem
