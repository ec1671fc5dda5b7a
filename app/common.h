// Shared pieces of the fastcal subcommands: model loading, atomic file output.
#pragma once

#include "models/reflector_model.h"
#include "util/file.h"
#include "util/parse.h"
#include "util/process.h"

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <string>

namespace fastcal::app {

using util::ParseDoubleList;
using util::WriteFileAtomically;

// Adds --model to a subcommand (default: the bundled FAST model).
void AddModelOption(CLI::App* cmd, std::string* model_path);

// Loads the model with a log line and its form-finding summary.
models::ReflectorModel LoadModel(const std::string& path, bool fixed_ear_plates = false);

// Checks that a number from the command line is finite; throws naming the option.
double RequireFinite(const std::string& option, double value);

// The model's identity for output files.
nlohmann::json ModelJson(const models::ReflectorModel& model);

std::string SoftwareVersion();

}  // namespace fastcal::app
