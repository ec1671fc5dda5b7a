// Query latency and throughput, database open time and resident memory, on a
// full-size synthetic database (benchmarks/synthetic_full_database.h).
//
// Usage: query_bench [--db PATH] [--queries N] [--keep] [--open-only] [--open-threads N] [--edge-released-radius-edges R]
//                    [--edge-gap-radius-edges G] [--edge-coupling-radius-spacings C]
//   --open-only: measure the open (time, its breakdown, memory) and stop;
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

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <fmt/format.h>

using namespace fastcal;
using Clock = std::chrono::steady_clock;

namespace {

// Threads of this process (/proc/self/status), to show the open leaves none behind.
int ThreadCount() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("Threads:", 0) == 0) return std::stoi(line.substr(8));
  return -1;
}

}  // namespace

int main(int argc, char** argv) {
  std::string path = (std::filesystem::temp_directory_path() / "fastcal_query_bench.h5").string();
  int queries = 20000;
  bool keep = false, open_only = false;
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
    else if (!std::strcmp(argv[i], "--open-threads") && i + 1 < argc)
      open_threads = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--edge-released-radius-edges") && i + 1 < argc)
      edge.released_radius_edges = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--edge-gap-radius-edges") && i + 1 < argc)
      edge.gap_radius_edges = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--edge-coupling-radius-spacings") && i + 1 < argc)
      edge.coupling_radius_spacings = std::atof(argv[++i]);
    else {
      std::fprintf(stderr,
                   "usage: query_bench [--db PATH] [--queries N] [--keep] [--open-only] [--open-threads N] [--edge-released-radius-edges R] "
                   "[--edge-gap-radius-edges G] [--edge-coupling-radius-spacings C]\n");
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
          ip->QueryAxisInto(axis, t_c, methods[m], &r);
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
