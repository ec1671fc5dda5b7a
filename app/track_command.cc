#include "app/track_command.h"

#include "app/common.h"

#include "tracking/astrometry.h"
#include "tracking/pointing.h"
#include "tracking/site.h"
#include "tracking/trajectory.h"
#include "tracking/trajectory_file.h"
#include "util/file.h"

#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <fstream>
#include <sstream>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

namespace fastcal::app {

using nlohmann::json;

namespace {

// Exit codes (app/common.h; docs/tracking.md, docs/formats.md): 0 all within limits, 1
// error (message on stderr), 2 (kExitLimits) a speed or stroke limit exceeded, 3
// (kExitRefused) steps refused (outside the cap or the database's temperature range).

void AddCommon(CLI::App* cmd, TrackCommonArgs* a) {
  AddDatabaseOption(cmd, &a->db, "Database (HDF5)");
  cmd->add_option("--model", a->model, "Model file for the site and limits (default: the database's stored model text)");
  cmd->add_option("--dut1-s", a->dut1_s, "UT1-UTC [s] (IERS Bulletin A)")->capture_default_str();
  cmd->add_option("--xp-arcsec", a->xp_arcsec, "Polar motion x [arcsec]")->capture_default_str();
  cmd->add_option("--yp-arcsec", a->yp_arcsec, "Polar motion y [arcsec]")->capture_default_str();
  cmd->add_option("--pressure-hpa", a->pressure_hpa, "Pressure for refraction [hPa]; 0: no refraction")->capture_default_str();
  cmd->add_option("--method", a->method, "improved or initial (as query)")->capture_default_str();
  cmd->add_option("--out", a->out, "Output prefix: writes PREFIX.csv, PREFIX.json (track: and PREFIX.h5)")->required();
}

void AddSource(CLI::App* cmd, TrackSourceArgs* s, const std::string& p) {
  cmd->add_option("--" + p + "ra-deg", s->ra_deg, "ICRS right ascension [deg]");
  cmd->add_option("--" + p + "dec-deg", s->dec_deg, "ICRS declination [deg]");
  cmd->add_option("--" + p + "pm-ra-cosdec-mas-yr", s->pm_ra, "Proper motion in RA times cos(Dec) [mas/yr]");
  cmd->add_option("--" + p + "pm-dec-mas-yr", s->pm_dec, "Proper motion in Dec [mas/yr]");
  cmd->add_option("--" + p + "parallax-mas", s->parallax_mas, "Parallax [mas]");
  cmd->add_option("--" + p + "name", s->name, "Source name (for the outputs)");
  cmd->add_option("--" + p + "azimuth-deg", s->azimuth_deg, "Fixed pointing: compass azimuth, north through east [deg]");
  cmd->add_option("--" + p + "zenith-deg", s->zenith_deg, "Fixed pointing: zenith angle [deg]");
}

bool IsSource(const TrackSourceArgs& s) { return !std::isnan(s.ra_deg) || !std::isnan(s.dec_deg); }
bool IsFixed(const TrackSourceArgs& s) { return !std::isnan(s.azimuth_deg) || !std::isnan(s.zenith_deg); }

tracking::IcrsSource ToIcrs(const TrackSourceArgs& s, const std::string& p) {
  if (std::isnan(s.ra_deg) || std::isnan(s.dec_deg)) throw std::runtime_error(fmt::format("give both --{0}ra-deg and --{0}dec-deg", p));
  tracking::IcrsSource src{s.name, s.ra_deg, s.dec_deg, s.pm_ra, s.pm_dec, s.parallax_mas, 0};
  std::string why;
  if (!src.Check(&why)) throw std::runtime_error(fmt::format("--{}ra-deg/--{}dec-deg: {}", p, p, why));
  return src;
}

std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(fmt::format("{}: cannot open model file", path));
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

tracking::SiteConfig LoadSite(const TrackCommonArgs& c, const interp::Interpolator& ip) {
  if (!c.model.empty()) return tracking::SiteFromModelText(ReadText(c.model), c.model);
  return tracking::SiteFromModelText(ip.header().model_text, "database " + c.db + ": stored model text");
}

tracking::AstrometryOptions Astrometry(const TrackCommonArgs& c) {
  tracking::AstrometryOptions o;
  o.dut1_s = c.dut1_s;
  o.xp_arcsec = c.xp_arcsec;
  o.yp_arcsec = c.yp_arcsec;
  o.pressure_hpa = c.pressure_hpa;
  std::string why;
  if (!o.Check(&why)) throw std::runtime_error("astrometry options: " + why);
  return o;
}

interp::Method ParseMethod(const std::string& m) {
  interp::Method method = interp::Method::kImproved;
  if (!interp::ParseMethod(m, &method))
    throw std::runtime_error(fmt::format("--method '{}' is unknown (improved, initial or edge-model)", m));
  return method;
}

json IntervalsJson(const std::vector<tracking::Interval>& v, const tracking::UtcTime& start) {
  json a = json::array();
  for (const auto& i : v)
    a.push_back({{"start_s", i.start_s},
                 {"end_s", i.end_s},
                 {"start_utc", tracking::FormatUtc(tracking::AddSeconds(start, i.start_s))},
                 {"end_utc", tracking::FormatUtc(tracking::AddSeconds(start, i.end_s))},
                 {"steps", i.steps},
                 {"reason", i.reason}});
  return a;
}

}  // namespace

void RunTrack(const TrackArgs& a) {
  const auto t_open = std::chrono::steady_clock::now();
  if (a.c.start.empty()) throw std::runtime_error("give --start (UTC, ISO 8601, e.g. 2026-01-15T16:30:00Z)");
  std::vector<std::string> warnings;
  const tracking::UtcTime start = tracking::ParseUtc(a.c.start, &warnings);
  if (std::isnan(a.duration_s)) throw std::runtime_error("give --duration-s");
  if (!(a.duration_s > 0 && std::isfinite(a.duration_s)))
    throw std::runtime_error(fmt::format("--duration-s {} must be > 0 and finite", a.duration_s));
  {
    // The whole span must be in ParseUtc's range (UTC and the Earth's orientation).
    const std::string end = tracking::FormatUtc(tracking::AddSeconds(start, a.duration_s));
    try {
      tracking::ParseUtc(end);
    } catch (const std::invalid_argument& e) {
      throw std::runtime_error(
          fmt::format("the track ends at {} (--start {} + --duration-s {}): {}", end, a.c.start, a.duration_s, e.what()));
    }
  }
  const int kinds = IsSource(a.src) + IsFixed(a.src) + !a.pointing_csv.empty();
  if (kinds != 1)
    throw std::runtime_error(
        "give exactly one pointing: --ra-deg/--dec-deg (a source), --azimuth-deg/--zenith-deg (fixed), or --pointing-csv");
  if (std::isnan(a.temperature_c) == a.temperature_csv.empty())
    throw std::runtime_error("give exactly one of --temperature-c and --temperature-csv");
  if (a.pointing_frame != "compass" && a.pointing_frame != "model")
    throw std::runtime_error(fmt::format("--pointing-frame '{}' is unknown (compass or model)", a.pointing_frame));
  const interp::Method method = ParseMethod(a.c.method);
  const tracking::AstrometryOptions astro = Astrometry(a.c);
  interp::OpenOptions oo;
  oo.fit_edge_model = method == interp::Method::kEdgeModel;  // the edge model's fit in the open, not in the first command
  const auto ip = interp::Interpolator::Open(a.c.db, oo);
  const double open_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_open).count();
  const tracking::SiteConfig site = LoadSite(a.c, *ip);
  const double cap = ip->header().layout.cap_zenith_deg;
  tracking::TrackOptions o;
  o.duration_s = a.duration_s;
  o.step_s = std::isnan(a.step_s) ? site.control_cycle_s : a.step_s;
  if (!(o.step_s > 0)) throw std::runtime_error(fmt::format("--step-s {} must be > 0", o.step_s));
  if (o.step_s > o.duration_s)
    throw std::runtime_error(fmt::format("--step-s {} s is longer than the track (--duration-s {} s)", o.step_s, o.duration_s));
  o.method = method;
  o.speed_limit_m_s = site.speed_tracking_max_m_s;
  o.stroke_min_m = site.stroke_min_m;
  o.stroke_max_m = site.stroke_max_m;
  std::unique_ptr<tracking::PointingPath> path;
  if (IsSource(a.src)) {
    const tracking::IcrsSource src = ToIcrs(a.src, "");
    const double zt = tracking::TransitZenithDeg(src.dec_deg, site.latitude_deg);
    if (zt > cap)
      throw std::runtime_error(
          fmt::format("declination {} deg never enters the calibrated cap at latitude {} deg: its smallest zenith "
                      "angle is {:.3f} deg > {} deg",
                      src.dec_deg, site.latitude_deg, zt, cap));
    path = tracking::MakeSourcePath(src, site, astro, start);
  } else if (IsFixed(a.src)) {
    path = tracking::MakeFixedPath(a.src.azimuth_deg, a.src.zenith_deg);
  } else {
    path = tracking::MakeTablePath(tracking::ReadPointingCsv(a.pointing_csv, site, a.pointing_frame == "model", start));
  }
  const tracking::TemperatureProfile temp = a.temperature_csv.empty() ? tracking::TemperatureProfile(a.temperature_c)
                                                                      : tracking::TemperatureProfile::ReadCsv(a.temperature_csv, start);
  if (a.strokes != "float64" && a.strokes != "float32" && a.strokes != "none")
    throw std::runtime_error(fmt::format("--strokes '{}' is unknown (float64, float32 or none)", a.strokes));
  std::unique_ptr<tracking::TrajectoryWriter> h5;
  const int n = static_cast<int>(std::floor(o.duration_s / o.step_s + 1e-9)) + 1;
  if (a.strokes != "none")
    h5 = std::make_unique<tracking::TrajectoryWriter>(a.c.out + ".h5", n, ip->header().actuator_ids, a.strokes == "float32");
  std::vector<tracking::TrackStep> steps;
  int k = 0;
  const tracking::TrackSummary s = tracking::Track(*ip, *path, temp, site.ModelFromEnu(), o, &steps,
                                                   [&](const tracking::TrackStep&, const Eigen::VectorXd& strokes, const Eigen::VectorXd&) {
                                                     if (h5) h5->Append(k, strokes);
                                                     ++k;
                                                   });
  const auto& ids = ip->header().actuator_ids;
  auto id = [&](int a) { return a >= 0 ? ids[a] : std::string(); };
  std::string csv =
      "t_s,utc,compass_azimuth_deg,model_azimuth_deg,zenith_deg,temperature_c,status,flags,triangle,fd_max_speed_m_s,fd_max_actuator,"
      "analytic_max_speed_m_s,analytic_max_actuator,fd_vs_analytic_m_s,min_stroke_m,max_stroke_m,released_count\n";
  for (const auto& st : steps)
    csv += fmt::format("{},{},{:.9f},{:.9f},{:.9f},{:.6f},{},{},{},{:.9g},{},{:.9g},{},{:.3g},{:.9g},{:.9g},{}\n", st.t_s,
                       tracking::FormatUtc(tracking::AddSeconds(start, st.t_s)), st.compass_azimuth_deg, st.model_azimuth_deg,
                       st.zenith_deg, st.temperature_c, st.status == interp::QueryStatus::kOk ? "ok" : "refused", st.flags, st.triangle,
                       st.fd_max_speed_m_s, id(st.fd_max_actuator), st.analytic_max_speed_m_s, id(st.analytic_max_actuator),
                       st.fd_vs_analytic_m_s, st.min_stroke_m, st.max_stroke_m, st.released_count);
  warnings.insert(warnings.end(), s.warnings.begin(), s.warnings.end());
  json j = {{"format", "fastcal-track"},
            {"format_version", 1},
            {"software_version", FASTCAL_VERSION},
            {"database", a.c.db},
            {"model_name", ip->header().model_name},
            {"model_sha256", ip->header().model_sha256},
            {"pointing", path->Describe()},
            {"temperature", temp.Describe()},
            {"start_utc", tracking::FormatUtc(start)},
            {"end_utc", tracking::FormatUtc(tracking::AddSeconds(start, s.duration_s))},
            {"options",
             {{"duration_s", o.duration_s},
              {"step_s", o.step_s},
              {"method", a.c.method},
              {"speed_limit_m_s", o.speed_limit_m_s},
              {"speed_slewing_max_m_s", site.speed_slewing_max_m_s},
              {"stroke_min_m", o.stroke_min_m},
              {"stroke_max_m", o.stroke_max_m},
              {"full_aperture_zenith_deg", o.full_aperture_zenith_deg},
              {"cap_zenith_deg", cap},
              {"dut1_s", astro.dut1_s},
              {"xp_arcsec", astro.xp_arcsec},
              {"yp_arcsec", astro.yp_arcsec},
              {"pressure_hpa", astro.pressure_hpa},
              {"context_refresh_s", astro.context_refresh_s}}},
            {"site",
             {{"longitude_deg", site.longitude_deg},
              {"latitude_deg", site.latitude_deg},
              {"height_m", site.height_m},
              {"x_axis_azimuth_deg", site.x_axis_azimuth_deg},
              {"handedness", site.right_handed ? "right" : "left"},
              {"control_cycle_s", site.control_cycle_s}}},
            {"steps", s.steps},
            {"duration_s", s.duration_s},
            {"time_in_cap_s", s.time_in_cap_s},
            {"time_in_full_aperture_s", s.time_in_full_aperture_s},
            {"in_cap", IntervalsJson(s.in_cap, start)},
            {"in_full_aperture", IntervalsJson(s.in_full_aperture, start)},
            {"max_fd_speed_m_s", s.max_fd_speed_m_s},
            {"max_fd_speed_t_s", s.max_fd_speed_t_s},
            {"max_fd_speed_actuator", id(s.max_fd_speed_actuator)},
            {"max_analytic_speed_m_s", s.max_analytic_speed_m_s},
            {"max_analytic_speed_t_s", s.max_analytic_speed_t_s},
            {"max_analytic_speed_actuator", id(s.max_analytic_speed_actuator)},
            {"fd_vs_analytic_within_m_s", s.fd_vs_analytic_within_m_s},
            {"fd_vs_analytic_across_edges_m_s", s.fd_vs_analytic_across_m_s},
            {"edge_crossings", s.edge_crossings},
            {"fd_vs_analytic_aperture_rim_m_s", s.fd_vs_analytic_rim_m_s},
            {"aperture_rim_crossing_steps", s.aperture_rim_crossings},
            {"speed_exceeded", IntervalsJson(s.speed_exceeded, start)},
            {"stroke_exceeded", IntervalsJson(s.stroke_exceeded, start)},
            {"refused", IntervalsJson(s.refused, start)},
            {"released", IntervalsJson(s.released, start)},
            {"end",
             {{"t_s", steps.back().t_s},
              {"compass_azimuth_deg", steps.back().compass_azimuth_deg},
              {"model_azimuth_deg", steps.back().model_azimuth_deg},
              {"zenith_deg", steps.back().zenith_deg}}},
            {"brief_report", s.BriefReport()},
            {"open_s", open_s},
            {"track_wall_s", s.wall_s},
            {"warnings", warnings}};
  if (h5) h5->Finish(steps, tracking::FormatUtc(start), a.c.db, j.dump(), FASTCAL_VERSION);
  j["total_wall_s"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_open).count();
  util::WriteFileAtomically(a.c.out + ".csv", csv);
  util::WriteFileAtomically(a.c.out + ".json", j.dump(1) + "\n");
  for (const auto& w : warnings) spdlog::warn("{}", w);
  spdlog::info("track: {}", s.BriefReport());
  spdlog::info("open {:.2f} s, track {:.2f} s; wrote {}.csv, {}.json{}", open_s, s.wall_s, a.c.out, a.c.out,
               h5 ? ", " + a.c.out + ".h5" : "");
  if (s.refused_steps > 0) {
    spdlog::error("{} of {} steps refused (first: {})", s.refused_steps, s.steps, s.refused.front().reason);
    throw CLI::RuntimeError(kExitRefused);
  }
  if (s.speed_limit_steps > 0 || s.stroke_limit_steps > 0) {
    spdlog::error("limits exceeded: speed at {} steps, stroke at {} steps", s.speed_limit_steps, s.stroke_limit_steps);
    throw CLI::RuntimeError(kExitLimits);
  }
}

