// Probe of a stalled virtual calibration (issue 17, defect 15: the fixed-ear-plate model
// near cable B410-B411 at -10 degC; docs/reliability.md "Defect 15").
//
// 1. Calibrates the apex cold with the default options and prints the report, the
//    released nodes (status, shape error, down tension, stroke) and the five most
//    stressed main cables.
// 2. --no-stress-limit: the same with the main-cable allowable stress raised to 3 GPa
//    (the form-finding bounds are checked to be inactive: the base strokes must not
//    change), to see the stress the shape needs.
// 3. If the calibration failed (or --probe): from the last point reached (its strokes,
//    state and active set), an independent exact Newton (Eigen's SparseLU of the coupled
//    Jacobian, the active set held fixed) toward the targets lambda_last + dl for a few
//    dl, printing per iteration the block norms, the linear residual of the step, the
//    merit along the Newton direction (t = 1, 1/2, ...) and its directional derivative
//    (finite difference against -2|F|^2). At the last iterate: the smallest singular
//    values of J (inverse subspace iteration with the LU, Rayleigh-Ritz on J V), the
//    largest (power iteration), and the unknowns / equations that carry the smallest
//    singular vectors. Then two variants of the held cable's ends (the holder at the
//    minimum down tension and the other end holding; both at the minimum down tension)
//    continued to lambda = 1 by exact Newton.
// 4. --sweep: instead, cold calibrations on a 5 x 5 grid of apexes around the given one,
//    one line each. --chain: instead, the temperature chain of a build at the apex (cold
//    at T, then warm in 5 K steps up to T + 35 K on one calibrator), one line each.
//
// Usage: stall_probe [--model TOML] [--fixed] [--azimuth-deg A] [--zenith-deg Z]
//                    [--temperature-c T] [--no-stress-limit] [--probe] [--newton N] [--sweep] [--chain]
#include "calib/calibration.h"
#include "fem/elements.h"
#include "geometry/paraboloid.h"

#include <Eigen/Dense>
#include <Eigen/SparseCore>
#include <Eigen/SparseLU>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

namespace {

using fastcal::calib::Vec3;
using fastcal::calib::ActiveSet;
using fastcal::calib::BlendedTarget;
using fastcal::calib::CalibrationResult;
using fastcal::calib::CoupledSystem;
using fastcal::calib::NodeStatus;
using fastcal::calib::TargetSurface;
using fastcal::calib::VirtualCalibrator;
using fastcal::models::ReflectorModel;
namespace fem = fastcal::fem;

struct Args {
  std::string model = std::string(FASTCAL_SOURCE_DIR) + "/models/fast/model.toml";
  bool fixed = false, no_limit = false, probe = false, sweep = false, chain = false;
  double az = 222, zen = 23.6, t = -10;
  int newton = 12;
};

Args Parse(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string k = argv[i];
    auto val = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "stall_probe: %s needs a value\n", k.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (k == "--fixed") a.fixed = true;
    else if (k == "--no-stress-limit") a.no_limit = true;
    else if (k == "--probe") a.probe = true;
    else if (k == "--sweep") a.sweep = true;
    else if (k == "--chain") a.chain = true;
    else if (k == "--model") a.model = val();
    else if (k == "--azimuth-deg") a.az = std::stod(val());
    else if (k == "--zenith-deg") a.zen = std::stod(val());
    else if (k == "--temperature-c") a.t = std::stod(val());
    else if (k == "--newton") a.newton = std::stoi(val());
    else {
      std::fprintf(stderr,
                   "stall_probe: unknown argument %s\nusage: stall_probe [--model TOML] [--fixed] [--azimuth-deg A] "
                   "[--zenith-deg Z] [--temperature-c T] [--no-stress-limit] [--probe] [--newton N] [--sweep] [--chain]\n",
                   k.c_str());
      std::exit(2);
    }
  }
  return a;
}

