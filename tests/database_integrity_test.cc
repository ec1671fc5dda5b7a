// Integrity of a database on open (issue 17, defect 1): the Fletcher-32 checksum of every
// chunk (format version 2) and the plausibility of the contents (S0, converged strokes,
// the temperature list, the layout hash). Every corruption is an error naming the dataset
// (and the entry where there is one); a version-1 file still opens.
#include "database/database.h"
#include "mesh/layout_generator.h"

#include <gtest/gtest.h>
#include <hdf5.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace fastcal::database {
namespace {

namespace fs = std::filesystem;

constexpr int kActuators = 6;

struct Small {
  DatabaseHeader header;
  std::vector<EntryRecord> entries;
};

// 19 points x 2 temperatures x 6 actuators; stroke(t, p, a) = 0.01 a - 0.001 p + 1e-4 t (m).
Small MakeSmall() {
  Small s;
  DatabaseHeader& h = s.header;
  h.software_version = "test";
  h.model_name = "small";
  h.layout = mesh::SmallLayout(30.0, 15.0, 12.4, 1);
  h.temperatures_c = {0, 20};
  h.stroke_min_m = -0.6, h.stroke_max_m = 0.6;
  for (int a = 0; a < kActuators; ++a) {
    h.node_positions_m.insert(h.node_positions_m.end(), {1.0 * a, 2.0, -300.0});
    h.s0_m.push_back(-0.001 * a);
    h.actuator_ids.push_back("N" + std::to_string(a));
  }
  h.layout_sha256 = LayoutHash(h.layout, h.temperatures_c);
  for (int t = 0; t < 2; ++t)
    for (int p = 0; p < static_cast<int>(h.layout.points.size()); ++p) {
      EntryRecord e;
      e.t_index = t, e.p_index = p, e.status = EntryStatus::kConverged, e.safe = 1;
      for (int a = 0; a < kActuators; ++a) {
        e.strokes_m.push_back(0.01 * a - 0.001 * p + 1e-4 * t);
        e.actuator_status.push_back(0);
      }
      s.entries.push_back(e);
    }
  return s;
}

// Flips one byte in the middle of chunk `chunk_index` of dataset `name`.
void FlipByteInChunk(const std::string& path, const char* name, hsize_t chunk_index) {
  haddr_t addr = HADDR_UNDEF;
  hsize_t size = 0;
  {
    const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
    ASSERT_GE(file, 0);
    const hid_t ds = H5Dopen2(file, name, H5P_DEFAULT);
    ASSERT_GE(ds, 0) << name;
    hsize_t offset[3] = {0, 0, 0};
    unsigned mask = 0;
    const hid_t space = H5Dget_space(ds);
    EXPECT_GE(H5Dget_chunk_info(ds, space, chunk_index, offset, &mask, &addr, &size), 0) << name;
    H5Sclose(space);
    H5Dclose(ds);
    H5Fclose(file);
  }
  ASSERT_NE(addr, HADDR_UNDEF);
  ASSERT_GT(size, 8u);
  std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
  const std::streamoff at = static_cast<std::streamoff>(addr + size / 2);
  f.seekg(at);
  char c = 0;
  f.read(&c, 1);
  c = static_cast<char>(c ^ 0x5a);
  f.seekp(at);
  f.write(&c, 1);
}

std::string OpenError(const std::string& path) {
  try {
    ReadDatabase(path, true);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

class DatabaseIntegrity : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("fastcal_integrity_test_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }
  fs::path dir_;
};

TEST_F(DatabaseIntegrity, VersionOneFileStillOpens) {
  const Database db = ReadDatabase(std::string(FASTCAL_SOURCE_DIR) + "/tests/data/format_v1_small.h5", true);
  EXPECT_EQ(db.format_version, 1);
  ASSERT_EQ(db.num_points, 19);
  ASSERT_EQ(db.num_temperatures, 2);
  ASSERT_EQ(db.num_actuators, kActuators);
  EXPECT_TRUE(std::isnan(db.header.stroke_min_m));  // not recorded in version 1
  for (int t = 0; t < 2; ++t)
    for (int p = 0; p < 19; ++p)
      for (int a = 0; a < kActuators; ++a) EXPECT_NEAR(db.Strokes(t, p)[a], 0.01 * a - 0.001 * p + 1e-4 * t, 1e-15);
}

TEST_F(DatabaseIntegrity, WrittenWithChecksumsAndStrokeRange) {
  const Small s = MakeSmall();
  for (int level : {0, 4}) {
    const std::string path = Path("ok" + std::to_string(level) + ".h5");
    WriteOptions w;
    w.strokes_deflate_level = level;
    WriteDatabase(path, s.header, s.entries, w);
    const Database db = ReadDatabase(path, false);
    EXPECT_EQ(db.format_version, kFormatVersion);
    EXPECT_EQ(db.header.stroke_min_m, -0.6);
    EXPECT_EQ(db.header.stroke_max_m, 0.6);
    std::vector<double> strokes(static_cast<size_t>(db.num_temperatures) * db.num_points * db.num_actuators);
    const TableReadSummary sum = ReadTables(path, db, strokes.data(), nullptr, nullptr);
    EXPECT_TRUE(sum.raw_chunks) << "the checksum must not push the open off its raw-chunk path";
    EXPECT_EQ(sum.filters, level ? "shuffle+deflate(4)+fletcher32" : "fletcher32");
    EXPECT_EQ(strokes[(1 * db.num_points + 3) * kActuators + 5], 0.05 - 0.003 + 1e-4);
  }
}

// Before: one flipped byte in /strokes_m of an uncompressed database was served.
TEST_F(DatabaseIntegrity, FlippedByteInTheStrokeTableIsAnError) {
  const Small s = MakeSmall();
  for (int level : {0, 4})
    for (hsize_t chunk : {0, 1}) {
      const std::string path = Path("flip.h5");
      WriteOptions w;
      w.strokes_deflate_level = level;
      WriteDatabase(path, s.header, s.entries, w);
      FlipByteInChunk(path, "strokes_m", chunk);
      const std::string err = OpenError(path);
      EXPECT_NE(err.find("dataset 'strokes_m' is corrupt"), std::string::npos) << "level " << level << ": " << err;
      EXPECT_NE(err.find(level ? "" : "Fletcher-32"), std::string::npos) << err;
    }
}

TEST_F(DatabaseIntegrity, FlippedByteInSmallDatasetsIsAnError) {
  const Small s = MakeSmall();
  for (const char* name : {"base/s0_m", "layout/temperatures_c", "layout/direction", "entries/status", "entries/actuator_status"}) {
    const std::string path = Path("flip_small.h5");
    WriteDatabase(path, s.header, s.entries);
    FlipByteInChunk(path, name, 0);
    const std::string err = OpenError(path);
    EXPECT_NE(err.find(std::string("'") + name + "'"), std::string::npos) << name << ": " << err;
  }
}

// Before: a stroke of 5.0 m (actuator range +-0.6 m) was served as 5.0.
TEST_F(DatabaseIntegrity, StrokeOutsideTheActuatorRangeIsAnError) {
  Small s = MakeSmall();
  s.entries[19 + 4].strokes_m[2] = 5.0;  // temperature 1, point 4
  const std::string path = Path("range.h5");
  WriteDatabase(path, s.header, s.entries);
  const std::string err = OpenError(path);
  EXPECT_NE(err.find("entry 23 (temperature 1, point 4) is marked converged but the stroke of actuator 2 is 5 m, outside the stroke "
                     "range [-0.6, 0.6] m"),
            std::string::npos)
      << err;
  s.entries[19 + 4].strokes_m[2] = NAN;
  WriteDatabase(path, s.header, s.entries);
  EXPECT_NE(OpenError(path).find("stroke of actuator 2 is nan m"), std::string::npos) << OpenError(path);
}

// Before: with no stroke range recorded, an infinite converged stroke was served as inf
// (the open refused NaN only; the contract is finite strokes).
TEST_F(DatabaseIntegrity, InfiniteStrokeIsAnErrorWithoutARecordedRange) {
  Small s = MakeSmall();
  s.header.stroke_min_m = s.header.stroke_max_m = NAN;  // no range recorded
  const std::string path = Path("norange.h5");
  WriteDatabase(path, s.header, s.entries);
  EXPECT_EQ(OpenError(path), "");  // finite strokes open without a range
  s.entries[19 + 4].strokes_m[2] = -INFINITY;
  WriteDatabase(path, s.header, s.entries);
  EXPECT_NE(OpenError(path).find("entry 23 (temperature 1, point 4) is marked converged but the stroke of actuator 2 is -inf m"),
            std::string::npos)
      << OpenError(path);
  EXPECT_EQ(OpenError(path).find("outside the stroke range"), std::string::npos) << OpenError(path);
}

// Before: a NaN in /base/s0_m was printed as nan with exit 0.
TEST_F(DatabaseIntegrity, NonFiniteOrOutOfRangeS0IsAnError) {
  Small s = MakeSmall();
  s.header.s0_m[3] = NAN;
  const std::string path = Path("s0.h5");
  WriteDatabase(path, s.header, s.entries);
  EXPECT_NE(OpenError(path).find("dataset 'base/s0_m' is corrupt: S0 of actuator 3 (N3) is nan m"), std::string::npos) << OpenError(path);
  s.header.s0_m[3] = -0.7;
  WriteDatabase(path, s.header, s.entries);
  EXPECT_NE(OpenError(path).find("S0 of actuator 3 (N3) is -0.7 m, outside the stroke range [-0.6, 0.6] m"), std::string::npos)
      << OpenError(path);
}

// Before: an altered /layout/temperatures_c was accepted (answers 0.77 mm off).
TEST_F(DatabaseIntegrity, AlteredTemperaturesAreAnError) {
  Small s = MakeSmall();
  const std::string path = Path("temps.h5");
  s.header.temperatures_c = {0, 25};  // the hash is still that of {0, 20}
  WriteDatabase(path, s.header, s.entries);
  EXPECT_NE(OpenError(path).find("do not match the layout_sha256 attribute"), std::string::npos) << OpenError(path);
  s.header.temperatures_c = {20, 0};  // not increasing, with a matching hash
  s.header.layout_sha256 = LayoutHash(s.header.layout, s.header.temperatures_c);
  WriteDatabase(path, s.header, s.entries);
  EXPECT_NE(OpenError(path).find("dataset 'layout/temperatures_c' is corrupt"), std::string::npos) << OpenError(path);
}

}  // namespace
}  // namespace fastcal::database
