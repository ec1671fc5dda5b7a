#include "app/error_study_commands.h"

#include "app/common.h"
#include "calib/build.h"
#include "geometry/paraboloid.h"
#include "studies/error_study.h"
#include "interp/interpolator.h"
#include "mesh/layout.h"
#include "mesh/layout_generator.h"
#include "models/csv.h"

#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <sstream>
#include <thread>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#ifndef FASTCAL_SCRIPT_DIR
#define FASTCAL_SCRIPT_DIR "scripts"
#endif

namespace fastcal::app {

namespace {

namespace fs = std::filesystem;

struct ErrorStudyArgs {
  std::string db, work_dir, out_dir = "error-study", model, between = "auto";
  std::string python = "/usr/bin/python3", plot_script = std::string(FASTCAL_SCRIPT_DIR) + "/plot_error_study.py";
  int triangle = -1, temperature_apexes = 3, threads = 0, small_rings = 1;
  double azimuth_deg = NAN, zenith_deg = NAN, temperature_c = 10, small_edge_m = 12.4;
  std::string small_temperatures = "5,10,15";
  bool no_plot = false;
  // --map
  bool map = false;
  std::string map_apexes = "centroids";
  int map_count = 300, map_max_apexes = 0;
  std::uint64_t map_seed = 1;
  std::string map_triangles;  // comma list: only these triangles' centroids
  double near_edge_deg = 2.0;
  // --convergence
  bool convergence = false;
  std::string convergence_edges = "24.8,12.4,6.2,3.1";
  int convergence_triangle = 4;
  double shape_tolerance_m = 0;  // 0: the calibration's default
  bool continuous_target = false;  // experiment: aperture membership from the current direction
  bool displaced_sg = false;       // experiment: S_G at the nodes' displaced directions
  // --edge-probe
  bool edge_probe = false;
  int edge_probes = 8;
  std::string edge_epsilons = "0.001,0.0001";
  std::string edge_actuators;  // comma list of actuator indices (default: spread around the edge)
};

std::string Mm(double m) { return fmt::format("{:.6f}", 1e3 * m); }

// Builds a database of `layout` x `temps` into `path` (replacing it) and drops its journal.
void BuildStudyDatabase(const models::ReflectorModel& model, const mesh::Layout& layout, const std::vector<double>& temps,
                        const std::string& path, int threads, const calib::CalibrationOptions* calibration = nullptr) {
  calib::BuildOptions o;
  if (calibration) {
    o.calibration = *calibration;
    o.retry.shape_tolerance_m = calibration->shape_tolerance_m;
    o.retry.aperture_from_current_direction = calibration->aperture_from_current_direction;
  }
  o.out_path = path;
  o.overwrite = true;
  o.threads = threads;
  o.software_version = SoftwareVersion();
  const calib::BuildSummary bs = calib::RunBuild(model, layout, temps, o);
  if (!bs.ok) throw std::runtime_error(fmt::format("building the study's database {} failed: {}", path, bs.BriefReport()));
  spdlog::info("{}", bs.BriefReport());
  std::error_code ec;
  fs::remove(path + ".journal", ec);
}

void RunPlot(const ErrorStudyArgs& a, const std::string& what) {
  if (a.no_plot) return;
  util::RunProgramOptions ro;
  ro.output = util::RunProgramOptions::Output::kInherit;
  const util::RunProgramResult run = util::RunProgram({a.python, a.plot_script, "--dir", a.out_dir, "--what", what}, ro);
  if (!run.ok())
    throw std::runtime_error(fmt::format("the plot script {} failed ({}; see above); the CSV files are written", a.plot_script, run.message));
}

int StudyThreads(int threads) {
  if (threads > 0) return threads;
  const unsigned hc = std::thread::hardware_concurrency();
  return hc > 0 ? static_cast<int>(hc) : 1;
}

const std::vector<std::string>& ClassNames() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> v;
    for (int c = 0; c < studies::kNumActuatorClasses; ++c) v.push_back(studies::ActuatorClassName(static_cast<studies::ActuatorClass>(c)));
    return v;
  }();
  return names;
}

