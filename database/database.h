// The open-loop control database (paper section 3.5; docs/database.md, docs/formats.md)
// as one self-describing HDF5 file, readable with h5py, MATLAB and h5dump:
//
//   /                         attrs: format = "fastcal-database", format_version = 3
//                             (1 and 2 still read), software_version, model_name,
//                             model_sha256, layout_sha256, created_utc, finished_utc,
//                             complete (0/1), shard, description
//   /base/s0_m                [A] base-sphere strokes S0 (m); attr t0_c
//   /base/actuator_ids        [A] fixed-length strings, the actuator (node) ids
//   /base/node_positions_m    [A][3] base-sphere node positions (for S_G of eq. 12-13);
//                             on /base the paraboloid convention: sphere_radius_m,
//                             paraboloid_convention (text) and paraboloid_convention_code
//                             (0 fast, 1 cumcm), focal_ratio, cumcm_focal_fraction,
//                             aperture_diameter_m, and (version 3) the derived
//                             focal_length_m, vertex_offset_m, aperture_half_angle_deg
//   /limits                   attrs (version 3): stroke_min_m, stroke_max_m,
//                             down_min_tension_n, down_max_tension_n,
//                             main_allowable_stress_pa (version 2: the stroke range as
//                             /base attrs; version 1: none)
//   /interpolation            attrs (version 3): the scheme the table is made for
//                             (InterpolationScheme below), numeric and text
//   /layout/temperatures_c    [T] discrete temperatures (degC), strictly increasing
//                             (database/temperature_list.h; uniform not required)
//   /layout/topology          [N_tri][6] int32: v1 v2 v3 m12 m23 m31 (point ids)
//   /layout/azimuth_deg       [P], /layout/zenith_deg [P], /layout/direction [P][3]
//   /strokes_m                [T][P][A] float64, C order (the paper's (actuator,
//                             paraboloid, temperature) in MATLAB's column order);
//                             NaN where an entry is not done; chunks [1][16][A],
//                             uncompressed or shuffle + deflate (WriteOptions)
//   /entries/status           [T][P] int8: 0 pending, 1 converged, 2 failed
//   /entries/<report field>   [T][P]: iterations, attempts, released_count (int32);
//                             shape_rms_m, shape_rms_tracking_m, max_shape_error_m,
//                             equilibrium_residual_n, min/max_down_tension_n,
//                             min/max_main_stress_pa, min/max_stroke_m,
//                             verification_m, time_s (float64); safe (int8)
//   /entries/actuator_status  [T][P][A] int8: the codes of ActuatorStatusCodeNames()
//   /provenance               attrs: model_text, build_options (JSON), host
// Every dataset has `units` ("1" for every dimensionless one) and `description`
// attributes. Version 3: HDF5 dimension scales (H5DS) — /layout/temperatures_c,
// /layout/azimuth_deg and /layout/zenith_deg, /base/actuator_ids — attached to the
// dimensions of /strokes_m, /entries/* and /base/s0_m, /base/node_positions_m. Integrity
// (version 2 on): every dataset is chunked with a Fletcher-32 checksum per chunk, and the
// object headers carry HDF5's metadata checksums.
#pragma once

#include "database/mapped_memory.h"
#include "mesh/layout.h"

#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

