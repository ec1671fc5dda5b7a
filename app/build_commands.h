// Subcommands of the database: build, merge, info.
#pragma once

#include "database/database.h"

#include <CLI/CLI.hpp>

#include <string>
#include <vector>

namespace fastcal::app {

// The layout and temperatures of a build (shared by the build's options).
struct LayoutArgs {
  std::string layout = "default";  // default | small | files
  std::string coordinates, topology;
  int num_vertices = 1049, num_rim_vertices = 92;
  double edge_length_m = 0;
  double small_azimuth_deg = 30, small_zenith_deg = 15, small_edge_m = 12.4;
  int small_rings = 1;
  std::string temperatures = "-10:5:40";
};

struct BuildArgs {
  std::string model, out = "fastcal.h5", shard = "1/1", warm_start;
  LayoutArgs layout;
  int threads = 0;
  bool resume = false, overwrite = false;
  bool fixed_ear_plates = false;  // --fixed-ear-plates: ring-girder model "fixed" (a model of another hash)
  double snapshot_s = 600;
  int strokes_deflate = 0;
};
void AddBuildOptions(CLI::App* cmd, BuildArgs* a);
void RunBuildCommand(const BuildArgs& a);

struct MergeArgs {
  std::vector<std::string> inputs;
  std::string out;
  bool overwrite = false, allow_incomplete = false;
  database::WriteOptions write;
};
void AddMergeOptions(CLI::App* cmd, MergeArgs* a);
void RunMerge(const MergeArgs& a);

struct InfoArgs {
  std::string db;
  bool json = false;  // --json: the summary as JSON
};
void AddInfoOptions(CLI::App* cmd, InfoArgs* a);
void RunInfo(const InfoArgs& a);

// fastcal verify FILE: every check of the open (ReadDatabase with the tables: format,
// shapes, the Fletcher-32 checksum of every chunk of a version-2 file, the plausibility
// of S0, strokes, temperatures and layout hash); prints what was checked, throws
// std::runtime_error naming the dataset and entry on the first failure.
struct VerifyArgs {
  std::string db;
};
void AddVerifyOptions(CLI::App* cmd, VerifyArgs* a);
void RunVerify(const VerifyArgs& a);

}  // namespace fastcal::app
