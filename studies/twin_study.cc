#include "studies/twin_study.h"

#include "calib/database_header.h"
#include "database/temperature_list.h"

#include <algorithm>
#include <limits>

#include "calib/build.h"
#include "database/database.h"
#include "interp/interpolator.h"
#include "interp/triangle_locator.h"
#include "mesh/layout_generator.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::studies {

using interp::Interpolator;
using interp::LocateResult;
using interp::LocateStatusName;
using interp::QueryResult;
using interp::TriangleLocator;

namespace {

double Seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// A database in memory: the given layout, temperatures and entries (strokes and
// actuator statuses per (t, p)), with S0 = base_strokes.
database::Database InMemoryDatabase(const models::ReflectorModel& m, const mesh::Layout& layout, const std::vector<double>& temps,
                                    const Eigen::VectorXd& base_strokes, const std::vector<Eigen::VectorXd>& strokes,
                                    const std::vector<std::vector<calib::NodeStatus>>& status) {
  database::Database db;
  const int na = m.num_nodes(), np = static_cast<int>(layout.points.size()), nt = static_cast<int>(temps.size());
  db.header = calib::MakeDatabaseHeader(m, layout, temps, base_strokes);
  db.num_temperatures = nt;
  db.num_points = np;
  db.num_actuators = na;
  db.complete = true;
  db.status.assign(static_cast<size_t>(nt) * np, database::EntryStatus::kConverged);
  db.reports.resize(static_cast<size_t>(nt) * np);
  for (size_t e = 0; e < strokes.size(); ++e) {
    db.strokes_m.insert(db.strokes_m.end(), strokes[e].data(), strokes[e].data() + na);
    for (int a = 0; a < na; ++a) db.actuator_status.push_back(static_cast<std::int8_t>(status[e][a]));
  }
  if (db.strokes_m.size() != static_cast<size_t>(nt) * np * na) throw std::logic_error("in-memory database: wrong entry count");
  return db;
}

ShapeRecord RecordOf(const std::string& label, double az, double zen, double t, const twin::SiteCalibrationResult& r,
                     const std::vector<bool>& scored) {
  ShapeRecord s;
  s.label = label;
  s.azimuth_deg = az, s.zenith_deg = zen, s.temperature_c = t;
  s.strokes_m = r.strokes_m;
  s.measured_m = r.measured_m;
  s.measured_error_m = r.measured_error_m;
  s.true_error_m = r.true_error_m;
  s.scored = scored;
  s.measured_rms_m = r.measured_rms_m.empty() ? NAN : r.measured_rms_m.back();
  s.true_rms_m = r.true_rms_m.empty() ? NAN : r.true_rms_m.back();
  s.iterations = r.iterations;
  s.measurements = r.measurements;
  s.converged = r.converged;
  s.message = r.message;
  return s;
}

// Sends strokes open loop and measures.
ShapeRecord OpenLoop(twin::Twin* twin, const std::string& label, double az, double zen, double t, const Eigen::VectorXd& strokes,
                     const calib::TargetSurface& target, const std::vector<bool>& scored, int repeats) {
  const models::ReflectorModel& m = twin->nominal();
  const twin::TwinResponse resp = twin->Apply(strokes, t);
  ShapeRecord s;
  s.label = label;
  s.azimuth_deg = az, s.zenith_deg = zen, s.temperature_c = t;
  s.strokes_m = strokes;
  s.measured_m = twin->MeasureAveraged(resp.positions_m, repeats);
  s.measurements = repeats;
  s.measured_error_m = twin::ShapeErrors(m, &target, s.measured_m);
  s.true_error_m = twin::ShapeErrors(m, &target, resp.positions_m);
  s.scored = scored;
  s.measured_rms_m = twin::MaskedRms(s.measured_error_m, scored);
  s.true_rms_m = twin::MaskedRms(s.true_error_m, scored);
  s.message = "open loop";
  return s;
}

}  // namespace

bool Section4Options::Check(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!std::isfinite(apex_azimuth_deg) || !(apex_zenith_deg >= 0 && apex_zenith_deg <= 40)) return fail("apex outside the 40 deg cap");
  std::string e;
  if (!base.Check(&e)) return fail("base: " + e);
  if (!paraboloid.Check(&e)) return fail("paraboloid: " + e);
  if (open_loop_repeats < 1) return fail("open_loop_repeats must be >= 1");
  if (!calibration.Check(&e)) return fail("calibration: " + e);
  return true;
}

