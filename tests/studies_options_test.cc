// The studies' options name the offending field.
#include "studies/error_study.h"

#include <gtest/gtest.h>

#include <cmath>

namespace fastcal::studies {
namespace {

TEST(StudiesOptions, ErrorStudyOptionsCheckNamesTheField) {
  std::string why;
  ErrorStudyOptions o;
  EXPECT_TRUE(o.Check(&why)) << why;
  o.triangle = -1;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("triangle"), std::string::npos) << why;
  o = ErrorStudyOptions{};
  o.temperature_apexes = 4;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("temperature_apexes"), std::string::npos) << why;
  o = ErrorStudyOptions{};
  o.between_knots_c = {7.5, NAN};
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("between_knots_c"), std::string::npos) << why;
  o = ErrorStudyOptions{};
  o.temperature_c = INFINITY;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("temperature_c"), std::string::npos) << why;
}

}  // namespace
}  // namespace fastcal::studies
