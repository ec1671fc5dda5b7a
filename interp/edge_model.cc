#include "interp/edge_model.h"

#include <Eigen/Geometry>
#include <Eigen/QR>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <thread>
#include <tuple>

#include <fmt/format.h>

namespace fastcal::interp {

bool EdgeModelOptions::Check(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(std::isfinite(fit_halfwidth_edges) && fit_halfwidth_edges > 0 && fit_halfwidth_edges <= 10))
    return fail("EdgeModelOptions.fit_halfwidth_edges must be in (0, 10]");
  if (!(std::isfinite(sector_arc_edges) && sector_arc_edges > 0 && sector_arc_edges <= 100))
    return fail("EdgeModelOptions.sector_arc_edges must be in (0, 100]");
  if (min_side_points < 1) return fail("EdgeModelOptions.min_side_points must be >= 1");
  if (min_sector_points < 8 || min_sector_points < 2 * min_side_points)
    return fail("EdgeModelOptions.min_sector_points must be >= 8 (7 unknowns per sector) and >= 2 min_side_points");
  if (!(std::isfinite(max_abs_kappa) && max_abs_kappa > 0)) return fail("EdgeModelOptions.max_abs_kappa must be finite and > 0");
  if (!(std::isfinite(released_radius_edges) && released_radius_edges >= 0 && released_radius_edges <= 10))
    return fail("EdgeModelOptions.released_radius_edges must be in [0, 10] (0: off)");
  if (released_min_points < 3) return fail("EdgeModelOptions.released_min_points must be >= 3 (a plane)");
  if (released_choice < 0 || released_choice > 2) return fail("EdgeModelOptions.released_choice must be 0, 1 or 2");
  if (!(std::isfinite(released_switch_width) && released_switch_width >= 0 && released_switch_width <= 1))
    return fail("EdgeModelOptions.released_switch_width must be in [0, 1]");
  if (!(std::isfinite(gap_radius_edges) && gap_radius_edges >= 0 && gap_radius_edges <= 10))
    return fail("EdgeModelOptions.gap_radius_edges must be in [0, 10] (0: off)");
  if (gap_min_points < 3) return fail("EdgeModelOptions.gap_min_points must be >= 3 (a plane)");
  if (!(std::isfinite(gap_max_m) && gap_max_m > 0)) return fail("EdgeModelOptions.gap_max_m must be finite and > 0");
  if (gap_quadratic_min_points < 6) return fail("EdgeModelOptions.gap_quadratic_min_points must be >= 6 (a quadratic)");
  if (!(std::isfinite(coupling_radius_spacings) && coupling_radius_spacings >= 0 && coupling_radius_spacings <= 5))
    return fail("EdgeModelOptions.coupling_radius_spacings must be in [0, 5] (0: off)");
  if (!(std::isfinite(max_abs_coupling) && max_abs_coupling > 0)) return fail("EdgeModelOptions.max_abs_coupling must be finite and > 0");
  if (!(std::isfinite(coupling_min_separation_edges) && coupling_min_separation_edges >= 0 && coupling_min_separation_edges <= 5))
    return fail("EdgeModelOptions.coupling_min_separation_edges must be in [0, 5]");
  return true;
}

std::string EdgeModelSummary::BriefReport() const {
  return fmt::format(
      "edge model: {} of {} actuators fitted ({} rejected) at temperature index {}; gain - 1 in [{:.3f}, {:.3f}], median {:.3f}; "
      "|step| median {:.3f} mm, max {:.3f} mm; step band +-{:.2f} deg; {} local gaps (|gap| median {:.3f} mm, max {:.3f} mm); released branches: {} records, {} of {} gaps fitted "
      "({} of the wrong sign, set to 0) in {:.2f} s; coupling: {} actuators ({} fell back), {} ratios (|r| median {:.4f}, max {:.3f}; base nodes {:.2f}-{:.2f} deg apart), "
      "{} triangle sources, {:.2f} s; {:.2f} s",
      fitted, actuators, rejected, t_index, kappa_min, kappa_max, kappa_median, 1e3 * step_abs_median_m, 1e3 * step_abs_max_m,
      band_halfwidth_deg, gaps, 1e3 * gap_abs_median_m, 1e3 * gap_abs_max_m, released_records, released_fitted, released_wanted, released_zeroed, released_time_s, coupled_actuators, coupling_fallbacks, couplings,
      coupling_abs_median, coupling_abs_max, coupling_min_separation_deg, coupling_radius_deg, coupling_sources, coupling_time_s, time_s);
}

