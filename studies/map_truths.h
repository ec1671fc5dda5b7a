// The FE truths of an error map in a file (`fastcal error-study --map --map-truths-out`),
// so that the map can be evaluated again without the FE (`--map-truths-in`): the FE
// part of a whole-cap map is minutes, its interpolation part seconds.
//
// Format (little-endian, all counts int32, reals float64):
//   "FCMAPTRUTH1\n" (12 bytes), num_actuators, temperature_c, count, then per truth:
//   label (length + bytes), azimuth_deg, zenith_deg, axis[3], chain, converged (int8),
//   cold_start (int8), time_s, shape_rms_m, released, message (length + bytes), and if
//   converged strokes_m[num_actuators] and status[num_actuators] (int8, calib::NodeStatus).
#pragma once

#include "studies/error_study.h"

#include <string>
#include <vector>

namespace fastcal::studies {

// Writes atomically. Throws std::invalid_argument if a converged truth's size is not
// num_actuators, std::runtime_error naming the path on an I/O failure.
void WriteMapTruths(const std::string& path, const std::vector<MapTruth>& truths, int num_actuators, double temperature_c);

struct MapTruthFile {
  int num_actuators = 0;
  double temperature_c = 0;
  std::vector<MapTruth> truths;
};
// Throws std::runtime_error naming the path and what is wrong (missing, not a truth
// file, truncated, a status out of range).
MapTruthFile ReadMapTruths(const std::string& path);

}  // namespace fastcal::studies
