// Shared pieces of the fastcal subcommands: model loading, atomic file output.
#pragma once

#include "models/reflector_model.h"
#include "util/file.h"
#include "util/parse.h"
#include "util/process.h"

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace fastcal::app {

using util::ParseDoubleList;
using util::WriteFileAtomically;

// Adds --model to a subcommand (default: the bundled FAST model).
void AddModelOption(CLI::App* cmd, std::string* model_path);

// Loads the model with a log line and its form-finding summary.
models::ReflectorModel LoadModel(const std::string& path, bool fixed_ear_plates = false);

// A CLI11 check for an unsigned integer option (a seed): refuses a negative value, which
// CLI11 would otherwise wrap to 2^64 - k.
CLI::Validator NonNegativeInteger();

// Checks that a number from the command line is finite; throws naming the option.
double RequireFinite(const std::string& option, double value);

// The model's identity for output files.
nlohmann::json ModelJson(const models::ReflectorModel& model);

std::string SoftwareVersion();

// What an output file of a command looks like: an existing file at the output path that
// does not look like one (first line not starting with csv_header, or a JSON text
// without json_marker) is "foreign".
struct OutputKind {
  std::vector<std::string> csv_headers;  // accepted first lines (prefixes)
  std::string json_marker;               // a substring of the JSON text (e.g. "\"format\": \"fastcal-")
};

// Refuses to write `path` (the value of option `flag`), throwing std::runtime_error naming
// the flag: if it is one of `inputs` (the same file, by path equivalence: never, even with
// --overwrite), a directory, or an existing file that is not an output of this kind
// unless `overwrite` (--overwrite).
void CheckOutputPath(const std::string& flag, const std::string& path, const std::vector<std::string>& inputs, const OutputKind& kind,
                     bool overwrite);

}  // namespace fastcal::app
