#include "tracking/trajectory.h"

#include "geometry/paraboloid.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <thread>

#include <fmt/format.h>

namespace fastcal::tracking {

namespace {

constexpr double kDeg = M_PI / 180.0;

double ModelAzimuthOf(const Eigen::Vector3d& u) {
  double a = std::atan2(u.y(), u.x()) / kDeg;
  if (a < 0) a += 360;
  return a >= 360 ? 0 : a;
}

// Runs of consecutive steps with pred(step) true; reason(step) names the first's cause.
template <class Pred, class Reason>
std::vector<Interval> Runs(const std::vector<TrackStep>& steps, Pred pred, Reason reason) {
  std::vector<Interval> out;
  for (size_t k = 0; k < steps.size(); ++k) {
    if (!pred(steps[k])) continue;
    const std::string r = reason(steps[k]);
    if (!out.empty() && out.back().first_step + out.back().steps == static_cast<int>(k) && out.back().reason == r) {
      ++out.back().steps;
      out.back().end_s = steps[k].t_s;
    } else {
      out.push_back({steps[k].t_s, steps[k].t_s, static_cast<int>(k), 1, r});
    }
  }
  return out;
}

// The largest |x[a]| and the first index where it is reached (as Eigen's maxCoeff(&i)):
// a vectorised reduction, then a scan that stops at the index.
double MaxAbs(const double* x, int n, int* arg) {
  const double m = Eigen::Map<const Eigen::ArrayXd>(x, n).abs().maxCoeff();
  int a = 0;
  while (a < n && std::abs(x[a]) != m) ++a;
  *arg = a < n ? a : -1;
  return m;
}

std::string IntervalsText(const std::vector<Interval>& v) {
  std::string s;
  for (size_t i = 0; i < v.size() && i < 5; ++i)
    s += fmt::format("{}{:.1f}..{:.1f} s{}", i ? ", " : "", v[i].start_s, v[i].end_s, v[i].reason.empty() ? "" : " (" + v[i].reason + ")");
  if (v.size() > 5) s += fmt::format(", ... ({} in all)", v.size());
  return s.empty() ? "none" : s;
}

}  // namespace

bool TrackOptions::Check(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(duration_s > 0 && std::isfinite(duration_s))) return fail(fmt::format("duration_s {} must be > 0", duration_s));
  if (!(step_s > 0 && std::isfinite(step_s))) return fail(fmt::format("step_s {} must be > 0", step_s));
  if (step_s > duration_s) return fail(fmt::format("step_s {} s is longer than the track ({} s)", step_s, duration_s));
  if (duration_s / step_s > 2e7) return fail(fmt::format("duration_s / step_s = {:.3g} steps is more than 2e7", duration_s / step_s));
  if (!(full_aperture_zenith_deg > 0 && full_aperture_zenith_deg <= 90)) return fail("full_aperture_zenith_deg must be in (0, 90]");
  if (!(speed_limit_m_s > 0)) return fail("speed_limit_m_s must be > 0");
  if (!(stroke_min_m < stroke_max_m)) return fail("stroke_min_m must be below stroke_max_m");
  if (threads < 0) return fail("threads must be >= 0");
  return true;
}

std::string TrackSummary::BriefReport() const {
  return fmt::format(
      "{} steps of {} s ({:.1f} s); in the cap {:.1f} s, in the full-aperture zone {:.1f} s; largest speed {:.4g} mm/s "
      "(finite differences, t = {:.1f} s, actuator {}) / {:.4g} mm/s (analytic), limit {:.4g} mm/s; FD vs analytic: {:.3g} mm/s "
      "within triangles, {:.3g} mm/s at {} edge crossings, {:.3g} mm/s for actuators crossing the aperture rim ({} steps); speed limit exceeded: {}; stroke limit exceeded: {}; refused: {}; "
      "released nodes: {}",
      steps, step_s, duration_s, time_in_cap_s, time_in_full_aperture_s, max_fd_speed_m_s * 1e3, max_fd_speed_t_s, max_fd_speed_actuator,
      max_analytic_speed_m_s * 1e3, speed_limit_m_s * 1e3, fd_vs_analytic_within_m_s * 1e3, fd_vs_analytic_across_m_s * 1e3, edge_crossings,
      fd_vs_analytic_rim_m_s * 1e3, aperture_rim_crossings, IntervalsText(speed_exceeded), IntervalsText(stroke_exceeded),
      IntervalsText(refused), IntervalsText(released));
}

