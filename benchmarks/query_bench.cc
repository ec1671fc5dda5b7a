// Query latency and throughput, database open time and resident memory, on a
// full-size synthetic database (benchmarks/synthetic_full_database.h).
//
// Usage: query_bench [--db PATH] [--queries N] [--keep] [--open-only] [--open-threads N] [--edge-released-radius-edges R]
//                    [--edge-gap-radius-edges G] [--edge-coupling-radius-spacings C] [--dump-bits FILE | --compare-bits FILE]
//                    [--bits-only]
//   --open-only: measure the open (time, its breakdown, memory) and stop;
//   --dump-bits FILE: write a hash of the strokes (QueryAxisInto) and of the strokes and
//     rates (QueryRateInto) of every method at a fixed set of apexes (the tracking path,
//     random apexes, standard paraboloids at and between knots, points on triangle edges)
//     to FILE; --compare-bits FILE: compare them with FILE (written by another build) and
//     report every query whose bits differ (exit status 3 if any); --bits-only: stop after that;
//   --edge-released-radius-edges / --edge-gap-radius-edges: the edge-model fit's
//     (interp::EdgeModelOptions; 0 turns the released branches / local gaps off);
//   --edge-coupling-radius-spacings: the coupling through the net's radius (0: off);
//   --open-threads N: worker threads of the open (default 0: all cores).
#include "benchmarks/bench_util.h"
#include "benchmarks/synthetic_full_database.h"
#include "calib/database_header.h"
#include "database/database.h"
#include "interp/interpolator.h"
#include "mesh/layout_generator.h"

#include <omp.h>
#include <unistd.h>
#if __has_include(<valgrind/callgrind.h>)
#include <valgrind/callgrind.h>
#else
#define CALLGRIND_START_INSTRUMENTATION
#endif

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>

using namespace fastcal;
using Clock = std::chrono::steady_clock;

namespace {

// Threads of this process (/proc/self/status), to show the open leaves none behind.
int ThreadCount() { return static_cast<int>(util::ProcStatusField("Threads")); }

// FNV-1a of the bytes of n doubles (bit-for-bit comparisons between builds).
std::uint64_t HashDoubles(const double* x, int n, std::uint64_t h = 1469598103934665603ull) {
  const unsigned char* b = reinterpret_cast<const unsigned char*>(x);
  for (size_t i = 0; i < static_cast<size_t>(n) * sizeof(double); ++i) h = (h ^ b[i]) * 1099511628211ull;
  return h;
}

// One line per (apex, method): kind, index, method, status of QueryAxisInto, the hash of
// its strokes, the hash of QueryRateInto's strokes and of its rates (0 when refused).
std::vector<std::string> BitLines(const interp::Interpolator& ip, int tracking_queries) {
  std::vector<std::string> lines;
  const auto& L = ip.header().layout;
  const auto& tk = ip.header().temperatures_c;
  struct Apex {
    std::string kind;
    Eigen::Vector3d axis;
    double t_c;
  };
  std::vector<Apex> apexes;
  for (int k = 0; k < tracking_queries; ++k)
    apexes.push_back(
        {"tracking", geometry::AxisFromPointing(20.0 + 0.005 * k, 2.0 + 36.0 * k / tracking_queries), 5.0 + 10.0 * k / tracking_queries});
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> uaz(0, 360), ucos(std::cos(40 * M_PI / 180), 1), u01(0, 1);
  for (int k = 0; k < 2000; ++k) {
    const double zen = std::acos(ucos(rng)) * 180 / M_PI;
    apexes.push_back({"random", geometry::AxisFromPointing(uaz(rng), zen), tk.front() + (tk.back() - tk.front()) * u01(rng)});
  }
  const int np = static_cast<int>(L.points.size()), nt = static_cast<int>(tk.size());
  for (int p = 0; p < np; p += std::max(1, np / 600)) {
    apexes.push_back({"point_at_knot", L.points[p].direction, tk[p % nt]});
    if (nt >= 2) apexes.push_back({"point_between_knots", L.points[p].direction, 0.5 * (tk[p % (nt - 1)] + tk[p % (nt - 1) + 1])});
  }
  const int nt_tri = static_cast<int>(L.triangles.size());
  for (int t = 0; t < nt_tri; t += std::max(1, nt_tri / 600))
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d a = L.points[L.triangles[t][k]].direction, b = L.points[L.triangles[t][(k + 1) % 3]].direction;
      apexes.push_back({"edge", (a + u01(rng) * (b - a)).normalized(), tk.front() + (tk.back() - tk.front()) * u01(rng)});
    }
  interp::QueryResult r, rr;
  Eigen::VectorXd rate;
  for (size_t i = 0; i < apexes.size(); ++i)
    for (const interp::Method m : {interp::Method::kInitial, interp::Method::kImproved, interp::Method::kEdgeModel}) {
      const Apex& x = apexes[i];
      ip.QueryAxisInto(x.axis, x.t_c, m, &r);
      const Eigen::Vector3d dp = 1e-4 * x.axis.unitOrthogonal() + 0.3e-4 * x.axis.cross(x.axis.unitOrthogonal());
      ip.QueryRateInto(x.axis, dp, x.t_c, 1e-3, m, &rr, &rate);
      const bool ok = r.ok() && rr.ok();
      std::ostringstream os;
      os << x.kind << ' ' << i << ' ' << interp::MethodName(m) << ' ' << static_cast<int>(r.status) << ' '
         << (ok ? HashDoubles(r.strokes_m.data(), ip.num_actuators()) : 0) << ' '
         << (ok ? HashDoubles(rr.strokes_m.data(), ip.num_actuators()) : 0) << ' '
         << (ok ? HashDoubles(rate.data(), ip.num_actuators()) : 0);
      lines.push_back(os.str());
    }
  return lines;
}

