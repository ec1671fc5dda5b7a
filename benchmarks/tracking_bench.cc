// A 4-hour track at 0.5 s steps (28,801 commands) on a full-size database: the default
// layout (4101 paraboloids) x 11 temperatures x the 2226 actuators of the bundled FAST
// model (their node positions from models/fast/nodes.csv). The strokes are GEOMETRIC:
// S = S_G(P) + 1e-4 m/K (T - 20) sin(a) (the real database needs the hours-long FE
// build; the file, its size and every code path of the track are the real ones, and
// S_G dominates the real strokes' motion). The database stores the bundled model's
// text, so the site and limits come from it as they would from a real build.
//
// Measures: the open, the track (astrometry, 28,801 queries with analytic rates, FD
// speeds), the track with the HDF5 trajectory (float64 strokes) and its size.
//
// Usage: tracking_bench [--db PATH] [--out PREFIX] [--keep] [--duration-s S] [--threads N]
//                       [--temperatures N] [--no-file]
//   --temperatures N: a database of N temperatures (-10 .. 40 degC) instead of 11, for
//   profiling under callgrind (a query reads two temperature rows whatever N is, so the
//   per-step cost is the same; the open is 11/N times shorter).
//   --no-file: only the track without the HDF5 trajectory.
#include "benchmarks/bench_util.h"
#include "calib/database_header.h"
#include "database/database.h"
#include "interp/interpolator.h"
#include "mesh/layout_generator.h"
#include "tracking/astrometry.h"
#include "tracking/site.h"
#include "tracking/trajectory.h"
#include "tracking/trajectory_file.h"
#include "util/file.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <vector>

using namespace fastcal;
using Clock = std::chrono::steady_clock;

namespace {

double Since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// CPU time of this process [s] (less sensitive than wall time to other jobs on a shared machine).
double CpuSeconds() { return static_cast<double>(std::clock()) / CLOCKS_PER_SEC; }


void MakeDatabase(const std::string& path, int num_temperatures) {
  const auto t0 = Clock::now();
  database::DatabaseHeader h;
  h.software_version = "bench";
  h.model_name = "geometric full-size database (tracking_bench)";
  h.model_text = util::ReadFile(std::string(FASTCAL_SOURCE_DIR) + "/models/fast/model.toml");
  h.layout = mesh::GenerateCapLayout();
  for (int t = 0; t < num_temperatures; ++t) h.temperatures_c.push_back(-10.0 + 50.0 * t / (num_temperatures - 1));
  std::ifstream in(std::string(FASTCAL_SOURCE_DIR) + "/models/fast/nodes.csv");
  std::string line;
  std::getline(in, line);
  std::vector<geometry::Vec3> nodes;
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::string id, x, y, z;
    std::getline(ss, id, ',');
    std::getline(ss, x, ',');
    std::getline(ss, y, ',');
    std::getline(ss, z, ',');
    nodes.emplace_back(std::stod(x), std::stod(y), std::stod(z));
    h.node_positions_m.insert(h.node_positions_m.end(), {nodes.back().x(), nodes.back().y(), nodes.back().z()});
    h.actuator_ids.push_back(id);
    h.s0_m.push_back(0.0);
  }
  const int na = static_cast<int>(nodes.size()), np = static_cast<int>(h.layout.points.size()), nt = num_temperatures;
  h.layout_sha256 = calib::LayoutHash(h.layout, h.temperatures_c);
  geometry::ParaboloidParams para;
  std::vector<database::EntryRecord> entries;
  entries.reserve(static_cast<size_t>(nt) * np);
  std::vector<double> sg(na);
  for (int t = 0; t < nt; ++t)
    for (int p = 0; p < np; ++p) {
      database::EntryRecord e;
      e.t_index = t, e.p_index = p, e.status = database::EntryStatus::kConverged;
      e.actuator_status.assign(na, 0);
      geometry::GeometricStrokes(geometry::Paraboloid(para, h.layout.points[p].direction), nodes, sg.data());
      e.strokes_m.resize(na);
      for (int a = 0; a < na; ++a) e.strokes_m[a] = sg[a] + 1e-4 * (h.temperatures_c[t] - 20) * std::sin(a);
      entries.push_back(std::move(e));
    }
  database::WriteDatabase(path, h, entries);
  std::printf("wrote %s (%.0f MB) in %.1f s\n", path.c_str(), std::filesystem::file_size(path) / 1048576.0, Since(t0));
}

}  // namespace

