// Nonlinear static equilibrium of a Structure: Newton-Raphson on R(u) = 0 with the
// consistent tangent, a backtracking line search on the total potential energy,
// sparse Cholesky (CHOLMOD) with the symbolic analysis done once per solver, and
// load stepping (continuation from the state's own load case to the target) when a
// direct Newton solve fails. Bounded work: it never hangs; failure is reported.
// A solver object keeps its factorisation between solves: use one per thread.
//
// Newton-Krylov: each Newton system is solved by CG preconditioned with the kept
// factor (a single-precision copy of it, fem/rounded_factor.h). Cables that go slack
// (or taut again) change the tangent by a large local rank-1 term (EA/L0') e e^T each;
// the kept factor is kept in step with them by rank-1 downdates/updates along the
// elimination tree (~1/500 of a factorisation per cable here), so CG keeps
// converging in a few iterations without refactorising. A solve starts from the
// linear prediction at the state's own load case (one solve with the kept factor),
// which for stroke changes already has (nearly) the final set of slack cables.
#pragma once

#include "fem/assembler.h"
#include "fem/structure.h"
#include "linalg/rounded_factor.h"
#include "linalg/sparse_cholesky.h"

#include <string>
#include <vector>

namespace fastcal::fem {

struct EquilibriumOptions {
  // Converged when the largest residual component is at most this [N] ...
  double force_tolerance_n = 1e-6;
  // ... or when the residual has stopped falling and the last Newton step moved no
  // DOF by more than this [m] (round-off floor of a stiff structure).
  double step_tolerance_m = 1e-11;
  // Newton iterations per load step.
  int max_iterations = 40;
  // Newton steps taken before the convergence tests apply (0: a state that already
  // satisfies them is returned unchanged). A verification from a given state uses 1:
  // its first step, solved with this solver's own factor, measures how far that state
  // is from the equilibrium.
  int min_iterations = 0;
  // Halvings of the load increment before the solve gives up.
  int max_step_halvings = 8;
  // Backtracking steps of the line search.
  int max_line_search_steps = 30;
  // Keep the last numeric factorisation and use it as the preconditioner of a
  // conjugate-gradient solve of each Newton system (Newton-Krylov); refactorise only
  // when CG needs more than max_cg_iterations. false: factorise at every iteration.
  bool reuse_factorization = true;
  int max_cg_iterations = 12;
  // Tightest relative residual of the inner CG solve (the tolerance is adapted to the
  // outer convergence, Eisenstat-Walker, between cg_loosest_relative_tolerance and this).
  double cg_relative_tolerance = 1e-8;
  double cg_loosest_relative_tolerance = 1e-2;
  // Keep the kept factor in step with the cables that go slack or taut again: a cable
  // whose material stiffness (EA/L0') e e^T is in the factor but that is slack at the
  // current iterate is downdated out of it, a taut one missing from it is updated in
  // (CHOLMOD low-rank modification), so that CG keeps converging in a few iterations.
  // More than max_factor_modifications changes at once: refactorise instead.
  bool modify_factor = true;
  int max_factor_modifications = 150;
  // Start Newton from the linear prediction u + du, K(from, u) du = -(R(from, u) +
  // dR/dt) with t the load parameter of Blend(from, target, t) (derivative by a
  // forward difference of step predictor_step), when it lowers the energy under the
  // target.
  bool linear_predictor = true;
  double predictor_step = 1e-6;
  // The sparse Cholesky factorisation (ordering, supernodal, threading). Nested
  // dissection (CHOLMOD's NESDIS) by default: on the FAST tangent it needs 14-19 %
  // fewer flops and 6-8 % fewer factor entries than AMD (fixed ear plates: 49 vs 58
  // MFlop, ring girder: 59 vs 72), for an analysis of ~15 ms instead of ~7, once per solver.
  linalg::SparseCholeskyOptions cholesky = NestedDissection();
  static linalg::SparseCholeskyOptions NestedDissection() {
    linalg::SparseCholeskyOptions o;
    o.ordering = linalg::SparseCholeskyOptions::Ordering::kNesdis;
    return o;
  }
  bool Check(std::string* why) const;
};

struct EquilibriumSummary {
  bool converged = false;
  std::string message;  // why it stopped
  int iterations = 0;   // Newton iterations, all load steps together
  int load_steps = 0;   // 1 for a direct solve
  int factorizations = 0;
  int regularized_factorizations = 0;  // tangent not positive definite: a diagonal shift was used
  int cg_iterations = 0;               // inner preconditioned CG iterations
  int factor_modifications = 0;        // rank-1 updates/downdates of the kept factor
  bool predictor_used = false;         // Newton started from the linear prediction
  double initial_residual_n = 0;       // max-norm
  double final_residual_n = 0;         // max-norm
  double last_step_m = 0;              // max-norm of the last Newton step
  int slack_cables = 0;
  double time_s = 0;
  std::string BriefReport() const;
};

class EquilibriumSolver {
 public:
  // Analyses the tangent pattern once. `structure` must be finalized and outlive the solver.
  EquilibriumSolver(const Structure& structure, const EquilibriumOptions& options = {});

  // Solves for equilibrium under `target`, starting from `state` (displacements) which
  // is in equilibrium under `from` (used for load stepping; pass the same case as
  // target for a plain warm start). On success `state` holds the solution; on failure
  // it holds the last converged intermediate state and the summary says why.
  EquilibriumSummary Solve(const LoadCase& from, const LoadCase& target, State* state);

