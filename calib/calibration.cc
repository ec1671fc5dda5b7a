#include "calib/calibration.h"

#include "calib/reduced_preconditioner.h"
#include "fem/elements.h"
#include "linalg/gmres.h"
#include "linalg/sparse_lu.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::calib {

bool CalibrationOptions::Check(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(shape_tolerance_m > 0 && shape_tolerance_m <= 1e-6)) return fail("shape_tolerance_m must be in (0, 1e-6]");
  if (!(force_tolerance_n > 0)) return fail("force_tolerance_n must be > 0");
  if (!(step_tolerance_m > 0)) return fail("step_tolerance_m must be > 0");
  if (max_newton_iterations < 1 || max_active_set_rounds < 1 || max_status_changes < 1) return fail("iteration limits must be >= 1");
  if (!(shape_weight_n_per_m > 0) || !(max_stroke_step_m > 0) || !(limit_tolerance_n >= 0))
    return fail("shape_weight_n_per_m and max_stroke_step_m must be > 0, limit_tolerance_n >= 0");
  if (max_krylov_iterations < 1) return fail("max_krylov_iterations must be >= 1");
  if (max_stalled_iterations < 1) return fail("max_stalled_iterations must be >= 1");
  if (krylov_refactor_iterations < 0) return fail("krylov_refactor_iterations must be >= 0");
  if (!(max_krylov_forcing > 0 && max_krylov_forcing < 1)) return fail("max_krylov_forcing must be in (0, 1)");
  std::string v;
  if (!verification.Check(&v)) return fail("verification: " + v);
  return true;
}

std::string CalibrationReport::BriefReport() const {
  return fmt::format(
      "calibration: {} ({}), {} Newton iterations in {} active-set rounds, shape RMS {:.3g} m "
      "(tracking {:.3g} m, max {:.3g} m), {} released, down tension {:.2f}..{:.2f} kN, main stress "
      "{:.0f}..{:.0f} MPa, strokes {:.4f}..{:.4f} m, {}, verification {:.2g} m, {:.2f} s",
      converged ? "converged" : "FAILED", message, iterations, active_set_rounds, shape_rms_m, shape_rms_tracking_m, max_shape_error_m,
      released.size(), min_down_tension_n * 1e-3, max_down_tension_n * 1e-3, min_main_stress_pa * 1e-6, max_main_stress_pa * 1e-6,
      min_stroke_m, max_stroke_m, safe ? "safe" : "UNSAFE", verification_max_diff_m, time_s);
}

// The coupled system (its Jacobian's pattern and values), its LU preconditioner and
// GMRES, and the verification solver.
struct VirtualCalibrator::Workspace {
  const fem::Structure& s;
  CoupledSystem system;
  int n = 0, m = 0;
  linalg::SparseLU lu;
  ReducedPreconditioner reduced;
  // Which factorisation is the kept preconditioner.
  enum class Kept { kNone, kReduced, kLu } kept = Kept::kNone;
  linalg::Gmres gmres;
  const models::ReflectorModel& model;
  const fem::EquilibriumOptions verifier_options;
  std::unique_ptr<fem::EquilibriumSolver> verifier;

  // Drops the kept preconditioner (keeps the analyses).
  void ClearFactors() {
    lu.Clear();
    reduced.Clear();
    kept = Kept::kNone;
  }
  // The verification solver prepared at the base state, as on construction (its
  // symbolic analysis, which depends only on the pattern, is kept).
  void ResetVerifier() {
    if (!verifier) verifier = std::make_unique<fem::EquilibriumSolver>(s, verifier_options);
    verifier->Prepare(model.BaseLoadCase(), fem::State{});
  }

  Workspace(const models::ReflectorModel& mdl, double shape_weight_n_per_m, const fem::EquilibriumOptions& vo)
      : s(mdl.structure()), system(mdl, shape_weight_n_per_m), reduced(system), model(mdl), verifier_options(vo) {
    n = system.num_dofs();
    m = system.num_actuators();
    ResetVerifier();
  }
};

VirtualCalibrator::VirtualCalibrator(const models::ReflectorModel& model, const CalibrationOptions& options)
    : model_(model), options_(options) {
  std::string why;
  if (!options_.Check(&why)) throw std::invalid_argument("CalibrationOptions: " + why);
  ws_ = std::make_unique<Workspace>(model, options_.shape_weight_n_per_m, options_.verification);
}