// ---------------------------------------------------------------------------------
// --map: the whole cap (or whatever the database's layout covers).
void RunMapCommand(const ErrorStudyArgs& a, const models::ReflectorModel& model, const std::string& db_path) {
  const auto ip = interp::Interpolator::Open(db_path);
  const auto& h = ip->header();
  const auto& knots = h.temperatures_c;
  if (a.temperature_c < knots.front() || a.temperature_c > knots.back())
    throw std::runtime_error(fmt::format("--temperature-c {} is outside the database's range [{}, {}] degC", a.temperature_c,
                                         knots.front(), knots.back()));
  std::vector<studies::StudyApex> apexes;
  if (!a.map_triangles.empty()) {
    if (a.map_apexes != "centroids") throw std::runtime_error("--map-triangles takes the listed triangles' centroids; not with --map-apexes random");
    const std::vector<studies::StudyApex> all = studies::TriangleCentroidApexes(h.layout);
    for (double t : ParseDoubleList("--map-triangles", a.map_triangles)) {
      if (t != std::floor(t) || t < 0 || t >= static_cast<double>(all.size()))
        throw std::runtime_error(fmt::format("--map-triangles: {} is not a triangle of {} (0..{})", t, db_path, all.size() - 1));
      apexes.push_back(all[static_cast<size_t>(t)]);
    }
  } else if (a.map_apexes == "centroids") {
    apexes = studies::TriangleCentroidApexes(h.layout);
  } else if (a.map_apexes == "random") {
    apexes = studies::RandomLayoutApexes(h.layout, a.map_count, a.map_seed);
  } else {
    throw std::runtime_error(fmt::format("--map-apexes '{}': give 'centroids' (one per triangle) or 'random' (--map-count of them)",
                                         a.map_apexes));
  }
  // Warm-start order: zenith bands about one mean edge wide, swept in alternating azimuth.
  const mesh::LayoutStats stats = mesh::ComputeLayoutStats(h.layout);
  const double band_deg = std::max(0.05, stats.edge_mean_m / h.layout.trajectory_radius_m * 180.0 / M_PI);
  std::vector<studies::StudyApex> ordered;
  for (int i : studies::WarmStartOrder(apexes, band_deg)) ordered.push_back(apexes[i]);
  if (a.map_max_apexes > 0 && static_cast<int>(ordered.size()) > a.map_max_apexes) {
    // Every k-th of the ordered list: an even thinning of the cap, still in warm-start order.
    std::vector<studies::StudyApex> thin;
    for (int k = 0; k < a.map_max_apexes; ++k)
      thin.push_back(ordered[static_cast<size_t>(static_cast<long>(k) * ordered.size() / a.map_max_apexes)]);
    ordered.swap(thin);
  }
  studies::ErrorMapOptions mo;
  mo.temperature_c = a.temperature_c;
  mo.threads = StudyThreads(a.threads);
  mo.near_edge_deg = a.near_edge_deg;
  spdlog::info("error map: {} apexes ({}) of {} ({} triangles), T = {} degC, {} chains, zenith bands {:.2f} deg", ordered.size(),
               a.map_apexes, db_path, h.layout.triangles.size(), a.temperature_c, mo.threads, band_deg);
  auto last_log = std::chrono::steady_clock::now();
  const auto t_start = last_log;
  const studies::ErrorMapResult res = studies::RunErrorMap(model, *ip, ordered, mo, [&](const studies::MapRow& r, int done, int total) {
    const auto now = std::chrono::steady_clock::now();
    if (!r.converged)
      spdlog::warn("FE truth at {} (az {:.3f}, zen {:.3f} deg) failed: {}", r.apex.label, r.apex.azimuth_deg, r.apex.zenith_deg, r.message);
    if (done < total && now - last_log < std::chrono::seconds(10)) return;
    last_log = now;
    const double el = std::chrono::duration<double>(now - t_start).count();
    const double eta = done > 0 ? el / done * (total - done) : 0;
    spdlog::info("map: {}/{} apexes, {:.0f} s, ETA {:.0f} s; last {} (az {:.2f}, zen {:.2f}): initial {:.3f} mm, improved {:.3f} mm [FE {:.2f} s]",
                 done, total, el, eta, r.apex.label, r.apex.azimuth_deg, r.apex.zenith_deg, 1e3 * r.detail.errors.rms_initial_m,
                 1e3 * r.detail.errors.rms_improved_m, r.truth_time_s);
  });

  // map.csv
  std::string csv = "order,chain,label,azimuth_deg,zenith_deg,triangle,converged,cold_start,rim_sliver,entries_released,truth_released,"
                    "rms_initial_mm,rms_improved_mm,rms_aperture_initial_mm,rms_aperture_improved_mm,ratio,max_initial_mm,max_improved_mm";
  for (const auto& c : ClassNames()) csv += fmt::format(",n_{0},rms_initial_{0}_mm,rms_improved_{0}_mm,max_initial_{0}_mm,max_improved_{0}_mm", c);
  csv += ",worst_initial_actuator,worst_initial_class,worst_initial_offset_deg,worst_initial_node_zenith_deg,worst_improved_actuator,"
         "worst_improved_class,worst_improved_offset_deg,worst_improved_node_zenith_deg,truth_time_s,x,y,z\n";
  std::array<studies::ClassErrors, studies::kNumActuatorClasses> totals;
  studies::ClassErrors all;
  std::vector<double> ratios;
  for (const auto& r : res.rows) {
    const auto& d = r.detail;
    const auto& e = d.errors;
    csv += fmt::format("{},{},{},{},{},{},{},{},{},{},{}", r.index, r.chain, r.apex.label, models::ExactDouble(r.apex.azimuth_deg),
                       models::ExactDouble(r.apex.zenith_deg), d.triangle, r.converged ? 1 : 0, r.cold_start ? 1 : 0, d.rim_sliver ? 1 : 0,
                       d.entries_released ? 1 : 0, r.truth_released);
    if (!r.converged) {
      csv += std::string(7 + 5 * studies::kNumActuatorClasses + 8, ',');
      csv += fmt::format("{},{},{},{}\n", r.truth_time_s, models::ExactDouble(r.apex.axis.x()), models::ExactDouble(r.apex.axis.y()),
                         models::ExactDouble(r.apex.axis.z()));
      continue;
    }
    csv += fmt::format(",{},{},{},{},{:.6f},{},{}", Mm(e.rms_initial_m), Mm(e.rms_improved_m), Mm(e.rms_aperture_initial_m),
                       Mm(e.rms_aperture_improved_m), e.ratio(), Mm(e.max_initial_m), Mm(e.max_improved_m));
    for (int c = 0; c < studies::kNumActuatorClasses; ++c) {
      const auto& ce = d.by_class[c];
      csv += fmt::format(",{},{},{},{},{}", ce.count, Mm(ce.rms_initial_m()), Mm(ce.rms_improved_m()), Mm(ce.max_initial_m),
                         Mm(ce.max_improved_m));
      totals[c].Merge(ce);
      all.Merge(ce);
    }
    csv += fmt::format(",{},{},{:.4f},{:.4f},{},{},{:.4f},{:.4f},{:.4f},{},{},{}\n", d.worst_initial, studies::ActuatorClassName(d.worst_initial_class),
                       d.worst_initial_offset_deg, d.worst_initial_node_zenith_deg, d.worst_improved,
                       studies::ActuatorClassName(d.worst_improved_class),
                       d.worst_improved_offset_deg, d.worst_improved_node_zenith_deg, r.truth_time_s,
                       models::ExactDouble(r.apex.axis.x()), models::ExactDouble(r.apex.axis.y()), models::ExactDouble(r.apex.axis.z()));
    ratios.push_back(e.ratio());
  }
  const int ok_rows = static_cast<int>(ratios.size());
  // map_classes.csv: totals per class over all apexes.
  std::string cls = "class,actuators_per_apex,rms_initial_mm,rms_improved_mm,max_initial_mm,max_improved_mm,share_sumsq_initial,share_sumsq_improved\n";
  for (int c = 0; c < studies::kNumActuatorClasses; ++c) {
    const auto& t = totals[c];
    cls += fmt::format("{},{:.3f},{},{},{},{},{:.6f},{:.6f}\n", ClassNames()[c], ok_rows > 0 ? double(t.count) / ok_rows : 0.0,
                       Mm(t.rms_initial_m()), Mm(t.rms_improved_m()), Mm(t.max_initial_m), Mm(t.max_improved_m),
                       all.sumsq_initial_m2 > 0 ? t.sumsq_initial_m2 / all.sumsq_initial_m2 : 0.0,
                       all.sumsq_improved_m2 > 0 ? t.sumsq_improved_m2 / all.sumsq_improved_m2 : 0.0);
  }
  cls += fmt::format("all,{:.3f},{},{},{},{},1,1\n", ok_rows > 0 ? double(all.count) / ok_rows : 0.0, Mm(all.rms_initial_m()),
                     Mm(all.rms_improved_m()), Mm(all.max_initial_m), Mm(all.max_improved_m));
  // map_profile.csv: errors against the edge offset at the query (released actuators left out).
  std::string prof = "offset_lo_deg,offset_hi_deg,offset_deg,count,rms_initial_mm,rms_improved_mm,max_initial_mm,max_improved_mm,share_sumsq_initial,share_sumsq_improved\n";
  double pi = 0, pm = 0;
  for (const auto& b : res.profile.bins) {
    pi += b.sumsq_initial_m2;
    pm += b.sumsq_improved_m2;
  }
  for (int k = 0; k < res.profile.num_bins(); ++k) {
    const auto& b = res.profile.bins[k];
    if (b.count == 0) continue;
    const double lo = res.profile.min_deg + k * res.profile.bin_deg;
    prof += fmt::format("{:g},{:g},{:g},{},{},{},{},{},{:.6f},{:.6f}\n", lo, lo + res.profile.bin_deg, res.profile.BinCentreDeg(k), b.count,
                        Mm(b.rms_initial_m()), Mm(b.rms_improved_m()), Mm(b.max_initial_m), Mm(b.max_improved_m),
                        pi > 0 ? b.sumsq_initial_m2 / pi : 0.0, pm > 0 ? b.sumsq_improved_m2 / pm : 0.0);
  }
  std::sort(ratios.begin(), ratios.end());
  const double median = ratios.empty() ? NAN : ratios[ratios.size() / 2];
  nlohmann::json meta = {{"database", db_path}, {"database_temperatures_c", knots}, {"temperature_c", a.temperature_c},
                         {"apexes", a.map_apexes}, {"apex_count", res.rows.size()}, {"failed", res.failed},
                         {"converged", ok_rows}, {"chains", res.chains}, {"near_edge_deg", a.near_edge_deg},
                         {"triangles", h.layout.triangles.size()}, {"points", h.layout.points.size()},
                         {"rms_all_initial_mm", 1e3 * all.rms_initial_m()}, {"rms_all_improved_mm", 1e3 * all.rms_improved_m()},
                         {"median_ratio", median}, {"model", ModelJson(model)}, {"map_time_s", res.time_s},
                         {"software_version", SoftwareVersion()}};
  if (a.map_apexes == "random") meta["seed"] = a.map_seed;
  const fs::path out(a.out_dir);
  WriteFileAtomically((out / "map.csv").string(), csv);
  WriteFileAtomically((out / "map_classes.csv").string(), cls);
  WriteFileAtomically((out / "map_profile.csv").string(), prof);
  WriteFileAtomically((out / "map.json").string(), meta.dump(1) + "\n");
  fmt::print("error map: {} apexes ({} failed) in {:.0f} s; RMS over all apexes and actuators: initial {:.3f} mm, improved {:.3f} mm; "
             "improved / initial per apex: median {:.1f} %, range {:.1f}-{:.1f} % (paper, one triangle: 10-15 %)\n",
             res.rows.size(), res.failed, res.time_s, 1e3 * all.rms_initial_m(), 1e3 * all.rms_improved_m(), 100 * median,
             ratios.empty() ? NAN : 100 * ratios.front(), ratios.empty() ? NAN : 100 * ratios.back());
  fmt::print("wrote {}/{{map.csv, map_classes.csv, map_profile.csv, map.json}}\n", a.out_dir);
  std::fflush(stdout);
  if (res.failed > 0) spdlog::warn("{} FE truths failed (rows with converged = 0 in map.csv)", res.failed);
  RunPlot(a, "map");
  if (!a.no_plot) fmt::print("wrote {}/map.png and {}/map_profile.png\n", a.out_dir, a.out_dir);
}

