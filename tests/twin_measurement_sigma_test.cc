// The one measurement-sigma rule of the model update's observations
// (docs/digital-twin.md section 3) and the observation made from a site calibration.
#include "twin/model_update.h"
#include "twin/site_calibration.h"

#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

namespace fastcal::twin {
namespace {

TEST(TwinMeasurementSigma, IsTheNoiseOfTheAveragedMeasurement) {
  TwinConfig c;
  c.noise_sigma_m = 1e-3;
  EXPECT_DOUBLE_EQ(MeasurementSigma(c, 1), 1e-3);
  EXPECT_DOUBLE_EQ(MeasurementSigma(c, 4), 5e-4);
  EXPECT_DOUBLE_EQ(MeasurementSigma(c, 3), 1e-3 / std::sqrt(3.0));
  // A small noise stays itself (no floor: the rule the docs state).
  c.noise_sigma_m = 2e-5;
  EXPECT_DOUBLE_EQ(MeasurementSigma(c, 1), 2e-5);
  // A noise-free twin: a positive scale.
  c.noise_sigma_m = 0;
  EXPECT_DOUBLE_EQ(MeasurementSigma(c, 3), 1e-4);
  EXPECT_THROW(MeasurementSigma(c, 0), std::invalid_argument);
}

TEST(TwinMeasurementSigma, ObservationOfASiteCalibration) {
  TwinConfig c;
  c.noise_sigma_m = 1e-3;
  SiteCalibrationResult r;
  r.strokes_m = Eigen::VectorXd::Constant(3, 0.01);
  r.measured_m = {Vec3(1, 2, 3), Vec3(4, 5, 6), Vec3(7, 8, 9)};
  const ObservedState s = ObservationOf("p", r, 25.0, c, 4);
  EXPECT_EQ(s.label, "p");
  EXPECT_EQ(s.strokes_m, r.strokes_m);
  EXPECT_EQ(s.temperature_c, 25.0);
  ASSERT_EQ(s.measured_m.size(), 3u);
  EXPECT_EQ(s.measured_m[2], Vec3(7, 8, 9));
  EXPECT_TRUE(s.nodes.empty());
  EXPECT_DOUBLE_EQ(s.sigma_m, 5e-4);
}

}  // namespace
}  // namespace fastcal::twin