Section4Result RunSection4(const models::ReflectorModel& m, twin::Twin* twin, const Section4Options& o,
                           const std::function<void(const std::string&)>& log) {
  const auto t0 = std::chrono::steady_clock::now();
  std::string why;
  if (!o.Check(&why)) throw std::invalid_argument("Section4Options: " + why);
  auto say = [&](const std::string& s) {
    if (log) log(s);
  };
  Section4Result res;
  const int n = m.num_nodes();
  const std::vector<bool> all(n, true);
  // 1. The base sphere.
  const twin::SiteCalibrationResult base = twin::SiteCalibrate(twin, nullptr, o.base_temperature_c, m.base_strokes(), all, all, o.base);
  res.base = RecordOf("base sphere", 0, 0, o.base_temperature_c, base, all);
  say(fmt::format("base sphere at {} degC: {}", o.base_temperature_c, base.BriefReport()));
  const Eigen::VectorXd s0_correction = base.strokes_m - m.base_strokes();
  // 2. The triangle of the default cap layout that holds the apex.
  const mesh::Layout cap = mesh::GenerateCapLayout();
  const TriangleLocator locator(cap);
  const LocateResult loc = locator.Locate(o.apex_azimuth_deg, o.apex_zenith_deg);
  if (!loc.ok())
    throw std::runtime_error(
        fmt::format("apex ({}, {}) deg: {} in the default layout", o.apex_azimuth_deg, o.apex_zenith_deg, LocateStatusName(loc.status)));
  res.triangle = loc.triangle;
  mesh::Layout tri;
  tri.trajectory_radius_m = cap.trajectory_radius_m;
  tri.cap_zenith_deg = cap.cap_zenith_deg;
  for (int k = 0; k < 6; ++k) tri.points.push_back(cap.points[static_cast<size_t>(cap.triangles[loc.triangle][k])]);
  tri.triangles.push_back({0, 1, 2, 3, 4, 5});
  res.triangle_layout = tri;
  const double tp = o.paraboloid_temperature_c;
  calib::VirtualCalibrator cal(m, o.calibration);
  std::vector<Eigen::VectorXd> site_strokes, nominal_strokes;
  std::vector<std::vector<calib::NodeStatus>> statuses;
  const char* labels[] = {"v1", "v2", "v3", "m12", "m23", "m31"};
  calib::CalibrationResult prev;
  for (int k = 0; k < 6; ++k) {
    const mesh::ApexPoint& p = tri.points[static_cast<size_t>(k)];
    const calib::CalibrationResult vc = cal.Calibrate(p.direction, tp, k ? &prev : nullptr);
    if (!vc.report.converged)
      throw std::runtime_error(fmt::format("virtual calibration of {} ({:.2f}, {:.2f}) failed: {}", labels[k], p.azimuth_deg, p.zenith_deg,
                                           vc.report.BriefReport()));
    prev = vc;
    const geometry::Paraboloid para(models::ParaboloidOf(m.config()), p.direction);
    const twin::ParaboloidSiteCalibration psc = twin::SiteCalibrateParaboloid(twin, para, vc, s0_correction, tp, o.paraboloid);
    const twin::SiteCalibrationResult& sc = psc.result;
    const std::vector<bool>& scored = psc.scored;
    say(fmt::format("paraboloid {} ({:.2f}, {:.2f}) at {} degC: {} ({} released in the virtual calibration)", labels[k], p.azimuth_deg,
                    p.zenith_deg, tp, sc.BriefReport(), vc.report.released.size()));
    res.paraboloids.push_back(RecordOf(labels[k], p.azimuth_deg, p.zenith_deg, tp, sc, scored));
    site_strokes.push_back(sc.strokes_m);
    nominal_strokes.push_back(vc.strokes_m + s0_correction);
    statuses.push_back(vc.status);
  }
  // 3. The interpolated paraboloid, open loop.
  const Interpolator site_db(InMemoryDatabase(m, tri, {tp}, base.strokes_m, site_strokes, statuses));
  const Interpolator nominal_db(InMemoryDatabase(m, tri, {tp}, base.strokes_m, nominal_strokes, statuses));
  const QueryResult q = site_db.Query(o.apex_azimuth_deg, o.apex_zenith_deg, tp);
  const QueryResult qn = nominal_db.Query(o.apex_azimuth_deg, o.apex_zenith_deg, tp);
  if (!q.ok() || !qn.ok()) throw std::runtime_error("interpolation at the apex refused: " + q.message + qn.message);
  const geometry::Paraboloid para(models::ParaboloidOf(m.config()), o.apex_azimuth_deg, o.apex_zenith_deg);
  const calib::TargetSurface target(para, m.geometry().nodes_m);
  // The nodes released by the six entries are not scored.
  std::vector<bool> scored(n);
  for (int i = 0; i < n; ++i) {
    bool tracking = true;
    for (const auto& st : statuses) tracking = tracking && st[i] == calib::NodeStatus::kTracking;
    scored[i] = target.in_aperture(i) && tracking;
  }
  res.open_loop = OpenLoop(twin, "open loop (site database)", o.apex_azimuth_deg, o.apex_zenith_deg, tp, q.strokes_m, target, scored,
                           o.open_loop_repeats);
  say(fmt::format("open loop at ({}, {}) from the six site calibrations: measured RMS {:.3f} mm, true {:.3f} mm", o.apex_azimuth_deg,
                  o.apex_zenith_deg, res.open_loop.measured_rms_m * 1e3, res.open_loop.true_rms_m * 1e3));
  res.open_loop_nominal = OpenLoop(twin, "open loop (nominal virtual calibrations + S0 correction)", o.apex_azimuth_deg, o.apex_zenith_deg,
                                   tp, qn.strokes_m, target, scored, o.open_loop_repeats);
  say(fmt::format("open loop from the nominal virtual calibrations: measured RMS {:.3f} mm, true {:.3f} mm",
                  res.open_loop_nominal.measured_rms_m * 1e3, res.open_loop_nominal.true_rms_m * 1e3));
  res.time_s = Seconds(t0);
  return res;
}

