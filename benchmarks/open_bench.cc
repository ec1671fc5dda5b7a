// The open of a database, repeated in fresh processes: median wall time, CPU (user,
// system) and peak resident memory, and for this build's open the median of every stage
// of OpenSummary (header, tables and their parts, locator) and of the edge-model fit
// that the first edge-model query pays. Other programs (another build's `fastcal query`,
// say) run interleaved with it under the same conditions, round by round, the order
// alternating, so that the load of a shared machine falls on all of them alike.
//
// Usage:
//   open_bench --db PATH [--repeat N] [--pause-s S] [--threads K] [--compare NAME=COMMAND]...
//     --repeat N     rounds (default 5); every round runs each program once
//     --pause-s S    seconds of idle before each run (default 3): on a VM with free-page
//                    reporting (this one), memory freed by the previous run is handed back
//                    to the host within ~2 s and costs a host fault per page when touched
//                    again; with a pause every run starts as a controller would, from
//                    reclaimed memory; --pause-s 0 measures back-to-back runs
//     --threads K    worker threads of the open (default 0: all cores)
//     --no-map       this build's open with OpenOptions::map_file = false (the owned copy)
//     --with-copy    run that too, as one more interleaved program (mapped vs copy)
//     --compare NAME=COMMAND   a program run through /bin/sh (its whole process is timed);
//                    {db} in COMMAND is replaced by PATH; repeatable
// The figures of a run come from wait4 (wall from fork to exit, user and system CPU,
// maxrss) for every program alike; the stages from this build's own open (a child
// process of this program that prints them).
#include "benchmarks/bench_util.h"
#include "interp/interpolator.h"

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

using namespace fastcal;
using Clock = std::chrono::steady_clock;

namespace {

std::string CpuModel() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  return "?";
}

// The child: one open with its stages as key=value on one line, then the edge-model fit.
int RunChild(const std::string& db, int threads, bool map_file) {
  interp::OpenOptions o;
  o.threads = threads;
  o.map_file = map_file;
  interp::OpenSummary s;
  const double anon0 = bench::StatusMb("RssAnon"), file0 = bench::StatusMb("RssFile");
  rusage ru0{}, ru1{};
  getrusage(RUSAGE_SELF, &ru0);
  const auto t0 = Clock::now();
  const auto ip = interp::Interpolator::Open(db, o, &s);
  const double open_s = std::chrono::duration<double>(Clock::now() - t0).count();
  getrusage(RUSAGE_SELF, &ru1);
  const double rss_open = bench::RssMb(), tables_open = ip->table_bytes() / 1048576.0;
  // Load-independent: the fresh anonymous memory the open touched (RssAnon grown), the
  // file-backed pages it mapped (RssFile grown), and its page faults.
  const double anon_open = bench::StatusMb("RssAnon"), file_open = bench::StatusMb("RssFile");
  std::printf("memory mapped=%d rss_anon_mb=%.1f rss_file_mb=%.1f fresh_anon_touched_mb=%.1f file_pages_mapped_mb=%.1f "
              "minor_faults=%ld major_faults=%ld mapped_table_mb=%.1f\n",
              ip->stroke_table_mapped() ? 1 : 0, anon_open, file_open, anon_open - anon0, file_open - file0, ru1.ru_minflt - ru0.ru_minflt,
              ru1.ru_majflt - ru0.ru_majflt, ip->mapped_table_bytes() / 1048576.0);
  const auto t1 = Clock::now();
  ip->FitEdgeModelNow();
  const double fit_s = std::chrono::duration<double>(Clock::now() - t1).count();
  std::printf(
      "stages open_s=%.4f header_s=%.4f allocate_s=%.4f tables_s=%.4f read_sum_s=%.4f convert_sum_s=%.4f locator_spline_s=%.4f "
      "rss_after_open_mb=%.1f tables_mb=%.1f edge_fit_s=%.4f rss_after_edge_fit_mb=%.1f tables_with_edge_mb=%.1f "
      "rss_anon_mb=%.1f rss_file_mb=%.1f fresh_anon_touched_mb=%.1f file_pages_mapped_mb=%.1f minor_faults=%ld\n",
      open_s, s.header_s, s.allocate_s, s.tables_s, s.read_s, s.convert_s, s.finish_s, rss_open, tables_open, fit_s, bench::RssMb(),
      ip->table_bytes() / 1048576.0, anon_open, file_open, anon_open - anon0, file_open - file0, ru1.ru_minflt - ru0.ru_minflt);
  std::printf("report %s\n", s.BriefReport().c_str());
  return 0;
}