// ---------------------------------------------------------------------------------
// --edge-probe: is the FE stroke continuous where the aperture edge crosses a node?
void RunEdgeProbeCommand(const ErrorStudyArgs& a, const models::ReflectorModel& model, double az0, double zen0) {
  studies::EdgeProbeOptions po;
  po.temperature_c = a.temperature_c;
  po.probes = a.edge_probes;
  po.epsilons_deg = ParseDoubleList("--edge-epsilons-deg", a.edge_epsilons);
  po.calibration.aperture_from_current_direction = a.continuous_target;
  if (!a.edge_actuators.empty())
    for (double x : ParseDoubleList("--edge-actuators", a.edge_actuators)) {
      if (x != std::floor(x) || x < 0 || x >= model.num_nodes())
        throw std::runtime_error(fmt::format("--edge-actuators: {} is not an actuator index (0..{})", x, model.num_nodes() - 1));
      po.actuators.push_back(static_cast<int>(x));
    }
  std::string why;
  if (!po.Check(&why)) throw std::runtime_error("--edge-probes/--edge-epsilons-deg: " + why);
  spdlog::info("edge probe: axis az {} zen {} deg, T = {} degC, {} actuators near the aperture edge, epsilon {} deg", az0, zen0,
               a.temperature_c, po.probes, a.edge_epsilons);
  const std::vector<studies::EdgeProbeRow> rows = studies::ProbeApertureEdge(model, geometry::AxisFromPointing(az0, zen0), po);
  std::string csv = "actuator,actuator_id,azimuth_about_axis_deg,node_zenith_deg,epsilon_deg,converged,stroke_inside_mm,stroke_outside_mm,"
                    "jump_mm,max_other_jump_mm,max_other_actuator,geometric_inside_mm,target_jump_mm,lateral_offset_mm\n";
  fmt::print("{:>8s} {:>8s} {:>9s} {:>10s} {:>10s} {:>14s} {:>14s} {:>12s}\n", "actuator", "az [deg]", "eps [deg]", "jump [mm]",
             "others [mm]", "target d [mm]", "lateral [mm]", "jump/target");
  for (const auto& r : rows) {
    csv += fmt::format("{},{},{:.4f},{:.4f},{:g},{},{},{},{},{},{},{},{},{}\n", r.actuator, model.geometry().ids[r.actuator], r.azimuth_about_axis_deg,
                       r.node_zenith_deg, r.epsilon_deg, r.converged ? 1 : 0, Mm(r.stroke_inside_m), Mm(r.stroke_outside_m), Mm(r.jump_m),
                       Mm(r.max_other_jump_m), r.max_other_actuator, Mm(r.geometric_inside_m), Mm(r.target_jump_m), Mm(r.lateral_offset_m));
    fmt::print("{:8d} {:8.2f} {:9g} {:10.4f} {:10.4f} {:14.4f} {:14.2f} {:12.3f}\n", r.actuator, r.azimuth_about_axis_deg, r.epsilon_deg,
               1e3 * r.jump_m, 1e3 * r.max_other_jump_m, 1e3 * r.target_jump_m, 1e3 * r.lateral_offset_m,
               r.target_jump_m != 0 ? r.jump_m / r.target_jump_m : NAN);
  }
  WriteFileAtomically((fs::path(a.out_dir) / "edge_probe.csv").string(), csv);
  const std::vector<studies::EdgeProbeKink> kinks = studies::EdgeProbeKinks(rows);
  std::string kcsv = "actuator,actuator_id,node_zenith_deg,lateral_offset_mm,jump0_mm,kink_mm_per_deg,geometric_kink_mm_per_deg,kink_ratio\n";
  if (!kinks.empty())
    fmt::print("\n{:>8s} {:>9s} {:>12s} {:>10s} {:>14s} {:>14s} {:>10s}\n", "actuator", "node zen", "lateral [mm]", "jump0 [mm]",
               "kink [mm/deg]", "S_G kink", "ratio");
  for (const auto& k : kinks) {
    kcsv += fmt::format("{},{},{:.4f},{},{},{},{},{:.4f}\n", k.actuator, model.geometry().ids[k.actuator], k.node_zenith_deg,
                        Mm(k.lateral_offset_m), Mm(k.jump0_m), Mm(k.kink_m_per_deg), Mm(k.geometric_kink_m_per_deg), k.ratio());
    fmt::print("{:8d} {:9.3f} {:12.2f} {:10.4f} {:14.2f} {:14.2f} {:10.3f}\n", k.actuator, k.node_zenith_deg, 1e3 * k.lateral_offset_m,
               1e3 * k.jump0_m, 1e3 * k.kink_m_per_deg, 1e3 * k.geometric_kink_m_per_deg, k.ratio());
  }
  WriteFileAtomically((fs::path(a.out_dir) / "edge_probe_kinks.csv").string(), kcsv);
  fmt::print("wrote {}/edge_probe.csv and edge_probe_kinks.csv\n", a.out_dir);
}

