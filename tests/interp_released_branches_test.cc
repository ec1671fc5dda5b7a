// The released-node branches of the edge-model method (interp/edge_model.h
// ReleasedBranches): the piecewise-linear hat weights, the correction's closed-form
// properties, and on a database whose strokes are the maximum of two smooth branches
// (a node held at its limit where the held stroke is the larger): exactness at every
// standard paraboloid, continuity across triangle edges, triangles whose entries agree
// untouched, and the error against the closed form far below the improved method's.
#include "interp/edge_model.h"
#include "interp/interpolator.h"
#include "interp/shape_functions.h"

#include "database/database.h"
#include "geometry/paraboloid.h"
#include "tests/interp_query_checks.h"
#include "tests/synthetic_database.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <functional>
#include <random>
#include <utility>
#include <vector>

namespace fastcal::interp {
namespace {

namespace fs = std::filesystem;

Eigen::Vector3d RandomL(std::mt19937* rng) {
  std::uniform_real_distribution<double> u(0, 1);
  double a = u(*rng), b = u(*rng);
  if (a + b > 1) a = 1 - a, b = 1 - b;
  return Eigen::Vector3d(a, b, 1 - a - b);
}

TEST(InterpReleasedBranches, PiecewiseLinearWeightsAreHats) {
  const Eigen::Vector3d nodes[6] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {0.5, 0.5, 0}, {0, 0.5, 0.5}, {0.5, 0, 0.5}};
  std::array<double, 6> v, dv;
  for (int k = 0; k < 6; ++k) {
    PiecewiseLinearWeights(nodes[k], Eigen::Vector3d::Zero(), &v, nullptr);
    for (int j = 0; j < 6; ++j) EXPECT_EQ(v[j], j == k ? 1.0 : 0.0) << "node " << k << " weight " << j;
  }
  std::mt19937 rng(5);
  for (int rep = 0; rep < 500; ++rep) {
    const Eigen::Vector3d L = RandomL(&rng);
    const Eigen::Vector3d dL = Eigen::Vector3d(0.3, -0.1, -0.2);  // sums to 0, as the area coordinates' rates
    PiecewiseLinearWeights(L, dL, &v, &dv);
    double sum = 0;
    for (double x : v) {
      EXPECT_GE(x, -1e-15);
      sum += x;
    }
    EXPECT_NEAR(sum, 1.0, 1e-14);
    // Rates against central differences (away from the sub-triangles' borders).
    bool near_border = std::abs(L[0] - 0.5) < 1e-5 || std::abs(L[1] - 0.5) < 1e-5 || std::abs(L[2] - 0.5) < 1e-5;
    if (near_border) continue;
    std::array<double, 6> vp, vm;
    const double e = 1e-7;
    PiecewiseLinearWeights(L + e * dL, dL, &vp, nullptr);
    PiecewiseLinearWeights(L - e * dL, dL, &vm, nullptr);
    for (int k = 0; k < 6; ++k) EXPECT_NEAR(dv[k], (vp[k] - vm[k]) / (2 * e), 1e-7);
  }
  // On the edge L3 = 0 only the nodes of that edge (0, 1 and midpoint 3) count.
  for (double t : {0.1, 0.3, 0.5, 0.7, 0.9}) {
    PiecewiseLinearWeights(Eigen::Vector3d(t, 1 - t, 0), Eigen::Vector3d::Zero(), &v, nullptr);
    EXPECT_EQ(v[2], 0.0);
    EXPECT_EQ(v[4], 0.0);
    EXPECT_EQ(v[5], 0.0);
  }
}

TEST(InterpReleasedBranches, CorrectionVanishesAtNodesAndWhereTheGapsAgree) {
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> g(-1e-2, 1e-2);
  const Eigen::Vector3d nodes[6] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {0.5, 0.5, 0}, {0, 0.5, 0.5}, {0.5, 0, 0.5}};
  std::array<double, 6> v;
  struct Choice {
    int choice;
    double width;
  };
  for (const Choice c : {Choice{0, 0.0}, Choice{2, 0.25}, Choice{2, 0.0}, Choice{2, 1.0}})
    for (double sign : {1.0, -1.0})
      for (int rep = 0; rep < 200; ++rep) {
        double d[6], same[6];
        for (int k = 0; k < 6; ++k) d[k] = g(rng), same[k] = std::abs(d[k]) * (rep % 2 ? 1 : -1);
        for (int k = 0; k < 6; ++k) {
          PiecewiseLinearWeights(nodes[k], Eigen::Vector3d::Zero(), &v, nullptr);
          const std::array<double, 6> w = QuadraticShapeFunctions(nodes[k]);
          EXPECT_EQ(ReleasedCorrection(d, sign, v, w, nullptr, nullptr, c.choice, c.width, nullptr), 0.0) << c.choice << " node " << k;
        }
        const Eigen::Vector3d L = RandomL(&rng);
        PiecewiseLinearWeights(L, Eigen::Vector3d::Zero(), &v, nullptr);
        const std::array<double, 6> w = QuadraticShapeFunctions(L);
        EXPECT_NEAR(ReleasedCorrection(same, sign, v, w, nullptr, nullptr, c.choice, c.width, nullptr), 0.0, 1e-17) << c.choice;
        // A gap linear in L: C + sum u f(d_k) is f(d(L)) exactly (closed form), u the
        // weights that carry the values (hats for choice 0, six-node ones for choice 2),
        // for choice 2 with a hard switch.
        if (c.choice == 2 && c.width > 0) continue;
        const Eigen::Vector3d cc(g(rng), g(rng), g(rng));
        double lin[6];
        for (int k = 0; k < 6; ++k) lin[k] = cc.dot(nodes[k]);
        const std::array<double, 6>& u = c.choice == 0 ? v : w;
        double fsum = 0;
        for (int k = 0; k < 6; ++k) fsum += u[k] * (sign * lin[k] > 0 ? lin[k] : 0.0);
        const double dl = cc.dot(L);
        EXPECT_NEAR(ReleasedCorrection(lin, sign, v, w, nullptr, nullptr, c.choice, c.width, nullptr) + fsum, sign * dl > 0 ? dl : 0.0,
                    1e-17);
      }
}

