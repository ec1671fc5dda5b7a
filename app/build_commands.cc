#include "app/build_commands.h"

#include "app/common.h"
#include "calib/build.h"
#include "database/temperature_list.h"
#include "mesh/layout_generator.h"
#include "mesh/layout_validation.h"
#include "mesh/temperature_grid.h"
#include "models/csv.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

namespace fastcal::app {

namespace {

void AddLayoutOptions(CLI::App* cmd, LayoutArgs* a) {
  cmd->add_option("--layout", a->layout, "Layout: default (the paper's 4101 apexes), small (a built-in patch), or files")
      ->check(CLI::IsMember({"default", "small", "files"}))
      ->capture_default_str();
  cmd->add_option("--num-vertices", a->num_vertices, "default layout: triangle vertices [1]")->capture_default_str();
  cmd->add_option("--num-rim-vertices", a->num_rim_vertices, "default layout: vertices on the 40 deg rim [1]")->capture_default_str();
  cmd->add_option("--edge-length-m", a->edge_length_m, "default layout: derive both counts from this edge length [m]");
  cmd->add_option("--small-azimuth-deg", a->small_azimuth_deg, "small layout: centre apex azimuth [deg]")->capture_default_str();
  cmd->add_option("--small-zenith-deg", a->small_zenith_deg, "small layout: centre apex zenith [deg]")->capture_default_str();
  cmd->add_option("--small-edge-m", a->small_edge_m, "small layout: edge length [m]")->capture_default_str();
  cmd->add_option("--small-rings", a->small_rings, "small layout: rings of triangles around the centre [1]")->capture_default_str();
  cmd->add_option("--coordinates", a->coordinates, "files layout: CSV id,azimuth_deg,zenith_deg (ids 0..P-1) [deg]");
  cmd->add_option("--topology", a->topology, "files layout: CSV v1,v2,v3,m12,m23,m31 (point ids)");
  cmd->add_option("--temperatures-c", a->temperatures,
                  "Temperatures: FIRST:STEP:LAST or a comma list, strictly increasing, within the model's range [degC]")
      ->capture_default_str();
}

mesh::Layout MakeLayout(const LayoutArgs& a) {
  mesh::Layout layout;
  mesh::LayoutValidationOptions vo;
  // Sizes and counts: the flag's own name, no hidden meaning for a negative or zero value.
  if (!(std::isfinite(a.edge_length_m) && a.edge_length_m >= 0))
    throw std::runtime_error(fmt::format("--edge-length-m {} must be a positive length [m] (or absent: --num-vertices)", a.edge_length_m));
  if (a.num_vertices < 1) throw std::runtime_error(fmt::format("--num-vertices {} must be a positive count", a.num_vertices));
  if (a.num_rim_vertices < 1) throw std::runtime_error(fmt::format("--num-rim-vertices {} must be a positive count", a.num_rim_vertices));
  if (!(std::isfinite(a.small_edge_m) && a.small_edge_m > 0))
    throw std::runtime_error(fmt::format("--small-edge-m {} must be a positive length [m]", a.small_edge_m));
  if (a.small_rings < 1) throw std::runtime_error(fmt::format("--small-rings {} must be a positive count", a.small_rings));
  // The apex domain of the model (ModelConfig::max_zenith_deg, FAST's 40 deg cap).
  const double cap_deg = models::ModelConfig().max_zenith_deg;
  if (a.layout == "default") {
    mesh::CapLayoutOptions o;
    o.num_vertices = a.num_vertices;
    o.num_rim_vertices = a.num_rim_vertices;
    if (a.edge_length_m > 0) {
      o.num_vertices = o.num_rim_vertices = 0;
      o.edge_length_m = a.edge_length_m;
    }
    std::string why;
    if (!o.Check(&why)) throw std::runtime_error("layout: " + why);
    spdlog::info("generating the cap layout ({} vertices, {} on the rim)", o.num_vertices, o.num_rim_vertices);
    layout = mesh::GenerateCapLayout(o);
  } else if (a.layout == "small") {
    RequireFinite("--small-azimuth-deg", a.small_azimuth_deg);
    if (!(a.small_zenith_deg >= 0 && a.small_zenith_deg <= cap_deg))
      throw std::runtime_error(
          fmt::format("--small-zenith-deg {} is outside [0, {}] deg (the cap of calibrated apexes; a zenith angle "
                      "is never negative)",
                      a.small_zenith_deg, cap_deg));
    const double width_deg = a.small_rings * a.small_edge_m / mesh::Layout().trajectory_radius_m * 180 / M_PI;
    if (width_deg > 60)
      throw std::runtime_error(fmt::format("--small-edge-m {} with --small-rings {}: the patch would be {:.1f} deg wide (at most 60 deg)",
                                           a.small_edge_m, a.small_rings, width_deg));
    layout = mesh::SmallLayout(a.small_azimuth_deg, a.small_zenith_deg, a.small_edge_m, a.small_rings);
    double max_zen = 0;
    for (const auto& p : layout.points) max_zen = std::max(max_zen, p.zenith_deg);
    if (max_zen > cap_deg + 1e-9)
      throw std::runtime_error(
          fmt::format("--small-zenith-deg {}, --small-rings {}, --small-edge-m {}: the patch reaches zenith {:.3f} deg, past the {} deg "
                      "cap of calibrated apexes (move the centre in or make the patch smaller)",
                      a.small_zenith_deg, a.small_rings, a.small_edge_m, max_zen, cap_deg));
    vo.require_cap_coverage = false;
  } else {
    if (a.coordinates.empty() || a.topology.empty()) throw std::runtime_error("--layout files needs --coordinates and --topology");
    const models::CsvTable c = models::CsvTable::Read(a.coordinates, {"id", "azimuth_deg", "zenith_deg"});
    layout.points.resize(c.rows.size());
    std::vector<bool> seen(c.rows.size(), false);
    for (size_t k = 0; k < c.rows.size(); ++k) {
      const double id = c.Number(k, 0);
      if (id != std::floor(id) || id < 0 || id >= static_cast<double>(c.rows.size()) || seen[static_cast<size_t>(id)])
        throw std::runtime_error(
            fmt::format("{}: line {}: id {} is not a new id in 0..{}", a.coordinates, c.line[k], c.rows[k][0], c.rows.size() - 1));
      seen[static_cast<size_t>(id)] = true;
      layout.points[static_cast<size_t>(id)] = mesh::Layout::PointFromAzZen(c.Number(k, 1), c.Number(k, 2));
    }
    const models::CsvTable t = models::CsvTable::Read(a.topology, {"v1", "v2", "v3", "m12", "m23", "m31"});
    for (size_t k = 0; k < t.rows.size(); ++k) {
      mesh::TriangleNodes tri;
      for (int j = 0; j < 6; ++j) {
        const double id = t.Number(k, j);
        if (id != std::floor(id) || id < 0 || id >= static_cast<double>(layout.points.size()))
          throw std::runtime_error(fmt::format("{}: line {}: point id {} does not exist", a.topology, t.line[k], t.rows[k][j]));
        tri[j] = static_cast<mesh::PointId>(id);
      }
      layout.triangles.push_back(tri);
    }
    double max_zen = 0;
    for (size_t k = 0; k < layout.points.size(); ++k) {
      const double z = layout.points[k].zenith_deg;
      if (!(z >= 0 && z <= cap_deg + 1e-9))
        throw std::runtime_error(
            fmt::format("--coordinates {}: point {} has zenith {} deg, outside [0, {}] deg (the cap of calibrated apexes)", a.coordinates,
                        k, z, cap_deg));
      max_zen = std::max(max_zen, z);
    }
    vo.require_cap_coverage = max_zen > cap_deg - 1e-6;
  }
  const mesh::LayoutValidationSummary v = mesh::ValidateLayout(layout, vo);
  if (!v.ok) throw std::runtime_error("layout: " + v.BriefReport());
  const mesh::LayoutStats st = mesh::ComputeLayoutStats(layout);
  spdlog::info("layout: {} points ({} vertices, {} midpoints), {} triangles, edges {:.2f}..{:.2f} m (mean {:.2f} m)", st.num_points,
               st.num_vertices, st.num_midpoints, st.num_triangles, st.edge_min_m, st.edge_max_m, st.edge_mean_m);
  return layout;
}

}  // namespace

void RunBuildCommand(const BuildArgs& a) {
  // Every flag checked here with its own name, before the model is form-found (the
  // library's BuildOptions::Check names its fields, not the flags).
  if (a.threads < 0) throw std::runtime_error(fmt::format("--threads {} must be >= 0 (0: all cores)", a.threads));
  if (!(std::isfinite(a.snapshot_s) && a.snapshot_s > 0))
    throw std::runtime_error(fmt::format("--snapshot-interval-s {} must be a positive number of seconds", a.snapshot_s));
  if (a.out.empty()) throw std::runtime_error("--out is empty: give a database file name");
  {
    namespace fs = std::filesystem;
    std::error_code ec;
    if (fs::is_directory(a.out, ec)) throw std::runtime_error(fmt::format("--out {} is a directory: give a database file name", a.out));
    if (fs::exists(a.out, ec) && !a.resume && !a.overwrite)
      throw std::runtime_error(fmt::format("--out {}: the database exists; use --overwrite to replace it (or --resume)", a.out));
    const fs::path parent = fs::absolute(a.out, ec).parent_path();
    if (!fs::is_directory(parent, ec))
      throw std::runtime_error(fmt::format("--out {}: the directory {} does not exist", a.out, parent.string()));
  }
  calib::BuildOptions o;
  o.out_path = a.out;
  o.resume = a.resume;
  o.overwrite = a.overwrite;
  o.threads = a.threads;
  o.snapshot_interval_s = a.snapshot_s;
  o.write.strokes_deflate_level = a.strokes_deflate;
  o.software_version = SoftwareVersion();
  o.warm_start_path = a.warm_start;
  {
    int k = 0, n = 0;
    char tail = 0;
    if (std::sscanf(a.shard.c_str(), "%d/%d%c", &k, &n, &tail) != 2 || n < 1 || k < 1 || k > n)
      throw std::runtime_error(fmt::format("--shard '{}' is not k/N with 1 <= k <= N", a.shard));
    o.shard_index = k - 1;
    o.shard_count = n;
  }
  o.retry.cold_start_step = 0.1;
  o.retry.max_continuation_halvings = 10;
  o.retry.max_newton_iterations = 60;
  const std::vector<double> temps = database::ParseTemperatureList("--temperatures-c", a.layout.temperatures);
  const mesh::Layout layout = MakeLayout(a.layout);
  models::ModelConfig cfg = models::LoadModelConfig(a.model);
  if (std::string why; !database::CheckTemperatureList(temps, cfg.min_temperature_c, cfg.max_temperature_c, &why))
    throw std::runtime_error(fmt::format("--temperatures-c '{}': {} (model {})", a.layout.temperatures, why, cfg.path));
  const models::ReflectorModel m = LoadModel(a.model, a.fixed_ear_plates);
  spdlog::info("building {} ({} temperatures x {} paraboloids, shard {}){}", a.out, temps.size(), layout.points.size(), a.shard,
               a.resume ? ", resuming" : "");
  const calib::BuildSummary s = calib::RunBuild(m, layout, temps, o, [](const calib::BuildProgress& p) {
    const double rate = p.elapsed_s > 0 ? p.done / p.elapsed_s : 0;
    const double eta = rate > 0 ? (p.total - p.done) / rate : 0;
    spdlog::info("progress {}/{} entries ({} resumed), {:.2f} entries/s, ETA {:.0f} min {:02.0f} s, {} failed", p.done, p.total, p.skipped,
                 rate, std::floor(eta / 60), std::fmod(eta, 60.0), p.failed);
  });
  spdlog::info("{}", s.BriefReport());
  spdlog::info("{}", s.work.BriefReport());
  spdlog::info("{}", s.times.BriefReport());
  for (const auto& f : s.failures) spdlog::warn("failed: {}", f);
  spdlog::info("wrote {}", a.out);
  if (!s.ok)
    throw std::runtime_error(fmt::format("{} entries failed (listed above; stored as failed, never as converged)", s.entries_failed));
}

void RunInfo(const InfoArgs& a) {
  const std::string& path = a.db;
  const database::Database db = database::ReadDatabase(path, /*load_tables=*/true);
  const auto& h = db.header;
  int n_conv = 0, n_fail = 0, n_pend = 0;
  for (auto s : db.status) (s == database::EntryStatus::kConverged ? n_conv : s == database::EntryStatus::kFailed ? n_fail : n_pend)++;
  double rms_max = 0, rms_tr_max = 0, tmin = INFINITY, tmax = -INFINITY, smin = INFINITY, smax = -INFINITY;
  int released_entries = 0, released_total = 0, released_max = 0, unsafe = 0;
  std::map<int, int> by_limit;
  for (size_t k = 0; k < db.status.size(); ++k) {
    if (db.status[k] != database::EntryStatus::kConverged) continue;
    const auto& r = db.reports[k];
    rms_max = std::max(rms_max, r.shape_rms_m);
    rms_tr_max = std::max(rms_tr_max, r.shape_rms_tracking_m);
    tmin = std::min(tmin, r.min_down_tension_n);
    tmax = std::max(tmax, r.max_down_tension_n);
    smin = std::min(smin, r.min_main_stress_pa);
    smax = std::max(smax, r.max_main_stress_pa);
    unsafe += r.safe ? 0 : 1;
    if (r.released_count > 0) released_entries++;
    released_total += r.released_count;
    released_max = std::max(released_max, static_cast<int>(r.released_count));
    for (int a = 0; a < db.num_actuators; ++a)
      if (const int st = db.actuator_status[k * db.num_actuators + a]; st != 0) by_limit[st]++;
  }
  if (a.json) {
    nlohmann::json j = {{"format", "fastcal-database-info"}, {"format_version", 1}};
    j["database"] = DatabaseIdentityJson(path, h);
    j["database_format_version"] = db.format_version;
    j["complete"] = db.complete;
    j["num_paraboloids"] = db.num_points;
    j["num_triangles"] = h.layout.triangles.size();
    j["num_actuators"] = db.num_actuators;
    j["temperatures_c"] = h.temperatures_c;
    j["t0_c"] = h.t0_c;
    j["cap_zenith_deg"] = h.layout.cap_zenith_deg;
    j["paraboloid"] = {{"convention", h.paraboloid_convention},
                       {"sphere_radius_m", h.sphere_radius_m},
                       {"focal_ratio", h.focal_ratio},
                       {"cumcm_focal_fraction", h.cumcm_focal_fraction},
                       {"aperture_diameter_m", h.aperture_diameter_m}};
    auto num = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); };  // null: not recorded
    j["limits"] = {{"stroke_min_m", num(h.stroke_min_m)},
                   {"stroke_max_m", num(h.stroke_max_m)},
                   {"down_min_tension_n", num(h.down_min_tension_n)},
                   {"down_max_tension_n", num(h.down_max_tension_n)},
                   {"main_allowable_stress_pa", num(h.main_allowable_stress_pa)}};
    j["entries"] = {
        {"converged", n_conv}, {"failed", n_fail}, {"pending", n_pend}, {"unsafe", unsafe}, {"with_released", released_entries}};
    if (n_conv > 0)
      j["ranges"] = {{"shape_rms_max_m", rms_max},      {"shape_rms_tracking_max_m", rms_tr_max},
                     {"down_tension_n", {tmin, tmax}},  {"main_stress_pa", {smin, smax}},
                     {"node_releases", released_total}, {"node_releases_max_per_entry", released_max}};
    nlohmann::json by = nlohmann::json::object();
    for (const auto& [st, n] : by_limit)
      by[st >= 0 && st < static_cast<int>(database::ActuatorStatusCodeNames().size()) ? database::ActuatorStatusCodeNames()[st]
                                                                                      : "code " + std::to_string(st)] = n;
    j["released_by_limit"] = by;
    nlohmann::json failed = nlohmann::json::array();
    for (size_t k = 0; k < db.status.size(); ++k)
      if (db.status[k] == database::EntryStatus::kFailed)
        failed.push_back({{"temperature_c", h.temperatures_c[k / db.num_points]}, {"paraboloid", k % db.num_points}});
    j["failed_entries"] = failed;
    fmt::print("{}\n", j.dump(1));
    return;
  }
  fmt::print("database     {}\n", path);
  fmt::print("format       fastcal-database v{}, software {}, shard {}\n", db.format_version, h.software_version, h.shard);
  fmt::print("model        {} (sha256 {})\n", h.model_name, h.model_sha256);
  fmt::print("layout       {} paraboloids, {} triangles (sha256 {})\n", db.num_points, h.layout.triangles.size(), h.layout_sha256);
  std::string temps;
  for (double t : h.temperatures_c) temps += fmt::format("{}{:g}", temps.empty() ? "" : ", ", t);
  fmt::print("temperatures {} ({} values) degC; T0 = {} degC\n", temps, h.temperatures_c.size(), h.t0_c);
  fmt::print("actuators    {}\n", db.num_actuators);
  // The build's words: complete = every entry has a result; failed entries said apart.
  fmt::print("entries      {} converged, {} failed, {} pending of {} ({})\n", n_conv, n_fail, n_pend, db.status.size(),
             !db.complete ? fmt::format("INCOMPLETE: {} pending", n_pend)
             : n_fail > 0 ? fmt::format("complete; {} entries FAILED", n_fail)
                          : std::string("complete"));
  fmt::print("built        {} .. {}\n", h.created_utc, h.finished_utc.empty() ? "(not finished)" : h.finished_utc);
  if (n_conv > 0) {
    fmt::print("shape RMS    up to {:.3g} m over the aperture, {:.3g} m over tracking nodes\n", rms_max, rms_tr_max);
    fmt::print("down tension {:.2f} .. {:.2f} kN; main stress {:.1f} .. {:.1f} MPa; {} entries break a limit\n", tmin * 1e-3, tmax * 1e-3,
               smin * 1e-6, smax * 1e-6, unsafe);
    fmt::print("released     {} entries with released nodes ({} node releases, at most {} in one entry)", released_entries, released_total,
               released_max);
    for (const auto& [st, n] : by_limit)
      fmt::print("; {} at {}", n,
                 st >= 1 && st <= static_cast<int>(calib::NodeStatus::kMaxMainStress)
                     ? calib::NodeStatusName(static_cast<calib::NodeStatus>(st))
                     : "an unknown status code (" + std::to_string(st) + ")");
    fmt::print("\n");
  }
  for (size_t k = 0; k < db.status.size(); ++k)
    if (db.status[k] == database::EntryStatus::kFailed)
      fmt::print("failed       T = {} degC, paraboloid {} (az {:.3f}, zen {:.3f} deg)\n", h.temperatures_c[k / db.num_points],
                 k % db.num_points, h.layout.points[k % db.num_points].azimuth_deg, h.layout.points[k % db.num_points].zenith_deg);
}