void VirtualCalibrator::Reset(bool prepare_verifier) {
  ws_->ClearFactors();
  if (prepare_verifier)
    ws_->ResetVerifier();
  else
    ws_->verifier->DropFactor();
}

VirtualCalibrator::~VirtualCalibrator() = default;

fem::EquilibriumSummary VirtualCalibrator::ForwardSolve(const Eigen::VectorXd& strokes_m, double temperature_c, fem::State* state,
                                                        bool from_state) {
  Workspace& w = *ws_;
  if (strokes_m.size() != w.m)
    throw std::invalid_argument(fmt::format("VirtualCalibrator::ForwardSolve: {} strokes, the model has {}", strokes_m.size(), w.m));
  if (from_state) {
    if (state->u.size() != w.n)
      throw std::invalid_argument(fmt::format("VirtualCalibrator::ForwardSolve: the start has {} displacements, the model {}", state->u.size(), w.n));
    const fem::LoadCase lc = model_.MakeLoadCase(strokes_m, temperature_c);
    return w.verifier->Solve(lc, lc, state);
  }
  *state = fem::State{};
  return w.verifier->Solve(model_.BaseLoadCase(), model_.MakeLoadCase(strokes_m, temperature_c), state);
}

bool VirtualCalibrator::Verify(CalibrationResult* res) {
  Workspace& w = *ws_;
  CalibrationReport& rep = res->report;
  if (res->strokes_m.size() != w.m || res->state.u.size() != w.n)
    throw std::invalid_argument(
        fmt::format("VirtualCalibrator::Verify: the result has {} strokes and {} displacements, the model {} and {}", res->strokes_m.size(),
                    res->state.u.size(), w.m, w.n));
  // The forward problem with only the strokes, from the calibrated state: Newton with
  // the verification solver's own tangent factor (never the coupled LU), at least one
  // step, to equilibrium.
  const fem::LoadCase lc = model_.MakeLoadCase(res->strokes_m, res->temperature_c);
  fem::State fwd = res->state;
  const fem::EquilibriumSummary vs = w.verifier->Solve(lc, lc, &fwd);
  rep.verification_iterations = vs.iterations;
  rep.verification_factorizations = vs.factorizations;
  rep.verification_time_s = vs.time_s;
  rep.verification_max_diff_m = -1;
  if (!vs.converged) {
    rep.message = "independent forward solve did not converge: " + vs.message;
    return false;
  }
  double worst = 0;
  for (int i = 0; i < static_cast<int>(w.s.nodes.size()); ++i)
    worst = std::max(worst, (fwd.Position(w.s, i) - res->state.Position(w.s, i)).norm());
  rep.verification_max_diff_m = worst;
  if (worst > kVerificationToleranceM) {
    rep.message = fmt::format("independent forward solve differs by {:.3g} m", worst);
    return false;
  }
  return true;
}