// Strokes S = S0 + S_G(P) + li_a(P) + max(d_a(P), 0) for 40 actuators whose gap d_a (the
// tracking stroke minus the held one, linear in the apex direction) changes sign inside
// the patch; their entries are released (held at the minimum tension) where d_a < 0.
struct BranchDb {
  SyntheticDb s;
  std::vector<int> branched;
  std::function<void(const Eigen::Vector3d&, double, Eigen::VectorXd*)> truth;
};

BranchDb MakeBranchDb(const std::string& name) {
  BranchDb b;
  b.s = MakeSynthetic(name);
  database::DatabaseHeader& h = b.s.header;
  h.layout = mesh::SmallLayout(30.0, 15.0, 12.4, 4);
  h.layout_sha256 = database::LayoutHash(h.layout, h.temperatures_c);
  const int na = 2226, np = static_cast<int>(h.layout.points.size());
  std::vector<Eigen::Vector3d> base(na);
  for (int a = 0; a < na; ++a)
    base[a] = Eigen::Vector3d(h.node_positions_m[3 * a], h.node_positions_m[3 * a + 1], h.node_positions_m[3 * a + 2]);
  const Eigen::Vector3d centre = geometry::AxisFromPointing(30.0, 15.0);
  std::vector<Eigen::Vector3d> grad(na, Eigen::Vector3d::Zero());
  for (int i = 0; i < 40; ++i) {
    const int a = 1000 + 17 * i;
    b.branched.push_back(a);
    const double ang = 0.7 * i;
    // A gap of 400 mm per radian of apex motion (17 mm over a mean edge), zero on a line
    // through the patch centre.
    grad[a] = 0.4 * (std::cos(ang) * centre.unitOrthogonal() + std::sin(ang) * centre.cross(centre.unitOrthogonal()));
  }
  geometry::ParaboloidParams pp;
  b.truth = [=](const Eigen::Vector3d& axis, double t_c, Eigen::VectorXd* out) {
    const geometry::Paraboloid para(pp, axis);
    std::vector<double> sg(na);
    geometry::GeometricStrokes(para, base, sg.data());
    out->resize(na);
    const Eigen::Vector3d n = axis.normalized();
    for (int a = 0; a < na; ++a) {
      const double li = 1e-3 * (std::sin(0.01 * a) * n.x() + 3 * n.y() * n.y() + 0.1 * t_c * n.z());
      const double d = grad[a].dot(n - centre) + 1e-5 * t_c;
      (*out)[a] = h.s0_m[a] + sg[a] + li + std::max(d, 0.0);
    }
  };
  b.s.entries.clear();
  for (int t = 0; t < 4; ++t)
    for (int p = 0; p < np; ++p) {
      database::EntryRecord e;
      e.t_index = t, e.p_index = p, e.status = database::EntryStatus::kConverged;
      e.actuator_status.assign(na, 0);
      const Eigen::Vector3d& dir = h.layout.points[p].direction;
      Eigen::VectorXd v;
      b.truth(dir, h.temperatures_c[t], &v);
      e.strokes_m.assign(v.data(), v.data() + na);
      for (int a : b.branched)
        if (grad[a].dot(dir - centre) + 1e-5 * h.temperatures_c[t] < 0) e.actuator_status[a] = 1;  // kMinTension: held
      b.s.entries.push_back(e);
    }
  database::WriteDatabase(b.s.path, h, b.s.entries);
  return b;
}

