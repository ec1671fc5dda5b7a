// The edge-model query method (interp/edge_model.h): exactness at the standard
// paraboloids, continuity across triangle edges, refusals and flags as the other
// methods, and, on strokes made from a known edge model (gain, step, smooth rest), the
// recovered gains and the error against that closed form.
#include "interp/edge_model.h"
#include "interp/interpolator.h"

#include "database/database.h"
#include "geometry/paraboloid.h"
#include "tests/interp_query_checks.h"
#include "tests/synthetic_database.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <random>

namespace fastcal::interp {
namespace {

namespace fs = std::filesystem;

TEST(InterpEdgeModel, ReturnsTheStoredStrokesAtEveryStandardParaboloid) {
  const SyntheticDb s = MakeSynthetic("em_exact");
  const auto ip = Interpolator::Open(s.path);
  const double worst = LargestErrorAtStandardParaboloids(*ip, s, Method::kEdgeModel);
  EXPECT_LE(worst, 1e-12);
  EXPECT_GT(ip->edge_model().summary.fitted, 0);
  std::printf("%zu entries: largest |query - stored| %.3g m; %s\n", s.entries.size(), worst,
              ip->edge_model().summary.BriefReport().c_str());
  fs::remove(s.path);
}

TEST(InterpEdgeModel, IsContinuousAcrossTriangleEdges) {
  const SyntheticDb s = MakeSynthetic("em_cont");
  const auto ip = Interpolator::Open(s.path);
  const EdgeJump jump = LargestJumpAcrossSharedEdges(*ip, s.header.layout, 13.0, Method::kEdgeModel);
  EXPECT_GT(jump.edge_points, 50);
  EXPECT_LE(jump.largest_m, 1e-7);  // as the improved method's test: a jump of the interpolant would be ~1e-4 here
  std::printf("%d points on shared edges: largest difference across the edge %.3g m\n", jump.edge_points, jump.largest_m);
  fs::remove(s.path);
}

TEST(InterpEdgeModel, RefusesAndFlagsAsTheOtherMethods) {
  const SyntheticDb s = MakeSynthetic("em_refuse", 1, 0);
  const auto ip = Interpolator::Open(s.path);
  const Method m = Method::kEdgeModel;
  EXPECT_EQ(ip->Query(30.0, 41.0, 10.0, m).status, QueryStatus::kOutsideCap);
  EXPECT_EQ(ip->Query(200.0, 30.0, 10.0, m).status, QueryStatus::kOutsideLayout);
  EXPECT_EQ(ip->Query(30.0, 15.0, 31.0, m).status, QueryStatus::kTemperatureOutOfRange);
  EXPECT_EQ(ip->Query(NAN, 15.0, 10.0, m).status, QueryStatus::kInvalidInput);
  EXPECT_EQ(ip->Query(30.0, 15.0, 20.0, m).status, QueryStatus::kFailedEntries);
  fs::remove(s.path);
  const SyntheticDb ok = MakeSynthetic("em_released");
  const auto ip2 = Interpolator::Open(ok.path);
  const QueryResult q = ip2->QueryAxis(ok.header.layout.points[1].direction, 20.0, m);
  EXPECT_TRUE(q.ok());
  EXPECT_TRUE(q.any_released);
  fs::remove(ok.path);
}

TEST(InterpEdgeModel, MethodNamesRoundTrip) {
  for (const Method m : {Method::kInitial, Method::kImproved, Method::kEdgeModel}) {
    Method back = Method::kInitial;
    ASSERT_TRUE(ParseMethod(MethodName(m), &back));
    EXPECT_EQ(back, m);
  }
  Method x = Method::kImproved;
  EXPECT_FALSE(ParseMethod("edge", &x));
  EXPECT_EQ(x, Method::kImproved);
}

TEST(InterpEdgeModel, OptionsAreChecked) {
  EdgeModelOptions o;
  std::string why;
  EXPECT_TRUE(o.Check(&why));
  o.min_sector_points = 5;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("min_sector_points"), std::string::npos) << why;
  OpenOptions oo;
  oo.edge_model.fit_halfwidth_edges = -1;
  EXPECT_FALSE(oo.Check(&why));
  EXPECT_NE(why.find("fit_halfwidth_edges"), std::string::npos) << why;
}

// Strokes made from the model itself: S = S0 + (1 + kappa_a) S_G(P) + H_a(P) s_a(P) +
// q_a(P) with a smooth rest q_a (a quadratic in the apex direction) and a step that
// varies along the edge (affine in P). The fit must find the gains, and the edge-model
// method must interpolate far better than the improved one, which sees the kink and step.
TEST(InterpEdgeModel, RecoversAKnownEdgeModel) {
  SyntheticDb s = MakeSynthetic("em_model");
  database::DatabaseHeader& h = s.header;
  h.layout = mesh::SmallLayout(30.0, 15.0, 12.4, 5);
  h.layout_sha256 = database::LayoutHash(h.layout, h.temperatures_c);
  const int na = 2226, np = static_cast<int>(h.layout.points.size());
  geometry::ParaboloidParams pp;
  std::vector<Eigen::Vector3d> base(na);
  for (int a = 0; a < na; ++a)
    base[a] = Eigen::Vector3d(h.node_positions_m[3 * a], h.node_positions_m[3 * a + 1], h.node_positions_m[3 * a + 2]);
  std::vector<double> kappa(na), s0(na), s1(na);
  for (int a = 0; a < na; ++a) {
    kappa[a] = 0.02 + 0.5 * (0.5 + 0.5 * std::sin(0.7 * a));  // 0.02 .. 0.52
    s0[a] = -1e-3 * (1 + std::cos(0.3 * a));                  // -2 .. 0 mm
    s1[a] = 2e-3 * std::sin(1.3 * a);
  }
  auto truth = [&](const Eigen::Vector3d& axis, double t_c, Eigen::VectorXd* out) {
    const geometry::Paraboloid para(pp, axis);
    std::vector<double> sg(na);
    geometry::GeometricStrokes(para, base, sg.data());
    out->resize(na);
    for (int a = 0; a < na; ++a) {
      const bool in = para.InAperture(base[a]);
      (*out)[a] = h.s0_m[a] + (1 + kappa[a]) * sg[a] + (in ? s0[a] + s1[a] * axis.x() : 0.0) +
                  1e-3 * (std::sin(0.01 * a) * axis.x() + 3 * axis.y() * axis.y() + 0.1 * t_c * axis.z());
    }
  };
  s.entries.clear();
  for (int t = 0; t < 4; ++t)
    for (int p = 0; p < np; ++p) {
      database::EntryRecord e;
      e.t_index = t, e.p_index = p, e.status = database::EntryStatus::kConverged;
      e.actuator_status.assign(na, 0);
      Eigen::VectorXd v;
      truth(h.layout.points[p].direction, h.temperatures_c[t], &v);
      e.strokes_m.assign(v.data(), v.data() + na);
      s.entries.push_back(e);
    }
  database::WriteDatabase(s.path, h, s.entries);
  const auto ip = Interpolator::Open(s.path);
  const EdgeModel& em = ip->edge_model();
  std::printf("%s\n", em.summary.BriefReport().c_str());
  // Gains: every fitted actuator within 2 % (relative to k) of its true gain.
  int fitted = 0;
  double worst_gain = 0;
  for (int a = 0; a < na; ++a)
    if (em.kappa[a] != 0) {
      ++fitted;
      worst_gain = std::max(worst_gain, std::abs(em.kappa[a] - kappa[a]) / (1 + kappa[a]));
    }
  EXPECT_GT(fitted, 300);
  EXPECT_LE(worst_gain, 0.02);
  // Errors at random apexes in the inner rings (where the fit sees both sides).
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> daz(-6, 6), dzen(-6, 6), dt(0, 30);
  double ss_imp = 0, ss_edge = 0, max_edge = 0;
  int n = 0;
  for (int k = 0; k < 200; ++k) {
    const Eigen::Vector3d axis = geometry::AxisFromPointing(30 + daz(rng) / std::sin(15 * M_PI / 180), 15 + dzen(rng));
    const double t_c = dt(rng);
    const QueryResult ri = ip->QueryAxis(axis, t_c, Method::kImproved), re = ip->QueryAxis(axis, t_c, Method::kEdgeModel);
    if (!ri.ok() || !re.ok()) continue;
    Eigen::VectorXd v;
    truth(axis, t_c, &v);
    ss_imp += (ri.strokes_m - v).squaredNorm();
    ss_edge += (re.strokes_m - v).squaredNorm();
    max_edge = std::max(max_edge, (re.strokes_m - v).lpNorm<Eigen::Infinity>());
    n += na;
  }
  ASSERT_GT(n, 100 * na);
  const double rms_imp = std::sqrt(ss_imp / n), rms_edge = std::sqrt(ss_edge / n);
  std::printf("RMS vs the closed form: improved %.4g mm, edge model %.4g mm (largest %.4g mm)\n", 1e3 * rms_imp, 1e3 * rms_edge,
              1e3 * max_edge);
  EXPECT_LE(rms_edge, 0.1 * rms_imp);
  fs::remove(s.path);
}

}  // namespace
}  // namespace fastcal::interp
