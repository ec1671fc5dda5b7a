#include "fem/form_finding.h"

#include "linalg/sparse_cholesky.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::fem {

bool FormFindingOptions::Check(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(std::isfinite(equilibrium_scale_n) && equilibrium_scale_n > 0))
    return fail(fmt::format("equilibrium_scale_n must be finite and > 0, got {}", equilibrium_scale_n));
  if (max_iterations < 1) return fail(fmt::format("max_iterations must be >= 1, got {}", max_iterations));
  for (const auto& [name, v] : {std::pair{"function_tolerance", function_tolerance}, std::pair{"gradient_tolerance", gradient_tolerance},
                                std::pair{"parameter_tolerance", parameter_tolerance}})
    if (!(std::isfinite(v) && v >= 0)) return fail(fmt::format("{} must be finite and >= 0, got {}", name, v));
  if (projection_rounds < 1) return fail(fmt::format("projection_rounds must be >= 1, got {}", projection_rounds));
  if (!(std::isfinite(imbalance_tolerance_n) && imbalance_tolerance_n >= 0))
    return fail(fmt::format("imbalance_tolerance_n must be finite and >= 0, got {}", imbalance_tolerance_n));
  if (num_threads < 1) return fail(fmt::format("num_threads must be >= 1, got {}", num_threads));
  return true;
}

std::string FormFindingSummary::BriefReport() const {
  return fmt::format(
      "form-finding: {} ({}), {} Ceres iterations, imbalance {:.3g} N after Ceres, {:.3g} N after "
      "projection, {} at lower / {} at upper bound, {:.2f} s",
      converged ? "converged" : "FAILED", message, ceres_iterations, max_imbalance_after_ceres_n, max_imbalance_n, at_lower_bound,
      at_upper_bound, time_s);
}

NodeEquilibriumCost::NodeEquilibriumCost(std::vector<Vec3> directions, const Vec3& load_n, double scale_n)
    : directions_(std::move(directions)), load_n_(load_n), scale_n_(scale_n) {
  set_num_residuals(3);
  for (size_t k = 0; k < directions_.size(); ++k) mutable_parameter_block_sizes()->push_back(1);
}

bool NodeEquilibriumCost::Evaluate(double const* const* p, double* r, double** jac) const {
  Vec3 f = load_n_;
  for (size_t k = 0; k < directions_.size(); ++k) f += p[k][0] * directions_[k];
  for (int c = 0; c < 3; ++c) r[c] = f[c] / scale_n_;
  if (jac)
    for (size_t k = 0; k < directions_.size(); ++k)
      if (jac[k])
        for (int c = 0; c < 3; ++c) jac[k][c] = directions_[k][c] / scale_n_;
  return true;
}

bool TensionPriorCost::Evaluate(double const* const* p, double* r, double** jac) const {
  r[0] = weight_ * (p[0][0] - target_n_) / target_n_;
  if (jac && jac[0]) jac[0][0] = weight_ / target_n_;
  return true;
}

namespace {

struct Incidence {
  int cable;
  Vec3 direction;  // from the node along the cable
};

// Unit vectors along each cable at the reference geometry, per enforced node.
std::vector<std::vector<Incidence>> BuildIncidence(const Structure& s, const LoadCase& lc) {
  std::vector<std::vector<Incidence>> inc(s.nodes.size());
  for (size_t c = 0; c < s.cables.size(); ++c) {
    const Cable& e = s.cables[c];
    const Vec3 xa = s.nodes[e.end_a].position_m;
    const Vec3 xb = IsAnchorEnd(e.end_b) ? lc.anchors_m[AnchorOfEnd(e.end_b)] : s.nodes[e.end_b].position_m;
    const Vec3 d = (xb - xa).normalized();
    inc[e.end_a].push_back({static_cast<int>(c), d});
    if (!IsAnchorEnd(e.end_b)) inc[e.end_b].push_back({static_cast<int>(c), -d});
  }
  return inc;
}

}  // namespace

double MaxImbalance(const Structure& s, const LoadCase& lc, const std::vector<bool>& enforce, const std::vector<double>& t) {
  const auto inc = BuildIncidence(s, lc);
  double worst = 0;
  for (size_t i = 0; i < s.nodes.size(); ++i) {
    if (!enforce[i]) continue;
    Vec3 f = s.loads_n[i];
    for (const auto& in : inc[i]) f += t[in.cable] * in.direction;
    worst = std::max(worst, f.lpNorm<Eigen::Infinity>());
  }
  return worst;
}

