// The paraboloid of eq. 12 in both conventions, and the shape-error gradient.
#include "calib/paraboloid.h"

#include <gtest/gtest.h>

#include <cmath>

namespace fastcal::calib {
namespace {

models::ModelConfig Config(models::ParaboloidConvention conv) {
  models::ModelConfig c = models::LoadModelConfig(std::string(FASTCAL_SOURCE_DIR) + "/models/fast/model.toml");
  c.paraboloid = conv;
  return c;
}

TEST(CalibParaboloid, FastConventionMeetsTheSphereOnTheRim) {
  const Paraboloid p(Config(models::ParaboloidConvention::kFast), 0.0, 0.0);
  const double r = 300.4, a = 150.0, f = 0.4611 * r;
  EXPECT_NEAR(p.focal_length_m(), f, 1e-12);
  EXPECT_NEAR(p.vertex_offset_m(), a * a / (4 * f) - (r - std::sqrt(r * r - a * a)), 1e-12);
  EXPECT_NEAR(p.vertex_offset_m(), 0.479, 5e-4);  // DESIGN.md: about +0.479 m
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

TEST(CalibParaboloid, RegularFormEqualsEquationTwelveAsPrinted) {
  const Paraboloid p(Config(models::ParaboloidConvention::kFast), 0.0, 0.0);
  const double r = 300.4, h = p.vertex_offset_m(), f = p.focal_length_m();
  for (double t = 0.5; t < 60; t += 0.5) {
    const double th = t * M_PI / 180, c = std::cos(th), s2 = std::sin(th) * std::sin(th);
    const double eq12 = 2 * f * (-c + std::sqrt(c * c + (r + h) * s2 / f)) / s2;
    EXPECT_NEAR(p.Rho(c), eq12, 1e-9 * eq12) << t;
    const double dc = 1e-7;
    EXPECT_NEAR(p.RhoPrime(c), (p.Rho(c + dc) - p.Rho(c - dc)) / (2 * dc), 1e-5 * std::abs(p.RhoPrime(c)) + 1e-6);
  }
}

TEST(CalibParaboloid, CumcmConventionPutsTheFocusOnItsSphere) {
  const Paraboloid p(Config(models::ParaboloidConvention::kCumcm), 0.0, 0.0);
  const double r = 300.4;
  // Focus at distance R + h - f from the centre = R - 0.466 R.
  EXPECT_NEAR(r + p.vertex_offset_m() - p.focal_length_m(), r - 0.466 * r, 1e-9);
  EXPECT_NEAR(p.Deviation(p.rim_cos()), 0.0, 1e-9);
}

TEST(CalibParaboloid, AxisPointsAwayFromTheSource) {
  // Zenith source: axis straight down. Source at azimuth 90, zenith 30: axis tilts to -y.
  EXPECT_LE((AxisFromPointing(123.0, 0.0) - Vec3(0, 0, -1)).norm(), 1e-15);
  const Vec3 a = AxisFromPointing(90.0, 30.0);
  EXPECT_NEAR(a.y(), -0.5, 1e-12);
  EXPECT_NEAR(a.z(), -std::cos(M_PI / 6), 1e-12);
  EXPECT_THROW(AxisFromPointing(NAN, 3.0), std::invalid_argument);
}

TEST(CalibParaboloid, ShapeErrorGradientMatchesCentralDifferences) {
  const models::ModelConfig c = Config(models::ParaboloidConvention::kFast);
  const Paraboloid p(c, 40.0, 20.0);
  std::vector<Vec3> base;
  for (double t : {0.0, 5.0, 15.0, 28.0, 35.0}) {
    const Vec3 dir = Eigen::AngleAxisd(t * M_PI / 180, Vec3(1, 2, 0).normalized()) * p.axis();
    base.push_back(300.4 * dir);
  }
  const TargetSurface target(p, base);
  EXPECT_TRUE(target.in_aperture(1));
  EXPECT_FALSE(target.in_aperture(4));
  for (int i = 0; i < 5; ++i) {
    const Vec3 x = base[i] * 1.001 + Vec3(0.1, -0.2, 0.05);
    Vec3 g;
    target.ShapeError(i, x, &g);
    for (int k = 0; k < 3; ++k) {
      Vec3 xp = x, xm = x;
      xp[k] += 1e-5;
      xm[k] -= 1e-5;
      EXPECT_NEAR(g[k], (target.ShapeError(i, xp) - target.ShapeError(i, xm)) / 2e-5, 1e-7) << i << " " << k;
    }
  }
  // S_G = -d inside the aperture, 0 outside.
  const Eigen::VectorXd sg = target.GeometricStrokes();
  EXPECT_NEAR(sg[0], -p.vertex_offset_m(), 1e-12);
  EXPECT_EQ(sg[4], 0.0);
}

// The target radius across the aperture edge: with membership from the base direction
// (the database's rule) it jumps by d(current direction) when the base direction
// crosses the rim; with membership from the current direction (the error study's
// experiment) it is continuous, d = 0 on the rim.
TEST(CalibParaboloid, TargetAcrossTheApertureEdgeJumpsOnlyWithBaseMembership) {
  const models::ModelConfig c = Config(models::ParaboloidConvention::kFast);
  const Paraboloid p(c, 40.0, 20.0);
  const double rim = std::acos(p.rim_cos());
  const Vec3 side = p.axis().cross(Vec3(1, 2, 0)).normalized();  // perpendicular: rotation by theta = angle theta
  auto dir_at = [&](double theta) { return Vec3(Eigen::AngleAxisd(theta, side) * p.axis()); };
  const double lateral = 0.05 / 300.4;  // the node has moved 5 cm away from the axis
  for (double eps : {1e-6, 1e-8}) {
    // Base direction just inside / just outside the rim; current direction 5 cm farther out.
    const std::vector<Vec3> base = {300.4 * dir_at(rim - eps), 300.4 * dir_at(rim + eps)};
    const Vec3 x_in = 300.4 * dir_at(rim - eps + lateral), x_out = 300.4 * dir_at(rim + eps + lateral);
    const TargetSurface by_base(p, base), by_current(p, base, true);
    EXPECT_TRUE(by_base.in_aperture(0));
    EXPECT_FALSE(by_base.in_aperture(1));
    EXPECT_TRUE(by_current.in_aperture(0));  // in_aperture() reports the base membership
    // Target radius = |x| - g.
    const double jump_base = by_base.ShapeError(1, x_out) - by_base.ShapeError(0, x_in);
    const double jump_current = by_current.ShapeError(1, x_out) - by_current.ShapeError(0, x_in);
    const double d = p.Deviation(x_in.normalized().dot(p.axis()));
    EXPECT_GT(d, 1e-4);  // beyond the rim the paraboloid lies above the sphere
    EXPECT_NEAR(jump_base, d, 1e-6);
    EXPECT_NEAR(jump_current, 0.0, 1e-6);
  }
}

}  // namespace
}  // namespace fastcal::calib
