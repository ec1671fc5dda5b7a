// Area coordinates: spherical (paper eq. 2, Girard/VOS areas) and gnomonic.
#include <cmath>
#include <cstdio>
#include <random>

#include <gtest/gtest.h>
#include <Eigen/Geometry>
#include <Eigen/LU>

#include "geometry/spherical_geometry.h"
#include "interp/area_coordinates.h"
#include "mesh/layout_generator.h"

namespace fastcal::interp {
namespace {

const mesh::Layout& Default() {
  static const mesh::Layout l = mesh::GenerateCapLayout();
  return l;
}

// Random point strictly inside triangle t: random positive weights of the
// vertex vectors, normalised.
Eigen::Vector3d RandomInside(const mesh::Layout& l, int t, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0.01, 1.0);
  return (u(rng) * l.NodeDirection(t, 0) + u(rng) * l.NodeDirection(t, 1) + u(rng) * l.NodeDirection(t, 2)).normalized();
}

TEST(InterpAreaCoordinates, SubAreasSumToTriangleArea) {
  const mesh::Layout& l = Default();
  std::mt19937_64 rng(3);
  std::uniform_int_distribution<int> pick(0, static_cast<int>(l.triangles.size()) - 1);
  for (int i = 0; i < 20000; ++i) {
    const int t = pick(rng);
    const Eigen::Vector3d p = RandomInside(l, t, rng);
    const SphericalAreaCoordinatesResult r =
        SphericalAreaCoordinates(l.NodeDirection(t, 0), l.NodeDirection(t, 1), l.NodeDirection(t, 2), p);
    ASSERT_GT(r.area_sr, 0.0);
    EXPECT_NEAR(r.sub_areas_sr.sum() / r.area_sr, 1.0, 1e-12) << "triangle " << t;
    EXPECT_GT(r.sub_areas_sr.minCoeff(), 0.0);
    EXPECT_NEAR(r.coordinates.sum(), 1.0, 1e-12);
  }
}

TEST(InterpAreaCoordinates, BothSchemesAreOneAtTheirVertex) {
  const mesh::Layout& l = Default();
  for (int t = 0; t < static_cast<int>(l.triangles.size()); t += 7) {
    const Eigen::Vector3d a = l.NodeDirection(t, 0), b = l.NodeDirection(t, 1), c = l.NodeDirection(t, 2);
    const Eigen::Vector3d* v[3] = {&a, &b, &c};
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d e = Eigen::Vector3d::Unit(k);
      EXPECT_LT((GnomonicCoordinates(a, b, c, *v[k]) - e).norm(), 1e-13);
      EXPECT_LT((SphericalAreaCoordinates(a, b, c, *v[k]).coordinates - e).norm(), 1e-12);
    }
  }
}

TEST(InterpAreaCoordinates, GnomonicIsCentralProjectionBarycentric) {
  // Independent formulation: solve [v1 v2 v3] μ = p, λ = μ / Σμ.
  const mesh::Layout& l = Default();
  std::mt19937_64 rng(4);
  for (int t = 0; t < static_cast<int>(l.triangles.size()); t += 3) {
    Eigen::Matrix3d V;
    for (int k = 0; k < 3; ++k) V.col(k) = l.NodeDirection(t, k);
    const Eigen::Vector3d p = RandomInside(l, t, rng);
    const Eigen::Vector3d mu = V.partialPivLu().solve(p);
    const Eigen::Vector3d lambda = GnomonicCoordinates(V.col(0), V.col(1), V.col(2), p);
    EXPECT_LT((lambda - mu / mu.sum()).norm(), 1e-12);
    // Scale invariant in p.
    EXPECT_LT((GnomonicCoordinates(V.col(0), V.col(1), V.col(2), 7.0 * p) - lambda).norm(), 1e-14);
  }
}

