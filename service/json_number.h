// Writing float64 values as JSON numbers fast and exactly (the strokes of an answer:
// 2226 numbers per query). fmt's shortest round-trip formatting costs ~520 instructions
// a number (3.4 times the interpolation of the whole answer); values in the strokes'
// range take a fixed-point path of ~185 (docs/benchmarks.md, callgrind).
#pragma once

namespace fastcal::service {

// Room WriteJsonNumber needs at most.
constexpr int kMaxJsonNumberChars = 32;

// Writes `x` at `out` (at least kMaxJsonNumberChars free) as a decimal that reads back
// (strtod, any correct JSON parser) to exactly the same float64, and returns the end.
// 1e-5 <= |x| < 1e5: 17 significant digits, correctly rounded from the exact binary
// value (128-bit integer arithmetic), trailing zeros dropped ("0.10000000000000001",
// "-0.25", "3"); otherwise (0, tiny, huge) fmt's shortest round-trip form. Non-finite
// values are written as fmt writes them ("nan", "inf": not JSON; callers never pass
// them, the answers' strokes are finite).
char* WriteJsonNumber(char* out, double x);

}  // namespace fastcal::service