namespace {

constexpr double kPi = 3.14159265358979323846;

double Angle(const Eigen::Vector3d& a, const Eigen::Vector3d& b) { return std::atan2(a.cross(b).norm(), a.dot(b)); }

double WrapPi(double x) {
  while (x > kPi) x -= 2 * kPi;
  while (x < -kPi) x += 2 * kPi;
  return x;
}

struct Sector {
  double phi_c = 0, step_m = 0;
};

// The step at azimuth phi from the sector centres (ascending phi_c), linear between
// cyclic neighbours.
double StepAt(const std::vector<Sector>& s, double phi) {
  if (s.empty()) return 0;
  if (s.size() == 1) return s[0].step_m;
  size_t j = 0;
  while (j < s.size() && s[j].phi_c <= phi) ++j;
  const Sector& hi = s[j % s.size()];
  const Sector& lo = s[(j + s.size() - 1) % s.size()];
  double span = hi.phi_c - lo.phi_c, off = phi - lo.phi_c;
  if (span <= 0) span += 2 * kPi;
  if (off < 0) off += 2 * kPi;
  const double f = std::clamp(off / span, 0.0, 1.0);
  return (1 - f) * lo.step_m + f * hi.step_m;
}

// The value at the origin of a local quadratic (>= quadratic_min_points) or plane (>= min_points)
// fitted by least squares to (x, y, value) in mean edges; NaN with fewer points or a
// rank-deficient fit.
double LocalFitAtOrigin(const std::vector<std::array<double, 3>>& pts, int min_points, int quadratic_min_points = 10) {
  const int n = static_cast<int>(pts.size());
  if (n < min_points) return std::numeric_limits<double>::quiet_NaN();
  const int cols = n >= quadratic_min_points ? 6 : 3;
  Eigen::MatrixXd A(n, cols);
  Eigen::VectorXd b(n);
  for (int i = 0; i < n; ++i) {
    const double x = pts[i][0], y = pts[i][1];
    if (cols == 6)
      A.row(i) << 1, x, y, x * x, x * y, y * y;
    else
      A.row(i) << 1, x, y;
    b[i] = pts[i][2];
  }
  const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(A);
  if (qr.rank() < cols) return std::numeric_limits<double>::quiet_NaN();
  return qr.solve(b)[0];
}

}  // namespace