TEST(InterpReleasedBranches, KeepTheGuaranteesAndFollowTheBranches) {
  BranchDb b = MakeBranchDb("rb_branches");
  const auto ip = Interpolator::Open(b.s.path);
  const EdgeModelSummary& sum = ip->edge_model().summary;
  std::printf("%s\n", sum.BriefReport().c_str());
  EXPECT_GT(sum.released_records, 40);
  EXPECT_GT(sum.released_fitted, 0.9 * sum.released_wanted);
  EXPECT_LE(LargestErrorAtStandardParaboloids(*ip, b.s, Method::kEdgeModel), 1e-12);
  const EdgeJump jump = LargestJumpAcrossSharedEdges(*ip, b.s.header.layout, 13.0, Method::kEdgeModel);
  EXPECT_GT(jump.edge_points, 200);
  EXPECT_LE(jump.largest_m, 1e-7);
  // The other switches of EdgeModelOptions::released_choice, for the record.
  for (const auto& [choice, width] : std::vector<std::pair<int, double>>{{0, 0.0}, {1, 0.0}, {2, 0.0}, {2, 0.05}, {2, 0.25}}) {
    OpenOptions o;
    o.edge_model.released_choice = choice;
    o.edge_model.released_switch_width = width;
    const auto ipv = Interpolator::Open(b.s.path, o);
    std::mt19937 r2(13);
    std::uniform_real_distribution<double> da(-5, 5), dz(-5, 5), dtt(0, 30);
    double ss = 0;
    int m = 0;
    for (int k = 0; k < 300; ++k) {
      const Eigen::Vector3d axis = geometry::AxisFromPointing(30 + da(r2) / std::sin(15 * M_PI / 180), 15 + dz(r2));
      const double t_c = dtt(r2);
      const QueryResult q = ipv->QueryAxis(axis, t_c, Method::kEdgeModel);
      if (!q.ok()) continue;
      Eigen::VectorXd v;
      b.truth(axis, t_c, &v);
      for (int a : b.branched) ss += std::pow(q.strokes_m[a] - v[a], 2), ++m;
    }
    std::printf("released_choice %d, switch width %.2f: branched actuators' RMS %.4g mm\n", choice, width, 1e3 * std::sqrt(ss / m));
  }
  // Without the branches, for comparison.
  OpenOptions off;
  off.edge_model.released_radius_edges = 0;
  const auto ip0 = Interpolator::Open(b.s.path, off);
  EXPECT_EQ(ip0->edge_model().summary.released_records, 0);
  std::mt19937 rng(13);
  std::uniform_real_distribution<double> daz(-5, 5), dzen(-5, 5), dt(0, 30);
  double ss_imp = 0, ss_off = 0, ss_on = 0, max_on = 0;
  int n = 0, untouched = 0;
  for (int k = 0; k < 300; ++k) {
    const Eigen::Vector3d axis = geometry::AxisFromPointing(30 + daz(rng) / std::sin(15 * M_PI / 180), 15 + dzen(rng));
    const double t_c = dt(rng);
    const QueryResult ri = ip->QueryAxis(axis, t_c, Method::kImproved), ro = ip0->QueryAxis(axis, t_c, Method::kEdgeModel),
                      re = ip->QueryAxis(axis, t_c, Method::kEdgeModel);
    if (!ri.ok() || !ro.ok() || !re.ok()) continue;
    Eigen::VectorXd v;
    b.truth(axis, t_c, &v);
    for (int a : b.branched) {
      ss_imp += std::pow(ri.strokes_m[a] - v[a], 2);
      ss_off += std::pow(ro.strokes_m[a] - v[a], 2);
      ss_on += std::pow(re.strokes_m[a] - v[a], 2);
      max_on = std::max(max_on, std::abs(re.strokes_m[a] - v[a]));
      ++n;
    }
    // The actuators without branches are the edge model's without them, bit for bit.
    bool same = true;
    for (int a = 0; a < 1000; ++a) same &= re.strokes_m[a] == ro.strokes_m[a];
    untouched += same;
  }
  ASSERT_GT(n, 200 * 40);
  EXPECT_EQ(untouched, n / 40);
  const double rms_imp = std::sqrt(ss_imp / n), rms_off = std::sqrt(ss_off / n), rms_on = std::sqrt(ss_on / n);
  std::printf("branched actuators, RMS vs the closed form: improved %.4g mm, edge model without branches %.4g mm, with %.4g mm "
              "(largest %.4g mm)\n",
              1e3 * rms_imp, 1e3 * rms_off, 1e3 * rms_on, 1e3 * max_on);
  EXPECT_LE(rms_on, 0.3 * rms_off);
  fs::remove(b.s.path);
}