  // Factorises the tangent at (lc, state) now, so that later solves near it need no
  // factorisation (used to warm a solver at the base state); with a simplicial
  // analysis (and reuse and modify_factor) it also converts the factor to the LDL'
  // form that CHOLMOD's low-rank modifications work on. The next Solve, if it starts from this very state and load
  // case, reuses this evaluation (residual and tangent). Returns false if the tangent
  // is not positive definite.
  bool Prepare(const LoadCase& lc, const State& state);

  // Forgets the kept factorisation (and a Prepare's evaluation; the symbolic analysis
  // stays): the next solve factorises the tangent at its first Newton iteration. What a
  // solve gives after DropFactor does not depend on the solver's earlier calls.
  void DropFactor();

  const Assembler& assembler() const { return assembler_; }
  const Structure& structure() const { return structure_; }

 private:
  // Energy, residual and slack-cable count at a state whose tangent is in tangent_
  // (and slack flags in cable_slack_).
  struct Evaluation {
    double energy = 0;
    Eigen::VectorXd residual;
    int slack_cables = 0;
  };
  // Newton from *u; `start`, if given, is the evaluation at *u (tangent_ holds its tangent).
  bool Newton(const LoadCase& lc, Eigen::VectorXd* u, EquilibriumSummary* summary, const Evaluation* start = nullptr);
  // Replaces *u by the linear prediction toward `target` if that lowers the energy;
  // then returns true and fills *at_prediction.
  // `prepared`: tangent_, cable_slack_ and prepared_residual_ are still those of the
  // last Prepare (at prepared_case_, prepared_u_), reused if that is (from, *u).
  bool Predict(const LoadCase& from, const LoadCase& target, Eigen::VectorXd* u, EquilibriumSummary* summary, Evaluation* at_prediction,
               bool prepared);
  // x = tangent_^-1 b, tangent_ evaluated at (lc, u): CG preconditioned by the kept
  // factor (brought in step with the slack cables) or a new factorisation. False if
  // the tangent could not be factorised.
  // CG stops at a relative residual |b - K x|_2 <= tolerance |b|_2 or an absolute
  // |b - K x|_max <= max_norm_tolerance [N] (the part of the next Newton residual that
  // the linear solve leaves, against the force tolerance).
  bool SolveTangent(const LoadCase& lc, const Eigen::VectorXd& u, const Eigen::VectorXd& b, Eigen::VectorXd* x, double tolerance,
                    double max_norm_tolerance, EquilibriumSummary* summary);
  // Factorises tangent_ (with a diagonal shift if needed), evaluated at (lc, u); false if impossible.
  bool FactorizeTangent(const LoadCase& lc, const Eigen::VectorXd& u, EquilibriumSummary* summary);
  // Updates/downdates the factor for the cables whose slack state (cable_slack_) differs
  // from the factor's. False if that needs too many changes or fails (refactorise).
  bool SyncFactor(const LoadCase& lc, const Eigen::VectorXd& u, EquilibriumSummary* summary);
  // sqrt(EA/L0') e of a cable at (lc, u), e the unit vector from end a to end b.
  Vec3 CableMaterialVector(const LoadCase& lc, const Eigen::VectorXd& u, int cable) const;
  linalg::SparseColumn CableColumn(int cable, const Vec3& w) const;
  // Preconditioned CG on tangent_ x = b with the current factor; false if it did not converge.
  // At most max_iterations (<= 0: options_.max_cg_iterations).
  bool PreconditionedCg(const Eigen::VectorXd& b, Eigen::VectorXd* x, double tolerance, double max_norm_tolerance,
                        EquilibriumSummary* summary, int max_iterations = 0);
  // CG iterations tried with a factor of the very tangent it solves before the exact solve.
  static constexpr int kFreshFactorCgIterations = 3;
  void TangentTimes(const Eigen::VectorXd& x, Eigen::VectorXd* y) const;
  // z = M^-1 r with the kept factor M (its single-precision copy if there is one).
  void Precondition(const Eigen::VectorXd& r, Eigen::VectorXd* z) const;
  bool have_factor_ = false;
  const Structure& structure_;
  EquilibriumOptions options_;
  Assembler assembler_;
  linalg::SparseCholesky cholesky_;
  // The preconditioner of the CG solves: a single-precision copy of the factor, which
  // also takes the low-rank modifications (the CHOLMOD factor then stays as factorised).
  // Not used (use_rounded_ false) with a simplicial analysis: CHOLMOD's factor is then
  // modified and solved with.
  linalg::RoundedFactor rounded_;
  bool use_rounded_ = false;
  bool factor_shifted_ = false;            // the last factorisation needed a diagonal shift
  Assembler::ElementTangent tangent_;      // at the current iterate
  std::vector<double> tangent_values_;     // its assembled values, for a factorisation
  std::vector<std::uint8_t> cable_slack_;  // per cable, at the state of tangent_
  // Per cable: whether the factor holds its material stiffness, and with which vector.
  std::vector<std::uint8_t> factor_has_cable_;
  std::vector<Vec3> factor_cable_w_;
  // The evaluation of the last Prepare; valid while tangent_is_prepared_.
  bool tangent_is_prepared_ = false;
  LoadCase prepared_case_;
  Eigen::VectorXd prepared_u_, prepared_residual_;
};

// Same temperature and the same anchor positions, exactly.
bool SameLoadCase(const LoadCase& a, const LoadCase& b);

// Interpolated load case: from + t (to - from), t in [0, 1].
LoadCase Blend(const LoadCase& from, const LoadCase& to, double t);

// Every cable's response at a state (for reports and results files).
std::vector<CableResponse> CableResponses(const Structure& s, const LoadCase& lc, const State& state);

}  // namespace fastcal::fem
