// database::Fletcher32 (the block-wise closed form) against a transcription of HDF5's
// own loop (H5_checksum_fletcher32) on random and extreme data of every length up to a
// few blocks and of a full chunk, and against the checksums HDF5's Fletcher-32 filter
// itself stores in a file's chunks.
#include "database/fletcher32.h"

#include <hdf5.h>

#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <random>
#include <vector>

namespace fastcal::database {
namespace {

// H5_checksum_fletcher32 of HDF5 1.10 (H5checksum.c), word for word.
std::uint32_t ReferenceFletcher32(const unsigned char* data, size_t bytes) {
  std::uint32_t sum1 = 0, sum2 = 0;
  size_t len = bytes / 2;
  while (len) {
    size_t tlen = len > 360 ? 360 : len;
    len -= tlen;
    do {
      sum1 += (static_cast<std::uint32_t>(data[0]) << 8) | data[1];
      data += 2;
      sum2 += sum1;
    } while (--tlen);
    sum1 = (sum1 & 0xffff) + (sum1 >> 16);
    sum2 = (sum2 & 0xffff) + (sum2 >> 16);
  }
  if (bytes % 2) {
    sum1 += static_cast<std::uint32_t>(*data) << 8;
    sum2 += sum1;
    sum1 = (sum1 & 0xffff) + (sum1 >> 16);
    sum2 = (sum2 & 0xffff) + (sum2 >> 16);
  }
  sum1 = (sum1 & 0xffff) + (sum1 >> 16);
  sum2 = (sum2 & 0xffff) + (sum2 >> 16);
  return (sum2 << 16) | sum1;
}

TEST(DatabaseFletcher32, EqualsHdf5sLoopOnRandomAndExtremeData) {
  std::mt19937 rng(17);
  std::uniform_int_distribution<int> byte(0, 255);
  int compared = 0;
  for (size_t n = 0; n <= 1600; ++n) {
    std::vector<unsigned char> random(n), ones(n, 0xff), zeros(n, 0), sparse(n, 0);
    for (auto& b : random) b = static_cast<unsigned char>(byte(rng));
    if (n) sparse[byte(rng) % n] = 1;
    for (const auto* v : {&random, &ones, &zeros, &sparse}) {
      ASSERT_EQ(Fletcher32(v->data(), n), ReferenceFletcher32(v->data(), n)) << "length " << n;
      ++compared;
    }
  }
  // Sums that reduce to 0 modulo 65535 (HDF5 keeps 65535 there, not 0): two words 0x7fff + 0x8000.
  const unsigned char wrap[4] = {0x7f, 0xff, 0x80, 0x00};
  EXPECT_EQ(Fletcher32(wrap, 4), ReferenceFletcher32(wrap, 4));
  EXPECT_EQ(Fletcher32(wrap, 4) & 0xffff, 0xffffu);
  // A full stroke chunk (16 points x 2226 actuators of float64), random and all 0xff.
  std::vector<unsigned char> chunk(16 * 2226 * 8);
  for (auto& b : chunk) b = static_cast<unsigned char>(byte(rng));
  EXPECT_EQ(Fletcher32(chunk.data(), chunk.size()), ReferenceFletcher32(chunk.data(), chunk.size()));
  std::memset(chunk.data(), 0xff, chunk.size());
  EXPECT_EQ(Fletcher32(chunk.data(), chunk.size()), ReferenceFletcher32(chunk.data(), chunk.size()));
  // A one-bit change anywhere in a chunk changes the checksum (spot checks).
  for (auto& b : chunk) b = static_cast<unsigned char>(byte(rng));
  const std::uint32_t c0 = Fletcher32(chunk.data(), chunk.size());
  for (size_t i = 0; i < chunk.size(); i += 4099) {
    chunk[i] ^= 0x10;
    EXPECT_NE(Fletcher32(chunk.data(), chunk.size()), c0) << "byte " << i;
    chunk[i] ^= 0x10;
  }
  EXPECT_GT(compared, 6000);
}

TEST(DatabaseFletcher32, EqualsTheChecksumsHdf5sFilterStores) {
  const std::string path = (std::filesystem::temp_directory_path() / "fastcal_fletcher32_test.h5").string();
  const hsize_t dims[2] = {8, 2226}, chunk[2] = {1, 2226};
  std::mt19937_64 rng(3);
  std::normal_distribution<double> g(0, 0.3);
  std::vector<double> data(dims[0] * dims[1]);
  for (auto& x : data) x = g(rng);
  data[5] = 0.0;  // a few exact zeros and repeated values
  data[6] = data[7] = -0.25;
  hid_t file = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  hid_t space = H5Screate_simple(2, dims, nullptr), dcpl = H5Pcreate(H5P_DATASET_CREATE);
  H5Pset_chunk(dcpl, 2, chunk);
  H5Pset_fletcher32(dcpl);
  hid_t ds = H5Dcreate2(file, "x", H5T_IEEE_F64LE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
  ASSERT_GE(H5Dwrite(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data()), 0);
  H5Dclose(ds);
  H5Pclose(dcpl);
  H5Sclose(space);
  H5Fclose(file);
  file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ds = H5Dopen2(file, "x", H5P_DEFAULT);
  for (hsize_t r = 0; r < dims[0]; ++r) {
    const hsize_t offset[2] = {r, 0};
    hsize_t nbytes = 0;
    ASSERT_GE(H5Dget_chunk_storage_size(ds, offset, &nbytes), 0);
    ASSERT_EQ(nbytes, dims[1] * 8 + 4);
    std::vector<unsigned char> raw(nbytes);
    std::uint32_t mask = 0;
    ASSERT_GE(H5Dread_chunk(ds, H5P_DEFAULT, offset, &mask, raw.data()), 0);
    const std::uint32_t stored = raw[nbytes - 4] | raw[nbytes - 3] << 8 | raw[nbytes - 2] << 16 | static_cast<std::uint32_t>(raw[nbytes - 1]) << 24;
    EXPECT_EQ(Fletcher32(raw.data(), nbytes - 4), stored) << "chunk " << r;
  }
  H5Dclose(ds);
  H5Fclose(file);
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace fastcal::database
