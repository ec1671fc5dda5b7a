#include "util/process.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <vector>

#include <unistd.h>

namespace fastcal::util {
namespace {

TEST(UtilProcess, ReportsTheExitStatus) {
  const RunProgramResult r0 = RunProgram({"/bin/sh", "-c", "exit 0"});
  EXPECT_TRUE(r0.ok()) << r0.BriefReport();
  const RunProgramResult r3 = RunProgram({"/bin/sh", "-c", "exit 3"});
  EXPECT_TRUE(r3.started);
  EXPECT_TRUE(r3.exited);
  EXPECT_EQ(r3.exit_status, 3);
  EXPECT_FALSE(r3.ok());
  EXPECT_NE(r3.message.find("exit status 3"), std::string::npos) << r3.message;
}

TEST(UtilProcess, CapturesStdoutAndStderrAndPassesArgumentsAsTheyAre) {
  // An argument with spaces, quotes and a semicolon reaches the program as one argument.
  const std::string tricky = "a b'c\"; echo injected";
  const RunProgramResult r = RunProgram({"/bin/sh", "-c", "printf '%s|' \"$1\"; echo err >&2", "sh", tricky});
  ASSERT_TRUE(r.ok()) << r.BriefReport();
  EXPECT_EQ(r.output, tricky + "|err\n");
}

TEST(UtilProcess, SearchesPathAndSetsEnvironmentAndDirectory) {
  RunProgramOptions o;
  o.environment = {{"FASTCAL_TEST_VALUE", "42"}, {"OMP_NUM_THREADS", "7"}};
  o.working_directory = "/";
  const RunProgramResult r = RunProgram({"sh", "-c", "echo $FASTCAL_TEST_VALUE $OMP_NUM_THREADS $(pwd)"}, o);
  ASSERT_TRUE(r.ok()) << r.BriefReport();
  EXPECT_EQ(r.output, "42 7 /\n");
}

TEST(UtilProcess, AMissingProgramDoesNotStart) {
  const RunProgramResult r = RunProgram({"/nonexistent/fastcal-no-such-program", "x"});
  EXPECT_FALSE(r.started);
  EXPECT_FALSE(r.ok());
  EXPECT_NE(r.message.find("cannot run /nonexistent/fastcal-no-such-program"), std::string::npos) << r.message;
  EXPECT_NE(r.message.find("No such file"), std::string::npos) << r.message;
  const RunProgramResult p = RunProgram({"fastcal-no-such-program-in-path"});
  EXPECT_FALSE(p.started) << p.BriefReport();
  RunProgramOptions o;
  o.working_directory = "/nonexistent/dir";
  const RunProgramResult d = RunProgram({"/bin/true"}, o);
  EXPECT_FALSE(d.started);
  EXPECT_NE(d.message.find("cannot enter /nonexistent/dir"), std::string::npos) << d.message;
}

TEST(UtilProcess, ATimeoutKillsTheProgramAndItsChildren) {
  RunProgramOptions o;
  o.timeout_s = 0.3;
  const auto t0 = std::chrono::steady_clock::now();
  // The shell's child (sleep) holds the output pipe; it must die with the group.
  const RunProgramResult r = RunProgram({"/bin/sh", "-c", "echo started; sleep 30; echo never"}, o);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_TRUE(r.started);
  EXPECT_TRUE(r.timed_out);
  EXPECT_FALSE(r.ok());
  EXPECT_EQ(r.output, "started\n");
  EXPECT_LT(s, 5.0);
  EXPECT_GE(s, 0.3);
  // A quick program is not affected by the limit.
  EXPECT_TRUE(RunProgram({"/bin/true"}, o).ok());
}

TEST(UtilProcess, WritesTheOutputToAFile) {
  const std::string path = (std::filesystem::temp_directory_path() / "fastcal_util_process_test.log").string();
  RunProgramOptions o;
  o.output = RunProgramOptions::Output::kFile;
  o.output_path = path;
  ASSERT_TRUE(RunProgram({"/bin/sh", "-c", "echo out; echo err >&2"}, o).ok());
  std::stringstream text;
  text << std::ifstream(path).rdbuf();
  EXPECT_EQ(text.str(), "out\nerr\n");
  std::remove(path.c_str());
}

TEST(UtilProcess, RefusesBadArguments) {
  EXPECT_THROW(RunProgram({}), std::invalid_argument);
  RunProgramOptions o;
  o.timeout_s = -1;
  EXPECT_THROW(RunProgram({"/bin/true"}, o), std::invalid_argument);
  o.timeout_s = 0;
  o.output = RunProgramOptions::Output::kFile;
  EXPECT_THROW(RunProgram({"/bin/true"}, o), std::invalid_argument);
}

TEST(UtilProcess, ReadsFieldsOfProcStatus) {
  // This process: at least the test's own thread; resident memory grows when 64 MB are
  // touched (the kernel's own accounting, so the figure can only be checked loosely).
  EXPECT_GE(ProcStatusField("Threads"), 1);
  const double before_kb = ProcStatusField("VmRSS");
  ASSERT_GT(before_kb, 0);
  std::vector<char> block(64 << 20, 1);
  const double after_kb = ProcStatusField("VmRSS");
  EXPECT_GT(after_kb, before_kb + 32 * 1024) << "64 MB touched: " << before_kb << " kB -> " << after_kb << " kB";
  EXPECT_EQ(block[block.size() / 2], 1);
  // Another process by pid, a field that does not exist, a process that does not exist.
  EXPECT_GT(ProcStatusField("VmRSS", static_cast<int>(::getppid())), 0);
  EXPECT_EQ(ProcStatusField("NoSuchField"), -1);
  EXPECT_EQ(ProcStatusField("VmRSS", 1 << 30), -1);
  // A field whose value is not a number.
  EXPECT_EQ(ProcStatusField("Name"), -1);
}

}  // namespace
}  // namespace fastcal::util