TrackSummary Track(const interp::Interpolator& ip, PointingPath& path, const TemperatureProfile& temperature,
                   const Eigen::Matrix3d& model_from_enu, const TrackOptions& o, std::vector<TrackStep>* steps_out, const StepSink& sink) {
  std::string why;
  if (!o.Check(&why)) throw std::invalid_argument("TrackOptions: " + why);
  const auto wall0 = std::chrono::steady_clock::now();
  const int n = static_cast<int>(std::floor(o.duration_s / o.step_s + 1e-9)) + 1;
  temperature.CheckCovers(0, (n - 1) * o.step_s);
  const double cap = ip.header().layout.cap_zenith_deg;
  const int na = ip.num_actuators();
  std::vector<TrackStep>& steps = *steps_out;
  steps.assign(n, TrackStep{});
  // Which nodes are in the illuminated aperture at each step: S_G has a kink where a node
  // crosses its rim, so there the FD and the analytic speed of that actuator differ by
  // the derivative's jump (reported apart, like triangle edges).
  const auto& hd = ip.header();
  geometry::ParaboloidParams pp;
  pp.sphere_radius_m = hd.sphere_radius_m;
  pp.convention = hd.paraboloid_convention == "cumcm" ? geometry::ParaboloidConvention::kCumcm : geometry::ParaboloidConvention::kFast;
  pp.focal_ratio = hd.focal_ratio;
  pp.cumcm_focal_fraction = hd.cumcm_focal_fraction;
  pp.aperture_diameter_m = hd.aperture_diameter_m;
  const double cos_rim = geometry::Paraboloid(pp, Eigen::Vector3d(0, 0, -1)).rim_cos();
  // Unit node directions by component (the per-step aperture test is a vectorised loop).
  std::vector<double> nx(na), ny(na), nz(na);
  for (int a = 0; a < na; ++a) {
    const Eigen::Vector3d d =
        Eigen::Vector3d(hd.node_positions_m[3 * a], hd.node_positions_m[3 * a + 1], hd.node_positions_m[3 * a + 2]).normalized();
    nx[a] = d.x(), ny[a] = d.y(), nz[a] = d.z();
  }
  // Every buffer is allocated here, once: the steps allocate nothing (the slots' query
  // results and rates keep their size; strokes and rates move by swapping).
  // Cosine of each node's angle to the paraboloid axis: the node is in the aperture iff >= cos_rim.
  std::vector<double> prev_cos(na, 2.0), cur_cos(na, 2.0);
  Eigen::VectorXd prev_s = Eigen::VectorXd::Constant(na, NAN), prev_v = prev_s, cur_s(na), cur_v(na), fd(na);
  Eigen::ArrayXd diff_within(na), diff_rim(na);
  TrackSummary sum;
  sum.steps = n;
  sum.step_s = o.step_s;
  sum.duration_s = (n - 1) * o.step_s;
  sum.speed_limit_m_s = o.speed_limit_m_s;
  auto emit = [&](int k) {
    if (sink) sink(steps[k], prev_s, prev_v);
  };
  // Chunks of steps: the apexes and temperatures in order (the astrometry keeps a
  // context), the queries on the workers (Interpolator::QueryRateInto is const and
  // thread-safe; each worker its own slots), then the speeds in order.
  struct Slot {
    Eigen::Vector3d axis, axis_rate;
    interp::QueryResult r;
    Eigen::VectorXd rate;
    std::vector<double> node_cos;  // cosine of each node's angle to the axis
  };
  const int chunk = 128;
  const int workers = std::max(1, std::min<int>(o.threads > 0 ? o.threads : static_cast<int>(std::thread::hardware_concurrency()), 16));
  std::vector<Slot> slots(chunk);
  for (Slot& sl : slots) {
    sl.r.strokes_m.resize(na);
    sl.rate.resize(na);
    sl.node_cos.assign(na, 2.0);
  }
  // The released actuators depend on the triangle only (all temperatures contribute to
  // the spline): counted once per triangle, per worker.
  struct ReleasedCache {
    int triangle = -1, count = 0;
    std::vector<std::uint8_t> mark;
  };
  std::vector<ReleasedCache> released_cache(workers);
  const int nt = static_cast<int>(hd.temperatures_c.size());
  auto query = [&](int k0, int i0, int i1, ReleasedCache* rc) {
    for (int i = i0; i < i1; ++i) {
      Slot& sl = slots[i];
      TrackStep& st = steps[k0 + i];
      ip.QueryRateInto(sl.axis, sl.axis_rate, st.temperature_c, st.temperature_rate_c_per_s, o.method, &sl.r, &sl.rate);
      const Eigen::Vector3d u = sl.axis.normalized();
      const double u0 = u.x(), u1 = u.y(), u2 = u.z();
      const int n_act = na;
      const double* __restrict x = nx.data(), * __restrict y = ny.data(), * __restrict z = nz.data();
      double* __restrict cs = sl.node_cos.data();
      for (int a = 0; a < n_act; ++a) cs[a] = x[a] * u0 + y[a] * u1 + z[a] * u2;
      if (!sl.r.ok()) continue;
      // Stroke range and the largest analytic speed (vectorised reductions).
      st.min_stroke_m = sl.r.strokes_m.minCoeff();
      st.max_stroke_m = sl.r.strokes_m.maxCoeff();
      st.analytic_max_speed_m_s = MaxAbs(sl.rate.data(), n_act, &st.analytic_max_actuator);
      if (sl.r.any_released) {
        if (rc->triangle != sl.r.triangle) {
          rc->mark.assign(na, 0);
          rc->count = 0;
          for (int t = 0; t < nt; ++t)
            for (int p : sl.r.point_ids)
              for (int act : ip.ReleasedActuators(t, p))
                if (!rc->mark[act]) {
                  rc->mark[act] = 1;
                  ++rc->count;
                }
          rc->triangle = sl.r.triangle;
        }
        st.released_count = rc->count;
      }
    }
  };
  for (int k0 = 0; k0 < n; k0 += chunk) {
    const int m = std::min(chunk, n - k0);
    for (int i = 0; i < m; ++i) {
      TrackStep& st = steps[k0 + i];
      st.t_s = (k0 + i) * o.step_s;
      const ObservedDirection d = path.At(st.t_s);
      if (d.erfa_status > 0 && sum.warnings.empty())
        sum.warnings.push_back("ERFA: dubious year (UTC-TAI extrapolated beyond the leap-second table)");
      const Eigen::Vector3d u = model_from_enu * d.enu, du = model_from_enu * d.enu_rate_per_s;
      st.compass_azimuth_deg = d.compass_azimuth_deg;
      st.model_azimuth_deg = ModelAzimuthOf(u);
      st.zenith_deg = d.zenith_deg;
      temperature.At(st.t_s, &st.temperature_c, &st.temperature_rate_c_per_s);
      // The paraboloid axis points away from the source: axis = -u.
      slots[i].axis = -u;
      slots[i].axis_rate = -du;
    }
    const int w = std::min(workers, m);
    std::vector<std::thread> pool;
    for (int t = 1; t < w; ++t) pool.emplace_back(query, k0, m * t / w, m * (t + 1) / w, &released_cache[t]);
    query(k0, 0, m / w, &released_cache[0]);
    for (auto& th : pool) th.join();
    for (int i = 0; i < m; ++i) {
      const int k = k0 + i;
      TrackStep& st = steps[k];
      Slot& sl = slots[i];
      st.status = sl.r.status;
      st.triangle = sl.r.triangle;
      cur_cos.swap(sl.node_cos);
      if (st.zenith_deg > o.full_aperture_zenith_deg) st.flags |= kFlagOutsideFullAperture;
      if (!sl.r.ok()) {
        st.flags |= kFlagRefused;
        cur_s.setConstant(NAN);
        cur_v.setConstant(NAN);
        if (sum.refused_steps++ == 0) sum.warnings.push_back(fmt::format("refused from t = {} s: {}", st.t_s, sl.r.message));
      } else {
        cur_s.swap(sl.r.strokes_m);
        cur_v.swap(sl.rate);
        if (sl.r.rim_sliver) st.flags |= kFlagRimSliver;
        if (st.min_stroke_m < o.stroke_min_m || st.max_stroke_m > o.stroke_max_m) st.flags |= kFlagStrokeLimit;
        if (sl.r.any_released) st.flags |= kFlagReleased;
      }
      if (k > 0) {
        TrackStep& pv = steps[k - 1];
        if (!(pv.flags & kFlagRefused) && !(st.flags & kFlagRefused)) {
          // One pass: the FD speeds, their largest, and FD vs the trapezoid of the
          // analytic speeds, apart for the actuators crossing the aperture rim.
          const double* __restrict s1 = cur_s.data();
          const double* __restrict s0 = prev_s.data();
          const double* __restrict v1 = cur_v.data();
          const double* __restrict v0 = prev_v.data();
          const double* __restrict c1 = cur_cos.data();
          const double* __restrict c0 = prev_cos.data();
          double* __restrict f = fd.data();
          double* __restrict dw = diff_within.data();
          double* __restrict dr = diff_rim.data();
          const double step = o.step_s;
          const int n_act = na;
          for (int a = 0; a < n_act; ++a) {
            f[a] = (s1[a] - s0[a]) / step;
            const double diff = std::abs(f[a] - 0.5 * (v0[a] + v1[a]));
            const bool crossed = (c0[a] >= cos_rim) != (c1[a] >= cos_rim);
            dw[a] = crossed ? 0.0 : diff;
            dr[a] = crossed ? diff : -1.0;  // -1: not crossing
          }
          pv.fd_max_speed_m_s = MaxAbs(f, n_act, &pv.fd_max_actuator);
          pv.fd_vs_analytic_m_s = diff_within.maxCoeff();
          const double rim = diff_rim.maxCoeff();
          if (rim >= 0) {
            pv.flags |= kFlagApertureRimCrossing;
            pv.fd_vs_analytic_rim_m_s = rim;
          }
          if (pv.fd_max_speed_m_s > o.speed_limit_m_s) pv.flags |= kFlagSpeedLimit;
          if (pv.triangle != st.triangle) pv.flags |= kFlagTriangleChange;
        }
        emit(k - 1);
      }
      prev_s.swap(cur_s);
      prev_v.swap(cur_v);
      prev_cos.swap(cur_cos);
    }
  }
  emit(n - 1);
  // The summary.
  for (const TrackStep& st : steps) {
    if (st.flags & kFlagSpeedLimit) ++sum.speed_limit_steps;
    if (st.flags & kFlagStrokeLimit) ++sum.stroke_limit_steps;
    if (st.flags & kFlagReleased) ++sum.released_steps;
    if (st.fd_max_speed_m_s > sum.max_fd_speed_m_s) {
      sum.max_fd_speed_m_s = st.fd_max_speed_m_s;
      sum.max_fd_speed_t_s = st.t_s;
      sum.max_fd_speed_actuator = st.fd_max_actuator;
    }
    if (st.analytic_max_speed_m_s > sum.max_analytic_speed_m_s) {
      sum.max_analytic_speed_m_s = st.analytic_max_speed_m_s;
      sum.max_analytic_speed_t_s = st.t_s;
      sum.max_analytic_speed_actuator = st.analytic_max_actuator;
    }
    if (std::isfinite(st.fd_vs_analytic_rim_m_s)) {
      ++sum.aperture_rim_crossings;
      sum.fd_vs_analytic_rim_m_s = std::max(sum.fd_vs_analytic_rim_m_s, st.fd_vs_analytic_rim_m_s);
    }
    if (std::isfinite(st.fd_vs_analytic_m_s)) {
      if (st.flags & kFlagTriangleChange) {
        ++sum.edge_crossings;
        sum.fd_vs_analytic_across_m_s = std::max(sum.fd_vs_analytic_across_m_s, st.fd_vs_analytic_m_s);
      } else {
        sum.fd_vs_analytic_within_m_s = std::max(sum.fd_vs_analytic_within_m_s, st.fd_vs_analytic_m_s);
      }
    }
  }
  const std::string none;
  sum.in_cap = Runs(
      steps, [&](const TrackStep& s) { return s.zenith_deg <= cap; }, [&](const TrackStep&) { return none; });
  sum.in_full_aperture = Runs(
      steps, [&](const TrackStep& s) { return s.zenith_deg <= o.full_aperture_zenith_deg; }, [&](const TrackStep&) { return none; });
  for (const Interval& i : sum.in_cap) sum.time_in_cap_s += i.end_s - i.start_s;
  for (const Interval& i : sum.in_full_aperture) sum.time_in_full_aperture_s += i.end_s - i.start_s;
  sum.speed_exceeded = Runs(
      steps, [](const TrackStep& s) { return (s.flags & kFlagSpeedLimit) != 0; },
      [&](const TrackStep&) { return fmt::format("> {} mm/s", o.speed_limit_m_s * 1e3); });
  sum.stroke_exceeded = Runs(
      steps, [](const TrackStep& s) { return (s.flags & kFlagStrokeLimit) != 0; },
      [&](const TrackStep&) { return fmt::format("outside [{}, {}] m", o.stroke_min_m, o.stroke_max_m); });
  sum.refused = Runs(
      steps, [](const TrackStep& s) { return (s.flags & kFlagRefused) != 0; },
      [](const TrackStep& s) { return std::string(interp::QueryStatusName(s.status)); });
  sum.released = Runs(
      steps, [](const TrackStep& s) { return (s.flags & kFlagReleased) != 0; },
      [](const TrackStep& s) { return fmt::format("{} released actuators", s.released_count); });
  sum.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return sum;
}

