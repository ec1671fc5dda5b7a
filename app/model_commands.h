// Subcommands on the model and the forward FE solve: formfind, solve, model-info, export-ccx.
#pragma once

#include <CLI/CLI.hpp>

#include <string>

namespace fastcal::app {

struct FormFindArgs {
  std::string model, out = "base_state.json", strokes_out;
};
void AddFormFindOptions(CLI::App* cmd, FormFindArgs* a);
void RunFormFind(const FormFindArgs& a);

struct SolveArgs {
  std::string model, strokes, out = "solve.json";
  double temperature_c = 20.0;
  bool fixed_ear_plates = false;
  bool overwrite = false;  // --overwrite: replace an --out that is not a solve output
};
void AddSolveOptions(CLI::App* cmd, SolveArgs* a);
void RunSolve(const SolveArgs& a);

struct ModelInfoArgs {
  std::string model;
  bool as_json = false;
};
void AddModelInfoOptions(CLI::App* cmd, ModelInfoArgs* a);
void RunModelInfo(const ModelInfoArgs& a);

struct ExportCcxArgs {
  std::string model, strokes, out = "fastcal.inp";
  double temperature_c = 20.0, ccx_tolerance = 1e-9;
};
void AddExportCcxOptions(CLI::App* cmd, ExportCcxArgs* a);
void RunExportCcx(const ExportCcxArgs& a);

}  // namespace fastcal::app
