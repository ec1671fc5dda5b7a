#include "util/parse.h"

#include <gtest/gtest.h>

#include <stdexcept>
#include <string>

namespace fastcal::util {
namespace {

// The message of the error ParseDoubleList throws ("" if it does not throw).
std::string ErrorOf(const std::string& text) {
  try {
    ParseDoubleList("--x-c", text);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

TEST(UtilParse, ReadsACommaList) {
  EXPECT_EQ(ParseDoubleList("--x-c", "5,10,15"), (std::vector<double>{5, 10, 15}));
  EXPECT_EQ(ParseDoubleList("--x-c", "-1.5e-3"), (std::vector<double>{-1.5e-3}));
  EXPECT_EQ(ParseDoubleList("--x-c", "0.1,0.2"), (std::vector<double>{0.1, 0.2}));  // exactly stod's doubles
}

TEST(UtilParse, AllowsSpacesAroundItems) { EXPECT_EQ(ParseDoubleList("--x-c", " 1, 2 ,\t3 "), (std::vector<double>{1, 2, 3})); }

TEST(UtilParse, RefusesEmptyTextAndEmptyItems) {
  EXPECT_NE(ErrorOf("").find("--x-c: no values"), std::string::npos);
  EXPECT_NE(ErrorOf("  ").find("--x-c: no values"), std::string::npos);
  for (const char* t : {"1,,2", "1,2,", ",1", "1, ,2"}) {
    const std::string e = ErrorOf(t);
    EXPECT_NE(e.find("--x-c: an empty item"), std::string::npos) << t << ": " << e;
    EXPECT_NE(e.find(std::string("(in '") + t + "')"), std::string::npos) << e;
  }
}

TEST(UtilParse, RefusesNonNumbersNamingTheItem) {
  EXPECT_EQ(ErrorOf("1,x,3"), "--x-c: 'x' is not a finite number (in '1,x,3')");
  EXPECT_EQ(ErrorOf("1.5abc"), "--x-c: '1.5abc' is not a finite number (in '1.5abc')");
  EXPECT_EQ(ErrorOf("1 2"), "--x-c: '1 2' is not a finite number (in '1 2')");
  EXPECT_EQ(ErrorOf("1e999"), "--x-c: '1e999' is not a finite number (in '1e999')");  // out of range
}

TEST(UtilParse, RefusesNonFiniteValues) {
  for (const char* t : {"nan", "NaN", "inf", "-inf", "1,infinity"})
    EXPECT_NE(ErrorOf(t).find("is not a finite number"), std::string::npos) << t;
}

TEST(UtilParse, OneNumber) {
  EXPECT_EQ(ParseDouble("--step", " 2.5 "), 2.5);
  EXPECT_THROW(ParseDouble("--step", ""), std::runtime_error);
  try {
    ParseDouble("--step", "two", "0:two:10");
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(), "--step: 'two' is not a finite number (in '0:two:10')");
  }
}

}  // namespace
}  // namespace fastcal::util
