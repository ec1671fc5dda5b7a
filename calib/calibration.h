// Virtual calibration of one standard paraboloid (paper sections 3.5-3.7): the
// actuator strokes that put the net's nodes on the target surface (the paraboloid in
// the illuminated aperture, the base sphere elsewhere) under the fixed unstressed
// lengths, at a uniform temperature, with the deformation-safety limits.
//
// Method: Newton on the coupled sparse system in (u, s) (calib/coupled_system.h) -- nodal
// equilibrium R(u, s) = 0 and one condition per actuator: the node's shape error g_i = 0 (tracking), or, for a
// released node, its down-cable tension, its stroke, or the stress of one of its main
// cables held at the violated limit --
// solved by inexact Newton-Krylov: GMRES on the coupled system, preconditioned by a
// factorisation of an earlier Jacobian -- the reduced preconditioner
// (calib/reduced_preconditioner.h: a Cholesky factor with the tangent's sparsity), or
// the UMFPACK LU of the whole coupled Jacobian where that does not apply (a held main
// cable) -- with its symbolic analysis once; the numeric factor is refreshed only when
// GMRES does not converge in max_krylov_iterations, so a warm start usually needs no
// factorisation at all. No dense sensitivity matrix is formed. The released set is
// found by an active-set iteration that terminates (bounded rounds; a node that
// changes status too often is kept released). A main cable above the allowable
// stress releases one of its end nodes -- the tracking one farther from the paraboloid
// axis (the rim side) -- whose condition becomes "this cable's stress = allowable". An
// independent forward solve with only the final strokes, from the calibrated state
// with its own factorisation (Verify), verifies the result.
//
// A calibrator owns solver workspaces: use one per thread.
//
// Determinism: for given inputs and warm start, a fresh (or Reset()) calibrator gives
// bit-identical results. With keep_factorization_between_calls (the default) the kept
// preconditioner, and the verification solver's kept factor, depend on earlier
// calls, so results depend on the call history at round-off level (strokes ~1e-12 m):
// bit-identical for the same call sequence on one calibrator. A database build should
// calibrate fixed chains, each on its own calibrator from a fresh or Reset() state, so
// that its output does not depend on the number of threads. BLAS must run with a fixed
// thread count (OPENBLAS_NUM_THREADS=1: UMFPACK's dense kernels round differently with
// more threads, ~1e-10 m in the strokes).
#pragma once

#include "calib/coupled_system.h"
#include "calib/target_surface.h"
#include "fem/equilibrium.h"
#include "models/reflector_model.h"

#include <Eigen/Core>

#include <memory>
#include <string>
#include <vector>