struct Run {
  double wall_s = 0, user_s = 0, sys_s = 0, maxrss_mb = 0;
  int status = -1;
  std::string out;
};

Run RunProcess(const std::vector<std::string>& argv) {
  int pipefd[2];
  if (pipe(pipefd) != 0) throw std::runtime_error("pipe failed");
  const auto t0 = Clock::now();
  const pid_t pid = fork();
  if (pid == 0) {
    dup2(pipefd[1], 1);
    close(pipefd[0]);
    close(pipefd[1]);
    std::vector<char*> a;
    for (const auto& s : argv) a.push_back(const_cast<char*>(s.c_str()));
    a.push_back(nullptr);
    execv(a[0], a.data());
    std::perror("execv");
    _exit(127);
  }
  close(pipefd[1]);
  Run r;
  char buf[4096];
  for (ssize_t n; (n = read(pipefd[0], buf, sizeof buf)) > 0;) r.out.append(buf, static_cast<size_t>(n));
  close(pipefd[0]);
  int status = 0;
  rusage ru{};
  wait4(pid, &status, 0, &ru);
  r.wall_s = std::chrono::duration<double>(Clock::now() - t0).count();
  r.user_s = ru.ru_utime.tv_sec + 1e-6 * ru.ru_utime.tv_usec;
  r.sys_s = ru.ru_stime.tv_sec + 1e-6 * ru.ru_stime.tv_usec;
  r.maxrss_mb = ru.ru_maxrss / 1024.0;
  r.status = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return r;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

std::string Series(const std::vector<double>& v, const char* fmt_one) {
  std::string s;
  for (double x : v) s += (s.empty() ? "" : ", ") + fmt::format(fmt::runtime(fmt_one), x);
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  std::string db;
  int repeat = 5, threads = 0;
  double pause_s = 3;
  bool child = false, no_map = false, with_copy = false;
  std::vector<std::pair<std::string, std::string>> compare;
  auto usage = [] {
    std::fprintf(stderr, "usage: open_bench --db PATH [--repeat N] [--pause-s S] [--threads K] [--no-map] [--with-copy] [--compare NAME=COMMAND]...\n");
    return 2;
  };
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool has = i + 1 < argc;
    if (a == "--db" && has)
      db = argv[++i];
    else if (a == "--repeat" && has)
      repeat = std::atoi(argv[++i]);
    else if (a == "--pause-s" && has)
      pause_s = std::atof(argv[++i]);
    else if (a == "--threads" && has)
      threads = std::atoi(argv[++i]);
    else if (a == "--child")
      child = true;
    else if (a == "--no-map")
      no_map = true;
    else if (a == "--with-copy")
      with_copy = true;
    else if (a == "--compare" && has) {
      const std::string c = argv[++i];
      const size_t eq = c.find('=');
      if (eq == std::string::npos || eq == 0) {
        std::fprintf(stderr, "open_bench: --compare expects NAME=COMMAND, got '%s'\n", c.c_str());
        return 2;
      }
      compare.emplace_back(c.substr(0, eq), c.substr(eq + 1));
    } else
      return usage();
  }
  if (db.empty() || repeat < 1 || threads < 0 || !(pause_s >= 0)) return usage();
  if (child) return RunChild(db, threads, !no_map);

  std::printf("open_bench: %s; CPU %s, %u hardware threads; load average %.2f; %d rounds, %.1f s pause before each run\n", db.c_str(),
              CpuModel().c_str(), std::thread::hardware_concurrency(), bench::LoadAverage(), repeat, pause_s);
  struct Variant {
    std::string name;
    std::vector<std::string> argv;
    std::vector<Run> runs;
    std::map<std::string, std::vector<double>> stages;
  };
  std::vector<Variant> variants;
  char self[4096];
  const ssize_t n = readlink("/proc/self/exe", self, sizeof self - 1);
  if (n <= 0) return 1;
  self[n] = 0;
  variants.push_back({no_map ? "this build, Open, copy (no map)" : "this build (Interpolator::Open)",
                      no_map ? std::vector<std::string>{self, "--child", "--no-map", "--db", db, "--threads", std::to_string(threads)}
                             : std::vector<std::string>{self, "--child", "--db", db, "--threads", std::to_string(threads)},
                      {},
                      {}});
  if (with_copy && !no_map)
    variants.push_back({"this build, Open, copy (no map)", {self, "--child", "--no-map", "--db", db, "--threads", std::to_string(threads)}, {}, {}});
  for (const auto& [name, cmd] : compare) {
    std::string c = cmd;
    for (size_t p; (p = c.find("{db}")) != std::string::npos;) c.replace(p, 4, db);
    variants.push_back({name, {"/bin/sh", "-c", "exec " + c + " > /dev/null"}, {}, {}});
  }
  for (int r = 0; r < repeat; ++r) {
    for (size_t k = 0; k < variants.size(); ++k) {
      Variant& v = variants[r % 2 ? variants.size() - 1 - k : k];  // the order alternates round by round
      if (pause_s > 0) std::this_thread::sleep_for(std::chrono::duration<double>(pause_s));
      const double load = bench::LoadAverage();
      Run run = RunProcess(v.argv);
      std::printf("round %d %-34s wall %6.2f s  user %5.2f s  sys %5.2f s  maxrss %6.0f MB  exit %d  (load %.2f)\n", r + 1, v.name.c_str(),
                  run.wall_s, run.user_s, run.sys_s, run.maxrss_mb, run.status, load);
      std::istringstream lines(run.out);
      for (std::string line; std::getline(lines, line);) {
        if (line.rfind("stages ", 0) == 0) {
          std::istringstream kv(line.substr(7));
          for (std::string item; kv >> item;)
            if (const size_t eq = item.find('='); eq != std::string::npos)
              v.stages[item.substr(0, eq)].push_back(std::atof(item.c_str() + eq + 1));
        } else if ((line.rfind("report ", 0) == 0 && r == 0)) {
          std::printf("  %s\n", line.c_str() + 7);
        } else if (line.rfind("memory ", 0) == 0) {
          std::printf("  %s\n", line.c_str());
        }
      }
      std::fflush(stdout);
      v.runs.push_back(std::move(run));
    }
  }
  std::printf("\nmedians over %d runs (load average now %.2f):\n", repeat, bench::LoadAverage());
  for (const Variant& v : variants) {
    std::vector<double> wall, user, sys, rss;
    int failed = 0;
    for (const Run& r : v.runs) {
      wall.push_back(r.wall_s), user.push_back(r.user_s), sys.push_back(r.sys_s), rss.push_back(r.maxrss_mb);
      failed += r.status != 0;
    }
    std::printf("%-34s wall %.2f s [%s]  user %.2f s  sys %.2f s  peak RSS %.0f MB%s\n", v.name.c_str(), Median(wall),
                Series(wall, "{:.2f}").c_str(), Median(user), Median(sys), Median(rss),
                failed ? fmt::format("  ({} runs FAILED)", failed).c_str() : "");
    for (const auto& [key, values] : v.stages)
      std::printf("    %-26s %.3f  [%s]\n", key.c_str(), Median(values), Series(values, "{:.3f}").c_str());
  }
  return 0;
}
