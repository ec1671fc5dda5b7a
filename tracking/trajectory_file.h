// The HDF5 trajectory of a track (docs/tracking.md "Outputs"), in the database's
// conventions (units and description attributes on every dataset):
//
//   /                           attrs: format = "fastcal-trajectory", format_version = 1,
//                               software_version, database, start_utc, summary (JSON text)
//   /time_s                     [N] seconds after start_utc (dimension scale of dim 0 below)
//   /compass_azimuth_deg, /model_azimuth_deg, /zenith_deg, /temperature_c   [N]
//   /fd_max_speed_m_s, /analytic_max_speed_m_s, /fd_vs_analytic_m_s          [N]
//   /fd_max_actuator, /analytic_max_actuator, /released_count, /triangle     [N] int32 (-1: none)
//   /status [N] int8 (interp::QueryStatus, 0 ok), /flags [N] uint32 (tracking::StepFlag bits)
//   /actuator_ids               [A] fixed-length strings (dimension scale of dim 1 of strokes_m)
//   /strokes_m                  [N][A] float64 (or float32), NaN for a refused step;
//                               chunks [256][A], no filters (written whole, directly)
//
// The file is written to a temporary name beside `path` and renamed by Finish, so an
// interrupted run leaves no partial trajectory.
#pragma once

#include "tracking/trajectory.h"

#include <memory>
#include <string>
#include <vector>

namespace fastcal::tracking {

class TrajectoryWriter {
 public:
  // Creates the file for `num_steps` steps of `actuator_ids.size()` actuators. Throws
  // std::runtime_error naming the path on failure. float32: strokes as float32 (half
  // the size; 0.06 um resolution at 1 m) instead of float64.
  TrajectoryWriter(const std::string& path, int num_steps, const std::vector<std::string>& actuator_ids, bool float32);
  ~TrajectoryWriter();
  // The strokes of step k (k = 0, 1, ... in order; size A).
  void Append(int k, const Eigen::VectorXd& strokes_m);
  // Writes the per-step datasets and the root attributes, closes and renames.
  void Finish(const std::vector<TrackStep>& steps, const std::string& start_utc, const std::string& database,
              const std::string& summary_json, const std::string& software_version);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fastcal::tracking
