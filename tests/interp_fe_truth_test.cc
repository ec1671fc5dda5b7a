// End to end against FE truth: a small database built by the virtual calibration,
// interpolated at interior apexes of a triangle, against the virtual calibration at
// those apexes. The improved method (eq. 13) must beat the initial one everywhere.
#include "calib/build.h"
#include "interp/interpolator.h"
#include "mesh/layout_generator.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>

namespace fastcal::interp {
namespace {

TEST(InterpFeTruth, ImprovedMethodBeatsTheInitialOneAtInteriorApexes) {
  namespace fs = std::filesystem;
  const models::ReflectorModel m = models::ReflectorModel::Load(std::string(FASTCAL_SOURCE_DIR) + "/models/fast/model.toml");
  const mesh::Layout layout = mesh::SmallLayout(30.0, 15.0, 12.4, 1);
  const std::string path = (fs::temp_directory_path() / ("fe_truth_" + std::to_string(::getpid()) + ".h5")).string();
  calib::BuildOptions o;
  o.out_path = path;
  o.overwrite = true;
  const calib::BuildSummary bs = calib::RunBuild(m, layout, {10.0, 20.0}, o);
  ASSERT_TRUE(bs.ok) << bs.BriefReport();
  const auto ip = Interpolator::Open(path);
  calib::VirtualCalibrator cal(m);
  const auto& tri = layout.triangles[0];
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k) c += layout.points[tri[k]].direction;
  c.normalize();
  std::vector<Eigen::Vector3d> apexes = {c};
  for (int k = 0; k < 6; ++k) apexes.push_back((c + 0.5 * (layout.points[tri[k]].direction - c)).normalized());
  double sum_ratio = 0;
  for (const auto& p : apexes) {
    const calib::CalibrationResult truth = cal.Calibrate(p, 10.0);
    ASSERT_TRUE(truth.report.converged) << truth.report.BriefReport();
    const QueryResult ri = ip->QueryAxis(p, 10.0, Method::kInitial);
    const QueryResult rm = ip->QueryAxis(p, 10.0, Method::kImproved);
    ASSERT_TRUE(ri.ok() && rm.ok());
    const double rms_i = std::sqrt((ri.strokes_m - truth.strokes_m).squaredNorm() / m.num_nodes());
    const double rms_m = std::sqrt((rm.strokes_m - truth.strokes_m).squaredNorm() / m.num_nodes());
    std::printf("apex (%.3f, %.3f, %.3f): RMS error initial %.3f mm, improved %.3f mm, ratio %.1f %%\n", p.x(), p.y(), p.z(), 1e3 * rms_i,
                1e3 * rms_m, 100 * rms_m / rms_i);
    EXPECT_LT(rms_m, rms_i);
    sum_ratio += rms_m / rms_i;
  }
  std::printf("mean ratio improved / initial: %.1f %% (paper: 10-15 %%)\n", 100 * sum_ratio / apexes.size());
  EXPECT_LT(sum_ratio / apexes.size(), 0.5);
  fs::remove(path);
}

}  // namespace
}  // namespace fastcal::interp
