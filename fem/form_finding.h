// Form-finding of a prestressed cable net at a prescribed geometry: the cable
// tensions N that put every enforced node in equilibrium with its loads at its
// reference position, as close as possible to a design tension and within bounds.
//
//   minimise   sum_c w_c^2 ((N_c - Nt_c) / Nt_c)^2
//   subject to sum_{c at i} N_c e_ci + f_i = 0   for every enforced node i,
//              N_min_c <= N_c <= N_max_c,
//
// with e_ci the unit vector from node i along cable c. Ceres Solver solves it as a
// bounded nonlinear least-squares problem (equilibrium as heavily weighted
// residuals); an exact projection onto the equilibrium manifold on the cables not
// at a bound then makes the equilibrium hold to round-off. The geometry is the
// structure's reference geometry with the anchors of `lc` (u = 0).
#pragma once

#include "fem/structure.h"

#include <ceres/ceres.h>

#include <string>
#include <vector>

namespace fastcal::fem {

struct FormFindingOptions {
  // Force scale of the equilibrium residuals [N]: an imbalance of this size costs as
  // much as a unit relative deviation from the design tension. Small = stiff constraint.
  double equilibrium_scale_n = 1.0;
  int max_iterations = 100;  // Ceres iterations
  double function_tolerance = 1e-14;
  double gradient_tolerance = 1e-14;
  double parameter_tolerance = 1e-14;
  int projection_rounds = 20;           // exact projection / active-set / refinement rounds
  double imbalance_tolerance_n = 1e-8;  // stop refining once the largest nodal imbalance is below this [N]
  int num_threads = 1;
  // False (and why, naming the field and its value) unless the scale is > 0, the
  // iteration and round counts and num_threads are >= 1 and the tolerances are >= 0.
  bool Check(std::string* why) const;
};

struct FormFindingProblem {
  std::vector<double> target_n;    // Nt per cable (> 0) [N]
  std::vector<double> weight;      // w per cable (>= 0; 0: free within its bounds)
  std::vector<double> min_n;       // lower bound [N]
  std::vector<double> max_n;       // upper bound [N]
  std::vector<bool> enforce_node;  // equilibrium enforced at this node
  std::vector<double> initial_n;   // optional starting tensions (default: targets clamped to the bounds)
};

struct FormFindingSummary {
  bool converged = false;
  std::string message;
  std::string ceres_report;  // Ceres' BriefReport
  int ceres_iterations = 0;
  double max_imbalance_after_ceres_n = 0;
  double max_imbalance_n = 0;  // after the exact projection
  int at_lower_bound = 0, at_upper_bound = 0;
  double time_s = 0;
  std::string BriefReport() const;
};

// Returns the tensions (one per cable); fills the summary.
std::vector<double> FindForm(const Structure& s, const LoadCase& lc, const FormFindingProblem& problem, const FormFindingOptions& options,
                             FormFindingSummary* summary);

// The Ceres cost of the equilibrium of one node: 3 residuals
//   r = (sum_k N_k d_k + f) / scale,
// one parameter block of size 1 (the tension N_k) per incident cable, with d_k the
// unit vector from the node along cable k. Analytic Jacobian.
class NodeEquilibriumCost : public ceres::CostFunction {
 public:
  NodeEquilibriumCost(std::vector<Vec3> directions, const Vec3& load_n, double scale_n);
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override;

 private:
  std::vector<Vec3> directions_;
  Vec3 load_n_;
  double scale_n_;
};

// The regularisation of one tension: r = w (N - Nt) / Nt.
class TensionPriorCost : public ceres::SizedCostFunction<1, 1> {
 public:
  TensionPriorCost(double target_n, double weight) : target_n_(target_n), weight_(weight) {}
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override;

 private:
  double target_n_, weight_;
};

// Largest nodal imbalance |sum N e + f| over the enforced nodes [N].
double MaxImbalance(const Structure& s, const LoadCase& lc, const std::vector<bool>& enforce, const std::vector<double>& tension_n);

}  // namespace fastcal::fem
