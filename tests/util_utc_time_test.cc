#include "util/utc_time.h"

#include <gtest/gtest.h>

#include <ctime>
#include <regex>
#include <string>

namespace fastcal::util {
namespace {

TEST(UtilUtcTime, WritesNowAsIso8601InUtc) {
  const std::time_t before = std::time(nullptr);
  const std::string now = UtcNow();
  const std::time_t after = std::time(nullptr);
  ASSERT_TRUE(std::regex_match(now, std::regex(R"(\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}Z)"))) << now;
  // Read back as UTC (timegm), it lies between the two clock readings.
  std::tm tm{};
  ASSERT_NE(strptime(now.c_str(), "%Y-%m-%dT%H:%M:%SZ", &tm), nullptr) << now;
  const std::time_t t = timegm(&tm);
  EXPECT_GE(t, before) << now;
  EXPECT_LE(t, after) << now;
}

}  // namespace
}  // namespace fastcal::util