// The source direction (east-north-up) of a slew end at `when`.
Eigen::Vector3d EndDirection(const TrackSourceArgs& s, const std::string& p, const tracking::SiteConfig& site,
                             const tracking::AstrometryOptions& astro, const tracking::UtcTime* when) {
  if (IsSource(s) == IsFixed(s))
    throw std::runtime_error(fmt::format("give the {0} pointing as --{0}-ra-deg/--{0}-dec-deg or --{0}-azimuth-deg/--{0}-zenith-deg",
                                         p.substr(0, p.size() - 1)));
  if (IsFixed(s)) return tracking::MakeFixedPath(s.azimuth_deg, s.zenith_deg)->At(0).enu;
  if (!when) throw std::runtime_error("a source as a slew end needs --start (UTC)");
  tracking::Observer obs(site, astro);
  return obs.Observe(ToIcrs(s, p), *when).enu;
}

void RunSlew(const SlewArgs& args) {
  SlewArgs a = args;
  if (!a.from_track.empty()) {
    if (IsSource(a.from) || IsFixed(a.from)) throw std::runtime_error("give --from-track or a --from-... pointing, not both");
    std::ifstream in(a.from_track);
    if (!in) throw std::runtime_error(fmt::format("{}: cannot open", a.from_track));
    json t;
    try {
      t = json::parse(in);
      a.from.azimuth_deg = t.at("end").at("compass_azimuth_deg").get<double>();
      a.from.zenith_deg = t.at("end").at("zenith_deg").get<double>();
      if (a.c.start.empty()) a.c.start = t.at("end_utc").get<std::string>();
    } catch (const json::exception& e) {
      throw std::runtime_error(fmt::format("{}: not a fastcal track summary ({})", a.from_track, e.what()));
    }
  }
  if (std::isnan(a.temperature_c)) throw std::runtime_error("give --temperature-c");
  if (a.path != "paraboloid" && a.path != "linear")
    throw std::runtime_error(fmt::format("--path '{}' is unknown (paraboloid or linear)", a.path));
  std::vector<std::string> warnings;
  tracking::UtcTime start;
  const bool timed = !a.c.start.empty();
  if (timed) start = tracking::ParseUtc(a.c.start, &warnings);
  const tracking::AstrometryOptions astro = Astrometry(a.c);
  interp::OpenOptions oo;
  oo.fit_edge_model = ParseMethod(a.c.method) == interp::Method::kEdgeModel;  // in the open, not in the first command
  const auto ip = interp::Interpolator::Open(a.c.db, oo);
  const tracking::SiteConfig site = LoadSite(a.c, *ip);
  tracking::SlewOptions o;
  o.temperature_c = a.temperature_c;
  o.speed_limit_m_s = site.speed_slewing_max_m_s;
  o.step_s = site.control_cycle_s;
  o.path = a.path == "paraboloid" ? tracking::SlewPath::kParaboloid : tracking::SlewPath::kLinear;
  o.resolution_deg = a.resolution_deg;
  o.method = ParseMethod(a.c.method);
  const Eigen::Vector3d from = EndDirection(a.from, "from-", site, astro, timed ? &start : nullptr);
  std::vector<tracking::SlewCommand> cmds;
  std::vector<Eigen::VectorXd> strokes;
  // A moving target: aim where it will be at the end of the slew (3 fixed-point passes).
  tracking::SlewSummary s;
  double duration = 0;
  for (int pass = 0; pass < (IsSource(a.to) ? 3 : 1); ++pass) {
    const tracking::UtcTime end = timed ? tracking::AddSeconds(start, duration) : start;
    const Eigen::Vector3d to = EndDirection(a.to, "to-", site, astro, timed ? &end : nullptr);
    s = tracking::Slew(*ip, from, to, site.ModelFromEnu(), o, &cmds, &strokes);
    if (!s.ok) break;
    duration = s.duration_s;
  }
  json j = {{"format", "fastcal-slew"},
            {"format_version", 1},
            {"software_version", FASTCAL_VERSION},
            {"database", a.c.db},
            {"ok", s.ok},
            {"message", s.message},
            {"path", a.path},
            {"why_path", s.why_path},
            {"arc_deg", s.arc_deg},
            {"paraboloid_duration_s", std::isnan(s.paraboloid_duration_s) ? json(nullptr) : json(s.paraboloid_duration_s)},
            {"linear_duration_s", std::isnan(s.linear_duration_s) ? json(nullptr) : json(s.linear_duration_s)},
            {"duration_s", s.duration_s},
            {"commands", s.commands},
            {"max_fd_speed_m_s", s.max_fd_speed_m_s},
            {"speed_limit_m_s", o.speed_limit_m_s},
            {"step_s", o.step_s},
            {"temperature_c", o.temperature_c},
            {"largest_stroke_change_m", s.largest_stroke_change_m},
            {"warnings", warnings}};
  if (timed) j["start_utc"] = tracking::FormatUtc(start);
  std::string csv = "t_s,model_azimuth_deg,zenith_deg,fd_max_speed_m_s\n";
  for (const auto& c : cmds) csv += fmt::format("{},{:.9f},{:.9f},{:.9g}\n", c.t_s, c.model_azimuth_deg, c.zenith_deg, c.fd_max_speed_m_s);
  util::WriteFileAtomically(a.c.out + ".csv", csv);
  util::WriteFileAtomically(a.c.out + ".json", j.dump(1) + "\n");
  if (!s.ok) throw std::runtime_error("slew: " + s.message);
  spdlog::info("{}", s.BriefReport());
}

