// HDF5's Fletcher-32 checksum (the H5Z_FILTER_FLETCHER32 filter, H5_checksum_fletcher32):
// 16-bit big-endian words (an odd last byte is the high byte of a last word), the two
// running sums reduced modulo 65535 with HDF5's end-around folding, result
// (sum2 << 16) | sum1. The chunk's stored checksum is its last 4 bytes, little-endian.
//
// Computed here block-wise, vectorised (cloned per instruction-set level), from the
// closed form sum1 = sum_j w_j and sum2 = sum_j (N - j) w_j over the N words, reduced
// to HDF5's representative: 0 only when every word is 0, else in [1, 65535]. Equal to
// HDF5's value bit for bit (tests/database_fletcher32_test.cc: against a transcription
// of HDF5's loop and against the filter's own checksums in a file).
#pragma once

#include <cstddef>
#include <cstdint>

namespace fastcal::database {

std::uint32_t Fletcher32(const void* data, size_t bytes);

}  // namespace fastcal::database
