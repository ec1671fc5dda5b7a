// fastcal: the open-loop control database of FAST's active reflector.
// A table of subcommands (name, RunX), as in COLMAP's colmap.cc. Each RunX parses and
// validates its options (an Args struct owned here), calls a testable library
// function and writes its outputs atomically.
#include "app/build_commands.h"
#include "app/calib_commands.h"
#include "app/common.h"
#include "app/diff_command.h"
#include "app/error_study_commands.h"
#include "app/model_commands.h"
#include "app/query_commands.h"
#include "app/serve_command.h"
#include "app/track_command.h"
#include "app/twin_commands.h"
#include "database/hdf5_exit.h"

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <CLI/CLI.hpp>

#include <cstdio>
#include <exception>

namespace {

// Adds the subcommand `name` to `app`: AddOptions fills `args` while parsing, Run gets it.
template <typename Args>
void AddCommand(CLI::App* app, const char* name, const char* description, Args* args, void (*add_options)(CLI::App*, Args*),
                void (*run)(const Args&)) {
  CLI::App* cmd = app->add_subcommand(name, description);
  add_options(cmd, args);
  cmd->callback([args, run] { run(*args); });
}

// The options of every subcommand (only the one given is used).
struct CommandArgs {
  fastcal::app::FormFindArgs formfind;
  fastcal::app::SolveArgs solve;
  fastcal::app::ModelInfoArgs model_info;
  fastcal::app::ExportCcxArgs export_ccx;
  fastcal::app::CalibrateArgs calibrate;
  fastcal::app::BuildArgs build;
  fastcal::app::MergeArgs merge;
  fastcal::app::InfoArgs info;
  fastcal::app::VerifyArgs verify;
  fastcal::app::QueryArgs query;
  fastcal::app::ServeArgs serve;
  fastcal::app::TrackArgs track;
  fastcal::app::SlewArgs slew;
  fastcal::app::ErrorStudyArgs error_study;
  fastcal::app::TwinCommandArgs twin;
  fastcal::app::SiteArgs site_calibrate;
  fastcal::app::TwinSurveyArgs twin_survey;
  fastcal::app::TwinOpenLoopArgs twin_open_loop;
  fastcal::app::DiffArgs diff;
  fastcal::app::StudyArgs twin_study;
  fastcal::app::UpdateArgs update_model;
};

}  // namespace

