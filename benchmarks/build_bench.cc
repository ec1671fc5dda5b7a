// Database-build benchmark: builds the same sample of the database (a patch of the
// trajectory sphere: SmallLayout with 2 rings = 61 standard paraboloids, x 3
// temperatures) on 1 and on 2 threads in the same run, and reports time per entry,
// entries per second, the file size, the peak memory and the projection to the full
// default database (4101 paraboloids x 11 temperatures = 45111 entries).
//
// Usage: build_bench [--rings N] [--temperatures FIRST:STEP:LAST as three numbers]
#include "benchmarks/bench_util.h"
#include "calib/build.h"
#include "mesh/layout_generator.h"

#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

using namespace fastcal;

int main(int argc, char** argv) {
  int rings = 2;
  for (int i = 1; i < argc; ++i)
    if (!std::strcmp(argv[i], "--rings") && i + 1 < argc) rings = std::atoi(argv[++i]);
  const models::ReflectorModel m = models::ReflectorModel::Load(std::string(FASTCAL_SOURCE_DIR) + "/models/fast/model.toml");
  const mesh::Layout layout = mesh::SmallLayout(30.0, 15.0, 12.4, rings);
  const std::vector<double> temps = {10.0, 20.0, 30.0};
  const int entries = static_cast<int>(layout.points.size() * temps.size());
  std::printf("build_bench: %zu paraboloids x %zu temperatures = %d entries; load average %.2f\n", layout.points.size(), temps.size(),
              entries, fastcal::bench::LoadAverage());
  double per_entry_2 = 0;
  for (const int threads : {1, 2}) {
    const std::string path = (std::filesystem::temp_directory_path() / ("build_bench_" + std::to_string(threads) + ".h5")).string();
    calib::BuildOptions o;
    o.out_path = path;
    o.overwrite = true;
    o.threads = threads;
    std::filesystem::remove(path + ".journal");
    const auto t0 = std::chrono::steady_clock::now();
    const calib::BuildSummary s = calib::RunBuild(m, layout, temps, o);
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double size_mb = std::filesystem::file_size(path) / 1048576.0;
    std::printf("%d thread%s: %.1f s wall, %.3f s per entry (wall), %.2f entries/s, %d failed, file %.1f MB (%.1f KB per entry)\n", threads,
                threads > 1 ? "s" : " ", wall, wall / entries, entries / wall, s.entries_failed, size_mb, 1024 * size_mb / entries);
    if (threads == 2) per_entry_2 = wall / entries;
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