EdgeModel FitEdgeModel(const EdgeModelInput& in, const EdgeModelOptions& options, int threads) {
  std::string why;
  if (!options.Check(&why)) throw std::invalid_argument(why);
  if (!in.layout || !in.node_dirs || !in.sg || !in.inside || !in.sc || !in.excluded || in.num_points < 1 || in.num_actuators < 1 ||
      in.node_dirs->rows() != in.num_actuators || static_cast<int>(in.layout->points.size()) != in.num_points)
    throw std::invalid_argument("FitEdgeModel: incomplete or inconsistent input");
  if (threads < 1) throw std::invalid_argument("FitEdgeModel: threads must be >= 1");
  const auto t0 = std::chrono::steady_clock::now();
  const mesh::Layout& L = *in.layout;
  const int np = in.num_points, na = in.num_actuators;
  // Mean and longest vertex-vertex edge (angles).
  double sum_edge = 0, max_edge = 0;
  int n_edge = 0;
  for (size_t t = 0; t < L.triangles.size(); ++t)
    for (int k = 0; k < 3; ++k) {
      const double e = Angle(L.NodeDirection(static_cast<int>(t), k), L.NodeDirection(static_cast<int>(t), (k + 1) % 3));
      sum_edge += e, max_edge = std::max(max_edge, e), ++n_edge;
    }
  if (n_edge == 0) throw std::invalid_argument("FitEdgeModel: the layout has no triangles");
  const double h = sum_edge / n_edge;
  const double cos_rim = geometry::Paraboloid(in.paraboloid, Eigen::Vector3d(0, 0, -1)).rim_cos();
  const double theta_rim = std::acos(cos_rim), sin_rim = std::sin(theta_rim);
  // The query's step band: any point of a triangle (or its rim sliver) is within the
  // longest edge of every node of the triangle.
  const double band = 1.02 * max_edge + 0.05 * kPi / 180;
  EdgeModel m;
  m.kappa.assign(na, 0.0);
  m.step_m.assign(static_cast<size_t>(np) * na, 0.0f);
  if (options.gap_radius_edges > 0) m.gap_m.assign(static_cast<size_t>(np) * na, 0.0f);
  m.band_cos_low = std::cos(std::min(kPi, theta_rim + band));
  m.band_cos_high = std::cos(std::max(0.0, theta_rim - band));
  const double fit_w = options.fit_halfwidth_edges * h, store_w = 2 * band + 1e-6;
  const int n_sectors = std::max(1, static_cast<int>(std::ceil(2 * kPi * sin_rim / (options.sector_arc_edges * h))));
  const double dphi = 2 * kPi / n_sectors;

  // The gap refinement's neighbours: every point's points within gap_radius_edges.
  std::vector<std::vector<int>> gap_near(options.gap_radius_edges > 0 ? np : 0);
  if (options.gap_radius_edges > 0) {
    const double cos_g = std::cos(options.gap_radius_edges * h);
    for (int p = 0; p < np; ++p)
      for (int q = 0; q < np; ++q)
        if (q != p && L.points[q].direction.dot(L.points[p].direction) >= cos_g) gap_near[p].push_back(q);
  }
  // Per actuator: the sectors' steps (pass one; replaced by pass two where it is kept).
  std::vector<std::vector<Sector>> sectors_of(na);
  std::vector<int> rejected(threads, 0);
  // Per-actuator geometry: u = angle to the point - theta_rim and the azimuth about the node.
  struct Frame {
    Eigen::Vector3d n, e1, e2;
  };
  std::vector<Frame> frames(na);
  for (int a = 0; a < na; ++a) {
    const Eigen::Vector3d n = in.node_dirs->row(a).transpose();
    frames[a] = {n, n.unitOrthogonal(), n.cross(n.unitOrthogonal())};
  }
  auto u_of = [&](int a, int p) { return std::acos(std::clamp(frames[a].n.dot(L.points[p].direction), -1.0, 1.0)) - theta_rim; };
  auto phi_of = [&](int a, int p) {
    const Eigen::Vector3d& d = L.points[p].direction;
    return std::atan2(d.dot(frames[a].e2), d.dot(frames[a].e1));
  };
  // The local gaps of actuator a from its residual R (NaN: not usable), written to gap_m
  // for the points within the query's band (the others' gaps of a are cleared).
  auto local_gaps = [&](int a, const std::vector<double>& u, const std::vector<double>& R, std::vector<std::array<double, 3>>* pts) {
    for (int p = 0; p < np; ++p) {
      const size_t pa = static_cast<size_t>(p) * na + a;
      m.gap_m[pa] = 0.0f;
      if (std::abs(u[p]) > band || !std::isfinite(R[p])) continue;
      const bool hp = in.inside[pa] != 0;
      const Eigen::Vector3d& d = L.points[p].direction;
      const Eigen::Vector3d f1 = d.unitOrthogonal(), f2 = d.cross(f1);
      pts->clear();
      for (int q : gap_near[p]) {
        const size_t qa = static_cast<size_t>(q) * na + a;
        if ((in.inside[qa] != 0) == hp || !std::isfinite(R[q])) continue;
        const Eigen::Vector3d& dq = L.points[q].direction;
        pts->push_back({dq.dot(f1) / h, dq.dot(f2) / h, R[q]});
      }
      const double other = LocalFitAtOrigin(*pts, options.gap_min_points, options.gap_quadratic_min_points);
      if (!std::isfinite(other)) continue;
      const double gap = hp ? R[p] - other : other - R[p];
      // A one-sided extrapolation from few or badly spread points can run away (up
      // to 137 m was seen on the full database): such a gap is dropped.
      if (!(std::abs(gap) <= options.gap_max_m)) continue;
      m.gap_m[pa] = static_cast<float>(gap);
    }
  };
  // One actuator's fit: per sector, project the data r = S_C and the shared columns (the
  // gain column H S_G, then the coupling columns xcols) onto the complement of the
  // sector's own columns (quadratic in u, v and the step H); the shared unknowns solve
  // the normal equations of the projected columns, then each sector's step follows.
  // False if no sector is usable or the shared columns are rank-deficient.
  struct SharedFit {
    std::vector<double> theta;  // [1 + couplings]: kappa, r_ab
    std::vector<Sector> sectors;
  };
  auto fit_actuator = [&](int a, const std::vector<std::vector<int>>& rows, const std::vector<double>& u, const std::vector<double>& phi,
                          const std::function<double(int j, int p)>& xcol, int n_x, SharedFit* out) {
    const int ns = 1 + n_x;
    Eigen::MatrixXd N = Eigen::MatrixXd::Zero(ns, ns);
    Eigen::VectorXd c = Eigen::VectorXd::Zero(ns);
    struct Fit {
      double phi_c;
      Eigen::VectorXd xr;
      Eigen::MatrixXd xg;
    };
    std::vector<Fit> fits;
    for (int s = 0; s < n_sectors; ++s) {
      const std::vector<int>& rs = rows[s];
      if (static_cast<int>(rs.size()) < options.min_sector_points) continue;
      int n_in = 0;
      for (int p : rs) n_in += in.inside[static_cast<size_t>(p) * na + a] != 0;
      if (n_in < options.min_side_points || static_cast<int>(rs.size()) - n_in < options.min_side_points) continue;
      const double phi_c = -kPi + (s + 0.5) * dphi;
      Eigen::MatrixXd A(rs.size(), 7), G(rs.size(), ns);
      Eigen::VectorXd r(rs.size());
      for (size_t i = 0; i < rs.size(); ++i) {
        const int p = rs[i];
        const double uu = u[p] / h, vv = WrapPi(phi[p] - phi_c) * sin_rim / h;
        const double H = in.inside[static_cast<size_t>(p) * na + a] != 0 ? 1.0 : 0.0;
        A.row(i) << 1, uu, vv, uu * uu, uu * vv, vv * vv, H;
        r[i] = in.sc(p)[a];
        G(i, 0) = H * in.sg[static_cast<size_t>(p) * na + a];
        for (int j = 0; j < n_x; ++j) G(i, 1 + j) = xcol(j, p);
      }
      const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(A);
      if (qr.rank() < 7) continue;
      Fit f{phi_c, qr.solve(r), qr.solve(G)};
      const Eigen::VectorXd rp = r - A * f.xr;
      const Eigen::MatrixXd gp = G - A * f.xg;
      N += gp.transpose() * gp;
      c += gp.transpose() * rp;
      fits.push_back(std::move(f));
    }
    // N(0, 0) is the gain column's squared norm left after the sector columns: it must
    // not be round-off (the kink has to be seen on both sides).
    if (fits.empty() || !(N(0, 0) > 1e-14)) return false;
    Eigen::VectorXd theta(ns);
    if (ns == 1) {
      theta[0] = c[0] / N(0, 0);
    } else {
      // Scaled so that the rank test sees the columns' directions, not their sizes.
      const Eigen::VectorXd d = N.diagonal().cwiseMax(1e-300).cwiseSqrt().cwiseInverse();
      const Eigen::MatrixXd Ns = d.asDiagonal() * N * d.asDiagonal();
      Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qn(Ns);
      qn.setThreshold(1e-8);
      if (qn.rank() < ns) return false;
      theta = d.asDiagonal() * qn.solve(d.asDiagonal() * c);
    }
    out->theta.assign(theta.data(), theta.data() + ns);
    out->sectors.clear();
    for (const Fit& f : fits) out->sectors.push_back({f.phi_c, f.xr[6] - f.xg.row(6).dot(theta)});
    return true;
  };
  // The rows of actuator a (points within the fit band, not excluded) by sector, u and phi.
  auto collect = [&](int a, std::vector<std::vector<int>>* rows, std::vector<double>* u, std::vector<double>* phi) {
    for (auto& r : *rows) r.clear();
    for (int p = 0; p < np; ++p) {
      (*u)[p] = u_of(a, p);
      if (std::abs((*u)[p]) > store_w) continue;
      (*phi)[p] = phi_of(a, p);
      if (std::abs((*u)[p]) > fit_w || in.excluded(p, a)) continue;
      const int s = std::min(n_sectors - 1, static_cast<int>(((*phi)[p] + kPi) / dphi));
      (*rows)[s].push_back(p);
    }
  };
  auto store_steps = [&](int a, const std::vector<double>& u, const std::vector<double>& phi) {
    for (int p = 0; p < np; ++p) {
      const size_t pa = static_cast<size_t>(p) * na + a;
      m.step_m[pa] = std::abs(u[p]) <= store_w ? static_cast<float>(StepAt(sectors_of[a], phi[p])) : 0.0f;
    }
  };
  // Pass one: the gain, the sectors' steps and the local gaps of each actuator alone.
  auto work = [&](int worker) {
    std::vector<std::vector<int>> rows(n_sectors);
    std::vector<double> u(np), phi(np), res(np);
    std::vector<std::array<double, 3>> pts;
    SharedFit fit;
    for (int a = worker; a < na; a += threads) {
      collect(a, &rows, &u, &phi);
      if (!fit_actuator(a, rows, u, phi, nullptr, 0, &fit)) continue;
      const double kappa = fit.theta[0];
      if (!(std::abs(kappa) <= options.max_abs_kappa)) {
        ++rejected[worker];
        continue;
      }
      m.kappa[a] = kappa;
      sectors_of[a] = fit.sectors;
      store_steps(a, u, phi);
      if (options.gap_radius_edges > 0) {
        // The residual R = S_C - kappa S_G - H s near the edge, then at each point of the
        // query's band its jump across the edge: the own value minus the other side's
        // local fit, added to the step (the query applies it as the step).
        for (int p = 0; p < np; ++p) {
          const size_t pa = static_cast<size_t>(p) * na + a;
          res[p] = std::abs(u[p]) <= store_w && !in.excluded(p, a)
                       ? in.sc(p)[a] - kappa * in.sg[pa] - (in.inside[pa] ? static_cast<double>(m.step_m[pa]) : 0.0)
                       : std::numeric_limits<double>::quiet_NaN();
        }
        local_gaps(a, u, res, &pts);
      }
    }
  };
  auto run = [&](const std::function<void(int)>& f) {
    std::vector<std::thread> pool;
    for (int w = 1; w < threads; ++w) pool.emplace_back(f, w);
    f(0);
    for (auto& t : pool) t.join();
  };
  run(work);

  EdgeModelSummary& sum = m.summary;
  // Pass two: the coupling through the net (EdgeModelOptions::coupling_radius_spacings).
  if (options.coupling_radius_spacings > 0) {
    const auto tc = std::chrono::steady_clock::now();
    // The neighbours: base nodes within the radius (angles; the median nearest-node angle).
    std::vector<double> nn(na, kPi);
    for (int a = 0; a < na; ++a)
      for (int b = 0; b < na; ++b)
        if (b != a) nn[a] = std::min(nn[a], Angle(frames[a].n, frames[b].n));
    std::vector<double> nn_sorted = nn;
    std::nth_element(nn_sorted.begin(), nn_sorted.begin() + na / 2, nn_sorted.end());
    const double radius = options.coupling_radius_spacings * nn_sorted[na / 2], min_sep = options.coupling_min_separation_edges * h;
    sum.coupling_radius_deg = radius * 180 / kPi;
    sum.coupling_min_separation_deg = min_sep * 180 / kPi;
    std::vector<std::vector<int>> near(na);
    for (int a = 0; a < na; ++a)
      for (int b = 0; b < na; ++b)
        if (b != a) {
          const double ab = Angle(frames[a].n, frames[b].n);
          if (ab <= radius && ab >= min_sep) near[a].push_back(b);
        }
    // The sources' jumps J_b in the step form, from pass one (frozen: pass two changes
    // the fits of the responding actuators only): within the band from the table (the
    // local gaps are there), beyond it from the gain and the sectors.
    const std::vector<double> kappa1 = m.kappa;
    const std::vector<std::vector<Sector>> sectors1 = sectors_of;
    std::vector<geometry::Paraboloid> paras;
    paras.reserve(np);
    for (int p = 0; p < np; ++p) paras.emplace_back(in.paraboloid, L.points[p].direction);
    auto jump_raw = [&](int b, int p, double u_b) {
      const double c = frames[b].n.dot(L.points[p].direction);
      const double g = -paras[p].Deviation(c);
      double j = (1 + kappa1[b]) * g + StepAt(sectors1[b], phi_of(b, p));
      if (!m.gap_m.empty() && std::abs(u_b) <= band) j += m.gap_m[static_cast<size_t>(p) * na + b];
      return j;
    };
    m.jump_m.assign(static_cast<size_t>(np) * na, 0.0f);
    run([&](int worker) {
      for (int p = worker; p < np; p += threads)
        for (int b = 0; b < na; ++b) {
          const double ub = u_of(b, p);
          if (std::abs(ub) <= band) m.jump_m[static_cast<size_t>(p) * na + b] = static_cast<float>(jump_raw(b, p, ub));
        }
    });
    // The coupling columns of a: H_b(P) J_b(P) of the neighbours whose edge is seen on
    // both sides among a's rows; J_b the float values of the table within the band (what
    // the query reads), the same expression beyond it (where the local gaps are 0).
    // gap_m is rewritten by pass two for the responding actuator only: the sources'
    // gaps are read from jump_m, frozen above.
    std::vector<std::vector<std::pair<int, double>>> ratios(na);  // per responding a: (b, r_ab)
    std::vector<int> coupled(threads, 0), fallbacks(threads, 0);
    auto jump_frozen = [&](int b, int p) {
      const double ub = u_of(b, p);
      if (std::abs(ub) <= band) return static_cast<double>(m.jump_m[static_cast<size_t>(p) * na + b]);
      const double c = frames[b].n.dot(L.points[p].direction);
      return (1 + kappa1[b]) * -paras[p].Deviation(c) + StepAt(sectors1[b], phi_of(b, p));
    };
    run([&](int worker) {
      std::vector<std::vector<int>> rows(n_sectors);
      std::vector<double> u(np), phi(np), res(np);
      std::vector<std::array<double, 3>> pts;
      std::vector<int> act;
      std::vector<std::vector<double>> xv;  // [j][p] the coupling columns at a's rows and band
      SharedFit fit;
      for (int a = worker; a < na; a += threads) {
        if (m.kappa[a] == 0 && sectors_of[a].empty()) continue;  // not fitted in pass one
        collect(a, &rows, &u, &phi);
        act.clear();
        for (int b : near[a]) {
          int n_in = 0, n_out = 0;
          for (const auto& rs : rows)
            for (int p : rs) (in.inside[static_cast<size_t>(p) * na + b] ? n_in : n_out)++;
          if (n_in >= options.min_side_points && n_out >= options.min_side_points) act.push_back(b);
        }
        if (act.empty()) continue;
        xv.assign(act.size(), std::vector<double>(np, 0.0));
        for (size_t j = 0; j < act.size(); ++j)
          for (int p = 0; p < np; ++p)
            if (std::abs(u[p]) <= store_w && in.inside[static_cast<size_t>(p) * na + act[j]]) xv[j][p] = jump_frozen(act[j], p);
        const bool ok = fit_actuator(a, rows, u, phi, [&](int j, int p) { return xv[j][p]; }, static_cast<int>(act.size()), &fit);
        bool keep = ok && std::abs(fit.theta[0]) <= options.max_abs_kappa;
        for (size_t j = 0; keep && j < act.size(); ++j) keep = std::abs(fit.theta[1 + j]) <= options.max_abs_coupling;
        if (!keep) {
          ++fallbacks[worker];
          continue;
        }
        ++coupled[worker];
        m.kappa[a] = fit.theta[0];
        sectors_of[a] = fit.sectors;
        store_steps(a, u, phi);
        for (size_t j = 0; j < act.size(); ++j) ratios[a].push_back({act[j], fit.theta[1 + j]});
        if (options.gap_radius_edges > 0) {
          for (int p = 0; p < np; ++p) {
            const size_t pa = static_cast<size_t>(p) * na + a;
            if (!(std::abs(u[p]) <= store_w) || in.excluded(p, a)) {
              res[p] = std::numeric_limits<double>::quiet_NaN();
              continue;
            }
            double r = in.sc(p)[a] - m.kappa[a] * in.sg[pa] - (in.inside[pa] ? static_cast<double>(m.step_m[pa]) : 0.0);
            for (size_t j = 0; j < act.size(); ++j) r -= fit.theta[1 + j] * xv[j][p];
            res[p] = r;
          }
          local_gaps(a, u, res, &pts);
        }
      }
    });
    // Invert: per source b, the responding actuators and their ratios.
    m.coupling_begin.assign(na + 1, 0);
    for (int a = 0; a < na; ++a)
      for (const auto& [b, r] : ratios[a]) ++m.coupling_begin[b + 1];
    for (int b = 0; b < na; ++b) m.coupling_begin[b + 1] += m.coupling_begin[b];
    m.coupled.assign(m.coupling_begin[na], 0);
    m.coupling.assign(m.coupling_begin[na], 0.0);
    {
      std::vector<int> fill(m.coupling_begin.begin(), m.coupling_begin.end() - 1);
      for (int a = 0; a < na; ++a)
        for (const auto& [b, r] : ratios[a]) m.coupled[fill[b]] = a, m.coupling[fill[b]++] = r;
    }
    // Per triangle: the sources whose edge can pass it (all six nodes within the band).
    const int ntri = static_cast<int>(L.triangles.size());
    m.tri_source_begin.assign(ntri + 1, 0);
    for (int t = 0; t < ntri; ++t) {
      m.tri_source_begin[t] = static_cast<int>(m.tri_source.size());
      for (int b = 0; b < na; ++b) {
        if (m.coupling_begin[b] == m.coupling_begin[b + 1]) continue;
        bool all = true;
        for (int k = 0; k < 6 && all; ++k) {
          const double c = frames[b].n.dot(L.points[L.triangles[t][k]].direction);
          all = c >= m.band_cos_low && c <= m.band_cos_high;
        }
        if (all) m.tri_source.push_back(b);
      }
    }
    m.tri_source_begin[ntri] = static_cast<int>(m.tri_source.size());
    for (int w = 0; w < threads; ++w) sum.coupled_actuators += coupled[w], sum.coupling_fallbacks += fallbacks[w];
    sum.couplings = static_cast<int>(m.coupling.size());
    sum.coupling_sources = static_cast<long long>(m.tri_source.size());
    sum.coupling_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - tc).count();
  }

  sum.actuators = na;
  sum.t_index = in.t_index;
  sum.band_halfwidth_deg = band * 180 / kPi;
  for (int w = 0; w < threads; ++w) sum.rejected += rejected[w];
  std::vector<double> ks, sa, ga, ca;
  for (int a = 0; a < na; ++a) {
    if (m.kappa[a] != 0) ks.push_back(m.kappa[a]);
    if (!sectors_of[a].empty()) ++sum.fitted;
    for (const Sector& s : sectors_of[a]) sa.push_back(std::abs(s.step_m));
  }
  for (float g : m.gap_m)
    if (g != 0) ga.push_back(std::abs(g));
  sum.gaps = static_cast<int>(ga.size());
  for (double r : m.coupling) ca.push_back(std::abs(r));
  auto median = [](std::vector<double> v) {
    if (v.empty()) return 0.0;
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  if (!ks.empty()) {
    sum.kappa_min = *std::min_element(ks.begin(), ks.end());
    sum.kappa_max = *std::max_element(ks.begin(), ks.end());
    sum.kappa_median = median(ks);
  }
  if (!ga.empty()) {
    sum.gap_abs_median_m = median(ga);
    sum.gap_abs_max_m = *std::max_element(ga.begin(), ga.end());
  }
  if (!sa.empty()) {
    sum.step_abs_median_m = median(sa);
    sum.step_abs_max_m = *std::max_element(sa.begin(), sa.end());
  }
  if (!ca.empty()) {
    sum.coupling_abs_median = median(ca);
    sum.coupling_abs_max = *std::max_element(ca.begin(), ca.end());
  }
  sum.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return m;
}