// ---------------------------------------------------------------------------------
// --convergence: one triangle of SmallLayout at several edge lengths.
void RunConvergenceCommand(const ErrorStudyArgs& a, const models::ReflectorModel& model, double az0, double zen0) {
  const std::vector<double> edges = ParseDoubleList("--convergence-edges-m", a.convergence_edges);
  if (edges.size() < 2) throw std::runtime_error("--convergence-edges-m: give at least two edge lengths (an order needs two)");
  for (double e : edges)
    if (!(e > 0)) throw std::runtime_error(fmt::format("--convergence-edges-m: {} m is not a positive edge length", e));
  if (a.convergence_triangle < 0 || a.convergence_triangle > 5)
    throw std::runtime_error(fmt::format("--convergence-triangle {}: a one-ring SmallLayout has triangles 0..5", a.convergence_triangle));
  const std::string work = a.work_dir.empty() ? (fs::path(a.out_dir) / "work").string() : a.work_dir;
  fs::create_directories(work);
  studies::ErrorMapOptions mo;
  mo.temperature_c = a.temperature_c;
  mo.threads = 1;  // seven apexes: one warm-started chain
  mo.near_edge_deg = a.near_edge_deg;
  if (a.shape_tolerance_m > 0) mo.calibration.shape_tolerance_m = a.shape_tolerance_m;
  mo.calibration.aperture_from_current_direction = a.continuous_target;
  struct Level {
    double edge_nominal_m = 0, edge_mean_m = 0;
    studies::ErrorMapResult res;
  };
  std::vector<Level> levels;
  std::string rows = "edge_nominal_m,edge_mean_m,label,azimuth_deg,zenith_deg,class,count,rms_initial_mm,rms_improved_mm,max_initial_mm,max_improved_mm,truth_released\n";
  std::string dsg = "edge_nominal_m,edge_mean_m,class,actuators_per_apex,rms_improved_standard_mm,rms_improved_sg_interpolated_dirs_mm,rms_improved_sg_truth_dirs_mm\n";
  for (double e : edges) {
    Level lv;
    lv.edge_nominal_m = e;
    const mesh::Layout layout = mesh::SubLayout(mesh::SmallLayout(az0, zen0, e, 1), {a.convergence_triangle});
    lv.edge_mean_m = mesh::ComputeLayoutStats(layout).edge_mean_m;
    const std::string path = (fs::path(work) / fmt::format("convergence_e{:g}.h5", e)).string();
    spdlog::info("convergence: edge {} m (mean {:.4f} m): building {} (triangle {} of SmallLayout at az {} zen {} deg, 6 paraboloids, {} degC)",
                 e, lv.edge_mean_m, path, a.convergence_triangle, az0, zen0, a.temperature_c);
    BuildStudyDatabase(model, layout, {a.temperature_c}, path, a.threads, &mo.calibration);
    const auto ip = interp::Interpolator::Open(path);
    lv.res = studies::RunErrorMap(model, *ip, studies::TriangleInteriorApexes(layout, 0), mo);
    if (lv.res.failed > 0) throw std::runtime_error(fmt::format("convergence: {} FE truths failed at edge {} m", lv.res.failed, e));
    for (const auto& r : lv.res.rows) {
      const auto& d = r.detail;
      auto line = [&](const std::string& cname, const studies::ClassErrors& ce) {
        rows += fmt::format("{:g},{:.6f},{},{},{},{},{},{},{},{},{},{}\n", e, lv.edge_mean_m, r.apex.label,
                            models::ExactDouble(r.apex.azimuth_deg), models::ExactDouble(r.apex.zenith_deg), cname, ce.count,
                            Mm(ce.rms_initial_m()), Mm(ce.rms_improved_m()), Mm(ce.max_initial_m), Mm(ce.max_improved_m), r.truth_released);
      };
      studies::ClassErrors all;
      for (int c = 0; c < studies::kNumActuatorClasses; ++c) {
        line(ClassNames()[c], d.by_class[c]);
        all.Merge(d.by_class[c]);
      }
      line("all", all);
    }
    if (a.displaced_sg) {
      const auto dr = studies::RunDisplacedSgExperiment(model, layout, studies::TriangleInteriorApexes(layout, 0), a.temperature_c,
                                                       a.near_edge_deg, mo.calibration);
      std::array<studies::ClassErrors, studies::kNumActuatorClasses> gi, gt;
      for (const auto& r : dr)
        for (int c = 0; c < studies::kNumActuatorClasses; ++c) {
          gi[c].Merge(r.interpolated[c]);
          gt[c].Merge(r.truth[c]);
        }
      studies::ClassErrors ai, at;
      for (int c = 0; c < studies::kNumActuatorClasses; ++c) {
        ai.Merge(gi[c]);
        at.Merge(gt[c]);
        dsg += fmt::format("{:g},{:.6f},{},{:.3f},{},{},{}\n", e, lv.edge_mean_m, ClassNames()[c], double(gi[c].count) / dr.size(),
                           Mm(gi[c].rms_initial_m()), Mm(gi[c].rms_improved_m()), Mm(gt[c].rms_improved_m()));
      }
      dsg += fmt::format("{:g},{:.6f},all,{:.3f},{},{},{}\n", e, lv.edge_mean_m, double(ai.count) / dr.size(), Mm(ai.rms_initial_m()),
                         Mm(ai.rms_improved_m()), Mm(at.rms_improved_m()));
      const auto& cr = gi[static_cast<int>(studies::ActuatorClass::kCrossing)];
      const auto& ct = gt[static_cast<int>(studies::ActuatorClass::kCrossing)];
      spdlog::info("displaced-S_G experiment, edge {} m: RMS improved all / crossing: standard {:.4f} / {:.4f} mm, S_G at interpolated "
                   "node directions {:.4f} / {:.4f} mm, at the truth's directions {:.4f} / {:.4f} mm",
                   e, 1e3 * ai.rms_initial_m(), 1e3 * cr.rms_initial_m(), 1e3 * ai.rms_improved_m(), 1e3 * cr.rms_improved_m(),
                   1e3 * at.rms_improved_m(), 1e3 * ct.rms_improved_m());
    }
    spdlog::info("convergence: edge {} m: mean RMS initial {:.4f} mm, improved {:.4f} mm", e,
                 [&] { double s = 0; for (const auto& r : lv.res.rows) s += r.detail.errors.rms_initial_m; return 1e3 * s / lv.res.rows.size(); }(),
                 [&] { double s = 0; for (const auto& r : lv.res.rows) s += r.detail.errors.rms_improved_m; return 1e3 * s / lv.res.rows.size(); }());
    levels.push_back(std::move(lv));
  }
  // Per level and class, over the seven apexes: RMS within the class, its contribution
  // to the all-actuator RMS (sqrt(class sum of squares / all actuators)), the maximum.
  const int ncls = studies::kNumActuatorClasses + 1;  // + all
  auto cname = [&](int c) { return c < studies::kNumActuatorClasses ? ClassNames()[c] : std::string("all"); };
  std::vector<std::vector<studies::ClassErrors>> agg(levels.size(), std::vector<studies::ClassErrors>(ncls));
  std::vector<int> total_actuators(levels.size(), 0);
  for (size_t l = 0; l < levels.size(); ++l)
    for (const auto& r : levels[l].res.rows)
      for (int c = 0; c < studies::kNumActuatorClasses; ++c) {
        agg[l][c].Merge(r.detail.by_class[c]);
        agg[l][ncls - 1].Merge(r.detail.by_class[c]);
        total_actuators[l] += r.detail.by_class[c].count;
      }
  std::string sum = "edge_nominal_m,edge_mean_m,class,actuators_per_apex,rms_initial_mm,rms_improved_mm,contribution_initial_mm,contribution_improved_mm,max_initial_mm,max_improved_mm\n";
  for (size_t l = 0; l < levels.size(); ++l)
    for (int c = 0; c < ncls; ++c) {
      const auto& g = agg[l][c];
      const int n_ap = static_cast<int>(levels[l].res.rows.size());
      sum += fmt::format("{:g},{:.6f},{},{:.3f},{},{},{},{},{},{}\n", levels[l].edge_nominal_m, levels[l].edge_mean_m, cname(c),
                         double(g.count) / n_ap, Mm(g.rms_initial_m()), Mm(g.rms_improved_m()),
                         Mm(std::sqrt(g.sumsq_initial_m2 / total_actuators[l])), Mm(std::sqrt(g.sumsq_improved_m2 / total_actuators[l])),
                         Mm(g.max_initial_m), Mm(g.max_improved_m));
    }
  // Observed orders: least-squares slope over all levels, and per halving.
  std::vector<double> hs;
  for (const auto& lv : levels) hs.push_back(lv.edge_mean_m);
  std::string ord = "class,quantity,method,order_fit,orders_pairwise\n";
  fmt::print("observed convergence orders (e ~ h^p, least squares over {} edge lengths; pairwise in brackets):\n", levels.size());
  fmt::print("  {:13s} {:>22s} {:>22s} {:>22s}\n", "class", "RMS in class", "contribution to RMS", "max |difference|");
  for (int c = 0; c < ncls; ++c) {
    std::string line = fmt::format("  {:13s}", cname(c));
    for (const char* method : {"initial", "improved"}) {
      const bool imp = std::string(method) == "improved";
      for (const char* q : {"rms", "contribution", "max"}) {
        std::vector<double> ev;
        for (size_t l = 0; l < levels.size(); ++l) {
          const auto& g = agg[l][c];
          const double ss = imp ? g.sumsq_improved_m2 : g.sumsq_initial_m2;
          if (std::string(q) == "rms") ev.push_back(g.count > 0 ? std::sqrt(ss / g.count) : 0.0);
          else if (std::string(q) == "contribution") ev.push_back(std::sqrt(ss / total_actuators[l]));
          else ev.push_back(imp ? g.max_improved_m : g.max_initial_m);
        }
        std::string pw;
        for (size_t l = 0; l + 1 < levels.size(); ++l)
          pw += fmt::format("{}{:.2f}", l ? ";" : "", studies::FitOrder({hs[l], hs[l + 1]}, {ev[l], ev[l + 1]}));
        const double p = studies::FitOrder(hs, ev);
        ord += fmt::format("{},{},{},{:.4f},{}\n", cname(c), q, method, p, pw);
        if (imp) line += fmt::format(" {:>9s} [{}]", fmt::format("{:.2f}", p), pw);
      }
    }
    fmt::print("{} (improved)\n", line);
  }
  nlohmann::json meta = {{"azimuth_deg", az0}, {"zenith_deg", zen0}, {"triangle_of_small_layout", a.convergence_triangle},
                         {"temperature_c", a.temperature_c}, {"edges_nominal_m", edges}, {"edges_mean_m", hs},
                         {"near_edge_deg", a.near_edge_deg}, {"shape_tolerance_m", mo.calibration.shape_tolerance_m},
                         {"aperture_from_current_direction", a.continuous_target}, {"displaced_sg_experiment", a.displaced_sg},
                         {"model", ModelJson(model)}, {"software_version", SoftwareVersion()}};
  const fs::path out(a.out_dir);
  WriteFileAtomically((out / "convergence.csv").string(), rows);
  WriteFileAtomically((out / "convergence_summary.csv").string(), sum);
  WriteFileAtomically((out / "convergence_orders.csv").string(), ord);
  WriteFileAtomically((out / "convergence.json").string(), meta.dump(1) + "\n");
  if (a.displaced_sg) WriteFileAtomically((out / "convergence_displaced_sg.csv").string(), dsg);
  fmt::print("wrote {}/{{convergence.csv, convergence_summary.csv, convergence_orders.csv, convergence.json}}\n", a.out_dir);
  std::fflush(stdout);
  RunPlot(a, "convergence");
  if (!a.no_plot) fmt::print("wrote {}/convergence.png\n", a.out_dir);
}

