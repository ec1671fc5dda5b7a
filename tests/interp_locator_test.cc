// Triangle location: agreement with a brute-force scan, edges and vertices,
// rim slivers, outside the cap, invalid input.
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "geometry/spherical_geometry.h"
#include "interp/area_coordinates.h"
#include "interp/spatial_weights.h"
#include "interp/triangle_locator.h"
#include "mesh/layout_generator.h"

namespace fastcal::interp {
namespace {

const mesh::Layout& Default() {
  static const mesh::Layout l = mesh::GenerateCapLayout();
  return l;
}
const TriangleLocator& Locator() {
  static const TriangleLocator loc(Default());
  return loc;
}

void ExpectSame(const LocateResult& fast, const LocateResult& brute, const char* what, int i) {
  ASSERT_EQ(fast.status, brute.status) << what << " " << i;
  ASSERT_EQ(fast.triangle, brute.triangle) << what << " " << i;
}

TEST(InterpLocator, AgreesWithBruteForceOnRandomApexes) {
  const TriangleLocator& loc = Locator();
  std::printf("grid %d cells, at most %d candidates per cell\n", loc.num_cells(), loc.max_candidates());
  EXPECT_LE(loc.max_candidates(), 16);
  std::mt19937_64 rng(9);
  // Uniform in area over the cap: cos ζ uniform in [cos 40°, 1].
  std::uniform_real_distribution<double> az(0.0, 360.0), cz(std::cos(40.0 * M_PI / 180), 1.0);
  int inside = 0, sliver = 0;
  for (int i = 0; i < 100000; ++i) {
    const Eigen::Vector3d d = geometry::DirectionFromAzZen(az(rng), std::acos(cz(rng)) * 180 / M_PI);
    const LocateResult f = loc.Locate(d);
    ExpectSame(f, loc.LocateBruteForce(d), "random", i);
    inside += f.status == LocateStatus::kInside;
    sliver += f.status == LocateStatus::kRimSliver;
    if (f.status == LocateStatus::kInside) {
      ASSERT_GE(f.margin, -1e-12);
    }
  }
  std::printf("inside %d, rim sliver %d of 100000\n", inside, sliver);
  EXPECT_EQ(inside + sliver, 100000);
  EXPECT_LT(sliver, 200);  // sliver area ≈ 5e-4 of the cap
}

TEST(InterpLocator, VerticesMidpointsAndEdgePointsGetAContainingTriangle) {
  const mesh::Layout& l = Default();
  const TriangleLocator& loc = Locator();
  std::mt19937_64 rng(10);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int n = 0;
  for (int t = 0; t < static_cast<int>(l.triangles.size()); ++t) {
    for (int k = 0; k < 6; ++k) {  // vertices and arc midpoints (on edges)
      const Eigen::Vector3d& d = l.NodeDirection(t, k);
      const LocateResult f = loc.Locate(d);
      ExpectSame(f, loc.LocateBruteForce(d), "node", t);
      ASSERT_EQ(f.status, LocateStatus::kInside);
      ASSERT_GE(loc.Margin(f.triangle, d), -1e-12);
      ASSERT_EQ(loc.Locate(d).triangle, f.triangle);  // deterministic
      ++n;
    }
    for (int k = 0; k < 3; ++k) {  // random points on the edge arcs
      const double x = u(rng);
      const Eigen::Vector3d d = (x * l.NodeDirection(t, k) + (1 - x) * l.NodeDirection(t, (k + 1) % 3)).normalized();
      const LocateResult f = loc.Locate(d);
      ExpectSame(f, loc.LocateBruteForce(d), "edge", t);
      ASSERT_EQ(f.status, LocateStatus::kInside);
      ++n;
    }
  }
  EXPECT_EQ(n, 2004 * 9);
}

TEST(InterpLocator, RimSliverGoesToItsRimTriangle) {
  const mesh::Layout& l = Default();
  const TriangleLocator& loc = Locator();
  int checked = 0;
  double most_negative = 0.0;  // area coordinate across the rim edge
  for (int t = 0; t < static_cast<int>(l.triangles.size()); ++t) {
    for (int k = 0; k < 3; ++k) {
      const auto& a = l.points[l.triangles[t][k]];
      const auto& b = l.points[l.triangles[t][(k + 1) % 3]];
      if (a.zenith_deg != 40.0 || b.zenith_deg != 40.0) continue;
      // Point on the rim circle halfway in azimuth: the widest part.
      const Eigen::Vector3d mid = geometry::ArcMidpoint(a.direction, b.direction);
      const double az = geometry::AzZenFromDirection(mid).azimuth_deg;
      const LocateResult f = loc.Locate(az, 40.0);
      ASSERT_EQ(f.status, LocateStatus::kRimSliver) << "triangle " << t;
      ASSERT_EQ(f.triangle, t);
      ASSERT_LT(f.margin, 0.0);
      ExpectSame(f, loc.LocateBruteForce(geometry::DirectionFromAzZen(az, 40.0)), "sliver", t);
      const Eigen::Vector3d lambda =
          GnomonicCoordinates(l.NodeDirection(t, 0), l.NodeDirection(t, 1), l.NodeDirection(t, 2), geometry::DirectionFromAzZen(az, 40.0));
      most_negative = std::min(most_negative, lambda.minCoeff());
      ++checked;
    }
  }
  EXPECT_EQ(checked, 92);
  // Extrapolation across the rim chord stays tiny (measured −0.92 %).
  std::printf("most negative area coordinate in a rim sliver: %.4f\n", most_negative);
  EXPECT_LT(most_negative, 0.0);
  EXPECT_GT(most_negative, -0.015);
}

TEST(InterpLocator, OutsideCapAndInvalidInput) {
  const TriangleLocator& loc = Locator();
  EXPECT_EQ(loc.Locate(10.0, 40.0 + 1e-9).status, LocateStatus::kOutsideCap);
  EXPECT_EQ(loc.Locate(10.0, 60.0).status, LocateStatus::kOutsideCap);
  EXPECT_EQ(loc.Locate(Eigen::Vector3d(0, 0, 1)).status, LocateStatus::kOutsideCap);
  EXPECT_TRUE(loc.Locate(10.0, 40.0).ok());
  EXPECT_EQ(loc.Locate(0.0, 0.0).status, LocateStatus::kInside);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(loc.Locate(Eigen::Vector3d(nan, 0, -1)).status, LocateStatus::kInvalidDirection);
  EXPECT_EQ(loc.Locate(Eigen::Vector3d::Zero()).status, LocateStatus::kInvalidDirection);
  EXPECT_EQ(loc.Locate(nan, 10.0).status, LocateStatus::kInvalidDirection);
  EXPECT_EQ(loc.Locate(Eigen::Vector3d(0, 0, -1e300) * 1e10).status,
            LocateStatus::kInvalidDirection);  // overflow to inf
  EXPECT_EQ(loc.Locate(0.0, 0.0).triangle, loc.Locate(Eigen::Vector3d(0, 0, -5)).triangle);
  EXPECT_STREQ(LocateStatusName(LocateStatus::kOutsideCap), "outside the calibrated cap");
}

TEST(InterpLocator, PaperFigure10Apex) {
  // The paper's site test interpolated apex (269.29°, 26.41°): print its
  // triangle and the six standard paraboloids around it in our layout.
  const mesh::Layout& l = Default();
  const LocateResult r = Locator().Locate(269.29, 26.41);
  ASSERT_EQ(r.status, LocateStatus::kInside);
  const Weights6 w = ShapeWeights(l, r.triangle, geometry::DirectionFromAzZen(269.29, 26.41));
  std::printf("apex (269.29, 26.41) is in triangle %d:\n", r.triangle);
  double sum = 0.0;
  for (int k = 0; k < 6; ++k) {
    const auto& p = l.points[w.ids[k]];
    std::printf("  node %d: point %4d (%7.3f, %6.3f) deg, weight %+.4f\n", k + 1, w.ids[k], p.azimuth_deg, p.zenith_deg, w.weights[k]);
    EXPECT_LT(geometry::CentralAngle(p.direction, geometry::DirectionFromAzZen(269.29, 26.41)) * 300.4,
              16.0);  // all six within one edge length
    sum += w.weights[k];
  }
  EXPECT_NEAR(sum, 1.0, 1e-14);
}

TEST(InterpLocator, PartialLayoutReportsOutsideLayout) {
  const mesh::Layout small = mesh::SmallLayout(269.29, 26.41, 11.0, 2);
  const TriangleLocator loc(small);
  EXPECT_EQ(loc.Locate(269.29, 26.41).status, LocateStatus::kInside);
  EXPECT_EQ(loc.Locate(269.29, 32.0).status, LocateStatus::kOutsideLayout);
  EXPECT_EQ(loc.Locate(90.0, 10.0).status, LocateStatus::kOutsideLayout);
  EXPECT_EQ(loc.Locate(90.0, 41.0).status, LocateStatus::kOutsideCap);
}

// Max interpolation error of a smooth field over random apexes of the cap.
double MaxError(const mesh::Layout& l) {
  const TriangleLocator loc(l);
  auto f = [](const Eigen::Vector3d& d) { return std::sin(3 * d.x()) * std::cos(2 * d.y()) + d.z() * d.z(); };
  std::vector<double> y;
  for (const auto& p : l.points) y.push_back(f(p.direction));
  std::mt19937_64 rng(13);
  std::uniform_real_distribution<double> az(0.0, 360.0), zen(0.0, 40.0);
  double worst = 0.0;
  for (int i = 0; i < 5000; ++i) {
    const Eigen::Vector3d d = geometry::DirectionFromAzZen(az(rng), zen(rng));
    const SpatialWeights s = ComputeSpatialWeights(l, loc, d);
    EXPECT_TRUE(s.location.ok());
    double v = 0.0;
    for (int k = 0; k < 6; ++k) v += s.weights.weights[k] * y[s.weights.ids[k]];
    worst = std::max(worst, std::abs(v - f(d)));
  }
  return worst;
}

TEST(InterpLocator, SpatialWeightsConvergeLikeHCubed) {
  // Quadratic element: error ∝ h³, so halving the edge divides it by ≈ 8.
  // Accept a ratio ≥ 5 (max-norm over random points is noisy).
  mesh::CapLayoutOptions o;
  o.num_vertices = 0;
  o.num_rim_vertices = 0;
  o.edge_length_m = 24.0;
  const double coarse = MaxError(mesh::GenerateCapLayout(o));
  o.edge_length_m = 12.0;
  const double fine = MaxError(mesh::GenerateCapLayout(o));
  std::printf("smooth field: max error %.3g (24 m edges), %.3g (12 m), ratio %.2f\n", coarse, fine, coarse / fine);
  EXPECT_GT(coarse / fine, 5.0);
  EXPECT_LT(fine, 1e-4);
  EXPECT_FALSE(ComputeSpatialWeights(Default(), Locator(), geometry::DirectionFromAzZen(0, 41)).location.ok());
}

// The grid's answers are the brute-force scan's where the grid is hardest: points a
// hair away from every layout vertex (where up to six triangles and several grid cells
// meet) and directions uniform in zenith out to 45 deg (past the 40 deg cap, where
// the status must turn to outside the cap).
TEST(InterpLocator, AgreesWithBruteForceNearVerticesAndBeyondTheCap) {
  const mesh::Layout& layout = Default();
  const TriangleLocator& loc = Locator();
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  int checked = 0, outside = 0;
  for (size_t t = 0; t < layout.triangles.size(); ++t)
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d v = layout.NodeDirection(static_cast<mesh::TriangleId>(t), k);
      // A random tangent offset of 1e-7 to 1e-4 rad.
      const Eigen::Vector3d a = v.unitOrthogonal(), b = v.cross(a);
      const double phi = 2 * M_PI * u01(rng), r = std::pow(10.0, -7 + 3 * u01(rng));
      const Eigen::Vector3d d = (v + r * (std::cos(phi) * a + std::sin(phi) * b)).normalized();
      const LocateResult f = loc.Locate(d), g = loc.LocateBruteForce(d);
      ASSERT_EQ(f.status, g.status) << "near vertex " << k << " of triangle " << t;
      if (f.status == LocateStatus::kInside) {
        // Ties between neighbours are possible only within round-off of an edge.
        if (f.triangle != g.triangle) ASSERT_LT(std::abs(f.margin), 1e-12) << "near vertex " << k << " of triangle " << t;
        ASSERT_GE(f.margin, -1e-12);
      } else if (f.status == LocateStatus::kRimSliver) {
        ASSERT_EQ(f.triangle, g.triangle) << "near vertex " << k << " of triangle " << t;
      }
      ++checked;
    }
  for (int i = 0; i < 50000; ++i) {
    const double zen = 45.0 * u01(rng), az = 360.0 * u01(rng);
    const Eigen::Vector3d d = geometry::DirectionFromAzZen(az, zen);
    const LocateResult f = loc.Locate(d);
    ExpectSame(f, loc.LocateBruteForce(d), "uniform in zenith", i);
    if (zen > 40.0 + 1e-9) ASSERT_EQ(f.status, LocateStatus::kOutsideCap) << "zenith " << zen;
    outside += f.status == LocateStatus::kOutsideCap;
    ++checked;
  }
  std::printf("%d directions agree with the brute-force scan (%d outside the cap)\n", checked, outside);
  EXPECT_GT(outside, 50000 / 9 - 500);  // 5 of 45 deg: about 5556
}

}  // namespace
}  // namespace fastcal::interp