// Name of unknown / equation j of the coupled system.
struct Names {
  std::vector<std::string> dof;  // free DOF -> "B410.x"
  Names(const ReflectorModel& m) {
    const fem::Structure& s = m.structure();
    dof.assign(s.num_free_dofs(), "?");
    const char* comp[] = {"x", "y", "z", "rx", "ry", "rz"};
    for (int i = 0; i < static_cast<int>(s.nodes.size()); ++i)
      for (int k = 0; k < 6; ++k) {
        const int d = s.Dof(i, k);
        if (d < 0) continue;
        dof[d] = (i < m.num_nodes() ? m.geometry().ids[i] : "ear" + std::to_string(i - m.num_nodes())) + "." + comp[k];
      }
  }
  std::string Unknown(const ReflectorModel& m, int j) const {
    const int n = static_cast<int>(dof.size());
    return j < n ? "u " + dof[j] : "s " + m.geometry().ids[j - n];
  }
  std::string Equation(const ReflectorModel& m, int j) const {
    const int n = static_cast<int>(dof.size());
    return j < n ? "R " + dof[j] : "c " + m.geometry().ids[j - n];
  }
};

void PrintReport(const ReflectorModel& mdl, const CalibrationResult& r) {
  const auto& cfg = mdl.config();
  const fem::Structure& s = mdl.structure();
  std::printf("%s\n", r.report.BriefReport().c_str());
  const fem::LoadCase lc = mdl.MakeLoadCase(r.strokes_m, r.temperature_c);
  const auto cr = fem::CableResponses(s, lc, r.state);
  for (const auto& rn : r.report.released) {
    const int dc = mdl.down_begin() + rn.node;
    std::printf("  released %s %s%s g %.4f m, down tension %.1f N, stroke %.4f m\n", mdl.geometry().ids[rn.node].c_str(),
                NodeStatusName(rn.limit), rn.follows ? " (follows)" : "", rn.shape_error_m, cr[dc].tension_n, r.strokes_m[rn.node]);
  }
  std::vector<std::pair<double, int>> st;
  for (int c = mdl.main_begin(); c < mdl.main_end(); ++c) st.push_back({cr[c].tension_n / (s.cables[c].ea_n / cfg.e_pa), c});
  std::sort(st.rbegin(), st.rend());
  for (int k = 0; k < 5 && k < static_cast<int>(st.size()); ++k) {
    const fem::Cable& c = s.cables[st[k].second];
    std::printf("  main cable %s-%s: %.2f MPa\n", mdl.geometry().ids[c.end_a].c_str(), mdl.geometry().ids[c.end_b].c_str(),
                st[k].first * 1e-6);
  }
  // The down tensions around the most stressed cable.
  const fem::Cable& worst = s.cables[st[0].second];
  for (int e : {worst.end_a, worst.end_b}) {
    for (int c = mdl.main_begin(); c < mdl.main_end(); ++c) {
      const fem::Cable& mc = s.cables[c];
      if (mc.end_a != e && mc.end_b != e) continue;
      const int o = mc.end_a == e ? mc.end_b : mc.end_a;
      std::printf("    %s-%s %.1f MPa; %s: status %s, down %.1f N, stroke %.4f m\n", mdl.geometry().ids[e].c_str(),
                  mdl.geometry().ids[o].c_str(), cr[c].tension_n / (mc.ea_n / cfg.e_pa) * 1e-6, mdl.geometry().ids[o].c_str(),
                  NodeStatusName(r.status[o]), cr[mdl.down_begin() + o].tension_n, r.strokes_m[o]);
    }
  }
}

using SpMat = Eigen::SparseMatrix<double>;

SpMat Jacobian(const CoupledSystem& sys) {
  const int N = sys.size();
  SpMat j(N, N);
  std::vector<Eigen::Triplet<double>> t;
  for (int c = 0; c < N; ++c)
    for (int p = sys.col_ptr()[c]; p < sys.col_ptr()[c + 1]; ++p) t.emplace_back(sys.row_idx()[p], c, sys.values()[p]);
  j.setFromTriplets(t.begin(), t.end());
  j.makeCompressed();
  return j;
}

