// The service's limits from a database's model text and its strict request parsing.
#include "service/json_number.h"
#include "service/request.h"
#include "service/safety_limits.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>

namespace fastcal::service {
namespace {

using nlohmann::json;

TEST(ServiceLimits, DefaultsWhenTheModelTextHasNone) {
  const SafetyLimits s = ResolveLimits("", LimitDefaults{});
  EXPECT_EQ(s.stroke_min_m, -0.6);
  EXPECT_EQ(s.stroke_max_m, 0.6);
  EXPECT_EQ(s.speed_tracking_max_m_per_s, 0.0008);
  EXPECT_EQ(s.speed_slewing_max_m_per_s, 0.0016);
  EXPECT_EQ(s.stroke_source, "options");
  // The project's model file (stroke range, no speeds yet): strokes from the model.
  const SafetyLimits m = ResolveLimits(
      "[actuator]\nstroke_min = { value = -0.6, unit = \"m\", source = \"published\" }\n"
      "stroke_max = { value = 0.6, unit = \"m\", source = \"published\" }\n",
      LimitDefaults{-0.1, 0.1, 0.001, 0.002});
  EXPECT_EQ(m.stroke_source, "model");
  EXPECT_EQ(m.stroke_max_m, 0.6);
  EXPECT_EQ(m.speed_source, "options");
  EXPECT_EQ(m.speed_tracking_max_m_per_s, 0.001);
}

TEST(ServiceLimits, UnitsAreConvertedAndBadValuesNamed) {
  const SafetyLimits s = ResolveLimits(
      "[actuator]\nstroke_min = { value = -550, unit = \"mm\" }\nstroke_max = 0.55\n"
      "speed_tracking_max = { value = 0.8, unit = \"mm/s\" }\nspeed_slewing_max = { value = 0.0016, unit = \"m/s\" }\n",
      LimitDefaults{});
  EXPECT_DOUBLE_EQ(s.stroke_min_m, -0.55);
  EXPECT_DOUBLE_EQ(s.stroke_max_m, 0.55);
  EXPECT_DOUBLE_EQ(s.speed_tracking_max_m_per_s, 0.0008);
  EXPECT_EQ(s.speed_source, "model");
  auto message = [](const std::string& text) {
    try {
      ResolveLimits(text, LimitDefaults{});
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message("[actuator]\nstroke_min = { value = -1, unit = \"ft\" }\nstroke_max = 1\n").find("unit 'ft'"), std::string::npos);
  EXPECT_NE(message("[actuator]\nstroke_min = -1\n").find("only one of"), std::string::npos);
  EXPECT_NE(message("[actuator]\nstroke_min = 1\nstroke_max = -1\n").find("stroke_min_m"), std::string::npos);
  EXPECT_NE(message("[actuator]\nspeed_tracking_max = 0.002\nspeed_slewing_max = 0.001\n").find("speed_slewing_max_m_per_s"),
            std::string::npos);
  EXPECT_NE(message("[actuator]\nstroke_min = \"low\"\nstroke_max = 1\n").find("stroke_min"), std::string::npos);
  EXPECT_NE(message("[actuator\n").find("not TOML"), std::string::npos);
  std::string why;
  EXPECT_FALSE((LimitDefaults{0, 1, -1, 1}).Check(&why));
  EXPECT_NE(why.find("speed_tracking_max_m_per_s"), std::string::npos);
}

TEST(ServiceRequest, ParsesAValidQueryAndRefusesEachBadField) {
  QueryRequest q;
  std::string why;
  ASSERT_TRUE(ParseQuery(json::parse(R"({"azimuth_deg": 12.5, "zenith_deg": 20, "temperature_c": -3, "method": "initial",
                                         "weights": true, "stream": "a.b-1", "time_s": 5, "motion": "slewing"})"),
                         3, &q, &why))
      << why;
  EXPECT_EQ(q.azimuth_deg, 12.5);
  EXPECT_EQ(q.method, interp::Method::kInitial);
  EXPECT_TRUE(q.weights && q.slewing);
  EXPECT_EQ(*q.time_s, 5);
  QueryRequest qe;
  ASSERT_TRUE(ParseQuery(json::parse(R"({"azimuth_deg": 1, "zenith_deg": 1, "temperature_c": 1, "method": "edge-model"})"), 3, &qe, &why))
      << why;
  EXPECT_EQ(qe.method, interp::Method::kEdgeModel);
  const std::vector<std::pair<std::string, std::string>> bad = {
      {R"([1, 2])", "JSON object"},
      {R"({"zenith_deg": 1, "temperature_c": 1})", "'azimuth_deg' is missing"},
      {R"({"azimuth_deg": "1", "zenith_deg": 1, "temperature_c": 1})", "must be a number"},
      {R"({"azimuth_deg": 1, "zenith_deg": 91, "temperature_c": 1})", "'zenith_deg' = 91"},
      {R"({"azimuth_deg": 1e300, "zenith_deg": 1, "temperature_c": 1})", "outside"},
      {R"({"azimuth_deg": 1, "zenith_deg": 1, "temperature_c": 1, "methd": "initial"})", "unknown field 'methd'"},
      {R"({"azimuth_deg": 1, "zenith_deg": 1, "temperature_c": 1, "method": "best"})", "'method'"},
      {R"({"azimuth_deg": 1, "zenith_deg": 1, "temperature_c": 1, "weights": 1})", "true or false"},
      {R"({"azimuth_deg": 1, "zenith_deg": 1, "temperature_c": 1, "stream": "a b"})", "'stream'"},
      {R"({"azimuth_deg": 1, "zenith_deg": 1, "temperature_c": 1, "previous": {"strokes_m": [1, 2], "time_s": 0}, "time_s": 1})",
       "has 2 values"},
      {R"({"azimuth_deg": 1, "zenith_deg": 1, "temperature_c": 1, "previous": {"strokes_m": [1, 2, 3], "time_s": 0}})", "required"},
      {R"({"azimuth_deg": 1, "zenith_deg": 1, "temperature_c": 1, "previous": {"strokes_m": [1, null, 3], "time_s": 0}, "time_s": 1})",
       "[1]"},
  };
  for (const auto& [text, expect] : bad) {
    EXPECT_FALSE(ParseQuery(json::parse(text), 3, &q, &why)) << text;
    EXPECT_NE(why.find(expect), std::string::npos) << text << " -> " << why;
  }
  // JSON itself has no NaN or Infinity: the parser refuses them before ParseQuery.
  EXPECT_TRUE(json::parse(R"({"azimuth_deg": NaN})", nullptr, false).is_discarded());
  json inf = json::parse(R"({"azimuth_deg": 1, "zenith_deg": 1, "temperature_c": 1})");
  inf["temperature_c"] = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(ParseQuery(inf, 3, &q, &why));
}

TEST(ServiceRequest, QueryStringsBatchesAndReloadNames) {
  QueryRequest q;
  std::string why;
  EXPECT_TRUE(ParseQueryParams({{"azimuth_deg", "1.5"}, {"zenith_deg", "2"}, {"temperature_c", "-1e1"}}, &q, &why)) << why;
  EXPECT_EQ(q.temperature_c, -10);
  EXPECT_FALSE(ParseQueryParams({{"azimuth_deg", "1.5x"}, {"zenith_deg", "2"}, {"temperature_c", "1"}}, &q, &why));
  EXPECT_FALSE(ParseQueryParams({{"azimuth_deg", "nan"}, {"zenith_deg", "2"}, {"temperature_c", "1"}}, &q, &why));
  EXPECT_FALSE(ParseQueryParams({{"azimuth_deg", "1"}, {"azimuth_deg", "2"}, {"zenith_deg", "2"}, {"temperature_c", "1"}}, &q, &why));
  EXPECT_NE(why.find("more than once"), std::string::npos);
  BatchRequest b;
  EXPECT_TRUE(
      ParseBatch(json::parse(R"({"queries": [{"azimuth_deg": 1, "zenith_deg": 1, "temperature_c": 1}], "weights": true})"), 4, &b, &why));
  EXPECT_TRUE(b.queries[0].weights);
  EXPECT_FALSE(ParseBatch(json::parse(R"({"queries": []})"), 4, &b, &why));
  EXPECT_FALSE(
      ParseBatch(json::parse(R"({"queries": [{"azimuth_deg": 1, "zenith_deg": 1, "temperature_c": 1, "stream": "x"}]})"), 4, &b, &why));
  EXPECT_NE(why.find("queries[0]"), std::string::npos);
  ReloadRequest r;
  EXPECT_TRUE(ParseReload(nullptr, &r, &why));
  EXPECT_TRUE(ParseReload(json::parse(R"({"file": "db-2.h5", "force": true})"), &r, &why));
  EXPECT_TRUE(r.force);
  for (const char* name : {"../x.h5", "/etc/passwd", "a/b.h5", "..", "."})
    EXPECT_FALSE(ParseReload(json{{"file", name}}, &r, &why)) << name;
  EXPECT_TRUE(IsPlainFileName("fast-2024.h5"));
  EXPECT_FALSE(IsPlainFileName(std::string(256, 'a')));
}

// The JSON numbers of the answers read back to the same float64, bit for bit, over the
// whole range (the fixed-point path, 1e-5 <= |x| < 1e5, and fmt's beyond), at the
// edges of the path and at powers of ten, where the digit count is corrected.
TEST(ServiceLimits, JsonNumbersReadBackExactly) {
  std::mt19937_64 rng(14);
  std::uniform_real_distribution<double> exponent(-9, 9);
  std::vector<double> xs = {0.0,
                            -0.0,
                            1e-5,
                            -1e-5,
                            std::nextafter(1e-5, 0.0),
                            std::nextafter(1e5, 0.0),
                            1e5,
                            0.1,
                            0.5,
                            1,
                            3,
                            -0.25,
                            0.6,
                            -0.6,
                            1.0 / 3,
                            123.456,
                            99999.999999999985,
                            9.9999999999999995e-6,
                            5e-324,
                            1.7976931348623157e308};
  for (int p = -8; p <= 8; ++p)
    for (const double f : {1.0, 1.0 + 1e-15, 1.0 - 1e-16})
      for (const int sign : {1, -1}) {
        xs.push_back(sign * f * std::pow(10.0, p));
        xs.push_back(std::nextafter(xs.back(), 0.0));
        xs.push_back(std::nextafter(xs.back(), 1e300));
      }
  for (int k = 0; k < 300000; ++k) {
    const double x = std::pow(10.0, exponent(rng)) * (rng() % 2 ? 1 : -1);
    xs.push_back(x);
  }
  for (int k = 0; k < 100000; ++k) {  // random bit patterns in the fixed-point path's binades
    std::uint64_t bits =
        (rng() & ((std::uint64_t{1} << 52) - 1)) | (std::uint64_t{1006 + rng() % 34} << 52) | (rng() % 2 ? std::uint64_t{1} << 63 : 0);
    double x;
    std::memcpy(&x, &bits, sizeof x);
    xs.push_back(x);
  }
  char buf[kMaxJsonNumberChars + 1];
  int bad = 0;
  for (const double x : xs) {
    char* end = WriteJsonNumber(buf, x);
    ASSERT_LE(end - buf, kMaxJsonNumberChars);
    *end = 0;
    const double back = std::strtod(buf, nullptr);
    if (std::memcmp(&back, &x, sizeof x) != 0 && !(x == 0 && back == 0)) {
      if (++bad < 10) ADD_FAILURE() << fmt::format("{} written as '{}' reads back as {}", x, buf, back);
    }
    const json j = json::parse(buf, nullptr, false);  // a JSON number, the same value
    if (!j.is_number() || j.get<double>() != x) {
      if (++bad < 10) ADD_FAILURE() << "'" << buf << "' is not the JSON number " << x;
    }
  }
  EXPECT_EQ(bad, 0) << "of " << xs.size();
  auto text = [&](double x) { return std::string(buf, WriteJsonNumber(buf, x)); };
  EXPECT_EQ(text(3.0), "3");
  EXPECT_EQ(text(-0.25), "-0.25");
  EXPECT_EQ(text(0.1), "0.10000000000000001");
  EXPECT_EQ(text(-0.6), "-0.59999999999999998");
  EXPECT_EQ(text(0.0), "0");
}

}  // namespace
}  // namespace fastcal::service
