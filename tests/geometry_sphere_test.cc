// Direction <-> (azimuth, zenith) conversions and spherical-triangle areas.
#include <cmath>
#include <random>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "geometry/spherical_geometry.h"

namespace fastcal::mesh {
namespace {

constexpr double kPi = 3.14159265358979323846;

TEST(GeometrySphereCoords, BottomPointIsZenithZero) {
  const Eigen::Vector3d d = geometry::DirectionFromAzZen(123.0, 0.0);
  EXPECT_NEAR((d - Eigen::Vector3d(0, 0, -1)).norm(), 0.0, 1e-16);
  const geometry::AzZen a = geometry::AzZenFromDirection(Eigen::Vector3d(0, 0, -2));
  EXPECT_EQ(a.zenith_deg, 0.0);
  EXPECT_EQ(a.azimuth_deg, 0.0);
}

TEST(GeometrySphereCoords, AxisPointsAwayFromSource) {
  // Source at azimuth 90°, elevation 60° (zenith 30°): source vector
  // (0, cos60, sin60); the axis is its negative.
  const Eigen::Vector3d d = geometry::DirectionFromAzZen(90.0, 30.0);
  EXPECT_NEAR((d - Eigen::Vector3d(0, -0.5, -std::sqrt(3.0) / 2)).norm(), 0.0, 1e-15);
}

TEST(GeometrySphereCoords, RoundTrip) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> az(0.0, 360.0), zen(1e-6, 179.9);
  for (int i = 0; i < 1000; ++i) {
    const double a = az(rng), z = zen(rng);
    const Eigen::Vector3d d = geometry::DirectionFromAzZen(a, z);
    EXPECT_NEAR(d.norm(), 1.0, 1e-15);
    const geometry::AzZen back = geometry::AzZenFromDirection(3.0 * d);
    EXPECT_NEAR(back.zenith_deg, z, 1e-11);
    EXPECT_NEAR(back.azimuth_deg, a, 1e-9 / std::sin(z * kPi / 180));
    EXPECT_GE(back.azimuth_deg, 0.0);
    EXPECT_LT(back.azimuth_deg, 360.0);
    EXPECT_NEAR(geometry::ZenithDeg(d), z, 1e-11);
  }
  const geometry::AzZen wrapped = geometry::AzZenFromDirection(geometry::DirectionFromAzZen(-30.0, 10.0));
  EXPECT_NEAR(wrapped.azimuth_deg, 330.0, 1e-11);
}

TEST(GeometrySphereCoords, InvalidGivesNaN) {
  EXPECT_TRUE(std::isnan(geometry::AzZenFromDirection(Eigen::Vector3d::Zero()).zenith_deg));
  EXPECT_TRUE(std::isnan(geometry::AzZenFromDirection(Eigen::Vector3d(NAN, 0, -1)).azimuth_deg));
}

// Independent Girard: excess = sum of corner angles − π, corner angles from
// the spherical law of cosines on the side lengths.
double GirardByAngles(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const double A = std::acos(b.dot(c)), B = std::acos(c.dot(a)), C = std::acos(a.dot(b));
  auto angle = [](double opp, double s1, double s2) {
    return std::acos((std::cos(opp) - std::cos(s1) * std::cos(s2)) / (std::sin(s1) * std::sin(s2)));
  };
  return angle(A, B, C) + angle(B, C, A) + angle(C, A, B) - kPi;
}

TEST(GeometrySphericalArea, OctantIsHalfPi) {
  const Eigen::Vector3d x = Eigen::Vector3d::UnitX(), y = Eigen::Vector3d::UnitY(), z = Eigen::Vector3d::UnitZ();
  EXPECT_NEAR(geometry::SignedSphericalTriangleArea(x, y, z), kPi / 2, 1e-15);
  EXPECT_NEAR(geometry::SignedSphericalTriangleArea(x, z, y), -kPi / 2, 1e-15);
  EXPECT_NEAR(geometry::SphericalCornerAngle(x, y, z), kPi / 2, 1e-15);
}

TEST(GeometrySphericalArea, MatchesAngleSumForMediumTriangles) {
  std::mt19937_64 rng(2);
  std::normal_distribution<double> g;
  for (int i = 0; i < 200; ++i) {
    const Eigen::Vector3d c = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    auto near = [&]() { return (c + 0.3 * Eigen::Vector3d(g(rng), g(rng), g(rng))).normalized(); };
    const Eigen::Vector3d a = near(), b = near(), d = near();
    // The acos-based reference loses digits for small areas: 1e-8 relative.
    EXPECT_NEAR(geometry::SphericalTriangleArea(a, b, d), GirardByAngles(a, b, d), 1e-8 * GirardByAngles(a, b, d) + 1e-13);
    // The corner angles also sum to π + area.
    const double sum =
        geometry::SphericalCornerAngle(a, b, d) + geometry::SphericalCornerAngle(b, d, a) + geometry::SphericalCornerAngle(d, a, b);
    EXPECT_NEAR(sum - kPi, geometry::SphericalTriangleArea(a, b, d), 1e-12);
  }
}

TEST(GeometrySphericalArea, TinyTriangleMatchesPlanarArea) {
  // An 11 m right triangle on a 300 m sphere, scaled down to 1 mm: the VOS
  // form must still give the planar area to 1e-9 relative.
  for (double leg : {11.0 / 300.0, 1e-3 / 300.0}) {
    const Eigen::Vector3d a(0, 0, -1);
    const Eigen::Vector3d b = Eigen::Vector3d(leg, 0, -1).normalized();
    const Eigen::Vector3d c = Eigen::Vector3d(0, leg, -1).normalized();
    const double area = geometry::SphericalTriangleArea(a, b, c);
    EXPECT_NEAR(area / (0.5 * leg * leg), 1.0, leg < 1e-4 ? 1e-9 : 2e-3);
  }
}

TEST(GeometrySphericalArea, CapAndSliver) {
  EXPECT_NEAR(geometry::CapArea(40.0), 2 * kPi * (1 - std::cos(40.0 * kPi / 180)), 1e-15);
  EXPECT_NEAR(geometry::CapArea(90.0), 2 * kPi, 1e-14);
  // Sliver of a 92-edge rim: positive, and ≈ (2/3) chord × sagitta with
  // sagitta = span² cot(40°) sin²(40°)/8 ... checked to 1 %.
  const double span = 2 * kPi / 92, rho = 40.0 * kPi / 180;
  const double s = geometry::RimSliverArea(40.0, span);
  const double chord = span * std::sin(rho);
  const double sagitta = chord * chord / (8.0 * std::tan(rho));
  EXPECT_GT(s, 0.0);
  EXPECT_NEAR(s / (2.0 / 3.0 * chord * sagitta), 1.0, 0.01);
}

TEST(GeometrySphericalArea, ArcMidpointIsEquidistant) {
  const Eigen::Vector3d a = geometry::DirectionFromAzZen(10, 20), b = geometry::DirectionFromAzZen(14, 23);
  const Eigen::Vector3d m = geometry::ArcMidpoint(a, b);
  EXPECT_NEAR(geometry::CentralAngle(a, m), geometry::CentralAngle(m, b), 1e-15);
  EXPECT_NEAR(m.dot(a.cross(b)), 0.0, 1e-16);
}

}  // namespace
}  // namespace fastcal::mesh
