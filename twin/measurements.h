// Survey measurement files (issue 16, docs/measurements.md): one CSV file per surveyed
// state of the reflector, for people and for the twin alike. The twin writes its
// simulated surveys in exactly this format (TwinSurvey), and site calibration and model
// updating read them back through ReadSurvey, the path a real total-station survey takes.
//
// Frames: a survey's coordinates are in the survey frame (the total stations' control
// network). The model frame is the model's (origin at the sphere centre). The two are
// related either as given (frame "identity") or by a transformation estimated from
// reference targets whose model-frame positions are known (the actuators' fixed lower
// ends, actuators.csv): x_model = scale * R * y_survey + t, rigid (scale = 1) or
// similarity, least squares over the reference targets (Umeyama), with its residuals.
#pragma once

#include "models/reflector_model.h"
#include "twin/twin.h"

#include <Eigen/Core>

#include <string>
#include <vector>

namespace fastcal::twin {

using Vec3 = Eigen::Vector3d;

struct ObservedState;  // twin/model_update.h

// The format version ReadSurvey reads and SurveyCsv writes.
constexpr int kSurveyFormatVersion = 1;

enum class SurveyFrame { kIdentity, kRigid, kSimilarity };
const char* SurveyFrameName(SurveyFrame f);

// The state a survey measured (the header of the file).
struct SurveyState {
  bool paraboloid = false;                           // false: the base sphere
  double apex_azimuth_deg = 0, apex_zenith_deg = 0;  // the paraboloid's apex (paraboloid only)
  double temperature_c = 20;                         // the state's (uniform) temperature
  std::string strokes_file;                          // the commanded strokes, as a file name
  std::string strokes_sha256;                        // sha256 of that file's bytes (lower-case hex)
  SurveyFrame frame = SurveyFrame::kIdentity;        // how the survey frame relates to the model frame
};

// One observed target (a row of the file).
struct SurveyRow {
  bool reference = false;          // false: a node target (main-cable node); true: a reference target
  int index = -1;                  // node row in the model (a reference target: the actuator's row)
  Vec3 position_m = Vec3::Zero();  // in the survey frame
  double sigma_m = 0;              // standard deviation per coordinate
  std::string epoch_utc;           // ISO 8601, "YYYY-MM-DDTHH:MM:SS[.fff]Z"
  double ambient_temperature_c = 0;
  std::string station;  // total-station id
  int line = 0;         // 1-based line of the file (0: not read from a file)
};

struct Survey {
  std::string path;    // as read ("" if built in memory)
  std::string sha256;  // of the file's bytes ("" if built in memory)
  SurveyState state;
  std::vector<SurveyRow> rows;
  int num_nodes() const;       // node-target rows
  int num_references() const;  // reference-target rows
};

// Reads a survey file for `model`. If `strokes_path` is not empty, the sha256 of that
// file must equal the header's strokes_sha256. Throws std::runtime_error naming the file
// and line for: a missing or unknown header key or format version, an unknown state or
// frame, a state temperature outside the model's range (models::CheckTemperature), a
// zenith outside [0, max_zenith_deg], a wrong column header, a row with the wrong number
// of cells, an unknown kind or target id, a target given twice, a non-finite number, a
// non-positive sigma, a malformed epoch, an empty station, no node rows, a hash that does
// not match the commanded strokes file; and, for a rigid or similarity frame, fewer than
// 3 reference targets (the 6 or 7 parameters of the transformation need 3 points).
Survey ReadSurvey(const std::string& path, const models::ReflectorModel& model, const std::string& strokes_path = "");

// The CSV text of a survey (coordinates with 17 significant digits: read back bit for bit).
std::string SurveyCsv(const Survey& survey, const models::ReflectorModel& model);

// The estimated relation x_model = scale * rotation * y_survey + translation_m.
struct SurveyFrameFit {
  SurveyFrame frame = SurveyFrame::kIdentity;
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Vec3 translation_m = Vec3::Zero();
  double scale = 1;
  int references = 0;               // reference targets used
  std::vector<double> residuals_m;  // |x_model - transformed y| per reference row, file order
  double rms_m = 0, max_m = 0;      // of residuals_m (0 if none)
  int worst_line = 0;               // the file line of the largest residual
  Vec3 Apply(const Vec3& y_survey) const { return scale * (rotation * y_survey) + translation_m; }
  std::string BriefReport() const;
};

// Estimates the survey frame of `survey` as its header says (identity: the identity,
// with the residuals of any reference rows). Throws std::runtime_error naming the file
// for fewer than 3 reference targets or collinear ones.
SurveyFrameFit FitSurveyFrame(const Survey& survey, const models::ReflectorModel& model);

// The measured node targets in the model frame: per node row, the position and sigma
// (measured[i] is valid where has[i]).
struct ModelFrameNodes {
  std::vector<Vec3> position_m;
  std::vector<double> sigma_m;
  std::vector<bool> measured;
  std::vector<int> nodes;  // the measured node rows, ascending
};
ModelFrameNodes NodesInModelFrame(const Survey& survey, const SurveyFrameFit& fit, const models::ReflectorModel& model);

// A simulated survey of the twin: the node targets at `true_positions_m` (one per node)
// and every `reference_stride`-th actuator's fixed lower end as a reference target
// (0: none), each the average of `repeats` measurements (Twin::MeasureAveraged: the
// twin's reference error and noise), sigma_m = MeasurementSigma(twin config, repeats).
// Epoch, ambient temperature (= the state's) and station are the given labels. Throws
// std::invalid_argument for a wrong number of positions, repeats < 1 or a negative stride.
Survey TwinSurvey(Twin* twin, const std::vector<Vec3>& true_positions_m, const SurveyState& state, int repeats, int reference_stride,
                  const std::string& epoch_utc = "2026-01-01T00:00:00Z", const std::string& station = "twin");

// An observed state (already measured, in the measurement frame) as a survey of its
// node targets: one row per node of `observation.nodes` (empty: every node), position
// measured_m, sigma_m the observation's sigma, frame identity, no reference targets.
// The state's temperature is the observation's. Read back (ReadSurvey, NodesInModelFrame)
// it gives the same positions and sigma bit for bit. Throws std::invalid_argument for a
// wrong number of positions.
Survey SurveyOfObservation(const ObservedState& observation, const models::ReflectorModel& model, SurveyState state,
                           const std::string& epoch_utc = "2026-01-01T00:00:00Z", const std::string& station = "twin");

// Reads a file's bytes and returns their sha256 (throws naming the path if unreadable).
std::string FileSha256(const std::string& path);

}  // namespace fastcal::twin