void RunErrorStudyCommand(const ErrorStudyArgs& a) {
  const bool have_apex = !std::isnan(a.azimuth_deg) || !std::isnan(a.zenith_deg);
  if (have_apex && (std::isnan(a.azimuth_deg) || std::isnan(a.zenith_deg)))
    throw std::runtime_error("give both --azimuth-deg and --zenith-deg (an apex inside the triangle of interest)");
  if (have_apex && a.triangle >= 0) throw std::runtime_error("give --triangle or --azimuth-deg/--zenith-deg, not both");
  if (have_apex) {
    RequireFinite("--azimuth-deg", a.azimuth_deg);
    RequireFinite("--zenith-deg", a.zenith_deg);
  }
  RequireFinite("--temperature-c", a.temperature_c);
  if (a.temperature_apexes < 0 || a.temperature_apexes > 3) throw std::runtime_error("--temperature-apexes must be 0..3");
  if (!a.no_plot) {
    if (access(a.python.c_str(), X_OK) != 0)
      throw std::runtime_error(fmt::format("--python {}: not an executable (the plot needs Debian's python3 with "
                                           "python3-matplotlib and python3-numpy; or give --no-plot)", a.python));
    if (!fs::is_regular_file(a.plot_script))
      throw std::runtime_error(fmt::format("--plot-script {}: no such file (or give --no-plot)", a.plot_script));
  }
  if (int(a.map) + int(a.convergence) + int(a.edge_probe) > 1)
    throw std::runtime_error("give one of --map, --convergence and --edge-probe (separate runs)");
  if (a.map || a.convergence || a.edge_probe) {
    const char* mode = a.map ? "--map" : a.convergence ? "--convergence" : "--edge-probe";
    if (a.triangle >= 0) throw std::runtime_error(fmt::format("--triangle is for the one-triangle study, not {}", mode));
    if (a.between != "auto") throw std::runtime_error(fmt::format("--between-knots-c is for the one-triangle study, not {}", mode));
    if (!(a.near_edge_deg >= 0) || !std::isfinite(a.near_edge_deg))
      throw std::runtime_error(fmt::format("--near-edge-deg {} must be a finite angle >= 0", a.near_edge_deg));
  }
  if (a.map) {
    if (have_apex && !a.db.empty())
      throw std::runtime_error("--azimuth-deg/--zenith-deg with --map and --db: the map covers the database's whole layout "
                               "(without --db they place the built-in database)");
    if (a.map_count < 1) throw std::runtime_error(fmt::format("--map-count {} must be >= 1", a.map_count));
    if (a.map_max_apexes < 0) throw std::runtime_error(fmt::format("--map-max-apexes {} must be >= 0 (0: all)", a.map_max_apexes));
  }
  if (a.convergence && !a.db.empty())
    throw std::runtime_error("--convergence builds its own patch databases (one per edge length); it takes no --db");
  if (!(a.shape_tolerance_m >= 0) || !std::isfinite(a.shape_tolerance_m))
    throw std::runtime_error(fmt::format("--shape-tolerance-m {} must be >= 0", a.shape_tolerance_m));
  if (a.shape_tolerance_m > 0 && !a.convergence) throw std::runtime_error("--shape-tolerance-m is for --convergence only");
  if (a.displaced_sg && !a.convergence) throw std::runtime_error("--displaced-sg-experiment is for --convergence only");
  if (a.continuous_target && !a.convergence && !a.edge_probe)
    throw std::runtime_error("--continuous-target is an experiment for --convergence and --edge-probe only");
  if (a.edge_probe && !a.db.empty()) throw std::runtime_error("--edge-probe compares FE truths only; it takes no --db");
  if (a.threads < 0) throw std::runtime_error(fmt::format("--threads {} must be >= 0 (0: all cores)", a.threads));
  fs::create_directories(a.out_dir);
  const double az0 = have_apex ? a.azimuth_deg : 30.0, zen0 = have_apex ? a.zenith_deg : 15.0;

  const models::ReflectorModel model = LoadModel(a.model);
  if (a.convergence) return RunConvergenceCommand(a, model, az0, zen0);
  if (a.edge_probe) return RunEdgeProbeCommand(a, model, az0, zen0);
  std::string db_path = a.db;
  if (db_path.empty()) {
    const std::string work = a.work_dir.empty() ? (fs::path(a.out_dir) / "work").string() : a.work_dir;
    fs::create_directories(work);
    db_path = (fs::path(work) / "error_study_small.h5").string();
    const std::vector<double> temps = ParseDoubleList("--small-temperatures-c", a.small_temperatures);
    const mesh::Layout layout = mesh::SmallLayout(az0, zen0, a.small_edge_m, a.small_rings);
    spdlog::info("building the study's small database {}: {} paraboloids (SmallLayout at az {} zen {} deg, edge {} m, {} ring(s)) x {} temperatures",
                 db_path, layout.points.size(), az0, zen0, a.small_edge_m, a.small_rings, temps.size());
    BuildStudyDatabase(model, layout, temps, db_path, a.threads);
  }
  if (a.map) return RunMapCommand(a, model, db_path);
  const auto ip = interp::Interpolator::Open(db_path);
  const auto& h = ip->header();
  int triangle = a.triangle;
  if (triangle < 0) {
    const interp::QueryResult r = ip->Query(az0, zen0, a.temperature_c);
    if (r.triangle < 0)
      throw std::runtime_error(fmt::format("the apex (az {}, zen {} deg) is in no triangle of {}: {}", az0, zen0, db_path, r.message));
    triangle = r.triangle;
  } else if (triangle >= static_cast<int>(h.layout.triangles.size())) {
    throw std::runtime_error(fmt::format("--triangle {} is not in {} (0..{})", triangle, db_path, h.layout.triangles.size() - 1));
  }
  const auto& knots = h.temperatures_c;
  if (a.temperature_c < knots.front() || a.temperature_c > knots.back())
    throw std::runtime_error(fmt::format("--temperature-c {} is outside the database's range [{}, {}] degC", a.temperature_c,
                                         knots.front(), knots.back()));
  studies::ErrorStudyOptions so;
  so.triangle = triangle;
  so.temperature_c = a.temperature_c;
  so.temperature_apexes = a.temperature_apexes;
  if (a.between == "auto") {
    // The midpoints of the knot intervals next to temperature_c.
    for (size_t j = 0; j + 1 < knots.size(); ++j) {
      const double mid = 0.5 * (knots[j] + knots[j + 1]);
      if (knots[j + 1] >= a.temperature_c - 1e-9 && knots[j] <= a.temperature_c + 1e-9 && (knots[j] < a.temperature_c || knots[j + 1] > a.temperature_c))
        if (std::find(so.between_knots_c.begin(), so.between_knots_c.end(), mid) == so.between_knots_c.end()) so.between_knots_c.push_back(mid);
    }
  } else if (a.between != "none") {
    so.between_knots_c = ParseDoubleList("--between-knots-c", a.between);
    for (double t : so.between_knots_c)
      if (t < knots.front() || t > knots.back())
        throw std::runtime_error(fmt::format("--between-knots-c: {} degC is outside the database's range [{}, {}] degC", t,
                                             knots.front(), knots.back()));
  }
  std::string tlist;
  for (double t : so.between_knots_c) tlist += fmt::format("{}{:g}", tlist.empty() ? "" : ", ", t);
  spdlog::info("error study: triangle {} of {}, T = {} degC, 7 interior apexes; temperature part at [{}] degC", triangle, db_path,
               a.temperature_c, tlist);
  const auto t0 = std::chrono::steady_clock::now();
  const studies::ErrorStudyResult res = studies::RunErrorStudy(model, *ip, so, [](const studies::StudyRow& r) {
    spdlog::info("  {:9s} az {:8.4f} zen {:7.4f} T {:5.2f}: RMS initial {:.4f} mm, improved {:.4f} mm ({:.1f} %); aperture {:.4f} / {:.4f} mm  [FE {:.1f} s]",
                 r.apex.label, r.apex.azimuth_deg, r.apex.zenith_deg, r.temperature_c, 1e3 * r.errors.rms_initial_m,
                 1e3 * r.errors.rms_improved_m, 100 * r.errors.ratio(), 1e3 * r.errors.rms_aperture_initial_m,
                 1e3 * r.errors.rms_aperture_improved_m, r.truth_time_s);
  });
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  std::string tri = "label,point_id,azimuth_deg,zenith_deg,x,y,z\n";
  for (int k = 0; k < 6; ++k) {
    const auto& n = res.nodes[k];
    tri += fmt::format("{},{},{},{},{},{},{}\n", n.label, h.layout.triangles[triangle][k], models::ExactDouble(n.azimuth_deg),
                       models::ExactDouble(n.zenith_deg), models::ExactDouble(n.axis.x()), models::ExactDouble(n.axis.y()),
                       models::ExactDouble(n.axis.z()));
  }
  const std::string cols = "rms_initial_mm,rms_improved_mm,rms_aperture_initial_mm,rms_aperture_improved_mm,ratio,max_initial_mm,max_improved_mm,actuators,aperture_actuators,truth_released";
  auto err_cols = [](const studies::StudyRow& r) {
    const auto& e = r.errors;
    return fmt::format("{},{},{},{},{:.6f},{},{},{},{},{}", Mm(e.rms_initial_m), Mm(e.rms_improved_m), Mm(e.rms_aperture_initial_m),
                       Mm(e.rms_aperture_improved_m), e.ratio(), Mm(e.max_initial_m), Mm(e.max_improved_m), e.actuators,
                       e.aperture_actuators, r.truth_released);
  };
  std::string fig7 = "label,azimuth_deg,zenith_deg," + cols + ",x,y,z\n";
  double sum_ratio = 0, max_ratio = 0, min_ratio = 1e300;
  for (const auto& r : res.spatial) {
    fig7 += fmt::format("{},{},{},{},{},{},{}\n", r.apex.label, models::ExactDouble(r.apex.azimuth_deg),
                        models::ExactDouble(r.apex.zenith_deg), err_cols(r), models::ExactDouble(r.apex.axis.x()),
                        models::ExactDouble(r.apex.axis.y()), models::ExactDouble(r.apex.axis.z()));
    sum_ratio += r.errors.ratio();
    max_ratio = std::max(max_ratio, r.errors.ratio());
    min_ratio = std::min(min_ratio, r.errors.ratio());
  }
  std::string temp = "label,azimuth_deg,zenith_deg,temperature_c,at_knot," + cols + "\n";
  for (const auto& r : res.temperature) {
    const bool at_knot = std::any_of(knots.begin(), knots.end(), [&](double k) { return std::abs(k - r.temperature_c) < 1e-9; });
    temp += fmt::format("{},{},{},{},{},{}\n", r.apex.label, models::ExactDouble(r.apex.azimuth_deg), models::ExactDouble(r.apex.zenith_deg),
                        models::ExactDouble(r.temperature_c), at_knot ? 1 : 0, err_cols(r));
  }
  nlohmann::json meta = {{"database", db_path}, {"database_temperatures_c", knots}, {"triangle", triangle},
                         {"temperature_c", a.temperature_c}, {"between_knots_c", so.between_knots_c},
                         {"points", h.layout.points.size()}, {"model", ModelJson(model)},
                         {"mean_ratio", sum_ratio / res.spatial.size()}, {"min_ratio", min_ratio}, {"max_ratio", max_ratio},
                         {"study_time_s", elapsed}, {"software_version", SoftwareVersion()}};
  const fs::path out(a.out_dir);
  WriteFileAtomically((out / "triangle.csv").string(), tri);
  WriteFileAtomically((out / "fig7.csv").string(), fig7);
  WriteFileAtomically((out / "temperature.csv").string(), temp);
  WriteFileAtomically((out / "study.json").string(), meta.dump(1) + "\n");
  fmt::print("triangle {}: improved / initial RMS error over {} interior apexes at {} degC: mean {:.1f} %, range {:.1f}-{:.1f} % (paper: 10-15 %)\n",
             triangle, res.spatial.size(), a.temperature_c, 100 * sum_ratio / res.spatial.size(), 100 * min_ratio, 100 * max_ratio);
  fmt::print("wrote {}/{{fig7.csv, temperature.csv, triangle.csv, study.json}}\n", a.out_dir);
  std::fflush(stdout);
  if (a.no_plot) return;
  RunPlot(a, "fig7");
  fmt::print("wrote {}/fig7.png and {}/temperature.png\n", a.out_dir, a.out_dir);
}

}  // namespace

