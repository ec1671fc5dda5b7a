// The controller's query (paper sections 3.3-3.4 and 3.6; docs/interpolation.md): the
// 2226 actuator strokes for any apex (azimuth, zenith) and temperature, interpolated
// from the database: spatially by the six-node spherical triangle that contains the
// apex (gnomonic area coordinates, docs/interpolation.md), in temperature by the
// natural cubic spline of eq. 7-11. The spline is linear in the data; it is evaluated
// from its moments (second derivatives in T, computed once per database at open and
// kept in single precision): on T_j <= T <= T_j+1, with A = (T_j+1 - T)/h, B = 1 - A,
//   S(T) = A S_j + B S_j+1 + ((A^3 - A) M_j + (B^3 - B) M_j+1) h^2 / 6,
// so a query reads 4 rows per triangle node instead of one per temperature. At a
// knot the moments' factors vanish: the stored strokes are returned exactly; between
// knots the single-precision moments change the result by ~1e-8 of the curvature
// term (sub-nanometre). temperature_weights in the result are the equivalent
// spline weights (eq. 7-11), for inspection.
//
// Memory (docs/interpolation.md "What is in memory"): the stored strokes S are read
// through a read-only mapping of the file where it qualifies (Open), S_C is formed in
// the row kernels; the spline moments and S_G(P_i) are computed at open.
//
// Methods: kInitial interpolates the stored strokes S; kImproved (default) interpolates
// S_C = S - S0 - S_G(P_i) and adds S0 + S_G(P) for the query apex P (eq. 12-13), with
// S_G = -d(theta) for the aperture nodes (strokes positive toward the centre).
// kEdgeModel (beyond the paper; interp/edge_model.h, docs/interpolation.md) interpolates
// S - S0 - G(P_i) and adds S0 + G(P), with the per-actuator edge model
// G_a(P) = k_a S_G,a(P) + H_a(P) s_a(P) fitted once from the stored strokes, on first
// use of the method (or at open with OpenOptions::fit_edge_model; never per query):
// the gain k_a carries the stroke's kink at the aperture edge, the step s_a the jump of
// the stroke where the edge passes the node's base direction (the database's membership
// rule H_a). It subtracts kappa_a S_G(P_i) rounded to single precision at the six nodes
// (formed in the row kernel from the S_G rows; the query's own kappa_a S_G(P) is rounded
// alike, so that the two cancel exactly at the nodes; the result therefore has steps of
// < 1e-8 m where that rounding changes), adds the steps (which include the local gaps)
// for the actuators whose membership at the apex is not that of the six nodes (the
// triangle's mixed actuators, from a per-triangle list, and the rare others a flag
// finds), and where a triangle's entries disagree on an actuator's held status, adds
// the released branches' correction (edge_model.h ReleasedBranches). Stored strokes are
// reproduced at every standard paraboloid, the result is continuous across triangle
// edges (it jumps, like the FE strokes, only where an actuator's edge passes the apex).
//
// An Interpolator is immutable once opened: Query() is const and thread-safe (the
// edge model's one-time fit included: concurrent first edge-model queries fit it once,
// the others wait for it).
// Refusals are statuses, never silent extrapolation: an apex outside the calibrated
// cap (or the layout), a temperature outside the database's range, non-finite input.
// Entries that failed in the triangle used give kFailedEntries (no strokes); entries
// with released nodes are flagged (any_released), and entries that break a safety limit
// (stored safe = 0) are flagged (any_unsafe), for the caller to handle.
#pragma once

#include "database/database.h"
#include "geometry/paraboloid.h"
#include "interp/edge_model.h"
#include "interp/temperature_spline.h"
#include "interp/triangle_locator.h"

#include <Eigen/Core>

#include <array>
#include <atomic>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace fastcal::interp {

enum class Method { kInitial, kImproved, kEdgeModel };
// "initial", "improved", "edge-model" (the names of the CLI, the service and Python).
const char* MethodName(Method m);
// Parses a name; false for an unknown one.
bool ParseMethod(const std::string& name, Method* m);

