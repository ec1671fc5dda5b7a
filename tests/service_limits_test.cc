// The service's limits from a database's model text and its strict request parsing.
#include "service/request.h"
#include "service/safety_limits.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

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

}  // namespace
}  // namespace fastcal::service
