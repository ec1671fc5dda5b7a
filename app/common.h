// Shared pieces of the fastcal subcommands: model loading, atomic file output.
#pragma once

#include "database/database.h"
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

// Exit codes of the program, one table for every command (docs/formats.md "Exit codes").
// 0: done; 1: an error (the message on standard error); 2: done, but a speed or stroke
// limit is exceeded (track, slew); 3: done, but a query (or a step of a track or slew)
// was refused (outside the cap or the layout, temperature out of range, failed entries,
// --refuse-unsafe); 64: the command line is wrong (an unknown flag, a missing or
// malformed value: CLI11's errors; sysexits' EX_USAGE).
constexpr int kExitOk = 0, kExitError = 1, kExitLimits = 2, kExitRefused = 3, kExitUsage = 64;

// Ends a command whose outputs are written with a non-zero exit code: logs `message` as
// an error, then throws CLI::RuntimeError(code) (which main returns as the exit code).
[[noreturn]] void ExitWith(int code, const std::string& message);

// Adds --model to a subcommand (default: the bundled FAST model).
void AddModelOption(CLI::App* cmd, std::string* model_path);

// Adds --db FILE, the database a command reads (the one spelling of every command), and
// unless `required` is false makes it required. `positional_alias`: the old positional
// spelling (`fastcal info FILE`) is still accepted, hidden from the help.
void AddDatabaseOption(CLI::App* cmd, std::string* db, const std::string& description, bool required = true, bool positional_alias = false);

// Adds --threads N: worker threads of the command's parallel work, 0 (the default of every
// command): all cores.
void AddThreadsOption(CLI::App* cmd, int* threads, const std::string& what);
// The number of threads --threads N means: N, or for 0 the machine's cores (at least 1).
int ResolveThreads(int threads);

// Loads the model with a log line and its form-finding summary.
models::ReflectorModel LoadModel(const std::string& path, bool fixed_ear_plates = false);

// A CLI11 check for an unsigned integer option (a seed): refuses a negative value, which
// CLI11 would otherwise wrap to 2^64 - k.
CLI::Validator NonNegativeInteger();

// Checks that a number from the command line is finite; throws naming the option.
double RequireFinite(const std::string& option, double value);

// The model's identity for output files.
nlohmann::json ModelJson(const models::ReflectorModel& model);

// A database's identity for output files (docs/formats.md): path, model_name,
// model_sha256, layout_sha256, software_version, created_utc, finished_utc, shard.
nlohmann::json DatabaseIdentityJson(const std::string& path, const database::DatabaseHeader& header);

std::string SoftwareVersion();

// The head every JSON report of a command starts with (docs/formats.md): {"format":
// format, "format_version": 1, "software": SoftwareVersion()}. Merged into a report
// that starts from another object with json::update.
nlohmann::json ReportHeader(const std::string& format);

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
