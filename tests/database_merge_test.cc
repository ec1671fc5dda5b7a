// Merge semantics (issue 17, defect 12): an incomplete or mixed shard set is refused
// (unless allow_incomplete) and the message names the identity field that differs.
#include "database/merge.h"
#include "mesh/layout_generator.h"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>
#include <vector>

namespace fastcal::database {
namespace {

namespace fs = std::filesystem;

struct Shard {
  DatabaseHeader header;
  std::vector<EntryRecord> entries;
};

// Shard k of 2 of a 19-point, 2-temperature, 3-actuator table: points p with p % 2 == k - 1.
Shard MakeShard(int k, const std::string& option = "a") {
  Shard s;
  DatabaseHeader& h = s.header;
  h.software_version = "test";
  h.model_name = "m";
  h.model_sha256 = "M";
  h.layout = mesh::SmallLayout(30.0, 15.0, 12.4, 1);
  h.temperatures_c = {0, 20};
  for (int a = 0; a < 3; ++a) {
    h.node_positions_m.insert(h.node_positions_m.end(), {1.0 * a, 0.0, -300.0});
    h.s0_m.push_back(0);
    h.actuator_ids.push_back("N" + std::to_string(a));
  }
  h.layout_sha256 = LayoutHash(h.layout, h.temperatures_c);
  h.shard = fmt::format("{}/2", k);
  h.build_options_json = fmt::format("{{\"calibration\": \"{}\", \"shard\": \"{}\"}}", option, h.shard);
  for (int t = 0; t < 2; ++t)
    for (int p = k - 1; p < static_cast<int>(h.layout.points.size()); p += 2) {
      EntryRecord e;
      e.t_index = t, e.p_index = p, e.status = EntryStatus::kConverged, e.safe = 1;
      e.strokes_m = {0.001 * p, 0.002 * t, 0.0};
      e.actuator_status = {0, 0, 0};
      s.entries.push_back(e);
    }
  return s;
}

std::string MergeError(const std::vector<std::string>& inputs, const std::string& out, bool allow_incomplete = false) {
  try {
    MergeDatabases(inputs, out, true, {}, allow_incomplete);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

class DatabaseMerge : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("fastcal_merge_test_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Write(const std::string& name, const Shard& s) {
    const std::string path = (dir_ / name).string();
    WriteDatabase(path, s.header, s.entries);
    return path;
  }
  fs::path dir_;
};

TEST_F(DatabaseMerge, CompleteSetMerges) {
  const std::string a = Write("a.h5", MakeShard(1)), b = Write("b.h5", MakeShard(2)), out = (dir_ / "out.h5").string();
  EXPECT_EQ(MergeError({a, b}, out), "");
  const Database db = ReadDatabase(out);
  EXPECT_TRUE(db.complete);
  EXPECT_EQ(db.Strokes(1, 5)[1], 0.002);
}

// Before: merging one shard of two exited 0 without a word.
TEST_F(DatabaseMerge, IncompleteSetIsRefusedUnlessAllowed) {
  const std::string a = Write("a.h5", MakeShard(1)), out = (dir_ / "out.h5").string();
  const std::string err = MergeError({a}, out);
  EXPECT_NE(err.find("the set is incomplete: 18 of 38 entries are pending"), std::string::npos) << err;
  EXPECT_NE(err.find("shards not given: 2/2"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(out));
  EXPECT_EQ(MergeError({a}, out, /*allow_incomplete=*/true), "");
  EXPECT_FALSE(ReadDatabase(out, false).complete);
}

// Before: "comes from another model, layout or options", without saying which.
TEST_F(DatabaseMerge, MixedSetNamesTheDifferingField) {
  const std::string a = Write("a.h5", MakeShard(1)), out = (dir_ / "out.h5").string();
  Shard model = MakeShard(2);
  model.header.model_sha256 = "M2";
  EXPECT_NE(MergeError({a, Write("m.h5", model)}, out).find("differing model_sha256 (M2 vs M)"), std::string::npos);
  Shard temps = MakeShard(2);
  temps.header.temperatures_c = {0, 25};
  temps.header.layout_sha256 = LayoutHash(temps.header.layout, temps.header.temperatures_c);
  EXPECT_NE(MergeError({a, Write("t.h5", temps)}, out).find("differing layout_sha256"), std::string::npos);
  const std::string opt = MergeError({a, Write("o.h5", MakeShard(2, "b"))}, out);
  EXPECT_NE(opt.find("differing build option 'calibration'"), std::string::npos) << opt;
  Shard split = MakeShard(2);
  split.header.shard = "2/3";
  split.header.build_options_json = "{\"calibration\": \"a\", \"shard\": \"2/3\"}";
  const std::string mixed = MergeError({a, Write("s.h5", split)}, out);
  EXPECT_NE(mixed.find("differing the shard count (shard 2/3 vs 1/2"), std::string::npos) << mixed;
}

}  // namespace
}  // namespace fastcal::database