void RunMerge(const MergeArgs& a) {
  for (const std::string& f : calib::MergeDatabases(a.inputs, a.out, a.overwrite, a.write, a.allow_incomplete))
    spdlog::info("removed {}, the temporary file of a killed run", f);
  spdlog::info("merged {} databases into {}", a.inputs.size(), a.out);
}

void AddBuildOptions(CLI::App* cmd, BuildArgs* a) {
  AddModelOption(cmd, &a->model);
  AddLayoutOptions(cmd, &a->layout);
  cmd->add_option("--out", a->out, "Database (HDF5); its journal is OUT.journal")->capture_default_str();
  AddThreadsOption(cmd, &a->threads, "the build (OpenMP)");
  cmd->add_option("--warm-start", a->warm_start,
                  "Start every entry from this old database's entry at the same apex and temperature (same layout and temperatures)");
  cmd->add_flag("--fixed-ear-plates", a->fixed_ear_plates,
                "Hold the ear plates fixed instead of the ring-girder frame (the model's hash, and so the database's identity, changes)");
  cmd->add_flag("--resume", a->resume, "Continue an interrupted build from OUT.journal");
  cmd->add_flag("--overwrite", a->overwrite, "Replace an existing database");
  cmd->add_option("--shard", a->shard, "Build shard k of N (k/N), for cluster array jobs; join with fastcal merge")->capture_default_str();
  cmd->add_option("--snapshot-interval-s", a->snapshot_s, "Rewrite the partial database this often [s]")->capture_default_str();
  cmd->add_option("--strokes-deflate", a->strokes_deflate,
                  "Stroke table compression: 0 none (fastest open), 1-9 shuffle + deflate at that zlib level (smaller file)")
      ->capture_default_str()
      ->check(CLI::Range(0, 9));
}

