// Virtual-calibration benchmark on the bundled FAST model (single thread), at 24
// apexes P spread over the cap (zenith 5, 12, 19, 26, 33, 39 deg; four azimuths per
// ring, each ring turned by 22.5 deg), at two temperatures T0 in {-10, 20} C, as a
// database build meets them:
//   cold:  the neighbour Q of P (11 m away on the 300 m sphere of apexes, i.e. 2.1 deg:
//          inward in zenith for even samples, along azimuth for odd ones) calibrated
//          from the base state at T0 (timed as "cold");
//   apex:  P at T0, warm from Q (the first entry of a build chain);
//   temp:  P at T0 + 5 C, warm from P at T0 (the other entries of a chain).
// Reports per calibration and the median/min per warm calibration (time, Newton
// iterations, factorisations, verification), and extrapolates the database build.
//
// Usage: calibration_bench [--model TOML] [--dump FILE] [--compare FILE] [--determinism]
//                          [--no-reuse] [--no-keep] [--no-reduced] [--no-predictor] [--forcing ETA] [--verify-cg N]
//                          [--refactor-after N] [--samples LIST] [--chain K] [--temperature-predictor D]
//   --chain K       after the temperature step, K more steps of 5 C along the apex's
//                   temperature chain (T0 + 10, ..., T0 + 5 (K + 1)), each warm from the
//                   one before ("chain" rows), as a database build's chain continues;
//   --temperature-predictor D  start each chain step from the polynomial of degree D
//                   (0: none, the entry before; 1: linear; 2: quadratic) through the
//                   apex's entries before it (calib/chain_predictor.h; fewer at the chain's start);
//   --samples LIST  only these of the 24 sample apexes (comma-separated indices 0-23;
//                   sample 4 r + j is ring r (zenith 5, 12, 19, 26, 33, 39 deg), azimuth j),
//                   e.g. for a profile under callgrind: `--samples 1,10,22`. Each kind of
//                   calibration runs inside its own function (ColdCalibration,
//                   WarmApexCalibration, WarmTemperatureCalibration) so that
//                   `valgrind --tool=callgrind --toggle-collect=<that name>` profiles one kind;
//   --dump FILE     write every result's strokes (one line per calibration) to FILE;
//   --compare FILE  report the largest stroke difference to a file written by --dump;
//   --determinism   redo both warm sequences with a fresh calibrator, report max |dS|;
//   the others set CalibrationOptions (reuse_factorization, keep_factorization_between_calls,
//   reduced_preconditioner,
//   geometric_predictor, max_krylov_forcing, verification.max_cg_iterations,
//   krylov_refactor_iterations) to compare.
#include "calib/calibration.h"
#include "calib/chain_predictor.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <time.h>
#include <unistd.h>

