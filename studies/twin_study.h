// The paper's section 4 and the open-loop chain end to end, on the twin (issue 7,
// docs/digital-twin.md).
//
// Section 4 (RunSection4):
//   1. the base sphere calibrated on site at base_temperature_c, starting from the
//      nominal S0, with repeated measurements averaged (paper: 1.7 mm RMS, < 2 mm);
//   2. the six standard paraboloids of the layout triangle that holds the apex,
//      calibrated on site at paraboloid_temperature_c (paper: each < 3 mm), each
//      starting from the nominal model's virtual calibration plus the base-sphere
//      correction S0_site - S0_nominal; the nodes the virtual calibration releases keep
//      their strokes;
//   3. the paraboloid at the apex interpolated (improved method) from a database of
//      those six site-calibrated entries with the site base sphere as S0, sent to the
//      twin open loop and measured (paper: 3.32 mm RMS, < 5 mm).
// The RMS of a paraboloid is over its illuminated aperture's tracking nodes, of the
// base sphere over every node; "measured" is what the total stations give, "true" the
// twin's own positions (unknowable on site).
//
// Model update (UpdateFromSection4): the calibrated states of section 4 (strokes
// known, shapes measured) as the update's observations.
//
// End to end (RunEndToEnd): databases of a patch of the layout around the apex built
// by the virtual calibration of (a) the nominal and (b) the updated model; random
// apexes in the patch and random temperatures; each database's open-loop strokes
// (for (a) plus the base-sphere correction S0_site - S0_nominal, as the paper uses the
// site base sphere as the stroke baseline; for (b) as they are, the updated model
// having absorbed it) sent to the twin: the true aperture shape RMS.
#pragma once