void AddMergeOptions(CLI::App* cmd, MergeArgs* a) {
  CLI::Option* db = cmd->add_option("--db", a->inputs, "A shard database (HDF5); repeat for every shard")->check(CLI::ExistingFile);
  cmd->add_option("inputs", a->inputs, "Shard databases (the old positional spelling)")->check(CLI::ExistingFile)->group("")->excludes(db);
  cmd->parse_complete_callback([a] {
    if (a->inputs.empty()) throw CLI::RequiredError("merge: --db FILE (a shard database, once per shard)");
  });
  cmd->add_option("--out", a->out, "Merged database (HDF5)")->required();
  cmd->add_flag("--overwrite", a->overwrite, "Replace an existing output");
  cmd->add_flag("--allow-incomplete", a->allow_incomplete, "Write the merge even if entries stay pending (a shard missing or unfinished)");
  cmd->add_option("--strokes-deflate", a->write.strokes_deflate_level,
                  "Stroke table compression: 0 none (fastest open), 1-9 shuffle + deflate at that zlib level (smaller file)")
      ->capture_default_str()
      ->check(CLI::Range(0, 9));
}

void AddInfoOptions(CLI::App* cmd, InfoArgs* a) {
  AddDatabaseOption(cmd, &a->db, "Database (HDF5)", true, /*positional_alias=*/true);
  cmd->add_flag("--json", a->json, "Print the summary as JSON (format fastcal-database-info, docs/formats.md)");
}