TEST(InterpAreaCoordinates, ArcMidpointIsHalfHalfOnlyForGnomonic) {
  // A deliberately non-isoceles triangle of 6–13 m edges on R = 300.4 m.
  const double r = 300.4;
  const Eigen::Vector3d a = geometry::DirectionFromAzZen(0.0, 20.0);
  const Eigen::Vector3d b = geometry::DirectionFromAzZen(2.0, 21.0);
  const Eigen::Vector3d c = geometry::DirectionFromAzZen(-1.5, 22.5);
  const Eigen::Vector3d m = geometry::ArcMidpoint(a, b);
  const Eigen::Vector3d g = GnomonicCoordinates(a, b, c, m);
  EXPECT_LT((g - Eigen::Vector3d(0.5, 0.5, 0.0)).norm(), 1e-15);
  const Eigen::Vector3d s = SphericalAreaCoordinates(a, b, c, m).coordinates;
  EXPECT_NEAR(s[2], 0.0, 1e-12);  // on the edge: A3 = area(1, 2, m) = 0
  // ... but the two halves have different spherical areas: the paper's
  // scheme would not give Φ4(m) = 1 exactly (docs/interpolation.md §4).
  std::printf("spherical coords of arc midpoint: (%.12f, %.12f), edge %.2f m\n", s[0], s[1], geometry::CentralAngle(a, b) * r);
  EXPECT_GT(std::abs(s[0] - 0.5), 1e-7);
  EXPECT_LT(std::abs(s[0] - 0.5), 1e-3);
}

TEST(InterpAreaCoordinates, GnomonicOnEdgeIgnoresOppositeVertex) {
  // Continuity argument: on edge a–b the coordinates depend on a, b only.
  const Eigen::Vector3d a = geometry::DirectionFromAzZen(30.0, 10.0);
  const Eigen::Vector3d b = geometry::DirectionFromAzZen(33.0, 11.0);
  const Eigen::Vector3d c1 = geometry::DirectionFromAzZen(28.0, 12.5);
  const Eigen::Vector3d c2 = geometry::DirectionFromAzZen(36.0, 8.0);
  const Eigen::Vector3d p = (0.3 * a + 0.7 * b).normalized();
  const Eigen::Vector3d g1 = GnomonicCoordinates(a, b, c1, p);
  const Eigen::Vector3d g2 = GnomonicCoordinates(b, a, c2, p);  // neighbour's order
  EXPECT_NEAR(g1[0], g2[1], 1e-14);
  EXPECT_NEAR(g1[1], g2[0], 1e-14);
  EXPECT_NEAR(g1[0], 0.3 / (0.3 + 0.7), 1e-14);
  // The spherical-area coordinates differ between the two sides.
  const Eigen::Vector3d s1 = SphericalAreaCoordinates(a, b, c1, p).coordinates;
  const Eigen::Vector3d s2 = SphericalAreaCoordinates(b, a, c2, p).coordinates;
  EXPECT_GT(std::abs(s1[0] - s2[1]), 1e-8);
}

TEST(InterpAreaCoordinates, SchemesAgreeToSecondOrderOnDefaultLayout) {
  // max |L_spherical − λ_gnomonic| over the layout is O(h²), h ≈ 0.04 rad.
  const mesh::Layout& l = Default();
  std::mt19937_64 rng(5);
  double worst = 0.0;
  for (int t = 0; t < static_cast<int>(l.triangles.size()); ++t) {
    for (int i = 0; i < 5; ++i) {
      const Eigen::Vector3d p = RandomInside(l, t, rng);
      const Eigen::Vector3d a = l.NodeDirection(t, 0), b = l.NodeDirection(t, 1), c = l.NodeDirection(t, 2);
      worst = std::max(worst, (SphericalAreaCoordinates(a, b, c, p).coordinates - GnomonicCoordinates(a, b, c, p)).cwiseAbs().maxCoeff());
    }
  }
  std::printf("max |L_spherical - lambda_gnomonic| on the default layout: %.3g\n", worst);
  EXPECT_LT(worst, 2e-3);
  EXPECT_GT(worst, 1e-7);
}

TEST(InterpAreaCoordinates, DegenerateGivesNaN) {
  const Eigen::Vector3d a = geometry::DirectionFromAzZen(0, 10);
  EXPECT_TRUE(std::isnan(GnomonicCoordinates(a, a, a, Eigen::Vector3d::Zero())[0]));
  EXPECT_TRUE(std::isnan(SphericalAreaCoordinates(a, a, a, a).coordinates[0]));
}

}  // namespace
}  // namespace fastcal::interp
