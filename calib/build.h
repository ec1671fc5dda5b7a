// The overnight database build (paper section 3.8, DESIGN.md sections 6-7): every
// (temperature, standard paraboloid) entry virtually calibrated, in parallel, into
// one HDF5 database.
//
// Order and determinism: the layout's points form a graph (six-node triangles); a
// breadth-first tree from the point nearest the zenith gives each point a parent. A
// point's entries form a chain over the temperatures in increasing order: entry
// (T_0, p) starts from its parent's (T_0, parent) strokes (their equilibrium state
// recomputed by a forward solve from the base state), entry (T_j, p) from (T_{j-1}, p).
// Each chain runs on a fresh calibrator, so every entry is a pure function of the
// model, the options and its parent's stored strokes: the table is the same bit for
// bit whatever the number of threads, and after an interruption. Chains of one tree
// level run in parallel (OpenMP).
//
// Checkpoint: each finished chain is appended to OUT.journal (records with CRC-32,
// fsync'ed); a kill -9 at any moment loses at most the chains in flight. --resume
// reads the journal (dropping a torn last record and any incomplete chain), skips
// the chains done and ends with the same file as an uninterrupted build. A journal
// from another model, layout, temperature list, options or shard is refused.
// Snapshots: the HDF5 database (partial: pending entries are NaN with status 0) is
// rewritten atomically every snapshot interval and at the end.
//
// Shards: the chains of the tree's first two levels are calibrated by every shard;
// the subtrees below are dealt to the N shards (largest first, to the least loaded).
// Merging the shards' databases gives the single build's table.
#pragma once

#include "calib/calibration.h"
#include "database/database.h"
#include "mesh/layout.h"
#include "models/reflector_model.h"

#include <functional>
#include <string>
#include <vector>

namespace fastcal::calib {

struct BuildOptions {
  std::string out_path;             // the database (HDF5)
  bool resume = false;              // continue from OUT.journal
  bool overwrite = false;           // replace an existing database (never a journal)
  int threads = 0;                  // 0: OpenMP default
  int shard_index = 0, shard_count = 1;  // build shard k (0-based) of N
  double snapshot_interval_s = 600; // partial database rewrite interval
  database::WriteOptions write;               // the stroke table's compression
  CalibrationOptions calibration;   // first attempt
  CalibrationOptions retry;         // retry of a failed entry (cold start, finer continuation)
  std::string software_version;
  bool Check(std::string* why) const;
};

// Progress: entries done, total to do in this run, failures so far, elapsed seconds.
struct BuildProgress {
  int done = 0, total = 0, failed = 0, skipped = 0;
  double elapsed_s = 0;
};

struct BuildSummary {
  bool ok = false;
  std::string message;
  int entries_total = 0;    // in this shard
  int entries_done = 0;     // computed in this run
  int entries_resumed = 0;  // taken from the journal
  int entries_failed = 0;
  std::vector<std::string> failures;  // "T=..., apex (az, zen): why"
  double time_s = 0;
  std::string BriefReport() const;
};

// The breadth-first parent of every point (-1 for the root) and its depth.
void LayoutTree(const mesh::Layout& layout, std::vector<int>* parent, std::vector<int>* depth);
// The points whose chains shard k of N builds.
std::vector<int> ShardPoints(const mesh::Layout& layout, int shard_index, int shard_count);

BuildSummary RunBuild(const models::ReflectorModel& model, const mesh::Layout& layout,
                      const std::vector<double>& temperatures_c, const BuildOptions& options,
                      const std::function<void(const BuildProgress&)>& progress = nullptr);

// Joins shard databases into one; throws unless they come from the same model,
// layout, temperatures and options, and agree bit for bit where they overlap.
void MergeDatabases(const std::vector<std::string>& inputs, const std::string& out_path, bool overwrite,
                    const database::WriteOptions& write = {});

}  // namespace fastcal::calib