std::vector<double> FindForm(const Structure& s, const LoadCase& lc, const FormFindingProblem& pb, const FormFindingOptions& options,
                             FormFindingSummary* sum) {
  const auto t0 = std::chrono::steady_clock::now();
  std::string why;
  if (!options.Check(&why)) throw std::invalid_argument("FormFindingOptions: " + why);
  const size_t nc = s.cables.size();
  if (pb.target_n.size() != nc || pb.weight.size() != nc || pb.min_n.size() != nc || pb.max_n.size() != nc ||
      pb.enforce_node.size() != s.nodes.size())
    throw std::invalid_argument("FindForm: problem arrays do not match the structure");
  for (size_t c = 0; c < nc; ++c)
    if (!(pb.target_n[c] > 0) || !(pb.min_n[c] <= pb.max_n[c]))
      throw std::invalid_argument(
          fmt::format("FindForm: cable {} has target {} N and bounds [{}, {}] N", c, pb.target_n[c], pb.min_n[c], pb.max_n[c]));
  const auto inc = BuildIncidence(s, lc);

  // Start from the design tensions clamped into the bounds.
  std::vector<double> t(nc);
  for (size_t c = 0; c < nc; ++c) t[c] = std::clamp(pb.initial_n.size() == nc ? pb.initial_n[c] : pb.target_n[c], pb.min_n[c], pb.max_n[c]);

  ceres::Problem::Options popt;
  popt.cost_function_ownership = ceres::TAKE_OWNERSHIP;
  ceres::Problem problem(popt);
  for (size_t c = 0; c < nc; ++c) problem.AddParameterBlock(&t[c], 1);
  for (size_t i = 0; i < s.nodes.size(); ++i) {
    if (!pb.enforce_node[i]) continue;
    std::vector<Vec3> dirs;
    std::vector<double*> blocks;
    for (const auto& in : inc[i]) {
      dirs.push_back(in.direction);
      blocks.push_back(&t[in.cable]);
    }
    if (blocks.empty()) throw std::invalid_argument(fmt::format("FindForm: enforced node {} has no cable", i));
    problem.AddResidualBlock(new NodeEquilibriumCost(dirs, s.loads_n[i], options.equilibrium_scale_n), nullptr, blocks);
  }
  for (size_t c = 0; c < nc; ++c) {
    if (pb.weight[c] > 0) problem.AddResidualBlock(new TensionPriorCost(pb.target_n[c], pb.weight[c]), nullptr, &t[c]);
    problem.SetParameterLowerBound(&t[c], 0, pb.min_n[c]);
    problem.SetParameterUpperBound(&t[c], 0, pb.max_n[c]);
  }
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  so.max_num_iterations = options.max_iterations;
  so.function_tolerance = options.function_tolerance;
  so.gradient_tolerance = options.gradient_tolerance;
  so.parameter_tolerance = options.parameter_tolerance;
  so.num_threads = options.num_threads;
  so.logging_type = ceres::SILENT;
  // The problem is linear in the tensions: a huge initial trust region makes the
  // first Levenberg-Marquardt steps (nearly) Gauss-Newton steps.
  so.initial_trust_region_radius = 1e12;
  ceres::Solver::Summary cs;
  ceres::Solve(so, &problem, &cs);
  sum->ceres_report = cs.BriefReport();
  sum->ceres_iterations = static_cast<int>(cs.iterations.size());
  sum->max_imbalance_after_ceres_n = MaxImbalance(s, lc, pb.enforce_node, t);

  // Exact projection: min sum ((dN_c)/Nt_c)^2 over cables not at a bound such that the
  // enforced equilibrium holds: dN = W B^T y with (B W B^T) y = -r, W = diag(Nt^2).
  std::vector<int> row_of(s.nodes.size(), -1);
  int nrows = 0;
  for (size_t i = 0; i < s.nodes.size(); ++i)
    if (pb.enforce_node[i]) row_of[i] = 3 * nrows++;
  const int n = 3 * nrows;
  std::vector<bool> frozen(nc, false);
  auto at_bound = [&](size_t c) {
    const double tol = 1e-9 * pb.target_n[c];
    return t[c] <= pb.min_n[c] + tol || t[c] >= pb.max_n[c] - tol;
  };
  for (size_t c = 0; c < nc; ++c) frozen[c] = at_bound(c);
  bool ok = false;
  for (int round = 0; round < options.projection_rounds; ++round) {
    // Residual of the enforced equations.
    Eigen::VectorXd r = Eigen::VectorXd::Zero(n);
    for (size_t i = 0; i < s.nodes.size(); ++i) {
      if (row_of[i] < 0) continue;
      Vec3 f = s.loads_n[i];
      for (const auto& in : inc[i]) f += t[in.cable] * in.direction;
      r.segment<3>(row_of[i]) = f;
    }
    // Assemble B W B^T (lower triangle) over the free cables.
    std::vector<std::map<int, double>> cols(n);
    std::vector<std::array<int, 2>> ends(nc);
    std::vector<std::array<Vec3, 2>> dirs(nc);
    for (size_t c = 0; c < nc; ++c) ends[c] = {-1, -1};
    for (size_t i = 0; i < s.nodes.size(); ++i) {
      if (row_of[i] < 0) continue;
      for (const auto& in : inc[i]) {
        auto& e = ends[in.cable];
        const int slot = e[0] < 0 ? 0 : 1;
        e[slot] = static_cast<int>(i);
        dirs[in.cable][slot] = in.direction;
      }
    }
    for (int d = 0; d < n; ++d) cols[d][d] += 0.0;
    for (size_t c = 0; c < nc; ++c) {
      if (frozen[c]) continue;
      const double w = pb.target_n[c] * pb.target_n[c];
      for (int a = 0; a < 2; ++a)
        for (int b = 0; b < 2; ++b) {
          if (ends[c][a] < 0 || ends[c][b] < 0) continue;
          for (int p = 0; p < 3; ++p)
            for (int q = 0; q < 3; ++q) {
              const int row = row_of[ends[c][a]] + p, col = row_of[ends[c][b]] + q;
              if (row >= col) cols[col][row] += w * dirs[c][a][p] * dirs[c][b][q];
            }
        }
    }
    std::vector<int> cp(n + 1, 0), ri;
    std::vector<double> vals;
    for (int c = 0; c < n; ++c) {
      for (const auto& [row, v] : cols[c]) {
        ri.push_back(row);
        vals.push_back(v);
      }
      cp[c + 1] = static_cast<int>(ri.size());
    }
    linalg::SparseCholesky chol;
    chol.Analyze(n, cp, ri);
    if (!chol.Factorize(vals)) {
      sum->message = "projection: equilibrium equations are rank deficient on the free cables";
      break;
    }
    Eigen::VectorXd y(n);
    Eigen::VectorXd rhs = -r;
    chol.Solve(rhs.data(), y.data());
    bool violated = false;
    for (size_t c = 0; c < nc; ++c) {
      if (frozen[c]) continue;
      const double w = pb.target_n[c] * pb.target_n[c];
      double dn = 0;
      for (int a = 0; a < 2; ++a)
        if (ends[c][a] >= 0) dn += w * dirs[c][a].dot(y.segment<3>(row_of[ends[c][a]]));
      t[c] += dn;
      if (t[c] < pb.min_n[c] || t[c] > pb.max_n[c]) {
        t[c] = std::clamp(t[c], pb.min_n[c], pb.max_n[c]);
        frozen[c] = true;
        violated = true;
      }
    }
    if (!violated) {
      ok = true;
      // Iterative refinement: repeat the projection until round-off.
      if (MaxImbalance(s, lc, pb.enforce_node, t) <= options.imbalance_tolerance_n) break;
    }
  }
  sum->max_imbalance_n = MaxImbalance(s, lc, pb.enforce_node, t);
  sum->at_lower_bound = sum->at_upper_bound = 0;
  for (size_t c = 0; c < nc; ++c) {
    if (t[c] <= pb.min_n[c] + 1e-9 * pb.target_n[c]) sum->at_lower_bound++;
    if (t[c] >= pb.max_n[c] - 1e-9 * pb.target_n[c]) sum->at_upper_bound++;
  }
  sum->converged = ok && cs.termination_type != ceres::FAILURE;
  if (sum->message.empty()) sum->message = ok ? "equilibrium exact on the free cables" : "active set did not settle";
  sum->time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return t;
}

}  // namespace fastcal::fem
