#include "service/json_number.h"

#include <fmt/compile.h>
#include <fmt/format.h>

#include <cmath>
#include <cstdint>
#include <cstring>

namespace fastcal::service {

namespace {

using u128 = unsigned __int128;

constexpr std::uint64_t kPow10[23] = {1ull,
                                      10ull,
                                      100ull,
                                      1000ull,
                                      10000ull,
                                      100000ull,
                                      1000000ull,
                                      10000000ull,
                                      100000000ull,
                                      1000000000ull,
                                      10000000000ull,
                                      100000000000ull,
                                      1000000000000ull,
                                      10000000000000ull,
                                      100000000000000ull,
                                      1000000000000000ull,
                                      10000000000000000ull,
                                      100000000000000000ull,
                                      1000000000000000000ull,
                                      10000000000000000000ull,
                                      0,
                                      0,
                                      0};

// 10^k as a 128-bit integer, k <= 22.
u128 Pow10(int k) { return k <= 19 ? u128{kPow10[k]} : u128{kPow10[19]} * kPow10[k - 19]; }

constexpr char kDigitPairs[] =
    "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
    "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
    "8081828384858687888990919293949596979899";

// The 17 digits of n (1e16 <= n < 1e17) at d[0..16].
void SeventeenDigits(std::uint64_t n, char* d) {
  for (int i = 15; i >= 1; i -= 2) {
    const unsigned r = static_cast<unsigned>(n % 100);
    n /= 100;
    std::memcpy(d + i, kDigitPairs + 2 * r, 2);
  }
  d[0] = static_cast<char>('0' + n);
}

}  // namespace

char* WriteJsonNumber(char* out, double x) {
  const double ax = std::fabs(x);
  if (!(ax >= 1e-5 && ax < 1e5)) return fmt::format_to(out, FMT_COMPILE("{}"), x);
  if (x < 0) *out++ = '-';
  std::uint64_t bits;
  std::memcpy(&bits, &ax, sizeof bits);
  const std::uint64_t m = (bits & ((std::uint64_t{1} << 52) - 1)) | (std::uint64_t{1} << 52);  // normal: ax >= 1e-5
  const int shift = 1075 - static_cast<int>(bits >> 52);                                       // ax = m / 2^shift, shift in [36, 70]
  // n = round(ax * 10^k) with 17 digits, k = 16 - d, d = floor(log10 ax) (the estimate
  // is corrected by the digit count).
  // floor(log10 ax) from the binary exponent: floor(e2 * log10(2)), e2 = floor(log2 ax)
  // (78913 / 2^18 = 0.30103): equal to it or one below; the loop corrects it.
  const int e2 = static_cast<int>(bits >> 52) - 1023;
  int d = (e2 * 78913) >> 18;
  std::uint64_t n = 0;
  for (int guard = 0; guard < 4; ++guard) {
    const int k = 16 - d;  // in [11, 22]: m * 10^k < 2^53 * 2^74 fits in 128 bits
    const u128 p = static_cast<u128>(m) * Pow10(k);
    const u128 r = (p + (u128{1} << (shift - 1))) >> shift;  // round half up
    if (r >= u128{kPow10[17]}) {
      ++d;
    } else if (r < u128{kPow10[16]}) {
      --d;
    } else {
      n = static_cast<std::uint64_t>(r);
      break;
    }
  }
  if (n == 0) return fmt::format_to(out, FMT_COMPILE("{}"), x);  // not reached for these magnitudes
  char dig[17];
  SeventeenDigits(n, dig);
  int last = 16;  // the last significant digit kept (trailing zeros dropped)
  while (last > 0 && dig[last] == '0') --last;
  if (d >= 0) {
    // d + 1 integer digits (d <= 5), then the fraction if any.
    std::memcpy(out, dig, static_cast<size_t>(d) + 1);
    out += d + 1;
    if (last > d) {
      *out++ = '.';
      std::memcpy(out, dig + d + 1, static_cast<size_t>(last - d));
      out += last - d;
    }
    return out;
  }
  // 0.000ddd: -d - 1 zeros after the point (d >= -6).
  *out++ = '0';
  *out++ = '.';
  for (int z = 0; z < -d - 1; ++z) *out++ = '0';
  std::memcpy(out, dig, static_cast<size_t>(last) + 1);
  return out + last + 1;
}

}  // namespace fastcal::service