#include "calib/calibration.h"
#include "interp/interpolator.h"
#include "mesh/layout.h"
#include "twin/model_update.h"
#include "twin/site_calibration.h"
#include "twin/twin.h"

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace fastcal::studies {

using fem::Vec3;
using twin::ObservedState;
using twin::SiteCalibrationOptions;
using twin::Twin;

struct Section4Options {
  double apex_azimuth_deg = 269.29, apex_zenith_deg = 26.41;
  double base_temperature_c = 20, paraboloid_temperature_c = 6;
  twin::SiteCalibrationOptions base;        // default: epsilon 2 mm, 3 measurements averaged
  twin::SiteCalibrationOptions paraboloid;  // default: epsilon 3 mm, 1 measurement
  int open_loop_repeats = 1;                // measurements of the open-loop shape
  calib::CalibrationOptions calibration;    // the nominal virtual calibrations
  Section4Options() {
    base.tolerance_m = 2e-3;
    base.repeats = 3;
    paraboloid.tolerance_m = 3e-3;
    paraboloid.repeats = 1;
  }
  bool Check(std::string* why) const;
};

struct ShapeRecord {
  std::string label;
  double azimuth_deg = 0, zenith_deg = 0, temperature_c = 0;
  Eigen::VectorXd strokes_m;
  std::vector<Vec3> measured_m;
  Eigen::VectorXd measured_error_m, true_error_m;  // per node
  std::vector<bool> scored;                        // the nodes of the RMS
  double measured_rms_m = 0, true_rms_m = 0;
  int iterations = 0, measurements = 0;  // site calibration (0 for open loop)
  bool converged = true;
  std::string message;
};

struct Section4Result {
  ShapeRecord base;
  int triangle = -1;                     // in the default cap layout
  std::vector<ShapeRecord> paraboloids;  // the six nodes, v0 v1 v2 m12 m23 m31
  ShapeRecord open_loop;                 // the interpolated paraboloid
  ShapeRecord open_loop_nominal;         // the same apex from the nominal virtual calibrations (+ S0 correction)
  mesh::Layout triangle_layout;          // the six points and the triangle
  double time_s = 0;
};

// Throws std::runtime_error if a nominal virtual calibration fails or the apex is not
// in the default layout; a site calibration that does not reach epsilon is recorded
// (converged = false), not thrown.
Section4Result RunSection4(const models::ReflectorModel& nominal, twin::Twin* twin, const Section4Options& options,
                           const std::function<void(const std::string&)>& log = nullptr);

// The section-4 states as observations (all nodes measured; sigma = noise / sqrt(repeats)).
std::vector<twin::ObservedState> Section4Observations(const Section4Result& s4, const twin::Twin& twin, const Section4Options& options);

struct EndToEndOptions {
  double center_azimuth_deg = 269.29, center_zenith_deg = 26.41;
  double edge_m = 12.4;  // patch layout (mesh::SmallLayout), one ring of triangles
  int rings = 1;
  std::vector<double> temperatures_c = {0, 10, 20, 30};  // database knots
  int samples = 20;                                      // random (apex, temperature) pairs
  std::uint64_t seed = 1;                                // of the samples
  int threads = 2;                                       // database builds
  std::string work_dir = ".";                            // the patch databases (HDF5) go here
  bool Check(std::string* why) const;
};

struct EndToEndSample {
  double azimuth_deg = 0, zenith_deg = 0, temperature_c = 0;
  double rms_nominal_m = 0, rms_updated_m = 0, rms_nominal_uncorrected_m = 0;  // true aperture RMS
};

struct EndToEndResult {
  std::vector<EndToEndSample> samples;
  double mean_rms_nominal_m = 0, mean_rms_updated_m = 0, mean_rms_nominal_uncorrected_m = 0;
  double max_rms_nominal_m = 0, max_rms_updated_m = 0;
  double build_time_s = 0, time_s = 0;
};

// Builds the two patch databases (work_dir/patch_nominal.h5, patch_updated.h5,
// overwritten) and runs the samples (RunOpenLoop, arms: nominal uncorrected, nominal +
// the base-sphere correction, updated). `base_site_strokes_m` is the site-calibrated base sphere.
EndToEndResult RunEndToEnd(const models::ReflectorModel& nominal, const models::ReflectorModel& updated, twin::Twin* twin,
                           const Eigen::VectorXd& base_site_strokes_m, const EndToEndOptions& options,
                           const std::function<void(const std::string&)>& log = nullptr);

// The open loop of a database on the twin (issue 16; the same code for `twin-study`'s
// end to end in memory and `fastcal twin-open-loop` on a database file).
//
// Samples: `samples` apexes, each uniform (in its area coordinates) in a random triangle
// of the database's layout, at a temperature uniform between the database's first and
// last temperatures, drawn from util::SeededRandom(seed, 11) in the order triangle, a,
// b, temperature. For every sample and every arm in turn: the arm's database queried at
// the sample's axis (Interpolator::QueryAxis, the improved method: what the controller
// gets), plus the arm's stroke offset, sent to the twin (twin->Apply) at the sample's
// temperature; the TRUE aperture shape RMS (the twin's own node positions against the
// sample's paraboloid, over the illuminated aperture's nodes) [m].
struct OpenLoopOptions {
  int samples = 20;
  std::uint64_t seed = 1;  // of the samples
  bool Check(std::string* why) const;
};

struct OpenLoopArm {
  const interp::Interpolator* db = nullptr;
  const Eigen::VectorXd* stroke_offset_m = nullptr;  // added to the queried strokes (null: none)
  std::string label;
};

struct OpenLoopSample {
  double azimuth_deg = 0, zenith_deg = 0, temperature_c = 0;
  Eigen::Vector3d axis = Eigen::Vector3d::Zero();
  int scored_nodes = 0;           // nodes in the aperture
  std::vector<double> true_rms_m;  // per arm
  std::vector<bool> unsafe;        // per arm: the query's any_unsafe
};

struct OpenLoopSummary {
  std::vector<OpenLoopSample> samples;
  std::vector<double> mean_rms_m, median_rms_m, max_rms_m;  // per arm, over the samples
  double time_s = 0;
  std::string BriefReport(const std::vector<OpenLoopArm>& arms) const;
};

// Throws std::invalid_argument on bad options, no arm, a null database, arms of
// different layouts or temperature lists, or a database whose actuators are not the
// twin's model's (ids in order); std::runtime_error if a query is refused (naming the
// sample and the arm) or the twin does not converge.
OpenLoopSummary RunOpenLoop(twin::Twin* twin, const std::vector<OpenLoopArm>& arms, const OpenLoopOptions& options,
                            const std::function<void(const OpenLoopSample&, int index)>& on_sample = nullptr);

}  // namespace fastcal::studies