namespace fastcal::database {

enum class EntryStatus : std::int8_t { kPending = 0, kConverged = 1, kFailed = 2 };

// The database format version this library writes (it reads 1 to this).
constexpr int kFormatVersion = 3;

// The codes of /entries/actuator_status, index = code: the values and names of
// calib::NodeStatus (checked against it by tests/calib_build_identity_test.cc): 0
// "tracking", 1 "min_down_tension", 2 "max_down_tension", 3 "min_stroke", 4
// "max_stroke", 5 "max_main_stress" (released for a main cable at the allowable
// stress). Stored in the dataset's `codes` attribute ("0=tracking,1=...") and its
// description.
const std::vector<std::string>& ActuatorStatusCodeNames();

// How the stroke table is meant to be interpolated (the scheme of interp::Interpolator,
// docs/interpolation.md): stored as /interpolation attributes (version 3), read back,
// and checked by the query on open (a file that asks for another scheme is refused).
struct InterpolationScheme {
  int spatial_nodes_per_triangle = 6;            // six-node (quadratic) spherical triangles
  int spatial_order = 2;                         // polynomial order of the shape functions
  std::string area_coordinates = "gnomonic";     // the triangle's area coordinates (docs/interpolation.md)
  int temperature_spline_degree = 3;             // natural cubic spline in temperature (eq. 7-11)
  double temperature_end_second_derivative = 0;  // natural: S'' = 0 at the first and last knot
  // Improved method (eq. 12-13): S_C = S - S0 - S_G(P_i) is interpolated and S0 + S_G(P)
  // added back (1); 0 would mean the table is interpolated as it is.
  int improved_subtracts_geometric = 1;
  bool operator==(const InterpolationScheme& o) const {
    return spatial_nodes_per_triangle == o.spatial_nodes_per_triangle && spatial_order == o.spatial_order &&
           area_coordinates == o.area_coordinates && temperature_spline_degree == o.temperature_spline_degree &&
           temperature_end_second_derivative == o.temperature_end_second_derivative &&
           improved_subtracts_geometric == o.improved_subtracts_geometric;
  }
};

// One calibrated (temperature, paraboloid) entry.
struct EntryRecord {
  int t_index = 0, p_index = 0;
  EntryStatus status = EntryStatus::kPending;
  std::vector<double> strokes_m;             // A values (NaN if failed)
  std::vector<std::int8_t> actuator_status;  // A values (NodeStatus)
  std::int32_t iterations = 0, attempts = 0, released_count = 0;
  double shape_rms_m = 0, shape_rms_tracking_m = 0, max_shape_error_m = 0, equilibrium_residual_n = 0;
  double min_down_tension_n = 0, max_down_tension_n = 0, min_main_stress_pa = 0, max_main_stress_pa = 0;
  double min_stroke_m = 0, max_stroke_m = 0, verification_m = 0, time_s = 0;
  std::int8_t safe = 0;
  std::string message;  // why it failed (journal and summary only)
};

struct DatabaseHeader {
  std::string software_version, model_name, model_sha256, model_text, layout_sha256;
  std::string created_utc, finished_utc, build_options_json, shard = "1/1", host;
  double t0_c = 20;
  std::vector<double> s0_m;
  std::vector<std::string> actuator_ids;
  std::vector<double> node_positions_m;  // [A*3]
  double sphere_radius_m = 300.4, focal_ratio = 0.4611, cumcm_focal_fraction = 0.466, aperture_diameter_m = 300;
  std::string paraboloid_convention = "fast";
  // The model's actuator stroke range [m]; NaN: not recorded (no range check on open).
  double stroke_min_m = std::numeric_limits<double>::quiet_NaN(), stroke_max_m = std::numeric_limits<double>::quiet_NaN();
  // The model's other safety limits (version 3; NaN: not recorded): down-cable tension
  // bounds [N] and the main cables' allowable stress [Pa].
  double down_min_tension_n = std::numeric_limits<double>::quiet_NaN(), down_max_tension_n = std::numeric_limits<double>::quiet_NaN();
  double main_allowable_stress_pa = std::numeric_limits<double>::quiet_NaN();
  InterpolationScheme interpolation;
  std::vector<double> temperatures_c;
  mesh::Layout layout;
};

// Writes the database atomically (a temporary file in the same directory, then
// rename): on any failure (unwritable path, full disk) the target is untouched and
// std::runtime_error names the path and the HDF5 operation. `entries` may be any
// subset of the table (the rest is pending); complete = every entry present.
struct WriteOptions {
  // The stroke table's filter: 0 (default) none (chunked, uncompressed: the full
  // default database is ~811 MB and opens ~2x faster, docs/benchmarks.md "Query"),
  // 1..9 shuffle + deflate at that zlib level (~662 MB at 4; any level reads back the
  // same, filters are transparent to HDF5 readers). The actuator status is always
  // shuffled + deflated (it is mostly zeros: 100 MB -> 0.4 MB).
  int strokes_deflate_level = 0;
  // False (and why, naming the field) unless strokes_deflate_level is in 0..9.
  bool Check(std::string* why) const;
};

void WriteDatabase(const std::string& path, const DatabaseHeader& header, const std::vector<EntryRecord>& entries,
                   const WriteOptions& options = {});

// sha256 of the layout tables and temperatures (identity of a layout; the file's
// layout_sha256, recomputed on open).
std::string LayoutHash(const mesh::Layout& layout, const std::vector<double>& temperatures_c);

struct Database {
  DatabaseHeader header;
  int format_version = 0;  // as read
  int num_temperatures = 0, num_points = 0, num_actuators = 0;
  bool complete = false;
  std::vector<EntryStatus> status;           // [T*P]
  std::vector<double> strokes_m;             // [T*P*A] (empty if not loaded)
  std::vector<std::int8_t> actuator_status;  // [T*P*A] (empty if not loaded)
  std::vector<EntryRecord> reports;          // [T*P] report fields (no strokes)
  const double* Strokes(int t, int p) const { return strokes_m.data() + (static_cast<size_t>(t) * num_points + p) * num_actuators; }
};

// Reads and checks a database: the format name and version, the shapes of every
// dataset against each other, the layout tables; with load_tables, the stroke and
// actuator-status tables too (by ReadTables on all cores). Throws std::runtime_error
// naming the file and what is wrong (not HDF5, another format or version, missing or
// inconsistent dataset, corrupt chunk or failed checksum, and implausible contents: a
// non-finite S0 or one outside the stroke range, a temperature list not strictly
// increasing, layout tables or temperatures that do not match layout_sha256, a converged
// entry with a non-finite stroke or one outside the stroke range); the message names
// the dataset and the entry or element.
Database ReadDatabase(const std::string& path, bool load_tables = true);

// Removes the temporary files that a killed WriteDatabase of `path` (or of its snapshot
// path + ".partial") leaves beside it (".NAME.tmpPID", ".NAME.partial.tmpPID") whose
// process PID is no longer alive; returns the paths removed.
std::vector<std::string> RemoveStaleTemporaries(const std::string& path);

// Maps the pages of [p, p + bytes) writable in one call (MADV_POPULATE_WRITE, Linux
// 5.14+) instead of one fault per 4 KB page on the first write (measured: ~0.1 s less
// CPU per open of the full database); a no-op where unsupported. Contents unchanged.
void PrefaultForWrite(void* p, size_t bytes);

struct TableReadOptions {
  int threads = 0;  // worker threads (std::thread, all joined before ReadTables returns); 0: all cores
  // False (and why, naming the field) unless threads >= 0.
  bool Check(std::string* why = nullptr) const;
};

// One block of points [p_begin, p_end) of the tables, all temperatures: handed to the
// caller's callback once every row of it is in the destination.
struct TableBlock {
  int p_begin = 0, p_end = 0;
  // Actuator status of (t, p_begin + i, a) at actuator_status[t * status_t_stride + i * A + a];
  // valid during the callback only (a worker's buffer unless the caller asked for the table).
  const std::int8_t* actuator_status = nullptr;
  size_t status_t_stride = 0;
  int worker = 0;
};

struct TableReadSummary {
  bool raw_chunks = false;  // chunks read raw and decoded (inflate, unshuffle) by the workers;
                            // false: HDF5 reads block by block (another layout or type)
  bool direct_reads = false;  // stroke chunks read by pread straight into the table, outside the HDF5 lock
                              // (no filter but Fletcher-32, the sec2 driver)
  bool mapped = false;      // the stroke table mapped from the file, verified in place (ReadStrokeTable)
  std::string filters;      // the stroke table's filter pipeline, e.g. "shuffle+deflate(4)" or "none"
  int threads = 0, block_points = 0, blocks = 0;
  double wall_s = 0;
};

// Reads /strokes_m into strokes_m[T*P*A] (caller-allocated; every element written) and
// /entries/actuator_status into actuator_status[T*P*A] if non-null, on worker threads,
// block by block (a block = one chunk row of points, all temperatures; the file's
// chunks are read raw and decoded in the workers when the layout allows, so inflating
// runs on all cores). `on_block` (may be empty) runs on the worker that read the block,
// while the block is hot in cache; blocks are disjoint, so it may write its block's
// part of shared arrays without locks. `db` is the file's header as read by
// ReadDatabase(path, false) (dimensions and entry statuses: a converged entry with a
// non-finite stroke is an error). Throws std::runtime_error naming the file, the
// dataset and the chunk on corrupt data, or rethrows the first exception of on_block.
TableReadSummary ReadTables(const std::string& path, const Database& db, double* strokes_m, std::int8_t* actuator_status,
                            const std::function<void(const TableBlock&)>& on_block, const TableReadOptions& options = {});

// A double that may sit at any byte address: the rows of a mapped stroke table start
// where HDF5 put each chunk, which is not 8-byte aligned in general (the vectoriser
// then emits unaligned loads, and no code may assume more alignment through it).
#if defined(__GNUC__)
typedef double __attribute__((aligned(1))) UnalignedDouble;
#else
#error "UnalignedDouble needs GCC's or Clang's aligned attribute"
#endif

// The stroke table /strokes_m as one row pointer per entry: row (t, p) is the A strokes
// [m] at row(t * P + p). Where the file allows (chunks [1][c][A] of float64 little-endian,
// no filter but Fletcher-32 or none, the sec2 driver: the default database), the rows
// point into a read-only mapping of the file (`mapping`); otherwise into `owned` (a copy
// read as ReadTables does) or, for a table already in memory, into `owned_vector`. Rows
// of chunks never written point to `fill_row` (the dataset's fill value). The rows stay
// valid as long as the StrokeTable lives (it is movable; moving keeps the pointers).
// A mapped table requires that the file is not truncated or rewritten in place while
// it is open (a read of a page past a truncated end is SIGBUS): every fastcal writer
// replaces a database by rename, which keeps a mapped file's pages.
struct StrokeTable {
  // [T*P]: the first byte of each row (bytes, so that no code reads them as aligned
  // doubles by mistake: read a row through row(e)).
  std::vector<const unsigned char*> rows;
  const UnalignedDouble* row(size_t e) const { return reinterpret_cast<const UnalignedDouble*>(rows[e]); }
  std::unique_ptr<FileMapping> mapping;      // the mapped file (null: not mapped)
  PageBuffer owned;                          // the table read into memory (when not mapped)
  std::vector<double> owned_vector;          // a table handed over in memory (StrokeTable::FromVector)
  std::vector<double> fill_row;              // [A] the fill value (rows of chunks never written)
  bool mapped() const { return mapping != nullptr; }
  // Bytes of the table in this process's own (anonymous) memory, and in the mapping.
  size_t owned_bytes() const { return owned.bytes() + owned_vector.size() * sizeof(double) + fill_row.size() * sizeof(double); }
  size_t mapped_bytes() const { return mapping ? mapping->size() : 0; }
  // Takes a table [T*P*A] already in memory.
  static StrokeTable FromVector(std::vector<double> strokes_m, int nt, int np, int na);
};

// ReadTables for the stroke table as rows (above): maps it where the file allows,
// verifying in place, in the same one pass on the workers, every chunk's Fletcher-32
// and every converged stroke's plausibility exactly as ReadTables does (a corrupt file
// is refused with the same messages); else reads it into table->owned as ReadTables.
// on_block runs once the block's rows are set. `map` false: never map (the owned copy).
// summary.mapped tells which.
TableReadSummary ReadStrokeTable(const std::string& path, const Database& db, StrokeTable* table,
                                 const std::function<void(const TableBlock&)>& on_block, const TableReadOptions& options = {},
                                 bool map = true);

}  // namespace fastcal::database
