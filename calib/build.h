// The overnight database build (paper section 3.8; docs/database.md "Building"): every
// (temperature, standard paraboloid) entry virtually calibrated, in parallel, into
// one HDF5 database.
//
// Order and determinism: the layout's points form a graph (six-node triangles); a
// breadth-first tree from the point nearest the zenith gives each point a parent. A
// point's entries form a chain over the temperatures in increasing order: entry
// (T_0, p) starts from its parent's (T_0, parent) strokes (their equilibrium state
// recomputed by a forward solve from the base state; a warm-started build takes the
// state the parent's calibration converged to, kept in the journal), entry (T_j, p)
// from (T_{j-1}, p). Each chain runs on a fresh calibrator, so every entry is a pure
// function of the model, the options and its parent's stored strokes (and kept state):
// the table is the same bit for bit whatever the number of threads, and after an
// interruption. Chains of one tree level run in parallel (`threads` std::threads).
//
// Checkpoint: each finished chain is appended to OUT.journal (records with CRC-32,
// fsync'ed; a warm-started build adds the state of the chain's first entry when another
// chain starts from it); a kill -9 at any moment loses at most the chains in flight. --resume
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
#include "database/merge.h"
#include "mesh/layout.h"
#include "models/reflector_model.h"

#include <functional>
#include <string>
#include <utility>
#include <vector>

