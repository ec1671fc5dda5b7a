#include "util/random.h"

#include <cmath>

namespace fastcal::util {

namespace {

std::uint64_t SplitMix64(std::uint64_t* x) {
  std::uint64_t z = (*x += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

}  // namespace

std::mt19937_64 StreamEngine(std::uint64_t seed, std::uint64_t stream) {
  std::uint64_t x = seed;
  const std::uint64_t a = SplitMix64(&x);
  x ^= stream * 0xD1B54A32D192ED03ull;
  const std::uint64_t b = SplitMix64(&x);
  return std::mt19937_64(a ^ (b << 1));
}

SeededRandom::SeededRandom(std::uint64_t seed, std::uint64_t stream) : own_(StreamEngine(seed, stream)) {}

double SeededRandom::Uniform() { return static_cast<double>(engine()() >> 11) * 0x1.0p-53; }

double SeededRandom::Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }

double SeededRandom::Normal() {
  if (have_spare_) {
    have_spare_ = false;
    return spare_;
  }
  double u1 = Uniform();
  while (u1 <= 0) u1 = Uniform();
  const double u2 = Uniform();
  const double r = std::sqrt(-2.0 * std::log(u1));
  spare_ = r * std::sin(2 * M_PI * u2);
  have_spare_ = true;
  return r * std::cos(2 * M_PI * u2);
}

double CanonicalUniform(std::mt19937_64& engine) {
  const double u = static_cast<double>(engine()) * 0x1.0p-64;
  return u < 1.0 ? u : std::nextafter(1.0, 0.0);
}

}  // namespace fastcal::util
