// The calibration's target surface across the aperture edge.
#include "calib/target_surface.h"

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include <cmath>
#include <vector>

namespace fastcal::calib {
namespace {

TEST(CalibTargetSurface, ShapeErrorGradientMatchesCentralDifferences) {
  const geometry::ParaboloidParams c;  // FAST's defaults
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
TEST(CalibTargetSurface, TargetAcrossTheApertureEdgeJumpsOnlyWithBaseMembership) {
  geometry::ParaboloidParams c;  // FAST's defaults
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
