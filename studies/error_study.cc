#include "studies/error_study.h"

#include "util/random.h"

#include "geometry/paraboloid.h"
#include "geometry/spherical_geometry.h"
#include "interp/spatial_weights.h"
#include "interp/triangle_locator.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <filesystem>
#include <mutex>
#include <numeric>
#include <random>
#include <stdexcept>
#include <thread>

namespace fastcal::studies {

using interp::ComputeSpatialWeights;
using interp::LocateResult;
using interp::SpatialWeights;
using interp::TriangleLocator;

namespace {

StudyApex MakeApex(const std::string& label, const Eigen::Vector3d& d) {
  const mesh::ApexPoint p = mesh::Layout::PointFromDirection(d);
  return {label, p.direction, p.azimuth_deg, p.zenith_deg};
}

const char* kNodeNames[6] = {"v0", "v1", "v2", "m3", "m4", "m5"};

void CheckTriangle(const mesh::Layout& layout, int triangle) {
  if (triangle < 0 || triangle >= static_cast<int>(layout.triangles.size()))
    throw std::out_of_range(fmt::format("triangle {} is not in the layout (0..{})", triangle, layout.triangles.size() - 1));
}

std::vector<bool> ApertureMask(const models::ReflectorModel& model, const Eigen::Vector3d& axis) {
  const calib::TargetSurface target(geometry::Paraboloid(models::ParaboloidOf(model.config()), axis), model.geometry().nodes_m);
  std::vector<bool> mask(model.num_nodes());
  for (int i = 0; i < model.num_nodes(); ++i) mask[i] = target.in_aperture(i);
  return mask;
}

}  // namespace

std::vector<StudyApex> TriangleNodes(const mesh::Layout& layout, int triangle) {
  CheckTriangle(layout, triangle);
  std::vector<StudyApex> out;
  for (int k = 0; k < 6; ++k) out.push_back(MakeApex(kNodeNames[k], layout.NodeDirection(triangle, k)));
  return out;
}

std::vector<StudyApex> TriangleInteriorApexes(const mesh::Layout& layout, int triangle) {
  CheckTriangle(layout, triangle);
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k) c += layout.NodeDirection(triangle, k);
  c.normalize();
  std::vector<StudyApex> out = {MakeApex("centroid", c)};
  for (int k = 0; k < 6; ++k)
    out.push_back(MakeApex(std::string("to ") + kNodeNames[k], (c + 0.5 * (layout.NodeDirection(triangle, k) - c)).normalized()));
  return out;
}

StrokeErrors CompareWithTruth(const Interpolator& ip, const Eigen::Vector3d& axis, double temperature_c, const Eigen::VectorXd& truth,
                              const std::vector<bool>& in_aperture, int* triangle) {
  const int na = ip.num_actuators();
  if (truth.size() != na || static_cast<int>(in_aperture.size()) != na)
    throw std::runtime_error(fmt::format("FE truth has {} strokes, the database {} actuators", truth.size(), na));
  const QueryResult ri = ip.QueryAxis(axis, temperature_c, Method::kInitial);
  const QueryResult rm = ip.QueryAxis(axis, temperature_c, Method::kImproved);
  const QueryResult re = ip.QueryAxis(axis, temperature_c, Method::kEdgeModel);
  for (const QueryResult* r : {&ri, &rm, &re})
    if (!r->ok())
      throw std::runtime_error(
          fmt::format("the query at T = {} degC was refused: {}: {}", temperature_c, QueryStatusName(r->status), r->message));
  if (triangle) *triangle = rm.triangle;
  StrokeErrors e;
  e.actuators = na;
  double si = 0, sm = 0, se = 0, sai = 0, sam = 0, sae = 0;
  for (int a = 0; a < na; ++a) {
    const double di = ri.strokes_m[a] - truth[a], dm = rm.strokes_m[a] - truth[a], de = re.strokes_m[a] - truth[a];
    si += di * di;
    sm += dm * dm;
    se += de * de;
    e.max_initial_m = std::max(e.max_initial_m, std::abs(di));
    e.max_improved_m = std::max(e.max_improved_m, std::abs(dm));
    e.max_edge_m = std::max(e.max_edge_m, std::abs(de));
    if (in_aperture[a]) {
      sai += di * di;
      sam += dm * dm;
      sae += de * de;
      ++e.aperture_actuators;
    }
  }
  e.rms_initial_m = std::sqrt(si / na);
  e.rms_improved_m = std::sqrt(sm / na);
  e.rms_edge_m = std::sqrt(se / na);
  if (e.aperture_actuators > 0) {
    e.rms_aperture_initial_m = std::sqrt(sai / e.aperture_actuators);
    e.rms_aperture_improved_m = std::sqrt(sam / e.aperture_actuators);
    e.rms_aperture_edge_m = std::sqrt(sae / e.aperture_actuators);
  }
  return e;
}

bool ErrorStudyOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (triangle < 0) return fail(fmt::format("triangle = {} must be >= 0", triangle));
  if (!std::isfinite(temperature_c)) return fail(fmt::format("temperature_c = {} is not finite", temperature_c));
  for (double t : between_knots_c)
    if (!std::isfinite(t)) return fail(fmt::format("between_knots_c holds {}, not finite", t));
  if (temperature_apexes < 0 || temperature_apexes > 3)
    return fail(fmt::format("temperature_apexes = {} must be in [0, 3]", temperature_apexes));
  if (std::string e; !calibration.Check(&e)) return fail("calibration: " + e);
  return true;
}

