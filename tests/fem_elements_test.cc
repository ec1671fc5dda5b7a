// Element laws against finite differences and closed forms.
#include "fem/elements.h"

#include <gtest/gtest.h>
#include <Eigen/Dense>

#include <random>

namespace fastcal::fem {
namespace {

TEST(FemElements, CableForceIsEnergyGradient) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int trial = 0; trial < 50; ++trial) {
    const Vec3 xa(u(rng), u(rng), u(rng));
    const Vec3 xb = xa + Vec3(10 + u(rng), u(rng), u(rng));
    const double l0 = (xb - xa).norm() * (1 - 0.01 * (1 + u(rng)));  // taut, strain up to 2 %
    const double ea = 1.365e8;
    const CableResponse r = EvaluateCable(xa, xb, ea, l0);
    ASSERT_FALSE(r.slack);
    const double h = 1e-6;
    for (int k = 0; k < 3; ++k) {
      Vec3 p = xb, m = xb;
      p[k] += h;
      m[k] -= h;
      const double fd = (EvaluateCable(xa, p, ea, l0).energy_j - EvaluateCable(xa, m, ea, l0).energy_j) / (2 * h);
      EXPECT_NEAR(r.force_b[k], fd, 1e-6 * r.tension_n) << "component " << k;
    }
  }
}

TEST(FemElements, CableTangentMatchesCentralDifferences) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int trial = 0; trial < 50; ++trial) {
    const Vec3 xa(u(rng), u(rng), u(rng));
    const Vec3 xb = xa + 11.0 * Vec3(u(rng), u(rng), u(rng)).normalized();
    const double l0 = (xb - xa).norm() / (1 + 2.6e-3 * (1 + u(rng)));
    const double ea = 1.365e8;
    const CableResponse r = EvaluateCable(xa, xb, ea, l0);
    const double h = 1e-5;
    Mat3 fd;
    for (int k = 0; k < 3; ++k) {
      Vec3 p = xb, m = xb;
      p[k] += h;
      m[k] -= h;
      fd.col(k) = (EvaluateCable(xa, p, ea, l0).force_b - EvaluateCable(xa, m, ea, l0).force_b) / (2 * h);
    }
    EXPECT_LE((fd - r.k_bb).norm(), 1e-6 * r.k_bb.norm()) << "trial " << trial;
    EXPECT_LE((r.k_bb - r.k_bb.transpose()).norm(), 1e-12 * r.k_bb.norm());
  }
}

TEST(FemElements, SlackCableHasNoForceAndNoStiffness) {
  const CableResponse r = EvaluateCable(Vec3::Zero(), Vec3(10, 0, 0), 1e8, 10.5);
  EXPECT_TRUE(r.slack);
  EXPECT_EQ(r.tension_n, 0.0);
  EXPECT_EQ(r.k_bb.norm(), 0.0);
  const CableResponse z = EvaluateCable(Vec3::Zero(), Vec3::Zero(), 1e8, 1.0);  // degenerate: no division by zero
  EXPECT_TRUE(z.slack);
}

TEST(FemElements, CableTensionLaw) {
  // N = EA (L - L0) / L0 exactly.
  const CableResponse r = EvaluateCable(Vec3::Zero(), Vec3(0, 0, 11.0), 1.365e8, 10.991947291);
  EXPECT_NEAR(r.tension_n, 1.365e8 * (11.0 - 10.991947291) / 10.991947291, 1e-7);
}

Beam TestBeam() {
  Beam b;
  b.e_pa = 2.06e11;
  b.g_pa = 7.9e10;
  b.area_m2 = 0.4;
  b.i_z_m4 = 12;
  b.i_y_m4 = 2.5;
  b.j_m4 = 2;
  b.alpha_per_k = 1.2e-5;
  return b;
}

TEST(FemElements, BeamStiffnessIsSymmetricWithSixRigidModes) {
  const Beam b = TestBeam();
  const Vec3 xi(250.4, 0, -166), xj(249.9, 10.5, -166);
  const Mat12 k = BeamStiffness(b, xi, xj);
  EXPECT_LE((k - k.transpose()).norm(), 1e-12 * k.norm());
  Eigen::SelfAdjointEigenSolver<Mat12> es(k);
  int zero = 0;
  for (int i = 0; i < 12; ++i) zero += std::abs(es.eigenvalues()[i]) < 1e-9 * es.eigenvalues().maxCoeff();
  EXPECT_EQ(zero, 6);
  EXPECT_GT(es.eigenvalues()[6], 0);
  // Rigid rotation about z through node i: u = w x (x - xi), rotation w.
  Vec12 ur = Vec12::Zero();
  const Vec3 w(0, 0, 1e-3);
  ur.segment<3>(0) = Vec3::Zero();
  ur.segment<3>(3) = w;
  ur.segment<3>(6) = w.cross(xj - xi);
  ur.segment<3>(9) = w;
  EXPECT_LE((k * ur).norm(), 1e-9 * k.norm() * ur.norm());
}

TEST(FemElements, BeamCantileverTipDeflection) {
  // Cantilever along x, tip load P along the local z (vertical): w = P L^3 / (3 E I_z).
  const Beam b = TestBeam();
  const double l = 10.0, p = 1e6;
  const Mat12 k = BeamStiffness(b, Vec3::Zero(), Vec3(l, 0, 0));
  const Eigen::Matrix<double, 6, 6> kjj = k.block<6, 6>(6, 6);
  Eigen::Matrix<double, 6, 1> f = Eigen::Matrix<double, 6, 1>::Zero();
  f[2] = p;
  const Eigen::Matrix<double, 6, 1> u = kjj.ldlt().solve(f);
  EXPECT_NEAR(u[2], p * l * l * l / (3 * b.e_pa * b.i_z_m4), 1e-12);
  f.setZero();
  f[1] = p;  // lateral
  const Eigen::Matrix<double, 6, 1> v = kjj.ldlt().solve(f);
  EXPECT_NEAR(v[1], p * l * l * l / (3 * b.e_pa * b.i_y_m4), 1e-12);
}

TEST(FemElements, BeamThermalForceIsRestrainedExpansion) {
  const Beam b = TestBeam();
  const Vec12 f = BeamThermalForce(b, Vec3::Zero(), Vec3(0, 7, 0), -30.0);
  EXPECT_NEAR(f[7], b.e_pa * b.area_m2 * b.alpha_per_k * -30.0, 1e-6);
  EXPECT_NEAR(f[1], -f[7], 1e-9);
}

}  // namespace
}  // namespace fastcal::fem