namespace fastcal::calib {

// Every field that changes a stored number or byte is part of the build identity
// (BuildIdentityFields); the others are marked "not in the identity" with the reason.
struct BuildOptions {
  std::string out_path;                  // the database (HDF5); not in the identity: where, not what
  bool resume = false;                   // continue from OUT.journal; not in the identity: how to start
  bool overwrite = false;                // replace an existing database (never a journal); not in the identity
  int threads = 0;                       // 0: OpenMP default (omp_get_max_threads); not in the identity: the table is the same
                                         // bit for bit for any thread count (see the file comment)
  int shard_index = 0, shard_count = 1;  // build shard k (0-based) of N
  double snapshot_interval_s = 600;      // partial database rewrite interval [s], > 0; not in the
                                         // identity: when partial files are written, not what the final holds
  database::WriteOptions write;          // the stroke table's filter; not in the identity (see BuildIdentityFields)
  CalibrationOptions calibration;        // first attempt
  CalibrationOptions retry;              // retry of a failed entry (cold start, finer continuation)
  std::string software_version;          // stored in the database; a journal of another version is refused
  // Warm start (issue 16): regenerate from this old database (after a model update). The
  // chains are the cold build's; from an apex's third entry on, each entry starts from the
  // apex's last new entries extrapolated in temperature plus the old chain's extrapolation
  // error (ExtrapolateWithOldChain, calib/chain_predictor.h); the first two from the chain
  // neighbour's NEW solution plus the old database's change between the two entries
  // (docs/measurements.md, "Regenerating the database"), on the chain's calibrator as the
  // cold build does, but the parent's state is the one its calibration converged to (kept
  // in memory and in the journal: no forward solve; the chain's calibrator is reset
  // without a verification factor); an
  // entry without a new neighbour (the root, or a parent that failed) starts from its old
  // entry (the new model's state at those strokes by a forward solve); an entry whose old
  // entry (or its neighbour's) failed starts as in the cold build. The old database must
  // have the same layout and temperature list (layout_sha256) and the same actuators. In
  // the identity: "warm_start" = the old file's sha256, and the "order" says warm.
  std::string warm_start_path;
  // False (and why, naming the field) for an empty out_path, threads < 0, a shard not
  // k/N, snapshot_interval_s <= 0 or not finite, or bad write/calibration/retry options.
  bool Check(std::string* why) const;
};

// The build's identity: one (key, value) per input that changes a stored number or byte
// -- "model" and "layout" (sha256 of the model, and of the layout with the temperature
// list), "shard", "order" (the build order), "software_version", for a warm-started build
// "warm_start" (`warm_start_sha256`, the sha256 of options.warm_start_path's bytes: given
// iff that path is set, else std::invalid_argument), and every field of
// `calibration` and `retry` ("calibration.max_newton_iterations",
// "retry.verification.cholesky.ordering", ...) -- with doubles written exactly (17
// significant digits). The journal stores it as "key=value" lines and a resume with any
// differing value is refused, naming the keys (database/journal.h). Not in it: threads,
// out_path, resume, overwrite, snapshot_interval_s, and `write` (the final file is
// written whole from the journal's records with the resuming run's write options, so
// it equals an uninterrupted build's with those options).
std::vector<std::pair<std::string, std::string>> BuildIdentityFields(const std::string& model_sha256, const std::string& layout_sha256,
                                                                     const BuildOptions& options,
                                                                     const std::string& warm_start_sha256 = "");
// The fields as the journal stores them: "key=value\n" each.
std::string BuildIdentity(const std::string& model_sha256, const std::string& layout_sha256, const BuildOptions& options,
                          const std::string& warm_start_sha256 = "");
// Every result-changing field of a CalibrationOptions as "name=value" separated by
// spaces (the text recorded in the database's /provenance build_options).
std::string CalibrationOptionsText(const CalibrationOptions& options);

// Progress: entries done, total to do in this run, failures so far, elapsed seconds.
struct BuildProgress {
  int done = 0, total = 0, failed = 0, skipped = 0;
  double elapsed_s = 0;
};

// The work of the entries computed in this run (load-independent counts, and thread CPU
// times), summed over the threads: what a warm-started build saves against a cold one
// (docs/benchmarks.md, "Warm-started regeneration").
struct BuildWork {
  long entries = 0;               // calibrations of first attempts
  long retries = 0;               // entries that needed the retry (a cold start)
  long newton_iterations = 0;     // CalibrationReport::iterations, first attempts and retries
  long active_set_rounds = 0;
  long krylov_iterations = 0;
  long factorizations = 0;        // preconditioner factorisations (reduced or LU)
  long lu_factorizations = 0;     // of them, coupled LU
  long verification_iterations = 0, verification_factorizations = 0;
  long chain_starts = 0;          // forward solves from the base state at a chain's start (parent or old entry)
  long chain_starts_kept = 0;     // warm build: chain starts from the parent's kept state (no solve)
  long chain_start_iterations = 0, chain_start_factorizations = 0;
  double calibration_cpu_s = 0;   // thread CPU time in Calibrate (with the verification)
  double verification_s = 0;      // wall time of the verification (part of the above)
  double prediction_cpu_s = 0;    // thread CPU time forming the starts (extrapolations, old-database corrections)
  double chain_start_cpu_s = 0;   // thread CPU time of the chain starts' forward solves
  void Add(const BuildWork& w);
  std::string BriefReport() const;
};

// Wall time of what is not an entry's calibration (measured, not part of the table):
// where a build's time goes besides the chains.
struct BuildTimes {
  double read_old_s = 0;        // reading and checking the warm-start database, and its sha256
  double journal_open_s = 0;    // creating or replaying the journal (resume), with the recovered records
  double chains_s = 0;          // the tree levels' chains (the parallel part), wall
  double journal_append_s = 0;  // summed over the appends (write + fsync; other threads go on meanwhile)
  double journal_bytes = 0;     // appended by this run
  int snapshots = 0;            // partial databases written
  double snapshot_s = 0;        // their wall time (every thread waits for a snapshot)
  double final_write_s = 0;     // writing the database at the end
  std::string BriefReport() const;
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
  BuildWork work;  // of the entries computed in this run
  BuildTimes times;
  std::string BriefReport() const;
};

// The breadth-first parent of every point (-1 for the root) and its depth.
void LayoutTree(const mesh::Layout& layout, std::vector<int>* parent, std::vector<int>* depth);
// The points whose chains shard k of N builds.
std::vector<int> ShardPoints(const mesh::Layout& layout, int shard_index, int shard_count);

// Builds the database of `model` on `layout` x `temperatures_c` (options.out_path, with
// its journal beside it). Throws std::invalid_argument, naming what is wrong, for bad
// options, an empty layout, a temperature list that breaks the rule of
// database/temperature_list.h (1 to 2000 finite, strictly increasing values within the
// model's [min_temperature_c, max_temperature_c]; uniform spacing not required), or an
// apex outside the model's cap (zenith_deg in [0, config().max_zenith_deg]); and
// std::runtime_error for an existing database without overwrite/resume, a journal that
// cannot be resumed (missing, or from a build of another identity: the message names the
// differing keys) or an I/O failure (the journal keeps the entries done).
BuildSummary RunBuild(const models::ReflectorModel& model, const mesh::Layout& layout, const std::vector<double>& temperatures_c,
                      const BuildOptions& options, const std::function<void(const BuildProgress&)>& progress = nullptr);

// The merge lives in database/merge.h; this name is kept for existing callers.
using database::MergeDatabases;

}  // namespace fastcal::calib