namespace {

using fastcal::calib::CalibrationResult;
using fastcal::calib::VirtualCalibrator;
using fastcal::geometry::Paraboloid;
using fastcal::models::ReflectorModel;

struct Args {
  std::string model = std::string(FASTCAL_SOURCE_DIR) + "/models/fast/model.toml";
  std::string dump, compare;
  bool determinism = false;
  std::vector<int> samples;  // empty: all 24
  int chain = 0, predictor_degree = 0;
  fastcal::calib::CalibrationOptions options;
};

[[noreturn]] void Usage(const char* why) {
  std::fprintf(stderr,
               "calibration_bench: %s\nusage: calibration_bench [--model TOML] [--dump FILE] [--compare FILE] "
               "[--determinism] [--no-reuse] [--no-keep] [--no-reduced] [--no-predictor] [--forcing ETA] [--verify-cg N] "
               "[--refactor-after N] [--samples LIST] [--chain K] [--temperature-predictor D]\n",
               why);
  std::exit(2);
}

Args Parse(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string k = argv[i];
    if (k == "--help" || k == "-h") Usage("virtual calibration timings");
    if (k == "--determinism") {
      a.determinism = true;
      continue;
    }
    if (k == "--no-reuse") {
      a.options.reuse_factorization = false;
      continue;
    }
    if (k == "--no-keep") {
      a.options.keep_factorization_between_calls = false;
      continue;
    }
    if (k == "--no-reduced") {
      a.options.reduced_preconditioner = false;
      continue;
    }
    if (k == "--no-predictor") {
      a.options.geometric_predictor = false;
      continue;
    }
    if (i + 1 >= argc) Usage(("missing value for " + k).c_str());
    const std::string v = argv[++i];
    if (k == "--model")
      a.model = v;
    else if (k == "--dump")
      a.dump = v;
    else if (k == "--compare")
      a.compare = v;
    else if (k == "--forcing")
      a.options.max_krylov_forcing = std::stod(v);
    else if (k == "--verify-cg")
      a.options.verification.max_cg_iterations = std::stoi(v);
    else if (k == "--refactor-after")
      a.options.krylov_refactor_iterations = std::stoi(v);
    else if (k == "--chain") {
      a.chain = std::stoi(v);
      if (a.chain < 0) Usage("--chain: must be >= 0");
    } else if (k == "--temperature-predictor") {
      a.predictor_degree = std::stoi(v);
      if (a.predictor_degree < 0 || a.predictor_degree > 2) Usage("--temperature-predictor: must be 0, 1 or 2");
    } else if (k == "--samples") {
      std::stringstream ss(v);
      std::string item;
      while (std::getline(ss, item, ',')) {
        char* end = nullptr;
        const long x = std::strtol(item.c_str(), &end, 10);
        if (item.empty() || *end != '\0' || x < 0 || x > 23) Usage(("--samples: '" + item + "' is not a sample index 0-23").c_str());
        a.samples.push_back(static_cast<int>(x));
      }
      if (a.samples.empty()) Usage("--samples: empty list");
    }    else
      Usage(("unknown option " + k).c_str());
  }
  return a;
}

std::string LoadAverage() {
  std::ifstream in("/proc/loadavg");
  std::string a, b, c;
  in >> a >> b >> c;
  return a + " " + b + " " + c;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t k = v.size() / 2;
  return v.size() % 2 ? v[k] : 0.5 * (v[k - 1] + v[k]);
}

struct Row {
  std::string label;
  double az = 0, zen = 0, t = 0;
  CalibrationResult r;
  double cpu_s = 0;  // thread CPU time of Calibrate()
};

double ThreadCpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

// Calibrate() timed in thread CPU time too (robust to a loaded machine).
CalibrationResult Timed(VirtualCalibrator& cal, const fastcal::calib::Vec3& axis, double t, const CalibrationResult* warm, double* cpu_s) {
  const double c0 = ThreadCpuSeconds();
  CalibrationResult r = cal.Calibrate(axis, t, warm);
  *cpu_s = ThreadCpuSeconds() - c0;
  return r;
}
// One function per kind of calibration, so that callgrind can profile one kind (noipa:
// never inlined, and never folded into one by identical-code folding)
// (--toggle-collect=ColdCalibration etc.).
__attribute__((noipa)) CalibrationResult ColdCalibration(VirtualCalibrator& cal, const fastcal::calib::Vec3& axis, double t, double* cpu_s) {
  return Timed(cal, axis, t, nullptr, cpu_s);
}
__attribute__((noipa)) CalibrationResult WarmApexCalibration(VirtualCalibrator& cal, const fastcal::calib::Vec3& axis, double t,
                                                                const CalibrationResult& warm, double* cpu_s) {
  return Timed(cal, axis, t, &warm, cpu_s);
}
__attribute__((noipa)) CalibrationResult WarmTemperatureCalibration(VirtualCalibrator& cal, const fastcal::calib::Vec3& axis, double t,
                                                                       const CalibrationResult& warm, double* cpu_s) {
  return Timed(cal, axis, t, &warm, cpu_s);
}

void Print(const Row& row) {
  const auto& p = row.r.report;
  std::printf(
      "%-5s az %5.1f zen %4.1f T %5.1f: %7.1f ms (cpu %7.1f), %2d it %2d fact (%d LU) %3d krylov %d rounds, %3zu released, verify %6.1f ms "
      "(%d it %d fact) diff %.1e m, shape %.1e m, eq %.1e N%s\n",
      row.label.c_str(), row.az, row.zen, row.t, 1e3 * p.time_s, 1e3 * row.cpu_s, p.iterations, p.factorizations, p.lu_factorizations,
      p.krylov_iterations, p.active_set_rounds, p.released.size(), 1e3 * p.verification_time_s, p.verification_iterations,
      p.verification_factorizations, p.verification_max_diff_m, p.max_shape_error_m, p.equilibrium_residual_n,
      p.converged ? "" : (" FAILED: " + p.message).c_str());
}

