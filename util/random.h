// Portable seeded random draws: the same numbers from the same seed with any C++
// standard library (the standard's engines are specified bit for bit, its distributions
// are not). Used by the twin's deviations and noise and by the studies' random apexes.
#pragma once

#include <cstdint>
#include <random>

namespace fastcal::util {

// Seeded random numbers with transforms of our own (bit-reproducible on any standard
// library): a stream per (seed, stream id). Uniform() takes the top 53 bits of one
// 64-bit draw; Normal() is Box-Muller on two such uniforms.
class SeededRandom {
 public:
  SeededRandom(std::uint64_t seed, std::uint64_t stream);
  explicit SeededRandom(std::mt19937_64* engine) : ext_(engine) {}
  double Uniform();  // [0, 1)
  double Uniform(double lo, double hi);
  double Normal();  // N(0, 1), Box-Muller
 private:
  std::mt19937_64& engine() { return ext_ ? *ext_ : own_; }
  std::mt19937_64 own_;
  std::mt19937_64* ext_ = nullptr;
  bool have_spare_ = false;
  double spare_ = 0;
};

// The engine of stream `stream` of `seed` (SplitMix64 of both).
std::mt19937_64 StreamEngine(std::uint64_t seed, std::uint64_t stream);

// A uniform draw in [0, 1) from one 64-bit output of `engine`, bit for bit what
// libstdc++'s std::uniform_real_distribution<double>(0, 1) gives for std::mt19937_64
// (x / 2^64, and the largest double below 1 where that rounds to 1), on any library.
double CanonicalUniform(std::mt19937_64& engine);

}  // namespace fastcal::util
