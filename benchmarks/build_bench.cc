// Database-build benchmark: builds the same sample of the database (a patch of the
// trajectory sphere: SmallLayout with 2 rings = 61 standard paraboloids, x 3
// temperatures) on 1 and on 2 threads in the same run, and reports time per entry,
// entries per second, the file size, the peak memory and the projection to the full
// default database (4101 paraboloids x 11 temperatures = 45111 entries).
//
// Usage: build_bench [--rings N] [--temperatures-c LIST] [--threads LIST]
//   --temperatures-c LIST  the chain's temperatures, comma-separated (default 10,20,30);
//                          a full default database has 11 per apex (-10..40 C by 5 C);
//   --threads LIST         the thread counts to build with, in turn (default 1,2).
#include "benchmarks/bench_util.h"
#include "calib/build.h"
#include "database/database.h"
#include "mesh/layout_generator.h"

#include <sys/resource.h>

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

using namespace fastcal;

namespace {
double ProcessCpuSeconds() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_utime.tv_sec + ru.ru_stime.tv_sec + 1e-6 * (ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
}

std::vector<double> ParseList(const char* flag, const std::string& v) {
  std::vector<double> out;
  std::stringstream ss(v);
  std::string item;
  while (std::getline(ss, item, ',')) {
    char* end = nullptr;
    const double x = std::strtod(item.c_str(), &end);
    if (item.empty() || *end != '\0') {
      std::fprintf(stderr, "build_bench: %s: '%s' is not a number\n", flag, item.c_str());
      std::exit(2);
    }
    out.push_back(x);
  }
  if (out.empty()) {
    std::fprintf(stderr, "build_bench: %s: empty list\n", flag);
    std::exit(2);
  }
  return out;
}
}  // namespace

int main(int argc, char** argv) {
  int rings = 2;
  std::vector<double> temps = {10.0, 20.0, 30.0};
  std::vector<double> thread_counts = {1, 2};
  for (int i = 1; i < argc; ++i) {
    const bool has_value = i + 1 < argc;
    if (!std::strcmp(argv[i], "--rings") && has_value)
      rings = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--temperatures-c") && has_value)
      temps = ParseList("--temperatures-c", argv[++i]);
    else if (!std::strcmp(argv[i], "--threads") && has_value)
      thread_counts = ParseList("--threads", argv[++i]);
    else {
      std::fprintf(stderr, "build_bench: unknown option or missing value: %s\nusage: build_bench [--rings N] [--temperatures-c LIST] [--threads LIST]\n", argv[i]);
      return 2;
    }
  }
  const models::ReflectorModel m = models::ReflectorModel::Load(std::string(FASTCAL_SOURCE_DIR) + "/models/fast/model.toml");
  const mesh::Layout layout = mesh::SmallLayout(30.0, 15.0, 12.4, rings);
  const int entries = static_cast<int>(layout.points.size() * temps.size());
  std::string temps_text;
  for (double t : temps) temps_text += (temps_text.empty() ? "" : ",") + fmt::format("{:g}", t);
  std::printf("build_bench: %zu paraboloids x %zu temperatures (%s C) = %d entries; load average %.2f\n", layout.points.size(), temps.size(),
              temps_text.c_str(), entries, fastcal::bench::LoadAverage());
  double per_entry_2 = 0;
  for (const double thread_count : thread_counts) {
    const int threads = static_cast<int>(thread_count);
    const std::string path = (std::filesystem::temp_directory_path() / ("build_bench_" + std::to_string(threads) + ".h5")).string();
    calib::BuildOptions o;
    o.out_path = path;
    o.overwrite = true;
    o.threads = threads;
    std::filesystem::remove(path + ".journal");
    const auto t0 = std::chrono::steady_clock::now();
    const double c0 = ProcessCpuSeconds();
    const calib::BuildSummary s = calib::RunBuild(m, layout, temps, o);
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double cpu = ProcessCpuSeconds() - c0;
    const double size_mb = std::filesystem::file_size(path) / 1048576.0;
    std::printf("%d thread%s: %.1f s wall, %.3f s per entry (wall), %.2f entries/s, %d failed, file %.1f MB (%.1f KB per entry)\n", threads,
                threads > 1 ? "s" : " ", wall, wall / entries, entries / wall, s.entries_failed, size_mb, 1024 * size_mb / entries);
    if (threads == 2) per_entry_2 = wall / entries;
    {
      // Per entry, from the database's report fields: Newton iterations (all rounds) and
      // the entry's wall time (which a loaded machine inflates); the process CPU time.
      const database::Database db = database::ReadDatabase(path, false);
      std::vector<double> it, tw;
      long it_sum = 0;
      for (const auto& e : db.reports) it.push_back(e.iterations), tw.push_back(e.time_s), it_sum += e.iterations;
      std::sort(it.begin(), it.end());
      std::sort(tw.begin(), tw.end());
      std::printf("  per entry: Newton iterations total %ld, median %.0f, max %.0f; entry wall time median %.1f ms, p95 %.1f ms; process cpu %.1f s (%.1f ms per entry)\n",
                  it_sum, it[it.size() / 2], it.back(), 1e3 * tw[tw.size() / 2], 1e3 * tw[tw.size() * 95 / 100], cpu, 1e3 * cpu / entries);
    }
    std::filesystem::remove(path);
  }
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  const double full = 4101.0 * 11.0;
  std::printf("projection, full default database (%.0f entries) on 2 threads: %.0f min; file about %.0f MB\n", full,
              full * per_entry_2 / 60, full * 2226 * 8.6 / 1048576.0);
  std::printf("peak resident memory of this process: %.0f MB (the full build holds the table, ~0.9 GB, in memory as well)\n",
              ru.ru_maxrss / 1024.0);
  std::printf("load average after: %.2f\n", fastcal::bench::LoadAverage());
  return 0;
}
