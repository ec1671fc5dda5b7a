// Trajectories on small synthetic databases (tracking/trajectory.h) against closed
// forms: strokes = S0 + S_G(P) + beta_a (T - 20) are reproduced exactly by the improved
// method (S_C is linear in T, zero in space), so every speed has an independent
// reference from geometry::GeometricStrokes. Also: the analytic derivative on a
// non-trivial interpolant against central differences, leaving the cap, slewing.
#include "tracking/trajectory.h"

#include "calib/database_header.h"
#include "database/database.h"
#include "geometry/paraboloid.h"
#include "mesh/layout_generator.h"
#include "tests/synthetic_database.h"
#include "tests/tracking_geometric_db.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>

namespace fastcal::tracking {
namespace {

namespace fs = std::filesystem;
constexpr double kDeg = M_PI / 180;

// A pointing table along the model-frame meridian azimuth 30 deg, zenith z(t) piecewise
// linear through the given knots.
PointingTable Meridian(const std::vector<double>& t_s, const std::vector<double>& zen_deg) {
  PointingTable t;
  t.origin = "synthetic";
  t.t_s = t_s;
  for (double z : zen_deg) t.enu.push_back(geometry::AxisFromPointing(30, z) * -1.0);  // identity frame: ENU = model
  return t;
}

TEST(TrackingTrajectory, SpeedsMatchTheClosedFormAndTheLimitIsFlaggedExactly) {
  const GeoDb g = MakeGeometricDb("trk_geo");
  const auto ip = interp::Interpolator::Open(g.path);
  // Zenith 5 -> 5.1 deg in 40 s (slow), 5.1 -> 5.4 deg in 20 s (fast), 5.4 -> 5.5 deg in 40 s.
  auto path = MakeTablePath(Meridian({0, 40, 60, 100}, {5, 5.1, 5.4, 5.5}));
  TrackOptions o;
  o.duration_s = 100;
  o.step_s = 0.5;
  o.speed_limit_m_s = 0.0008;
  std::vector<TrackStep> steps;
  const TrackSummary s = Track(*ip, *path, TemperatureProfile(15.0), Eigen::Matrix3d::Identity(), o, &steps);
  ASSERT_EQ(s.steps, 201);
  ASSERT_EQ(s.refused_steps, 0);
  // Reference FD speeds from the closed form (no interpolator).
  auto pref = MakeTablePath(Meridian({0, 40, 60, 100}, {5, 5.1, 5.4, 5.5}));
  int flagged_ref = 0, mismatches = 0;
  double worst_fd = 0, worst_an = 0, vmax = 0;
  for (int k = 0; k + 1 < s.steps; ++k) {
    const Eigen::VectorXd s0 = ClosedForm(g, pref->At(k * 0.5).enu, 15), s1 = ClosedForm(g, pref->At((k + 1) * 0.5).enu, 15);
    const double v = (s1 - s0).cwiseAbs().maxCoeff() / 0.5;
    vmax = std::max(vmax, v);
    worst_fd = std::max(worst_fd, std::abs(v - steps[k].fd_max_speed_m_s));
    const bool over = v > o.speed_limit_m_s;
    flagged_ref += over;
    mismatches += over != ((steps[k].flags & kFlagSpeedLimit) != 0);
    // Analytic: central difference of the closed form at t_k (h = 1e-3 s; at the
    // table's knots the rate jumps, skip them).
    const double t = k * 0.5;
    if (std::abs(t - 40) > 0.01 && std::abs(t - 60) > 0.01 && k > 0) {
      const double hh = 1e-3;
      const Eigen::VectorXd d = (ClosedForm(g, pref->At(t + hh).enu, 15) - ClosedForm(g, pref->At(t - hh).enu, 15)) / (2 * hh);
      worst_an = std::max(worst_an, std::abs(d.cwiseAbs().maxCoeff() - steps[k].analytic_max_speed_m_s));
    }
  }
  std::printf("largest speed %.4g mm/s; %d of %d steps over the limit; |FD - closed form| %.3g m/s, |analytic - closed form| %.3g m/s\n",
              vmax * 1e3, flagged_ref, s.steps - 1, worst_fd, worst_an);
  EXPECT_GT(flagged_ref, 20);            // the fast leg crosses the limit
  EXPECT_LT(flagged_ref, s.steps - 60);  // the slow legs do not
  EXPECT_EQ(mismatches, 0);
  EXPECT_LE(worst_fd, 1e-12);              // the interpolant is exact here (rounding only)
  EXPECT_LE(worst_an, 1e-9);               // central-difference error of the reference
  ASSERT_EQ(s.speed_exceeded.size(), 1u);  // one run: the fast leg, steps [80, 120)
  EXPECT_NEAR(s.speed_exceeded[0].start_s, 40, 1e-9);
  EXPECT_NEAR(s.speed_exceeded[0].end_s, 59.5, 1e-9);
  fs::remove(g.path);
}

TEST(TrackingTrajectory, TemperatureDriftGivesTheClosedFormSpeed) {
  const GeoDb g = MakeGeometricDb("trk_temp");
  const auto ip = interp::Interpolator::Open(g.path);
  auto path = MakeFixedPath(0, 12);
  // T = 5 + 0.01 t (a linear table: its natural spline is the line).
  const TemperatureProfile temp({0, 600, 1200}, {5, 11, 17}, "synthetic");
  TrackOptions o;
  o.duration_s = 1000;
  o.step_s = 10;
  std::vector<TrackStep> steps;
  const TrackSummary s = Track(*ip, *path, temp, Eigen::Matrix3d::Identity(), o, &steps);
  // Every actuator moves at beta_a * 0.01 K/s: the largest is 1e-4 * 0.01 = 1e-6 m/s.
  EXPECT_NEAR(s.max_fd_speed_m_s, 1e-6, 1e-15);
  EXPECT_NEAR(s.max_analytic_speed_m_s, 1e-6, 1e-13);  // single-precision spline moments (here ~0)
  EXPECT_EQ(s.max_fd_speed_actuator, 0);
  EXPECT_EQ(s.speed_limit_steps, 0);
  fs::remove(g.path);
}

TEST(TrackingTrajectory, LeavingTheCapIsRefusedFromThatInstantWithTheReason) {
  const GeoDb g = MakeGeometricDb("trk_cap");
  const auto ip = interp::Interpolator::Open(g.path);
  auto path = MakeTablePath(Meridian({0, 100}, {35, 45}));  // crosses 40 deg at t = 50 s
  TrackOptions o;
  o.duration_s = 100;
  o.step_s = 1;
  std::vector<TrackStep> steps;
  const TrackSummary s = Track(*ip, *path, TemperatureProfile(20.0), Eigen::Matrix3d::Identity(), o, &steps);
  ASSERT_EQ(s.refused.size(), 1u);
  EXPECT_NEAR(s.refused[0].start_s, 51, 1e-9);  // zenith 40.1 deg; at t = 50 exactly 40 (on the rim: inside)
  EXPECT_NEAR(s.refused[0].end_s, 100, 1e-9);
  EXPECT_EQ(s.refused[0].reason, "apex outside the calibrated cap");
  EXPECT_NEAR(s.time_in_cap_s, 50, 1e-9);               // steps 0..50 inside
  EXPECT_TRUE(std::isnan(steps[50].fd_max_speed_m_s));  // no speed into a refused step
  EXPECT_TRUE(steps[50].flags & kFlagOutsideFullAperture);
  fs::remove(g.path);
}

// Released nodes and the temperature range: a track over the synthetic database's
// point 1 (whose entry at 20 degC has a released actuator) while the temperature drifts
// out of the database's range (0..30 degC) is flagged and then refused with the reason.
TEST(TrackingTrajectory, ReleasedNodesAndTheTemperatureRangeAreReported) {
  const interp::SyntheticDb db = interp::MakeSynthetic("trk_rel");
  const auto ip = interp::Interpolator::Open(db.path);
  const Eigen::Vector3d p1 = db.header.layout.points[1].direction;  // an axis
  PointingTable t;
  t.origin = "synthetic";
  t.t_s = {0, 100};
  t.enu = {-p1, -p1};
  auto path = MakeTablePath(t);
  const TemperatureProfile temp({0, 100}, {25, 35}, "synthetic");  // 30 degC at t = 50 s
  TrackOptions o;
  o.duration_s = 100;
  o.step_s = 1;
  std::vector<TrackStep> steps;
  const TrackSummary s = Track(*ip, *path, temp, Eigen::Matrix3d::Identity(), o, &steps);
  ASSERT_EQ(s.released.size(), 1u);
  EXPECT_NEAR(s.released[0].start_s, 0, 1e-9);
  EXPECT_NEAR(s.released[0].end_s, 50, 1e-9);
  EXPECT_EQ(steps[0].released_count, 1);
  ASSERT_EQ(s.refused.size(), 1u);
  EXPECT_NEAR(s.refused[0].start_s, 51, 1e-9);
  EXPECT_EQ(s.refused[0].reason, "temperature outside the database range");
  ASSERT_FALSE(s.warnings.empty());
  EXPECT_NE(s.warnings[0].find("temperature 30.1 degC is outside the database range [0, 30] degC"), std::string::npos) << s.warnings[0];
  fs::remove(db.path);
}

// On a non-trivial interpolant (noise per entry, released nodes, temperature curvature)
// the analytic derivative equals central differences of the query inside triangles,
// and FD speeds approach the trapezoid of the analytic ones as O(step^2).
TEST(TrackingTrajectory, AnalyticRateMatchesCentralDifferencesOfTheQuery) {
  const interp::SyntheticDb db = interp::MakeSynthetic("trk_rate");
  const auto ip = interp::Interpolator::Open(db.path);
  const Eigen::Vector3d axis0 = geometry::AxisFromPointing(30, 15);
  const Eigen::Vector3d w(0.3e-3, -0.2e-3, 0.1e-3);  // rad/s, apex rotates about w
  auto axis_at = [&](double t) { return Eigen::Vector3d(Eigen::AngleAxisd(w.norm() * t, w.normalized()) * axis0); };
  const double t_rate = 0.02;
  double worst = 0, scale = 0;
  interp::QueryResult r, rp, rm;
  Eigen::VectorXd v;
  for (double t = 0; t < 20; t += 0.37) {
    for (const auto method : {interp::Method::kImproved, interp::Method::kInitial}) {
      ip->QueryRateInto(axis_at(t), w.cross(axis_at(t)), 12 + t_rate * t, t_rate, method, &r, &v);
      ASSERT_TRUE(r.ok()) << r.message;
      const double h = 1e-4;
      ip->QueryAxisInto(axis_at(t + h), 12 + t_rate * (t + h), method, &rp);
      ip->QueryAxisInto(axis_at(t - h), 12 + t_rate * (t - h), method, &rm);
      if (rp.triangle != r.triangle || rm.triangle != r.triangle) continue;
      const Eigen::VectorXd cd = (rp.strokes_m - rm.strokes_m) / (2 * h);
      worst = std::max(worst, (cd - v).cwiseAbs().maxCoeff());
      scale = std::max(scale, v.cwiseAbs().maxCoeff());
    }
  }
  std::printf("analytic vs central difference: %.3g m/s (largest rate %.3g m/s)\n", worst, scale);
  EXPECT_LE(worst, 1e-9 + 1e-6 * scale);
  fs::remove(db.path);
}

TEST(TrackingTrajectory, FiniteDifferencesConvergeToTheAnalyticSpeedAsStepSquared) {
  const interp::SyntheticDb db = interp::MakeSynthetic("trk_conv");
  const auto ip = interp::Interpolator::Open(db.path);
  double prev = 0;
  for (double step : {2.0, 1.0, 0.5}) {
    auto path = MakeTablePath(Meridian({0, 100}, {14.5, 15.5}));
    TrackOptions o;
    o.duration_s = 100;
    o.step_s = step;
    std::vector<TrackStep> steps;
    const TrackSummary s = Track(*ip, *path, TemperatureProfile(13.0), Eigen::Matrix3d::Identity(), o, &steps);
    ASSERT_EQ(s.refused_steps, 0);
    std::printf(
        "step %.2f s: FD vs analytic %.3g m/s within triangles (%d edge crossings: %.3g m/s; %d steps with a node crossing the "
        "aperture rim: %.3g m/s), largest speed %.3g m/s\n",
        step, s.fd_vs_analytic_within_m_s, s.edge_crossings, s.fd_vs_analytic_across_m_s, s.aperture_rim_crossings,
        s.fd_vs_analytic_rim_m_s, s.max_fd_speed_m_s);
    if (prev > 0) {
      EXPECT_GT(prev / s.fd_vs_analytic_within_m_s, 3.0);  // ~4 for O(step^2)
    }
    EXPECT_LE(s.fd_vs_analytic_within_m_s, 1e-6 * s.max_fd_speed_m_s);  // measured 4e-7 at 2 s
    prev = s.fd_vs_analytic_within_m_s;
  }
  fs::remove(db.path);
}

TEST(TrackingTrajectory, SlewKeepsTheLimitAndIsNoShorterThanTheStraightLine) {
  const GeoDb g = MakeGeometricDb("trk_slew");
  const auto ip = interp::Interpolator::Open(g.path);
  const Eigen::Vector3d from = -geometry::AxisFromPointing(30, 5), to = -geometry::AxisFromPointing(200, 20);
  SlewOptions o;
  o.temperature_c = 20;
  std::vector<SlewCommand> cmds;
  std::vector<Eigen::VectorXd> strokes;
  const SlewSummary s = Slew(*ip, from, to, Eigen::Matrix3d::Identity(), o, &cmds, &strokes);
  ASSERT_TRUE(s.ok) << s.message;
  std::printf("%s\n", s.BriefReport().c_str());
  // The straight line: max |dS| / v, from the closed form.
  const double dmax = (ClosedForm(g, to, 20) - ClosedForm(g, from, 20)).cwiseAbs().maxCoeff();
  EXPECT_NEAR(s.linear_duration_s, dmax / o.speed_limit_m_s, 1e-9);
  EXPECT_GE(s.paraboloid_duration_s, s.linear_duration_s);  // no path beats the straight line
  EXPECT_LE(s.max_fd_speed_m_s, o.speed_limit_m_s * (1 + 1e-9));
  EXPECT_GT(s.max_fd_speed_m_s, 0.97 * o.speed_limit_m_s);  // and nearly uses it (the shortest)
  EXPECT_NEAR((strokes.back() - ClosedForm(g, to, 20)).cwiseAbs().maxCoeff(), 0, 1e-12);
  EXPECT_NEAR(s.duration_s, o.step_s * (s.commands - 1), 1e-12);
  EXPECT_GE(s.duration_s, s.paraboloid_duration_s);  // whole steps, resampled if a step exceeded the limit
  EXPECT_LT(s.duration_s, 1.001 * s.paraboloid_duration_s + o.step_s);
  // The cap is geodesically convex, so the great circle between two pointings in it stays
  // in it; a pointing outside is refused with the reason.
  const SlewSummary bad = Slew(*ip, from, -geometry::AxisFromPointing(100, 41), Eigen::Matrix3d::Identity(), o, &cmds, &strokes);
  EXPECT_FALSE(bad.ok);
  EXPECT_NE(bad.message.find("the end"), std::string::npos) << bad.message;
  o.path = SlewPath::kLinear;
  const SlewSummary lin = Slew(*ip, from, to, Eigen::Matrix3d::Identity(), o, &cmds, &strokes);
  ASSERT_TRUE(lin.ok);
  EXPECT_LE(lin.max_fd_speed_m_s, o.speed_limit_m_s * (1 + 1e-9));
  EXPECT_LT(lin.duration_s - lin.linear_duration_s, o.step_s);
  fs::remove(g.path);
}

}  // namespace
}  // namespace fastcal::tracking