ErrorStudyResult RunErrorStudy(const models::ReflectorModel& model, const Interpolator& ip, const ErrorStudyOptions& options,
                               const std::function<void(const StudyRow&)>& progress) {
  if (std::string why; !options.Check(&why)) throw std::invalid_argument("ErrorStudyOptions: " + why);
  const auto& h = ip.header();
  if (options.triangle >= static_cast<int>(h.layout.triangles.size()))
    throw std::invalid_argument(fmt::format("ErrorStudyOptions: triangle = {} is not a triangle of the layout ({} triangles)",
                                            options.triangle, h.layout.triangles.size()));
  if (h.actuator_ids != model.geometry().ids)
    throw std::runtime_error(fmt::format("the database's {} actuators are not the model's {} nodes (model {})", h.actuator_ids.size(),
                                         model.num_nodes(), model.config().name));
  ErrorStudyResult res;
  res.triangle = options.triangle;
  res.nodes = TriangleNodes(h.layout, options.triangle);
  calib::VirtualCalibrator cal(model, options.calibration);

  auto evaluate = [&](const StudyApex& apex, double t, const calib::CalibrationResult* warm, calib::CalibrationResult* truth_out) {
    calib::CalibrationResult truth = cal.Calibrate(apex.axis, t, warm);
    if (!truth.report.converged)
      throw std::runtime_error(fmt::format("FE truth at {} (az {:.4f}, zen {:.4f} deg), T = {} degC did not converge: {}", apex.label,
                                           apex.azimuth_deg, apex.zenith_deg, t, truth.report.BriefReport()));
    StudyRow row;
    row.apex = apex;
    row.temperature_c = t;
    row.errors = CompareWithTruth(ip, apex.axis, t, truth.strokes_m, ApertureMask(model, apex.axis), &row.triangle);
    row.truth_released = static_cast<int>(truth.report.released.size());
    row.truth_shape_rms_m = truth.report.shape_rms_m;
    row.truth_time_s = truth.report.time_s;
    if (progress) progress(row);
    *truth_out = std::move(truth);
    return row;
  };

  // Spatial part (Fig. 7): each apex warm-started from the previous.
  const std::vector<StudyApex> apexes = TriangleInteriorApexes(h.layout, options.triangle);
  std::vector<calib::CalibrationResult> truths(apexes.size());
  for (size_t k = 0; k < apexes.size(); ++k) {
    res.spatial.push_back(evaluate(apexes[k], options.temperature_c, k > 0 ? &truths[k - 1] : nullptr, &truths[k]));
    if (res.spatial.back().triangle != options.triangle)
      throw std::runtime_error(
          fmt::format("apex {} was interpolated in triangle {}, not {}", apexes[k].label, res.spatial.back().triangle, options.triangle));
  }

  // Temperature part: centroid, "to v0" and the standard paraboloid v0 itself (where the
  // spatial interpolation is exact and only the spline in T errs), at temperature_c and
  // between the knots, each warm-started from the same apex at temperature_c.
  if (!options.between_knots_c.empty() && options.temperature_apexes > 0) {
    std::vector<std::pair<StudyApex, const calib::CalibrationResult*>> tap = {{apexes[0], &truths[0]}, {apexes[1], &truths[1]}};
    calib::CalibrationResult node_truth;
    if (options.temperature_apexes >= 3) {
      res.temperature.push_back(evaluate(res.nodes[0], options.temperature_c, &truths[0], &node_truth));
      tap.push_back({res.nodes[0], &node_truth});
    }
    res.temperature.push_back(res.spatial[0]);
    if (options.temperature_apexes >= 2) res.temperature.push_back(res.spatial[1]);
    tap.resize(std::min<size_t>(tap.size(), options.temperature_apexes));
    for (const auto& [apex, warm] : tap) {
      for (double t : options.between_knots_c) {
        calib::CalibrationResult tr;
        res.temperature.push_back(evaluate(apex, t, warm, &tr));
      }
    }
  }
  return res;
}

// ---------------------------------------------------------------------------------

const char* ActuatorClassName(ActuatorClass c) {
  switch (c) {
    case ActuatorClass::kInsideFar:
      return "inside_far";
    case ActuatorClass::kInsideNear:
      return "inside_near";
    case ActuatorClass::kCrossing:
      return "crossing";
    case ActuatorClass::kOutsideNear:
      return "outside_near";
    case ActuatorClass::kOutsideFar:
      return "outside_far";
    case ActuatorClass::kReleasedAll:
      return "released_all";
    case ActuatorClass::kReleasedSome:
      return "released_some";
  }
  return "?";
}

void ClassErrors::Add(double d_initial_m, double d_improved_m, double d_edge_m) {
  ++count;
  sumsq_initial_m2 += d_initial_m * d_initial_m;
  sumsq_improved_m2 += d_improved_m * d_improved_m;
  sumsq_edge_m2 += d_edge_m * d_edge_m;
  max_initial_m = std::max(max_initial_m, std::abs(d_initial_m));
  max_improved_m = std::max(max_improved_m, std::abs(d_improved_m));
  max_edge_m = std::max(max_edge_m, std::abs(d_edge_m));
}

void ClassErrors::Merge(const ClassErrors& o) {
  count += o.count;
  sumsq_initial_m2 += o.sumsq_initial_m2;
  sumsq_improved_m2 += o.sumsq_improved_m2;
  sumsq_edge_m2 += o.sumsq_edge_m2;
  max_initial_m = std::max(max_initial_m, o.max_initial_m);
  max_improved_m = std::max(max_improved_m, o.max_improved_m);
  max_edge_m = std::max(max_edge_m, o.max_edge_m);
}

double ClassErrors::rms_initial_m() const { return count > 0 ? std::sqrt(sumsq_initial_m2 / count) : 0.0; }
double ClassErrors::rms_improved_m() const { return count > 0 ? std::sqrt(sumsq_improved_m2 / count) : 0.0; }
double ClassErrors::rms_edge_m() const { return count > 0 ? std::sqrt(sumsq_edge_m2 / count) : 0.0; }

EdgeProfile::EdgeProfile() : bins(static_cast<size_t>(std::lround((max_deg - min_deg) / bin_deg))) {}

