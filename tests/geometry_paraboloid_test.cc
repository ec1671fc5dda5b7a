// The paraboloid of eq. 12 in both conventions, and the shape-error gradient.
#include "geometry/paraboloid.h"

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include <cmath>

namespace fastcal::geometry {
namespace {

// FAST's numbers (the bundled model file's [sphere] and [paraboloid]).
ParaboloidParams Config(ParaboloidConvention conv) {
  ParaboloidParams c;
  c.convention = conv;
  c.sphere_radius_m = 300.4;
  c.focal_ratio = 0.4611;
  c.cumcm_focal_fraction = 0.466;
  c.aperture_diameter_m = 300;
  return c;
}

TEST(GeometryParaboloid, FastConventionMeetsTheSphereOnTheRim) {
  const Paraboloid p(Config(ParaboloidConvention::kFast), 0.0, 0.0);
  const double r = 300.4, a = 150.0, f = 0.4611 * r;
  EXPECT_NEAR(p.focal_length_m(), f, 1e-12);
  EXPECT_NEAR(p.vertex_offset_m(), a * a / (4 * f) - (r - std::sqrt(r * r - a * a)), 1e-12);
  EXPECT_NEAR(p.vertex_offset_m(), 0.479, 5e-4);  // docs/conventions.md §4: about +0.479 m
  EXPECT_NEAR(p.Deviation(1.0), p.vertex_offset_m(), 1e-12);
  EXPECT_NEAR(p.Deviation(p.rim_cos()), 0.0, 1e-9);
  // The deviation's minimum is about -0.47 m near 22.5 deg.
  double dmin = 1, at = 0;
  for (double t = 0; t < 30; t += 0.01) {
    const double d = p.Deviation(std::cos(t * M_PI / 180));
    if (d < dmin) dmin = d, at = t;
  }
  EXPECT_NEAR(dmin, -0.47, 0.01);
  EXPECT_NEAR(at, 22.5, 1.0);
}

TEST(GeometryParaboloid, RegularFormEqualsEquationTwelveAsPrinted) {
  const Paraboloid p(Config(ParaboloidConvention::kFast), 0.0, 0.0);
  const double r = 300.4, h = p.vertex_offset_m(), f = p.focal_length_m();
  for (double t = 0.5; t < 60; t += 0.5) {
    const double th = t * M_PI / 180, c = std::cos(th), s2 = std::sin(th) * std::sin(th);
    const double eq12 = 2 * f * (-c + std::sqrt(c * c + (r + h) * s2 / f)) / s2;
    EXPECT_NEAR(p.Rho(c), eq12, 1e-9 * eq12) << t;
    const double dc = 1e-7;
    EXPECT_NEAR(p.RhoPrime(c), (p.Rho(c + dc) - p.Rho(c - dc)) / (2 * dc), 1e-5 * std::abs(p.RhoPrime(c)) + 1e-6);
  }
}

TEST(GeometryParaboloid, CumcmConventionPutsTheFocusOnItsSphere) {
  const Paraboloid p(Config(ParaboloidConvention::kCumcm), 0.0, 0.0);
  const double r = 300.4;
  // Focus at distance R + h - f from the centre = R - 0.466 R.
  EXPECT_NEAR(r + p.vertex_offset_m() - p.focal_length_m(), r - 0.466 * r, 1e-9);
  EXPECT_NEAR(p.Deviation(p.rim_cos()), 0.0, 1e-9);
}

TEST(GeometryParaboloid, AxisPointsAwayFromTheSource) {
  // Zenith source: axis straight down. Source at azimuth 90, zenith 30: axis tilts to -y.
  EXPECT_LE((AxisFromPointing(123.0, 0.0) - Vec3(0, 0, -1)).norm(), 1e-15);
  const Vec3 a = AxisFromPointing(90.0, 30.0);
  EXPECT_NEAR(a.y(), -0.5, 1e-12);
  EXPECT_NEAR(a.z(), -std::cos(M_PI / 6), 1e-12);
  EXPECT_THROW(AxisFromPointing(NAN, 3.0), std::invalid_argument);
}

TEST(GeometryParaboloid, ParamsCheckNamesTheField) {
  std::string why;
  ParaboloidParams p = Config(ParaboloidConvention::kFast);
  EXPECT_TRUE(p.Check(&why)) << why;
  p.aperture_diameter_m = 700;
  EXPECT_FALSE(p.Check(&why));
  EXPECT_NE(why.find("aperture_diameter_m"), std::string::npos) << why;
  EXPECT_THROW(Paraboloid(p, 0.0, 0.0), std::invalid_argument);
  p = Config(ParaboloidConvention::kFast);
  p.focal_ratio = -1;
  EXPECT_FALSE(p.Check(&why));
  EXPECT_NE(why.find("focal_ratio"), std::string::npos) << why;
  EXPECT_EQ(ParseParaboloidConvention("cumcm"), ParaboloidConvention::kCumcm);
  EXPECT_STREQ(ParaboloidConventionName(ParaboloidConvention::kFast), "fast");
  EXPECT_THROW(ParseParaboloidConvention("FAST"), std::invalid_argument);
}

}  // namespace
}  // namespace fastcal::geometry
