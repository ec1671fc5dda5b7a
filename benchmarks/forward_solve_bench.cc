// Forward-solve benchmark: our EquilibriumSolver against CalculiX (ccx) on the full
// FAST model with the ear plates fixed (the same problem in both programs), and ours
// alone on the default model (elastic ring-girder frame on pillars).
//   problem 1: one solve from the base state to T = -10 C (strokes S0);
//   problem 2: one solve from the base state after stroke changes on 300 actuators
//              (seeded random choice; change uniform in [-0.3, 0.3] m), T = T0.
// Ours: the solver is constructed once; each repeat times Solve() only, from a fresh
// State (u = 0, the base state). ccx: the exported deck is solved --ccx-repeat times;
// the time is the wall time of the whole ccx process (input, solve, output). Both
// sides also report CPU time (ours: the process's; ccx: the child's), whose ratio
// depends less on what else the shared machine runs than the wall-time ratio.
//
// Usage: forward_solve_bench [--repeat N] [--ccx-repeat M] [--seed S] [--ccx PATH]
//                            [--workdir DIR] [--model TOML]
// The decks and ccx's outputs stay in DIR (default: a new directory under /tmp).
#include "benchmarks/bench_util.h"
#include "fem/ccx/ccx_deck.h"
#include "fem/ccx/ccx_results.h"
#include "fem/equilibrium.h"
#include "models/model_variant.h"
#include "models/reflector_model.h"

#include <sys/resource.h>
#include <unistd.h>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <memory>
#include <random>
#include <string>
#include <vector>