void Top(const ReflectorModel& mdl, const Names& nm, const Eigen::VectorXd& v, bool unknown, int count) {
  std::vector<std::pair<double, int>> e;
  for (int k = 0; k < v.size(); ++k) e.push_back({std::abs(v[k]), k});
  std::partial_sort(e.begin(), e.begin() + count, e.end(), std::greater<>());
  for (int k = 0; k < count; ++k)
    std::printf(" %s %+.3f", (unknown ? nm.Unknown(mdl, e[k].second) : nm.Equation(mdl, e[k].second)).c_str(), v[e[k].second]);
  std::printf("\n");
}

// Smallest singular triplets of J by inverse subspace iteration with its LU.
void Singular(const ReflectorModel& mdl, const Names& nm, const SpMat& j, Eigen::SparseLU<SpMat>& lu) {
  const int N = j.rows(), k = 6;
  Eigen::MatrixXd v = Eigen::MatrixXd::Random(N, k);
  for (int it = 0; it < 30; ++it) {
    Eigen::MatrixXd w(N, k);
    for (int c = 0; c < k; ++c) {
      const Eigen::VectorXd y = lu.transpose().solve(Eigen::VectorXd(v.col(c)));
      w.col(c) = lu.solve(y);
    }
    Eigen::HouseholderQR<Eigen::MatrixXd> qr(w);
    v = qr.householderQ() * Eigen::MatrixXd::Identity(N, k);
  }
  const Eigen::MatrixXd jv = j * v;
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(jv, Eigen::ComputeThinU | Eigen::ComputeThinV);
  // Largest singular value by power iteration on J^T J.
  Eigen::VectorXd x = Eigen::VectorXd::Random(N).normalized();
  double smax = 0;
  for (int it = 0; it < 60; ++it) {
    const Eigen::VectorXd y = j.transpose() * (j * x);
    smax = std::sqrt(y.norm());
    x = y.normalized();
  }
  std::printf("  largest singular value ~%.4g; smallest (Rayleigh-Ritz, 30 inverse iterations):", smax);
  for (int c = k - 1; c >= 0; --c) std::printf(" %.4g", svd.singularValues()[c]);
  std::printf("  -> condition ~%.3g\n", smax / svd.singularValues()[k - 1]);
  for (int c = k - 1; c >= k - 3; --c) {
    const Eigen::VectorXd rv = v * svd.matrixV().col(c);
    const Eigen::VectorXd lv = svd.matrixU().col(c);
    std::printf("  sigma %.4g right vector (unknowns):", svd.singularValues()[c]);
    Top(mdl, nm, rv, true, 8);
    std::printf("  sigma %.4g left vector (equations):", svd.singularValues()[c]);
    Top(mdl, nm, lv, false, 8);
  }
}

