// Model updating from site measurements (paper sections 3.5 and 3.8; issue 7;
// docs/digital-twin.md): estimate parameters of the FE model from the measured shapes
// of calibrated states (known strokes, known temperature) by nonlinear least squares
// (Ceres), with analytic Jacobians from the FE sensitivity.
//
// Parameters p (all relative to the nominal model):
//   c_j   down-cable unstressed-length corrections [m] of the chosen actuators,
//         regularised toward zero (prior N(0, down_prior_sigma^2));
//   theta global scale of every cable's EA (the steel modulus E/E_nominal), prior
//         N(1, modulus_prior_sigma^2);
//   t     offset of the measurement frame [m] (3, no prior).
// Residuals, per state k and node i (radial, the direction the shape error is measured in):
//   r_ki = r_i . (x_i(p; s_k, T_k) + t - y_ki) / sigma_k,
// r_i the node's base-state radial unit vector, x_i the FE equilibrium position, y_ki
// the (averaged) measurement, sigma_k its noise per coordinate.
// Sensitivity: at equilibrium R(u, p) = 0, so du/dp = -K^-1 dR/dp with K the
// equilibrium tangent (one CHOLMOD factorisation per state and Jacobian evaluation,
// one solve per parameter). dR/dc_j is the change of the down cable's end forces with
// its unstressed length, dR/dtheta the cable forces / theta.
//
// What is not identifiable (and so not estimated):
//   - an actuator's zero offset o_j and its down cable's length: both move the cable's
//     end along (nearly) the same line; c_j estimates c_j = dL_j + o_j (e_j . a_j),
//     e_j the cable direction, a_j the actuator axis (exact for radial actuators).
//   - per-main-cable corrections from radial shapes: every single state has one radial
//     residual per node and one down-cable correction per node, so the c_j alone can
//     reproduce any measured shape of one state exactly; the 6525 main-cable lengths
//     (and theta) act only through the difference between states (changes of tension
//     and geometry), a second-order effect. The twin's main-cable errors therefore end
//     up in the c_j (as the equivalent radial error at the base sphere).
//   - a rotation of the measurement frame about the sphere centre does not change a
//     radial distance (nor, to first order, a shape error).
#pragma once

#include "linalg/sparse_cholesky.h"
#include "models/reflector_model.h"
#include "twin/site_calibration.h"
#include "twin/twin.h"

#include <ceres/ceres.h>
#include <Eigen/Core>

#include <memory>
#include <string>
#include <vector>

