#include "util/process.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <stdexcept>
#include <thread>

#include <fmt/format.h>

extern char** environ;

namespace fastcal::util {

bool RunProgramOptions::Check(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(timeout_s >= 0) || !std::isfinite(timeout_s)) return fail("timeout_s must be finite and >= 0 (0: no limit)");
  if (output == Output::kFile && output_path.empty()) return fail("output_path is empty (needed with Output::kFile)");
  for (const auto& [name, value] : environment)
    if (name.empty() || name.find('=') != std::string::npos) return fail(fmt::format("environment: '{}' is not a variable name", name));
  return true;
}

std::string RunProgramResult::BriefReport() const {
  if (!started) return "did not start: " + message;
  if (timed_out) return fmt::format("killed after the time limit ({:.3f} s)", wall_time_s);
  if (exited) return fmt::format("exit status {} ({:.3f} s)", exit_status, wall_time_s);
  return fmt::format("ended by signal {} ({:.3f} s)", signal, wall_time_s);
}

RunProgramResult RunProgram(const std::vector<std::string>& argv, const RunProgramOptions& o) {
  if (argv.empty() || argv[0].empty()) throw std::invalid_argument("RunProgram: empty argv (no program given)");
  std::string why;
  if (!o.Check(&why)) throw std::invalid_argument("RunProgramOptions: " + why);
  const auto t0 = std::chrono::steady_clock::now();
  RunProgramResult res;
  // Everything the child needs is made before fork (only async-signal-safe calls after it).
  std::vector<char*> args;
  for (const auto& s : argv) args.push_back(const_cast<char*>(s.c_str()));
  args.push_back(nullptr);
  std::vector<std::string> env_strings;
  for (char** e = environ; *e; ++e) {
    const std::string kv = *e;
    bool replaced = false;
    for (const auto& [name, value] : o.environment) replaced = replaced || kv.rfind(name + "=", 0) == 0;
    if (!replaced) env_strings.push_back(kv);
  }
  for (const auto& [name, value] : o.environment) env_strings.push_back(name + "=" + value);
  std::vector<char*> envp;
  for (auto& s : env_strings) envp.push_back(s.data());
  envp.push_back(nullptr);
  int out_fd = -1;
  if (o.output == RunProgramOptions::Output::kFile) {
    out_fd = open(o.output_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (out_fd < 0) {
      res.message = fmt::format("cannot write {}: {}", o.output_path, std::strerror(errno));
      return res;
    }
  }
  int out_pipe[2] = {-1, -1}, err_pipe[2] = {-1, -1};
  if (pipe2(err_pipe, O_CLOEXEC) != 0 || (o.output == RunProgramOptions::Output::kCapture && pipe2(out_pipe, O_CLOEXEC) != 0)) {
    res.message = fmt::format("cannot make a pipe: {}", std::strerror(errno));
    for (int fd : {out_fd, err_pipe[0], err_pipe[1], out_pipe[0], out_pipe[1]})
      if (fd >= 0) close(fd);
    return res;
  }
  if (o.output == RunProgramOptions::Output::kCapture) out_fd = out_pipe[1];
  const pid_t pid = fork();
  if (pid < 0) {
    res.message = fmt::format("cannot fork: {}", std::strerror(errno));
    for (int fd : {out_fd, err_pipe[0], err_pipe[1], out_pipe[0]})
      if (fd >= 0) close(fd);
    return res;
  }
  if (pid == 0) {
    // The child: its own process group when it may have to be killed with its children.
    if (o.timeout_s > 0) setpgid(0, 0);
    if (out_fd >= 0) {
      dup2(out_fd, STDOUT_FILENO);
      dup2(out_fd, STDERR_FILENO);
    }
    int err = 0, stage = 1;  // 0: chdir, 1: exec
    if (!o.working_directory.empty() && chdir(o.working_directory.c_str()) != 0) {
      err = errno;
      stage = 0;
    } else {
      execvpe(args[0], args.data(), envp.data());
      err = errno;
    }
    // Tell the parent why (the pipe is closed on a successful exec).
    int msg[2] = {stage, err};
    if (write(err_pipe[1], msg, sizeof msg) < 0) {
    }
    _exit(127);
  }
  close(err_pipe[1]);
  if (o.output == RunProgramOptions::Output::kCapture)
    close(out_pipe[1]);
  else if (out_fd >= 0)
    close(out_fd);
  // Did the exec succeed? (EOF on the error pipe: yes.)
  int msg[2] = {0, 0};
  ssize_t got;
  do got = read(err_pipe[0], msg, sizeof msg);
  while (got < 0 && errno == EINTR);
  close(err_pipe[0]);
  const bool exec_failed = got == static_cast<ssize_t>(sizeof msg);
  const auto deadline = t0 + std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(o.timeout_s));
  int read_fd = o.output == RunProgramOptions::Output::kCapture ? out_pipe[0] : -1;
  int status = 0;
  bool reaped = false;
  while (!reaped) {
    int wait_ms = 50;
    if (read_fd >= 0) {
      pollfd p{read_fd, POLLIN, 0};
      if (poll(&p, 1, wait_ms) > 0) {
        char buf[4096];
        const ssize_t n = read(read_fd, buf, sizeof buf);
        if (n > 0)
          res.output.append(buf, static_cast<size_t>(n));
        else if (n == 0 || (n < 0 && errno != EINTR && errno != EAGAIN)) {
          close(read_fd);
          read_fd = -1;
        }
      }
    } else {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    const pid_t w = waitpid(pid, &status, WNOHANG);
    if (w == pid)
      reaped = true;
    else if (w < 0 && errno != EINTR)
      break;
    if (!reaped && o.timeout_s > 0 && std::chrono::steady_clock::now() > deadline) {
      kill(-pid, SIGKILL);
      kill(pid, SIGKILL);
      res.timed_out = true;
      while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
      }
      reaped = true;
    }
  }
  // What is left in the pipe (a grandchild keeping it open is not waited for).
  if (read_fd >= 0) {
    fcntl(read_fd, F_SETFL, O_NONBLOCK);
    char buf[4096];
    ssize_t n;
    while ((n = read(read_fd, buf, sizeof buf)) > 0) res.output.append(buf, static_cast<size_t>(n));
    close(read_fd);
  }
  res.wall_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (exec_failed) {
    res.message = msg[0] == 0 ? fmt::format("cannot enter {}: {}", o.working_directory, std::strerror(msg[1]))
                              : fmt::format("cannot run {}: {}", argv[0], std::strerror(msg[1]));
    return res;
  }
  res.started = true;
  if (!reaped) {
    res.message = fmt::format("lost {} (waitpid: {})", argv[0], std::strerror(errno));
  } else if (res.timed_out) {
    res.message = fmt::format("{} was killed after {:g} s (the time limit)", argv[0], o.timeout_s);
  } else if (WIFEXITED(status)) {
    res.exited = true;
    res.exit_status = WEXITSTATUS(status);
    if (res.exit_status != 0) res.message = fmt::format("{} ended with exit status {}", argv[0], res.exit_status);
  } else if (WIFSIGNALED(status)) {
    res.signal = WTERMSIG(status);
    res.message = fmt::format("{} was ended by signal {} ({})", argv[0], res.signal, strsignal(res.signal));
  }
  return res;
}

double ProcStatusField(const char* field, int pid) {
  std::ifstream in(pid == 0 ? std::string("/proc/self/status") : fmt::format("/proc/{}/status", pid));
  const std::string key = std::string(field) + ":";
  std::string line;
  while (std::getline(in, line))
    if (line.rfind(key, 0) == 0) {
      try {
        return std::stod(line.substr(key.size()));
      } catch (const std::exception&) {
        return -1;
      }
    }
  return -1;
}

}  // namespace fastcal::util