TEST(InterpReleasedBranches, RateMatchesFiniteDifferences) {
  BranchDb b = MakeBranchDb("rb_rate");
  const auto ip = Interpolator::Open(b.s.path);
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> daz(-5, 5), dzen(-5, 5);
  QueryResult r, rp, rm;
  Eigen::VectorXd rate, tmp;
  int checked = 0, mismatched = 0;
  for (int k = 0; k < 100; ++k) {
    const Eigen::Vector3d axis = geometry::AxisFromPointing(30 + daz(rng) / std::sin(15 * M_PI / 180), 15 + dzen(rng));
    const Eigen::Vector3d dp = 1e-3 * axis.unitOrthogonal();
    // A step of 1e-6 rad: the strokes carry float(kappa S_G), and the fitted kappa is not
    // exactly 0 here (|kappa| < 5e-4); with the fit band of 1.0 edges its rounding spoiled
    // 2.5 % of the differences over 1e-9 rad (the tolerance below is unchanged).
    const double e = 1e-3;
    ip->QueryRateInto(axis, dp, 12.0, 0.01, Method::kEdgeModel, &r, &rate);
    ip->QueryRateInto(axis + e * dp, dp, 12.0 + e * 0.01, 0.01, Method::kEdgeModel, &rp, &tmp);
    ip->QueryRateInto(axis - e * dp, dp, 12.0 - e * 0.01, 0.01, Method::kEdgeModel, &rm, &tmp);
    if (!r.ok() || !rp.ok() || !rm.ok() || rp.triangle != r.triangle || rm.triangle != r.triangle) continue;
    QueryResult q;
    ip->QueryAxisInto(axis, 12.0, Method::kEdgeModel, &q);
    for (int a : b.branched) {
      EXPECT_EQ(q.strokes_m[a], r.strokes_m[a]);
      const double fd = (rp.strokes_m[a] - rm.strokes_m[a]) / (2 * e);
      // A kink of the correction (the sign of the gap or the sub-triangle changing) between
      // the probes spoils the difference; those are rare.
      if (std::abs(fd - rate[a]) > 1e-9 + 1e-4 * std::abs(fd)) ++mismatched;
      ++checked;
    }
  }
  EXPECT_GT(checked, 40 * 50);
  EXPECT_LE(mismatched, checked / 100) << checked << " rates checked";
  fs::remove(b.s.path);
}

}  // namespace
}  // namespace fastcal::interp