void EdgeProfile::Add(double offset_deg, double d_initial_m, double d_improved_m, double d_edge_m) {
  // Clamp before the cast (a huge offset must not overflow int).
  const double x = std::clamp(std::floor((offset_deg - min_deg) / bin_deg), 0.0, static_cast<double>(num_bins() - 1));
  const int k = std::isfinite(x) ? static_cast<int>(x) : 0;
  bins[k].Add(d_initial_m, d_improved_m, d_edge_m);
}

void EdgeProfile::Merge(const EdgeProfile& o) {
  for (int k = 0; k < num_bins() && k < o.num_bins(); ++k) bins[k].Merge(o.bins[k]);
}

namespace {

// The class rule of ClassifyActuators for given seven axes (six nodes, then the query)
// and, per actuator, how many of `sources` solutions release it.
std::vector<ActuatorClass> ClassifyCore(const models::ReflectorModel& model, const std::array<Eigen::Vector3d, 7>& axes,
                                        const std::vector<int>& released, int sources, double near_edge_deg,
                                        std::vector<double>* edge_offset_deg_out) {
  const int na = model.num_nodes();
  const double rim_deg = std::acos(geometry::Paraboloid(models::ParaboloidOf(model.config()), axes[6]).rim_cos()) * 180.0 / M_PI;
  std::vector<ActuatorClass> cls(na);
  if (edge_offset_deg_out) edge_offset_deg_out->assign(na, 0.0);
  const auto& nodes = model.geometry().nodes_m;
  for (int a = 0; a < na; ++a) {
    const Eigen::Vector3d n = nodes[a].normalized();
    bool any_in = false, any_out = false;
    double min_abs = 1e300;
    for (int k = 0; k < 7; ++k) {
      const double off = std::acos(std::clamp(n.dot(axes[k]), -1.0, 1.0)) * 180.0 / M_PI - rim_deg;
      (off <= 0 ? any_in : any_out) = true;
      min_abs = std::min(min_abs, std::abs(off));
      if (k == 6 && edge_offset_deg_out) (*edge_offset_deg_out)[a] = off;
    }
    if (released[a] > 0)
      cls[a] = released[a] == sources ? ActuatorClass::kReleasedAll : ActuatorClass::kReleasedSome;
    else if (any_in && any_out)
      cls[a] = ActuatorClass::kCrossing;
    else if (any_in)
      cls[a] = min_abs < near_edge_deg ? ActuatorClass::kInsideNear : ActuatorClass::kInsideFar;
    else
      cls[a] = min_abs < near_edge_deg ? ActuatorClass::kOutsideNear : ActuatorClass::kOutsideFar;
  }
  return cls;
}

}  // namespace

std::vector<ActuatorClass> ClassifyActuators(const models::ReflectorModel& model, const Interpolator& ip, const QueryResult& query,
                                             const Eigen::Vector3d& axis, const std::vector<calib::NodeStatus>& truth_status,
                                             double near_edge_deg, std::vector<double>* edge_offset_deg_out) {
  const int na = model.num_nodes();
  if (ip.num_actuators() != na)
    throw std::runtime_error(fmt::format("the database has {} actuators, the model {} nodes", ip.num_actuators(), na));
  if (query.triangle < 0) throw std::runtime_error("ClassifyActuators: the query located no triangle");
  const auto& layout = ip.header().layout;
  std::array<Eigen::Vector3d, 7> axes;
  for (int k = 0; k < 6; ++k) axes[k] = layout.points[static_cast<size_t>(query.point_ids[k])].direction;
  axes[6] = axis.normalized();
  // How many of the truth and the contributing entries release each actuator.
  std::vector<int> released(na, 0);
  int sources = truth_status.empty() ? 0 : 1;
  for (int a = 0; a < na && a < static_cast<int>(truth_status.size()); ++a)
    released[a] = truth_status[a] != calib::NodeStatus::kTracking ? 1 : 0;
  for (size_t t = 0; t < query.temperature_weights.size(); ++t) {
    if (std::abs(query.temperature_weights[t]) <= 1e-12) continue;
    for (int k = 0; k < 6; ++k) {
      ++sources;
      for (int a : ip.ReleasedActuators(static_cast<int>(t), query.point_ids[k])) ++released[a];
    }
  }
  return ClassifyCore(model, axes, released, sources, near_edge_deg, edge_offset_deg_out);
}

ApexDetail CompareWithTruthByClass(const models::ReflectorModel& model, const Interpolator& ip, const Eigen::Vector3d& axis,
                                   double temperature_c, const calib::CalibrationResult& truth, double near_edge_deg,
                                   EdgeProfile* profile) {
  ApexDetail d;
  d.errors = CompareWithTruth(ip, axis, temperature_c, truth.strokes_m, ApertureMask(model, axis), &d.triangle);
  const QueryResult ri = ip.QueryAxis(axis, temperature_c, Method::kInitial);
  const QueryResult rm = ip.QueryAxis(axis, temperature_c, Method::kImproved);
  const QueryResult re = ip.QueryAxis(axis, temperature_c, Method::kEdgeModel);
  d.rim_sliver = rm.rim_sliver;
  d.entries_released = rm.any_released;
  std::vector<double> off;
  const std::vector<ActuatorClass> cls = ClassifyActuators(model, ip, rm, axis, truth.status, near_edge_deg, &off);
  const auto& nodes = model.geometry().nodes_m;
  double wi = -1, wm = -1, we = -1;
  for (int a = 0; a < ip.num_actuators(); ++a) {
    const double di = ri.strokes_m[a] - truth.strokes_m[a], dm = rm.strokes_m[a] - truth.strokes_m[a];
    const double de = re.strokes_m[a] - truth.strokes_m[a];
    d.by_class[static_cast<int>(cls[a])].Add(di, dm, de);
    if (profile && !IsReleased(cls[a])) profile->Add(off[a], di, dm, de);
    if (std::abs(de) > we) {
      we = std::abs(de);
      d.worst_edge = a;
    }
    if (std::abs(di) > wi) {
      wi = std::abs(di);
      d.worst_initial = a;
    }
    if (std::abs(dm) > wm) {
      wm = std::abs(dm);
      d.worst_improved = a;
    }
  }
  if (d.worst_initial >= 0) {
    d.worst_initial_class = cls[d.worst_initial];
    d.worst_initial_offset_deg = off[d.worst_initial];
    d.worst_initial_node_zenith_deg = geometry::ZenithDeg(nodes[d.worst_initial].normalized());
    d.worst_improved_class = cls[d.worst_improved];
    d.worst_improved_offset_deg = off[d.worst_improved];
    d.worst_improved_node_zenith_deg = geometry::ZenithDeg(nodes[d.worst_improved].normalized());
    d.worst_edge_class = cls[d.worst_edge];
    d.worst_edge_offset_deg = off[d.worst_edge];
    d.worst_edge_node_zenith_deg = geometry::ZenithDeg(nodes[d.worst_edge].normalized());
  }
  return d;
}