void AddVerifyOptions(CLI::App* cmd, VerifyArgs* a) { AddDatabaseOption(cmd, &a->db, "Database (HDF5)", true, /*positional_alias=*/true); }

void RunVerify(const VerifyArgs& a) {
  const database::Database db = database::ReadDatabase(a.db, /*load_tables=*/true);
  const auto& h = db.header;
  int n_conv = 0;
  for (auto s : db.status) n_conv += s == database::EntryStatus::kConverged;
  fmt::print("{}: ok\n", a.db);
  fmt::print("  format version {}: {}\n", db.format_version,
             db.format_version >= 2 ? "the Fletcher-32 checksum of every chunk of every dataset verified"
                                    : "no checksums in this version (only the plausibility checks below)");
  fmt::print("  base strokes S0 finite{}; temperature list strictly increasing; layout and temperatures match layout_sha256\n",
             std::isfinite(h.stroke_min_m) ? fmt::format(" and inside the stroke range [{}, {}] m", h.stroke_min_m, h.stroke_max_m) : "");
  fmt::print("  {} converged entries of {} with finite strokes{}\n", n_conv, db.status.size(),
             std::isfinite(h.stroke_min_m) ? " inside the stroke range" : " (no stroke range recorded in the file)");
}

}  // namespace fastcal::app