int main(int argc, char** argv) {
  using namespace fastcal::app;
  fastcal::database::SkipHdf5TerminationAtExit();  // before any HDF5 call: a full disk must not crash the exit
  auto logger = spdlog::stderr_color_mt("fastcal");
  spdlog::set_default_logger(logger);
  spdlog::set_pattern("[%H:%M:%S.%e] %v");
  CLI::App app{"fastcal " + SoftwareVersion() +
               ": FE virtual calibration and open-loop control database of FAST's active reflector.\n"
               "Units: lengths and strokes in m, angles in degrees, temperatures in degC, forces in N."};
  app.require_subcommand(1);
  app.set_version_flag("--version", SoftwareVersion());
  bool quiet = false;
  app.add_flag("-q,--quiet", quiet, "Only warnings and errors on the terminal (before or after the subcommand)");
  // Options a subcommand does not know (-q after it) go to the program.
  app.fallthrough();
  app.parse_complete_callback([&] {
    if (quiet) spdlog::set_level(spdlog::level::warn);
  });

  CommandArgs a;
  // The model and the forward FE solve.
  AddCommand(&app, "formfind", "Form-find the base state (tensions, unstressed lengths, S0) and write it", &a.formfind, AddFormFindOptions,
             RunFormFind);
  AddCommand(&app, "solve", "Solve the equilibrium for given strokes and temperature", &a.solve, AddSolveOptions, RunSolve);
  AddCommand(&app, "model-info", "Print the model's counts, loads, tension and stress ranges", &a.model_info, AddModelInfoOptions,
             RunModelInfo);
  AddCommand(&app, "export-ccx", "Export the model (ear plates fixed) to a CalculiX deck", &a.export_ccx, AddExportCcxOptions,
             RunExportCcx);
  // The virtual calibration.
  AddCommand(&app, "calibrate", "Virtually calibrate one standard paraboloid (strokes for an apex and temperature)", &a.calibrate,
             AddCalibrateOptions, RunCalibrate);
  // The database.
  AddCommand(&app, "build", "Calibrate every standard paraboloid at every temperature into an HDF5 database", &a.build, AddBuildOptions,
             RunBuildCommand);
  AddCommand(&app, "merge", "Join shard databases into one", &a.merge, AddMergeOptions, RunMerge);
  AddCommand(&app, "diff", "What changed between two databases of the same layout: JSON summary, cap and net maps (PNG)", &a.diff,
             AddDiffOptions, RunDiff);
  AddCommand(&app, "info", "Print a database's summary", &a.info, AddInfoOptions, RunInfo);
  AddCommand(&app, "verify", "Check a database's integrity (checksums, plausibility) and say what was checked", &a.verify, AddVerifyOptions,
             RunVerify);
  // The controller's query.
  AddCommand(&app, "query", "Interpolate the strokes for an apex and temperature from a database", &a.query, AddQueryOptions, RunQuery);
  // The stroke service.
  AddCommand(&app, "serve", "Serve the strokes of a database over HTTP (/v1, docs/service.md) until SIGTERM; SIGHUP reloads", &a.serve,
             AddServeOptions, RunServe);
  // Tracking and slewing.
  AddCommand(&app, "track", "Command sequence for a source over a time span, with the actuators' speed and stroke limits", &a.track,
             AddTrackOptions, RunTrack);
  AddCommand(&app, "slew", "Shortest move between two pointings within the slewing speed limit", &a.slew, AddSlewOptions, RunSlew);
  // The studies.
  AddCommand(&app, "error-study", "Interpolation error against FE truth inside one triangle (paper Fig. 7) and between temperature knots",
             &a.error_study, AddErrorStudyOptions, RunErrorStudyCommand);
  // The digital twin.
  AddCommand(&app, "twin", "Draw a simulated as-built FAST (seeded deviations) and write its truth", &a.twin, AddTwinOptions, RunTwin);
  AddCommand(&app, "site-calibrate",
             "Site calibration on the twin (paper 3.5): the base sphere, then (unless --base-sphere) one paraboloid", &a.site_calibrate,
             AddSiteCalibrateOptions, RunSiteCalibrate);
  AddCommand(&app, "twin-survey", "A simulated survey of the twin at given strokes, written as a measurement file (docs/measurements.md)",
             &a.twin_survey, AddTwinSurveyOptions, RunTwinSurvey);
  AddCommand(&app, "twin-open-loop",
             "A database's interpolated strokes sent to the twin at random apexes and temperatures: the true aperture RMS (JSON)",
             &a.twin_open_loop, AddTwinOpenLoopOptions, RunTwinOpenLoop);
  AddCommand(&app, "twin-study", "Paper section 4 on the twin, the model update (Ceres) and the open-loop error end to end", &a.twin_study,
             AddTwinStudyOptions, RunTwinStudy);
  AddCommand(&app, "update-model",
             "Model updating on its own: site-calibrate the base sphere and the given paraboloids on the twin, "
             "estimate the model parameters with Ceres, compare with the twin's truth",
             &a.update_model, AddUpdateModelOptions, RunUpdateModel);
  // Exit codes (app/common.h, docs/formats.md): 0 done, 1 error, 2 limits exceeded,
  // 3 refused, 64 a wrong command line.
  try {
    app.parse(argc, argv);
  } catch (const CLI::RuntimeError& e) {
    return e.get_exit_code();  // a command's own code (ExitWith); its message is logged
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);  // prints the message (or the help / version, code 0)
    return code == 0 ? kExitOk : kExitUsage;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fastcal: error: %s\n", e.what());
    return kExitError;
  }
  return kExitOk;
}