namespace fastcal::calib {

struct CalibrationOptions {
  double shape_tolerance_m = 1e-7;  // every tracking node within this of its target
  double force_tolerance_n = 1e-6;  // largest equilibrium residual, or ...
  double step_tolerance_m = 1e-11;  // ... a stalled residual after a step this small
  int max_newton_iterations = 40;   // per active-set round
  int max_active_set_rounds = 30;
  int max_status_changes = 3;         // a node that changes status this often stays released
  double shape_weight_n_per_m = 1e5;  // scales shape rows in the Newton merit function
  double max_stroke_step_m = 0.25;    // largest stroke change of one Newton step
  double cold_start_step = 0.25;      // first continuation step from the base state (0, 1]
  int max_continuation_halvings = 6;  // of the continuation step before giving up
  double limit_tolerance_n = 1e-3;    // tension-limit violations smaller than this are ignored
  bool verify = true;                 // independent forward solve with the final strokes
  // Linear solves of the Newton steps (inexact Newton-Krylov): GMRES on the coupled
  // system preconditioned by the LU factorisation of an earlier Jacobian; the Jacobian
  // is refactorised only when GMRES does not reach its tolerance in
  // max_krylov_iterations. false: factorise at every Newton iteration.
  bool reuse_factorization = true;
  // Keep that factorisation from one Calibrate() call to the next (a neighbour's
  // Jacobian is a good preconditioner). Results then depend on the call history at
  // round-off level (strokes ~1e-10 m), but are bit-identical for the same sequence of
  // calls on a fresh (or Reset()) calibrator. false: each call starts without a factor.
  bool keep_factorization_between_calls = true;
  // The kept preconditioner: the reduced one (calib/reduced_preconditioner.h: a
  // Cholesky factor with the tangent's sparsity) when it applies -- every held main
  // cable's end is moved by its stroke mostly along the held direction, and GMRES
  // converges with it after a fresh factorisation -- else the LU of the whole coupled
  // Jacobian. false: always the LU.
  bool reduced_preconditioner = true;
  int max_krylov_iterations = 30;
  // A GMRES solve that converges but needs more than this many iterations marks the
  // kept factor as stale: the next Newton iteration refactorises. 0: never.
  int krylov_refactor_iterations = 10;
  // GMRES relative tolerance: Eisenstat-Walker (choice 2), at most this, and never
  // tighter than needed for a linearised residual of 0.1 force_tolerance_n.
  double max_krylov_forcing = 1e-3;
  // Warm starts: add the change of the geometric strokes S_G between the neighbour's
  // paraboloid and this one to its strokes (and move its nodes radially by as much).
  bool geometric_predictor = true;
  // Newton gives up (and the continuation halves its step) after this many
  // consecutive iterations whose line search only found a tiny step (< 1e-2) that
  // lowers the merit by less than 1 %.
  int max_stalled_iterations = 2;
  // Experiment (error study, docs/error-study.md section 3): decide each node's aperture
  // membership from its current direction instead of its base direction, which makes
  // the target continuous across the aperture edge. Not used by the database build.
  bool aperture_from_current_direction = false;
  // The verification solver's options (its inner CG reuses its own factorisation
  // across calls, refactorising after max_cg_iterations). min_iterations = 1: the
  // verification starts from the calibrated state and takes at least one Newton step.
  fem::EquilibriumOptions verification;
  CalibrationOptions() {
    verification.max_cg_iterations = 60;
    verification.min_iterations = 1;
  }
  bool Check(std::string* why) const;
};

struct ReleasedNode {
  int node = 0;
  NodeStatus limit = NodeStatus::kTracking;
  double limit_value = 0;  // N for tension limits, m for stroke limits, Pa for the main-cable stress
  double shape_error_m = 0;
  int cable = -1;        // kMaxMainStress: the structure's index of the main cable held
  bool follows = false;  // kMaxMainStress: follows the cable's other end (equal shape errors)
};

struct CalibrationReport {
  bool converged = false;
  std::string message;
  int iterations = 0;  // Newton iterations, all rounds
  int active_set_rounds = 0;
  int factorizations = 0;
  int lu_factorizations = 0;  // of them, LU factorisations of the whole coupled Jacobian
  int krylov_iterations = 0;  // preconditioned Krylov iterations on the coupled system
  int aperture_nodes = 0;
  double shape_rms_m = 0;           // over all aperture nodes
  double shape_rms_tracking_m = 0;  // over the aperture nodes that track
  double max_shape_error_m = 0;     // largest |g| over tracking nodes (aperture and sphere)
  double max_shape_error_released_m = 0;
  double equilibrium_residual_n = 0;
  std::vector<ReleasedNode> released;
  double min_down_tension_n = 0, max_down_tension_n = 0;
  double min_main_stress_pa = 0, max_main_stress_pa = 0;
  double min_stroke_m = 0, max_stroke_m = 0;
  int slack_cables = 0;
  bool safe = false;                    // every limit holds
  std::vector<std::string> violations;  // what does not (main-cable stress, ...)
  double verification_max_diff_m = -1;  // forward re-solve vs calibrated shape; -1: not run
  int verification_iterations = 0;      // Newton iterations of the forward re-solve
  int verification_factorizations = 0;  // its Cholesky factorisations
  double verification_time_s = 0;       // its wall time (included in time_s)
  double time_s = 0;
  std::string BriefReport() const;
};

struct CalibrationResult {
  Vec3 axis = Vec3::Zero();  // the calibrated paraboloid's axis
  double temperature_c = 0;
  Eigen::VectorXd strokes_m;
  fem::State state;
  std::vector<NodeStatus> status;
  // Per actuator: the main cable (structure index) of a kMaxMainStress node, else -1;
  // stress_follows: 1 if the node follows that cable's other end (equal shape errors),
  // 0 if it holds the cable at the allowable stress. A warm start without them (a
  // status read back from a database) starts its kMaxMainStress nodes tracking.
  std::vector<int> stress_cable;
  std::vector<char> stress_follows;
  CalibrationReport report;
};

class VirtualCalibrator {
 public:
  // `model` must outlive the calibrator.
  explicit VirtualCalibrator(const models::ReflectorModel& model, const CalibrationOptions& options = {});
  ~VirtualCalibrator();