bool VirtualCalibrator::Newton(const BlendedTarget& target, double temperature_c, ActiveSet* set, Eigen::VectorXd* u_io,
                               Eigen::VectorXd* s_io, CalibrationReport* rep) {
  ActiveSet& as = *set;
  const std::vector<NodeStatus>& status = as.status;
  const auto& cfg = model_.config();
  Workspace& w = *ws_;
  const int n = w.n, m = w.m;
  Eigen::VectorXd& u = *u_io;
  Eigen::VectorXd& s = *s_io;
  Eigen::VectorXd f(n + m), dz(n + m);
  std::vector<double> tension(m, 0.0);
  CoupledSystem& sys = w.system;
  using Norms = CoupledSystem::Norms;
  // F at (uu, ss) (and, if jac, the Jacobian values); the merit |F|^2 and the block
  // maxima. tension: each down cable's tension at that point.
  auto evaluate = [&](const Eigen::VectorXd& uu, const Eigen::VectorXd& ss, bool jac) {
    return sys.Evaluate(target, temperature_c, as, uu, ss, jac, &f, &tension);
  };

  Norms nm = evaluate(u, s, true);
  double last_step = INFINITY, prev_eq = INFINITY, prev_norm = INFINITY;
  int stalled = 0;
  bool refactor_next = false;
  const linalg::LinearOperator apply_j = [&sys](const Eigen::VectorXd& x, Eigen::VectorXd* y) { sys.Multiply(x, y); };
  const linalg::LinearOperator apply_pre = [&w](const Eigen::VectorXd& x, Eigen::VectorXd* y) {
    if (w.kept == Workspace::Kept::kReduced)
      w.reduced.Solve(x, y);
    else
      w.lu.Solve(x, y);
  };
  // A new factorisation of the current Jacobian as the kept preconditioner: the
  // reduced one if allowed and applicable, else (or with lu) the coupled LU.
  auto factorize = [&](bool lu) {
    rep->factorizations++;
    w.kept = Workspace::Kept::kNone;
    if (!lu && options_.reduced_preconditioner && w.reduced.Factorize()) {
      w.kept = Workspace::Kept::kReduced;
      return true;
    }
    w.reduced.Clear();
    rep->lu_factorizations++;
    if (!w.lu.analysed()) w.lu.Analyze(n + m, sys.col_ptr(), sys.row_idx(), sys.values());
    if (!w.lu.Factorize(sys.values())) return false;
    w.kept = Workspace::Kept::kLu;
    return true;
  };
  Eigen::VectorXd rhs(n + m);
  for (int it = 0; it < options_.max_newton_iterations; ++it) {
    const bool shape_ok = nm.shape <= options_.shape_tolerance_m && nm.lim <= options_.limit_tolerance_n;
    const bool eq_ok =
        nm.eq <= options_.force_tolerance_n || (last_step <= options_.step_tolerance_m && nm.eq >= 0.5 * prev_eq && nm.eq < 1e-3);
    rep->equilibrium_residual_n = nm.eq;
    if (shape_ok && eq_ok) return true;
    // Inexact Newton: GMRES to a relative tolerance eta (Eisenstat-Walker choice 2,
    // capped), no tighter than a linearised residual of 0.1 force_tolerance_n.
    const double fnorm = std::sqrt(nm.merit);
    double eta = options_.max_krylov_forcing;
    if (prev_norm < INFINITY) eta = std::min(eta, 0.9 * (fnorm / prev_norm) * (fnorm / prev_norm));
    eta = std::max({eta, 0.1 * options_.force_tolerance_n / fnorm, 1e-13});
    eta = std::min(eta, 0.5);
    linalg::GmresOptions go;
    go.max_iterations = options_.max_krylov_iterations;
    go.relative_tolerance = eta;
    rhs = -f;
    bool solved = false;
    if (options_.reuse_factorization && w.kept != Workspace::Kept::kNone && !refactor_next) {
      const linalg::GmresSummary gs = w.gmres.Solve(apply_j, apply_pre, rhs, go, &dz);
      rep->krylov_iterations += gs.iterations;
      solved = gs.converged;
      // A slow solve: the kept factor has gone stale (released nodes, a far start);
      // refresh it at the next iteration.
      refactor_next = options_.krylov_refactor_iterations > 0 && gs.iterations > options_.krylov_refactor_iterations;
    }
    if (!solved) {
      refactor_next = false;
      if (!factorize(false)) {
        rep->message = "coupled Jacobian is singular";
        return false;
      }
      // With a fresh LU GMRES is the direct solve plus a residual check and correction
      // (the factor's solve has no iterative refinement); with the reduced factor a few
      // iterations more. The LU's best iterate is used even short of the tolerance (as
      // a direct solve would be); the reduced factor's is not: the LU is tried then.
      linalg::GmresSummary gs = w.gmres.Solve(apply_j, apply_pre, rhs, go, &dz);
      rep->krylov_iterations += gs.iterations;
      if (!gs.converged && w.kept == Workspace::Kept::kReduced) {
        if (!factorize(true)) {
          rep->message = "coupled Jacobian is singular";
          return false;
        }
        gs = w.gmres.Solve(apply_j, apply_pre, rhs, go, &dz);
        rep->krylov_iterations += gs.iterations;
      }
      if (!dz.allFinite()) {
        rep->message = "coupled linear solve failed (non-finite step)";
        return false;
      }
    }
    // Limit the stroke change of one step.
    const double ds_max = dz.tail(m).lpNorm<Eigen::Infinity>();
    if (ds_max > options_.max_stroke_step_m) dz *= options_.max_stroke_step_m / ds_max;
    double t = 1.0;
    bool accepted = false;
    Eigen::VectorXd u_new, s_new;
    for (int ls = 0; ls < 30; ++ls, t *= 0.5) {
      u_new = u + t * dz.head(n);
      s_new = s + t * dz.tail(m);
      // The Jacobian only with the full step (almost always accepted); a shorter
      // accepted step is re-evaluated with it below.
      const Norms trial = evaluate(u_new, s_new, ls == 0);
      if (std::isfinite(trial.merit) && (trial.merit <= (1 - 1e-4 * t) * nm.merit || trial.merit < 1e-30 ||
                                         (trial.eq < nm.eq && trial.shape <= nm.shape && trial.lim <= nm.lim))) {
        // A tiny step that barely lowers the merit: Newton is stuck at a kink (a slack
        // down cable held at the minimum tension); give up early so that the
        // continuation takes a shorter step instead.
        stalled = (t < 1e-2 && trial.merit > 0.99 * nm.merit) ? stalled + 1 : 0;
        prev_eq = nm.eq;
        prev_norm = fnorm;
        nm = ls == 0 ? trial : evaluate(u_new, s_new, true);
        accepted = true;
        break;
      }
    }
    rep->iterations++;
    if (!accepted) {
      // Round-off floor: accept convergence if the conditions already hold. (f and the
      // Jacobian now hold the last trial: re-evaluate at the current point.)
      nm = evaluate(u, s, true);
      if (nm.shape <= options_.shape_tolerance_m && nm.lim <= options_.limit_tolerance_n && nm.eq < 1e-3) return true;
      rep->message = fmt::format("line search failed (equilibrium {:.3g} N, shape {:.3g} m)", nm.eq, nm.shape);
      return false;
    }
    last_step = (t * dz.head(n)).lpNorm<Eigen::Infinity>();
    u = u_new;
    s = s_new;
    if (stalled >= options_.max_stalled_iterations) {
      rep->message = fmt::format("Newton stalled (equilibrium {:.3g} N, shape {:.3g} m, limit {:.3g})", nm.eq, nm.shape, nm.lim);
      return false;
    }
    if (s.minCoeff() < cfg.stroke_min_m - 1.0 || s.maxCoeff() > cfg.stroke_max_m + 1.0) {
      rep->message = "strokes ran away (more than 1 m outside the actuator range)";
      return false;
    }
    // From the second step on, release a tracking node as soon as its down cable drops
    // below the minimum tension (a slack cable cannot steer its node, and its stroke
    // would run away) or its stroke leaves the actuator range; the active-set rounds
    // decide later whether it tracks again.
    if (it == 0) continue;
    int released = 0;
    for (int i = 0; i < m; ++i) {
      // An end of a held main cable whose down cable drops below the minimum tension
      // (its stroke has moved it inward as far as a taut down cable allows; beyond, the
      // cable goes slack and Newton stalls on the kink, docs/reliability.md "Defect
      // 15"): it is held at the minimum tension instead, and the holding passes to the
      // other end if that one followed.
      if (status[i] == NodeStatus::kMaxMainStress && tension[i] < cfg.down_min_tension_n - options_.limit_tolerance_n) {
        const int c = as.cable[i];
        const fem::Cable& mc = w.s.cables[c];
        const int o = mc.end_a == i ? mc.end_b : mc.end_a;
        if (!as.partner[i] && status[o] == NodeStatus::kMaxMainStress && as.cable[o] == c && as.partner[o])
          as.Change(cfg, o, NodeStatus::kMaxMainStress, c, false);
        as.Change(cfg, i, NodeStatus::kMinTension);
        ++released;
        continue;
      }
      if (status[i] != NodeStatus::kTracking) continue;
      NodeStatus next = NodeStatus::kTracking;
      if (tension[i] < cfg.down_min_tension_n - options_.limit_tolerance_n)
        next = NodeStatus::kMinTension;
      else if (s[i] < cfg.stroke_min_m - 1e-9)
        next = NodeStatus::kMinStroke;
      else if (s[i] > cfg.stroke_max_m + 1e-9)
        next = NodeStatus::kMaxStroke;
      if (next == NodeStatus::kTracking) continue;
      as.Change(cfg, i, next);
      ++released;
    }
    if (released > 0) nm = evaluate(u, s, true);
  }
  rep->message = fmt::format("no convergence in {} Newton iterations (equilibrium {:.3g} N, shape {:.3g} m)",
                             options_.max_newton_iterations, nm.eq, nm.shape);
  return false;
}

