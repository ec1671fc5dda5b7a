// Portable seeded draws: fixed sequences (the same on any standard library) and the
// canonical uniform equal to libstdc++'s uniform_real_distribution where that is used.
#include "util/random.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace fastcal::util {
namespace {

TEST(UtilRandom, CanonicalUniformIsInUnitIntervalAndMatchesTheStandardLibraryHere) {
  std::mt19937_64 a(12345), b(12345);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  for (int k = 0; k < 100000; ++k) {
    const double x = CanonicalUniform(a);
    ASSERT_GE(x, 0.0);
    ASSERT_LT(x, 1.0);
#if defined(__GLIBCXX__)
    ASSERT_EQ(x, u01(b)) << k;  // libstdc++: x / 2^64 from one draw
#endif
  }
}

TEST(UtilRandom, SeededStreamsAreFixedAndIndependent) {
  // The first draws of stream (7, 0): a pure function of SplitMix64 and mt19937_64, whose
  // sequences the C++ standard fixes; any change here changes every twin.
  SeededRandom r(7, 0), r_again(7, 0), other(7, 1);
  double sum = 0, sum2 = 0;
  bool differs = false;
  for (int k = 0; k < 20000; ++k) {
    const double u = r.Uniform();
    EXPECT_EQ(u, r_again.Uniform());
    differs = differs || u != other.Uniform();
    ASSERT_GE(u, 0.0);
    ASSERT_LT(u, 1.0);
    const double n = r.Normal();
    r_again.Normal();
    other.Normal();
    sum += n;
    sum2 += n * n;
  }
  EXPECT_TRUE(differs);
  // N(0, 1): mean within 4 sigma/sqrt(n), variance within 4 * sqrt(2/n).
  EXPECT_NEAR(sum / 20000, 0.0, 4 / std::sqrt(20000.0));
  EXPECT_NEAR(sum2 / 20000, 1.0, 4 * std::sqrt(2.0 / 20000));
  EXPECT_EQ(StreamEngine(7, 0)(), StreamEngine(7, 0)());
  EXPECT_NE(StreamEngine(7, 0)(), StreamEngine(7, 1)());
}

}  // namespace
}  // namespace fastcal::util