void AddTrackOptions(CLI::App* track, TrackArgs* ta) {
  TrackArgs& t = *ta;
  AddCommon(track, &t.c);
  AddSource(track, &t.src, "");
  track->add_option("--start", t.c.start, "Start time, UTC, ISO 8601 (e.g. 2026-01-15T16:30:00Z)")->required();
  track->add_option("--duration-s", t.duration_s, "Duration [s]")->required();
  track->add_option("--step-s", t.step_s, "Step [s] (default: the model's control cycle)");
  track->add_option("--pointing-csv", t.pointing_csv, "CSV of utc,azimuth_deg,zenith_deg from another planner");
  track->add_option("--pointing-frame", t.pointing_frame, "Azimuths of --pointing-csv: compass or model")->capture_default_str();
  track->add_option("--temperature-c", t.temperature_c, "Fixed ambient temperature [degC]");
  track->add_option("--temperature-csv", t.temperature_csv, "CSV of utc,temperature_c (natural cubic spline in time)");
  track->add_option("--strokes", t.strokes, "Strokes in PREFIX.h5: float64, float32 or none (no HDF5 file)")->capture_default_str();
}

void AddSlewOptions(CLI::App* slew, SlewArgs* sa) {
  SlewArgs& s = *sa;
  AddCommon(slew, &s.c);
  AddSource(slew, &s.from, "from-");
  slew->add_option("--from-track", s.from_track,
                   "Start from the last command of a fastcal track (its PREFIX.json); --start defaults to its end");
  AddSource(slew, &s.to, "to-");
  slew->add_option("--start", s.c.start, "Start time, UTC (needed if an end is a source)");
  slew->add_option("--temperature-c", s.temperature_c, "Ambient temperature [degC]")->required();
  slew->add_option("--path", s.path, "paraboloid (the apex moves on the great circle) or linear (straight line in strokes)")
      ->capture_default_str();
  slew->add_option("--resolution-deg", s.resolution_deg, "Sampling of the great circle for the time law [deg]")->capture_default_str();
}

}  // namespace fastcal::app