std::vector<StudyApex> TriangleCentroidApexes(const mesh::Layout& layout) {
  std::vector<StudyApex> out;
  out.reserve(layout.triangles.size());
  for (size_t t = 0; t < layout.triangles.size(); ++t) {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (int k = 0; k < 3; ++k) c += layout.NodeDirection(static_cast<int>(t), k);
    out.push_back(MakeApex(fmt::format("t{}", t), c.normalized()));
  }
  return out;
}

std::vector<StudyApex> RandomLayoutApexes(const mesh::Layout& layout, int count, std::uint64_t seed) {
  if (count < 0) throw std::invalid_argument(fmt::format("RandomLayoutApexes: count {} < 0", count));
  if (layout.triangles.empty()) throw std::invalid_argument("RandomLayoutApexes: the layout has no triangles");
  std::vector<double> cum(layout.triangles.size());
  double total = 0;
  for (size_t t = 0; t < layout.triangles.size(); ++t) {
    const int ti = static_cast<int>(t);
    total += geometry::SphericalTriangleArea(layout.NodeDirection(ti, 0), layout.NodeDirection(ti, 1), layout.NodeDirection(ti, 2));
    cum[t] = total;
  }
  std::mt19937_64 rng(seed);
  auto u01 = [](std::mt19937_64& engine) { return util::CanonicalUniform(engine); };  // portable draws
  std::vector<StudyApex> out;
  for (int k = 0; k < count; ++k) {
    const double r = u01(rng) * total;
    const int t = static_cast<int>(std::min<size_t>(std::lower_bound(cum.begin(), cum.end(), r) - cum.begin(), cum.size() - 1));
    double l1 = u01(rng), l2 = u01(rng);
    if (l1 + l2 > 1) {
      l1 = 1 - l1;
      l2 = 1 - l2;
    }
    const Eigen::Vector3d p =
        (1 - l1 - l2) * layout.NodeDirection(t, 0) + l1 * layout.NodeDirection(t, 1) + l2 * layout.NodeDirection(t, 2);
    out.push_back(MakeApex(fmt::format("r{}", k), p.normalized()));
  }
  return out;
}

std::vector<int> WarmStartOrder(const std::vector<StudyApex>& apexes, double band_deg) {
  if (!(band_deg > 0)) throw std::invalid_argument(fmt::format("WarmStartOrder: band_deg {} must be > 0", band_deg));
  std::vector<int> order(apexes.size());
  std::iota(order.begin(), order.end(), 0);
  auto band = [&](int i) { return static_cast<int>(std::floor(apexes[i].zenith_deg / band_deg)); };
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    const int ba = band(a), bb = band(b);
    if (ba != bb) return ba < bb;
    return (ba % 2 == 0) ? apexes[a].azimuth_deg < apexes[b].azimuth_deg : apexes[a].azimuth_deg > apexes[b].azimuth_deg;
  });
  return order;
}

bool ErrorMapOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  if (!std::isfinite(temperature_c)) return fail("temperature_c must be finite");
  if (threads < 1 || threads > 256) return fail(fmt::format("threads must be 1..256, got {}", threads));
  if (!(near_edge_deg >= 0) || !std::isfinite(near_edge_deg)) return fail(fmt::format("near_edge_deg must be >= 0, got {}", near_edge_deg));
  std::string w;
  if (!calibration.Check(&w)) return fail("calibration options: " + w);
  return true;
}

