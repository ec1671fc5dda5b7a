// The coupling through the net of the edge-model method (interp/edge_model.h
// EdgeModelOptions::coupling_radius_spacings): on strokes made from a known model in
// which each actuator also responds, with a ratio r_ab, to the edge jump of two nearby
// nodes b (their kink and step where the aperture edge passes them), the fitted ratios,
// exactness at every standard paraboloid, continuity across triangle edges, the rate
// against finite differences, and the error against the closed form with and without
// the coupling.
#include "interp/edge_model.h"
#include "interp/interpolator.h"

#include "database/database.h"
#include "geometry/paraboloid.h"
#include "tests/interp_query_checks.h"
#include "tests/synthetic_database.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <random>
#include <vector>

namespace fastcal::interp {
namespace {

namespace fs = std::filesystem;

struct CoupledDb {
  SyntheticDb s;
  // Per actuator a: the two sources b it responds to and the ratios r_ab.
  std::vector<std::array<int, 2>> source;
  std::vector<std::array<double, 2>> ratio;
  std::function<void(const Eigen::Vector3d&, double, Eigen::VectorXd*)> truth;
};

// S_a = S0 + (1 + kappa_a) S_G,a + H_a s_a + sum_b r_ab H_b ((1 + kappa_b) g_b + s_b) + q_a,
// g_b the geometric stroke continued across the rim, s the affine steps and q the smooth
// rest of InterpEdgeModel.RecoversAKnownEdgeModel; the base nodes are the FAST model's
// (a net of ~11 m spacing, so that neighbouring nodes' edges are about one layout edge
// apart, as on the real reflector) and the sources b are a's two nearest nodes (within
// the fit's default radius, 1.5 median nearest-node distances, or not coupled).
CoupledDb MakeCoupledDb(const std::string& name) {
  CoupledDb c;
  c.s = MakeSynthetic(name);
  database::DatabaseHeader& h = c.s.header;
  h.layout = mesh::SmallLayout(30.0, 15.0, 12.4, 5);
  h.layout_sha256 = database::LayoutHash(h.layout, h.temperatures_c);
  const int na = 2226, np = static_cast<int>(h.layout.points.size());
  {
    std::ifstream f(std::string(FASTCAL_SOURCE_DIR) + "/models/fast/nodes.csv");
    std::string line;
    std::getline(f, line);  // id,x,y,z
    h.node_positions_m.clear();
    while (std::getline(f, line)) {
      std::stringstream ss(line);
      std::string id, x, y, z;
      std::getline(ss, id, ','), std::getline(ss, x, ','), std::getline(ss, y, ','), std::getline(ss, z, ',');
      h.node_positions_m.insert(h.node_positions_m.end(), {std::stod(x), std::stod(y), std::stod(z)});
    }
    EXPECT_EQ(h.node_positions_m.size(), 3u * na);
  }
  std::vector<Eigen::Vector3d> base(na);
  for (int a = 0; a < na; ++a)
    base[a] = Eigen::Vector3d(h.node_positions_m[3 * a], h.node_positions_m[3 * a + 1], h.node_positions_m[3 * a + 2]);
  auto angle = [&](int a, int b) { return std::acos(std::clamp(base[a].normalized().dot(base[b].normalized()), -1.0, 1.0)); };
  std::vector<double> nn(na);
  c.source.assign(na, {-1, -1});
  c.ratio.assign(na, {0, 0});
  for (int a = 0; a < na; ++a) {
    double d1 = 1e9, d2 = 1e9;
    for (int b = 0; b < na; ++b) {
      if (b == a) continue;
      const double d = angle(a, b);
      if (d < d1) {
        d2 = d1, c.source[a][1] = c.source[a][0];
        d1 = d, c.source[a][0] = b;
      } else if (d < d2) {
        d2 = d, c.source[a][1] = b;
      }
    }
    nn[a] = d1;
    for (int j = 0; j < 2; ++j) c.ratio[a][j] = 0.1 + 0.06 * std::sin(0.9 * a + 2.0 * c.source[a][j]);  // 0.04 .. 0.16
  }
  std::vector<double> sorted = nn;
  std::nth_element(sorted.begin(), sorted.begin() + na / 2, sorted.end());
  for (int a = 0; a < na; ++a)
    for (int j = 0; j < 2; ++j)
      if (angle(a, c.source[a][j]) > 1.5 * sorted[na / 2]) c.ratio[a][j] = 0;  // beyond the fit's radius: not coupled
  std::vector<double> kappa(na), s0(na), s1(na);
  for (int a = 0; a < na; ++a) {
    kappa[a] = 0.02 + 0.5 * (0.5 + 0.5 * std::sin(0.7 * a));
    s0[a] = -1e-3 * (1 + std::cos(0.3 * a));
    s1[a] = 2e-3 * std::sin(1.3 * a);
  }
  const geometry::ParaboloidParams pp;
  c.truth = [=, src = c.source, rat = c.ratio](const Eigen::Vector3d& axis, double t_c, Eigen::VectorXd* out) {
    const geometry::Paraboloid para(pp, axis);
    const Eigen::Vector3d n = axis.normalized();
    std::vector<double> jump(na);
    std::vector<bool> in(na);
    for (int b = 0; b < na; ++b) {
      in[b] = para.InAperture(base[b]);
      const double g = -para.Deviation(base[b].normalized().dot(n));
      jump[b] = (1 + kappa[b]) * g + s0[b] + s1[b] * n.x();
    }
    out->resize(na);
    for (int a = 0; a < na; ++a) {
      double v = h.s0_m[a] + (in[a] ? jump[a] : 0.0) + 1e-3 * (std::sin(0.01 * a) * n.x() + 3 * n.y() * n.y() + 0.1 * t_c * n.z());
      for (int j = 0; j < 2; ++j)
        if (in[src[a][j]]) v += rat[a][j] * jump[src[a][j]];
      (*out)[a] = v;
    }
  };
  c.s.entries.clear();
  for (int t = 0; t < 4; ++t)
    for (int p = 0; p < np; ++p) {
      database::EntryRecord e;
      e.t_index = t, e.p_index = p, e.status = database::EntryStatus::kConverged;
      e.actuator_status.assign(na, 0);
      Eigen::VectorXd v;
      c.truth(h.layout.points[p].direction, h.temperatures_c[t], &v);
      e.strokes_m.assign(v.data(), v.data() + na);
      c.s.entries.push_back(e);
    }
  database::WriteDatabase(c.s.path, h, c.s.entries);
  return c;
}

// The RMS error against the closed form at random apexes of the inner rings.
double RmsAgainstTruth(const Interpolator& ip, const CoupledDb& c, Method m, double* largest) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> daz(-6, 6), dzen(-6, 6), dt(0, 30);
  double ss = 0;
  int n = 0;
  *largest = 0;
  for (int k = 0; k < 200; ++k) {
    const Eigen::Vector3d axis = geometry::AxisFromPointing(30 + daz(rng) / std::sin(15 * M_PI / 180), 15 + dzen(rng));
    const double t_c = dt(rng);
    const QueryResult r = ip.QueryAxis(axis, t_c, m);
    if (!r.ok()) continue;
    Eigen::VectorXd v;
    c.truth(axis, t_c, &v);
    ss += (r.strokes_m - v).squaredNorm();
    *largest = std::max(*largest, (r.strokes_m - v).lpNorm<Eigen::Infinity>());
    n += static_cast<int>(v.size());
  }
  EXPECT_GT(n, 100 * 2226);
  return std::sqrt(ss / n);
}

TEST(InterpEdgeCoupling, RecoversTheRatiosAndKeepsTheGuarantees) {
  const CoupledDb c = MakeCoupledDb("ec_model");
  const auto ip = Interpolator::Open(c.s.path);
  const EdgeModel& em = ip->edge_model();
  std::printf("%s\n", em.summary.BriefReport().c_str());
  EXPECT_GT(em.summary.coupled_actuators, 300);
  EXPECT_LE(LargestErrorAtStandardParaboloids(*ip, c.s, Method::kEdgeModel), 1e-12);
  const EdgeJump jump = LargestJumpAcrossSharedEdges(*ip, c.s.header.layout, 13.0, Method::kEdgeModel);
  EXPECT_GT(jump.edge_points, 200);
  EXPECT_LE(jump.largest_m, 1e-7);
  // The fitted ratios of the true pairs, and the largest of the pairs that are not coupled.
  const int na = ip->num_actuators();
  std::vector<double> err_true, abs_false;
  for (int b = 0; b < na; ++b)
    for (int k = em.coupling_begin[b]; k < em.coupling_begin[b + 1]; ++k) {
      const int a = em.coupled[k];
      double want = 0;
      for (int j = 0; j < 2; ++j)
        if (c.source[a][j] == b) want = c.ratio[a][j];
      (want != 0 ? err_true : abs_false).push_back(want != 0 ? std::abs(em.coupling[k] - want) : std::abs(em.coupling[k]));
    }
  ASSERT_GT(err_true.size(), 300u);
  ASSERT_GT(abs_false.size(), 300u);
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  const double med_true = median(err_true), med_false = median(abs_false);
  std::printf("%zu true pairs fitted: median |r - r_true| %.4g; %zu other pairs: median |r| %.4g\n", err_true.size(), med_true,
              abs_false.size(), med_false);
  EXPECT_LE(med_true, 0.01);   // the true ratios are 0.04 .. 0.16
  EXPECT_LE(med_false, 0.01);
  // Against the closed form: the coupling removes most of what the edge model without it leaves.
  OpenOptions off;
  off.edge_model.coupling_radius_spacings = 0;
  const auto ip0 = Interpolator::Open(c.s.path, off);
  EXPECT_EQ(ip0->edge_model().summary.couplings, 0);
  double max_imp = 0, max_off = 0, max_on = 0;
  const double rms_imp = RmsAgainstTruth(*ip, c, Method::kImproved, &max_imp);
  const double rms_off = RmsAgainstTruth(*ip0, c, Method::kEdgeModel, &max_off);
  const double rms_on = RmsAgainstTruth(*ip, c, Method::kEdgeModel, &max_on);
  std::printf("RMS vs the closed form: improved %.4g mm (largest %.4g), edge model without coupling %.4g mm (%.4g), with %.4g mm (%.4g)\n",
              1e3 * rms_imp, 1e3 * max_imp, 1e3 * rms_off, 1e3 * max_off, 1e3 * rms_on, 1e3 * max_on);
  EXPECT_LE(rms_on, 0.5 * rms_off);
  fs::remove(c.s.path);
}

TEST(InterpEdgeCoupling, RateMatchesFiniteDifferences) {
  const CoupledDb c = MakeCoupledDb("ec_rate");
  const auto ip = Interpolator::Open(c.s.path);
  const EdgeModel& em = ip->edge_model();
  std::vector<int> coupled;
  for (int k = 0; k < static_cast<int>(em.coupled.size()); ++k) coupled.push_back(em.coupled[k]);
  std::sort(coupled.begin(), coupled.end());
  coupled.erase(std::unique(coupled.begin(), coupled.end()), coupled.end());
  ASSERT_GT(coupled.size(), 300u);
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> daz(-5, 5), dzen(-5, 5);
  QueryResult r, rp, rm, q;
  Eigen::VectorXd rate, tmp;
  int checked = 0, mismatched = 0;
  for (int k = 0; k < 60; ++k) {
    const Eigen::Vector3d axis = geometry::AxisFromPointing(30 + daz(rng) / std::sin(15 * M_PI / 180), 15 + dzen(rng));
    const Eigen::Vector3d dp = 1e-3 * axis.unitOrthogonal();
    // A step of 2e-5 rad: the strokes carry float(kappa S_G) (up to ~0.3 m, an ulp of
    // 3e-8 m), whose rounding is ~1.5e-6 m/s in the difference below; the coupling's
    // own part of the rate is ~1e-4 m/s, far above it.
    const double e = 0.02;
    ip->QueryRateInto(axis, dp, 12.0, 0.01, Method::kEdgeModel, &r, &rate);
    ip->QueryRateInto(axis + e * dp, dp, 12.0 + e * 0.01, 0.01, Method::kEdgeModel, &rp, &tmp);
    ip->QueryRateInto(axis - e * dp, dp, 12.0 - e * 0.01, 0.01, Method::kEdgeModel, &rm, &tmp);
    if (!r.ok() || !rp.ok() || !rm.ok() || rp.triangle != r.triangle || rm.triangle != r.triangle) continue;
    ip->QueryAxisInto(axis, 12.0, Method::kEdgeModel, &q);
    for (int a : coupled) {
      EXPECT_EQ(q.strokes_m[a], r.strokes_m[a]);
      const double fd = (rp.strokes_m[a] - rm.strokes_m[a]) / (2 * e);
      // An edge passing a node (its own or a source's) between the probes spoils the difference; rare.
      if (std::abs(fd - rate[a]) > 2e-6 + 1e-4 * std::abs(fd)) ++mismatched;
      ++checked;
    }
  }
  EXPECT_GT(checked, 300 * 30);
  EXPECT_LE(mismatched, checked / 100) << checked << " rates checked";
  fs::remove(c.s.path);
}

}  // namespace
}  // namespace fastcal::interp
