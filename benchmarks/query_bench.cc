// Query latency and throughput, database open time and resident memory, on a
// full-size synthetic database (benchmarks/synthetic_full_database.h).
//
// Usage: query_bench [--db PATH] [--queries N] [--keep] [--open-only] [--open-threads N]
//   --open-only: measure the open (time, its breakdown, memory) and stop;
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

using namespace fastcal;
using Clock = std::chrono::steady_clock;

namespace {

double RssMb() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
  return -1;
}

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
    else {
      std::fprintf(stderr, "usage: query_bench [--db PATH] [--queries N] [--keep] [--open-only] [--open-threads N]\n");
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
        argv[0], "--db", path, "--queries", std::to_string(queries), "--open-threads", std::to_string(open_threads)};
    if (keep) args.push_back("--keep");
    if (open_only) args.push_back("--open-only");
    std::vector<char*> cargs;
    for (auto& a : args) cargs.push_back(a.data());
    cargs.push_back(nullptr);
    execv(argv[0], cargs.data());
    std::perror("execv");
    return 1;
  }
  const double rss0 = RssMb();
  const int threads_before = ThreadCount();
  const auto t_open = Clock::now();
  interp::OpenSummary open_summary;
  interp::OpenOptions open_options;
  open_options.threads = open_threads;
  const auto ip = interp::Interpolator::Open(path, open_options, &open_summary);
  const double open_s = std::chrono::duration<double>(Clock::now() - t_open).count();
  const double rss1 = RssMb();
  std::printf("open: %.2f s, resident memory %.0f MB (tables %.0f MB; %.0f MB before opening); load average %.2f\n", open_s, rss1,
              ip->table_bytes() / 1048576.0, rss0, fastcal::bench::LoadAverage());
  std::printf("  %s\n", open_summary.BriefReport().c_str());
  std::printf("  threads of the process: %d before the open, %d after\n", threads_before, ThreadCount());
  if (open_only) return 0;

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
  // Tracking: consecutive queries along a slow path across the cap (the controller's
  // case: the apex moves ~0.004 deg per 0.5 s cycle; here 0.005 deg per query, so the
  // path crosses many triangles), the temperature drifting slowly: the triangle's data
  // stay in cache between cycles.
  {
    interp::QueryResult r;
    std::vector<double> lat(queries);
    int refused = 0, changes = 0, last = -1;
    for (int k = 0; k < queries; ++k) {
      const double zen = 2.0 + 36.0 * k / queries, az = 20.0 + 0.005 * k;
      const Eigen::Vector3d axis = geometry::AxisFromPointing(az, zen);
      const auto t0 = Clock::now();
      ip->QueryAxisInto(axis, 5.0 + 10.0 * k / queries, interp::Method::kImproved, &r);
      lat[k] = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
      refused += r.ok() ? 0 : 1;
      changes += r.triangle != last;
      last = r.triangle;
    }
    std::sort(lat.begin(), lat.end());
    std::printf(
        "improved tracking (warm cache), single thread: median %.1f us, p99 %.1f us, max %.1f us over %d queries "
        "crossing %d triangles (%d refused)\n",
        lat[queries / 2], lat[static_cast<size_t>(0.99 * queries)], lat.back(), queries, changes, refused);
  }
  for (const interp::Method method : {interp::Method::kImproved, interp::Method::kInitial}) {
    interp::QueryResult r;
    for (int k = 0; k < 1000; ++k) ip->QueryAxisInto(axes[k % queries], temps[k % queries], method, &r);  // warm-up
    std::vector<double> lat(queries);
    int refused = 0;
    for (int k = 0; k < queries; ++k) {
      const auto t0 = Clock::now();
      ip->QueryAxisInto(axes[k], temps[k], method, &r);
      lat[k] = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
      refused += r.ok() ? 0 : 1;
    }
    std::sort(lat.begin(), lat.end());
    const char* name = method == interp::Method::kImproved ? "improved" : "initial";
    std::printf(
        "%-8s random apexes (cold cache), single thread: median %.1f us, p99 %.1f us, max %.1f us over %d random queries (%d refused)\n",
        name, lat[queries / 2], lat[static_cast<size_t>(0.99 * queries)], lat.back(), queries, refused);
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