ErrorMapResult RunErrorMap(const models::ReflectorModel& model, const Interpolator& ip, const std::vector<StudyApex>& apexes,
                           const ErrorMapOptions& options, const std::function<void(const MapRow&, int, int)>& progress) {
  std::string why;
  if (!options.Check(&why)) throw std::invalid_argument("ErrorMapOptions: " + why);
  if (ip.header().actuator_ids != model.geometry().ids)
    throw std::runtime_error(fmt::format("the database's {} actuators are not the model's {} nodes (model {})",
                                         ip.header().actuator_ids.size(), model.num_nodes(), model.config().name));
  const auto t0 = std::chrono::steady_clock::now();
  const int n = static_cast<int>(apexes.size());
  ErrorMapResult res;
  res.rows.resize(n);
  if (options.keep_truths) res.truths.resize(n);
  res.chains = std::max(1, std::min(options.threads, n));
  std::vector<EdgeProfile> profiles(res.chains);
  std::vector<std::exception_ptr> errors(res.chains);
  std::mutex mu;
  int done = 0;
  auto run_chain = [&](int c) {
    try {
      const int begin = static_cast<int>(static_cast<long>(n) * c / res.chains);
      const int end = static_cast<int>(static_cast<long>(n) * (c + 1) / res.chains);
      calib::VirtualCalibrator cal(model, options.calibration);
      calib::CalibrationResult last;
      bool have_last = false;
      for (int i = begin; i < end; ++i) {
        MapRow& row = res.rows[i];
        row.index = i;
        row.chain = c;
        row.apex = apexes[i];
        calib::CalibrationResult truth = cal.Calibrate(row.apex.axis, options.temperature_c, have_last ? &last : nullptr);
        row.cold_start = !have_last;
        double time_s = truth.report.time_s;
        if (!truth.report.converged && have_last) {
          truth = cal.Calibrate(row.apex.axis, options.temperature_c, nullptr);
          row.cold_start = true;
          time_s += truth.report.time_s;
        }
        row.truth_time_s = time_s;
        row.converged = truth.report.converged;
        if (options.keep_truths) {
          MapTruth& kt = res.truths[i];
          kt.apex = row.apex;
          kt.chain = c;
          kt.converged = row.converged;
          kt.cold_start = row.cold_start;
          kt.time_s = time_s;
          if (row.converged) {
            kt.shape_rms_m = truth.report.shape_rms_m;
            kt.released = static_cast<int>(truth.report.released.size());
            kt.strokes_m = truth.strokes_m;
            kt.status = truth.status;
          } else {
            kt.message = truth.report.BriefReport();
          }
        }
        if (row.converged) {
          row.truth_released = static_cast<int>(truth.report.released.size());
          row.truth_shape_rms_m = truth.report.shape_rms_m;
          row.detail = CompareWithTruthByClass(model, ip, row.apex.axis, options.temperature_c, truth, options.near_edge_deg, &profiles[c]);
          last = std::move(truth);
          have_last = true;
        } else {
          row.message = truth.report.BriefReport();
        }
        std::lock_guard<std::mutex> lock(mu);
        ++done;
        if (progress) progress(row, done, n);
      }
    } catch (...) {
      errors[c] = std::current_exception();
    }
  };
  if (res.chains == 1) {
    run_chain(0);
  } else {
    std::vector<std::thread> pool;
    for (int c = 0; c < res.chains; ++c) pool.emplace_back(run_chain, c);
    for (auto& th : pool) th.join();
  }
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);
  for (const auto& p : profiles) res.profile.Merge(p);
  for (const auto& r : res.rows)
    if (!r.converged) ++res.failed;
  res.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

namespace {

void CheckTruths(const models::ReflectorModel& model, const Interpolator& ip, const std::vector<MapTruth>& truths,
                 const ErrorMapOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw std::invalid_argument("ErrorMapOptions: " + why);
  if (ip.header().actuator_ids != model.geometry().ids)
    throw std::runtime_error(fmt::format("the database's {} actuators are not the model's {} nodes (model {})",
                                         ip.header().actuator_ids.size(), model.num_nodes(), model.config().name));
  for (size_t i = 0; i < truths.size(); ++i)
    if (truths[i].converged && (truths[i].strokes_m.size() != ip.num_actuators() ||
                                static_cast<int>(truths[i].status.size()) != ip.num_actuators()))
      throw std::invalid_argument(fmt::format("map truth {} ({}) has {} strokes and {} statuses, the database {} actuators", i,
                                              truths[i].apex.label, truths[i].strokes_m.size(), truths[i].status.size(),
                                              ip.num_actuators()));
}

calib::CalibrationResult AsCalibration(const MapTruth& t, double temperature_c) {
  calib::CalibrationResult r;
  r.axis = t.apex.axis;
  r.temperature_c = temperature_c;
  r.strokes_m = t.strokes_m;
  r.status = t.status;
  return r;
}

}  // namespace

