// Rewrites a database file's /strokes_m dataset with another storage layout (the
// values unchanged), for the tests of how Interpolator::Open reads the table: chunked
// or contiguous, compressed, with or without Fletcher-32, and at file addresses that are
// not 8-byte aligned (a small dataset written first moves the chunks that follow).
#pragma once

#include <gtest/gtest.h>
#include <hdf5.h>

#include <string>
#include <vector>

namespace fastcal::testing {

struct StrokesStorage {
  int chunk_points = 16;    // chunk {1, chunk_points, A}; 0: contiguous
  int deflate_level = 0;    // > 0: shuffle + deflate at this level
  bool fletcher32 = false;  // the writers' own checksum filter
  int pad_bytes = 0;        // > 0: a uint8 dataset "pad" of this many bytes is written first
};

inline void RewriteStrokes(const std::string& path, const StrokesStorage& storage) {
  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(f, 0) << path;
  hid_t ds = H5Dopen2(f, "strokes_m", H5P_DEFAULT);
  const hid_t space = H5Dget_space(ds);
  hsize_t dims[3];
  H5Sget_simple_extent_dims(space, dims, nullptr);
  std::vector<double> v(dims[0] * dims[1] * dims[2]);
  ASSERT_GE(H5Dread(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), 0);
  H5Dclose(ds);
  H5Ldelete(f, "strokes_m", H5P_DEFAULT);
  if (storage.pad_bytes > 0) {
    const hsize_t n = static_cast<hsize_t>(storage.pad_bytes);
    const std::vector<unsigned char> bytes(n, 7);
    const hid_t pad_space = H5Screate_simple(1, &n, nullptr);
    const hid_t pad = H5Dcreate2(f, "pad", H5T_NATIVE_UINT8, pad_space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    ASSERT_GE(H5Dwrite(pad, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, bytes.data()), 0);
    H5Dclose(pad);
    H5Sclose(pad_space);
  }
  const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
  if (storage.chunk_points > 0) {
    const hsize_t chunk[3] = {1, static_cast<hsize_t>(storage.chunk_points), dims[2]};
    H5Pset_chunk(dcpl, 3, chunk);
    if (storage.deflate_level > 0) {
      H5Pset_shuffle(dcpl);
      H5Pset_deflate(dcpl, static_cast<unsigned>(storage.deflate_level));
    }
    if (storage.fletcher32) H5Pset_fletcher32(dcpl);
  }
  ds = H5Dcreate2(f, "strokes_m", H5T_IEEE_F64LE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
  ASSERT_GE(H5Dwrite(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), 0);
  H5Dclose(ds);
  H5Pclose(dcpl);
  H5Sclose(space);
  H5Fclose(f);
}

}  // namespace fastcal::testing
