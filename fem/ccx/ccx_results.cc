#include "fem/ccx/ccx_results.h"

#include "util/process.h"

#include <cctype>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::ccx {

using fem::AnchorOfEnd;
using fem::Cable;
using fem::IsAnchorEnd;

namespace {

bool StartsWith(const std::string& s, size_t from, const char* prefix) { return s.compare(from, std::string(prefix).size(), prefix) == 0; }

}  // namespace

CcxDisplacements ReadCcxDisplacements(const std::string& path, int expected_nodes) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(fmt::format("{}: cannot open the ccx results file", path));
  CcxDisplacements last, cur;
  bool in_table = false;
  std::string line;
  int line_no = 0;
  auto finish = [&]() {
    if (in_table) last = cur;
    in_table = false;
  };
  while (std::getline(in, line)) {
    ++line_no;
    const size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos) continue;  // blank lines separate the header from the rows
    if (StartsWith(line, first, "displacements (vx,vy,vz)")) {
      finish();
      cur = CcxDisplacements{};
      cur.num_tables = last.num_tables + 1;
      const size_t t = line.find("time");
      if (t == std::string::npos || std::sscanf(line.c_str() + t + 4, "%lf", &cur.time) != 1)
        throw std::runtime_error(fmt::format("{}:{}: displacement table header without a time: '{}'", path, line_no, line));
      in_table = true;
      continue;
    }
    if (!in_table) continue;
    if (std::isalpha(static_cast<unsigned char>(line[first]))) {  // the next table (stresses, ...)
      finish();
      continue;
    }
    long node = 0;
    double u[3];
    char extra = 0;
    const int got = std::sscanf(line.c_str(), "%ld %lf %lf %lf %c", &node, &u[0], &u[1], &u[2], &extra);
    if (got != 4 || node < 1) throw std::runtime_error(fmt::format("{}:{}: garbled displacement row: '{}'", path, line_no, line));
    if (static_cast<size_t>(node) > cur.u_m.size()) {
      cur.u_m.resize(node, Vec3::Zero());
      cur.present.resize(node, false);
    }
    if (cur.present[node - 1]) throw std::runtime_error(fmt::format("{}:{}: node {} listed twice in one table", path, line_no, node));
    cur.u_m[node - 1] = Vec3(u[0], u[1], u[2]);
    cur.present[node - 1] = true;
  }
  finish();
  if (last.num_tables == 0) throw std::runtime_error(fmt::format("{}: no displacement table (*NODE PRINT, U) in the file", path));
  if (expected_nodes > 0) {
    if (static_cast<int>(last.u_m.size()) < expected_nodes) {
      last.u_m.resize(expected_nodes, Vec3::Zero());
      last.present.resize(expected_nodes, false);
    }
    for (int k = 0; k < expected_nodes; ++k)
      if (!last.present[k])
        throw std::runtime_error(fmt::format("{}: the last displacement table (time {}) lacks node {}", path, last.time, k + 1));
  }
  return last;
}

State StateFromCcx(const Structure& s, const CcxDisplacements& d) {
  const int nn = static_cast<int>(s.nodes.size());
  if (static_cast<int>(d.u_m.size()) < nn)
    throw std::invalid_argument(fmt::format("ccx displacements: {} nodes for a structure of {}", d.u_m.size(), nn));
  State st;
  st.u = Eigen::VectorXd::Zero(s.num_free_dofs());
  for (int i = 0; i < nn; ++i)
    for (int k = 0; k < 3; ++k)
      if (const int dof = s.Dof(i, k); dof >= 0) st.u[dof] = d.u_m[i][k];
  return st;
}

bool CcxRunOptions::Check(std::string* why) const {
  if (ccx_path.empty()) {
    if (why) *why = "ccx_path is empty";
    return false;
  }
  if (directory.empty() || job.empty()) {
    if (why) *why = "directory and job must be given";
    return false;
  }
  if (threads < 1) {
    if (why) *why = "threads must be >= 1";
    return false;
  }
  return true;
}

std::string CcxRunSummary::BriefReport() const {
  return fmt::format("ccx {}: exit status {}, {:.3f} s wall{}{}", ok ? "ok" : "FAILED", exit_status, wall_time_s,
                     message.empty() ? "" : ", ", message);
}

CcxRunSummary RunCcx(const CcxRunOptions& o) {
  CcxRunSummary sum;
  std::string why;
  if (!o.Check(&why)) {
    sum.message = "CcxRunOptions: " + why;
    return sum;
  }
  const std::string base = o.directory + "/" + o.job;
  sum.log_path = base + ".log";
  sum.dat_path = base + ".dat";
  std::remove(sum.dat_path.c_str());
  if (!std::ifstream(base + ".inp")) {
    sum.message = "no deck " + base + ".inp";
    return sum;
  }
  util::RunProgramOptions ro;
  ro.working_directory = o.directory;
  ro.environment = {{"OMP_NUM_THREADS", std::to_string(o.threads)}};
  ro.output = util::RunProgramOptions::Output::kFile;
  ro.output_path = sum.log_path;
  const util::RunProgramResult run = util::RunProgram({o.ccx_path, "-i", o.job}, ro);
  sum.wall_time_s = run.wall_time_s;
  if (!run.started) {
    sum.message = fmt::format("'{}' could not be run: {}", o.ccx_path, run.message);
    return sum;
  }
  if (!run.exited) {
    sum.message = run.message;
    return sum;
  }
  sum.exit_status = run.exit_status;
  std::stringstream log;
  log << std::ifstream(sum.log_path).rdbuf();
  const std::string text = log.str();
  if (sum.exit_status != 0) {
    sum.message = "see " + sum.log_path;
  } else if (text.find("*ERROR") != std::string::npos) {
    sum.message = "*ERROR in " + sum.log_path;
  } else if (text.find("Job finished") == std::string::npos) {
    sum.message = "no 'Job finished' in " + sum.log_path;
  } else if (!std::ifstream(sum.dat_path)) {
    sum.message = "no results file " + sum.dat_path;
  } else {
    sum.ok = true;
  }
  return sum;
}

}  // namespace fastcal::ccx
