// Site calibration on the twin (paper section 3.5, docs/digital-twin.md): send strokes,
// measure the node targets, turn the measured shape error into incremental strokes,
// repeat until the measured shape error is below epsilon.
//
// Shape error of node i: g_i = |y_i| - rho(y_i), y_i the measured position and rho the
// target radius along it (TargetSurface::ShapeError: radial, positive outward; for the
// base sphere rho = R). Correction: the simple radial rule,
//   ds_i = -gain g_i / (a_i . r_i),
// a_i the actuator axis and r_i the node's radial unit vector: moving the actuator top
// by ds_i a_i moves the node radially by about ds_i (a_i . r_i) when its down cable is
// much stiffer than the net's transverse stiffness (the nominal model's sensitivity
// d(radial)/ds is 0.8-1.0 on the diagonal; the rule ignores the coupling to the
// neighbours, which the iteration absorbs). Only the nodes in `adjust` are corrected
// (released nodes of the nominal calibration keep their strokes); strokes are clamped
// to the actuator range. The RMS is over the `scored` nodes (all 2226 for the base
// sphere, the aperture's tracking nodes for a paraboloid).
//
// Termination: after the measurement whose RMS is below tolerance (the strokes that
// produced it are recorded), or after max_iterations corrections with converged =
// false and a message; a twin solve that fails also ends it (converged = false).
#pragma once

#include "calib/calibration.h"
#include "calib/target_surface.h"
#include "geometry/paraboloid.h"
#include "twin/measurements.h"
#include "twin/twin.h"

#include <Eigen/Core>

#include <string>
#include <vector>

namespace fastcal::twin {

using calib::TargetSurface;

struct SiteCalibrationOptions {
  double tolerance_m = 2e-3;  // epsilon on the measured shape RMS
  int max_iterations = 12;    // corrections before giving up
  int repeats = 1;            // measurements averaged per iteration (paper: >= 3 for the base sphere)
  double gain = 1.0;          // fraction of the radial correction applied, (0, 1.5]
  bool Check(std::string* why) const;
};

struct SiteCalibrationResult {
  bool converged = false;
  std::string message;
  int iterations = 0;                  // corrections applied
  int measurements = 0;                // single measurements taken
  std::vector<double> measured_rms_m;  // per measurement epoch (the averaged one)
  std::vector<double> true_rms_m;      // the same epochs against the twin's truth
  Eigen::VectorXd strokes_m;           // the recorded (last measured) strokes
  std::vector<Vec3> measured_m;        // the last (averaged) measurement
  std::vector<Vec3> true_positions_m;  // the twin's true positions for it
  Eigen::VectorXd measured_error_m;    // g_i of the last measurement, every node
  Eigen::VectorXd true_error_m;        // g_i of the true positions, every node
  double min_down_tension_n = 0;       // of the final state (the twin's truth)
  double time_s = 0;
  std::string BriefReport() const;
};

// Calibrates on the twin. `target` = nullptr: the base sphere. `adjust` and `scored`
// have one flag per node. Throws std::invalid_argument on bad options or sizes.
SiteCalibrationResult SiteCalibrate(Twin* twin, const TargetSurface* target, double temperature_c, const Eigen::VectorXd& initial_strokes_m,
                                    const std::vector<bool>& adjust, const std::vector<bool>& scored,
                                    const SiteCalibrationOptions& options);

// One paraboloid site-calibrated from its nominal virtual calibration (paper 3.5,
// docs/digital-twin.md section 2): the loop of SiteCalibrate on `paraboloid`'s target
// surface at `temperature_c`, starting from nominal.strokes_m + base_correction_m (the
// base sphere's site strokes minus the model's S0). Only the nodes that `nominal`
// keeps tracking are adjusted; the RMS is over those of them in the aperture.
struct ParaboloidSiteCalibration {
  std::vector<bool> adjust;  // nominal.status[i] == kTracking
  std::vector<bool> scored;  // adjust[i] && in the paraboloid's aperture
  SiteCalibrationResult result;
};
// `nominal` must be a converged calibration of `paraboloid` with one entry per node, and
// base_correction_m one entry per node; throws std::invalid_argument otherwise (and for
// bad options).
ParaboloidSiteCalibration SiteCalibrateParaboloid(Twin* twin, const geometry::Paraboloid& paraboloid,
                                                  const calib::CalibrationResult& nominal, const Eigen::VectorXd& base_correction_m,
                                                  double temperature_c, const SiteCalibrationOptions& options);

// One round of the site-calibration loop on a survey (issue 16; paper 3.5): the shape
// error g_i of every measured node (model frame) against `target` (nullptr: the base
// sphere), and the next commanded strokes by the radial rule of SiteCalibrate,
// s_i + (-gain g_i / (a_i . r_i)) clamped to the actuator range, for the measured nodes.
// Nodes not measured are held at their commanded stroke (listed in not_measured). The
// RMS is over the measured nodes (and, for a paraboloid, only those in its aperture).
// If it is below options.tolerance_m the loop has converged: next_strokes_m are the
// commanded strokes (the ones to record). options.repeats and max_iterations are not
// used. Throws std::invalid_argument for bad options, sizes, or no scored node.
struct SiteRoundResult {
  bool converged = false;
  std::string message;
  double measured_rms_m = 0, largest_error_m = 0;  // over the scored nodes
  int largest_error_node = -1;                     // node row of the largest |g_i|
  double tolerance_m = 0;
  int measured = 0, scored = 0, clamped = 0;  // nodes measured, scored, strokes clamped
  std::vector<int> not_measured;              // node rows held at their commanded stroke
  Eigen::VectorXd shape_error_m;              // g_i (NaN where not measured)
  Eigen::VectorXd next_strokes_m;
  std::string BriefReport() const;
};
SiteRoundResult SiteCalibrationRound(const models::ReflectorModel& model, const TargetSurface* target, const ModelFrameNodes& nodes,
                                     const Eigen::VectorXd& commanded_strokes_m, const SiteCalibrationOptions& options);

// The measurement sigma per coordinate of a state measured as the average of `repeats`
// measurements: the twin's noise_sigma_m / sqrt(repeats) [m] (docs/digital-twin.md,
// section 3: sigma_k the noise of the averaged measurement). A noise-free twin gets
// 1e-4 m (any positive scale). Throws std::invalid_argument for repeats < 1.
double MeasurementSigma(const TwinConfig& twin, int repeats);

// The radial shape error of every node at positions x (target = nullptr: base sphere).
Eigen::VectorXd ShapeErrors(const models::ReflectorModel& model, const TargetSurface* target, const std::vector<Vec3>& x);
// RMS of e over the flagged entries.
double MaskedRms(const Eigen::VectorXd& e, const std::vector<bool>& mask);

}  // namespace fastcal::twin