  // Calibrates the paraboloid with the given axis at temperature_c. `warm`, if given,
  // is a solved neighbour (strokes, state and released set) to start from; otherwise
  // the start is the base state. The solve follows a continuation path from the
  // start (target and temperature blended, adaptive steps), running the active set at
  // every point. Never throws for a failed solve: the
  // report says converged = false and why.
  CalibrationResult Calibrate(const Vec3& axis, double temperature_c, const CalibrationResult* warm = nullptr);

  // The independent verification of a result (run by Calibrate when options().verify):
  // the forward equilibrium under res->strokes_m alone at res->temperature_c, solved by
  // the calibrator's own fem::EquilibriumSolver (CHOLMOD factor of the tangent, kept
  // between calls; never the inverse solve's coupled LU), starting from res->state and
  // taking at least verification.min_iterations Newton steps. Fills the report's
  // verification fields; true if it converged and no node of the forward solution is
  // more than kVerificationToleranceM from res->state (else the report's message says
  // why). Strokes that do not hold res->state in equilibrium (a wrong calibration, or
  // a state that is not the strokes' equilibrium) fail it. Throws
  // std::invalid_argument if the sizes do not match the model.
  bool Verify(CalibrationResult* res);
  static constexpr double kVerificationToleranceM = 1e-6;

  // The forward equilibrium under strokes_m at temperature_c from the base state, by
  // the verification solver (its kept factor changes with it: part of the call
  // history, as a Calibrate call). For the state of a warm start known only by its
  // strokes. Throws std::invalid_argument if the size does not match the model.
  // from_state: Newton from *state (a prediction of the equilibrium, sized to the model's
  // free dofs) instead of the base state.
  fem::EquilibriumSummary ForwardSolve(const Eigen::VectorXd& strokes_m, double temperature_c, fem::State* state, bool from_state = false);

  const models::ReflectorModel& model() const { return model_; }
  const CalibrationOptions& options() const { return options_; }

  // Forgets everything kept from earlier calls (the coupled factorisation and the
  // verification solver's factorisation): the next call gives bit-identically what
  // it gives on a freshly constructed calibrator. prepare_verifier = false: the
  // verification solver is left without a factor (its next solve factorises at its own
  // start) instead of factorised at the base state as on construction: as reproducible
  // (the next calls give the same bits after any history), but not the bits of a fresh
  // calibrator; cheaper where the next forward solve does not start near the base state.
  void Reset(bool prepare_verifier = true);

 private:
  struct Workspace;
  bool Newton(const BlendedTarget& target, double temperature_c, ActiveSet* set, Eigen::VectorXd* u, Eigen::VectorXd* s,
              CalibrationReport* report);
  // Active-set rounds at one continuation point; false if Newton fails.
  bool SolveActiveSet(const BlendedTarget& target, double temperature_c, ActiveSet* set, Eigen::VectorXd* u, Eigen::VectorXd* s,
                      CalibrationReport* report);
  const models::ReflectorModel& model_;
  CalibrationOptions options_;
  std::unique_ptr<Workspace> ws_;
};

}  // namespace fastcal::calib