ErrorMapResult ReplayErrorMap(const models::ReflectorModel& model, const Interpolator& ip, const std::vector<MapTruth>& truths,
                              const ErrorMapOptions& options) {
  CheckTruths(model, ip, truths, options);
  const auto t0 = std::chrono::steady_clock::now();
  ErrorMapResult res;
  res.rows.resize(truths.size());
  for (size_t i = 0; i < truths.size(); ++i) {
    const MapTruth& t = truths[i];
    MapRow& row = res.rows[i];
    row.index = static_cast<int>(i);
    row.chain = t.chain;
    row.apex = t.apex;
    row.converged = t.converged;
    row.cold_start = t.cold_start;
    row.message = t.message;
    row.truth_time_s = t.time_s;
    res.chains = std::max(res.chains, t.chain + 1);
    if (!t.converged) {
      ++res.failed;
      continue;
    }
    row.truth_released = t.released;
    row.truth_shape_rms_m = t.shape_rms_m;
    row.detail = CompareWithTruthByClass(model, ip, t.apex.axis, options.temperature_c, AsCalibration(t, options.temperature_c),
                                         options.near_edge_deg, &res.profile);
  }
  res.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

std::vector<ActuatorErrorRow> ActuatorErrors(const models::ReflectorModel& model, const Interpolator& ip, const std::vector<MapTruth>& truths,
                                             const ErrorMapOptions& options, double min_abs_edge_error_m) {
  CheckTruths(model, ip, truths, options);
  const int na = ip.num_actuators();
  const auto& nodes = model.geometry().nodes_m;
  const double cos_rim = geometry::Paraboloid(models::ParaboloidOf(model.config()), Eigen::Vector3d(0, 0, -1)).rim_cos();
  std::vector<ActuatorErrorRow> out;
  for (size_t i = 0; i < truths.size(); ++i) {
    const MapTruth& t = truths[i];
    if (!t.converged) continue;
    const Eigen::Vector3d axis = t.apex.axis.normalized();
    const QueryResult ri = ip.QueryAxis(axis, options.temperature_c, Method::kInitial);
    const QueryResult rm = ip.QueryAxis(axis, options.temperature_c, Method::kImproved);
    const QueryResult re = ip.QueryAxis(axis, options.temperature_c, Method::kEdgeModel);
    if (!ri.ok() || !rm.ok() || !re.ok())
      throw std::runtime_error(fmt::format("map truth {} ({}): the query is refused: {}", i, t.apex.label, rm.message));
    std::vector<double> off;
    const std::vector<ActuatorClass> cls = ClassifyActuators(model, ip, rm, axis, t.status, options.near_edge_deg, &off);
    // Released counts of the contributing entries, per actuator.
    std::vector<int> vrel(na, 0), nrel(na, 0);
    for (size_t tk = 0; tk < rm.temperature_weights.size(); ++tk) {
      if (std::abs(rm.temperature_weights[tk]) <= 1e-12) continue;
      for (int k = 0; k < 6; ++k)
        for (int a : ip.ReleasedActuators(static_cast<int>(tk), rm.point_ids[k])) {
          ++nrel[a];
          if (k < 3) ++vrel[a];
        }
    }
    const auto& layout = ip.header().layout;
    for (int a = 0; a < na; ++a) {
      const double de = re.strokes_m[a] - t.strokes_m[a];
      if ((cls[a] == ActuatorClass::kInsideFar || cls[a] == ActuatorClass::kOutsideFar) && !(std::abs(de) > min_abs_edge_error_m)) continue;
      ActuatorErrorRow r;
      r.row = static_cast<int>(i);
      r.triangle = rm.triangle;
      r.actuator = a;
      r.cls = cls[a];
      r.edge_offset_deg = off[a];
      const Eigen::Vector3d n = nodes[a].normalized();
      r.node_zenith_deg = geometry::ZenithDeg(n);
      r.apex_zenith_deg = t.apex.zenith_deg;
      r.truth_status = t.status[a];
      r.vertices_released = vrel[a];
      r.nodes_released = nrel[a];
      for (int k = 0; k < 6; ++k) r.nodes_inside += n.dot(layout.points[static_cast<size_t>(rm.point_ids[k])].direction) >= cos_rim;
      r.query_inside = n.dot(axis) >= cos_rim;
      r.truth_m = t.strokes_m[a];
      r.err_initial_m = ri.strokes_m[a] - t.strokes_m[a];
      r.err_improved_m = rm.strokes_m[a] - t.strokes_m[a];
      r.err_edge_m = de;
      out.push_back(r);
    }
  }
  return out;
}

double FitOrder(const std::vector<double>& h, const std::vector<double>& e) {
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  int m = 0;
  for (size_t i = 0; i < h.size() && i < e.size(); ++i) {
    if (!(h[i] > 0) || !(e[i] > 0)) continue;
    const double x = std::log(h[i]), y = std::log(e[i]);
    sx += x;
    sy += y;
    sxx += x * x;
    sxy += x * y;
    ++m;
  }
  if (m < 2) return NAN;
  const double den = m * sxx - sx * sx;
  if (den <= 0) return NAN;
  return (m * sxy - sx * sy) / den;
}

bool EdgeProbeOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  if (!std::isfinite(temperature_c)) return fail("temperature_c must be finite");
  if (probes < 1 || probes > 1000) return fail(fmt::format("probes must be 1..1000, got {}", probes));
  if (epsilons_deg.empty()) return fail("no epsilons");
  for (double e : epsilons_deg)
    if (!(e > 0 && e < 1)) return fail(fmt::format("epsilon {} deg must be in (0, 1)", e));
  if (!(max_offset_deg > 0 && max_offset_deg < 10)) return fail(fmt::format("max_offset_deg {} must be in (0, 10)", max_offset_deg));
  std::string w;
  if (!calibration.Check(&w)) return fail("calibration options: " + w);
  return true;
}

std::vector<EdgeProbeRow> ProbeApertureEdge(const models::ReflectorModel& model, const Eigen::Vector3d& axis_in,
                                            const EdgeProbeOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw std::invalid_argument("EdgeProbeOptions: " + why);
  const Eigen::Vector3d axis = axis_in.normalized();
  const geometry::Paraboloid para(models::ParaboloidOf(model.config()), axis);
  const double rim = std::acos(para.rim_cos());
  const auto& nodes = model.geometry().nodes_m;
  const int na = model.num_nodes();
  // Candidates near the edge, by azimuth about the axis.
  Eigen::Vector3d e1 = Eigen::Vector3d::UnitZ().cross(axis);
  if (e1.norm() < 1e-9) e1 = Eigen::Vector3d::UnitX();
  e1.normalize();
  const Eigen::Vector3d e2 = axis.cross(e1);
  auto azimuth_about_axis = [&](int a) {
    const Eigen::Vector3d n = nodes[a].normalized();
    double az = std::atan2(n.dot(e2), n.dot(e1)) * 180.0 / M_PI;
    return az < 0 ? az + 360 : az;
  };
  std::vector<std::pair<double, int>> cand;
  for (int a = 0; a < na; ++a) {
    const Eigen::Vector3d n = nodes[a].normalized();
    const double off = std::acos(std::clamp(n.dot(axis), -1.0, 1.0)) - rim;
    if (std::abs(off) * 180.0 / M_PI < options.max_offset_deg) cand.push_back({azimuth_about_axis(a), a});
  }
  std::vector<std::pair<double, int>> picked;
  for (int a : options.actuators) {
    if (a < 0 || a >= na) throw std::invalid_argument(fmt::format("EdgeProbeOptions: actuator {} is not in the model (0..{})", a, na - 1));
    picked.push_back({azimuth_about_axis(a), a});
  }
  if (picked.empty() && cand.empty()) throw std::runtime_error("ProbeApertureEdge: no actuator within max_offset_deg of the aperture edge");
  std::sort(cand.begin(), cand.end());
  for (int k = 0; options.actuators.empty() && k < options.probes && k < static_cast<int>(cand.size()); ++k) {
    // The candidate nearest to azimuth 360 k / probes.
    const double want = 360.0 * k / options.probes;
    auto best = cand.front();
    double bd = 1e300;
    for (const auto& c : cand) {
      const double d = std::abs(std::remainder(c.first - want, 360.0));
      if (d < bd) {
        bd = d;
        best = c;
      }
    }
    if (std::none_of(picked.begin(), picked.end(), [&](const auto& p) { return p.second == best.second; })) picked.push_back(best);
  }
  calib::VirtualCalibrator cal(model, options.calibration);
  const calib::CalibrationResult base = cal.Calibrate(axis, options.temperature_c);
  if (!base.report.converged)
    throw std::runtime_error("ProbeApertureEdge: the FE truth at the axis did not converge: " + base.report.BriefReport());
  std::vector<EdgeProbeRow> out;
  for (const auto& [az, a] : picked) {
    const Eigen::Vector3d n = nodes[a].normalized();
    const double theta0 = std::acos(std::clamp(n.dot(axis), -1.0, 1.0));
    const Eigen::Vector3d u = (n - n.dot(axis) * axis).normalized();  // toward the node
    for (double eps_deg : options.epsilons_deg) {
      const double eps = eps_deg * M_PI / 180.0;
      // Angle(n, P(phi)) = theta0 - phi for P(phi) = cos(phi) axis + sin(phi) u.
      auto turned = [&](double phi) { return (std::cos(phi) * axis + std::sin(phi) * u).normalized(); };
      const Eigen::Vector3d p_in = turned(theta0 - (rim - eps)), p_out = turned(theta0 - (rim + eps));
      EdgeProbeRow row;
      row.actuator = a;
      row.azimuth_about_axis_deg = az;
      row.node_zenith_deg = geometry::ZenithDeg(n);
      row.epsilon_deg = eps_deg;
      const calib::CalibrationResult rin = cal.Calibrate(p_in, options.temperature_c, &base);
      const calib::CalibrationResult rout = cal.Calibrate(p_out, options.temperature_c, &base);
      row.converged = rin.report.converged && rout.report.converged;
      if (row.converged) {
        row.stroke_inside_m = rin.strokes_m[a];
        row.stroke_outside_m = rout.strokes_m[a];
        row.jump_m = row.stroke_inside_m - row.stroke_outside_m;
        row.geometric_inside_m = -geometry::Paraboloid(models::ParaboloidOf(model.config()), p_in).Deviation(n.dot(p_in));
        for (int b = 0; b < na; ++b) {
          if (b == a) continue;
          const double d = std::abs(rin.strokes_m[b] - rout.strokes_m[b]);
          if (d > row.max_other_jump_m) {
            row.max_other_jump_m = d;
            row.max_other_actuator = b;
          }
        }
        const Eigen::Vector3d x = rout.state.Position(model.structure(), a);
        const geometry::Paraboloid pin(models::ParaboloidOf(model.config()), p_in);
        row.target_jump_m = pin.Deviation(x.normalized().dot(p_in));
        const double th_x = std::acos(std::clamp(x.normalized().dot(p_in), -1.0, 1.0));
        const double th_n = std::acos(std::clamp(n.dot(p_in), -1.0, 1.0));
        row.lateral_offset_m = (th_x - th_n) * x.norm();
      }
      out.push_back(row);
    }
  }
  return out;
}