std::vector<twin::ObservedState> Section4Observations(const Section4Result& s4, const twin::Twin& twin, const Section4Options& o) {
  std::vector<twin::ObservedState> v;
  auto add = [&](const ShapeRecord& r, int repeats) {
    twin::ObservedState st;
    st.label = r.label;
    st.strokes_m = r.strokes_m;
    st.temperature_c = r.temperature_c;
    st.measured_m = r.measured_m;
    st.sigma_m = twin::MeasurementSigma(twin.config(), repeats);
    v.push_back(st);
  };
  add(s4.base, o.base.repeats);
  for (const auto& p : s4.paraboloids) add(p, o.paraboloid.repeats);
  return v;
}

bool EndToEndOptions::Check(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(edge_m > 1 && edge_m < 100) || rings < 1 || rings > 4) return fail("edge_m in (1, 100) m and rings in [1, 4]");
  // The database's one rule (the model's range is checked by the build).
  const double inf = std::numeric_limits<double>::infinity();
  if (std::string e; !database::CheckTemperatureList(temperatures_c, -inf, inf, &e)) return fail(e);
  if (samples < 1) return fail("samples must be >= 1");
  if (threads < 1) return fail("threads must be >= 1");
  return true;
}

EndToEndResult RunEndToEnd(const models::ReflectorModel& nominal, const models::ReflectorModel& updated, twin::Twin* twin,
                           const Eigen::VectorXd& base_site_strokes_m, const EndToEndOptions& o,
                           const std::function<void(const std::string&)>& log) {
  const auto t0 = std::chrono::steady_clock::now();
  std::string why;
  if (!o.Check(&why)) throw std::invalid_argument("EndToEndOptions: " + why);
  auto say = [&](const std::string& s) {
    if (log) log(s);
  };
  const mesh::Layout patch = mesh::SmallLayout(o.center_azimuth_deg, o.center_zenith_deg, o.edge_m, o.rings);
  namespace fs = std::filesystem;
  fs::create_directories(o.work_dir);
  std::unique_ptr<Interpolator> db[2];
  const models::ReflectorModel* models[2] = {&nominal, &updated};
  const char* names[2] = {"nominal", "updated"};
  for (int k = 0; k < 2; ++k) {
    calib::BuildOptions bo;
    bo.out_path = (fs::path(o.work_dir) / fmt::format("patch_{}.h5", names[k])).string();
    bo.overwrite = true;
    bo.threads = o.threads;
    bo.software_version = "twin-study";
    fs::remove(bo.out_path + ".journal");
    const calib::BuildSummary bs = calib::RunBuild(*models[k], patch, o.temperatures_c, bo);
    fs::remove(bo.out_path + ".journal");
    say(fmt::format("patch database from the {} model: {}", names[k], bs.BriefReport()));
    if (!bs.ok) throw std::runtime_error(fmt::format("the {} patch database failed: {}", names[k], bs.message));
    db[k] = Interpolator::Open(bo.out_path);
  }
  EndToEndResult res;
  res.build_time_s = Seconds(t0);
  const Eigen::VectorXd s0_correction = base_site_strokes_m - nominal.base_strokes();
  // The arms in the order the twin takes them for every sample.
  const std::vector<OpenLoopArm> arms = {
      {db[0].get(), nullptr, "nominal uncorrected"}, {db[0].get(), &s0_correction, "nominal + site S0"}, {db[1].get(), nullptr, "updated"}};
  OpenLoopOptions lo;
  lo.samples = o.samples;
  lo.seed = o.seed;
  const OpenLoopSummary ol = RunOpenLoop(twin, arms, lo, [&](const OpenLoopSample& s, int k) {
    say(
        fmt::format("sample {:2d}: apex ({:.2f}, {:.2f}) {:5.1f} degC: true aperture RMS nominal {:.2f} mm (uncorrected {:.1f} "
                    "mm), updated {:.2f} mm",
                    k, s.azimuth_deg, s.zenith_deg, s.temperature_c, s.true_rms_m[1] * 1e3, s.true_rms_m[0] * 1e3, s.true_rms_m[2] * 1e3));
  });
  for (const OpenLoopSample& q : ol.samples) {
    EndToEndSample s;
    s.azimuth_deg = q.azimuth_deg, s.zenith_deg = q.zenith_deg, s.temperature_c = q.temperature_c;
    s.rms_nominal_uncorrected_m = q.true_rms_m[0];
    s.rms_nominal_m = q.true_rms_m[1];
    s.rms_updated_m = q.true_rms_m[2];
    res.samples.push_back(s);
  }
  for (const auto& s : res.samples) {
    res.mean_rms_nominal_m += s.rms_nominal_m / res.samples.size();
    res.mean_rms_updated_m += s.rms_updated_m / res.samples.size();
    res.mean_rms_nominal_uncorrected_m += s.rms_nominal_uncorrected_m / res.samples.size();
    res.max_rms_nominal_m = std::max(res.max_rms_nominal_m, s.rms_nominal_m);
    res.max_rms_updated_m = std::max(res.max_rms_updated_m, s.rms_updated_m);
  }
  res.time_s = Seconds(t0);
  return res;
}