// kUnsafeEntries is never returned by Query (which flags any_unsafe); callers that refuse
// unsafe answers (the CLI's --refuse-unsafe) set it.
enum class QueryStatus { kOk, kOutsideCap, kOutsideLayout, kTemperatureOutOfRange, kInvalidInput, kFailedEntries, kUnsafeEntries };
const char* QueryStatusName(QueryStatus s);

struct QueryResult {
  QueryStatus status = QueryStatus::kInvalidInput;
  std::string message;
  Eigen::VectorXd strokes_m;  // one per actuator (valid if status == kOk)
  int triangle = -1;
  std::array<int, 6> point_ids{};
  std::array<double, 6> spatial_weights{};
  std::vector<double> temperature_weights;  // one per database temperature
  bool rim_sliver = false;                  // in the thin strip between a rim edge and the 40 deg circle
  bool any_released = false;                // a contributing entry has released nodes
  bool any_failed = false;                  // a contributing entry failed (status kFailedEntries)
  // A contributing converged entry breaks a safety limit (its stored `safe` is 0: a
  // down-cable tension or main-cable stress outside the model's limits). The strokes
  // are given (status kOk) but are not a plain ok: the caller decides (the CLI's
  // query reports "ok_unsafe" and refuses with --refuse-unsafe).
  bool any_unsafe = false;
  bool ok() const { return status == QueryStatus::kOk; }
};

struct OpenOptions {
  int threads = 0;              // worker threads of the open and of the edge-model fit (joined before returning; none stay behind); 0: all cores
  EdgeModelOptions edge_model;  // the fit of the edge-model method (on its first use, or at open below)
  // Fit the edge model during the open (5-8 s on 2 threads and 62 MiB on the full database) instead
  // of on the first edge-model query: for a caller that must not pause on that query
  // (the service's loader). False: the improved and initial methods never pay for it.
  bool fit_edge_model = false;
  // Map the stroke table from the file where it qualifies (the default database: chunks
  // [1][c][A] of float64, no filter but Fletcher-32, the sec2 driver) instead of reading
  // a copy; every integrity check is the same (database::ReadStrokeTable). False: the
  // copy (e.g. for a file that may be rewritten in place while open; see the class comment).
  bool map_file = true;
  bool Check(std::string* why = nullptr) const;
};

// What an open did and where its time went.
struct OpenSummary {
  database::TableReadSummary tables;  // how the tables were read (raw chunks or HDF5 reads, filters, threads)
  double header_s = 0;                // header, layout and entry reports (ReadDatabase without tables)
  double allocate_s = 0;              // Init: node directions, spline factors, table allocations (pages first touched by the workers)
  double tables_s = 0;                // wall time of the fused pass below, on all workers
  // Summed over the workers (CPU-side; > tables_s when the workers overlap):
  double read_s = 0;            // raw chunk reads + inflate + unshuffle (or HDF5 reads)
  double convert_s = 0;         // S_G of the block's points, S_C = S - S0 - S_G, released flags, spline moments
  double finish_s = 0;          // locator and spline
  EdgeModelSummary edge_model;  // the edge-model fit if done at open (fit_edge_model; its time_s is part of total_s), else empty
  bool edge_model_fitted = false;
  double total_s = 0;
  std::string BriefReport() const;
};

class Interpolator {
 public:
  // Opens a database. Throws std::runtime_error naming the file on a missing, corrupt or
  // incompatible one. One pass over the stroke table, block by block on
  // options.threads workers: each block (16 points x all temperatures) is mapped (the
  // default database) or read and inflated, checked (Fletcher-32 of every chunk, the
  // plausibility of every converged stroke), and its S_G rows and spline moments (of
  // S_C = S - (S0 + S_G)) computed while it is in cache. The stored strokes S stay in
  // the file's mapping (or the copy); S_C is formed in the query's row kernels.
  // Contract of the mapping (options.map_file, the default): the file is not truncated
  // or rewritten in place while the Interpolator lives (that would be SIGBUS or wrong
  // strokes); replace a database by rename, as every fastcal writer does.
  static std::unique_ptr<Interpolator> Open(const std::string& path, const OpenOptions& options = {}, OpenSummary* summary = nullptr);
  // From an already read database (tests, the error study).
  explicit Interpolator(database::Database db, const EdgeModelOptions& edge_model = {});

