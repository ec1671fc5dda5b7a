// The interpolation error study (paper section 3.6 and Fig. 7, docs/error-study.md):
// a triangle of the layout, apexes inside it, FE truth at each by the virtual
// calibration, and the strokes interpolated from the database by the initial method
// (interpolating S) and by the improved one (interpolating S_C, eq. 13). The error of
// a method at an apex is the RMS of the stroke differences, over all actuators and
// over the actuators in the apex's illuminated aperture (TargetSurface::in_aperture).
//
// The apexes of a triangle (TriangleInteriorApexes): its centroid (normalised sum of
// the three vertex directions) and the points halfway (on the sphere: normalised
// chord midpoint) from the centroid toward each of the six nodes, vertices first.
// The temperature part evaluates the same errors at temperatures between the
// database's knots, where the spline in T contributes as well.
#pragma once

#include "calib/build.h"
#include "calib/calibration.h"
#include "interp/interpolator.h"
#include "mesh/layout.h"
#include "models/reflector_model.h"

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace fastcal::studies {

using interp::Interpolator;
using interp::Method;
using interp::QueryResult;

struct StudyApex {
  std::string label;  // "centroid", "to v0".."to v2", "to m3".."to m5", or "v0".. for a node
  Eigen::Vector3d axis = Eigen::Vector3d(0, 0, -1);
  double azimuth_deg = 0, zenith_deg = 0;
};

// Centroid and the six halfway points of triangle t (throws std::out_of_range for a bad id).
std::vector<StudyApex> TriangleInteriorApexes(const mesh::Layout& layout, int triangle);
// The six standard paraboloids (nodes) of triangle t, labelled v0..v2, m3..m5.
std::vector<StudyApex> TriangleNodes(const mesh::Layout& layout, int triangle);

// The edge-model method (Method::kEdgeModel, beyond the paper) is compared beside the
// two others: its fields carry "edge".
struct StrokeErrors {
  double rms_initial_m = 0, rms_improved_m = 0, rms_edge_m = 0;                             // over all actuators
  double rms_aperture_initial_m = 0, rms_aperture_improved_m = 0, rms_aperture_edge_m = 0;  // over the aperture actuators
  double max_initial_m = 0, max_improved_m = 0, max_edge_m = 0;                             // largest |difference|
  int actuators = 0, aperture_actuators = 0;
  double ratio() const { return rms_improved_m / rms_initial_m; }
  double ratio_edge() const { return rms_edge_m / rms_initial_m; }
};

// Interpolates at (axis, T) by the three methods and compares with `truth` (one stroke per
// actuator). Throws std::runtime_error if the interpolator refuses the query.
StrokeErrors CompareWithTruth(const Interpolator& ip, const Eigen::Vector3d& axis, double temperature_c, const Eigen::VectorXd& truth,
                              const std::vector<bool>& in_aperture, int* triangle = nullptr);

struct StudyRow {
  StudyApex apex;
  double temperature_c = 0;
  StrokeErrors errors;
  int triangle = -1;             // the triangle the query used
  int truth_released = 0;        // released nodes of the FE truth
  double truth_shape_rms_m = 0;  // the FE truth's own shape error (aperture RMS)
  double truth_time_s = 0;
};

struct ErrorStudyOptions {
  int triangle = 0;
  double temperature_c = 10;            // the spatial part (Fig. 7)
  std::vector<double> between_knots_c;  // the temperature part (empty: skipped)
  int temperature_apexes = 3;           // first n of: centroid, "to v0", node v0
  calib::CalibrationOptions calibration;
  // False if a field is out of range (triangle < 0, a non-finite temperature,
  // temperature_apexes outside [0, 3], the calibration's own Check); *why names it. The
  // triangle's upper bound and the temperatures' range are checked by RunErrorStudy
  // against the database and the model.
  bool Check(std::string* why = nullptr) const;
};

struct ErrorStudyResult {
  int triangle = 0;
  std::vector<StudyApex> nodes;       // the triangle's six standard paraboloids
  std::vector<StudyRow> spatial;      // one per interior apex at options.temperature_c
  std::vector<StudyRow> temperature;  // apexes x between_knots_c (and the same apexes at temperature_c)
};

// Runs the study. The FE truth at each apex is warm-started from the previous one.
// Throws std::runtime_error if an FE truth does not converge, a query is refused, or
// the database's actuators are not the model's.
ErrorStudyResult RunErrorStudy(const models::ReflectorModel& model, const Interpolator& ip, const ErrorStudyOptions& options,
                               const std::function<void(const StudyRow&)>& progress = nullptr);

// ---------------------------------------------------------------------------------
// Beyond the paper: where the error comes from, the whole-cap map, convergence.
//
// Actuator classes at one query (ClassifyActuators). With theta_a(P) the angle of
// actuator a's base node to the axis P and theta_rim the aperture's rim angle, the
// edge offset is theta_a(P) - theta_rim (< 0 inside the aperture). Over the seven axes
// that enter the comparison (the six nodes of the triangle used and the query):
//   kReleasedAll  released (not tracking) in the FE truth and in every entry that the
//               query uses (the six nodes of the triangle at each temperature of
//               non-zero weight): the same released set all over the triangle;
//   kReleasedSome released in some of them only: the released set changes within the
//               triangle (a node hits or leaves a tension or stroke limit);
//   kCrossing   inside the aperture for some of the seven and outside for others: the
//               aperture edge sweeps over the actuator within the triangle, where its
//               target switches from the sphere to the paraboloid;
//   kInsideNear / kOutsideNear: inside (outside) for all seven, but within
//               near_edge_deg of the edge for at least one of them;
//   kInsideFar / kOutsideFar: inside (outside) for all seven and farther than that.
enum class ActuatorClass : int { kInsideFar = 0, kInsideNear, kCrossing, kOutsideNear, kOutsideFar, kReleasedAll, kReleasedSome };
constexpr int kNumActuatorClasses = 7;
// "inside_far", "inside_near", "crossing", "outside_near", "outside_far", "released_all", "released_some".
inline bool IsReleased(ActuatorClass c) { return c == ActuatorClass::kReleasedAll || c == ActuatorClass::kReleasedSome; }
const char* ActuatorClassName(ActuatorClass c);

struct ClassErrors {
  int count = 0;
  double sumsq_initial_m2 = 0, sumsq_improved_m2 = 0, sumsq_edge_m2 = 0;  // sums of squared differences
  double max_initial_m = 0, max_improved_m = 0, max_edge_m = 0;
  void Add(double d_initial_m, double d_improved_m, double d_edge_m = 0);
  void Merge(const ClassErrors& o);
  // RMS over the class's own actuators (0 if empty).
  double rms_initial_m() const;
  double rms_improved_m() const;
  double rms_edge_m() const;
};

// Stroke errors binned by the edge offset at the query axis (released actuators left
// out): bins of bin_deg from min_deg to max_deg; offsets beyond go to the end bins.
struct EdgeProfile {
  double min_deg = -30, max_deg = 40, bin_deg = 0.1;
  std::vector<ClassErrors> bins;
  EdgeProfile();
  int num_bins() const { return static_cast<int>(bins.size()); }
  double BinCentreDeg(int k) const { return min_deg + (k + 0.5) * bin_deg; }
  void Add(double offset_deg, double d_initial_m, double d_improved_m, double d_edge_m = 0);
  void Merge(const EdgeProfile& o);
};

struct ApexDetail {
  StrokeErrors errors;  // as CompareWithTruth
  std::array<ClassErrors, kNumActuatorClasses> by_class;
  int triangle = -1;
  bool rim_sliver = false;
  bool entries_released = false;  // a contributing entry has released nodes
  // The actuator with the largest |difference| of each method: index, class, edge
  // offset at the query [deg], and the zenith angle of its base node [deg] (the
  // reflector's own rim is at about 56 deg).
  int worst_initial = -1, worst_improved = -1, worst_edge = -1;
  ActuatorClass worst_initial_class = ActuatorClass::kInsideFar, worst_improved_class = ActuatorClass::kInsideFar,
                worst_edge_class = ActuatorClass::kInsideFar;
  double worst_initial_offset_deg = 0, worst_improved_offset_deg = 0, worst_edge_offset_deg = 0;
  double worst_initial_node_zenith_deg = 0, worst_improved_node_zenith_deg = 0, worst_edge_node_zenith_deg = 0;
};

// The classes of all actuators at a query (see above). `query` is the interpolator's
// result at `axis` (either method: the triangle and weights are the same);
// `truth_status` the FE truth's node statuses (may be empty: then only the database's
// released nodes count). edge_offset_deg_out (may be null) receives every
// actuator's edge offset at the query axis.
std::vector<ActuatorClass> ClassifyActuators(const models::ReflectorModel& model, const Interpolator& ip, const QueryResult& query,
                                             const Eigen::Vector3d& axis, const std::vector<calib::NodeStatus>& truth_status,
                                             double near_edge_deg, std::vector<double>* edge_offset_deg_out = nullptr);

// CompareWithTruth, split by class; adds the non-released actuators to `profile` if
// given. Throws std::runtime_error as CompareWithTruth.
ApexDetail CompareWithTruthByClass(const models::ReflectorModel& model, const Interpolator& ip, const Eigen::Vector3d& axis,
                                   double temperature_c, const calib::CalibrationResult& truth, double near_edge_deg,
                                   EdgeProfile* profile = nullptr);

// Apexes for the map. One per triangle: its centroid (as TriangleInteriorApexes),
// labelled "t<id>". Random: `count` apexes uniform in area over the layout's
// triangles (a triangle drawn with probability proportional to its spherical area,
// then a uniform point of its gnomonic triangle, then normalised), labelled
// "r<k>"; deterministic for a seed.
std::vector<StudyApex> TriangleCentroidApexes(const mesh::Layout& layout);
std::vector<StudyApex> RandomLayoutApexes(const mesh::Layout& layout, int count, std::uint64_t seed);

// An order of the apexes in which each is near its predecessor (for warm starts):
// bands of zenith angle band_deg wide, outward from the pole, each swept in azimuth
// in alternating directions (boustrophedon). Returns a permutation of 0..n-1.
std::vector<int> WarmStartOrder(const std::vector<StudyApex>& apexes, double band_deg);

struct ErrorMapOptions {
  double temperature_c = 10;
  int threads = 1;             // chains run in parallel; the ordered list is cut into this many
  double near_edge_deg = 2.0;  // ClassifyActuators
  calib::CalibrationOptions calibration;
  bool keep_truths = false;  // RunErrorMap: keep every FE truth in ErrorMapResult.truths
  bool Check(std::string* why) const;
};

struct MapRow {
  int index = 0;  // position in the evaluation order
  int chain = 0;  // which chain (thread) computed it
  StudyApex apex;
  bool converged = false;
  bool cold_start = false;  // no warm start (first of a chain, or retried cold)
  std::string message;      // why the FE truth failed (converged = false)
  int truth_released = 0;
  double truth_shape_rms_m = 0, truth_time_s = 0;
  ApexDetail detail;  // valid if converged
};

// The FE truth of one map apex, kept so that the map can be evaluated again without
// the FE (another interpolation, another database of the same layout): RunErrorMap
// with keep_truths, ReplayErrorMap, and the truth files of studies/map_truths.h.
struct MapTruth {
  StudyApex apex;
  int chain = 0;
  bool converged = false, cold_start = false;
  std::string message;  // why it failed (converged = false)
  double time_s = 0, shape_rms_m = 0;
  int released = 0;
  Eigen::VectorXd strokes_m;              // [A] (empty if not converged)
  std::vector<calib::NodeStatus> status;  // [A] (empty if not converged)
};

struct ErrorMapResult {
  std::vector<MapRow> rows;  // in evaluation order
  EdgeProfile profile;       // over all converged rows
  int chains = 0, failed = 0;
  double time_s = 0;
  std::vector<MapTruth> truths;  // in row order, if ErrorMapOptions.keep_truths (else empty)
};

// FE truth and both interpolations at every apex, in the given order: the list is
// cut into options.threads contiguous chains, each on its own calibrator, each apex
// warm-started from its predecessor in the chain (the first cold; a warm start that
// fails is retried cold). An FE truth that fails is recorded (converged = false),
// not thrown. progress(row, done, total) is called (serialised) after every apex.
// Throws std::invalid_argument for bad options, std::runtime_error if the
// database's actuators are not the model's or a query is refused (apex outside the
// layout, temperature outside the database).
ErrorMapResult RunErrorMap(const models::ReflectorModel& model, const Interpolator& ip, const std::vector<StudyApex>& apexes,
                           const ErrorMapOptions& options, const std::function<void(const MapRow&, int, int)>& progress = nullptr);

// The map again from kept FE truths (no FE: the rows' FE fields are the truths'):
// options.temperature_c and near_edge_deg are used (the truths must have been computed
// at that temperature), threads and calibration not. Throws as RunErrorMap, and
// std::invalid_argument if a converged truth's size is not the database's.
ErrorMapResult ReplayErrorMap(const models::ReflectorModel& model, const Interpolator& ip, const std::vector<MapTruth>& truths,
                              const ErrorMapOptions& options);

// Per (apex, actuator), for the error decomposition (docs/error-study.md, the edge-model
// sections): every actuator of a converged truth whose class is not inside_far /
// outside_far, or whose edge-model error exceeds min_abs_edge_error_m.
struct ActuatorErrorRow {
  int row = 0, triangle = 0, actuator = 0;
  ActuatorClass cls = ActuatorClass::kInsideFar;
  double edge_offset_deg = 0, node_zenith_deg = 0, apex_zenith_deg = 0;
  calib::NodeStatus truth_status = calib::NodeStatus::kTracking;
  int vertices_released = 0, nodes_released = 0;  // of the 3 vertices / 6 nodes' entries (at the knots used)
  int nodes_inside = 0;                           // of the 6 nodes: the actuator inside their apertures
  bool query_inside = false;
  double truth_m = 0, err_initial_m = 0, err_improved_m = 0, err_edge_m = 0;
};
std::vector<ActuatorErrorRow> ActuatorErrors(const models::ReflectorModel& model, const Interpolator& ip, const std::vector<MapTruth>& truths,
                                             const ErrorMapOptions& options, double min_abs_edge_error_m);

// Least-squares slope of log(e) against log(h) (the observed order of e ~ h^p);
// pairs with e <= 0 or h <= 0 are skipped; NaN with fewer than two pairs.
double FitOrder(const std::vector<double>& h, const std::vector<double>& e);

// ---------------------------------------------------------------------------------
// The aperture edge itself (ProbeApertureEdge): is the FE stroke of an actuator a
// continuous function of the axis where the aperture edge passes over its node?
// For `probes` actuators near the edge of the aperture of `axis` (evenly spread in
// azimuth about the axis), the axis is turned toward (away from) the node until the
// node's base direction lies epsilon inside (outside) the rim angle, and the FE truth
// is computed at both (warm-started from the truth at `axis`). A continuous stroke
// changes by O(epsilon) between the two; a jump stays as epsilon shrinks.
// The calibration fixes each node's aperture membership from its BASE direction but
// evaluates the paraboloid along its CURRENT direction x, so at the switch the
// target radius jumps by d(x) = rho(x . axis) - R, which is zero only if the node has
// not moved sideways: target_jump_m reports that d, and lateral_offset_m the angle
// between x and the base direction, toward the axis, times |x|.
struct EdgeProbeRow {
  int actuator = 0;
  double azimuth_about_axis_deg = 0;  // of the node, about the axis
  double node_zenith_deg = 0;         // of its base node (the reflector's rim is at about 56 deg)
  double epsilon_deg = 0;
  bool converged = false;
  double stroke_inside_m = 0, stroke_outside_m = 0;
  double jump_m = 0;            // stroke inside - outside
  double max_other_jump_m = 0;  // largest |change| of the other actuators' strokes
  int max_other_actuator = -1;
  double geometric_inside_m = 0;  // S_G of the actuator at the inside axis: -d(base direction)
  double target_jump_m = 0;       // paraboloid radius - R along the node's current direction (outside solve)
  double lateral_offset_m = 0;    // current vs base direction of the node, along the angle to the axis
};

// From two epsilons e1 > e2 of one actuator: the stroke's jump extrapolated to
// epsilon = 0, and its kink (change of slope across the edge, as a function of the
// angle of the node's base direction to the axis) against the kink of S_G there. A
// kink ratio of 1 means the improved method's S_G(P) removes the kink; the rest,
// (ratio - 1) times the S_G kink, stays in S_C and is interpolated across the edge.
struct EdgeProbeKink {
  int actuator = 0;
  double node_zenith_deg = 0, lateral_offset_m = 0;
  double jump0_m = 0;  // extrapolated to epsilon = 0
  double kink_m_per_deg = 0, geometric_kink_m_per_deg = 0;
  double ratio() const { return kink_m_per_deg / geometric_kink_m_per_deg; }
};
// One per actuator with at least two converged epsilons (the two smallest).
std::vector<EdgeProbeKink> EdgeProbeKinks(const std::vector<EdgeProbeRow>& rows);

struct EdgeProbeOptions {
  double temperature_c = 10;
  int probes = 8;
  std::vector<double> epsilons_deg = {1e-3, 1e-4};
  double max_offset_deg = 1.0;  // candidates: |edge offset| at the axis below this
  std::vector<int> actuators;   // probe these instead (any offset; probes and max_offset_deg unused)
  calib::CalibrationOptions calibration;
  bool Check(std::string* why) const;
};

// Throws std::invalid_argument for bad options, std::runtime_error if the FE truth at
// `axis` does not converge.
std::vector<EdgeProbeRow> ProbeApertureEdge(const models::ReflectorModel& model, const Eigen::Vector3d& axis,
                                            const EdgeProbeOptions& options);

// ---------------------------------------------------------------------------------
// Experiment (docs/error-study.md section 3): the improved method with S_G switched at
// the nodes' DISPLACED directions. For one triangle (`layout` must have exactly one,
// its six points being the nodes) the six standard paraboloids and every apex are
// calibrated (no database: strokes and node positions kept in memory), and the
// strokes at each apex are estimated as
//   S0 + S_G(P; dirs_P) + sum_k w_k (S_k - S0 - S_G(P_k; dirs_k)),
// where S_G(P; dirs)_a = -d(dirs_a . P) if dirs_a . P >= cos(theta_rim), else 0, and
// w_k the six-node weights of P. Three choices of dirs: the base directions (the
// standard improved method, as the interpolator), the nodes' calibrated directions at
// P_k with their weighted mean at P ("interpolated": what a database storing node
// directions would allow), and the FE truth's directions at P ("truth": an oracle).
struct DisplacedSgRow {
  StudyApex apex;
  int truth_released = 0;
  // Per class (ClassifyActuators' rule, released from the truth and the six node
  // calibrations): ClassErrors::Add(standard error, variant error), so rms_initial_m()
  // is the standard improved method's RMS and rms_improved_m() the variant's.
  std::array<ClassErrors, kNumActuatorClasses> interpolated, truth;
};
// Throws std::invalid_argument unless the layout has one triangle, std::runtime_error
// if a calibration does not converge.
std::vector<DisplacedSgRow> RunDisplacedSgExperiment(const models::ReflectorModel& model, const mesh::Layout& layout,
                                                     const std::vector<StudyApex>& apexes, double temperature_c, double near_edge_deg,
                                                     const calib::CalibrationOptions& calibration);

// ---------------------------------------------------------------------------------
// Pieces of the study's set-up.

// The midpoints of the knot intervals next to temperature_c (one interval if it lies
// inside one, the two around it if it is a knot), without repeats, ascending.
std::vector<double> KnotMidpointsAround(const std::vector<double>& knots_c, double temperature_c);

// Every k-th apex of `ordered` so that at most max_count remain (k = n / max_count in
// exact integer steps, first kept); `ordered` itself if max_count <= 0 or n <= max_count.
std::vector<StudyApex> EvenlyThinned(const std::vector<StudyApex>& ordered, int max_count);

// Builds a database of `layout` x `temperatures_c` into `path` (replacing it) with
// `calibration` (nullptr: the defaults; its shape tolerance and aperture rule also
// for the retries), then removes its journal. Throws std::runtime_error naming the
// path if the build fails.
calib::BuildSummary BuildStudyDatabase(const models::ReflectorModel& model, const mesh::Layout& layout,
                                       const std::vector<double>& temperatures_c, const std::string& path, int threads,
                                       const std::string& software_version, const calib::CalibrationOptions* calibration = nullptr);

}  // namespace fastcal::studies
