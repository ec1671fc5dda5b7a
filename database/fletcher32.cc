#include "database/fletcher32.h"

namespace fastcal::database {

namespace {

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define FASTCAL_FLETCHER_CLONES __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#else
#define FASTCAL_FLETCHER_CLONES
#endif

constexpr int kBlockWords = 256;  // 256 * 256 * 65535 < 2^32: a block's weighted sum fits in 32 bits

// One block of n <= kBlockWords big-endian words: s1 = sum_k w_k, s2 = sum_k (n - k) w_k.
FASTCAL_FLETCHER_CLONES
void BlockSums(const unsigned char* __restrict d, int n, std::uint32_t* s1_out, std::uint32_t* s2_out) {
  std::uint32_t s1 = 0, s2 = 0;
  for (int k = 0; k < n; ++k) {
    std::uint16_t v;
    __builtin_memcpy(&v, d + 2 * k, 2);
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
    const std::uint32_t w = v;
#else
    const std::uint32_t w = __builtin_bswap16(v);  // the word is big-endian
#endif
    s1 += w;
    s2 += static_cast<std::uint32_t>(n - k) * w;
  }
  *s1_out = s1;
  *s2_out = s2;
}

}  // namespace

std::uint32_t Fletcher32(const void* data, size_t bytes) {
  const auto* d = static_cast<const unsigned char*>(data);
  const size_t words = bytes / 2;
  // HDF5's loop: sum1 += w_j; sum2 += sum1 (j = 0 .. N-1), so sum2 = sum_j (N - j) w_j;
  // its folds keep the values modulo 65535.
  std::uint64_t m1 = 0, m2 = 0;
  bool nonzero = false;
  for (size_t j0 = 0; j0 < words; j0 += kBlockWords) {
    const int n = static_cast<int>(words - j0 < kBlockWords ? words - j0 : kBlockWords);
    std::uint32_t s1, s2;
    BlockSums(d + 2 * j0, n, &s1, &s2);
    nonzero |= s1 != 0;
    // This block's words have weight (N - j0 - k) = (N - j0 - n) + (n - k).
    const std::uint64_t after = (words - j0 - n) % 65535;
    m2 = (m2 + after * (s1 % 65535) + s2 % 65535) % 65535;
    m1 = (m1 + s1 % 65535) % 65535;
  }
  if (bytes % 2) {  // the odd last byte: one more word, the byte high
    const std::uint32_t w = static_cast<std::uint32_t>(d[bytes - 1]) << 8;
    nonzero |= w != 0;
    m1 = (m1 + w) % 65535;
    m2 = (m2 + m1) % 65535;
  }
  // HDF5's folded sums are 0 only if every word was 0 (a fold never makes a positive
  // value 0), and otherwise the representative in [1, 65535].
  const std::uint32_t f1 = nonzero ? (m1 == 0 ? 65535u : static_cast<std::uint32_t>(m1)) : 0u;
  const std::uint32_t f2 = nonzero ? (m2 == 0 ? 65535u : static_cast<std::uint32_t>(m2)) : 0u;
  return (f2 << 16) | f1;
}

}  // namespace fastcal::database