void RegisterErrorStudyCommands(CLI::App* app) {
  auto* cmd = app->add_subcommand("error-study",
                                  "Interpolation error against FE truth inside one triangle (paper Fig. 7) and between temperature knots");
  static ErrorStudyArgs a;
  cmd->add_option("--db", a.db, "Database (HDF5); default: build a small one (SmallLayout around the apex) into --work-dir");
  cmd->add_option("--work-dir", a.work_dir, "Where the built-in database is built [default: OUT_DIR/work]");
  cmd->add_option("--triangle", a.triangle, "Triangle id of the database's layout");
  cmd->add_option("--azimuth-deg", a.azimuth_deg, "An apex inside the triangle of interest: source azimuth [deg] (default 30)");
  cmd->add_option("--zenith-deg", a.zenith_deg, "... and zenith angle [deg] (default 15)");
  cmd->add_option("--temperature-c", a.temperature_c, "Temperature of the spatial study [degC]")->capture_default_str();
  cmd->add_option("--between-knots-c", a.between,
                  "Temperature part: comma list [degC], 'auto' (midpoints of the knot intervals next to --temperature-c) or 'none'")
      ->capture_default_str();
  cmd->add_option("--temperature-apexes", a.temperature_apexes, "Temperature part: apexes (centroid, halfway to v0, node v0), 0..3")
      ->capture_default_str();
  cmd->add_option("--small-temperatures-c", a.small_temperatures, "Built-in database: temperatures, comma list [degC]")->capture_default_str();
  cmd->add_option("--small-edge-m", a.small_edge_m, "Built-in database: edge length [m]")->capture_default_str();
  cmd->add_option("--small-rings", a.small_rings, "Built-in database: rings of triangles [1]")->capture_default_str();
  cmd->add_option("--threads", a.threads, "Threads of the built-in database builds and of the map's FE truths (0: all cores)")->capture_default_str();
  cmd->add_option("--out-dir", a.out_dir, "Output directory (CSV, JSON, PNG)")->capture_default_str();
  cmd->add_option("--python", a.python, "Python with matplotlib and numpy for the plots")->capture_default_str();
  cmd->add_option("--plot-script", a.plot_script, "The plotting script")->capture_default_str();
  cmd->add_flag("--no-plot", a.no_plot, "Write the CSV files only");
  cmd->add_flag("--map", a.map,
                "Whole-layout map instead of one triangle: FE truth at one apex per triangle (or random apexes), both methods, "
                "errors split by actuator class (map.csv, map_classes.csv, map_profile.csv, map.png)");
  cmd->add_option("--map-apexes", a.map_apexes, "--map: 'centroids' (one per triangle) or 'random'")->capture_default_str();
  cmd->add_option("--map-count", a.map_count, "--map-apexes random: how many")->capture_default_str();
  cmd->add_option("--map-seed", a.map_seed, "--map-apexes random: seed")->capture_default_str();
  cmd->add_option("--map-triangles", a.map_triangles, "--map: only the centroids of these triangles (comma list of ids)");
  cmd->add_option("--map-max-apexes", a.map_max_apexes, "--map: evenly thin the apexes to at most this many (0: all)")->capture_default_str();
  cmd->add_option("--near-edge-deg", a.near_edge_deg,
                  "--map/--convergence: actuators within this angle of the aperture edge (for any of the six nodes or the query) "
                  "count as near it [deg]")
      ->capture_default_str();
  cmd->add_flag("--convergence", a.convergence,
                "Error against edge length: one triangle (--convergence-triangle) of a one-ring SmallLayout centred at "
                "--azimuth-deg/--zenith-deg, a six-paraboloid database per edge length at --temperature-c, the seven interior apexes, "
                "observed orders per actuator class (convergence*.csv, convergence.png)");
  cmd->add_option("--convergence-edges-m", a.convergence_edges, "--convergence: edge lengths, comma list [m]")->capture_default_str();
  cmd->add_option("--shape-tolerance-m", a.shape_tolerance_m,
                  "--convergence: shape tolerance of the calibrations (patch databases and FE truths) [m] (0: the default, 1e-7)")
      ->capture_default_str();
  cmd->add_flag("--continuous-target", a.continuous_target,
                "--convergence/--edge-probe, experiment: the calibrations (patch databases and FE truths) decide aperture membership from "
                "each node's current direction, so the target is continuous across the aperture edge (not the database's rule)");
  cmd->add_flag("--displaced-sg-experiment", a.displaced_sg,
                "--convergence, experiment: also the improved method with S_G switched at the nodes' displaced directions "
                "(interpolated from the six nodes' calibrations, or the FE truth's), from in-memory calibrations "
                "(convergence_displaced_sg.csv)");
  cmd->add_flag("--edge-probe", a.edge_probe,
                "Continuity of the FE strokes at the aperture edge: for --edge-probes actuators near the edge of the aperture of "
                "--azimuth-deg/--zenith-deg, FE truth with the node just inside and just outside (edge_probe.csv)");
  cmd->add_option("--edge-probes", a.edge_probes, "--edge-probe: how many actuators")->capture_default_str();
  cmd->add_option("--edge-actuators", a.edge_actuators,
                  "--edge-probe: probe these actuators (comma list of indices, as in map.csv) instead of --edge-probes spread around the edge");
  cmd->add_option("--edge-epsilons-deg", a.edge_epsilons, "--edge-probe: angles inside/outside the rim, comma list [deg]")
      ->capture_default_str();
  cmd->add_option("--convergence-triangle", a.convergence_triangle, "--convergence: triangle of the one-ring SmallLayout (0..5)")
      ->capture_default_str();
  AddModelOption(cmd, &a.model);
  cmd->callback([&] { RunErrorStudyCommand(a); });
}

}  // namespace fastcal::app