// Exact Newton on the coupled system with the active set fixed, toward the blended
// target at lambda. Returns true on convergence (eq < 1e-6 N, shape < 1e-7 m).
bool ExactNewton(const ReflectorModel& mdl, const Names& names, CoupledSystem& sys, const BlendedTarget& bt, double temp_c,
                 const ActiveSet& as, Eigen::VectorXd* u, Eigen::VectorXd* s, int iterations, bool analyse) {
  const int n = sys.num_dofs(), m = sys.num_actuators();
  Eigen::VectorXd f, ft;
  std::vector<double> tension;
  auto nm = sys.Evaluate(bt, temp_c, as, *u, *s, true, &f, &tension);
  Eigen::SparseLU<SpMat> lu;
  SpMat j;
  for (int it = 0; it < iterations; ++it) {
    std::printf("   it %2d: merit %.4e eq %.4g N shape %.3g m limit %.3g", it, nm.merit, nm.eq, nm.shape, nm.lim);
    for (int i = 0; i < m; ++i)
      if (as.status[i] != NodeStatus::kTracking)
        std::printf(" [%s down %.0f N]", mdl.geometry().ids[i].c_str(), tension[i]);
    if (nm.eq < 1e-6 && nm.shape < 1e-7 && nm.lim < 1e-3) {
      std::printf("  converged\n");
      return true;
    }
    j = Jacobian(sys);
    lu.compute(j);
    if (lu.info() != Eigen::Success) {
      std::printf("  LU failed: %s\n", lu.lastErrorMessage().c_str());
      return false;
    }
    Eigen::VectorXd dz = lu.solve(-f);
    const double lin = (j * dz + f).norm() / f.norm();
    const double dsmax = dz.tail(m).lpNorm<Eigen::Infinity>();
    const double dumax = dz.head(n).lpNorm<Eigen::Infinity>();
    // Directional derivative of the merit along dz (finite difference) against -2|F|^2.
    const double h = 1e-7;
    Eigen::VectorXd uh = *u + h * dz.head(n), sh = *s + h * dz.tail(m);
    const double mh = sys.Evaluate(bt, temp_c, as, uh, sh, false, &ft).merit;
    std::printf(" | step |du| %.3g m |ds| %.3g m, lin.res %.2g, dmerit/dt %.4e (Newton -2|F|^2 = %.4e)\n", dumax, dsmax, lin,
                (mh - nm.merit) / h, -2 * nm.merit);
    std::printf("          merit(t):");
    double t = 1, best_t = 0;
    for (int ls = 0; ls < 12; ++ls, t *= 0.5) {
      Eigen::VectorXd ut = *u + t * dz.head(n), st = *s + t * dz.tail(m);
      const auto tn = sys.Evaluate(bt, temp_c, as, ut, st, false, &ft);
      std::printf(" %.3g:%.4e", t, tn.merit);
      if (tn.merit < (1 - 1e-4 * t) * nm.merit && best_t == 0) best_t = t;
    }
    std::printf("\n");
    if (best_t == 0) {
      std::printf("   no descent along the Newton direction\n");
      if (analyse) {
        // Where the residual sits.
        std::printf("  largest residual rows:");
        Top(mdl, names, f, false, 8);
        std::printf("  Newton step's largest components:");
        Top(mdl, names, dz, true, 8);
        Singular(mdl, names, j, lu);
      }
      return false;
    }
    *u += best_t * dz.head(n);
    *s += best_t * dz.tail(m);
    nm = sys.Evaluate(bt, temp_c, as, *u, *s, true, &f, &tension);
  }
  if (analyse) {
    std::printf("  largest residual rows:");
    Top(mdl, names, f, false, 8);
    j = Jacobian(sys);
    lu.compute(j);
    if (lu.info() == Eigen::Success) Singular(mdl, names, j, lu);
  }
  return false;
}

}  // namespace

