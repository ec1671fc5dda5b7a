// The database file's contract (format version 3, docs/formats.md): HDF5 dimension
// scales on the stroke and entry tables, units "1" for every dimensionless dataset, the
// limits and the interpolation scheme as numeric attributes, every actuator status code
// in the stored description; and the committed version-1 and version-2 files still open,
// with the same strokes as a version-3 file of the same contents.
#include "database/database.h"
#include "mesh/layout_generator.h"

#include <gtest/gtest.h>
#include <hdf5.h>
#include <hdf5_hl.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

namespace fastcal::database {
namespace {

namespace fs = std::filesystem;
constexpr int kActuators = 6;

// The contents of tests/data/format_v{1,2}_small.h5: 19 points x 2 temperatures x 6
// actuators, stroke(t, p, a) = 0.01 a - 0.001 p + 1e-4 t (m).
std::vector<EntryRecord> SmallEntries(DatabaseHeader* h) {
  h->software_version = "test";
  h->model_name = "small";
  h->layout = mesh::SmallLayout(30.0, 15.0, 12.4, 1);
  h->temperatures_c = {0, 20};
  h->stroke_min_m = -0.6, h->stroke_max_m = 0.6;
  h->down_min_tension_n = 2000, h->down_max_tension_n = 20000, h->main_allowable_stress_pa = 6e8;
  for (int a = 0; a < kActuators; ++a) {
    h->node_positions_m.insert(h->node_positions_m.end(), {1.0 * a, 2.0, -300.0});
    h->s0_m.push_back(-0.001 * a);
    h->actuator_ids.push_back("N" + std::to_string(a));
  }
  h->layout_sha256 = LayoutHash(h->layout, h->temperatures_c);
  std::vector<EntryRecord> entries;
  for (int t = 0; t < 2; ++t)
    for (int p = 0; p < 19; ++p) {
      EntryRecord e;
      e.t_index = t, e.p_index = p, e.status = EntryStatus::kConverged, e.safe = 1;
      for (int a = 0; a < kActuators; ++a) {
        e.strokes_m.push_back(0.01 * a - 0.001 * p + 1e-4 * t);
        e.actuator_status.push_back(0);
      }
      entries.push_back(e);
    }
  return entries;
}

std::string StringAttr(hid_t obj, const char* name) {
  if (H5Aexists(obj, name) <= 0) return "(missing)";
  const hid_t attr = H5Aopen(obj, name, H5P_DEFAULT);
  const hid_t type = H5Aget_type(attr);
  std::string s(H5Tget_size(type), '\0');
  H5Aread(attr, type, s.data());
  H5Tclose(type);
  H5Aclose(attr);
  s.resize(std::strlen(s.c_str()));
  return s;
}

double DoubleAttr(hid_t obj, const char* name) {
  double v = NAN;
  if (H5Aexists(obj, name) <= 0) return v;
  const hid_t attr = H5Aopen(obj, name, H5P_DEFAULT);
  H5Aread(attr, H5T_NATIVE_DOUBLE, &v);
  H5Aclose(attr);
  return v;
}

class DatabaseFormat : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = (fs::temp_directory_path() / ("fastcal_format_test_" + std::to_string(::getpid()) + ".h5")).string();
    DatabaseHeader h;
    const std::vector<EntryRecord> e = SmallEntries(&h);
    WriteDatabase(path_, h, e);
    file_ = H5Fopen(path_.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
    ASSERT_GE(file_, 0);
  }
  void TearDown() override {
    if (file_ >= 0) H5Fclose(file_);
    fs::remove(path_);
  }
  std::string path_;
  hid_t file_ = -1;
};

TEST_F(DatabaseFormat, TablesCarryDimensionScales) {
  struct Expect {
    const char* table;
    std::vector<std::vector<const char*>> scales;  // per dimension
  };
  const std::vector<Expect> expect = {
      {"strokes_m", {{"layout/temperatures_c"}, {"layout/azimuth_deg", "layout/zenith_deg"}, {"base/actuator_ids"}}},
      {"entries/actuator_status", {{"layout/temperatures_c"}, {"layout/azimuth_deg", "layout/zenith_deg"}, {"base/actuator_ids"}}},
      {"entries/status", {{"layout/temperatures_c"}, {"layout/azimuth_deg", "layout/zenith_deg"}}},
      {"entries/shape_rms_m", {{"layout/temperatures_c"}, {"layout/azimuth_deg", "layout/zenith_deg"}}},
      {"entries/safe", {{"layout/temperatures_c"}, {"layout/azimuth_deg", "layout/zenith_deg"}}},
      {"base/s0_m", {{"base/actuator_ids"}}},
  };
  for (const Expect& x : expect) {
    const hid_t ds = H5Dopen2(file_, x.table, H5P_DEFAULT);
    ASSERT_GE(ds, 0) << x.table;
    for (size_t d = 0; d < x.scales.size(); ++d) {
      EXPECT_EQ(H5DSget_num_scales(ds, static_cast<unsigned>(d)), static_cast<int>(x.scales[d].size())) << x.table << " dim " << d;
      for (const char* s : x.scales[d]) {
        const hid_t scale = H5Dopen2(file_, s, H5P_DEFAULT);
        EXPECT_GT(H5DSis_scale(scale), 0) << s;
        EXPECT_GT(H5DSis_attached(ds, scale, static_cast<unsigned>(d)), 0) << s << " on " << x.table << " dim " << d;
        H5Dclose(scale);
      }
      char label[64] = {0};
      H5DSget_label(ds, static_cast<unsigned>(d), label, sizeof label);
      const char* want = x.scales[d][0] == std::string("layout/temperatures_c") ? "temperature"
                         : x.scales[d][0] == std::string("base/actuator_ids")   ? "actuator"
                                                                                : "paraboloid";
      EXPECT_STREQ(label, want) << x.table << " dim " << d;
    }
    H5Dclose(ds);
  }
}

TEST_F(DatabaseFormat, UnitsAreOneWordForDimensionlessValues) {
  for (const char* name : {"base/actuator_ids", "layout/topology", "layout/direction", "entries/status", "entries/iterations",
                           "entries/attempts", "entries/released_count", "entries/safe", "entries/actuator_status"}) {
    const hid_t ds = H5Dopen2(file_, name, H5P_DEFAULT);
    EXPECT_EQ(StringAttr(ds, "units"), "1") << name;
    EXPECT_NE(StringAttr(ds, "description"), "(missing)") << name;
    H5Dclose(ds);
  }
  const hid_t ds = H5Dopen2(file_, "strokes_m", H5P_DEFAULT);
  EXPECT_EQ(StringAttr(ds, "units"), "m");
  H5Dclose(ds);
}

TEST_F(DatabaseFormat, ActuatorStatusDescribesEveryCode) {
  const hid_t ds = H5Dopen2(file_, "entries/actuator_status", H5P_DEFAULT);
  const std::string desc = StringAttr(ds, "description"), codes = StringAttr(ds, "codes");
  H5Dclose(ds);
  for (int k = 0; k <= 5; ++k) EXPECT_NE(desc.find(std::to_string(k) + " "), std::string::npos) << "code " << k << " in: " << desc;
  EXPECT_NE(desc.find("5 released for a main cable at the allowable stress"), std::string::npos) << desc;
  EXPECT_EQ(codes, "0=tracking,1=min_down_tension,2=max_down_tension,3=min_stroke,4=max_stroke,5=max_main_stress");
}

TEST_F(DatabaseFormat, LimitsParaboloidAndInterpolationAreNumericAttributes) {
  const hid_t lim = H5Gopen2(file_, "limits", H5P_DEFAULT);
  ASSERT_GE(lim, 0);
  EXPECT_EQ(DoubleAttr(lim, "stroke_min_m"), -0.6);
  EXPECT_EQ(DoubleAttr(lim, "stroke_max_m"), 0.6);
  EXPECT_EQ(DoubleAttr(lim, "down_min_tension_n"), 2000);
  EXPECT_EQ(DoubleAttr(lim, "down_max_tension_n"), 20000);
  EXPECT_EQ(DoubleAttr(lim, "main_allowable_stress_pa"), 6e8);
  H5Gclose(lim);
  // The default paraboloid (fast: f = 0.4611 R, R = 300.4 m, aperture 300 m):
  // half angle asin(150 / 300.4), h = a^2 / (4 f) - (R - sqrt(R^2 - a^2)).
  const hid_t base = H5Gopen2(file_, "base", H5P_DEFAULT);
  const double R = 300.4, f = 0.4611 * R, a = 150;
  EXPECT_NEAR(DoubleAttr(base, "focal_length_m"), f, 1e-12);
  EXPECT_NEAR(DoubleAttr(base, "vertex_offset_m"), a * a / (4 * f) - (R - std::sqrt(R * R - a * a)), 1e-9);
  EXPECT_NEAR(DoubleAttr(base, "aperture_half_angle_deg"), std::asin(a / R) * 180 / M_PI, 1e-12);
  int code = -1;
  const hid_t attr = H5Aopen(base, "paraboloid_convention_code", H5P_DEFAULT);
  H5Aread(attr, H5T_NATIVE_INT, &code);
  H5Aclose(attr);
  EXPECT_EQ(code, 0);
  EXPECT_EQ(StringAttr(base, "paraboloid_convention"), "fast");
  H5Gclose(base);
  const Database db = ReadDatabase(path_, false);
  EXPECT_EQ(db.format_version, 3);
  EXPECT_TRUE(db.header.interpolation == InterpolationScheme{});
  EXPECT_EQ(db.header.interpolation.spatial_nodes_per_triangle, 6);
  EXPECT_EQ(db.header.interpolation.temperature_spline_degree, 3);
  EXPECT_EQ(db.header.main_allowable_stress_pa, 6e8);
}

// Versions 1 and 2 (committed files written by those versions' writers) still open, and
// their strokes equal a version-3 file's of the same contents, bit for bit.
TEST_F(DatabaseFormat, VersionOneAndTwoFilesOpenWithTheSameStrokes) {
  const Database v3 = ReadDatabase(path_, true);
  for (int version : {1, 2}) {
    const Database old =
        ReadDatabase(std::string(FASTCAL_SOURCE_DIR) + "/tests/data/format_v" + std::to_string(version) + "_small.h5", true);
    EXPECT_EQ(old.format_version, version);
    ASSERT_EQ(old.strokes_m.size(), v3.strokes_m.size());
    EXPECT_EQ(std::memcmp(old.strokes_m.data(), v3.strokes_m.data(), v3.strokes_m.size() * sizeof(double)), 0) << "version " << version;
    EXPECT_EQ(old.header.s0_m, v3.header.s0_m);
    EXPECT_EQ(old.header.layout_sha256, v3.header.layout_sha256);
    EXPECT_TRUE(old.header.interpolation == InterpolationScheme{});  // not stored before 3: the one scheme
    EXPECT_TRUE(std::isnan(old.header.down_max_tension_n));          // not recorded before 3
    if (version == 1) EXPECT_TRUE(std::isnan(old.header.stroke_min_m));
    if (version == 2) EXPECT_EQ(old.header.stroke_max_m, 0.6);
  }
}

}  // namespace
}  // namespace fastcal::database