namespace fastcal::twin {

// One measured calibrated state.
struct ObservedState {
  std::string label;
  Eigen::VectorXd strokes_m;  // commanded strokes
  double temperature_c = 20;
  std::vector<Vec3> measured_m;  // one (averaged) measurement of every node (only `nodes` are used)
  std::vector<int> nodes;        // the measured targets (empty: every node), e.g. the aperture
  double sigma_m = 1e-3;         // its noise per coordinate
  std::vector<double> weights;   // per node row, in (0, 1] (empty: 1): the robust loss's weights
};

// The observation of a site calibration's last (averaged) measurement: its strokes,
// measurement and MeasurementSigma(twin, repeats) (repeats: the options' that ran it).
ObservedState ObservationOf(const std::string& label, const SiteCalibrationResult& result, double temperature_c, const TwinConfig& twin,
                            int repeats);

struct ModelUpdateOptions {
  std::vector<int> down_cables;           // actuators whose correction c_j is estimated (empty: all)
  bool estimate_modulus = true;           // theta
  bool estimate_reference_offset = true;  // t
  double down_prior_sigma_m = 0.0115;     // sigma of a c_j (uniform +-20 mm has 11.5 mm)
  double modulus_prior_sigma = 0.05;      // of theta
  int max_iterations = 10;                // Ceres iterations
  int num_threads = 1;                    // states evaluated in parallel
  double function_tolerance = 1e-8;
  // Linear solver: dense QR up to this many parameters, CGNR (Jacobi) above.
  int dense_max_parameters = 400;
  bool compute_covariance = false;      // standard deviations (dense SVD: small problems only)
  fem::EquilibriumOptions equilibrium;  // the forward solves
  bool Check(std::string* why) const;
};

struct ModelUpdateSummary {
  bool converged = false;  // Ceres reached a tolerance
  bool usable = false;     // the estimate may be used (also at the iteration limit)
  std::string message;
  std::string ceres_report;  // Ceres' BriefReport
  int iterations = 0;
  int jacobian_evaluations = 0, residual_evaluations = 0;
  double initial_cost = 0, final_cost = 0;
  std::vector<double> initial_rms_m, final_rms_m;  // radial residual RMS per state (sigma-free)
  double time_s = 0;
  std::string BriefReport() const;
};

struct ModelUpdateResult {
  std::vector<int> down_cables;         // the estimated ones
  Eigen::VectorXd down_length_m;        // c_j per actuator (0 where not estimated)
  Eigen::VectorXd down_length_sigma_m;  // standard deviations (empty unless computed)
  double ea_scale = 1, ea_scale_sigma = 0;
  Vec3 reference_offset_m = Vec3::Zero(), reference_offset_sigma_m = Vec3::Zero();
  ModelUpdateSummary summary;
  // Per state: the measured node rows and their residuals at the estimate in sigma units
  // (r_ki without any robust weight).
  std::vector<std::vector<int>> residual_nodes;
  std::vector<Eigen::VectorXd> normalized_residuals;
  // The estimate as deviations of the nominal model (ApplyDeviations gives the updated model).
  NetDeviations AsDeviations(const models::ReflectorModel& nominal) const;
};

// Runs the update. Throws std::invalid_argument on bad options or inputs (sizes,
// actuator ids); a Ceres failure is reported in the summary (converged = false).
ModelUpdateResult UpdateModel(const models::ReflectorModel& nominal, const std::vector<ObservedState>& states,
                              const ModelUpdateOptions& options);

// The update with Huber's robust loss by iteratively reweighted least squares: after
// each UpdateModel, a residual r (sigma units) beyond huber_k gets weight huber_k / |r|
// (the Huber loss's IRLS weight), and the update runs again, for at most `rounds` runs
// or until the weights no longer change (relative 1e-3). The outliers are the rows of
// the last weights below 1. Throws std::invalid_argument for huber_k <= 0 or rounds < 1.
struct RobustModelUpdate {
  struct Outlier {
    int state, node;            // index into the states, node row
    double residual_sigma = 0;  // at the estimate before the last reweighting
    double weight = 1;
  };
  ModelUpdateResult result;
  std::vector<Outlier> outliers;
  int rounds = 0;
};
RobustModelUpdate RobustUpdateModel(const models::ReflectorModel& nominal, std::vector<ObservedState> states,
                                    const ModelUpdateOptions& options, double huber_k = 3.0, int rounds = 3);

// The twin's truth in the update's parameters: c_j = dL_j + o_j (e_j . a_j) at the
// twin's rest state (per actuator), and the mean EA scale of all cables.
Eigen::VectorXd EffectiveDownLengthTruth(Twin* twin);

// The Ceres cost of one observed state (residuals r_ki above, one per measured node). Parameter
// blocks, in this order: c (size k = down_cables.size(), if k > 0), theta (1, if
// with_modulus), t (3, if with_offset). Evaluate() solves the equilibrium (warm-started
// from its previous solution) and returns false if that fails.
class StateShapeCost : public ceres::CostFunction {
 public:
  StateShapeCost(const models::ReflectorModel& nominal, ObservedState state, std::vector<int> down_cables, bool with_modulus,
                 bool with_offset, const fem::EquilibriumOptions& equilibrium = {});
  ~StateShapeCost() override;
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override;
  const std::vector<int>& measured_nodes() const { return rows_; }
  // Radial residual RMS [m] (without sigma) at the last evaluation.
  double last_rms_m() const { return last_rms_m_; }

 private:
  void SetParameters(double const* const* parameters) const;
  const models::ReflectorModel& nominal_;
  ObservedState obs_;
  std::vector<int> down_;
  std::vector<int> rows_;  // the measured nodes
  std::vector<double> w_;  // sqrt of their weights
  bool with_modulus_, with_offset_;
  std::vector<Vec3> radial_;
  fem::LoadCase lc_;
  std::unique_ptr<fem::Structure> structure_;  // the nominal structure, parameters applied
  std::unique_ptr<fem::EquilibriumSolver> solver_;
  mutable fem::State state_;
  mutable std::unique_ptr<linalg::SparseCholesky> cholesky_;
  mutable double last_rms_m_ = 0;
};

}  // namespace fastcal::twin
