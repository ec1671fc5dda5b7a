// The database header's model facts (calib/database_header.h) and the stored actuator
// status codes: the file's code list (database::ActuatorStatusCodeNames, written into
// /entries/actuator_status) is calib::NodeStatus, value for value and name for name;
// the header carries the model's limits and paraboloid, and they survive a write and a
// read (format version 3, /limits).
#include "calib/coupled_system.h"
#include "calib/database_header.h"
#include "mesh/layout_generator.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>
#include <vector>

namespace fastcal::calib {
namespace {

TEST(CalibDatabaseHeader, StoredActuatorStatusCodesAreNodeStatus) {
  const std::vector<std::string>& names = database::ActuatorStatusCodeNames();
  ASSERT_EQ(names.size(), static_cast<size_t>(NodeStatus::kMaxMainStress) + 1) << "every NodeStatus has a stored code, 0 to 5";
  for (size_t k = 0; k < names.size(); ++k) EXPECT_EQ(names[k], NodeStatusName(static_cast<NodeStatus>(k))) << "code " << k;
  EXPECT_EQ(static_cast<int>(NodeStatus::kMaxMainStress), 5);
}

TEST(CalibDatabaseHeader, LimitsAndParaboloidOfTheModelSurviveTheFile) {
  const models::ReflectorModel model = models::ReflectorModel::Load(models::DefaultModelPath());
  const auto& mc = model.config();
  const mesh::Layout layout = mesh::SmallLayout(30.0, 15.0, 12.4, 1);
  database::DatabaseHeader h = MakeDatabaseHeader(model, layout, {10, 20}, Eigen::VectorXd::Zero(model.num_nodes()));
  EXPECT_EQ(h.stroke_min_m, mc.stroke_min_m);
  EXPECT_EQ(h.stroke_max_m, mc.stroke_max_m);
  EXPECT_EQ(h.down_min_tension_n, mc.down_min_tension_n);
  EXPECT_EQ(h.down_max_tension_n, mc.down_max_tension_n);
  EXPECT_EQ(h.main_allowable_stress_pa, mc.main_allowable_stress_pa);
  EXPECT_GT(h.down_max_tension_n, h.down_min_tension_n);
  EXPECT_GT(h.main_allowable_stress_pa, 0);
  // No entries (all pending): the header alone round-trips.
  const std::string path =
      (std::filesystem::temp_directory_path() / ("fastcal_header_test_" + std::to_string(::getpid()) + ".h5")).string();
  database::WriteDatabase(path, h, {});
  const database::Database db = database::ReadDatabase(path, false);
  std::filesystem::remove(path);
  EXPECT_EQ(db.format_version, database::kFormatVersion);
  EXPECT_EQ(db.header.stroke_min_m, mc.stroke_min_m);
  EXPECT_EQ(db.header.stroke_max_m, mc.stroke_max_m);
  EXPECT_EQ(db.header.down_min_tension_n, mc.down_min_tension_n);
  EXPECT_EQ(db.header.down_max_tension_n, mc.down_max_tension_n);
  EXPECT_EQ(db.header.main_allowable_stress_pa, mc.main_allowable_stress_pa);
  EXPECT_TRUE(db.header.interpolation == database::InterpolationScheme{});
  EXPECT_EQ(db.header.paraboloid_convention, h.paraboloid_convention);
}

}  // namespace
}  // namespace fastcal::calib