int main(int argc, char** argv) {
  std::string db = (std::filesystem::temp_directory_path() / "fastcal_tracking_bench.h5").string();
  std::string out = (std::filesystem::temp_directory_path() / "fastcal_tracking_bench_track").string();
  bool keep = false, with_file_runs = true;
  double duration_s = 4 * 3600;
  int threads = 0, num_temperatures = 11, repeat = 1;
  auto number = [&](int& i) {
    if (i + 1 >= argc) throw std::invalid_argument(std::string(argv[i]) + " needs a value");
    return std::stod(argv[++i]);
  };
  try {
    for (int i = 1; i < argc; ++i) {
      if (!std::strcmp(argv[i], "--db") && i + 1 < argc)
        db = argv[++i];
      else if (!std::strcmp(argv[i], "--out") && i + 1 < argc)
        out = argv[++i];
      else if (!std::strcmp(argv[i], "--keep"))
        keep = true;
      else if (!std::strcmp(argv[i], "--no-file"))
        with_file_runs = false;
      else if (!std::strcmp(argv[i], "--duration-s"))
        duration_s = number(i);
      else if (!std::strcmp(argv[i], "--threads"))
        threads = static_cast<int>(number(i));
      else if (!std::strcmp(argv[i], "--temperatures"))
        num_temperatures = static_cast<int>(number(i));
      else if (!std::strcmp(argv[i], "--repeat"))
        repeat = static_cast<int>(number(i));
      else
        throw std::invalid_argument(std::string("unknown argument ") + argv[i]);
    }
    if (num_temperatures < 2) throw std::invalid_argument("--temperatures must be >= 2");
    if (repeat < 1) throw std::invalid_argument("--repeat must be >= 1");
  } catch (const std::exception& e) {
    std::fprintf(stderr,
                 "tracking_bench: %s\nusage: tracking_bench [--db PATH] [--out PREFIX] [--keep] [--duration-s S] [--threads N] "
                 "[--temperatures N] [--repeat N] [--no-file]\n",
                 e.what());
    return 2;
  }
  std::printf("tracking_bench: load average %.2f\n", bench::LoadAverage());
  if (!std::filesystem::exists(db)) MakeDatabase(db, num_temperatures);
  auto t0 = Clock::now();
  const auto ip = interp::Interpolator::Open(db);
  std::printf("open: %.2f s (%zu temperatures)\n", Since(t0), ip->header().temperatures_c.size());
  const tracking::SiteConfig site = tracking::SiteFromModelText(ip->header().model_text, db);
  // The Crab (PSR J0534+2200) through its transit at FAST on 2026-01-15 (14:48 UTC).
  const tracking::IcrsSource crab{"crab", 83.633221, 22.014461};
  const tracking::UtcTime start = tracking::ParseUtc("2026-01-15T12:48:00Z");
  tracking::TrackOptions o;
  o.duration_s = duration_s;
  o.step_s = site.control_cycle_s;
  o.speed_limit_m_s = site.speed_tracking_max_m_s;
  o.threads = threads;
  const double target_s = 2.0 * duration_s / (4 * 3600);  // the target: <= 2 s for 4 hours
  std::vector<double> walls;
  for (int run = 0; run < repeat; ++run)
    for (int with_file = 0; with_file < (with_file_runs ? 2 : 1); ++with_file) {
      auto path = tracking::MakeSourcePath(crab, site, tracking::AstrometryOptions{}, start);
      std::vector<tracking::TrackStep> steps;
      const int n = static_cast<int>(o.duration_s / o.step_s) + 1;
      std::unique_ptr<tracking::TrajectoryWriter> w;
      t0 = Clock::now();
      const double cpu0 = CpuSeconds();
      if (with_file) w = std::make_unique<tracking::TrajectoryWriter>(out + ".h5", n, ip->header().actuator_ids, false);
      int k = 0;
      const tracking::TrackSummary s = tracking::Track(*ip, *path, tracking::TemperatureProfile(10.0), site.ModelFromEnu(), o, &steps,
                                                       [&](const tracking::TrackStep&, const Eigen::VectorXd& st, const Eigen::VectorXd&) {
                                                         if (w) w->Append(k, st);
                                                         ++k;
                                                       });
      if (w) w->Finish(steps, tracking::FormatUtc(start), db, "{}", "bench");
      const double wall = Since(t0), cpu = CpuSeconds() - cpu0;
      if (with_file) {
        std::printf("track + HDF5 trajectory (float64): %.2f s wall, %.2f s CPU for %d commands; file %.0f MB; load %.2f\n", wall, cpu,
                    s.steps, std::filesystem::file_size(out + ".h5") / 1048576.0, bench::LoadAverage());
      } else {
        walls.push_back(wall);
        std::printf("track (no file): %.2f s wall, %.2f s CPU for %d commands (%.1f us CPU per command); load %.2f\n", wall, cpu, s.steps,
                    cpu / s.steps * 1e6, bench::LoadAverage());
        if (run == 0) std::printf("  %s\n", s.BriefReport().c_str());
      }
    }
  std::sort(walls.begin(), walls.end());
  const double median = walls[walls.size() / 2];
  std::printf("track (no file), median of %zu: %.2f s wall after the open; target <= %.2f s: %s\n", walls.size(), median, target_s,
              median <= target_s ? "met" : "NOT met");
  std::printf("load average %.2f\n", bench::LoadAverage());
  if (!keep) {
    std::filesystem::remove(db);
    std::filesystem::remove(out + ".h5");
  }
  return 0;
}