std::vector<EdgeProbeKink> EdgeProbeKinks(const std::vector<EdgeProbeRow>& rows) {
  std::vector<EdgeProbeKink> out;
  std::vector<int> seen;
  for (const auto& r0 : rows) {
    if (std::find(seen.begin(), seen.end(), r0.actuator) != seen.end()) continue;
    seen.push_back(r0.actuator);
    std::vector<const EdgeProbeRow*> rs;
    for (const auto& r : rows)
      if (r.actuator == r0.actuator && r.converged) rs.push_back(&r);
    if (rs.size() < 2) continue;
    std::sort(rs.begin(), rs.end(), [](const EdgeProbeRow* a, const EdgeProbeRow* b) { return a->epsilon_deg < b->epsilon_deg; });
    const EdgeProbeRow& s = *rs[0];  // smallest epsilon
    const EdgeProbeRow& l = *rs[1];
    const double de = l.epsilon_deg - s.epsilon_deg;
    EdgeProbeKink k;
    k.actuator = r0.actuator;
    k.node_zenith_deg = s.node_zenith_deg;
    k.lateral_offset_m = s.lateral_offset_m;
    k.jump0_m = s.jump_m - (l.jump_m - s.jump_m) * s.epsilon_deg / de;
    // Inside the node is at theta_rim - epsilon, outside at theta_rim + epsilon.
    const double slope_in = -(l.stroke_inside_m - s.stroke_inside_m) / de;
    const double slope_out = (l.stroke_outside_m - s.stroke_outside_m) / de;
    k.kink_m_per_deg = slope_in - slope_out;
    k.geometric_kink_m_per_deg = -(l.geometric_inside_m - s.geometric_inside_m) / de;  // S_G = 0 outside
    out.push_back(k);
  }
  return out;
}