// One symbol per (mode, method) around the timed query, so that valgrind's callgrind
// counts each one's instructions apart (load-independent; perf's hardware counters are
// not available on every machine): valgrind --tool=callgrind --instr-atstart=no
// --collect-atstart=no --toggle-collect='*CountedQuery*' query_bench ..., then
// callgrind_annotate --inclusive=yes (the instrumentation starts after the edge-model fit).
template <bool kTracking, interp::Method kMethod>
__attribute__((noinline)) void CountedQuery(const interp::Interpolator& ip, const Eigen::Vector3d& axis, double t_c,
                                            interp::QueryResult* r) {
  ip.QueryAxisInto(axis, t_c, kMethod, r);
  asm volatile("" ::: "memory");  // no tail call: the query runs inside this frame (callgrind's toggle)
}
using CountedQueryFn = void (*)(const interp::Interpolator&, const Eigen::Vector3d&, double, interp::QueryResult*);
CountedQueryFn CountedQueryFor(bool tracking, interp::Method m) {
  switch (m) {
    case interp::Method::kImproved:
      return tracking ? CountedQuery<true, interp::Method::kImproved> : CountedQuery<false, interp::Method::kImproved>;
    case interp::Method::kEdgeModel:
      return tracking ? CountedQuery<true, interp::Method::kEdgeModel> : CountedQuery<false, interp::Method::kEdgeModel>;
    case interp::Method::kInitial:
      break;
  }
  return tracking ? CountedQuery<true, interp::Method::kInitial> : CountedQuery<false, interp::Method::kInitial>;
}

}  // namespace

