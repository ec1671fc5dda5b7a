// Discrete temperature grid helper.
#include <cmath>
#include <limits>
#include <stdexcept>

#include <gtest/gtest.h>

#include "mesh/temperature_grid.h"

namespace fastcal::mesh {
namespace {

TEST(MeshTemperatureGrid, DefaultIsMinus10To40Step5) {
  const std::vector<double> t = MakeTemperatureGrid();
  ASSERT_EQ(t.size(), 11u);
  for (int i = 0; i < 11; ++i) EXPECT_EQ(t[i], -10.0 + 5.0 * i);
  std::string why;
  EXPECT_TRUE(ValidateTemperatureGrid(t, &why)) << why;
}

TEST(MeshTemperatureGrid, FractionalStepEndsExactly) {
  TemperatureGridOptions o;
  o.first_c = 0.0;
  o.last_c = 1.0;
  o.step_c = 0.1;
  const std::vector<double> t = MakeTemperatureGrid(o);
  ASSERT_EQ(t.size(), 11u);
  EXPECT_EQ(t.back(), 1.0);
  std::string why;
  EXPECT_TRUE(ValidateTemperatureGrid(t, &why)) << why;
}

TEST(MeshTemperatureGrid, BadOptionsRefused) {
  TemperatureGridOptions o;
  o.step_c = 0.0;
  std::string why;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("step_c"), std::string::npos);
  o.step_c = 7.0;  // 50 / 7 not an integer
  EXPECT_FALSE(o.Check(&why));
  EXPECT_THROW(MakeTemperatureGrid(o), std::invalid_argument);
  o = TemperatureGridOptions();
  o.last_c = -20.0;
  EXPECT_FALSE(o.Check(&why));
}

TEST(MeshTemperatureGrid, ValidationNamesTheProblem) {
  std::string why;
  EXPECT_FALSE(ValidateTemperatureGrid({5.0}, &why));
  EXPECT_NE(why.find("at least 2"), std::string::npos);
  EXPECT_FALSE(ValidateTemperatureGrid({0, 5, 5, 10}, &why));
  EXPECT_NE(why.find("strictly increasing"), std::string::npos);
  EXPECT_NE(why.find("[2] = 5"), std::string::npos);
  EXPECT_FALSE(ValidateTemperatureGrid({0, 5, 10, 16}, &why));
  EXPECT_NE(why.find("uniformly spaced"), std::string::npos);
  EXPECT_FALSE(ValidateTemperatureGrid({0, std::nan(""), 10}, &why));
  EXPECT_NE(why.find("not finite"), std::string::npos);
  EXPECT_FALSE(ValidateTemperatureGrid({0, 5, std::numeric_limits<double>::infinity()}, &why));
  EXPECT_TRUE(ValidateTemperatureGrid({-10, -5}, &why));
}

}  // namespace
}  // namespace fastcal::mesh
