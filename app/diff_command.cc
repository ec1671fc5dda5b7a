#include "app/diff_command.h"

#include "app/common.h"
#include "database/diff.h"
#include "util/install_dirs.h"
#include "util/process.h"

#include <cmath>
#include <filesystem>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

namespace fastcal::app {

using nlohmann::json;
namespace fs = std::filesystem;

void RunDiff(const DiffArgs& a) {
  RequireFinite("--temperature-c", a.temperature_c);
  const database::Database old_db = database::ReadDatabase(a.old_db, true), new_db = database::ReadDatabase(a.new_db, true);
  const database::DatabaseDiff d = database::DiffDatabases(old_db, new_db);
  const auto& h = new_db.header;
  const int np = new_db.num_points, nt = new_db.num_temperatures, na = new_db.num_actuators;
  // The net map's temperature: the nearest in the list.
  int tj = 0;
  for (int t = 1; t < nt; ++t)
    if (std::abs(h.temperatures_c[t] - a.temperature_c) < std::abs(h.temperatures_c[tj] - a.temperature_c)) tj = t;
  int pj = -1;
  for (int p = 0; p < np; ++p) {
    const auto& e = d.entries[static_cast<size_t>(tj) * np + p];
    if (e.both_converged && (pj < 0 || e.max_m > d.entries[static_cast<size_t>(tj) * np + pj].max_m)) pj = p;
  }
  fs::create_directories(a.out_dir);
  auto out = [&](const std::string& f) { return (fs::path(a.out_dir) / f).string(); };
  std::string cap = "point,azimuth_deg,zenith_deg,max_change_m,rms_change_m,became_unsafe,became_failed,released_change\n";
  for (int p = 0; p < np; ++p) {
    double mx = 0, rms = 0;
    int unsafe = 0, failed = 0, rel = 0;
    for (int t = 0; t < nt; ++t) {
      const auto& e = d.entries[static_cast<size_t>(t) * np + p];
      mx = std::max(mx, e.max_m), rms = std::max(rms, e.rms_m);
      unsafe += e.became_unsafe, failed += e.became_failed, rel = std::max(rel, e.released_change);
    }
    cap += fmt::format("{},{:.6f},{:.6f},{:.9e},{:.9e},{},{},{}\n", p, h.layout.points[p].azimuth_deg, h.layout.points[p].zenith_deg, mx,
                       rms, unsafe, failed, rel);
  }
  WriteFileAtomically(out("cap.csv"), cap);
  if (pj >= 0) {
    std::string net = "actuator,x_m,y_m,z_m,change_m\n";
    const double *sa = old_db.Strokes(tj, pj), *sb = new_db.Strokes(tj, pj);
    for (int i = 0; i < na; ++i)
      net += fmt::format("{},{:.6f},{:.6f},{:.6f},{:.9e}\n", h.actuator_ids[i], h.node_positions_m[3 * i], h.node_positions_m[3 * i + 1],
                         h.node_positions_m[3 * i + 2], sb[i] - sa[i]);
    WriteFileAtomically(out("net.csv"), net);
  }
  json j = ReportHeader("fastcal-diff");
  j["old"] = {{"path", a.old_db}, {"model_sha256", old_db.header.model_sha256}, {"model_name", old_db.header.model_name}};
  j["new"] = {{"path", a.new_db}, {"model_sha256", h.model_sha256}, {"model_name", h.model_name}};
  j["header_differences"] = d.header_differences;
  j["entries"] = {{"total", nt * np},
                  {"compared", d.compared},
                  {"became_unsafe", d.became_unsafe},
                  {"became_failed", d.became_failed},
                  {"became_converged", d.became_converged},
                  {"gained_released", d.gained_released}};
  j["stroke_change_m"] = {{"rms", d.rms_m}, {"max", d.max_m}};
  if (d.max_entry >= 0) {
    const auto& e = d.entries[static_cast<size_t>(d.max_entry)];
    j["largest"] = {{"temperature_c", h.temperatures_c[e.t_index]},
                    {"azimuth_deg", h.layout.points[e.p_index].azimuth_deg},
                    {"zenith_deg", h.layout.points[e.p_index].zenith_deg},
                    {"actuator", h.actuator_ids[e.max_actuator]},
                    {"change_m", d.max_m}};
  }
  json changed = json::array();
  for (const auto& e : d.entries)
    if (e.became_unsafe || e.became_failed || e.became_converged || e.released_change > 0)
      changed.push_back({{"temperature_c", h.temperatures_c[e.t_index]},
                         {"azimuth_deg", h.layout.points[e.p_index].azimuth_deg},
                         {"zenith_deg", h.layout.points[e.p_index].zenith_deg},
                         {"became_unsafe", e.became_unsafe},
                         {"became_failed", e.became_failed},
                         {"became_converged", e.became_converged},
                         {"released_change", e.released_change}});
  j["changed_entries"] = changed;
  if (pj >= 0)
    j["net_map_entry"] = {{"temperature_c", h.temperatures_c[tj]},
                          {"azimuth_deg", h.layout.points[pj].azimuth_deg},
                          {"zenith_deg", h.layout.points[pj].zenith_deg}};
  WriteFileAtomically(out("diff.json"), j.dump(1));
  spdlog::info(
      "{} of {} entries compared: stroke change RMS {:.3f} mm, largest {:.3f} mm; {} became unsafe, {} failed, {} gained released nodes; {} header differences",
      d.compared, nt * np, d.rms_m * 1e3, d.max_m * 1e3, d.became_unsafe, d.became_failed, d.gained_released, d.header_differences.size());
  if (a.no_plot) return;
  const std::string script = a.plot_script.empty() ? util::DataDir() + "/scripts/plot_diff.py" : a.plot_script;
  util::RunProgramOptions ro;
  ro.output = util::RunProgramOptions::Output::kInherit;
  const util::RunProgramResult run = util::RunProgram({a.python, script, "--dir", a.out_dir}, ro);
  if (!(run.exited && run.exit_status == 0))
    throw std::runtime_error(fmt::format("the plot script {} failed ({}); diff.json and the CSV maps are written", script, run.message));
  spdlog::info("wrote {}/diff.json, cap.csv, net.csv, cap.png, net.png", a.out_dir);
}

void AddDiffOptions(CLI::App* cmd, DiffArgs* a) {
  // --db OLD --db NEW (the one spelling of a database); the positional OLD NEW of the
  // first version is still accepted, hidden.
  cmd->add_option("--db", a->dbs, "Twice: the old database, then the new one (HDF5; same layout and temperatures)");
  cmd->add_option("old", a->old_db, "The old database (HDF5)")->group("");
  cmd->add_option("new", a->new_db, "The new database (HDF5)")->group("");
  cmd->parse_complete_callback([a] {
    if (!a->dbs.empty()) {
      if (a->dbs.size() != 2 || !a->old_db.empty())
        throw CLI::ValidationError("--db", fmt::format("give --db twice, the old database and then the new one (got {} databases)",
                                                       a->dbs.size() + (a->old_db.empty() ? 0 : 1) + (a->new_db.empty() ? 0 : 1)));
      a->old_db = a->dbs[0];
      a->new_db = a->dbs[1];
    }
    if (a->old_db.empty() || a->new_db.empty()) throw CLI::RequiredError("diff: --db OLD --db NEW (the two databases)");
  });
  cmd->add_option("--out-dir", a->out_dir, "Output folder: diff.json, cap.csv, net.csv, cap.png, net.png")->capture_default_str();
  cmd->add_option("--temperature-c", a->temperature_c, "Net map: the entry at this temperature (nearest) with the largest change")
      ->capture_default_str();
  cmd->add_flag("--no-plot", a->no_plot, "Only diff.json and the CSV maps");
  cmd->add_option("--python", a->python, "Python with matplotlib")->capture_default_str();
  cmd->add_option("--plot-script", a->plot_script, "The plot script [default: scripts/plot_diff.py]");
}

}  // namespace fastcal::app
