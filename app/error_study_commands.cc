#include "app/error_study_commands.h"

#include "app/common.h"
#include "calib/build.h"
#include "database/temperature_list.h"
#include "geometry/paraboloid.h"
#include "interp/interpolator.h"
#include "mesh/layout.h"
#include "mesh/layout_generator.h"
#include "models/csv.h"
#include "studies/error_study.h"
#include "studies/error_study_tables.h"
#include "studies/map_truths.h"
#include "util/install_dirs.h"

#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <sstream>
#include <thread>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

namespace fastcal::app {

namespace {

namespace fs = std::filesystem;

// The study's database, logged.
void BuildStudyDatabase(const models::ReflectorModel& model, const mesh::Layout& layout, const std::vector<double>& temps,
                        const std::string& path, int threads, const calib::CalibrationOptions* calibration = nullptr) {
  spdlog::info("{}", studies::BuildStudyDatabase(model, layout, temps, path, threads, SoftwareVersion(), calibration).BriefReport());
}

void RunPlot(const ErrorStudyArgs& a, const std::string& what) {
  if (a.no_plot) return;
  util::RunProgramOptions ro;
  ro.output = util::RunProgramOptions::Output::kInherit;
  const util::RunProgramResult run = util::RunProgram({a.python, a.plot_script, "--dir", a.out_dir, "--what", what}, ro);
  if (!run.ok())
    throw std::runtime_error(
        fmt::format("the plot script {} failed ({}; see above); the CSV files are written", a.plot_script, run.message));
}

int StudyThreads(int threads) {
  if (threads > 0) return threads;
  const unsigned hc = std::thread::hardware_concurrency();
  return hc > 0 ? static_cast<int>(hc) : 1;
}

// The open options with the edge-model fit of the command line (checked by Open).
interp::OpenOptions EdgeOpenOptions(const ErrorStudyArgs& a) {
  interp::OpenOptions o;
  o.edge_model.fit_halfwidth_edges = a.edge_fit_halfwidth_edges;
  o.edge_model.sector_arc_edges = a.edge_sector_arc_edges;
  o.edge_model.released_radius_edges = a.edge_released_radius_edges;
  o.edge_model.gap_radius_edges = a.edge_gap_radius_edges;
  o.edge_model.released_choice = a.edge_released_choice;
  o.edge_model.released_switch_width = a.edge_released_switch_width;
  o.edge_model.gap_quadratic_min_points = a.edge_gap_quadratic_min_points;
  o.edge_model.coupling_radius_spacings = a.edge_coupling_radius_spacings;
  o.edge_model.max_abs_coupling = a.edge_max_abs_coupling;
  o.edge_model.coupling_min_separation_edges = a.edge_coupling_min_separation_edges;
  std::string why;
  if (!o.edge_model.Check(&why)) throw std::runtime_error("--edge-fit-halfwidth-edges/--edge-sector-arc-edges/--edge-released-radius-edges/--edge-gap-radius-edges/--edge-coupling-*: " + why);
  return o;
}

// ---------------------------------------------------------------------------------
// --map: the whole cap (or whatever the database's layout covers).
void RunMapCommand(const ErrorStudyArgs& a, const models::ReflectorModel& model, const std::string& db_path) {
  const auto ip = interp::Interpolator::Open(db_path, EdgeOpenOptions(a));
  spdlog::info("{}", ip->edge_model().summary.BriefReport());
  const auto& h = ip->header();
  const auto& knots = h.temperatures_c;
  if (a.temperature_c < knots.front() || a.temperature_c > knots.back())
    throw std::runtime_error(
        fmt::format("--temperature-c {} is outside the database's range [{}, {}] degC", a.temperature_c, knots.front(), knots.back()));
  std::vector<studies::StudyApex> apexes;
  studies::MapTruthFile truth_file;
  if (!a.map_truths_in.empty()) {
    truth_file = studies::ReadMapTruths(a.map_truths_in);
    if (truth_file.num_actuators != ip->num_actuators())
      throw std::runtime_error(fmt::format("--map-truths-in {}: {} actuators, the database {} has {}", a.map_truths_in,
                                           truth_file.num_actuators, db_path, ip->num_actuators()));
    if (truth_file.temperature_c != a.temperature_c)
      throw std::runtime_error(fmt::format("--map-truths-in {}: truths at {} degC, not --temperature-c {}", a.map_truths_in,
                                           truth_file.temperature_c, a.temperature_c));
    spdlog::info("{} FE truths read from {}", truth_file.truths.size(), a.map_truths_in);
  } else if (!a.map_triangles.empty()) {
    if (a.map_apexes != "centroids")
      throw std::runtime_error("--map-triangles takes the listed triangles' centroids; not with --map-apexes random");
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
    throw std::runtime_error(
        fmt::format("--map-apexes '{}': give 'centroids' (one per triangle) or 'random' (--map-count of them)", a.map_apexes));
  }
  // Warm-start order: zenith bands about one mean edge wide, swept in alternating azimuth.
  const mesh::LayoutStats stats = mesh::ComputeLayoutStats(h.layout);
  const double band_deg = std::max(0.05, stats.edge_mean_m / h.layout.trajectory_radius_m * 180.0 / M_PI);
  std::vector<studies::StudyApex> ordered;
  for (int i : studies::WarmStartOrder(apexes, band_deg)) ordered.push_back(apexes[i]);
  ordered = studies::EvenlyThinned(ordered, a.map_max_apexes);  // still in warm-start order
  studies::ErrorMapOptions mo;
  mo.temperature_c = a.temperature_c;
  mo.threads = StudyThreads(a.threads);
  mo.near_edge_deg = a.near_edge_deg;
  mo.keep_truths = !a.map_truths_out.empty() || a.map_actuators;
  spdlog::info("error map: {} apexes ({}) of {} ({} triangles), T = {} degC, {} chains, zenith bands {:.2f} deg", ordered.size(),
               a.map_apexes, db_path, h.layout.triangles.size(), a.temperature_c, mo.threads, band_deg);
  auto last_log = std::chrono::steady_clock::now();
  const auto t_start = last_log;
  auto progress = [&](const studies::MapRow& r, int done, int total) {
    const auto now = std::chrono::steady_clock::now();
    if (!r.converged)
      spdlog::warn("FE truth at {} (az {:.3f}, zen {:.3f} deg) failed: {}", r.apex.label, r.apex.azimuth_deg, r.apex.zenith_deg, r.message);
    if (done < total && now - last_log < std::chrono::seconds(10)) return;
    last_log = now;
    const double el = std::chrono::duration<double>(now - t_start).count();
    const double eta = done > 0 ? el / done * (total - done) : 0;
    spdlog::info(
        "map: {}/{} apexes, {:.0f} s, ETA {:.0f} s; last {} (az {:.2f}, zen {:.2f}): initial {:.3f} mm, improved {:.3f} mm, "
        "edge-model {:.3f} mm [FE {:.2f} s]",
        done, total, el, eta, r.apex.label, r.apex.azimuth_deg, r.apex.zenith_deg, 1e3 * r.detail.errors.rms_initial_m,
        1e3 * r.detail.errors.rms_improved_m, 1e3 * r.detail.errors.rms_edge_m, r.truth_time_s);
  };
  studies::ErrorMapResult res = a.map_truths_in.empty() ? studies::RunErrorMap(model, *ip, ordered, mo, progress)
                                                        : studies::ReplayErrorMap(model, *ip, truth_file.truths, mo);
  const std::vector<studies::MapTruth>& truths = a.map_truths_in.empty() ? res.truths : truth_file.truths;
  if (!a.map_truths_out.empty()) {
    studies::WriteMapTruths(a.map_truths_out, res.truths, ip->num_actuators(), a.temperature_c);
    fmt::print("wrote the {} FE truths to {}\n", res.truths.size(), a.map_truths_out);
  }

  const studies::MapClassTotals totals = studies::AggregateMapByClass(res.rows);
  const studies::ClassErrors& all = totals.all;
  const std::vector<double>& ratios = totals.ratios;
  const int ok_rows = totals.converged_rows;
  const double median = totals.median_ratio();
  nlohmann::json meta = {{"format", "fastcal-error-map"},
                         {"format_version", 1},
                         {"database", db_path},
                         {"database_temperatures_c", knots},
                         {"temperature_c", a.temperature_c},
                         {"apexes", a.map_apexes},
                         {"apex_count", res.rows.size()},
                         {"failed", res.failed},
                         {"converged", ok_rows},
                         {"chains", res.chains},
                         {"near_edge_deg", a.near_edge_deg},
                         {"triangles", h.layout.triangles.size()},
                         {"points", h.layout.points.size()},
                         {"rms_all_initial_mm", 1e3 * all.rms_initial_m()},
                         {"rms_all_improved_mm", 1e3 * all.rms_improved_m()},
                         {"rms_all_edge_mm", 1e3 * all.rms_edge_m()},
                         {"max_initial_mm", 1e3 * all.max_initial_m},
                         {"max_improved_mm", 1e3 * all.max_improved_m},
                         {"max_edge_mm", 1e3 * all.max_edge_m},
                         {"median_ratio", median},
                         {"median_ratio_edge", totals.median_ratio_edge()},
                         {"edge_model", ip->edge_model().summary.BriefReport()},
                         {"model", ModelJson(model)},
                         {"map_time_s", res.time_s},
                         {"software_version", SoftwareVersion()}};
  if (a.map_apexes == "random") meta["seed"] = a.map_seed;
  const fs::path out(a.out_dir);
  WriteFileAtomically((out / "map.csv").string(), studies::MapTable(res).Text());
  WriteFileAtomically((out / "map_classes.csv").string(), studies::MapClassesTable(totals).Text());
  WriteFileAtomically((out / "map_profile.csv").string(), studies::MapProfileTable(res.profile).Text());
  WriteFileAtomically((out / "map.json").string(), meta.dump(1) + "\n");
  if (a.map_actuators)
    WriteFileAtomically((out / "map_actuators.csv").string(),
                        studies::MapActuatorsTable(model, truths, studies::ActuatorErrors(model, *ip, truths, mo, 1e-4)).Text());
  fmt::print(
      "error map: {} apexes ({} failed) in {:.0f} s; RMS over all apexes and actuators: initial {:.3f} mm, improved {:.3f} mm; "
      "improved / initial per apex: median {:.1f} %, range {:.1f}-{:.1f} % (paper, one triangle: 10-15 %)\n",
      res.rows.size(), res.failed, res.time_s, 1e3 * all.rms_initial_m(), 1e3 * all.rms_improved_m(), 100 * median,
      ratios.empty() ? NAN : 100 * ratios.front(), ratios.empty() ? NAN : 100 * ratios.back());
  fmt::print(
      "edge-model method: RMS {:.3f} mm over all apexes and actuators, edge-model / initial per apex median {:.1f} %; largest "
      "single-actuator error: initial {:.2f} mm, improved {:.2f} mm, edge-model {:.2f} mm\n",
      1e3 * all.rms_edge_m(), 100 * totals.median_ratio_edge(), 1e3 * all.max_initial_m, 1e3 * all.max_improved_m, 1e3 * all.max_edge_m);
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
  fmt::print("{:>8s} {:>8s} {:>9s} {:>10s} {:>10s} {:>14s} {:>14s} {:>12s}\n", "actuator", "az [deg]", "eps [deg]", "jump [mm]",
             "others [mm]", "target d [mm]", "lateral [mm]", "jump/target");
  for (const auto& r : rows) {
    fmt::print("{:8d} {:8.2f} {:9g} {:10.4f} {:10.4f} {:14.4f} {:14.2f} {:12.3f}\n", r.actuator, r.azimuth_about_axis_deg, r.epsilon_deg,
               1e3 * r.jump_m, 1e3 * r.max_other_jump_m, 1e3 * r.target_jump_m, 1e3 * r.lateral_offset_m,
               r.target_jump_m != 0 ? r.jump_m / r.target_jump_m : NAN);
  }
  WriteFileAtomically((fs::path(a.out_dir) / "edge_probe.csv").string(), studies::EdgeProbeTable(model, rows).Text());
  const std::vector<studies::EdgeProbeKink> kinks = studies::EdgeProbeKinks(rows);
  if (!kinks.empty())
    fmt::print("\n{:>8s} {:>9s} {:>12s} {:>10s} {:>14s} {:>14s} {:>10s}\n", "actuator", "node zen", "lateral [mm]", "jump0 [mm]",
               "kink [mm/deg]", "S_G kink", "ratio");
  for (const auto& k : kinks) {
    fmt::print("{:8d} {:9.3f} {:12.2f} {:10.4f} {:14.2f} {:14.2f} {:10.3f}\n", k.actuator, k.node_zenith_deg, 1e3 * k.lateral_offset_m,
               1e3 * k.jump0_m, 1e3 * k.kink_m_per_deg, 1e3 * k.geometric_kink_m_per_deg, k.ratio());
  }
  WriteFileAtomically((fs::path(a.out_dir) / "edge_probe_kinks.csv").string(), studies::EdgeProbeKinksTable(model, kinks).Text());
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
  if (a.convergence_rings < 0 || a.convergence_rings > 8)
    throw std::runtime_error(fmt::format("--convergence-rings {}: give 0 (the triangle alone) to 8", a.convergence_rings));
  if (a.convergence_rings > 0 && a.displaced_sg)
    throw std::runtime_error("--displaced-sg-experiment needs the six-paraboloid patches (--convergence-rings 0)");
  const std::string work = a.work_dir.empty() ? (fs::path(a.out_dir) / "work").string() : a.work_dir;
  fs::create_directories(work);
  studies::ErrorMapOptions mo;
  mo.temperature_c = a.temperature_c;
  mo.threads = 1;  // seven apexes: one warm-started chain
  mo.near_edge_deg = a.near_edge_deg;
  if (a.shape_tolerance_m > 0) mo.calibration.shape_tolerance_m = a.shape_tolerance_m;
  mo.calibration.aperture_from_current_direction = a.continuous_target;
  std::vector<studies::ConvergenceLevel> levels;
  util::CsvTable dsg = studies::DisplacedSgTable();
  for (double e : edges) {
    studies::ConvergenceLevel lv;
    lv.edge_nominal_m = e;
    const mesh::Layout one_ring = mesh::SmallLayout(az0, zen0, e, 1);
    // With rings, the whole patch is built (the edge model fits on the paraboloids around
    // the triangle) and the study's triangle is the one holding the one-ring triangle's centroid.
    const mesh::Layout layout = a.convergence_rings > 0 ? mesh::SmallLayout(az0, zen0, e, a.convergence_rings)
                                                        : mesh::SubLayout(one_ring, {a.convergence_triangle});
    const mesh::Layout tri_only = mesh::SubLayout(one_ring, {a.convergence_triangle});
    lv.edge_mean_m = mesh::ComputeLayoutStats(tri_only).edge_mean_m;
    const std::string path = (fs::path(work) / (a.convergence_rings > 0 ? fmt::format("convergence_e{:g}_r{}.h5", e, a.convergence_rings)
                                                                        : fmt::format("convergence_e{:g}.h5", e)))
                                 .string();
    spdlog::info(
        "convergence: edge {} m (mean {:.4f} m): building {} (triangle {} of SmallLayout at az {} zen {} deg, {} paraboloids, {} degC)", e,
        lv.edge_mean_m, path, a.convergence_triangle, az0, zen0, layout.points.size(), a.temperature_c);
    BuildStudyDatabase(model, layout, {a.temperature_c}, path, a.threads, &mo.calibration);
    const auto ip = interp::Interpolator::Open(path, EdgeOpenOptions(a));
    spdlog::info("convergence: {}", ip->edge_model().summary.BriefReport());
    int tri = 0;
    if (a.convergence_rings > 0) {
      const std::vector<studies::StudyApex> c = studies::TriangleInteriorApexes(tri_only, 0);
      tri = ip->QueryAxis(c[0].axis, a.temperature_c).triangle;
      if (tri < 0) throw std::runtime_error("--convergence-rings: the triangle's centroid is not in the patch");
    }
    lv.result = studies::RunErrorMap(model, *ip, studies::TriangleInteriorApexes(layout, tri), mo);
    if (lv.result.failed > 0) throw std::runtime_error(fmt::format("convergence: {} FE truths failed at edge {} m", lv.result.failed, e));
    if (a.displaced_sg) {
      const studies::DisplacedSgTotals dt = studies::AggregateDisplacedSg(studies::RunDisplacedSgExperiment(
          model, layout, studies::TriangleInteriorApexes(layout, 0), a.temperature_c, a.near_edge_deg, mo.calibration));
      studies::AddDisplacedSgRows(e, lv.edge_mean_m, dt, &dsg);
      const auto& ai = dt.all_interpolated;
      const auto& at = dt.all_truth;
      const auto& cr = dt.interpolated[static_cast<int>(studies::ActuatorClass::kCrossing)];
      const auto& ct = dt.truth[static_cast<int>(studies::ActuatorClass::kCrossing)];
      spdlog::info(
          "displaced-S_G experiment, edge {} m: RMS improved all / crossing: standard {:.4f} / {:.4f} mm, S_G at interpolated "
          "node directions {:.4f} / {:.4f} mm, at the truth's directions {:.4f} / {:.4f} mm",
          e, 1e3 * ai.rms_initial_m(), 1e3 * cr.rms_initial_m(), 1e3 * ai.rms_improved_m(), 1e3 * cr.rms_improved_m(),
          1e3 * at.rms_improved_m(), 1e3 * ct.rms_improved_m());
    }
    double sum_initial = 0, sum_improved = 0, sum_edge = 0;
    for (const auto& r : lv.result.rows) {
      sum_initial += r.detail.errors.rms_initial_m;
      sum_improved += r.detail.errors.rms_improved_m;
      sum_edge += r.detail.errors.rms_edge_m;
    }
    spdlog::info("convergence: edge {} m: mean RMS initial {:.4f} mm, improved {:.4f} mm, edge-model {:.4f} mm", e,
                 1e3 * sum_initial / lv.result.rows.size(), 1e3 * sum_improved / lv.result.rows.size(),
                 1e3 * sum_edge / lv.result.rows.size());
    levels.push_back(std::move(lv));
  }
  // Per level and class over the seven apexes, and the observed orders.
  std::vector<studies::LevelClassTotals> totals;
  std::vector<double> hs;
  for (const auto& lv : levels) {
    totals.push_back(studies::AggregateLevelByClass(lv.result));
    hs.push_back(lv.edge_mean_m);
  }
  const std::vector<studies::ObservedOrder> orders = studies::ObservedOrders(hs, totals);
  fmt::print("observed convergence orders (e ~ h^p, least squares over {} edge lengths; pairwise in brackets):\n", levels.size());
  fmt::print("  {:13s} {:>22s} {:>22s} {:>22s}\n", "class", "RMS in class", "contribution to RMS", "max |difference|");
  for (const char* method : {"improved", "edge-model"})
    for (int c = 0; c <= studies::kNumActuatorClasses; ++c) {
      std::string line = fmt::format("  {:13s}", studies::ClassOrAllName(c));
      for (const auto& o : orders)
        if (o.class_index == c && o.method == method)
          line += fmt::format(" {:>9s} [{}]", fmt::format("{:.2f}", o.order_fit), studies::PairwiseOrdersText(o.orders_pairwise));
      fmt::print("{} ({})\n", line, method);
    }
  nlohmann::json meta = {{"format", "fastcal-error-convergence"},
                         {"format_version", 1},
                         {"azimuth_deg", az0},
                         {"zenith_deg", zen0},
                         {"triangle_of_small_layout", a.convergence_triangle},
                         {"temperature_c", a.temperature_c},
                         {"edges_nominal_m", edges},
                         {"edges_mean_m", hs},
                         {"near_edge_deg", a.near_edge_deg},
                         {"shape_tolerance_m", mo.calibration.shape_tolerance_m},
                         {"aperture_from_current_direction", a.continuous_target},
                         {"displaced_sg_experiment", a.displaced_sg},
                         {"model", ModelJson(model)},
                         {"software_version", SoftwareVersion()}};
  const fs::path out(a.out_dir);
  WriteFileAtomically((out / "convergence.csv").string(), studies::ConvergenceTable(levels).Text());
  WriteFileAtomically((out / "convergence_summary.csv").string(), studies::ConvergenceSummaryTable(levels, totals).Text());
  WriteFileAtomically((out / "convergence_orders.csv").string(), studies::ConvergenceOrdersTable(orders).Text());
  WriteFileAtomically((out / "convergence.json").string(), meta.dump(1) + "\n");
  if (a.displaced_sg) WriteFileAtomically((out / "convergence_displaced_sg.csv").string(), dsg.Text());
  fmt::print("wrote {}/{{convergence.csv, convergence_summary.csv, convergence_orders.csv, convergence.json}}\n", a.out_dir);
  std::fflush(stdout);
  RunPlot(a, "convergence");
  if (!a.no_plot) fmt::print("wrote {}/convergence.png\n", a.out_dir);
}

}  // namespace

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
      throw std::runtime_error(
          fmt::format("--python {}: not an executable (the plot needs Debian's python3 with "
                      "python3-matplotlib and python3-numpy; or give --no-plot)",
                      a.python));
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
      throw std::runtime_error(
          "--azimuth-deg/--zenith-deg with --map and --db: the map covers the database's whole layout "
          "(without --db they place the built-in database)");
    if (a.map_count < 1) throw std::runtime_error(fmt::format("--map-count {} must be >= 1", a.map_count));
    if (!a.map_truths_in.empty() && (!a.map_triangles.empty() || a.map_apexes != "centroids" || a.map_max_apexes != 0))
      throw std::runtime_error("--map-truths-in takes the apexes from the file: not with --map-triangles, --map-apexes or --map-max-apexes");
    if (!a.map_truths_in.empty() && !a.map_truths_out.empty())
      throw std::runtime_error("--map-truths-in and --map-truths-out: the truths are read, not computed; give one of them");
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
    const std::vector<double> temps = database::ParseTemperatureList("--small-temperatures-c", a.small_temperatures);
    const mesh::Layout layout = mesh::SmallLayout(az0, zen0, a.small_edge_m, a.small_rings);
    spdlog::info(
        "building the study's small database {}: {} paraboloids (SmallLayout at az {} zen {} deg, edge {} m, {} ring(s)) x {} temperatures",
        db_path, layout.points.size(), az0, zen0, a.small_edge_m, a.small_rings, temps.size());
    BuildStudyDatabase(model, layout, temps, db_path, a.threads);
  }
  if (a.map) return RunMapCommand(a, model, db_path);
  const auto ip = interp::Interpolator::Open(db_path, EdgeOpenOptions(a));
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
    throw std::runtime_error(
        fmt::format("--temperature-c {} is outside the database's range [{}, {}] degC", a.temperature_c, knots.front(), knots.back()));
  studies::ErrorStudyOptions so;
  so.triangle = triangle;
  so.temperature_c = a.temperature_c;
  so.temperature_apexes = a.temperature_apexes;
  if (a.between == "auto") {
    so.between_knots_c = studies::KnotMidpointsAround(knots, a.temperature_c);
  } else if (a.between != "none") {
    so.between_knots_c = database::ParseTemperatureList("--between-knots-c", a.between);
    for (double t : so.between_knots_c)
      if (t < knots.front() || t > knots.back())
        throw std::runtime_error(
            fmt::format("--between-knots-c: {} degC is outside the database's range [{}, {}] degC", t, knots.front(), knots.back()));
  }
  std::string tlist;
  for (double t : so.between_knots_c) tlist += fmt::format("{}{:g}", tlist.empty() ? "" : ", ", t);
  spdlog::info("error study: triangle {} of {}, T = {} degC, 7 interior apexes; temperature part at [{}] degC", triangle, db_path,
               a.temperature_c, tlist);
  const auto t0 = std::chrono::steady_clock::now();
  const studies::ErrorStudyResult res = studies::RunErrorStudy(model, *ip, so, [](const studies::StudyRow& r) {
    spdlog::info(
        "  {:9s} az {:8.4f} zen {:7.4f} T {:5.2f}: RMS initial {:.4f} mm, improved {:.4f} mm ({:.1f} %), edge-model {:.4f} mm ({:.1f} %); "
        "aperture {:.4f} / {:.4f} / {:.4f} mm  [FE {:.1f} s]",
        r.apex.label, r.apex.azimuth_deg, r.apex.zenith_deg, r.temperature_c, 1e3 * r.errors.rms_initial_m, 1e3 * r.errors.rms_improved_m,
        100 * r.errors.ratio(), 1e3 * r.errors.rms_edge_m, 100 * r.errors.ratio_edge(), 1e3 * r.errors.rms_aperture_initial_m,
        1e3 * r.errors.rms_aperture_improved_m, 1e3 * r.errors.rms_aperture_edge_m, r.truth_time_s);
  });
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  double sum_ratio = 0, max_ratio = 0, min_ratio = 1e300, sum_ratio_edge = 0, max_ratio_edge = 0, min_ratio_edge = 1e300;
  for (const auto& r : res.spatial) {
    sum_ratio += r.errors.ratio();
    max_ratio = std::max(max_ratio, r.errors.ratio());
    min_ratio = std::min(min_ratio, r.errors.ratio());
    sum_ratio_edge += r.errors.ratio_edge();
    max_ratio_edge = std::max(max_ratio_edge, r.errors.ratio_edge());
    min_ratio_edge = std::min(min_ratio_edge, r.errors.ratio_edge());
  }
  nlohmann::json meta = {{"format", "fastcal-error-study"},
                         {"format_version", 1},
                         {"database", db_path},
                         {"database_temperatures_c", knots},
                         {"triangle", triangle},
                         {"temperature_c", a.temperature_c},
                         {"between_knots_c", so.between_knots_c},
                         {"points", h.layout.points.size()},
                         {"model", ModelJson(model)},
                         {"mean_ratio", sum_ratio / res.spatial.size()},
                         {"min_ratio", min_ratio},
                         {"max_ratio", max_ratio},
                         {"mean_ratio_edge", sum_ratio_edge / res.spatial.size()},
                         {"min_ratio_edge", min_ratio_edge},
                         {"max_ratio_edge", max_ratio_edge},
                         {"edge_model", ip->edge_model().summary.BriefReport()},
                         {"study_time_s", elapsed},
                         {"software_version", SoftwareVersion()}};
  const fs::path out(a.out_dir);
  WriteFileAtomically((out / "triangle.csv").string(), studies::TriangleTable(res, h.layout.triangles[triangle]).Text());
  WriteFileAtomically((out / "fig7.csv").string(), studies::Fig7Table(res.spatial).Text());
  WriteFileAtomically((out / "temperature.csv").string(), studies::TemperatureTable(res.temperature, knots).Text());
  WriteFileAtomically((out / "study.json").string(), meta.dump(1) + "\n");
  fmt::print(
      "triangle {}: improved / initial RMS error over {} interior apexes at {} degC: mean {:.1f} %, range {:.1f}-{:.1f} % (paper: 10-15 %)\n",
      triangle, res.spatial.size(), a.temperature_c, 100 * sum_ratio / res.spatial.size(), 100 * min_ratio, 100 * max_ratio);
  fmt::print("triangle {}: edge-model / initial: mean {:.1f} %, range {:.1f}-{:.1f} % ({})\n", triangle,
             100 * sum_ratio_edge / res.spatial.size(), 100 * min_ratio_edge, 100 * max_ratio_edge, ip->edge_model().summary.BriefReport());
  fmt::print("wrote {}/{{fig7.csv, temperature.csv, triangle.csv, study.json}}\n", a.out_dir);
  std::fflush(stdout);
  if (a.no_plot) return;
  RunPlot(a, "fig7");
  fmt::print("wrote {}/fig7.png and {}/temperature.png\n", a.out_dir, a.out_dir);
}

