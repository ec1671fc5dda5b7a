#include "service/json_number.h"

#include <fmt/compile.h>
#include <fmt/format.h>

#include <array>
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
constexpr u128 Pow10(int k) { return k <= 19 ? u128{kPow10[k]} : u128{kPow10[19]} * kPow10[k - 19]; }
constexpr std::array<u128, 23> MakePow10Table() {
  std::array<u128, 23> t{};
  for (int k = 0; k < 23; ++k) t[k] = Pow10(k);
  return t;
}
constexpr std::array<u128, 23> kPow10Wide = MakePow10Table();

// The 8 decimal digits of v < 10^8 as bytes 0..7 (most significant first in memory, on
// this little-endian target), as the values 0..9 (not yet ASCII): four radix-10^4 /
// radix-100 / radix-10 splits done in parallel in the lanes of one 64-bit word (P.
// Khuong's method; every lane's product stays below its lane's width, checked in the
// comments). Replaces eight 64-bit divisions by 100 and eight table copies.
inline std::uint64_t EightDigits(std::uint32_t v) {
  // lane 0 (bits 0-31): the high 4 digits, lane 1 (bits 32-63): the low 4 (each < 10^4)
  const std::uint64_t merged = (v / 10000) | (static_cast<std::uint64_t>(v % 10000) << 32);
  // / 100 in each lane: 10486 / 2^20 = 1/100 (1 + 2e-6); 9999 * 10486 < 2^27
  const std::uint64_t top = ((merged * 10486) >> 20) & ((std::uint64_t{0x7F} << 32) | 0x7F);
  const std::uint64_t bot = merged - 100 * top;
  // four radix-100 digits in 16-bit lanes, most significant in lane 0
  const std::uint64_t hundreds = (bot << 16) + top;
  // / 10 in each 16-bit lane: 103 / 2^10 = 1/10 (1 + 6e-3), exact for y < 100; 99 * 103 < 2^14
  std::uint64_t tens = (hundreds * 103) >> 10;
  tens &= (std::uint64_t{0xF} << 48) | (std::uint64_t{0xF} << 32) | (std::uint64_t{0xF} << 16) | 0xF;
  return tens + ((hundreds - 10 * tens) << 8);
}

constexpr std::uint64_t kAsciiZeros = 0x3030303030303030ull;

}  // namespace

char* WriteJsonNumber(char* out, double x) {
  const double ax = std::fabs(x);
  if (!(ax >= 1e-5 && ax < 1e5)) return fmt::format_to(out, FMT_COMPILE("{}"), x);
  if (x < 0) *out++ = '-';
  std::uint64_t bits;
  std::memcpy(&bits, &ax, sizeof bits);
  const std::uint64_t m = (bits & ((std::uint64_t{1} << 52) - 1)) | (std::uint64_t{1} << 52);  // normal: ax >= 1e-5
  const int shift = 1075 - static_cast<int>(bits >> 52);                                       // ax = m / 2^shift, shift in [36, 70]
  // n = round(ax * 10^k) with 17 digits, k = 16 - d, d = floor(log10 ax).
  // floor(log10 ax) from the binary exponent: floor(e2 * log10(2)), e2 = floor(log2 ax)
  // (78913 / 2^18 = 0.30103): equal to it or one below; the loop corrects it (and the
  // rounding of 99999999999999999.5 up to 10^17).
  const int e2 = static_cast<int>(bits >> 52) - 1023;
  int d = (e2 * 78913) >> 18;
  std::uint64_t n = 0;
  for (int guard = 0; guard < 4; ++guard) {
    const int k = 16 - d;  // in [11, 22]: m * 10^k < 2^53 * 2^74 fits in 128 bits
    const u128 p = static_cast<u128>(m) * kPow10Wide[k];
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
  // The 17 digits: dig[0] the first, dig[1..8] and dig[9..16] two groups of 8.
  const std::uint64_t high9 = n / 100000000;  // < 10^9
  const auto low8 = static_cast<std::uint32_t>(n - high9 * 100000000);
  const auto first = static_cast<std::uint32_t>(high9 / 100000000);
  const auto mid8 = static_cast<std::uint32_t>(high9 - std::uint64_t{first} * 100000000);
  const std::uint64_t a = EightDigits(mid8), b = EightDigits(low8);
  // The last significant digit kept (trailing zeros dropped): a zero digit is a zero byte
  // of a / b, the last digit of a group its most significant byte.
  const int last = b ? 16 - __builtin_clzll(b) / 8 : a ? 8 - __builtin_clzll(a) / 8 : 0;
  char dig[24];  // 17 digits and room for the fixed-size copies below
  std::memcpy(dig + 16, "\0\0\0\0\0\0\0\0", 8);
  dig[0] = static_cast<char>('0' + first);
  const std::uint64_t a_ascii = a + kAsciiZeros, b_ascii = b + kAsciiZeros;
  std::memcpy(dig + 1, &a_ascii, 8);
  std::memcpy(dig + 9, &b_ascii, 8);
  if (d >= 0) {
    // d + 1 integer digits (d <= 4), then the fraction if any (fixed-size copies: the
    // caller's kMaxJsonNumberChars cover them; the length is set after).
    std::memcpy(out, dig, 8);
    if (last <= d) return out + d + 1;
    out[d + 1] = '.';
    std::memcpy(out + d + 2, dig + d + 1, 16);
    return out + d + 2 + (last - d);
  }
  // 0.000ddd: -d - 1 zeros after the point (d >= -5).
  std::memcpy(out, "0.000000", 8);
  out += 1 - d;
  std::memcpy(out, dig, 17);
  return out + last + 1;
}

}  // namespace fastcal::service