bool OpenLoopOptions::Check(std::string* why) const {
  if (samples >= 1) return true;
  if (why) *why = fmt::format("samples must be >= 1 (is {})", samples);
  return false;
}

std::string OpenLoopSummary::BriefReport(const std::vector<OpenLoopArm>& arms) const {
  std::string s = fmt::format("{} samples", samples.size());
  for (size_t k = 0; k < arms.size() && k < mean_rms_m.size(); ++k)
    s += fmt::format("; {}: true aperture RMS {:.3f} mm mean, {:.3f} median, {:.3f} max", arms[k].label, mean_rms_m[k] * 1e3,
                     median_rms_m[k] * 1e3, max_rms_m[k] * 1e3);
  return s + fmt::format(" ({:.1f} s)", time_s);
}

OpenLoopSummary RunOpenLoop(twin::Twin* twin, const std::vector<OpenLoopArm>& arms, const OpenLoopOptions& o,
                            const std::function<void(const OpenLoopSample&, int)>& on_sample) {
  const auto t0 = std::chrono::steady_clock::now();
  std::string why;
  if (!o.Check(&why)) throw std::invalid_argument("OpenLoopOptions: " + why);
  if (!twin) throw std::invalid_argument("RunOpenLoop: no twin");
  if (arms.empty()) throw std::invalid_argument("RunOpenLoop: no database");
  const models::ReflectorModel& m = twin->nominal();
  for (const OpenLoopArm& a : arms) {
    if (!a.db) throw std::invalid_argument("RunOpenLoop: arm '" + a.label + "' has no database");
    const database::DatabaseHeader& h = a.db->header();
    if (h.layout_sha256 != arms.front().db->header().layout_sha256)
      throw std::invalid_argument(fmt::format("RunOpenLoop: arm '{}' has another layout or temperature list (layout sha256 {} against {})",
                                              a.label, h.layout_sha256, arms.front().db->header().layout_sha256));
    if (h.actuator_ids != m.geometry().ids)
      throw std::invalid_argument(fmt::format("RunOpenLoop: the database of arm '{}' ({} actuators) is not of the twin's model's actuators "
                                              "({} actuators, {}): other ids or order",
                                              a.label, h.actuator_ids.size(), m.num_nodes(), m.config().path));
    if (a.stroke_offset_m && a.stroke_offset_m->size() != m.num_nodes())
      throw std::invalid_argument("RunOpenLoop: arm '" + a.label + "': stroke offset of the wrong size");
  }
  const database::DatabaseHeader& h = arms.front().db->header();
  const mesh::Layout& patch = h.layout;
  if (patch.triangles.empty() || h.temperatures_c.empty()) throw std::invalid_argument("RunOpenLoop: the database has no triangle");
  const double t_lo = h.temperatures_c.front(), t_hi = h.temperatures_c.back();
  twin::SeededRandom rng(o.seed, 11);
  OpenLoopSummary res;
  const size_t na = arms.size();
  for (int k = 0; k < o.samples; ++k) {
    // A random point of a random triangle of the layout (uniform in its area coordinates).
    const auto& tr = patch.triangles[static_cast<size_t>(rng.Uniform() * patch.triangles.size()) % patch.triangles.size()];
    double a = rng.Uniform(), b = rng.Uniform();
    if (a + b > 1) a = 1 - a, b = 1 - b;
    const Eigen::Vector3d dir =
        ((1 - a - b) * patch.points[tr[0]].direction + a * patch.points[tr[1]].direction + b * patch.points[tr[2]].direction).normalized();
    const mesh::ApexPoint p = mesh::Layout::PointFromDirection(dir);
    const double t = rng.Uniform(t_lo, t_hi);
    OpenLoopSample s;
    s.azimuth_deg = p.azimuth_deg, s.zenith_deg = p.zenith_deg, s.temperature_c = t;
    s.axis = dir;
    const geometry::Paraboloid para(models::ParaboloidOf(m.config()), dir);
    const calib::TargetSurface target(para, m.geometry().nodes_m);
    std::vector<bool> scored(m.num_nodes());
    for (int i = 0; i < m.num_nodes(); ++i) scored[i] = target.in_aperture(i);
    s.scored_nodes = static_cast<int>(std::count(scored.begin(), scored.end(), true));
    for (const OpenLoopArm& arm : arms) {
      const QueryResult q = arm.db->QueryAxis(dir, t);
      if (!q.ok())
        throw std::runtime_error(fmt::format("sample {} (apex ({:.4f}, {:.4f}) deg, {:.3f} degC): the query of '{}' was refused: {}", k,
                                             s.azimuth_deg, s.zenith_deg, t, arm.label, q.message));
      const twin::TwinResponse r = twin->Apply(arm.stroke_offset_m ? Eigen::VectorXd(q.strokes_m + *arm.stroke_offset_m) : q.strokes_m, t);
      s.true_rms_m.push_back(twin::MaskedRms(twin::ShapeErrors(m, &target, r.positions_m), scored));
      s.unsafe.push_back(q.any_unsafe);
    }
    if (on_sample) on_sample(s, k);
    res.samples.push_back(std::move(s));
  }
  res.mean_rms_m.assign(na, 0);
  res.max_rms_m.assign(na, 0);
  res.median_rms_m.assign(na, 0);
  for (size_t j = 0; j < na; ++j) {
    std::vector<double> v;
    for (const OpenLoopSample& s : res.samples) {
      res.mean_rms_m[j] += s.true_rms_m[j] / res.samples.size();
      res.max_rms_m[j] = std::max(res.max_rms_m[j], s.true_rms_m[j]);
      v.push_back(s.true_rms_m[j]);
    }
    std::sort(v.begin(), v.end());
    const size_t n = v.size();
    res.median_rms_m[j] = n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
  }
  res.time_s = Seconds(t0);
  return res;
}

}  // namespace fastcal::studies
