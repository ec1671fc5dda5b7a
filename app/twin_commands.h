// Subcommands of the simulated as-built telescope (issue 7, docs/digital-twin.md):
// twin, site-calibrate, twin-study, update-model.
#pragma once

#include <CLI/CLI.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace fastcal::app {

// The twin every twin subcommand draws: the model, the deviations file and the seed.
struct TwinArgs {
  std::string model, twin_file;
  std::uint64_t seed = 1;
};

struct TwinCommandArgs {
  TwinArgs twin;
  std::string out_dir = "twin";
};
void AddTwinOptions(CLI::App* cmd, TwinCommandArgs* a);
void RunTwin(const TwinCommandArgs& a);

struct SiteArgs {
  TwinArgs twin;
  bool base_sphere = false;
  double azimuth_deg = 0, zenith_deg = 0, temperature_c = 20, epsilon_mm = 3, base_epsilon_mm = 2;
  int repeats = 1, base_repeats = 3, max_iterations = 12;
  double gain = 1.0;
  std::string out = "site_strokes.csv", report = "site_report.json";
  std::string measurements, strokes;  // one round on a survey file (no twin)
};

void AddSiteCalibrateOptions(CLI::App* cmd, SiteArgs* a);
void RunSiteCalibrate(const SiteArgs& a);

// A simulated survey of the twin (docs/measurements.md): the twin takes the commanded
// strokes at the temperature and its node targets (and reference targets) are measured.
struct TwinSurveyArgs {
  TwinArgs twin;
  std::string strokes, out = "survey.csv", frame = "rigid";
  bool base_sphere = false;
  double azimuth_deg = 0, zenith_deg = 0, temperature_c = 20;
  int repeats = 1, reference_stride = 20;
  std::string epoch_utc = "2026-01-01T00:00:00Z", station = "twin";
};
void AddTwinSurveyOptions(CLI::App* cmd, TwinSurveyArgs* a);
void RunTwinSurvey(const TwinSurveyArgs& a);

struct StudyArgs {
  TwinArgs twin;
  std::string out_dir = "twin-study";
  bool skip_update = false, skip_end_to_end = false;
  int samples = 20, threads = 0, update_iterations = 10, patch_rings = 1;
  std::uint64_t sample_seed = 1;
  std::string temperatures = "0,10,20,30";
  std::vector<std::string> extra_states;  // "azimuth_deg,zenith_deg,temperature_c"
  std::string surveys_dir;                // the model update's states written as survey files (issue 16)
};

void AddTwinStudyOptions(CLI::App* cmd, StudyArgs* a);
void RunTwinStudy(const StudyArgs& a);

// The open loop of a database on the twin (issue 16): random apexes in the database's
// layout at random temperatures in its range, its queried strokes sent to the twin, the
// true aperture shape RMS per sample (studies::RunOpenLoop, the code of twin-study's end
// to end), written as a JSON report.
struct TwinOpenLoopArgs {
  TwinArgs twin;
  std::string db, out = "open_loop.json";
  std::string site_base_strokes;  // optional: add S_site - S0_db (the paper's site baseline)
  int samples = 20;
  std::uint64_t sample_seed = 1;
};
void AddTwinOpenLoopOptions(CLI::App* cmd, TwinOpenLoopArgs* a);
void RunTwinOpenLoop(const TwinOpenLoopArgs& a);

struct UpdateArgs {
  TwinArgs twin;
  std::vector<std::string> states;  // "azimuth_deg,zenith_deg,temperature_c"
  double base_temperature_c = 20;
  int threads = 0, update_iterations = 10;
  std::string out_dir = "model-update";
  // On survey files (issue 16): --measurements S1.csv ... --out DIR.
  std::vector<std::string> measurements;
  std::string out;
  double huber_k = 3.0;
  int robust_rounds = 3;
  bool no_covariance = false;
};

void AddUpdateModelOptions(CLI::App* cmd, UpdateArgs* a);
void RunUpdateModel(const UpdateArgs& a);

}  // namespace fastcal::app
