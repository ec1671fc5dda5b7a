// The one rule for a database's temperature list (database/temperature_list.h) agrees
// with the natural cubic spline that interpolates in temperature: every list of two or
// more values the rule accepts is accepted by NaturalCubicSpline (uniform or not), and
// every bad list gets a message naming the index and value.
#include "database/temperature_list.h"
#include "interp/temperature_spline.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace fastcal::database {
namespace {

static_assert(kMaxTemperatures == interp::NaturalCubicSpline::kMaxKnots, "the rule and the spline must agree on the size");

std::string Why(const std::vector<double>& t, double lo = -20, double hi = 50) {
  std::string why;
  EXPECT_FALSE(CheckTemperatureList(t, lo, hi, &why));
  return why;
}

TEST(DatabaseTemperatureList, AcceptsWhatTheSplineAccepts) {
  for (const std::vector<double>& t :
       std::vector<std::vector<double>>{{20}, {-10, -5, 0, 5, 10, 15, 20, 25, 30, 35, 40}, {-10, 0, 5, 7.5, 40}, {-20, 50}, {0, 1e-9}}) {
    std::string why;
    EXPECT_TRUE(CheckTemperatureList(t, -20, 50, &why)) << why;
    if (t.size() >= 2) {
      const interp::NaturalCubicSpline spline(t);  // throws on a list it does not take
      std::vector<double> w;
      EXPECT_EQ(spline.Weights(t.back(), &w), interp::SplineStatus::kOk);
    }
  }
}

TEST(DatabaseTemperatureList, RefusesWithTheIndexAndValue) {
  EXPECT_EQ(Why({}), "the temperature list is empty (need at least one temperature)");
  EXPECT_NE(Why({0, 5, 5}).find("temperatures_c[2] = 5 degC is not above temperatures_c[1] = 5 degC"), std::string::npos);
  EXPECT_NE(Why({0, 5, 5}).find("uniform spacing is not required"), std::string::npos);
  EXPECT_NE(Why({10, 0}).find("temperatures_c[1] = 0 degC is not above"), std::string::npos);
  EXPECT_EQ(Why({0, std::nan("")}), "temperatures_c[1] = nan is not finite");
  EXPECT_EQ(Why({0, std::numeric_limits<double>::infinity()}), "temperatures_c[1] = inf is not finite");
  EXPECT_EQ(Why({-25, 0}), "temperatures_c[0] = -25 degC is outside the model's temperature range [-20, 50] degC");
  EXPECT_EQ(Why({0, 50.5}), "temperatures_c[1] = 50.5 degC is outside the model's temperature range [-20, 50] degC");
  std::vector<double> many(kMaxTemperatures + 1);
  for (size_t i = 0; i < many.size(); ++i) many[i] = -20 + 0.01 * static_cast<double>(i);
  EXPECT_NE(Why(many).find("2001 values, more than the 2000"), std::string::npos);
  many.pop_back();
  EXPECT_TRUE(CheckTemperatureList(many, -20, 50, nullptr));
}

// Where the spline refuses, the rule refuses too (no list the rule passes that the
// spline would reject: the converse of the first test on its failure cases).
TEST(DatabaseTemperatureList, RefusesWhatTheSplineRefuses) {
  for (const std::vector<double>& t : std::vector<std::vector<double>>{{0, 0}, {5, 0}, {0, std::nan("")}, {0, 5, 5, 10}}) {
    EXPECT_THROW(interp::NaturalCubicSpline{t}, std::invalid_argument);
    EXPECT_FALSE(CheckTemperatureList(t, -100, 100, nullptr));
  }
}

// The one command-line syntax: FIRST:STEP:LAST or a comma list; malformed text is an
// error naming the flag and the text.
TEST(DatabaseTemperatureList, ParsesBothSyntaxes) {
  EXPECT_EQ(ParseTemperatureList("--t", "-10:5:40"), (std::vector<double>{-10, -5, 0, 5, 10, 15, 20, 25, 30, 35, 40}));
  EXPECT_EQ(ParseTemperatureList("--t", "10:10:30"), (std::vector<double>{10, 20, 30}));
  EXPECT_EQ(ParseTemperatureList("--t", "-10, 0,5.5"), (std::vector<double>{-10, 0, 5.5}));
  EXPECT_EQ(ParseTemperatureList("--t", "20"), (std::vector<double>{20}));
  auto message = [](const std::string& text) {
    try {
      ParseTemperatureList("--temperatures-c", text);
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("(no error)");
  };
  EXPECT_NE(message("10:5").find("--temperatures-c '10:5': give FIRST:STEP:LAST or a comma list"), std::string::npos) << message("10:5");
  EXPECT_NE(message("1:2:3:4").find("give FIRST:STEP:LAST"), std::string::npos);
  EXPECT_NE(message("0:1:2,3").find("give FIRST:STEP:LAST"), std::string::npos);
  EXPECT_NE(message("10:0:20").find("--temperatures-c '10:0:20'"), std::string::npos) << message("10:0:20");
  EXPECT_NE(message("10:3:20").find("--temperatures-c '10:3:20'"), std::string::npos) << message("10:3:20");
  EXPECT_NE(message("a:1:2").find("--temperatures-c"), std::string::npos) << message("a:1:2");
  EXPECT_NE(message("1,,2").find("--temperatures-c"), std::string::npos) << message("1,,2");
  EXPECT_NE(message("").find("--temperatures-c"), std::string::npos) << message("");
}

}  // namespace
}  // namespace fastcal::database