namespace {

namespace fs = std::filesystem;
using fastcal::ccx::CcxDisplacements;
using fastcal::ccx::CcxRunOptions;
using fastcal::ccx::CcxRunSummary;
using fastcal::fem::CableResponse;
using fastcal::fem::EquilibriumSolver;
using fastcal::fem::EquilibriumSummary;
using fastcal::fem::LoadCase;
using fastcal::fem::State;
using fastcal::fem::Structure;
using fastcal::models::ReflectorModel;

// The ccx that CMake found, else "ccx" from PATH.
std::string DefaultCcx() {
  const std::string p = FASTCAL_CCX;
  return (p.empty() || p.find("NOTFOUND") != std::string::npos) ? std::string("ccx") : p;
}

struct Args {
  int repeat = 15;
  int ccx_repeat = 5;
  unsigned seed = 12345;
  std::string ccx = DefaultCcx();
  std::string workdir;
  std::string model;
};

[[noreturn]] void Usage(const char* why) {
  std::fprintf(stderr,
               "forward_solve_bench: %s\nusage: forward_solve_bench [--repeat N] [--ccx-repeat M] [--seed S] [--ccx PATH] "
               "[--workdir DIR] [--model TOML]\n",
               why);
  std::exit(2);
}

Args Parse(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string k = argv[i];
    if (k == "--help" || k == "-h") Usage("forward solve timings, ours vs ccx");
    if (i + 1 >= argc) Usage(("missing value for " + k).c_str());
    const std::string v = argv[++i];
    try {
      if (k == "--repeat")
        a.repeat = std::stoi(v);
      else if (k == "--ccx-repeat")
        a.ccx_repeat = std::stoi(v);
      else if (k == "--seed")
        a.seed = static_cast<unsigned>(std::stoul(v));
      else if (k == "--ccx")
        a.ccx = v;
      else if (k == "--workdir")
        a.workdir = v;
      else if (k == "--model")
        a.model = v;
      else
        Usage(("unknown option " + k).c_str());
    } catch (const std::logic_error&) {
      Usage(("bad value '" + v + "' for " + k).c_str());
    }
  }
  if (a.repeat < 1 || a.ccx_repeat < 0) Usage("--repeat must be >= 1 and --ccx-repeat >= 0");
  return a;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// CPU time used by this process so far (all threads): less sensitive than wall time to
// other processes competing for the cores.
double ProcessCpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

// CPU time (user + system) of the waited-for child processes so far (ccx, through /bin/sh).
double ChildrenCpuSeconds() {
  rusage ru;
  getrusage(RUSAGE_CHILDREN, &ru);
  return ru.ru_utime.tv_sec + 1e-6 * ru.ru_utime.tv_usec + ru.ru_stime.tv_sec + 1e-6 * ru.ru_stime.tv_usec;
}

struct OursResult {
  std::vector<double> times_s;
  std::vector<double> cpu_times_s;  // CPU time of the whole process (all threads) per solve
  EquilibriumSummary summary;       // of the last repeat
  State state;
};

// warm: one solver, factorised at the base state before each repeat (untimed), as a
// solver kept ready at the base state is used. cold: a new solver per repeat (the
// symbolic analysis untimed), so the solve pays for its numeric factorisation.
OursResult TimeOurs(const ReflectorModel& m, const LoadCase& target, int repeat, bool warm) {
  OursResult r;
  auto solver = std::make_unique<EquilibriumSolver>(m.structure());
  const LoadCase base = m.BaseLoadCase();
  for (int k = 0; k < repeat; ++k) {
    State st;
    if (warm)
      solver->Prepare(base, st);
    else
      solver = std::make_unique<EquilibriumSolver>(m.structure());
    const double c0 = ProcessCpuSeconds();
    const auto t0 = std::chrono::steady_clock::now();
    const EquilibriumSummary sum = solver->Solve(base, target, &st);
    r.times_s.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    r.cpu_times_s.push_back(ProcessCpuSeconds() - c0);
    if (!sum.converged) {
      std::fprintf(stderr, "our solve did not converge: %s\n", sum.BriefReport().c_str());
      std::exit(1);
    }
    r.summary = sum;
    r.state = st;
  }
  return r;
}

struct CcxResult {
  std::vector<double> times_s;
  std::vector<double> cpu_times_s;  // CPU time of the ccx process (all its threads)
  double max_diff_m = 0, median_diff_m = 0;
  int slack = 0;
};

CcxResult TimeCcx(const ReflectorModel& m, const LoadCase& target, const State& ours, const Args& a, const std::string& job) {
  CcxResult r;
  const Structure& s = m.structure();
  {
    std::ofstream deck(a.workdir + "/" + job + ".inp");
    fastcal::ccx::WriteCcxDeck(s, target, fastcal::ccx::CcxDeckOptions{}, deck);
  }
  fastcal::ccx::CcxRunOptions o;
  o.ccx_path = a.ccx;
  o.directory = a.workdir;
  o.job = job;
  o.threads = 2;
  for (int k = 0; k < a.ccx_repeat; ++k) {
    const double c0 = ChildrenCpuSeconds();
    const fastcal::ccx::CcxRunSummary sum = fastcal::ccx::RunCcx(o);
    r.cpu_times_s.push_back(ChildrenCpuSeconds() - c0);
    if (!sum.ok) {
      std::fprintf(stderr, "%s\n", sum.BriefReport().c_str());
      std::exit(1);
    }
    r.times_s.push_back(sum.wall_time_s);
  }
  const int nn = static_cast<int>(s.nodes.size());
  const fastcal::ccx::CcxDisplacements d = fastcal::ccx::ReadCcxDisplacements(a.workdir + "/" + job + ".dat", nn + s.num_anchors);
  const State theirs = fastcal::ccx::StateFromCcx(s, d);
  std::vector<double> diffs;
  for (int i = 0; i < nn; ++i)
    if (!(s.nodes[i].fixed[0] && s.nodes[i].fixed[1] && s.nodes[i].fixed[2]))
      diffs.push_back((ours.Position(s, i) - theirs.Position(s, i)).norm());
  r.max_diff_m = *std::max_element(diffs.begin(), diffs.end());
  r.median_diff_m = Median(diffs);
  for (const CableResponse& c : fastcal::fem::CableResponses(s, target, theirs)) r.slack += c.slack ? 1 : 0;
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  // Our solves run OpenBLAS on one thread: CHOLMOD's supernodes here are small, and a
  // second OpenBLAS thread spins (sched_yield) between calls, which on this shared
  // 2-core machine costs the solve more than it gains (2-4x in CPU and wall time of
  // the cold solves when ccx runs in between). OpenBLAS reads OPENBLAS_NUM_THREADS
  // when it is loaded, before main: so the program re-executes itself once with it
  // set (FASTCAL_BENCH_OURS_BLAS_THREADS overrides the 1).
  if (!std::getenv("FASTCAL_BENCH_REEXEC")) {
    const char* ours = std::getenv("FASTCAL_BENCH_OURS_BLAS_THREADS");
    setenv("OPENBLAS_NUM_THREADS", ours ? ours : "1", 1);
    setenv("FASTCAL_BENCH_REEXEC", "1", 1);
    execv("/proc/self/exe", argv);
    std::fprintf(stderr, "forward_solve_bench: could not re-execute itself; OpenBLAS threads as inherited\n");
  }
  // ccx: at most 2 cores, OpenMP and OpenBLAS alike.
  setenv("OMP_NUM_THREADS", "2", 0);
  setenv("OPENBLAS_NUM_THREADS", "2", 1);
  Args a = Parse(argc, argv);
  if (a.model.empty()) a.model = fastcal::models::DefaultModelPath();
  if (a.workdir.empty()) {
    std::string templ = (fs::temp_directory_path() / "fastcal_bench_XXXXXX").string();
    if (!mkdtemp(templ.data())) Usage("cannot create a work directory");
    a.workdir = templ;
  }
  fs::create_directories(a.workdir);

  const std::string fixed_toml = a.workdir + "/model_fixed.toml";
  fastcal::models::WriteModelVariant(a.model, fastcal::models::RingModel::kFixed, fixed_toml);
  std::printf("forward_solve_bench: model %s, repeat %d (ours), %d (ccx, %s, 2 threads), seed %u\nwork directory %s\n", a.model.c_str(),
              a.repeat, a.ccx_repeat, a.ccx.c_str(), a.seed, a.workdir.c_str());
  const ReflectorModel fixed = ReflectorModel::Load(fixed_toml);
  const ReflectorModel frame = ReflectorModel::Load(a.model);

  // Problem 2's strokes: the same actuators and changes for both models.
  const int n = fixed.num_nodes();
  std::mt19937 rng(a.seed);
  std::vector<int> ids(n);
  for (int i = 0; i < n; ++i) ids[i] = i;
  std::shuffle(ids.begin(), ids.end(), rng);
  std::uniform_real_distribution<double> change(-0.3, 0.3);
  Eigen::VectorXd delta = Eigen::VectorXd::Zero(n);
  for (int k = 0; k < 300; ++k) delta[ids[k]] = change(rng);

  struct Problem {
    const char* name;
    LoadCase fixed_case, frame_case;
  };
  const double t0 = fixed.config().reference_temperature_c;
  const Problem problems[] = {
      {"base -> -10 C", fixed.MakeLoadCase(fixed.base_strokes(), -10.0), frame.MakeLoadCase(frame.base_strokes(), -10.0)},
      {"300 strokes +-0.3 m", fixed.MakeLoadCase(fixed.base_strokes() + delta, t0), frame.MakeLoadCase(frame.base_strokes() + delta, t0)},
  };

  std::printf("\n%-12s %-20s %10s %10s %10s %10s %9s %11s %11s %5s %5s %5s %5s %5s %5s %8s %8s %9s\n", "model", "problem", "ours med",
              "ours min", "ccx med", "ccx min", "ccx/ours", "max|dx| m", "med|dx| m", "iter", "slack", "ccx", "fact", "mods", "cg",
              "cpu med", "ccx cpu", "cpu ratio");
  std::printf("%-12s %-20s %10s %10s %10s %10s %9s %11s %11s %5s %5s %5s %5s %5s %5s %8s %8s %9s\n", "", "", "[ms]", "[ms]", "[ms]", "[ms]",
              "", "", "", "", "ours", "slack", "", "", "", "[ms]", "[ms]", "");
  int job = 0;
  const double load_before = fastcal::bench::LoadAverage();
  for (const Problem& p : problems) {
    for (const bool warm : {true, false}) {
      const char* fixed_name = warm ? "fixed warm" : "fixed cold";
      const char* frame_name = warm ? "frame warm" : "frame cold";
      const OursResult ours = TimeOurs(fixed, p.fixed_case, a.repeat, warm);
      const double om = Median(ours.times_s) * 1e3, omin = *std::min_element(ours.times_s.begin(), ours.times_s.end()) * 1e3;
      if (a.ccx_repeat > 0) {
        const CcxResult c = TimeCcx(fixed, p.fixed_case, ours.state, a, "problem" + std::to_string(++job));
        const double cm = Median(c.times_s) * 1e3, cmin = *std::min_element(c.times_s.begin(), c.times_s.end()) * 1e3;
        const double ocpu = Median(ours.cpu_times_s) * 1e3, ccpu = Median(c.cpu_times_s) * 1e3;
        std::printf("%-12s %-20s %10.1f %10.1f %10.1f %10.1f %9.1f %11.2e %11.2e %5d %5d %5d %5d %5d %5d %8.1f %8.1f %9.1f\n", fixed_name,
                    p.name, om, omin, cm, cmin, cm / om, c.max_diff_m, c.median_diff_m, ours.summary.iterations, ours.summary.slack_cables,
                    c.slack, ours.summary.factorizations, ours.summary.factor_modifications, ours.summary.cg_iterations, ocpu, ccpu,
                    ccpu / ocpu);
      } else {
        std::printf("%-12s %-20s %10.1f %10.1f %10s %10s %9s %11s %11s %5d %5d %5s %5d %5d %5d %8.1f\n", fixed_name, p.name, om, omin, "-",
                    "-", "-", "-", "-", ours.summary.iterations, ours.summary.slack_cables, "-", ours.summary.factorizations,
                    ours.summary.factor_modifications, ours.summary.cg_iterations, Median(ours.cpu_times_s) * 1e3);
      }
      const OursResult fr = TimeOurs(frame, p.frame_case, a.repeat, warm);
      std::printf("%-12s %-20s %10.1f %10.1f %10s %10s %9s %11s %11s %5d %5d %5s %5d %5d %5d %8.1f\n", frame_name, p.name,
                  Median(fr.times_s) * 1e3, *std::min_element(fr.times_s.begin(), fr.times_s.end()) * 1e3, "-", "-", "-", "-", "-",
                  fr.summary.iterations, fr.summary.slack_cables, "-", fr.summary.factorizations, fr.summary.factor_modifications,
                  fr.summary.cg_iterations, Median(fr.cpu_times_s) * 1e3);
    }
  }
  const char* ob = std::getenv("FASTCAL_BENCH_OURS_BLAS_THREADS");
  const std::string ours_blas = ob ? ob : "1";
  std::printf("\nload average (1 min) before timing %.2f, after %.2f\n", load_before, fastcal::bench::LoadAverage());
  std::printf(
      "ours: EquilibriumSolver::Solve only, fresh State (u = 0, the base state) each repeat; warm = solver "
      "factorised at the base state beforehand (untimed), cold = new solver, factorisation timed; cpu = process CPU "
      "time of the solve (all threads; OpenBLAS on %s thread(s)); ccx: wall time of "
      "`ccx -i DECK` (OMP_NUM_THREADS=2), ccx cpu = its CPU time (all threads; getrusage of the children), "
      "cpu ratio = ccx cpu / ours cpu; decks in %s\n",
      ours_blas.c_str(), a.workdir.c_str());
  return 0;
}