void Summarise(const char* what, const std::vector<Row>& rows) {
  if (rows.empty()) return;
  std::vector<double> t, cpu, it, fa, kr, vt;
  for (const Row& r : rows) {
    t.push_back(r.r.report.time_s);
    cpu.push_back(r.cpu_s);
    it.push_back(r.r.report.iterations);
    fa.push_back(r.r.report.factorizations);
    kr.push_back(r.r.report.krylov_iterations);
    vt.push_back(r.r.report.verification_time_s);
  }
  std::printf(
      "%-22s n %2zu: time median %6.1f ms min %6.1f ms max %6.1f ms (cpu median %6.1f ms); Newton it median %.1f, factorisations "
      "median %.1f (total %.0f), Krylov it median %.1f; verification median %.1f ms\n",
      what, rows.size(), 1e3 * Median(t), 1e3 * *std::min_element(t.begin(), t.end()), 1e3 * *std::max_element(t.begin(), t.end()),
      1e3 * Median(cpu), Median(it), Median(fa),
      [&] {
        double s = 0;
        for (double x : fa) s += x;
        return s;
      }(),
      Median(kr), 1e3 * Median(vt));
}

// The benchmark's sequence on `cal`: for every sample apex and base temperature, the
// neighbour cold, the apex warm from it, the apex 5 C warmer warm from that.
void Sequences(VirtualCalibrator& cal, const ReflectorModel& m, const Args& args, std::vector<Row>* cold, std::vector<Row>* apex,
               std::vector<Row>* temp, std::vector<Row>* chain) {
  const std::vector<int>& only = args.samples;
  constexpr double kStepDeg = 11.0 / 300.0 * 180.0 / M_PI;  // 11 m on the 300 m sphere
  const double zeniths[] = {5, 12, 19, 26, 33, 39};
  int sample = 0;
  for (int ring = 0; ring < 6; ++ring)
    for (int j = 0; j < 4; ++j, ++sample) {
      if (!only.empty() && std::find(only.begin(), only.end(), sample) == only.end()) continue;
      const double az = 90.0 * j + 22.5 * ring, zen = zeniths[ring];
      const bool radial = sample % 2 == 0;
      const double qaz = radial ? az : az + kStepDeg / std::sin(zen * M_PI / 180.0);
      const double qzen = radial ? zen - kStepDeg : zen;
      for (const double t0 : {-10.0, 20.0}) {
        Row q{"cold", qaz, qzen, t0, {}};
        q.r = ColdCalibration(cal, Paraboloid(fastcal::models::ParaboloidOf(m.config()), qaz, qzen).axis(), t0, &q.cpu_s);
        Row p{"apex", az, zen, t0, {}};
        p.r = WarmApexCalibration(cal, Paraboloid(fastcal::models::ParaboloidOf(m.config()), az, zen).axis(), t0, q.r, &p.cpu_s);
        Row pt{"temp", az, zen, t0 + 5.0, {}};
        pt.r = WarmTemperatureCalibration(cal, Paraboloid(fastcal::models::ParaboloidOf(m.config()), az, zen).axis(), t0 + 5.0, p.r, &pt.cpu_s);
        std::vector<CalibrationResult> along = {p.r, pt.r};
        for (int c = 0; c < args.chain; ++c) {
          const double t = t0 + 5.0 * (c + 2);
          std::vector<const CalibrationResult*> prev;
          for (size_t b = along.size() - std::min<size_t>(along.size(), args.predictor_degree + 1); b < along.size(); ++b)
            prev.push_back(&along[b]);
          const CalibrationResult start = fastcal::calib::ExtrapolateAlongTemperature(m.structure(), prev, t);
          Row pc{"chain", az, zen, t, {}};
          pc.r = WarmTemperatureCalibration(cal, Paraboloid(fastcal::models::ParaboloidOf(m.config()), az, zen).axis(), t, start, &pc.cpu_s);
          along.push_back(pc.r);
          chain->push_back(std::move(pc));
        }
        cold->push_back(std::move(q));
        apex->push_back(std::move(p));
        temp->push_back(std::move(pt));
      }
    }
}

}  // namespace