  // Angles in degrees (source azimuth from +x toward +y, zenith angle), T in degC. A
  // non-finite angle or a zenith outside [0, 180] deg (never reinterpreted) is kInvalidInput.
  QueryResult Query(double azimuth_deg, double zenith_deg, double temperature_c, Method method = Method::kImproved) const;
  // The same for a paraboloid axis (unit vector, from the centre away from the source).
  QueryResult QueryAxis(const Eigen::Vector3d& axis, double temperature_c, Method method = Method::kImproved) const;
  // Reuses `result`'s storage (no allocation in steady state).
  void QueryAxisInto(const Eigen::Vector3d& axis, double temperature_c, Method method, QueryResult* result) const;
  // The strokes and their time derivative along a motion of the apex and a drift of
  // the temperature (docs/tracking.md "Speeds"): with axis_rate = d(axis)/dt [1/s] and
  // temperature_rate_c_per_s = dT/dt, rate_m_per_s[a] = dS_a/dt by the chain rule
  // through the natural spline in T, the gnomonic area coordinates and six-node shape
  // functions of the triangle located, and (kImproved) S_G(axis) = -d(theta). The
  // interpolant is C0 across triangle edges: on an edge the derivative is the one of
  // the triangle the locator returns. rate_m_per_s is resized to A (valid if ok()).
  // One triangle lookup and one pass over the table rows for both: result->strokes_m
  // is bit-identical to QueryAxisInto's. No allocation once `result` and
  // `rate_m_per_s` have their size.
  void QueryRateInto(const Eigen::Vector3d& axis, const Eigen::Vector3d& axis_rate, double temperature_c, double temperature_rate_c_per_s,
                     Method method, QueryResult* result, Eigen::VectorXd* rate_m_per_s) const;

  const database::DatabaseHeader& header() const { return db_.header; }
  int num_actuators() const { return na_; }
  // Geometric strokes S_G(P) of an axis (exposed for the error study).
  void GeometricStrokes(const Eigen::Vector3d& axis, double* out) const;
  // The actuators released (status other than tracking) in entry (temperature index,
  // point), ascending; empty for most entries. Throws std::out_of_range for a bad index.
  const std::vector<int>& ReleasedActuators(int t_index, int point) const;
  // Memory held by the tables in this process's own (anonymous) memory [bytes] (with the
  // edge model's once it is fitted); the stroke table counts here only when it is not
  // mapped.
  size_t table_bytes() const;
  // The stroke table's bytes read through the file mapping (0 if it is not mapped):
  // page-cache pages, resident as the process's file-backed memory (RssFile) once read.
  size_t mapped_table_bytes() const;
  bool stroke_table_mapped() const { return strokes_.mapped(); }
  // S_C = S - (S0 + S_G(P)) of entry (temperature index, point) into out[A], with the
  // operations of the query's kernels (the edge-model fit's input). Throws
  // std::out_of_range for a bad index.
  void CorrectedStrokes(int t_index, int point, double* out) const;
  // The edge model (gains, steps, band): fitted now if it was not yet (thread-safe, at
  // most once per Interpolator). Throws std::invalid_argument if the fit refuses the
  // database (then nothing is stored and the next use tries again).
  const EdgeModel& edge_model() const { return Edge().model; }
  // The edge model's released-node branches (edge_model.h ReleasedBranches; empty if
  // off), fitted now if not yet, as edge_model().
  const ReleasedBranches& released_branches() const { return Edge().released; }
  // Fits the edge model if it is not yet (the same as edge_model(), for a caller that
  // wants the pause now); true if it was fitted by this call.
  bool FitEdgeModelNow() const;
  // True once the edge model is fitted (it is not by Open unless fit_edge_model).
  bool edge_model_fitted() const { return edge_ready_.load(std::memory_order_acquire) != nullptr; }

