// Running an external program (CalculiX, the plotting scripts) without a shell: the
// arguments are passed as they are, never joined into a command string.
#pragma once

#include <string>
#include <utility>
#include <vector>

namespace fastcal::util {

struct RunProgramOptions {
  // Working directory of the program ("" : the caller's).
  std::string working_directory;
  // Variables set (or replaced) in the program's environment; the rest is inherited.
  std::vector<std::pair<std::string, std::string>> environment;
  // Where the program's stdout and stderr go:
  //   kInherit  the caller's (the terminal);
  //   kCapture  RunProgramResult::output (both streams, interleaved);
  //   kFile     the file output_path (truncated; relative to the caller's directory).
  enum class Output { kInherit, kCapture, kFile };
  Output output = Output::kCapture;
  std::string output_path;
  // Seconds before the program (and its process group) is killed with SIGKILL; 0: no limit.
  double timeout_s = 0;
  bool Check(std::string* why) const;
};

struct RunProgramResult {
  bool started = false;    // false: the program could not be executed (see message)
  bool exited = false;     // it ended by exit(); exit_status is valid
  int exit_status = -1;    // its exit status (when exited)
  int signal = 0;          // the signal that ended it (when !exited and started)
  bool timed_out = false;  // killed after timeout_s
  double wall_time_s = 0;
  std::string output;   // with Output::kCapture
  std::string message;  // why it did not start, or how it ended if not by exit(0)
  bool ok() const { return started && exited && exit_status == 0; }
  std::string BriefReport() const;
};

// Runs argv[0] (searched in PATH when it has no '/') with argv[1..]. Never throws for
// a program that cannot start, fails or times out: the result says so. Throws
// std::invalid_argument for an empty argv or options that fail Check().
RunProgramResult RunProgram(const std::vector<std::string>& argv, const RunProgramOptions& options = {});

// The number of a field of /proc/PID/status (pid 0: this process), e.g. "VmRSS",
// "RssAnon", "VmHWM" (in kB, as the kernel writes them) or "Threads" (a count); -1 if
// the file or the field is not there (another system, an ended process).
double ProcStatusField(const char* field, int pid = 0);

}  // namespace fastcal::util