bool VirtualCalibrator::SolveActiveSet(const BlendedTarget& target, double temperature_c, ActiveSet* set, Eigen::VectorXd* u,
                                       Eigen::VectorXd* s, CalibrationReport* rep) {
  ActiveSet& as = *set;
  const std::vector<NodeStatus>& status = as.status;
  const auto& cfg = model_.config();
  const Workspace& w = *ws_;
  const int m = w.m;
  const double tol = options_.limit_tolerance_n;
  const Vec3& axis = target.to->paraboloid().axis();
  std::vector<char> stressed_end(m);
  for (int round = 0; round < options_.max_active_set_rounds; ++round) {
    rep->active_set_rounds++;
    if (!Newton(target, temperature_c, set, u, s, rep)) return false;
    fem::State st;
    st.u = *u;
    const fem::LoadCase lc = model_.MakeLoadCase(*s, temperature_c);
    // The ends of main cables that are held or above the allowable stress: such an end
    // at the minimum down tension does not track again (tracking would move it
    // outward, lengthening the cable).
    std::fill(stressed_end.begin(), stressed_end.end(), 0);
    for (int c = model_.main_begin(); c < model_.main_end(); ++c) {
      const fem::Cable& mc = w.s.cables[c];
      const int a = mc.end_a, b = mc.end_b;
      if (status[a] != NodeStatus::kMinTension && status[b] != NodeStatus::kMinTension) continue;
      const bool held = (status[a] == NodeStatus::kMaxMainStress && as.cable[a] == c) ||
                        (status[b] == NodeStatus::kMaxMainStress && as.cable[b] == c);
      const bool over = held || fem::EvaluateCable(st.Position(w.s, a), st.Position(w.s, b), mc.ea_n,
                                                   fem::UnstressedLengthAt(mc, temperature_c, cfg.reference_temperature_c))
                                        .tension_n > mc.ea_n / cfg.e_pa * cfg.main_allowable_stress_pa + tol;
      if (!over) continue;
      if (status[a] == NodeStatus::kMinTension) stressed_end[a] = 1;
      if (status[b] == NodeStatus::kMinTension) stressed_end[b] = 1;
    }
    int changed = 0;
    for (int i = 0; i < m; ++i) {
      const fem::Cable& dc = w.s.cables[model_.down_begin() + i];
      const Vec3 x = st.Position(w.s, i);
      const double tension =
          fem::EvaluateCable(x, lc.anchors_m[i], dc.ea_n, fem::UnstressedLengthAt(dc, temperature_c, cfg.reference_temperature_c))
              .tension_n;
      const double si = (*s)[i];
      NodeStatus next = status[i];
      if (status[i] == NodeStatus::kTracking) {
        if (tension < cfg.down_min_tension_n - tol)
          next = NodeStatus::kMinTension;
        else if (tension > cfg.down_max_tension_n + tol)
          next = NodeStatus::kMaxTension;
        else if (si < cfg.stroke_min_m - 1e-9)
          next = NodeStatus::kMinStroke;
        else if (si > cfg.stroke_max_m + 1e-9)
          next = NodeStatus::kMaxStroke;
      } else {
        // A released node tracks again if tracking would move it back inside its
        // limit: the down cable pulls the node outward (away from the centre), and a
        // larger stroke moves the actuator top toward the centre. For a held main
        // cable: if the node's linearised move onto its target, dx = -g grad g /
        // |grad g|^2 (its neighbours are on theirs), would shorten the cable.
        Vec3 grad;
        const double g = target.ShapeError(i, x, &grad);
        bool back = (status[i] == NodeStatus::kMinTension && g < 0 && !stressed_end[i]) || (status[i] == NodeStatus::kMaxTension && g > 0) ||
                    (status[i] == NodeStatus::kMinStroke && g > 0) || (status[i] == NodeStatus::kMaxStroke && g < 0);
        if (status[i] == NodeStatus::kMaxMainStress) {
          const fem::Cable& mc = w.s.cables[as.cable[i]];
          const int o = mc.end_a == i ? mc.end_b : mc.end_a;
          const Vec3 d = x - st.Position(w.s, o);
          // A follower tracks again when the cable's holding end no longer holds it.
          back = as.partner[i] ? !(status[o] == NodeStatus::kMaxMainStress && as.cable[o] == as.cable[i] && !as.partner[o])
                               : d.dot(-g * grad / grad.squaredNorm()) < 0;
        }
        if (back && as.changes[i] < options_.max_status_changes)
          next = NodeStatus::kTracking;
        else if (si < cfg.stroke_min_m - 1e-9)
          next = NodeStatus::kMinStroke;
        else if (si > cfg.stroke_max_m + 1e-9)
          next = NodeStatus::kMaxStroke;
        else if (status[i] != NodeStatus::kMaxTension && tension > cfg.down_max_tension_n + tol)
          next = NodeStatus::kMaxTension;
        else if (status[i] != NodeStatus::kMinTension && tension < cfg.down_min_tension_n - tol)
          next = NodeStatus::kMinTension;
      }
      if (next != status[i]) {
        as.Change(cfg, i, next, as.cable[i], as.partner[i]);
        changed++;
      }
    }
    // Main cables above the allowable stress: each releases one tracking end node, the
    // one farther from the paraboloid axis (toward the rim), held at the allowable.
    // A cable with no tracking end stays a reported violation.
    for (int c = model_.main_begin(); c < model_.main_end(); ++c) {
      const fem::Cable& mc = w.s.cables[c];
      const Vec3 xa = st.Position(w.s, mc.end_a), xb = st.Position(w.s, mc.end_b);
      const double t =
          fem::EvaluateCable(xa, xb, mc.ea_n, fem::UnstressedLengthAt(mc, temperature_c, cfg.reference_temperature_c)).tension_n;
      if (t <= mc.ea_n / cfg.e_pa * cfg.main_allowable_stress_pa + tol) continue;
      const bool ta = status[mc.end_a] == NodeStatus::kTracking, tb = status[mc.end_b] == NodeStatus::kTracking;
      if (!ta && !tb) continue;
      const int r = !tb || (ta && xa.normalized().dot(axis) < xb.normalized().dot(axis)) ? mc.end_a : mc.end_b;
      as.Change(cfg, r, NodeStatus::kMaxMainStress, c);
      changed++;
      const int o = r == mc.end_a ? mc.end_b : mc.end_a;
      if (status[o] == NodeStatus::kTracking) as.Change(cfg, o, NodeStatus::kMaxMainStress, c, true), changed++;
    }
    if (changed == 0) return true;
  }
  rep->message = fmt::format("active set did not settle in {} rounds", options_.max_active_set_rounds);
  return false;
}