 private:
  Interpolator() = default;
  // Header-derived state: node directions, paraboloid convention, the spline's Thomas
  // factors; allocates the tables uninitialised (the locator and spline come after).
  void Init();
  // S_G of points [p0, p1), then S_C in place of S, the released flags (from the
  // actuator status of (t, p0 + i, a) at status[t * status_t_stride + i * A + a]) and
  // the spline moments of those points. Blocks are independent.
  void ConvertBlock(int p0, int p1, const std::int8_t* status, size_t status_t_stride);
  // The edge-model method's state: fitted at most once, published through edge_ready_.
  struct EdgeState {
    EdgeModel model;                                  // gains and steps
    std::unique_ptr<std::uint8_t[]> tri_membership;   // [triangle][A]: 0 / 1 all six nodes outside / inside, 2 mixed
    // Per triangle, the actuators of mixed membership (tri_membership 2: the edge of
    // the actuator passes between the triangle's nodes), ascending, with their node
    // directions and the six nodes' memberships and steps copied in (read in sequence by
    // a vectorised loop, not from six rows of [P][A] tables); a CSR list built once with
    // the fit, the place for any other
    // per-(triangle, actuator) term of the query. (The other actuators' steps' term is
    // evaluated only where the apex's membership differs from that of all six nodes: the
    // query finds those from EdgeGeometricKernel's flags.)
    struct TriangleLists {
      std::vector<int> begin;                           // [triangles + 1]: triangle t's entries are [begin[t], begin[t + 1])
      int max_entries = 0;                              // the longest triangle's (the query's buffer is sized to it once)
      std::vector<int> actuator;                        // [entries]
      std::vector<double> node_x, node_y, node_z;       // [entries]: the actuator's unit base-node direction (copies)
      std::array<std::vector<std::uint8_t>, 6> inside;  // [k][entries]: H_a(P_k), k in the order of the layout's triangle
      std::array<std::vector<float>, 6> step_m;         // [k][entries]: s_a(P_k), the same order
      size_t bytes() const {
        size_t n = begin.size() * sizeof(int) + actuator.size() * (sizeof(int) + 3 * sizeof(double));
        for (int k = 0; k < 6; ++k) n += inside[k].size() + step_m[k].size() * sizeof(float);
        return n;
      }
    } lists;
    ReleasedBranches released;                        // the released-node branches (edge_model.h)
  };
  // The fitted state: fitted here on first use (under edge_mutex_; the other threads
  // wait), afterwards one acquire load.
  const EdgeState& Edge() const;
  // out[a] += sum_k w[k] (H_a(P) - H_a(P_k)) s_a(P_k) over the nodes of `triangle`
  // (para: the query's paraboloid, whose axis gives the nodes' cosines to the apex) for
  // the actuators whose membership at the apex is not that of all six nodes: those of
  // the triangle's mixed list (EdgeState::lists) and those flagged in `differ` (one byte
  // per actuator, from EdgeGeometricKernel, zero-padded to a multiple of 8). The others
  // get nothing (their term is 0).
  void AddEdgeSteps(const EdgeState& edge, const geometry::Paraboloid& para, int triangle, const std::array<int, 6>& ids,
                    const std::array<double, 6>& w, const std::uint8_t* differ, double* out) const;
  // The coupling through the net (edge_model.h EdgeModel::coupling): for each source b
  // of the triangle's list whose membership at the apex (para's axis) is not that of all
  // six nodes, D_b = sum_k w[k] (H_b(P) - H_b(P_k)) J_b(P_k), and out[a] += r_ab D_b for
  // the actuators a that respond to b (nothing if the coupling is off).
  void AddCouplingSteps(const EdgeState& edge, const geometry::Paraboloid& para, int triangle, const std::array<int, 6>& ids,
                        const std::array<double, 6>& w, double* out) const;
  // The released-node branches' correction (edge_model.h ReleasedBranches) of r's
  // triangle added to s, linear in T between the knots f.j, f.j1, at area coordinates L;
  // if v is not null, its rate (dL: the area coordinates' rates, dfa / dfb: the knot
  // weights') added to v.
  struct SplineFactors;
  void AddReleasedBranches(const EdgeState& edge, const QueryResult& r, const SplineFactors& f, const Eigen::Vector3d& L,
                           const Eigen::Vector3d& dL, double dfa, double dfb, double* s, double* v) const;
  // Fits the edge state from the converted tables (after every block), with
  // edge_options_ on edge_threads_ threads.
  std::unique_ptr<EdgeState> FitEdge() const;
  // S_G of an axis and, if non-null, the cosines of every node to the axis and the
  // aperture membership (one evaluation, so that S_G, c and H agree bit for bit).
  void GeometricStrokes(const Eigen::Vector3d& axis, double* out, double* cos_out, std::uint8_t* inside_out) const;
  // The part of a query before the table: input checks, the temperature range, the
  // triangle and its spatial weights, the entry flags. False if refused (status and
  // message set in r); true with r's triangle, weights and flags set.
  bool Locate(const Eigen::Vector3d& axis, double temperature_c, QueryResult* r) const;
  // The natural spline's interval [T_j, T_j1] holding T and its factors (class comment).
  struct SplineFactors {
    int j = 0, j1 = 0;
    double h = 1, fa = 1, fb = 0, ca = 0, cb = 0;
  };
  SplineFactors FactorsAt(double temperature_c) const;
  // S0 + S_G(n) into s for the unit axis n (kImproved's first term), and, if v is not
  // null, dS_G/dt = -rho'(c) node_dir . dn into v (sizes A).
  void GeometricPart(const Eigen::Vector3d& n, const Eigen::Vector3d& dn, double* s, double* v) const;
  // The edge model's first terms for the unit axis n into s: S0 + k_a S_G(n) and the
  // aperture-edge steps of r's triangle (r: a located query), in one vectorised pass
  // over the actuators and one over the triangle's list; if v is not null, their rate
  // for the axis rate dn into v (dw: the six-node weights' rates).
  void EdgeModelPart(const EdgeState& edge, const Eigen::Vector3d& n, const Eigen::Vector3d& dn, const QueryResult& r,
                     const std::array<double, 6>* dw, double* s, double* v) const;