int main(int argc, char** argv) {
  const Args a = Parse(argc, argv);
  fastcal::models::ModelConfig cfg = fastcal::models::LoadModelConfig(a.model);
  if (a.fixed) cfg.ring = fastcal::models::RingModel::kFixed;
  const ReflectorModel mdl = ReflectorModel::FromConfig(cfg);
  std::printf("stall_probe: apex (%.2f, %.2f) deg, %.1f degC, ear plates %s\n", a.az, a.zen, a.t, a.fixed ? "fixed" : "frame");
  if (a.sweep) {
    // Cold calibrations on a grid around the apex (azimuth +-4 deg, zenith -1.6..+1.4 deg).
    for (double daz : {-4.0, -2.0, 0.0, 2.0, 4.0})
      for (double dzen : {-1.6, -0.6, 0.0, 0.4, 1.4}) {
        VirtualCalibrator c(mdl);
        const CalibrationResult r = c.Calibrate(fastcal::geometry::AxisFromPointing(a.az + daz, a.zen + dzen), a.t);
        std::string rel;
        for (const auto& rn : r.report.released)
          rel += " " + mdl.geometry().ids[rn.node] + ":" + NodeStatusName(rn.limit) + (rn.follows ? "(f)" : "");
        std::printf("sweep %.1f %.1f %s %s it %d rounds %d max stress %.2f MPa cpu-wall %.2f s |%s\n", a.az + daz, a.zen + dzen,
                    r.report.converged ? "converged" : "FAILED", r.report.safe ? "safe" : "UNSAFE", r.report.iterations,
                    r.report.active_set_rounds, r.report.max_main_stress_pa * 1e-6, r.report.time_s, rel.c_str());
        if (!r.report.converged) std::printf("  %s\n", r.report.message.c_str());
      }
    return 0;
  }
  if (a.chain) {
    VirtualCalibrator c(mdl);
    const Vec3 ax = fastcal::geometry::AxisFromPointing(a.az, a.zen);
    CalibrationResult prev;
    for (int k = 0; k <= 7; ++k) {
      const double tc = a.t + 5.0 * k;
      const CalibrationResult r = c.Calibrate(ax, tc, k == 0 ? nullptr : &prev);
      std::string rel;
      for (const auto& rn : r.report.released)
        rel += " " + mdl.geometry().ids[rn.node] + ":" + NodeStatusName(rn.limit) + (rn.follows ? "(f)" : "");
      std::printf("chain %.1f degC %s %s %s it %d rounds %d max stress %.2f MPa |%s\n", tc, k == 0 ? "cold" : "warm",
                  r.report.converged ? "converged" : "FAILED", r.report.safe ? "safe" : "UNSAFE", r.report.iterations,
                  r.report.active_set_rounds, r.report.max_main_stress_pa * 1e-6, rel.c_str());
      if (!r.report.converged) {
        std::printf("  %s\n", r.report.message.c_str());
        break;
      }
      prev = r;
    }
    return 0;
  }
  const Vec3 axis = fastcal::geometry::AxisFromPointing(a.az, a.zen);
  VirtualCalibrator cal(mdl);
  const CalibrationResult r = cal.Calibrate(axis, a.t);
  PrintReport(mdl, r);
  if (a.no_limit) {
    fastcal::models::ModelConfig c2 = cfg;
    c2.main_allowable_stress_pa = 3e9;
    const ReflectorModel m2 = ReflectorModel::FromConfig(c2);
    std::printf("without the stress limit (allowable 3 GPa): base strokes differ by %.3g m\n",
                (m2.base_strokes() - mdl.base_strokes()).lpNorm<Eigen::Infinity>());
    VirtualCalibrator c(m2);
    PrintReport(m2, c.Calibrate(axis, a.t));
  }
  if (r.report.converged && !a.probe) return 0;
  // The last point reached: lambda from the message ("stalled at L of the path"), else 1.
  double lam = 1.0;
  if (const auto p = r.report.message.find("stalled at "); p != std::string::npos) lam = std::atof(r.report.message.c_str() + p + 11);
  ActiveSet as = ActiveSet::AllTracking(mdl.num_nodes());
  for (int i = 0; i < mdl.num_nodes(); ++i) {
    as.status[i] = r.status[i];
    as.limit[i] = fastcal::calib::LimitOf(cfg, r.status[i]);
    as.cable[i] = r.stress_cable[i];
    as.partner[i] = r.stress_follows[i];
  }
  const fastcal::geometry::Paraboloid para(fastcal::models::ParaboloidOf(cfg), axis);
  const TargetSurface target(para, mdl.geometry().nodes_m);
  CoupledSystem sys(mdl, 1e5);
  const Names names(mdl);
  // Variants of the active set at the two ends of the most stressed cable (the held
  // one): the holder at the minimum down tension and the other end holding the stress;
  // both at the minimum down tension (the stress then follows). A continuation in 16
  // steps from the last point to lambda = 1, exact Newton at each.
  int held = -1, holder = -1, follower = -1;
  for (int i = 0; i < mdl.num_nodes(); ++i)
    if (as.status[i] == NodeStatus::kMaxMainStress) {
      held = as.cable[i];
      (as.partner[i] ? follower : holder) = i;
    }
  if (held < 0 || holder < 0 || follower < 0) {
    // No held cable in the result (e.g. both ends at the minimum down tension): the most
    // stressed main cable, held by its end farther from the axis.
    const fem::Structure& st = mdl.structure();
    const auto cr = fem::CableResponses(st, mdl.MakeLoadCase(r.strokes_m, a.t), r.state);
    held = mdl.main_begin();
    for (int c = mdl.main_begin(); c < mdl.main_end(); ++c)
      if (cr[c].tension_n / st.cables[c].ea_n > cr[held].tension_n / st.cables[held].ea_n) held = c;
    const int ea = st.cables[held].end_a, eb = st.cables[held].end_b;
    const bool a_out = r.state.Position(st, ea).normalized().dot(axis) < r.state.Position(st, eb).normalized().dot(axis);
    holder = a_out ? ea : eb;
    follower = a_out ? eb : ea;
    as.Change(cfg, holder, NodeStatus::kMaxMainStress, held, false);
    as.Change(cfg, follower, NodeStatus::kMaxMainStress, held, true);
  }
  {
    for (int variant = 0; variant < 3; ++variant) {
      ActiveSet v = as;
      v.Change(cfg, holder, NodeStatus::kMinTension);
      if (variant == 0)
        v.Change(cfg, follower, NodeStatus::kMaxMainStress, held, false);
      else
        v.Change(cfg, follower, NodeStatus::kMinTension);
      std::printf(" variant %d: %s min_down_tension, %s %s\n", variant, mdl.geometry().ids[holder].c_str(),
                  mdl.geometry().ids[follower].c_str(), variant == 0 ? "holds the cable" : "min_down_tension");
      if (variant == 2) {
        // Also the tracking main-cable neighbours of both ends outside the aperture.
        for (int e : {holder, follower})
          for (int c = mdl.main_begin(); c < mdl.main_end(); ++c) {
            const fem::Cable& mc = mdl.structure().cables[c];
            if (mc.end_a != e && mc.end_b != e) continue;
            const int o = mc.end_a == e ? mc.end_b : mc.end_a;
            if (v.status[o] != NodeStatus::kTracking || target.in_aperture(o)) continue;
            v.Change(cfg, o, NodeStatus::kMinTension);
            std::printf("   and %s min_down_tension\n", mdl.geometry().ids[o].c_str());
          }
      }
      Eigen::VectorXd u = r.state.u, s = r.strokes_m;
      bool ok = true;
      for (int k = 0; k <= 16 && ok; ++k) {
        const double l = lam + (1 - lam) * k / 16.0;
        BlendedTarget bt{nullptr, &target, l};
        const double tc = cfg.reference_temperature_c + l * (a.t - cfg.reference_temperature_c);
        ok = ExactNewton(mdl, names, sys, bt, tc, v, &u, &s, a.newton, false);
        if (!ok) std::printf("  variant %d failed at lambda %.4f\n", variant, l);
      }
      if (!ok) continue;
      CalibrationResult rv = r;
      rv.state.u = u, rv.strokes_m = s, rv.status = v.status;
      rv.report.released.clear();
      for (int i = 0; i < mdl.num_nodes(); ++i)
        if (v.status[i] != NodeStatus::kTracking)
          rv.report.released.push_back({i, v.status[i], v.limit[i], target.ShapeError(i, rv.state.Position(mdl.structure(), i)),
                                        v.cable[i], v.partner[i] != 0});
      std::printf(" variant %d at lambda 1:\n", variant);
      PrintReport(mdl, rv);
    }
  }
  for (double dl : {0.0, 0.0625 / 64, 0.0625 / 8, 0.0625}) {
    const double next = std::min(1.0, lam + dl);
    std::printf(" exact Newton from lambda %.4f toward %.6f (active set held):\n", lam, next);
    BlendedTarget bt{nullptr, &target, next};
    const double tc = cfg.reference_temperature_c + next * (a.t - cfg.reference_temperature_c);
    Eigen::VectorXd u = r.state.u, s = r.strokes_m;
    ExactNewton(mdl, names, sys, bt, tc, as, &u, &s, a.newton, dl > 0.006);
    if (next >= 1.0) break;
  }
  return 0;
}