void PiecewiseLinearWeights(const Eigen::Vector3d& L, const Eigen::Vector3d& dL, std::array<double, 6>* v, std::array<double, 6>* dv) {
  // Nodes: 0, 1, 2 vertices; 3 = midpoint 0-1, 4 = 1-2, 5 = 2-0. Corner sub-triangle i
  // where L_i >= 1/2 (at most one), else the centre one.
  v->fill(0.0);
  if (dv) dv->fill(0.0);
  static constexpr int kMid[3][2] = {{3, 5}, {4, 3}, {5, 4}};  // corner i: its two midpoints (toward i+1, toward i-1)
  for (int i = 0; i < 3; ++i) {
    if (!(L[i] >= 0.5)) continue;
    const int n1 = (i + 1) % 3, n2 = (i + 2) % 3;
    (*v)[i] = 2 * L[i] - 1;
    (*v)[kMid[i][0]] = 2 * L[n1];
    (*v)[kMid[i][1]] = 2 * L[n2];
    if (dv) {
      (*dv)[i] = 2 * dL[i];
      (*dv)[kMid[i][0]] = 2 * dL[n1];
      (*dv)[kMid[i][1]] = 2 * dL[n2];
    }
    return;
  }
  // Centre: midpoint 3 (0-1) is opposite vertex 2, so v_3 = 1 - 2 L_2, etc.
  (*v)[3] = 1 - 2 * L[2];
  (*v)[4] = 1 - 2 * L[0];
  (*v)[5] = 1 - 2 * L[1];
  if (dv) {
    (*dv)[3] = -2 * dL[2];
    (*dv)[4] = -2 * dL[0];
    (*dv)[5] = -2 * dL[1];
  }
}