void AddErrorStudyOptions(CLI::App* cmd, ErrorStudyArgs* a) {
  a->plot_script = util::DataDir() + "/scripts/plot_error_study.py";  // <prefix>/share/fastcal/scripts
  AddDatabaseOption(cmd, &a->db, "Database (HDF5); default: build a small one (SmallLayout around the apex) into --work-dir",
                    /*required=*/false);
  cmd->add_option("--work-dir", a->work_dir, "Where the built-in database is built [default: OUT_DIR/work]");
  cmd->add_option("--triangle", a->triangle, "Triangle id of the database's layout");
  cmd->add_option("--azimuth-deg", a->azimuth_deg, "An apex inside the triangle of interest: source azimuth [deg] (default 30)");
  cmd->add_option("--zenith-deg", a->zenith_deg, "... and zenith angle [deg] (default 15)");
  cmd->add_option("--temperature-c", a->temperature_c, "Temperature of the spatial study [degC]")->capture_default_str();
  cmd->add_option(
         "--between-knots-c", a->between,
         "Temperature part: FIRST:STEP:LAST or a comma list [degC], 'auto' (midpoints of the knot intervals next to --temperature-c) or 'none'")
      ->capture_default_str();
  cmd->add_option("--temperature-apexes", a->temperature_apexes, "Temperature part: apexes (centroid, halfway to v0, node v0), 0..3")
      ->capture_default_str();
  cmd->add_option("--small-temperatures-c", a->small_temperatures,
                  "Built-in database: temperatures, FIRST:STEP:LAST or a comma list [degC]")
      ->capture_default_str();
  cmd->add_option("--small-edge-m", a->small_edge_m, "Built-in database: edge length [m]")->capture_default_str();
  cmd->add_option("--small-rings", a->small_rings, "Built-in database: rings of triangles [1]")->capture_default_str();
  AddThreadsOption(cmd, &a->threads, "the built-in database builds and of the map's FE truths");
  cmd->add_option("--out-dir", a->out_dir, "Output directory (CSV, JSON, PNG)")->capture_default_str();
  cmd->add_option("--python", a->python, "Python with matplotlib and numpy for the plots")->capture_default_str();
  cmd->add_option("--plot-script", a->plot_script, "The plotting script")->capture_default_str();
  cmd->add_flag("--no-plot", a->no_plot, "Write the CSV files only");
  cmd->add_flag("--map", a->map,
                "Whole-layout map instead of one triangle: FE truth at one apex per triangle (or random apexes), both methods, "
                "errors split by actuator class (map.csv, map_classes.csv, map_profile.csv, map.png)");
  cmd->add_option("--map-apexes", a->map_apexes, "--map: 'centroids' (one per triangle) or 'random'")->capture_default_str();
  cmd->add_option("--map-count", a->map_count, "--map-apexes random: how many")->capture_default_str();
  cmd->add_option("--map-seed", a->map_seed, "--map-apexes random: seed")->capture_default_str()->check(NonNegativeInteger());
  cmd->add_option("--map-triangles", a->map_triangles, "--map: only the centroids of these triangles (comma list of ids)");
  cmd->add_option("--map-truths-out", a->map_truths_out, "--map: also write the FE truths to this file (for --map-truths-in)");
  cmd->add_option("--map-truths-in", a->map_truths_in,
                  "--map: the apexes and FE truths from this file (written by --map-truths-out at the same --temperature-c; no FE)");
  cmd->add_flag("--map-actuators", a->map_actuators,
                "--map: also map_actuators.csv: every actuator near the aperture edge or released, or with an edge-model error "
                "above 0.1 mm, at every apex (class, released counts of the entries, the three errors)");
  cmd->add_option("--map-max-apexes", a->map_max_apexes, "--map: evenly thin the apexes to at most this many (0: all)")
      ->capture_default_str();
  cmd->add_option("--near-edge-deg", a->near_edge_deg,
                  "--map/--convergence: actuators within this angle of the aperture edge (for any of the six nodes or the query) "
                  "count as near it [deg]")
      ->capture_default_str();
  cmd->add_flag("--convergence", a->convergence,
                "Error against edge length: one triangle (--convergence-triangle) of a one-ring SmallLayout centred at "
                "--azimuth-deg/--zenith-deg, a six-paraboloid database per edge length at --temperature-c, the seven interior apexes, "
                "observed orders per actuator class (convergence*.csv, convergence.png)");
  cmd->add_option("--convergence-edges-m", a->convergence_edges, "--convergence: edge lengths, comma list [m]")->capture_default_str();
  cmd->add_option("--shape-tolerance-m", a->shape_tolerance_m,
                  "--convergence: shape tolerance of the calibrations (patch databases and FE truths) [m] (0: the default, 1e-7)")
      ->capture_default_str();
  cmd->add_flag("--continuous-target", a->continuous_target,
                "--convergence/--edge-probe, experiment: the calibrations (patch databases and FE truths) decide aperture membership from "
                "each node's current direction, so the target is continuous across the aperture edge (not the database's rule)");
  cmd->add_flag("--displaced-sg-experiment", a->displaced_sg,
                "--convergence, experiment: also the improved method with S_G switched at the nodes' displaced directions "
                "(interpolated from the six nodes' calibrations, or the FE truth's), from in-memory calibrations "
                "(convergence_displaced_sg.csv)");
  cmd->add_flag("--edge-probe", a->edge_probe,
                "Continuity of the FE strokes at the aperture edge: for --edge-probes actuators near the edge of the aperture of "
                "--azimuth-deg/--zenith-deg, FE truth with the node just inside and just outside (edge_probe.csv)");
  cmd->add_option("--edge-probes", a->edge_probes, "--edge-probe: how many actuators")->capture_default_str();
  cmd->add_option(
      "--edge-actuators", a->edge_actuators,
      "--edge-probe: probe these actuators (comma list of indices, as in map.csv) instead of --edge-probes spread around the edge");
  cmd->add_option("--edge-epsilons-deg", a->edge_epsilons, "--edge-probe: angles inside/outside the rim, comma list [deg]")
      ->capture_default_str();
  cmd->add_option("--convergence-triangle", a->convergence_triangle, "--convergence: triangle of the one-ring SmallLayout (0..5)")
      ->capture_default_str();
  cmd->add_option("--edge-fit-halfwidth-edges", a->edge_fit_halfwidth_edges,
                  "Edge-model method: points within this many mean edges of an actuator's edge curve enter its fit")
      ->capture_default_str();
  cmd->add_option("--edge-sector-arc-edges", a->edge_sector_arc_edges, "Edge-model method: arc of one sector of the step, in mean edges")
      ->capture_default_str();
  cmd->add_option("--edge-released-radius-edges", a->edge_released_radius_edges,
                  "Edge-model method: the released-node branches are fitted from the entries within this many mean edges (0: off)")
      ->capture_default_str();
  cmd->add_option("--edge-released-choice", a->edge_released_choice,
                  "Edge-model method: how the released branches' switch is made (interp::EdgeModelOptions::released_choice: 0, 1, 2)")
      ->capture_default_str();
  cmd->add_option("--edge-released-switch-width", a->edge_released_switch_width,
                  "Edge-model method, --edge-released-choice 2: the switch's width relative to the gaps, in [0, 1]")
      ->capture_default_str();
  cmd->add_option("--edge-gap-radius-edges", a->edge_gap_radius_edges,
                  "Edge-model method: the local gap refinement fits the other side of the edge within this many mean edges (0: off)")
      ->capture_default_str();
  cmd->add_option("--edge-gap-quadratic-min-points", a->edge_gap_quadratic_min_points,
                  "Edge-model method: the gap refinement fits a quadratic from this many other-side points on, else a plane")
      ->capture_default_str();
  cmd->add_option("--edge-coupling-radius-spacings", a->edge_coupling_radius_spacings,
                  "Edge-model method: the coupling through the net responds to the edges of the base nodes within this many median "
                  "nearest-node distances (0: off)")
      ->capture_default_str();
  cmd->add_option("--edge-max-abs-coupling", a->edge_max_abs_coupling,
                  "Edge-model method: an actuator whose fitted coupling ratio exceeds this in size keeps its fit without the coupling")
      ->capture_default_str();
  cmd->add_option("--edge-coupling-min-separation-edges", a->edge_coupling_min_separation_edges,
                  "Edge-model method: base nodes closer than this many mean edges are not coupled (their edges are not resolved)")
      ->capture_default_str();
  cmd->add_option("--convergence-rings", a->convergence_rings,
                  "--convergence: 0 (default) builds the triangle alone (six paraboloids); N builds the N-ring patch around it, so "
                  "that the edge-model method has neighbours to fit on (0..8)")
      ->capture_default_str();
  AddModelOption(cmd, &a->model);
}

}  // namespace fastcal::app