// ---- Slewing ----

bool SlewOptions::Check(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!std::isfinite(temperature_c)) return fail("temperature_c must be finite");
  if (!(speed_limit_m_s > 0)) return fail("speed_limit_m_s must be > 0");
  if (!(step_s > 0 && step_s <= 60)) return fail("step_s must be in (0, 60]");
  if (!(resolution_deg > 0 && resolution_deg <= 1)) return fail("resolution_deg must be in (0, 1]");
  return true;
}

std::string SlewSummary::BriefReport() const {
  if (!ok) return "slew refused: " + message;
  return fmt::format(
      "slew over {:.4f} deg: shortest {:.1f} s on the paraboloid path, {:.1f} s on the straight line in stroke space; "
      "using the {} path ({}): {} commands over {:.1f} s, largest speed {:.4g} mm/s (actuator {}), largest stroke "
      "change {:.4g} m (actuator {})",
      arc_deg, paraboloid_duration_s, linear_duration_s, path == SlewPath::kParaboloid ? "paraboloid" : "linear", why_path, commands,
      duration_s, max_fd_speed_m_s * 1e3, max_fd_actuator, largest_stroke_change_m, largest_stroke_change_actuator);
}

SlewSummary Slew(const interp::Interpolator& ip, const Eigen::Vector3d& from_enu, const Eigen::Vector3d& to_enu,
                 const Eigen::Matrix3d& model_from_enu, const SlewOptions& o, std::vector<SlewCommand>* commands,
                 std::vector<Eigen::VectorXd>* strokes) {
  std::string why;
  if (!o.Check(&why)) throw std::invalid_argument("SlewOptions: " + why);
  commands->clear();
  strokes->clear();
  SlewSummary sum;
  sum.path = o.path;
  const Eigen::Vector3d a = (model_from_enu * from_enu).normalized(), b = (model_from_enu * to_enu).normalized();
  const double arc = std::atan2(a.cross(b).norm(), a.dot(b));
  sum.arc_deg = arc / kDeg;
  interp::QueryResult ra, rb, r;
  ip.QueryAxisInto(-a, o.temperature_c, o.method, &ra);
  ip.QueryAxisInto(-b, o.temperature_c, o.method, &rb);
  if (!ra.ok() || !rb.ok()) {
    sum.message = !ra.ok() ? "the start: " + ra.message : "the end: " + rb.message;
    return sum;
  }
  const Eigen::VectorXd sa = ra.strokes_m, sb = rb.strokes_m;
  Eigen::Index amax;
  sum.largest_stroke_change_m = (sb - sa).cwiseAbs().maxCoeff(&amax);
  sum.largest_stroke_change_actuator = static_cast<int>(amax);
  sum.linear_duration_s = sum.largest_stroke_change_m / o.speed_limit_m_s;
  // The great circle p(theta) = (sin(arc - theta) a + sin(theta) b) / sin(arc), unit speed.
  auto point = [&](double th, Eigen::Vector3d* p, Eigen::Vector3d* dp) {
    if (arc < 1e-12) {
      *p = a;
      dp->setZero();
      return;
    }
    const double s = std::sin(arc);
    *p = (std::sin(arc - th) * a + std::sin(th) * b) / s;
    *dp = (-std::cos(arc - th) * a + std::cos(th) * b) / s;
  };
  // The time law: dt/dtheta = g(theta) / v_max with g = max_a |dS_a/dtheta|, taken per
  // cell as the larger of its two ends (the derivative jumps at triangle edges).
  const int m = std::max(2, static_cast<int>(std::ceil(sum.arc_deg / o.resolution_deg)) + 1);
  std::vector<double> theta(m), tau(m, 0.0), g(m, 0.0);
  Eigen::VectorXd rate;
  bool para_ok = true;
  std::string para_why;
  for (int i = 0; i < m; ++i) {
    theta[i] = arc * i / (m - 1);
    Eigen::Vector3d p, dp;
    point(theta[i], &p, &dp);
    ip.QueryRateInto(-p, -dp, o.temperature_c, 0.0, o.method, &r, &rate);
    if (!r.ok()) {
      para_ok = false;
      para_why = fmt::format("the great circle leaves the calibrated cap {:.4f} deg from the start: {}", theta[i] / kDeg, r.message);
      break;
    }
    g[i] = rate.cwiseAbs().maxCoeff();
    if (i > 0) tau[i] = tau[i - 1] + (theta[i] - theta[i - 1]) * std::max(g[i], g[i - 1]) / o.speed_limit_m_s;
  }
  if (para_ok) sum.paraboloid_duration_s = tau[m - 1];
  if (o.path == SlewPath::kParaboloid) {
    if (!para_ok) {
      sum.message = para_why + " (the linear path, --path linear, needs no intermediate paraboloid)";
      return sum;
    }
    sum.why_path = "every command is a calibrated paraboloid of the database, so the net passes only through computed, checked states";
  } else {
    sum.why_path = "asked for: the intermediate shapes are not paraboloids and were never calibrated (their tensions are unchecked)";
  }
  const double shortest = o.path == SlewPath::kParaboloid ? sum.paraboloid_duration_s : sum.linear_duration_s;
  // The sequence: whole steps, a little slower than the shortest; if sampling the time
  // law let a step exceed the limit (the rate peaks between samples), slow down by the
  // excess and resample (at most 5 times).
  double factor = 1.0;
  int steps = 0;
  for (int attempt = 0; attempt < 5; ++attempt) {
    commands->clear();
    strokes->clear();
    steps = std::max(1, static_cast<int>(std::ceil(shortest * factor / o.step_s - 1e-9)));
    const double stretch = shortest > 0 ? steps * o.step_s / shortest : 1.0;  // >= factor >= 1
    for (int k = 0; k <= steps; ++k) {
      SlewCommand c;
      c.t_s = k * o.step_s;
      if (o.path == SlewPath::kLinear) {
        strokes->push_back(sa + (sb - sa) * (static_cast<double>(k) / steps));
      } else {
        // Invert tau (piecewise linear) at t / stretch.
        const double target = std::min(c.t_s / stretch, tau[m - 1]);
        const size_t i = std::min<size_t>(std::upper_bound(tau.begin(), tau.end(), target) - tau.begin(), m - 1);
        double th = theta[m - 1];
        if (k < steps && i > 0) {
          const double span = tau[i] - tau[i - 1];
          th = theta[i - 1] + (span > 0 ? (target - tau[i - 1]) / span : 0.0) * (theta[i] - theta[i - 1]);
        }
        if (k == 0) th = 0;
        Eigen::Vector3d p, dp;
        point(th, &p, &dp);
        ip.QueryAxisInto(-p, o.temperature_c, o.method, &r);
        if (!r.ok()) {
          sum.message = "a command was refused: " + r.message;
          return sum;
        }
        strokes->push_back(r.strokes_m);
        c.model_azimuth_deg = ModelAzimuthOf(p);
        c.zenith_deg = std::acos(std::clamp(p.z(), -1.0, 1.0)) / kDeg;
      }
      commands->push_back(c);
    }
    sum.max_fd_speed_m_s = 0;
    for (int k = 0; k < steps; ++k) {
      Eigen::Index ak;
      const double v = ((*strokes)[k + 1] - (*strokes)[k]).cwiseAbs().maxCoeff(&ak) / o.step_s;
      (*commands)[k].fd_max_speed_m_s = v;
      if (v > sum.max_fd_speed_m_s) {
        sum.max_fd_speed_m_s = v;
        sum.max_fd_actuator = static_cast<int>(ak);
      }
    }
    if (sum.max_fd_speed_m_s <= o.speed_limit_m_s) break;
    factor *= sum.max_fd_speed_m_s / o.speed_limit_m_s * (1 + 1e-6);
  }
  sum.commands = steps + 1;
  sum.duration_s = steps * o.step_s;
  sum.ok = true;
  if (sum.max_fd_speed_m_s > o.speed_limit_m_s * (1 + 1e-9)) {
    sum.ok = false;
    sum.message = fmt::format("the sampled sequence reaches {:.6g} mm/s > the limit {:.6g} mm/s (after 5 resamplings)",
                              sum.max_fd_speed_m_s * 1e3, o.speed_limit_m_s * 1e3);
  }
  return sum;
}

}  // namespace fastcal::tracking