CalibrationResult VirtualCalibrator::Calibrate(const Vec3& axis, double temperature_c, const CalibrationResult* warm) {
  const auto t0 = std::chrono::steady_clock::now();
  const models::ReflectorModel& mdl = model_;
  const auto& cfg = mdl.config();
  Workspace& w = *ws_;
  const int m = w.m;
  if (std::string why; !models::CheckTemperature(cfg, temperature_c, &why))
    throw std::invalid_argument("VirtualCalibrator::Calibrate: temperature " + why);
  CalibrationResult res;
  res.axis = axis.normalized();
  res.temperature_c = temperature_c;
  CalibrationReport& rep = res.report;
  if (!options_.keep_factorization_between_calls) w.ClearFactors();
  const Paraboloid para(models::ParaboloidOf(cfg), axis);
  const TargetSurface target(para, mdl.geometry().nodes_m, options_.aperture_from_current_direction);
  rep.aperture_nodes = target.num_aperture_nodes();

  // The start of the continuation path.
  Eigen::VectorXd u, s;
  ActiveSet as;
  as.status.assign(m, NodeStatus::kTracking);
  as.cable.assign(m, -1);
  as.partner.assign(m, 0);
  std::vector<NodeStatus>& status = as.status;
  std::unique_ptr<TargetSurface> from_target;
  double from_t = cfg.reference_temperature_c;
  double step = options_.cold_start_step;
  if (warm && warm->strokes_m.size() == m && warm->state.u.size() == w.n && warm->status.size() == static_cast<size_t>(m)) {
    u = warm->state.u;
    s = warm->strokes_m;
    status = warm->status;
    if (warm->stress_cable.size() == static_cast<size_t>(m) && warm->stress_follows.size() == static_cast<size_t>(m)) {
      as.cable = warm->stress_cable;
      as.partner = warm->stress_follows;
    } else {
      // A status without its cables (read back from a database): its stress-held
      // nodes start tracking; the active set finds them again.
      for (NodeStatus& st : status)
        if (st == NodeStatus::kMaxMainStress) st = NodeStatus::kTracking;
    }
    from_target = std::make_unique<TargetSurface>(Paraboloid(models::ParaboloidOf(cfg), warm->axis), mdl.geometry().nodes_m,
                                                  options_.aperture_from_current_direction);
    if (options_.geometric_predictor) {
      // The geometric part of the stroke change (eq. 12-13) and the radial node motion
      // that goes with it; the elastic part is left to Newton. Nodes held at a stroke
      // limit keep their strokes.
      const Eigen::VectorXd dsg = target.GeometricStrokes() - from_target->GeometricStrokes();
      fem::State st;
      st.u = u;
      for (int i = 0; i < m; ++i) {
        if (status[i] == NodeStatus::kMinStroke || status[i] == NodeStatus::kMaxStroke || dsg[i] == 0) continue;
        s[i] += dsg[i];
        const Vec3 radial = st.Position(w.s, i).normalized();
        for (int k = 0; k < 3; ++k) u[w.system.node_dofs(i)[k]] -= dsg[i] * radial[k];
      }
    }
    from_t = warm->temperature_c;
    step = 1.0;
  } else {
    u = Eigen::VectorXd::Zero(w.n);
    s = mdl.base_strokes();
  }
  as.limit.resize(m);
  for (int i = 0; i < m; ++i) as.limit[i] = LimitOf(cfg, status[i]);
  as.changes.assign(m, 0);
  bool ok = true;
  double lambda = 0;
  int halvings = 0;
  while (lambda < 1.0) {
    const double next = std::min(1.0, lambda + step);
    BlendedTarget bt{from_target.get(), &target, next};
    Eigen::VectorXd u_try = u, s_try = s;
    ActiveSet as_try = as;
    rep.message.clear();
    if (SolveActiveSet(bt, from_t + next * (temperature_c - from_t), &as_try, &u_try, &s_try, &rep)) {
      lambda = next;
      u = u_try, s = s_try, as = as_try;
      step = std::min(1.0, 2 * step);
    } else if (++halvings > options_.max_continuation_halvings) {
      ok = false;
      // Name the active set at the failing step (often a stress-held main cable).
      std::string held;
      int n_held = 0;
      for (int i = 0; i < m; ++i)
        if (as.status[i] != NodeStatus::kTracking && ++n_held <= 4)
          held += fmt::format("{}{} {}", held.empty() ? "" : ", ", mdl.geometry().ids[i],
                              as.status[i] == NodeStatus::kMaxMainStress && as.partner[i] ? "follows" : NodeStatusName(as.status[i]));
      rep.message = fmt::format("continuation stalled at {:.4f} of the path: {}; released at the last point reached: {}", lambda,
                                rep.message, n_held == 0 ? std::string("none") : held + (n_held > 4 ? ", ..." : ""));
      break;
    } else {
      step *= 0.5;
    }
  }
  res.strokes_m = s;
  res.state.u = u;
  res.status = status;
  res.stress_cable = as.cable;
  res.stress_follows = as.partner;

  // Report.
  const fem::LoadCase lc = mdl.MakeLoadCase(s, temperature_c);
  const auto cr = fem::CableResponses(w.s, lc, res.state);
  double sum2 = 0, sum2_track = 0;
  int n_track = 0;
  rep.max_shape_error_m = rep.max_shape_error_released_m = 0;
  for (int i = 0; i < m; ++i) {
    const double g = target.ShapeError(i, res.state.Position(w.s, i));
    if (status[i] == NodeStatus::kTracking)
      rep.max_shape_error_m = std::max(rep.max_shape_error_m, std::abs(g));
    else {
      rep.max_shape_error_released_m = std::max(rep.max_shape_error_released_m, std::abs(g));
      rep.released.push_back({i, status[i], as.limit[i], g, as.cable[i], as.partner[i] != 0});
    }
    if (target.in_aperture(i)) {
      sum2 += g * g;
      if (status[i] == NodeStatus::kTracking) sum2_track += g * g, ++n_track;
    }
  }
  rep.shape_rms_m = rep.aperture_nodes ? std::sqrt(sum2 / rep.aperture_nodes) : 0;
  rep.shape_rms_tracking_m = n_track ? std::sqrt(sum2_track / n_track) : 0;
  rep.min_down_tension_n = rep.min_main_stress_pa = rep.min_stroke_m = INFINITY;
  rep.max_down_tension_n = rep.max_main_stress_pa = rep.max_stroke_m = -INFINITY;
  rep.slack_cables = 0;
  int over_stressed = 0;  // main cables above the allowable by more than limit_tolerance_n (in tension)
  int worst_cable = -1;   // the most stressed of them
  for (size_t k = 0; k < cr.size(); ++k) {
    rep.slack_cables += cr[k].slack;
    const fem::Cable& c = w.s.cables[k];
    if (c.kind == fem::CableKind::kDown) {
      rep.min_down_tension_n = std::min(rep.min_down_tension_n, cr[k].tension_n);
      rep.max_down_tension_n = std::max(rep.max_down_tension_n, cr[k].tension_n);
    } else if (c.kind == fem::CableKind::kMain) {
      const double sigma = cr[k].tension_n / (c.ea_n / cfg.e_pa);
      rep.min_main_stress_pa = std::min(rep.min_main_stress_pa, sigma);
      rep.max_main_stress_pa = std::max(rep.max_main_stress_pa, sigma);
      if (cr[k].tension_n > c.ea_n / cfg.e_pa * cfg.main_allowable_stress_pa + options_.limit_tolerance_n) {
        if (worst_cable < 0 || sigma > cr[worst_cable].tension_n / (w.s.cables[worst_cable].ea_n / cfg.e_pa)) worst_cable = static_cast<int>(k);
        ++over_stressed;
      }
    }
  }
  rep.min_stroke_m = s.minCoeff();
  rep.max_stroke_m = s.maxCoeff();
  const double tol = options_.limit_tolerance_n;
  if (rep.min_down_tension_n < cfg.down_min_tension_n - tol)
    rep.violations.push_back(fmt::format("down-cable tension {:.1f} N below {:.1f} N", rep.min_down_tension_n, cfg.down_min_tension_n));
  if (rep.max_down_tension_n > cfg.down_max_tension_n + tol)
    rep.violations.push_back(fmt::format("down-cable tension {:.1f} N above {:.1f} N", rep.max_down_tension_n, cfg.down_max_tension_n));
  if (!(rep.min_main_stress_pa > 0))
    rep.violations.push_back(fmt::format("a main cable is slack (stress {:.3g} MPa)", rep.min_main_stress_pa * 1e-6));
  if (over_stressed > 0) {
    // Name the most stressed cable and why its ends do not hold it (an end held at the
    // minimum down tension has moved inward as far as a taut down cable allows).
    const fem::Cable& c = w.s.cables[worst_cable];
    const auto& ids = mdl.geometry().ids;
    std::string why;
    if (status[c.end_a] != NodeStatus::kTracking && status[c.end_b] != NodeStatus::kTracking) {
      why = status[c.end_a] == NodeStatus::kMinTension && status[c.end_b] == NodeStatus::kMinTension
                ? fmt::format("; both its ends are held at the minimum down tension {:.0f} N: their strokes cannot lower it further, "
                              "so the limit cannot be held by releasing the cable's ends",
                              cfg.down_min_tension_n)
                : fmt::format("; its ends are released ({} {}, {} {})", ids[c.end_a], NodeStatusName(status[c.end_a]), ids[c.end_b],
                              NodeStatusName(status[c.end_b]));
    }
    rep.violations.push_back(fmt::format("main-cable stress {:.1f} MPa above the allowable {:.1f} MPa ({} cables; the largest in {}-{}{})",
                                         rep.max_main_stress_pa * 1e-6, cfg.main_allowable_stress_pa * 1e-6, over_stressed,
                                         ids[c.end_a], ids[c.end_b], why));
  }
  if (rep.min_stroke_m < cfg.stroke_min_m - 1e-9 || rep.max_stroke_m > cfg.stroke_max_m + 1e-9)
    rep.violations.push_back(fmt::format("strokes {:.4f}..{:.4f} m outside the actuator range", rep.min_stroke_m, rep.max_stroke_m));
  rep.safe = rep.violations.empty();

  if (ok && options_.verify && !Verify(&res)) ok = false;
  rep.converged = ok;
  if (ok && rep.message.empty()) rep.message = "shape and equilibrium at tolerance";
  rep.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

}  // namespace fastcal::calib
