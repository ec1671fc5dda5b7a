// Stroke trajectories (docs/tracking.md): the command sequence of a track (the apex
// following a source every control cycle) with the per-step largest actuator speed
// against the tracking limit, and the shortest slew between two pointings within the
// slewing limit.
//
// Speeds, two ways: (1) finite differences of consecutive commands,
// |S_a(t_k+1) - S_a(t_k)| / step, what the actuators must do; (2) the interpolant's
// analytic derivative dS_a/dt (Interpolator::QueryRateInto: chain rule through the apex
// motion and the temperature drift). Within a triangle the first equals the mean of the
// second over the step, so |FD - (v(t_k) + v(t_k+1))/2| = O(step^2); where the apex
// crosses a triangle edge the derivative jumps (the interpolant is C0), and for an
// actuator whose node enters or leaves the illuminated aperture S_G has a kink: there
// the difference is of the size of the jump (reported separately).
#pragma once

#include "interp/interpolator.h"
#include "tracking/pointing.h"
#include "tracking/site.h"

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace fastcal::tracking {

// Per-step flags (bit mask).
enum StepFlag : std::uint32_t {
  kFlagRefused = 1u << 0,              // the query was refused (status, message): no strokes
  kFlagSpeedLimit = 1u << 1,           // the finite-difference speed of the step to the next exceeds the limit
  kFlagStrokeLimit = 1u << 2,          // a stroke is outside the actuator range
  kFlagReleased = 1u << 3,             // entries with released nodes contribute
  kFlagOutsideFullAperture = 1u << 4,  // zenith > the full-aperture zone (the 300 m aperture leaves the dish)
  kFlagRimSliver = 1u << 5,            // in the thin strip between a rim edge and the cap circle
  kFlagTriangleChange = 1u << 6,       // the apex crosses into another triangle before the next step
  kFlagApertureRimCrossing = 1u << 7,  // a node enters or leaves the illuminated aperture before the next step
};

struct TrackOptions {
  double duration_s = 0;  // > 0
  double step_s = 0;      // > 0 and <= duration_s (the CLI defaults it to the control cycle)
  interp::Method method = interp::Method::kImproved;
  double full_aperture_zenith_deg = 26.4;  // the zone where the whole 300 m aperture is on the dish
  double speed_limit_m_s = 0.0008;         // tracking limit (SiteConfig::speed_tracking_max_m_s)
  double stroke_min_m = -0.6, stroke_max_m = 0.6;
  int threads = 0;  // query workers (std::thread, joined per chunk of 128 steps); 0: all cores
  bool Check(std::string* why = nullptr) const;
};

// One step of a track (one command).
struct TrackStep {
  double t_s = 0;
  double compass_azimuth_deg = 0, model_azimuth_deg = 0, zenith_deg = 0;
  double temperature_c = 0, temperature_rate_c_per_s = 0;
  interp::QueryStatus status = interp::QueryStatus::kInvalidInput;
  std::uint32_t flags = 0;
  int triangle = -1;
  // Finite-difference speed to the next step (NaN for the last step or a refused neighbour).
  double fd_max_speed_m_s = NAN;
  int fd_max_actuator = -1;
  double analytic_max_speed_m_s = NAN;  // max_a |dS_a/dt| at t_s
  int analytic_max_actuator = -1;
  double fd_vs_analytic_m_s = NAN;      // max_a |FD_a - (v_a(t_k) + v_a(t_k+1)) / 2| over actuators staying in (or out of) the aperture
  double fd_vs_analytic_rim_m_s = NAN;  // the same over actuators crossing the aperture rim (NaN: none)
  double min_stroke_m = NAN, max_stroke_m = NAN;
  int released_count = 0;  // distinct released actuators of the contributing entries
};

// A run of consecutive steps sharing a condition.
struct Interval {
  double start_s = 0, end_s = 0;  // times of the first and last step of the run
  int first_step = 0, steps = 0;
  std::string reason;
};

struct TrackSummary {
  int steps = 0, refused_steps = 0, speed_limit_steps = 0, stroke_limit_steps = 0, released_steps = 0;
  double step_s = 0, duration_s = 0;
  double time_in_cap_s = 0, time_in_full_aperture_s = 0;  // summed (last - first step time) of the runs inside
  std::vector<Interval> in_cap, in_full_aperture, speed_exceeded, stroke_exceeded, refused, released;
  double max_fd_speed_m_s = 0, max_fd_speed_t_s = NAN;
  int max_fd_speed_actuator = -1;
  double max_analytic_speed_m_s = 0, max_analytic_speed_t_s = NAN;
  int max_analytic_speed_actuator = -1;
  // FD vs analytic: largest |FD - trapezoid of the analytic| over steps inside one
  // triangle, and over steps crossing an edge; and the ratio to the largest speed.
  double fd_vs_analytic_within_m_s = 0, fd_vs_analytic_across_m_s = 0;
  int edge_crossings = 0;
  double fd_vs_analytic_rim_m_s = 0;  // actuators crossing the aperture rim (S_G has a kink there)
  int aperture_rim_crossings = 0;     // steps with such an actuator
  double speed_limit_m_s = 0;
  double wall_s = 0;
  std::vector<std::string> warnings;
  std::string BriefReport() const;
};

// Called once per step, in order, as soon as the step is complete (its finite-difference
// speed to the next step known: one step behind the queries), with its strokes and
// analytic rates (size A each; NaN if the step was refused). For streaming output.
using StepSink = std::function<void(const TrackStep& step, const Eigen::VectorXd& strokes_m, const Eigen::VectorXd& rate_m_s)>;

// Tracks `path` for options.duration_s from t = 0 with options.step_s steps
// (N = floor(duration / step + 1e-9) + 1 commands; the last at (N-1) step), the
// temperature from `temperature`. Refused steps are flagged with the reason, never
// extrapolated. `model_from_enu`: SiteConfig::ModelFromEnu(). Throws
// std::invalid_argument on invalid options or a temperature table not covering the span.
TrackSummary Track(const interp::Interpolator& ip, PointingPath& path, const TemperatureProfile& temperature,
                   const Eigen::Matrix3d& model_from_enu, const TrackOptions& options, std::vector<TrackStep>* steps,
                   const StepSink& sink = {});

// ---- Slewing ----

enum class SlewPath {
  kParaboloid,  // the apex moves along the great circle: every command is a calibrated paraboloid
  kLinear,      // a straight line in stroke space: intermediate shapes are not paraboloids
};

struct SlewOptions {
  double temperature_c = 20;
  double speed_limit_m_s = 0.0016;  // SiteConfig::speed_slewing_max_m_s
  double step_s = 0.5;              // command cycle
  SlewPath path = SlewPath::kParaboloid;
  double resolution_deg = 0.005;  // sampling of the great circle for the time law
  interp::Method method = interp::Method::kImproved;
  bool Check(std::string* why = nullptr) const;
};

struct SlewCommand {
  double t_s = 0;
  double model_azimuth_deg = NAN, zenith_deg = NAN;  // the apex (paraboloid path; NaN on the linear path)
  double fd_max_speed_m_s = NAN;                     // to the next command
};

struct SlewSummary {
  bool ok = false;
  std::string message;  // why not, if !ok
  SlewPath path = SlewPath::kParaboloid;
  std::string why_path;  // why this path
  double arc_deg = 0;    // between the two apexes
  // Shortest durations within the limit (continuous), both paths; the paraboloid one
  // is NaN if the great circle leaves the calibrated cap (message says where).
  double paraboloid_duration_s = NAN, linear_duration_s = NAN;
  double duration_s = 0;  // of the sequence: whole steps, >= the shortest
  int commands = 0;
  double max_fd_speed_m_s = 0;  // of the sequence (<= the limit)
  int max_fd_actuator = -1;
  double largest_stroke_change_m = 0;
  int largest_stroke_change_actuator = -1;
  std::string BriefReport() const;
};

// The shortest slew from source direction `from_enu` to `to_enu` (unit vectors toward
// the sources, east-north-up) at a fixed temperature, and its command sequence
// (commands[k] and strokes_m[k], k = 0..N, the first at from, the last at to). Both
// pointings must be in the calibrated cap (else !ok with the reason).
SlewSummary Slew(const interp::Interpolator& ip, const Eigen::Vector3d& from_enu, const Eigen::Vector3d& to_enu,
                 const Eigen::Matrix3d& model_from_enu, const SlewOptions& options, std::vector<SlewCommand>* commands,
                 std::vector<Eigen::VectorXd>* strokes_m);

}  // namespace fastcal::tracking