std::vector<DisplacedSgRow> RunDisplacedSgExperiment(const models::ReflectorModel& model, const mesh::Layout& layout,
                                                     const std::vector<StudyApex>& apexes, double temperature_c, double near_edge_deg,
                                                     const calib::CalibrationOptions& calibration) {
  if (layout.triangles.size() != 1 || layout.points.size() != 6)
    throw std::invalid_argument("RunDisplacedSgExperiment: the layout must be one six-node triangle");
  const int na = model.num_nodes();
  const auto& st = model.structure();
  const Eigen::VectorXd& s0 = model.base_strokes();
  const auto& base = model.geometry().nodes_m;
  const double cos_rim = geometry::Paraboloid(models::ParaboloidOf(model.config()), layout.points[0].direction).rim_cos();
  auto sg = [&](const Eigen::Vector3d& axis, const std::vector<Eigen::Vector3d>& dirs) {
    const geometry::Paraboloid p(models::ParaboloidOf(model.config()), axis);
    Eigen::VectorXd g = Eigen::VectorXd::Zero(na);
    for (int a = 0; a < na; ++a) {
      const double c = dirs[a].dot(p.axis());
      if (c >= cos_rim) g[a] = -p.Deviation(c);
    }
    return g;
  };
  std::vector<Eigen::Vector3d> base_dirs(na);
  for (int a = 0; a < na; ++a) base_dirs[a] = base[a].normalized();
  auto dirs_of = [&](const calib::CalibrationResult& r) {
    std::vector<Eigen::Vector3d> d(na);
    for (int a = 0; a < na; ++a) d[a] = r.state.Position(st, a).normalized();
    return d;
  };
  calib::VirtualCalibrator cal(model, calibration);
  std::vector<calib::CalibrationResult> nodes(6);
  std::vector<std::vector<Eigen::Vector3d>> node_dirs(6);
  std::vector<int> released_nodes(na, 0);
  for (int k = 0; k < 6; ++k) {
    nodes[k] = cal.Calibrate(layout.points[k].direction, temperature_c, k > 0 ? &nodes[k - 1] : nullptr);
    if (!nodes[k].report.converged)
      throw std::runtime_error("RunDisplacedSgExperiment: node " + std::to_string(k) +
                               " did not converge: " + nodes[k].report.BriefReport());
    node_dirs[k] = dirs_of(nodes[k]);
    for (int a = 0; a < na; ++a) released_nodes[a] += nodes[k].status[a] != calib::NodeStatus::kTracking;
  }
  const TriangleLocator locator(layout);
  std::vector<DisplacedSgRow> out;
  const calib::CalibrationResult* warm = &nodes[5];
  calib::CalibrationResult last;
  for (const StudyApex& apex : apexes) {
    calib::CalibrationResult truth = cal.Calibrate(apex.axis, temperature_c, warm);
    if (!truth.report.converged)
      throw std::runtime_error("RunDisplacedSgExperiment: FE truth at " + apex.label + " did not converge: " + truth.report.BriefReport());
    const SpatialWeights sw = ComputeSpatialWeights(layout, locator, apex.axis);
    if (!sw.location.ok()) throw std::runtime_error("RunDisplacedSgExperiment: apex " + apex.label + " is not in the triangle");
    const std::vector<Eigen::Vector3d> truth_dirs = dirs_of(truth);
    std::vector<Eigen::Vector3d> interp_dirs(na, Eigen::Vector3d::Zero());
    for (int k = 0; k < 6; ++k)
      for (int a = 0; a < na; ++a) interp_dirs[a] += sw.weights.weights[k] * node_dirs[sw.weights.ids[k]][a];
    for (auto& d : interp_dirs) d.normalize();
    auto estimate = [&](const std::vector<Eigen::Vector3d>& dirs_p, bool displaced) {
      Eigen::VectorXd e = s0 + sg(apex.axis, dirs_p);
      for (int k = 0; k < 6; ++k) {
        const int id = sw.weights.ids[k];
        e += sw.weights.weights[k] * (nodes[id].strokes_m - s0 - sg(layout.points[id].direction, displaced ? node_dirs[id] : base_dirs));
      }
      return e;
    };
    const Eigen::VectorXd e_std = estimate(base_dirs, false) - truth.strokes_m;
    const Eigen::VectorXd e_int = estimate(interp_dirs, true) - truth.strokes_m;
    const Eigen::VectorXd e_tru = estimate(truth_dirs, true) - truth.strokes_m;
    std::array<Eigen::Vector3d, 7> axes;
    for (int k = 0; k < 6; ++k) axes[k] = layout.points[static_cast<size_t>(sw.weights.ids[k])].direction;
    axes[6] = apex.axis.normalized();
    std::vector<int> released = released_nodes;
    for (int a = 0; a < na; ++a) released[a] += truth.status[a] != calib::NodeStatus::kTracking;
    const std::vector<ActuatorClass> cls = ClassifyCore(model, axes, released, 7, near_edge_deg, nullptr);
    DisplacedSgRow row;
    row.apex = apex;
    row.truth_released = static_cast<int>(truth.report.released.size());
    for (int a = 0; a < na; ++a) {
      row.interpolated[static_cast<int>(cls[a])].Add(e_std[a], e_int[a]);
      row.truth[static_cast<int>(cls[a])].Add(e_std[a], e_tru[a]);
    }
    out.push_back(row);
    last = std::move(truth);
    warm = &last;
  }
  return out;
}

std::vector<double> KnotMidpointsAround(const std::vector<double>& knots, double t) {
  std::vector<double> mids;
  for (size_t j = 0; j + 1 < knots.size(); ++j) {
    const double mid = 0.5 * (knots[j] + knots[j + 1]);
    if (knots[j + 1] >= t - 1e-9 && knots[j] <= t + 1e-9 && (knots[j] < t || knots[j + 1] > t))
      if (std::find(mids.begin(), mids.end(), mid) == mids.end()) mids.push_back(mid);
  }
  return mids;
}

std::vector<StudyApex> EvenlyThinned(const std::vector<StudyApex>& ordered, int max_count) {
  if (max_count <= 0 || static_cast<int>(ordered.size()) <= max_count) return ordered;
  std::vector<StudyApex> thin;
  for (int k = 0; k < max_count; ++k) thin.push_back(ordered[static_cast<size_t>(static_cast<long>(k) * ordered.size() / max_count)]);
  return thin;
}

calib::BuildSummary BuildStudyDatabase(const models::ReflectorModel& model, const mesh::Layout& layout,
                                       const std::vector<double>& temperatures_c, const std::string& path, int threads,
                                       const std::string& software_version, const calib::CalibrationOptions* calibration) {
  calib::BuildOptions o;
  if (calibration) {
    o.calibration = *calibration;
    o.retry.shape_tolerance_m = calibration->shape_tolerance_m;
    o.retry.aperture_from_current_direction = calibration->aperture_from_current_direction;
  }
  o.out_path = path;
  o.overwrite = true;
  o.threads = threads;
  o.software_version = software_version;
  const calib::BuildSummary bs = calib::RunBuild(model, layout, temperatures_c, o);
  if (!bs.ok) throw std::runtime_error(fmt::format("building the study's database {} failed: {}", path, bs.BriefReport()));
  std::error_code ec;
  std::filesystem::remove(path + ".journal", ec);
  return bs;
}

}  // namespace fastcal::studies