  // The stored strokes S of entry (t, p): A values, possibly unaligned (mapped).
  const database::UnalignedDouble* Row(int t, int p) const { return strokes_.row(static_cast<size_t>(t) * np_ + p); }
  // What the row kernels read of standard paraboloid p in the spline interval f: S at
  // T_j and T_j1, their moments, and S_G(P_p) (each A values).
  struct NodeRows {
    const database::UnalignedDouble *y0, *y1;
    const float *m0, *m1;
    const double* g;
  };
  NodeRows RowsOf(const SplineFactors& f, int p) const;

  database::Database db_;
  int nt_ = 0, np_ = 0, na_ = 0;
  size_t table_size_ = 0;                             // T * P * A
  database::StrokeTable strokes_;                     // S [T][P][A] as rows (mapped from the file, or owned)
  database::PageBuffer moments_;                      // float: natural-spline second derivatives of S_C in T [T][P][A] (1/K^2 * m)
  database::PageBuffer sg_;                           // double: S_G(P_i) [P][A]
  std::unique_ptr<std::uint8_t[]> inside_;            // H_a(P_i) [P][A]: aperture membership (base rule)
  EdgeModelOptions edge_options_;                     // the edge model's fit (checked when the Interpolator is made)
  int edge_threads_ = 1;                              // its worker threads
  mutable std::mutex edge_mutex_;                     // held by the one fit
  mutable std::unique_ptr<const EdgeState> edge_state_;     // written once, under edge_mutex_
  mutable std::atomic<const EdgeState*> edge_ready_{nullptr};  // edge_state_ once complete (release/acquire)
  std::vector<double> thomas_cprime_, thomas_denom_;  // the spline system's LU factors (interior knots)
  std::vector<std::uint8_t> entry_released_;          // [T][P]
  std::vector<std::uint8_t> entry_unsafe_;            // [T][P]: converged with safe = 0
  std::vector<std::vector<int>> released_actuators_;  // [T][P]: released actuator indices
  Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> node_dirs_;  // unit base-node directions
  std::vector<double> node_x_, node_y_, node_z_;                         // the same, by component (vectorised loops)
  std::unique_ptr<TriangleLocator> locator_;
  std::unique_ptr<NaturalCubicSpline> spline_;
  geometry::ParaboloidParams para_;  // the database's paraboloid convention
  double rim_cos_ = 0;               // cos of the aperture's rim angle (the same for every axis)
};

}  // namespace fastcal::interp
