// Bad model input gets a clear error naming the file, the row or key and the value.
#include "models/reflector_model.h"
#include "util/file.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <regex>
#include <set>
#include <sstream>
#include <stdexcept>

namespace fastcal::models {
namespace {

namespace fs = std::filesystem;

std::string Slurp(const fs::path& p) { return util::ReadFile(p.string()); }

void Spit(const fs::path& p, const std::string& s) { std::ofstream(p) << s; }

// A scratch copy of the bundled model in which one file is edited.
class ModelsInput : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("fastcal_input_" + std::to_string(::getpid()) + "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    for (const char* f : {"model.toml", "nodes.csv", "actuators.csv", "panels.csv"})
      fs::copy_file(fs::path(FASTCAL_SOURCE_DIR) / "models/fast" / f, dir_ / f);
  }
  void TearDown() override { fs::remove_all(dir_); }
  void Edit(const std::string& file, const std::function<std::string(std::string)>& f) { Spit(dir_ / file, f(Slurp(dir_ / file))); }
  // Loading (config + geometry; no form-finding needed to reject input) must throw
  // with every expected fragment in the message.
  void ExpectError(const std::vector<std::string>& fragments) {
    try {
      const ModelConfig c = LoadModelConfig((dir_ / "model.toml").string());
      LoadGeometry(c);
      FAIL() << "no error";
    } catch (const std::runtime_error& e) {
      for (const auto& f : fragments)
        EXPECT_NE(std::string(e.what()).find(f), std::string::npos) << "message: " << e.what() << "\nmissing: " << f;
    }
  }
  static std::string Replace(std::string s, const std::string& from, const std::string& to) {
    const auto at = s.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    return s.replace(at, from.size(), to);
  }
  fs::path dir_;
};

TEST_F(ModelsInput, TheUneditedCopyLoads) {
  const ModelConfig c = LoadModelConfig((dir_ / "model.toml").string());
  const Geometry g = LoadGeometry(c);
  EXPECT_EQ(g.ids.size(), 2226u);
  EXPECT_EQ(g.main_cables.size(), 6525u);
  EXPECT_EQ(g.boundary_nodes.size(), 150u);
}

TEST_F(ModelsInput, MissingFile) {
  fs::remove(dir_ / "panels.csv");
  ExpectError({"panels.csv", "cannot open"});
}

TEST_F(ModelsInput, WrongColumns) {
  Edit("nodes.csv", [](std::string s) { return Replace(s, "id,x,y,z", "id,x,y"); });
  ExpectError({"nodes.csv", "line 1", "header"});
}

TEST_F(ModelsInput, MissingCellInARow) {
  Edit("actuators.csv", [](std::string s) { return Replace(s, "B1,6.1935,8.5250,", "B1,6.1935,"); });
  ExpectError({"actuators.csv", "line 3", "columns"});
}

TEST_F(ModelsInput, DuplicateId) {
  Edit("nodes.csv", [](std::string s) { return Replace(s, "C1,9.8827", "B1,9.8827"); });
  ExpectError({"nodes.csv", "line 4", "duplicate node id 'B1'"});
}

TEST_F(ModelsInput, NotANumber) {
  Edit("nodes.csv", [](std::string s) { return Replace(s, "D1,0.0000,-10.3910", "D1,nan,-10.3910"); });
  ExpectError({"nodes.csv", "line 5", "'x'", "'nan'"});
}

TEST_F(ModelsInput, PanelWithUnknownNode) {
  Edit("panels.csv", [](std::string s) { return Replace(s, "A0,B1,C1", "A0,B1,Z9"); });
  ExpectError({"panels.csv", "line 2", "unknown node 'Z9'"});
}

TEST_F(ModelsInput, ActuatorForUnknownNode) {
  Edit("actuators.csv", [](std::string s) { return Replace(s, "\nC1,", "\nQ1,"); });
  ExpectError({"actuators.csv", "unknown node id 'Q1'"});
}

TEST_F(ModelsInput, NonPositiveSection) {
  Edit("model.toml", [](std::string s) { return Replace(s, "area = { value = 700.0", "area = { value = -700.0"); });
  ExpectError({"model.toml", "main_cable.area", "-700", "out of range"});
}

TEST_F(ModelsInput, NonPositiveModulus) {
  Edit("model.toml", [](std::string s) { return Replace(s, "value = 1.95e11", "value = 0.0"); });
  ExpectError({"model.toml", "steel.youngs_modulus", "out of range"});
}

TEST_F(ModelsInput, UnitNotAccepted) {
  Edit("model.toml", [](std::string s) { return Replace(s, "value = 98.7, unit = \"mm^2\"", "value = 98.7, unit = \"cm^2\""); });
  ExpectError({"model.toml", "down_cable.area", "\"cm^2\"", "mm^2"});
}

TEST_F(ModelsInput, ValueOutOfRangeForItsUnit) {
  // 250.4 read as millimetres is absurd for the ear-plate radius.
  Edit("model.toml", [](std::string s) { return Replace(s, "value = 250.4, unit = \"m\"", "value = 250.4, unit = \"mm\""); });
  ExpectError({"model.toml", "ring_girder.ear_plate_radius", "250.4 mm", "out of range"});
}

TEST_F(ModelsInput, CoordinatesInTheWrongUnit) {
  Edit("nodes.csv", [](std::string s) { return Replace(s, "A0,0.0000,0.0000,-300.4000", "A0,0.0000,0.0000,-300400.0"); });
  ExpectError({"nodes.csv", "line 2", "'A0'", "wrong units"});
}

TEST_F(ModelsInput, UnknownOption) {
  Edit("model.toml", [](std::string s) { return Replace(s, "convention = \"fast\"", "convention = \"nasa\""); });
  ExpectError({"model.toml", "paraboloid.convention", "\"nasa\""});
}

TEST_F(ModelsInput, MissingKey) {
  Edit("model.toml", [](std::string s) { return std::regex_replace(s, std::regex("node_disc_mass = [^\n]*\n"), ""); });
  ExpectError({"model.toml", "loads.node_disc_mass", "missing"});
}

TEST_F(ModelsInput, TomlSyntaxError) {
  Edit("model.toml", [](std::string s) { return Replace(s, "[steel]", "[steel"); });
  ExpectError({"model.toml", "line"});
}

// Loading without the base state (no form-finding): the counts and tables are there,
// the base state is refused with a clear message.
TEST_F(ModelsInput, LoadWithoutFormFinding) {
  LoadOptions o;
  o.form_find = false;
  const ReflectorModel m = ReflectorModel::Load((dir_ / "model.toml").string(), o);
  EXPECT_FALSE(m.has_base_state());
  EXPECT_EQ(m.num_nodes(), 2226);
  EXPECT_EQ(m.down_end(), static_cast<int>(m.structure().cables.size()));
  EXPECT_EQ(static_cast<int>(m.structure().nodes.size()), m.num_nodes() + m.num_ear_plates());
  try {
    m.base_strokes();
    FAIL() << "no error";
  } catch (const std::logic_error& e) {
    EXPECT_NE(std::string(e.what()).find("base_strokes() needs the form-found base state"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("model.toml"), std::string::npos) << e.what();
  }
  EXPECT_THROW(m.base_tensions(), std::logic_error);
  EXPECT_THROW(m.BaseLoadCase(), std::logic_error);
  o.form_find = true;
  o.form_finding.max_iterations = 0;
  try {
    ReflectorModel::Load((dir_ / "model.toml").string(), o);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("form_finding: max_iterations must be >= 1, got 0"), std::string::npos) << e.what();
  }
}

TEST_F(ModelsInput, StrokeTableErrors) {
  LoadOptions o;
  o.form_find = false;  // the stroke table needs the ids and the actuator range only
  const ReflectorModel m = ReflectorModel::Load((dir_ / "model.toml").string(), o);
  // Strokes spread over the actuator range, with full 17-digit mantissas.
  const auto& c = m.config();
  Eigen::VectorXd s(m.num_nodes());
  for (int i = 0; i < s.size(); ++i) s[i] = c.stroke_min_m + (c.stroke_max_m - c.stroke_min_m) * (i + 0.5) / s.size() / 3.0;
  Spit(dir_ / "ok.csv", StrokesCsv(s, m));
  EXPECT_EQ(ReadStrokes((dir_ / "ok.csv").string(), m), s);  // bit for bit
  auto expect = [&](const std::string& text, const std::string& fragment) {
    Spit(dir_ / "bad.csv", text);
    try {
      ReadStrokes((dir_ / "bad.csv").string(), m);
      FAIL() << "no error for " << fragment;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    }
  };
  const std::string good = Slurp(dir_ / "ok.csv");
  expect(Replace(good, "\nB1,", "\nX1,"), "unknown actuator id 'X1'");
  expect(std::regex_replace(good, std::regex("\nC1,[^\n]*"), ""), "no stroke for actuator 'C1'");
  expect(std::regex_replace(good, std::regex("\nC1,[^\n]*"), "\nC1,0.9"), "outside the actuator range");
  expect(std::regex_replace(good, std::regex("\nC1,[^\n]*"), "\nC1,inf"), "not a finite number");
}

// Issue 17, defect 6: one interior panel removed from panels.csv leaves a hole whose
// three edges were counted as boundary (before: "153 ear plates, 153 boundary
// cables", exit 0). The boundary must be one loop at the rim.
TEST_F(ModelsInput, PanelHoleIsRefused) {
  const Geometry g = LoadGeometry(LoadModelConfig((dir_ / "model.toml").string()));
  std::set<int> rim(g.boundary_nodes.begin(), g.boundary_nodes.end());
  // The first panel none of whose nodes (nor any neighbour panel's) is on the rim.
  std::set<int> near_rim = rim;
  for (const auto& p : g.panels)
    if (rim.count(p[0]) || rim.count(p[1]) || rim.count(p[2])) near_rim.insert(p.begin(), p.end());
  size_t victim = g.panels.size();
  for (size_t k = 0; k < g.panels.size() && victim == g.panels.size(); ++k)
    if (!near_rim.count(g.panels[k][0]) && !near_rim.count(g.panels[k][1]) && !near_rim.count(g.panels[k][2])) victim = k;
  ASSERT_LT(victim, g.panels.size());
  Edit("panels.csv", [&](std::string s) {
    std::istringstream in(s);
    std::string line, out;
    for (size_t row = 0; std::getline(in, line); ++row)
      if (row != victim + 1) out += line + "\n";  // row 0 is the header
    return out;
  });
  ExpectError({"panels.csv", "boundary is 2 loops", "a loop of 3 nodes", g.ids[g.panels[victim][0]], "hole", "one loop at the rim"});
}

// A panel mesh whose boundary is one loop but passes a node twice (two panels meeting
// at a vertex only) is refused too.
TEST_F(ModelsInput, PanelBoundaryThroughANodeTwiceIsRefused) {
  const Geometry g = LoadGeometry(LoadModelConfig((dir_ / "model.toml").string()));
  // Remove every panel around one interior node but two opposite ones: the boundary
  // there passes the node on four boundary edges.
  const int node = g.panels[0][0];  // A0, the centre
  std::vector<size_t> around;
  for (size_t k = 0; k < g.panels.size(); ++k)
    if (g.panels[k][0] == node || g.panels[k][1] == node || g.panels[k][2] == node) around.push_back(k);
  ASSERT_GE(around.size(), 5u);
  // Keep around[0] and a panel sharing no edge with it.
  std::set<size_t> drop(around.begin(), around.end());
  drop.erase(around[0]);
  for (size_t k : around) {
    int shared = 0;
    for (int a : g.panels[k])
      for (int b : g.panels[around[0]]) shared += a == b;
    if (shared == 1) {
      drop.erase(k);
      break;
    }
  }
  Edit("panels.csv", [&](std::string s) {
    std::istringstream in(s);
    std::string line, out;
    for (size_t row = 0; std::getline(in, line); ++row)
      if (row == 0 || !drop.count(row - 1)) out += line + "\n";
    return out;
  });
  ExpectError({"panels.csv", "'" + g.ids[node] + "' is on 4 boundary edges", "one simple loop at the rim"});
}

// Issue 17, defect 16: unknown keys of the model file are errors naming the key, its
// table and the nearest known key (before: ignored, a misspelt key silently default).
TEST_F(ModelsInput, UnknownKeyIsRefusedWithTheNearestKnownKey) {
  // A misspelt optional key ([update] ea_scale would silently stay 1).
  Spit(dir_ / "corr.csv", "id,down_length_correction_m\n");
  Edit("model.toml", [](std::string s) { return s + "\n[update]\nea_scal = 1.01\n"; });
  ExpectError({"model.toml", "unknown key 'update.ea_scal' in table [update]", "did you mean update.ea_scale?"});
}

TEST_F(ModelsInput, ExtraKeyInATableIsRefused) {
  Edit("model.toml", [](std::string s) {
    return Replace(s, "project_nodes_to_sphere = true", "project_nodes_to_sphere = true\nproject_node_to_sphere = false");
  });
  ExpectError({"model.toml", "unknown key 'geometry.project_node_to_sphere' in table [geometry]",
               "did you mean geometry.project_nodes_to_sphere?"});
}

TEST_F(ModelsInput, MisspeltRequiredKeyNamesTheUnknownOne) {
  Edit("model.toml", [](std::string s) { return Replace(s, "thermal_expansion = {", "thermal_expanson = {"); });
  ExpectError({"model.toml", "steel.thermal_expansion: missing", "unknown key 'steel.thermal_expanson': misspelt?"});
}

TEST_F(ModelsInput, UnknownTableIsRefused) {
  Edit("model.toml", [](std::string s) { return s + "\n[pilars]\ncount = 50\n"; });
  ExpectError({"model.toml", "unknown table 'pilars' at the top level", "did you mean [pillars]?"});
}

TEST_F(ModelsInput, UnknownParameterFieldIsRefused) {
  Edit("model.toml", [](std::string s) { return Replace(s, "note = \"cable modulus 190 +- 10 GPa\"", "nte = \"cable modulus\""); });
  ExpectError({"model.toml", "steel.youngs_modulus", "unknown field 'nte'", "did you mean note?"});
}

// An updated model's [update] provenance keys (written by update-model) are known.
TEST_F(ModelsInput, UpdateProvenanceKeysAreKnown) {
  Spit(dir_ / "corr.csv", "id,down_length_correction_m\n");
  Edit("model.toml", [](std::string s) {
    return s +
           "\n[update]\nparent_sha256 = \"x\"\nea_scale = 1.001\nea_scale_sigma = 0.001\ndown_length_corrections = \"corr.csv\"\n"
           "summary = \"s\"\n[[update.surveys]]\nfile = \"a.csv\"\nsha256 = \"y\"\n";
  });
  const ModelConfig c = LoadModelConfig((dir_ / "model.toml").string());
  EXPECT_TRUE(c.has_update);
  EXPECT_EQ(c.update_ea_scale, 1.001);
}

TEST(ModelsEditDistance, Levenshtein) {
  EXPECT_EQ(EditDistance("", ""), 0u);
  EXPECT_EQ(EditDistance("kitten", "sitting"), 3u);
  EXPECT_EQ(EditDistance("ea_scal", "ea_scale"), 1u);
  EXPECT_EQ(EditDistance("abc", ""), 3u);
  EXPECT_EQ(EditDistance("flaw", "lawn"), 2u);
}

}  // namespace
}  // namespace fastcal::models