int main(int argc, char** argv) {
  const Args args = Parse(argc, argv);
  // Single-threaded timings: OpenBLAS (under UMFPACK/CHOLMOD) and OpenMP (CHOLMOD) read
  // their thread counts when loaded, so set them and re-execute this program unless the
  // caller chose.
  if (!std::getenv("OPENBLAS_NUM_THREADS") || !std::getenv("OMP_NUM_THREADS")) {
    setenv("OPENBLAS_NUM_THREADS", "1", 0);
    setenv("OMP_NUM_THREADS", "1", 0);
    execv("/proc/self/exe", argv);
  }
  std::printf(
      "OPENBLAS_NUM_THREADS=%s OMP_NUM_THREADS=%s; options: reuse_factorization %d, keep_factorization_between_calls %d, "
      "reduced_preconditioner %d, geometric_predictor %d, max_krylov_forcing %g, verification.max_cg_iterations %d\n",
      std::getenv("OPENBLAS_NUM_THREADS"), std::getenv("OMP_NUM_THREADS"), args.options.reuse_factorization,
      args.options.keep_factorization_between_calls, args.options.reduced_preconditioner, args.options.geometric_predictor,
      args.options.max_krylov_forcing, args.options.verification.max_cg_iterations);
  std::printf("load average at start: %s\n", LoadAverage().c_str());
  const ReflectorModel m = ReflectorModel::Load(args.model);
  VirtualCalibrator cal(m, args.options);

  std::vector<Row> cold, apex, temp, chain;
  Sequences(cal, m, args, &cold, &apex, &temp, &chain);
  for (size_t k = 0; k < cold.size(); ++k) {
    Print(cold[k]), Print(apex[k]), Print(temp[k]);
    for (int c = 0; c < args.chain; ++c) Print(chain[k * args.chain + c]);
  }

  std::vector<Row> warm(apex);
  warm.insert(warm.end(), temp.begin(), temp.end());
  auto at = [](const std::vector<Row>& rows, double t0) {
    std::vector<Row> out;
    for (const Row& r : rows)
      if (r.t == t0) out.push_back(r);
    return out;
  };
  std::printf("\n");
  Summarise("cold (neighbours)", cold);
  Summarise("warm, apex step, -10 C", at(apex, -10.0));
  Summarise("warm, apex step, 20 C", at(apex, 20.0));
  Summarise("warm, apex step", apex);
  Summarise("warm, -10 -> -5 C", at(temp, -5.0));
  Summarise("warm, 20 -> 25 C", at(temp, 25.0));
  Summarise("warm, temperature step", temp);
  Summarise("warm, all", warm);
  std::vector<Row> rim;  // the entries near the 40 deg rim of the apex domain
  for (const Row& r : warm)
    if (r.zen >= 35.0) rim.push_back(r);
  if (!rim.empty()) Summarise("warm, zenith >= 35 deg", rim);
  if (!chain.empty()) {
    Summarise("chain steps", chain);
    std::vector<Row> chain_rim;
    for (const Row& r : chain)
      if (r.zen >= 35.0) chain_rim.push_back(r);
    Summarise("chain steps, zenith >= 35", chain_rim);
    std::vector<double> rounds;
    for (const Row& r : chain) rounds.push_back(r.r.report.active_set_rounds);
    double total_cpu = 0, total_it = 0, total_kr = 0;
    for (const Row& r : chain) total_cpu += r.cpu_s, total_it += r.r.report.iterations, total_kr += r.r.report.krylov_iterations;
    std::printf("chain steps (predictor degree %d): %zu calibrations, cpu total %.1f ms, Newton it total %.0f, Krylov it total %.0f, rounds median %.1f\n",
                args.predictor_degree, chain.size(), 1e3 * total_cpu, total_it, total_kr, Median(rounds));
  }
  int unsafe = 0, released_stress = 0;
  for (const Row& r : warm) {
    unsafe += !r.r.report.safe;
    for (const auto& rn : r.r.report.released) released_stress += rn.limit == fastcal::calib::NodeStatus::kMaxMainStress;
  }
  std::printf("warm: %d unsafe; %d node releases at the main-cable stress limit\n", unsafe, released_stress);
  int failed = 0;
  for (const Row& r : cold) failed += !r.r.report.converged;
  for (const Row& r : warm) failed += !r.r.report.converged;
  for (const Row& r : chain) failed += !r.r.report.converged;
  double worst_shape = 0, worst_verify = 0;
  std::vector<Row> checked(warm);
  checked.insert(checked.end(), chain.begin(), chain.end());
  for (const Row& r : checked) {
    worst_shape = std::max(worst_shape, r.r.report.max_shape_error_m);
    worst_verify = std::max(worst_verify, r.r.report.verification_max_diff_m);
  }
  std::printf("warm and chain: %d failed (cold included), worst tracking shape error %.2e m, worst verification diff %.2e m\n", failed, worst_shape, worst_verify);
  std::vector<double> tw, cw;
  for (const Row& r : warm) tw.push_back(r.r.report.time_s), cw.push_back(r.cpu_s);
  const double entries = 4101.0 * 11.0;
  std::printf(
      "extrapolated build: %.0f entries x median warm %.1f ms wall (%.1f ms cpu) / 2 threads = %.1f min wall "
      "(%.1f min cpu) (assumes every entry is warm-started, the warm mix above is representative, 2 independent "
      "chains scale perfectly on 2 free cores, no I/O)\n",
      entries, 1e3 * Median(tw), 1e3 * Median(cw), entries * Median(tw) / 2.0 / 60.0, entries * Median(cw) / 2.0 / 60.0);

  std::vector<const Row*> all;
  for (const auto* rows : {&cold, &apex, &temp, &chain})
    for (const Row& r : *rows) all.push_back(&r);
  if (!args.dump.empty()) {
    std::ofstream out(args.dump);
    out.precision(17);
    for (const Row* r : all) {
      out << r->label << ' ' << r->az << ' ' << r->zen << ' ' << r->t;
      for (int i = 0; i < r->r.strokes_m.size(); ++i) out << ' ' << r->r.strokes_m[i];
      out << '\n';
    }
    std::printf("strokes written to %s\n", args.dump.c_str());
  }
  if (!args.compare.empty()) {
    std::ifstream in(args.compare);
    std::string line;
    double worst = 0;
    size_t k = 0;
    for (; std::getline(in, line) && k < all.size(); ++k) {
      std::istringstream ls(line);
      std::string label;
      double a, z, t;
      ls >> label >> a >> z >> t;
      for (int i = 0; i < all[k]->r.strokes_m.size(); ++i) {
        double v;
        ls >> v;
        worst = std::max(worst, std::abs(v - all[k]->r.strokes_m[i]));
      }
    }
    std::printf("largest stroke difference to %s over %zu calibrations: %.3e m\n", args.compare.c_str(), k, worst);
  }
  if (args.determinism) {
    VirtualCalibrator cal2(m, args.options);
    std::vector<Row> cold2, apex2, temp2, chain2;
    Sequences(cal2, m, args, &cold2, &apex2, &temp2, &chain2);
    double worst = 0;
    for (size_t k = 0; k < cold.size(); ++k) {
      worst = std::max(worst, (cold2[k].r.strokes_m - cold[k].r.strokes_m).lpNorm<Eigen::Infinity>());
      worst = std::max(worst, (apex2[k].r.strokes_m - apex[k].r.strokes_m).lpNorm<Eigen::Infinity>());
      worst = std::max(worst, (temp2[k].r.strokes_m - temp[k].r.strokes_m).lpNorm<Eigen::Infinity>());
    }
    for (size_t k = 0; k < chain.size(); ++k)
      worst = std::max(worst, (chain2[k].r.strokes_m - chain[k].r.strokes_m).lpNorm<Eigen::Infinity>());
    std::printf("determinism: same sequence on a fresh calibrator, max |dS| = %.3e m (%s)\n", worst,
                worst == 0 ? "bit-identical" : "DIFFERS");
  }
  std::printf("load average at end: %s\n", LoadAverage().c_str());
  return failed ? 1 : 0;
}
