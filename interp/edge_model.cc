#include "interp/edge_model.h"

#include <Eigen/Geometry>
#include <Eigen/QR>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <thread>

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
  return true;
}

std::string EdgeModelSummary::BriefReport() const {
  return fmt::format(
      "edge model: {} of {} actuators fitted ({} rejected) at temperature index {}; gain - 1 in [{:.3f}, {:.3f}], median {:.3f}; "
      "|step| median {:.3f} mm, max {:.3f} mm; step band +-{:.2f} deg; {:.2f} s",
      fitted, actuators, rejected, t_index, kappa_min, kappa_max, kappa_median, 1e3 * step_abs_median_m, 1e3 * step_abs_max_m,
      band_halfwidth_deg, time_s);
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
  m.band_cos_low = std::cos(std::min(kPi, theta_rim + band));
  m.band_cos_high = std::cos(std::max(0.0, theta_rim - band));
  const double fit_w = options.fit_halfwidth_edges * h, store_w = 2 * band + 1e-6;
  const int n_sectors = std::max(1, static_cast<int>(std::ceil(2 * kPi * sin_rim / (options.sector_arc_edges * h))));
  const double dphi = 2 * kPi / n_sectors;

  std::vector<int> fitted(threads, 0), rejected(threads, 0);
  std::vector<std::vector<double>> steps_abs(threads);
  auto work = [&](int worker) {
    std::vector<std::vector<int>> rows(n_sectors);
    std::vector<double> u(np), phi(np);
    for (int a = worker; a < na; a += threads) {
      const Eigen::Vector3d n = in.node_dirs->row(a).transpose();
      const Eigen::Vector3d e1 = n.unitOrthogonal(), e2 = n.cross(e1);
      for (auto& r : rows) r.clear();
      for (int p = 0; p < np; ++p) {
        const Eigen::Vector3d& d = L.points[p].direction;
        u[p] = std::acos(std::clamp(n.dot(d), -1.0, 1.0)) - theta_rim;
        if (std::abs(u[p]) > store_w) continue;
        phi[p] = std::atan2(d.dot(e2), d.dot(e1));
        if (std::abs(u[p]) > fit_w || in.excluded(p, a)) continue;
        const int s = std::min(n_sectors - 1, static_cast<int>((phi[p] + kPi) / dphi));
        rows[s].push_back(p);
      }
      // Per sector: project the data r = S_C and the gain column g = H S_G onto the
      // complement of the sector's own columns (quadratic in u, v and the step H).
      double num = 0, den = 0;
      struct Fit {
        double phi_c;
        Eigen::VectorXd xr, xg;
      };
      std::vector<Fit> fits;
      for (int s = 0; s < n_sectors; ++s) {
        const std::vector<int>& rs = rows[s];
        if (static_cast<int>(rs.size()) < options.min_sector_points) continue;
        int n_in = 0;
        for (int p : rs) n_in += in.inside[static_cast<size_t>(p) * na + a] != 0;
        if (n_in < options.min_side_points || static_cast<int>(rs.size()) - n_in < options.min_side_points) continue;
        const double phi_c = -kPi + (s + 0.5) * dphi;
        Eigen::MatrixXd A(rs.size(), 7);
        Eigen::VectorXd r(rs.size()), g(rs.size());
        for (size_t i = 0; i < rs.size(); ++i) {
          const int p = rs[i];
          const double uu = u[p] / h, vv = WrapPi(phi[p] - phi_c) * sin_rim / h;
          const double H = in.inside[static_cast<size_t>(p) * na + a] != 0 ? 1.0 : 0.0;
          A.row(i) << 1, uu, vv, uu * uu, uu * vv, vv * vv, H;
          r[i] = in.sc(p)[a];
          g[i] = H * in.sg[static_cast<size_t>(p) * na + a];
        }
        const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(A);
        if (qr.rank() < 7) continue;
        Fit f{phi_c, qr.solve(r), qr.solve(g)};
        const Eigen::VectorXd rp = r - A * f.xr, gp = g - A * f.xg;
        num += rp.dot(gp);
        den += gp.dot(gp);
        fits.push_back(std::move(f));
      }
      // den is the gain column's squared norm left after the sector columns: it must
      // not be round-off (the kink has to be seen on both sides).
      if (fits.empty() || !(den > 1e-14)) continue;
      const double kappa = num / den;
      if (!(std::abs(kappa) <= options.max_abs_kappa)) {
        ++rejected[worker];
        continue;
      }
      std::vector<Sector> sectors;
      for (const Fit& f : fits) {
        sectors.push_back({f.phi_c, f.xr[6] - kappa * f.xg[6]});
        steps_abs[worker].push_back(std::abs(sectors.back().step_m));
      }
      m.kappa[a] = kappa;
      for (int p = 0; p < np; ++p)
        if (std::abs(u[p]) <= store_w) m.step_m[static_cast<size_t>(p) * na + a] = static_cast<float>(StepAt(sectors, phi[p]));
      ++fitted[worker];
    }
  };
  std::vector<std::thread> pool;
  for (int w = 1; w < threads; ++w) pool.emplace_back(work, w);
  work(0);
  for (auto& t : pool) t.join();

  EdgeModelSummary& sum = m.summary;
  sum.actuators = na;
  sum.t_index = in.t_index;
  sum.band_halfwidth_deg = band * 180 / kPi;
  std::vector<double> ks, sa;
  for (int w = 0; w < threads; ++w) {
    sum.fitted += fitted[w];
    sum.rejected += rejected[w];
    sa.insert(sa.end(), steps_abs[w].begin(), steps_abs[w].end());
  }
  for (int a = 0; a < na; ++a)
    if (m.kappa[a] != 0) ks.push_back(m.kappa[a]);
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
  if (!sa.empty()) {
    sum.step_abs_median_m = median(sa);
    sum.step_abs_max_m = *std::max_element(sa.begin(), sa.end());
  }
  sum.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return m;
}

}  // namespace fastcal::interp