double ReleasedCorrection(const double* d, double sign, const std::array<double, 6>& v, const std::array<double, 6>& w,
                          const std::array<double, 6>* dv, const std::array<double, 6>* dw, int choice, double switch_width, double* dc) {
  // f(x) = x where sign * x > 0, else 0.
  auto f = [&](double x) { return sign * x > 0 ? x : 0.0; };
  if (choice == 0 || choice == 1) {
    const std::array<double, 6>& u = choice == 0 ? v : w;
    const std::array<double, 6>* du = choice == 0 ? dv : dw;
    double dsum = 0, fsum = 0, ddsum = 0, dfsum = 0;
    for (int k = 0; k < 6; ++k) {
      dsum += u[k] * d[k];
      fsum += u[k] * f(d[k]);
      if (dc) ddsum += (*du)[k] * d[k], dfsum += (*du)[k] * f(d[k]);
    }
    const bool on = sign * dsum > 0;
    if (dc) *dc = (on ? ddsum : 0.0) - dfsum;
    return (on ? dsum : 0.0) - fsum;
  }
  // choice 2: sigma from the hats, the values from the six-node weights.
  double a = 0, b = 0, dq = 0, fq = 0, da = 0, db = 0, ddq = 0, dfq = 0;
  for (int k = 0; k < 6; ++k) {
    a += v[k] * d[k];
    b += v[k] * std::abs(d[k]);
    dq += w[k] * d[k];
    fq += w[k] * f(d[k]);
    if (dc) {
      da += (*dv)[k] * d[k], db += (*dv)[k] * std::abs(d[k]);
      ddq += (*dw)[k] * d[k], dfq += (*dw)[k] * f(d[k]);
    }
  }
  // Where the hats see no gap (b = 0: the counting nodes' gaps are all 0) the six decide:
  // the tracking branch if none of them is held-side (then C = 0), else the held one.
  double sigma = 1, dsigma = 0;
  for (int k = 0; k < 6; ++k)
    if (sign * d[k] < 0) sigma = 0;
  if (b > 0) {
    if (switch_width <= 0) {
      sigma = sign * a > 0 ? 1.0 : 0.0;
    } else {
      const double x = 0.5 + sign * a / (2 * switch_width * b);
      sigma = std::clamp(x, 0.0, 1.0);
      if (dc && x > 0 && x < 1) dsigma = sign / (2 * switch_width) * (da * b - a * db) / (b * b);
    }
  }
  if (dc) *dc = dsigma * dq + sigma * ddq - dfq;
  return sigma * dq - fq;
}

