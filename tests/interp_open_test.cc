// Opening a database: the one-pass parallel reader gives the same interpolator for
// every stroke-table layout (uncompressed, shuffle + deflate, other chunk shapes,
// contiguous) and thread count; corrupt chunks, non-finite converged strokes and
// partial files are handled as documented.
#include "interp/interpolator.h"

#include "database/database.h"
#include "tests/strokes_rewrite.h"
#include "tests/synthetic_database.h"

#include <gtest/gtest.h>
#include <hdf5.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace fastcal::interp {
namespace {

namespace fs = std::filesystem;

// File offset and size of the k-th stored chunk of a dataset.
std::pair<haddr_t, hsize_t> ChunkLocation(const std::string& path, const char* name, hsize_t k) {
  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  const hid_t ds = H5Dopen2(f, name, H5P_DEFAULT);
  hsize_t offset[3];
  unsigned mask = 0;
  haddr_t addr = 0;
  hsize_t size = 0;
  const hid_t space = H5Dget_space(ds);
  EXPECT_GE(H5Dget_chunk_info(ds, space, k, offset, &mask, &addr, &size), 0);
  EXPECT_GT(addr, 0u);
  H5Sclose(space);
  H5Dclose(ds);
  H5Fclose(f);
  return {addr, size};
}

void Overwrite(const std::string& path, haddr_t at, const std::string& bytes) {
  std::fstream io(path, std::ios::in | std::ios::out | std::ios::binary);
  io.seekp(static_cast<std::streamoff>(at));
  io.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// Queries over the patch (between the knots and at them, both methods).
std::vector<Eigen::VectorXd> Probe(const Interpolator& ip, const SyntheticDb& s) {
  std::vector<Eigen::VectorXd> out;
  const auto& pts = s.header.layout.points;
  for (size_t p = 0; p + 1 < pts.size(); p += 3)
    for (const double t : {0.0, 7.3, 20.0, 29.5})
      for (const Method m : {Method::kImproved, Method::kInitial}) {
        const QueryResult r = ip.QueryAxis((pts[p].direction + 0.3 * pts[p + 1].direction).normalized(), t, m);
        EXPECT_TRUE(r.ok()) << r.message;
        out.push_back(r.strokes_m);
      }
  return out;
}

std::string ErrorOf(const std::string& path) {
  try {
    Interpolator::Open(path);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

TEST(InterpOpen, EveryLayoutAndThreadCountGivesTheSameInterpolator) {
  const SyntheticDb plain = MakeSynthetic("o_plain");
  database::WriteOptions w4;
  w4.strokes_deflate_level = 4;
  const SyntheticDb packed = MakeSynthetic("o_packed", -1, -1, w4);
  EXPECT_LT(fs::file_size(packed.path), fs::file_size(plain.path));
  const Interpolator reference(database::ReadDatabase(plain.path, /*load_tables=*/true));
  const auto want = Probe(reference, plain);
  ASSERT_FALSE(want.empty());
  auto same = [&](const std::string& path, int threads, const char* filters, bool raw) {
    OpenOptions o;
    o.threads = threads;
    OpenSummary sum;
    const auto ip = Interpolator::Open(path, o, &sum);
    EXPECT_EQ(sum.tables.filters, filters) << path;
    EXPECT_EQ(sum.tables.raw_chunks, raw) << path;
    EXPECT_EQ(sum.tables.threads, threads) << path;
    const auto got = Probe(*ip, plain);
    ASSERT_EQ(got.size(), want.size());
    for (size_t k = 0; k < got.size(); ++k) ASSERT_EQ(got[k], want[k]) << path << " with " << threads << " threads, probe " << k;
  };
  for (const int threads : {1, 2, 3}) {
    same(plain.path, threads, "fletcher32", true);
    same(packed.path, threads, "shuffle+deflate(4)+fletcher32", true);
  }
  // Chunks of 5 points (the status table's 16-point chunks then go through H5Dread),
  // unfiltered 7-point chunks, and a contiguous table (H5Dread block by block).
  testing::RewriteStrokes(packed.path, {5, 1});
  same(packed.path, 2, "shuffle+deflate(1)", true);
  testing::RewriteStrokes(packed.path, {7, 0});
  same(packed.path, 2, "none", true);
  testing::RewriteStrokes(packed.path, {0, 0});
  same(packed.path, 2, "none", false);
  // ReadDatabase (the whole tables, for info and merge) through the same reader.
  const database::Database a = database::ReadDatabase(plain.path), b = database::ReadDatabase(packed.path);
  EXPECT_EQ(a.strokes_m, b.strokes_m);
  EXPECT_EQ(a.actuator_status, b.actuator_status);
  EXPECT_EQ(b.actuator_status[(static_cast<size_t>(2) * b.num_points + 1) * b.num_actuators + 7], 1);
  fs::remove(plain.path);
  fs::remove(packed.path);
}

TEST(InterpOpen, CorruptChunksAndNonFiniteConvergedStrokesAreClearErrors) {
  database::WriteOptions w4;
  w4.strokes_deflate_level = 4;
  const SyntheticDb packed = MakeSynthetic("o_corrupt", -1, -1, w4);
  const auto [addr, size] = ChunkLocation(packed.path, "strokes_m", 1);
  Overwrite(packed.path, addr + size / 2, std::string(64, '\x5a'));
  const std::string e1 = ErrorOf(packed.path);
  EXPECT_NE(e1.find("dataset 'strokes_m' is corrupt"), std::string::npos) << e1;
  EXPECT_NE(e1.find("fails its Fletcher-32 checksum"), std::string::npos) << e1;  // checked before the inflate
  std::printf("corrupt chunk: %s\n", e1.c_str());
  fs::resize_file(packed.path, addr + size / 2);  // truncated inside the table
  const std::string e3 = ErrorOf(packed.path);
  EXPECT_FALSE(e3.empty());
  std::printf("truncated: %s\n", e3.c_str());
  fs::remove(packed.path);
  // Uncompressed chunks carry a checksum too (format version 2): a NaN written over a
  // converged entry fails it (a NaN stored with a good checksum: tests/database_integrity_test.cc).
  const SyntheticDb plain = MakeSynthetic("o_nan");
  const double nan = std::nan("");
  Overwrite(plain.path, ChunkLocation(plain.path, "strokes_m", 0).first + 5 * sizeof(double),
            std::string(reinterpret_cast<const char*>(&nan), 8));
  const std::string e2 = ErrorOf(plain.path);
  EXPECT_NE(e2.find("the chunk of temperature 0, points 0..15 fails its Fletcher-32 checksum"), std::string::npos) << e2;
  std::printf("NaN in a converged entry: %s\n", e2.c_str());
  fs::remove(plain.path);
}

TEST(InterpOpen, APartialFileReadsPendingEntriesAsNaNAndRefusesQueries) {
  const SyntheticDb s = MakeSynthetic("o_full");
  const std::string partial = s.path + ".partial.h5";
  std::vector<database::EntryRecord> first;  // temperatures 0..2 only: the chunks of 30 degC are never written
  for (const auto& e : s.entries)
    if (e.t_index < 3) first.push_back(e);
  database::WriteDatabase(partial, s.header, first);
  const database::Database db = database::ReadDatabase(partial, /*load_tables=*/true);
  EXPECT_FALSE(db.complete);
  const int np = db.num_points, na = db.num_actuators;
  for (const auto& e : s.entries) {
    const size_t k = static_cast<size_t>(e.t_index) * np + e.p_index;
    const double* row = db.strokes_m.data() + k * na;
    if (e.t_index < 3) {
      ASSERT_EQ(db.status[k], database::EntryStatus::kConverged);
      ASSERT_EQ(std::vector<double>(row, row + na), e.strokes_m);
      ASSERT_EQ(db.actuator_status[k * na + 7], e.actuator_status[7]);
    } else {
      ASSERT_EQ(db.status[k], database::EntryStatus::kPending);
      for (int a = 0; a < na; ++a) ASSERT_TRUE(std::isnan(row[a]));
    }
  }
  const auto ip = Interpolator::Open(partial);
  const QueryResult r = ip->QueryAxis(s.header.layout.points[2].direction, 12.0);
  EXPECT_EQ(r.status, QueryStatus::kFailedEntries);
  fs::remove(partial);
  fs::remove(s.path);
}

}  // namespace
}  // namespace fastcal::interp
