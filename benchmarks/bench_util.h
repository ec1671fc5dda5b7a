// Small helpers shared by the benchmark programs.
#pragma once

#include <linux/perf_event.h>
#include <sys/ioctl.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cstdint>
#include <cstring>
#include <fstream>
#include <string>

#include "util/process.h"

namespace fastcal::bench {

// The 1-minute load average (/proc/loadavg), or -1 if unreadable: printed by every
// benchmark, since these machines are shared.
inline double LoadAverage() {
  std::ifstream in("/proc/loadavg");
  double l = -1;
  in >> l;
  return in ? l : -1;
}

// A field of /proc/self/status in MB (e.g. "RssAnon", "RssFile", "VmHWM"), or -1.
inline double StatusMb(const char* field) {
  const double kb = util::ProcStatusField(field);
  return kb < 0 ? -1 : kb / 1024.0;
}

// This process's resident memory [MB] (VmRSS), or -1 if unreadable.
inline double RssMb() { return StatusMb("VmRSS"); }

// Counts the user-space instructions retired by this thread from construction to Read()
// (Linux perf events; unlike wall time, independent of the machine's load). Read()
// returns -1 where perf events are not available (a container without them, or
// perf_event_paranoid > 2).
class InstructionCounter {
 public:
  InstructionCounter() {
    perf_event_attr attr;
    std::memset(&attr, 0, sizeof(attr));
    attr.type = PERF_TYPE_HARDWARE;
    attr.size = sizeof(attr);
    attr.config = PERF_COUNT_HW_INSTRUCTIONS;
    attr.disabled = 1;
    attr.exclude_kernel = 1;
    attr.exclude_hv = 1;
    fd_ = static_cast<int>(syscall(SYS_perf_event_open, &attr, 0, -1, -1, 0));
    if (fd_ >= 0) {
      ioctl(fd_, PERF_EVENT_IOC_RESET, 0);
      ioctl(fd_, PERF_EVENT_IOC_ENABLE, 0);
    }
  }
  ~InstructionCounter() {
    if (fd_ >= 0) close(fd_);
  }
  InstructionCounter(const InstructionCounter&) = delete;
  InstructionCounter& operator=(const InstructionCounter&) = delete;
  double Read() const {
    if (fd_ < 0) return -1;
    std::uint64_t n = 0;
    if (::read(fd_, &n, sizeof(n)) != static_cast<ssize_t>(sizeof(n))) return -1;
    return static_cast<double>(n);
  }

 private:
  int fd_ = -1;
};

}  // namespace fastcal::bench