ReleasedBranches FitReleasedBranches(const ReleasedBranchesInput& in, const EdgeModelOptions& options, int threads) {
  std::string why;
  if (!options.Check(&why)) throw std::invalid_argument(why);
  if (!in.layout || !in.sc || !in.converged || !in.released || !in.edge || !in.sg || !in.inside || in.num_temperatures < 1 ||
      in.num_points < 1 || in.num_actuators < 1 || static_cast<int>(in.layout->points.size()) != in.num_points ||
      in.edge->kappa.size() != static_cast<size_t>(in.num_actuators) ||
      in.edge->step_m.size() != static_cast<size_t>(in.num_points) * in.num_actuators)
    throw std::invalid_argument("FitReleasedBranches: incomplete or inconsistent input");
  if (threads < 1) throw std::invalid_argument("FitReleasedBranches: threads must be >= 1");
  const auto t0 = std::chrono::steady_clock::now();
  const mesh::Layout& L = *in.layout;
  const int nt = in.num_temperatures, np = in.num_points, na = in.num_actuators, ntri = static_cast<int>(L.triangles.size());
  ReleasedBranches rb;
  if (options.released_radius_edges == 0 || ntri == 0) return rb;
  rb.tri_begin.assign(ntri + 1, 0);
  auto is_rel = [&](int t, int p, int a) {
    const std::vector<int>& r = in.released(t, p);
    return std::binary_search(r.begin(), r.end(), a);
  };
  // The entries whose gap is wanted: (actuator, knot, point) of every node of a triangle
  // whose converged entries at that knot disagree on the actuator's released status.
  struct Want {
    int a, t, p;
    double gap = 0;
    bool operator<(const Want& o) const { return std::tie(a, t, p) < std::tie(o.a, o.t, o.p); }
  };
  std::vector<Want> want;
  std::vector<int> cand;
  for (int tri = 0; tri < ntri; ++tri)
    for (int t = 0; t < nt; ++t) {
      cand.clear();
      for (int k = 0; k < 6; ++k)
        if (in.converged(t, L.triangles[tri][k]))
          for (int a : in.released(t, L.triangles[tri][k])) cand.push_back(a);
      std::sort(cand.begin(), cand.end());
      cand.erase(std::unique(cand.begin(), cand.end()), cand.end());
      for (int a : cand) {
        int n_rel = 0, n_conv = 0;
        for (int k = 0; k < 6; ++k)
          if (in.converged(t, L.triangles[tri][k])) ++n_conv, n_rel += is_rel(t, L.triangles[tri][k], a);
        if (n_rel == 0 || n_rel == n_conv) continue;
        for (int k = 0; k < 6; ++k)
          if (in.converged(t, L.triangles[tri][k])) want.push_back({a, t, L.triangles[tri][k]});
      }
    }
  std::sort(want.begin(), want.end());
  want.erase(std::unique(want.begin(), want.end(), [](const Want& x, const Want& y) { return !(x < y) && !(y < x); }), want.end());
  // Mean vertex edge (angle), the fit radius and each point's neighbours within it.
  double sum_edge = 0;
  for (int tri = 0; tri < ntri; ++tri)
    for (int k = 0; k < 3; ++k) sum_edge += Angle(L.NodeDirection(tri, k), L.NodeDirection(tri, (k + 1) % 3));
  const double h = sum_edge / (3.0 * ntri), cos_r = std::cos(options.released_radius_edges * h);
  std::vector<std::vector<int>> near(np);
  {
    std::vector<int> need(np, 0);
    for (const Want& w : want) need[w.p] = 1;
    for (int p = 0; p < np; ++p) {
      if (!need[p]) continue;
      const Eigen::Vector3d& d = L.points[p].direction;
      for (int q = 0; q < np; ++q)
        if (q != p && L.points[q].direction.dot(d) >= cos_r) near[p].push_back(q);
    }
  }
  // The smooth residual of the edge model at entry (t, q) for actuator a.
  auto residual = [&](int t, int q, int a) {
    const size_t qa = static_cast<size_t>(q) * na + a;
    return in.sc(t, q, a) - in.edge->kappa[a] * in.sg[qa] - (in.inside[qa] ? static_cast<double>(in.edge->step_m[qa]) : 0.0);
  };
  // The other branch's S_C at entry (t, p) for actuator a; NaN if too few points.
  auto other_branch = [&](int t, int p, int a, bool want_released) {
    const Eigen::Vector3d& d = L.points[p].direction;
    const Eigen::Vector3d e1 = d.unitOrthogonal(), e2 = d.cross(e1);
    thread_local std::vector<std::array<double, 3>> pts;
    pts.clear();
    for (int q : near[p]) {
      if (!in.converged(t, q) || is_rel(t, q, a) != want_released) continue;
      const Eigen::Vector3d& dq = L.points[q].direction;
      pts.push_back({dq.dot(e1) / h, dq.dot(e2) / h, residual(t, q, a)});
    }
    const double r0 = LocalFitAtOrigin(pts, options.released_min_points);
    if (!std::isfinite(r0)) return r0;
    const size_t pa = static_cast<size_t>(p) * na + a;
    return r0 + in.edge->kappa[a] * in.sg[pa] + (in.inside[pa] ? static_cast<double>(in.edge->step_m[pa]) : 0.0);
  };
  // Raw gaps d = tr - li (NaN: none), on the workers.
  std::vector<double> raw(want.size(), std::numeric_limits<double>::quiet_NaN());
  auto work = [&](int worker) {
    for (size_t i = worker; i < want.size(); i += threads) {
      const Want& w = want[i];
      const bool rel = is_rel(w.t, w.p, w.a);
      const double own = in.sc(w.t, w.p, w.a), oth = other_branch(w.t, w.p, w.a, !rel);
      if (std::isfinite(oth)) raw[i] = rel ? oth - own : own - oth;
    }
  };
  std::vector<std::thread> pool;
  for (int w = 1; w < threads; ++w) pool.emplace_back(work, w);
  work(0);
  for (auto& t : pool) t.join();
  // The sign per actuator: the median of li - tr = -d over its released entries.
  std::vector<double> sign(na, 1.0);
  {
    std::vector<double> v;
    for (size_t i = 0; i < want.size();) {
      const int a = want[i].a;
      v.clear();
      for (; i < want.size() && want[i].a == a; ++i)
        if (std::isfinite(raw[i]) && is_rel(want[i].t, want[i].p, a)) v.push_back(-raw[i]);
      if (!v.empty()) {
        std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
        sign[a] = v[v.size() / 2] >= 0 ? 1.0 : -1.0;
      }
    }
  }
  // Each entry's own branch must be the chosen one: sign * d <= 0 where held, >= 0 where tracking.
  for (size_t i = 0; i < want.size(); ++i) {
    Want& w = want[i];
    ++rb.wanted;
    if (!std::isfinite(raw[i])) continue;
    ++rb.fitted;
    const bool rel = is_rel(w.t, w.p, w.a);
    const double sd = sign[w.a] * raw[i];
    if ((rel && sd > 0) || (!rel && sd < 0)) {
      ++rb.zeroed;
      continue;
    }
    w.gap = raw[i];
  }
  // The records: per triangle, the actuators with a nonzero gap at one of its nodes.
  auto gap_of = [&](int a, int t, int p) {
    const auto it = std::lower_bound(want.begin(), want.end(), Want{a, t, p});
    return it != want.end() && it->a == a && it->t == t && it->p == p ? it->gap : 0.0;
  };
  std::vector<std::vector<int>> point_acts(np);
  for (const Want& w : want)
    if (w.gap != 0) point_acts[w.p].push_back(w.a);
  for (auto& v : point_acts) {
    std::sort(v.begin(), v.end());
    v.erase(std::unique(v.begin(), v.end()), v.end());
  }
  for (int tri = 0; tri < ntri; ++tri) {
    rb.tri_begin[tri] = rb.records();
    cand.clear();
    for (int k = 0; k < 6; ++k) cand.insert(cand.end(), point_acts[L.triangles[tri][k]].begin(), point_acts[L.triangles[tri][k]].end());
    std::sort(cand.begin(), cand.end());
    cand.erase(std::unique(cand.begin(), cand.end()), cand.end());
    for (int a : cand) {
      rb.actuator.push_back(a);
      rb.sign.push_back(sign[a]);
      for (int t = 0; t < nt; ++t)
        for (int k = 0; k < 6; ++k) rb.gap_m.push_back(gap_of(a, t, L.triangles[tri][k]));
    }
  }
  rb.tri_begin[ntri] = rb.records();
  rb.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return rb;
}

}  // namespace fastcal::interp