int main(int argc, char** argv) {
  std::string path = (std::filesystem::temp_directory_path() / "fastcal_query_bench.h5").string();
  int queries = 20000;
  bool keep = false, open_only = false, bits_only = false;
  std::string dump_bits, compare_bits;
  int open_threads = 0;
  fastcal::interp::EdgeModelOptions edge;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--db") && i + 1 < argc)
      path = argv[++i];
    else if (!std::strcmp(argv[i], "--queries") && i + 1 < argc)
      queries = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--keep"))
      keep = true;
    else if (!std::strcmp(argv[i], "--open-only"))
      open_only = true;
    else if (!std::strcmp(argv[i], "--dump-bits") && i + 1 < argc)
      dump_bits = argv[++i];
    else if (!std::strcmp(argv[i], "--compare-bits") && i + 1 < argc)
      compare_bits = argv[++i];
    else if (!std::strcmp(argv[i], "--bits-only"))
      bits_only = true;
    else if (!std::strcmp(argv[i], "--open-threads") && i + 1 < argc)
      open_threads = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--edge-released-radius-edges") && i + 1 < argc)
      edge.released_radius_edges = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--edge-gap-radius-edges") && i + 1 < argc)
      edge.gap_radius_edges = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--edge-coupling-radius-spacings") && i + 1 < argc)
      edge.coupling_radius_spacings = std::atof(argv[++i]);
    else {
      std::fprintf(
          stderr,
          "usage: query_bench [--db PATH] [--queries N] [--keep] [--open-only] [--open-threads N] [--edge-released-radius-edges R] "
          "[--edge-gap-radius-edges G] [--edge-coupling-radius-spacings C] [--dump-bits FILE | --compare-bits FILE] [--bits-only]\n");
      return 2;
    }
  }
  std::printf("query_bench: load average %.2f\n", fastcal::bench::LoadAverage());
  if (!std::filesystem::exists(path)) {
    const auto t0 = Clock::now();
    fastcal::bench::WriteFullSizeSyntheticDatabase(path);
    std::printf("wrote the synthetic database %s (%.0f MB) in %.1f s; measuring in a fresh process\n", path.c_str(),
                std::filesystem::file_size(path) / 1048576.0, std::chrono::duration<double>(Clock::now() - t0).count());
    std::fflush(stdout);
    // Open and measure in a fresh process, so that the memory figure is the reader's alone.
    std::vector<std::string> args = {
        argv[0], "--db", path, "--queries", std::to_string(queries), "--open-threads", std::to_string(open_threads),
        "--edge-released-radius-edges", std::to_string(edge.released_radius_edges), "--edge-gap-radius-edges", std::to_string(edge.gap_radius_edges),
        "--edge-coupling-radius-spacings", std::to_string(edge.coupling_radius_spacings)};
    if (keep) args.push_back("--keep");
    if (open_only) args.push_back("--open-only");
    std::vector<char*> cargs;
    for (auto& a : args) cargs.push_back(a.data());
    cargs.push_back(nullptr);
    execv(argv[0], cargs.data());
    std::perror("execv");
    return 1;
  }
  const double rss0 = bench::RssMb();
  const int threads_before = ThreadCount();
  const auto t_open = Clock::now();
  interp::OpenSummary open_summary;
  interp::OpenOptions open_options;
  open_options.threads = open_threads;
  open_options.edge_model = edge;
  {
    std::string why;
    if (!edge.Check(&why)) {
      std::fprintf(stderr, "query_bench: %s\n", why.c_str());
      return 2;
    }
  }
  std::printf("edge-model options: released_radius_edges %g, gap_radius_edges %g, coupling_radius_spacings %g\n", edge.released_radius_edges,
              edge.gap_radius_edges, edge.coupling_radius_spacings);
  const auto ip = interp::Interpolator::Open(path, open_options, &open_summary);
  const double open_s = std::chrono::duration<double>(Clock::now() - t_open).count();
  const double rss1 = bench::RssMb();
  std::printf("open: %.2f s, resident memory %.0f MB (tables %.0f MB; %.0f MB before opening); load average %.2f\n", open_s, rss1,
              ip->table_bytes() / 1048576.0, rss0, fastcal::bench::LoadAverage());
  std::printf("  %s\n", open_summary.BriefReport().c_str());
  std::printf("  threads of the process: %d before the open, %d after\n", threads_before, ThreadCount());
  if (open_only) return 0;
  // The edge model is fitted on its first use (not by the open): fitted here, before the
  // timed queries, so that no query sample holds the fit.
  const auto t_fit = Clock::now();
  ip->FitEdgeModelNow();
  std::printf("  edge-model fit (on first use, not part of the open): %.2f s, tables now %.0f MB, resident memory %.0f MB\n  %s\n",
              std::chrono::duration<double>(Clock::now() - t_fit).count(), ip->table_bytes() / 1048576.0, bench::RssMb(),
              ip->edge_model().summary.BriefReport().c_str());
  if (!dump_bits.empty() || !compare_bits.empty()) {
    const std::vector<std::string> lines = BitLines(*ip, 2000);
    if (!dump_bits.empty()) {
      std::ofstream out(dump_bits);
      for (const auto& l : lines) out << l << '\n';
      if (!out) {
        std::fprintf(stderr, "query_bench: cannot write %s\n", dump_bits.c_str());
        return 1;
      }
      std::printf("bits: %zu (apex, method) hashes written to %s\n", lines.size(), dump_bits.c_str());
    } else {
      std::ifstream in(compare_bits);
      if (!in) {
        std::fprintf(stderr, "query_bench: cannot read %s\n", compare_bits.c_str());
        return 1;
      }
      std::vector<std::string> old;
      for (std::string l; std::getline(in, l);) old.push_back(l);
      size_t differ = 0;
      for (size_t i = 0; i < std::max(old.size(), lines.size()); ++i)
        if (i >= old.size() || i >= lines.size() || old[i] != lines[i]) {
          if (++differ <= 20)
            std::printf("bits differ: old '%s' new '%s'\n", i < old.size() ? old[i].c_str() : "-",
                        i < lines.size() ? lines[i].c_str() : "-");
        }
      std::printf("bits: %zu (apex, method) hashes compared with %s: %zu differ\n", lines.size(), compare_bits.c_str(), differ);
      if (differ) return 3;
    }
    if (bits_only) return 0;
  }

  // Under callgrind started with --instr-atstart=no (the open and the fit uninstrumented),
  // the instrumentation starts here; a no-op otherwise.
  CALLGRIND_START_INSTRUMENTATION;
  // Random apexes over the cap and random temperatures inside the range.
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> uaz(0, 360), ucos(std::cos(40 * M_PI / 180), 1), ut(-10, 40);
  std::vector<Eigen::Vector3d> axes(queries);
  std::vector<double> temps(queries);
  for (int k = 0; k < queries; ++k) {
    const double zen = std::acos(ucos(rng)) * 180 / M_PI;
    axes[k] = geometry::AxisFromPointing(uaz(rng), zen);
    temps[k] = ut(rng);
  }
  // The three methods, interleaved: rounds of blocks of queries, one block per method
  // in turn, so that the load of the shared machine hits all three alike; per method the
  // median and p99 latency, and the user-space instructions per query (perf counter:
  // independent of the load; "n/a" where perf events are not allowed).
  const std::vector<interp::Method> methods = {interp::Method::kImproved, interp::Method::kEdgeModel, interp::Method::kInitial};
  const int rounds = 10, block = std::max(1, queries / rounds);
  // Tracking: consecutive queries along a slow path across the cap (the controller's
  // case: the apex moves ~0.004 deg per 0.5 s cycle; here 0.005 deg per query, so the
  // path crosses many triangles), the temperature drifting slowly: the triangle's data
  // stay in cache between cycles. Random: apexes over the cap and temperatures inside
  // the range (cold cache).
  for (const bool tracking : {true, false}) {
    std::vector<std::vector<double>> lat(methods.size());
    std::vector<double> instr(methods.size(), 0.0);
    std::vector<int> refused(methods.size(), 0);
    bool counted = true;
    for (int round = 0; round < rounds; ++round)
      for (size_t m = 0; m < methods.size(); ++m) {
        interp::QueryResult r;
        const CountedQueryFn query = CountedQueryFor(tracking, methods[m]);
        fastcal::bench::InstructionCounter ic;
        for (int i = 0; i < block; ++i) {
          const int k = round * block + i;
          Eigen::Vector3d axis;
          double t_c;
          if (tracking) {
            axis = geometry::AxisFromPointing(20.0 + 0.005 * k, 2.0 + 36.0 * k / (rounds * block));
            t_c = 5.0 + 10.0 * k / (rounds * block);
          } else {
            axis = axes[k % queries];
            t_c = temps[k % queries];
          }
          const auto t0 = Clock::now();
          query(*ip, axis, t_c, &r);
          lat[m].push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
          refused[m] += r.ok() ? 0 : 1;
        }
        const double n = ic.Read();
        if (n < 0) counted = false;
        instr[m] += n;
      }
    std::vector<double> median(methods.size());
    for (size_t m = 0; m < methods.size(); ++m) {
      std::sort(lat[m].begin(), lat[m].end());
      const size_t n = lat[m].size();
      median[m] = lat[m][n / 2];
      std::printf(
          "%-10s %s, single thread: median %.1f us, p99 %.1f us, max %.1f us over %zu queries (%d refused); instructions/query %s "
          "(incl. timing)\n",
          interp::MethodName(methods[m]), tracking ? "tracking (warm cache)" : "random apexes (cold cache)", median[m],
          lat[m][static_cast<size_t>(0.99 * n)], lat[m].back(), n, refused[m],
          counted ? fmt::format("{:.0f}", instr[m] / n).c_str() : "n/a");
    }
    std::printf("  %s: edge-model / improved: median latency %.3f, instructions %s\n", tracking ? "tracking" : "random",
                median[1] / median[0], counted ? fmt::format("{:.3f}", instr[1] / instr[0]).c_str() : "n/a");
  }
  for (int threads : {1, 2}) {
    const auto t0 = Clock::now();
#pragma omp parallel num_threads(threads)
    {
      interp::QueryResult r;
#pragma omp for schedule(static)
      for (int k = 0; k < queries; ++k) ip->QueryAxisInto(axes[k], temps[k], interp::Method::kImproved, &r);
    }
    const double s = std::chrono::duration<double>(Clock::now() - t0).count();
    std::printf("throughput, %d thread%s: %.0f queries/s\n", threads, threads > 1 ? "s" : "", queries / s);
  }
  std::printf("load average after: %.2f\n", fastcal::bench::LoadAverage());
  if (!keep) std::filesystem::remove(path);
  return 0;
}
