#include "calib/build.h"

#include "calib/chain_predictor.h"
#include "calib/database_header.h"
#include "calib/target_surface.h"
#include "database/journal.h"
#include "database/temperature_list.h"
#include "util/file.h"
#include "util/utc_time.h"

#include <omp.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <sstream>
#include <stdexcept>
#include <thread>

#include <fmt/format.h>

// OpenBLAS (Debian's libblas alternative) threads change CHOLMOD's round-off: the
// build pins them to 1 so that the table does not depend on them. Weak: absent with
// another BLAS.
extern "C" void openblas_set_num_threads(int) __attribute__((weak));

namespace fastcal::calib {

namespace fs = std::filesystem;

bool BuildOptions::Check(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (out_path.empty()) return fail("out_path is empty");
  if (threads < 0) return fail(fmt::format("threads must be >= 0 (0: the OpenMP default), got {}", threads));
  if (shard_count < 1 || shard_index < 0 || shard_index >= shard_count)
    return fail(fmt::format("shard {}/{} (shard_index {}, shard_count {}) is not k/N with 1 <= k <= N", shard_index + 1, shard_count,
                            shard_index, shard_count));
  if (!(std::isfinite(snapshot_interval_s) && snapshot_interval_s > 0))
    return fail(fmt::format("snapshot_interval_s must be finite and > 0, got {}", snapshot_interval_s));
  std::string w;
  if (!calibration.Check(&w)) return fail("calibration: " + w);
  if (!retry.Check(&w)) return fail("retry: " + w);
  if (!write.Check(&w)) return fail("write: " + w);
  return true;
}

namespace {

std::string Exact(double v) { return fmt::format("{:.17g}", v); }
std::string Flag(bool b) { return b ? "true" : "false"; }

const char* OrderingName(linalg::SparseCholeskyOptions::Ordering o) {
  switch (o) {
    case linalg::SparseCholeskyOptions::Ordering::kAuto:
      return "auto";
    case linalg::SparseCholeskyOptions::Ordering::kAmd:
      return "amd";
    case linalg::SparseCholeskyOptions::Ordering::kMetis:
      return "metis";
    case linalg::SparseCholeskyOptions::Ordering::kNesdis:
      return "nesdis";
  }
  return "?";
}

// Every field of CalibrationOptions: each changes the strokes, a status or a stored
// report field (the verification solver's options change verification_m). A field added
// to CalibrationOptions must be added here (tests/calib_build_identity_test.cc checks
// the struct's size to catch one that is not).
void CalibrationFields(const std::string& prefix, const CalibrationOptions& o, std::vector<std::pair<std::string, std::string>>* f) {
  auto add = [&](const std::string& k, const std::string& v) { f->emplace_back(prefix + k, v); };
  add("shape_tolerance_m", Exact(o.shape_tolerance_m));
  add("force_tolerance_n", Exact(o.force_tolerance_n));
  add("step_tolerance_m", Exact(o.step_tolerance_m));
  add("max_newton_iterations", std::to_string(o.max_newton_iterations));
  add("max_active_set_rounds", std::to_string(o.max_active_set_rounds));
  add("max_status_changes", std::to_string(o.max_status_changes));
  add("shape_weight_n_per_m", Exact(o.shape_weight_n_per_m));
  add("max_stroke_step_m", Exact(o.max_stroke_step_m));
  add("cold_start_step", Exact(o.cold_start_step));
  add("max_continuation_halvings", std::to_string(o.max_continuation_halvings));
  add("limit_tolerance_n", Exact(o.limit_tolerance_n));
  add("verify", Flag(o.verify));
  add("reuse_factorization", Flag(o.reuse_factorization));
  add("keep_factorization_between_calls", Flag(o.keep_factorization_between_calls));
  add("reduced_preconditioner", Flag(o.reduced_preconditioner));
  add("max_krylov_iterations", std::to_string(o.max_krylov_iterations));
  add("krylov_refactor_iterations", std::to_string(o.krylov_refactor_iterations));
  add("max_krylov_forcing", Exact(o.max_krylov_forcing));
  add("geometric_predictor", Flag(o.geometric_predictor));
  add("max_stalled_iterations", std::to_string(o.max_stalled_iterations));
  add("aperture_from_current_direction", Flag(o.aperture_from_current_direction));
  const fem::EquilibriumOptions& v = o.verification;
  add("verification.force_tolerance_n", Exact(v.force_tolerance_n));
  add("verification.step_tolerance_m", Exact(v.step_tolerance_m));
  add("verification.max_iterations", std::to_string(v.max_iterations));
  add("verification.min_iterations", std::to_string(v.min_iterations));
  add("verification.max_step_halvings", std::to_string(v.max_step_halvings));
  add("verification.max_line_search_steps", std::to_string(v.max_line_search_steps));
  add("verification.reuse_factorization", Flag(v.reuse_factorization));
  add("verification.max_cg_iterations", std::to_string(v.max_cg_iterations));
  add("verification.cg_relative_tolerance", Exact(v.cg_relative_tolerance));
  add("verification.cg_loosest_relative_tolerance", Exact(v.cg_loosest_relative_tolerance));
  add("verification.modify_factor", Flag(v.modify_factor));
  add("verification.max_factor_modifications", std::to_string(v.max_factor_modifications));
  add("verification.linear_predictor", Flag(v.linear_predictor));
  add("verification.predictor_step", Exact(v.predictor_step));
  add("verification.cholesky.ordering", OrderingName(v.cholesky.ordering));
  add("verification.cholesky.supernodal", Flag(v.cholesky.supernodal));
  // serial changes CHOLMOD's threading, which may change its round-off: kept, to be safe.
  add("verification.cholesky.serial", Flag(v.cholesky.serial));
}

// The cold build's starts: an apex's first entry from its parent's first, the second
// from the first, the others from the polynomial through the apex's last (up to
// kChainPredictorEntries) entries, extrapolated in temperature (calib/chain_predictor.h).
constexpr size_t kChainPredictorEntries = 3;
constexpr const char* kBuildOrder =
    "breadth-first tree from the zenith point; chains over increasing temperature; each entry from the apex's last three entries "
    "extrapolated in temperature";
// A warm-started build's order: the same chains; from an apex's third entry on, each
// entry starts from the apex's last (up to three) new entries extrapolated in temperature
// plus the old chain's extrapolation error there; the first two from the chain
// neighbour's new solution plus the old database's change between the two entries; the
// neighbour of a chain's first entry is its parent's first entry with the state that
// calibration converged to (no forward solve; the state is kept in the journal).
constexpr const char* kWarmBuildOrder =
    "breadth-first tree from the zenith point; chains over increasing temperature; warm start: from the third entry the apex's "
    "last three new entries extrapolated in temperature plus the old chain's extrapolation error, else the neighbour's new entry "
    "plus the old database's change along the chain; a chain's first entry from its parent's first entry with the state its "
    "calibration converged to (kept in the journal), the verification solver reset without a factor";

}  // namespace

std::string CalibrationOptionsText(const CalibrationOptions& o) {
  std::vector<std::pair<std::string, std::string>> f;
  CalibrationFields("", o, &f);
  std::string out;
  for (const auto& [k, v] : f) out += (out.empty() ? "" : " ") + k + "=" + v;
  return out;
}

std::vector<std::pair<std::string, std::string>> BuildIdentityFields(const std::string& model_sha256, const std::string& layout_sha256,
                                                                     const BuildOptions& o, const std::string& warm_start_sha256) {
  if (o.warm_start_path.empty() != warm_start_sha256.empty())
    throw std::invalid_argument(fmt::format("build identity: warm_start_path '{}' needs its file's sha256 (and only then), got '{}'",
                                            o.warm_start_path, warm_start_sha256));
  std::vector<std::pair<std::string, std::string>> f;
  f.emplace_back("model", model_sha256);
  f.emplace_back("layout", layout_sha256);
  f.emplace_back("shard", fmt::format("{}/{}", o.shard_index + 1, o.shard_count));
  f.emplace_back("order", o.warm_start_path.empty() ? kBuildOrder : kWarmBuildOrder);
  f.emplace_back("software_version", o.software_version);
  // Not in the identity: threads (the table is the same for any count), out_path,
  // resume, overwrite, snapshot_interval_s (where, how and when, not what), and `write`:
  // the database is written whole from the journal's records with this run's write
  // options, so a resumed build with another stroke-table filter gives exactly the file an
  // uninterrupted build with that filter gives (docs/database.md, "Stroke table").
  CalibrationFields("calibration.", o.calibration, &f);
  CalibrationFields("retry.", o.retry, &f);
  if (!o.warm_start_path.empty()) f.emplace_back("warm_start", warm_start_sha256);
  return f;
}

std::string BuildIdentity(const std::string& model_sha256, const std::string& layout_sha256, const BuildOptions& o,
                          const std::string& warm_start_sha256) {
  std::string out;
  for (const auto& [k, v] : BuildIdentityFields(model_sha256, layout_sha256, o, warm_start_sha256)) {
    // A newline in a value (a software version) would split the line: escaped.
    std::string value;
    for (char c : v) value += c == '\n' ? std::string("\\n") : std::string(1, c);
    out += k + "=" + value + "\n";
  }
  return out;
}

std::string BuildSummary::BriefReport() const {
  // "complete" as `fastcal info` says it: every entry has a result (converged or failed).
  return fmt::format("build: complete, {} ({}): {} entries in this shard, {} computed, {} resumed, {} failed, {:.1f} s",
                     ok ? "every entry converged" : fmt::format("{} entries FAILED", entries_failed), message, entries_total, entries_done,
                     entries_resumed, entries_failed, time_s);
}

std::string BuildTimes::BriefReport() const {
  return fmt::format(
      "times: reading the old database {:.1f} s, journal open {:.1f} s, chains {:.1f} s (journal appends {:.1f} s, {:.0f} MB), "
      "{} snapshots {:.1f} s, final write {:.1f} s",
      read_old_s, journal_open_s, chains_s, journal_append_s, journal_bytes / 1e6, snapshots, snapshot_s, final_write_s);
}

void BuildWork::Add(const BuildWork& w) {
  entries += w.entries, retries += w.retries, newton_iterations += w.newton_iterations, active_set_rounds += w.active_set_rounds;
  krylov_iterations += w.krylov_iterations, factorizations += w.factorizations, lu_factorizations += w.lu_factorizations;
  verification_iterations += w.verification_iterations, verification_factorizations += w.verification_factorizations;
  chain_starts += w.chain_starts, chain_starts_kept += w.chain_starts_kept, chain_start_iterations += w.chain_start_iterations;
  chain_start_factorizations += w.chain_start_factorizations;
  calibration_cpu_s += w.calibration_cpu_s, verification_s += w.verification_s, prediction_cpu_s += w.prediction_cpu_s;
  chain_start_cpu_s += w.chain_start_cpu_s;
}

std::string BuildWork::BriefReport() const {
  const double n = entries > 0 ? static_cast<double>(entries) : 1.0;
  return fmt::format(
      "work: {} entries ({} retried); per entry: Newton {:.3f}, active-set rounds {:.3f}, Krylov {:.2f}, factorisations {:.3f} "
      "(LU {:.3f}), verification Newton {:.3f} / factorisations {:.3f}; chain starts {} (forward-solve Newton {}, factorisations {}), "
      "from a kept state {}; "
      "thread CPU: calibration {:.1f} s ({:.2f} ms per entry; verification wall {:.1f} s), starts {:.2f} s, chain-start forward "
      "solves {:.1f} s",
      entries, retries, newton_iterations / n, active_set_rounds / n, krylov_iterations / n, factorizations / n, lu_factorizations / n,
      verification_iterations / n, verification_factorizations / n, chain_starts, chain_start_iterations, chain_start_factorizations,
      chain_starts_kept, calibration_cpu_s, 1e3 * calibration_cpu_s / n, verification_s, prediction_cpu_s, chain_start_cpu_s);
}

void LayoutTree(const mesh::Layout& layout, std::vector<int>* parent, std::vector<int>* depth) {
  const int np = static_cast<int>(layout.points.size());
  std::vector<std::set<int>> adj(np);
  auto link = [&adj](int a, int b) {
    adj[a].insert(b);
    adj[b].insert(a);
  };
  for (const auto& t : layout.triangles) {
    const int v[3] = {t[0], t[1], t[2]}, m[3] = {t[3], t[4], t[5]};
    for (int k = 0; k < 3; ++k) {
      link(v[k], m[k]);
      link(m[k], v[(k + 1) % 3]);
      link(m[k], m[(k + 1) % 3]);
    }
  }
  parent->assign(np, -2);
  depth->assign(np, -1);
  // Roots: the point of least zenith, then any point not reached (disconnected).
  std::vector<int> order(np);
  for (int p = 0; p < np; ++p) order[p] = p;
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return layout.points[a].zenith_deg < layout.points[b].zenith_deg; });
  for (int root : order) {
    if ((*depth)[root] >= 0) continue;
    std::deque<int> q{root};
    (*parent)[root] = -1;
    (*depth)[root] = 0;
    while (!q.empty()) {
      const int a = q.front();
      q.pop_front();
      for (int b : adj[a])
        if ((*depth)[b] < 0) {
          (*depth)[b] = (*depth)[a] + 1;
          (*parent)[b] = a;
          q.push_back(b);
        }
    }
  }
}

std::vector<int> ShardPoints(const mesh::Layout& layout, int shard_index, int shard_count) {
  std::vector<int> parent, depth;
  LayoutTree(layout, &parent, &depth);
  const int np = static_cast<int>(parent.size());
  std::vector<int> out;
  if (shard_count == 1) {
    for (int p = 0; p < np; ++p) out.push_back(p);
    return out;
  }
  // Subtrees rooted at depth 2 (or at a root of a disconnected part).
  std::vector<int> top(np, -1);
  for (int p = 0; p < np; ++p) {
    if (depth[p] <= 1) continue;
    int a = p;
    while (depth[a] > 2) a = parent[a];
    top[p] = a;
  }
  std::map<int, int> size;
  for (int p = 0; p < np; ++p)
    if (top[p] >= 0) size[top[p]]++;
  std::vector<std::pair<int, int>> subtrees(size.begin(), size.end());
  std::stable_sort(subtrees.begin(), subtrees.end(), [](const auto& a, const auto& b) { return a.second > b.second; });
  std::vector<int> load(shard_count, 0), owner(np, -1);
  for (const auto& [root, n] : subtrees) {
    const int s = static_cast<int>(std::min_element(load.begin(), load.end()) - load.begin());
    load[s] += n;
    owner[root] = s;
  }
  for (int p = 0; p < np; ++p)
    if (depth[p] <= 1 || owner[top[p]] == shard_index) out.push_back(p);
  return out;
}

namespace {

database::EntryRecord ToRecord(int t, int p, const CalibrationResult& r, int attempts, int num_actuators) {
  database::EntryRecord e;
  e.t_index = t;
  e.p_index = p;
  const CalibrationReport& rep = r.report;
  e.status = rep.converged ? database::EntryStatus::kConverged : database::EntryStatus::kFailed;
  e.strokes_m.assign(num_actuators, std::numeric_limits<double>::quiet_NaN());
  e.actuator_status.assign(num_actuators, 0);
  if (rep.converged)
    for (int a = 0; a < num_actuators; ++a) {
      e.strokes_m[a] = r.strokes_m[a];
      e.actuator_status[a] = static_cast<std::int8_t>(r.status[a]);
    }
  e.iterations = rep.iterations;
  e.attempts = attempts;
  e.released_count = static_cast<std::int32_t>(rep.released.size());
  e.safe = rep.safe ? 1 : 0;
  e.shape_rms_m = rep.shape_rms_m;
  e.shape_rms_tracking_m = rep.shape_rms_tracking_m;
  e.max_shape_error_m = rep.max_shape_error_m;
  e.equilibrium_residual_n = rep.equilibrium_residual_n;
  e.min_down_tension_n = rep.min_down_tension_n;
  e.max_down_tension_n = rep.max_down_tension_n;
  e.min_main_stress_pa = rep.min_main_stress_pa;
  e.max_main_stress_pa = rep.max_main_stress_pa;
  e.min_stroke_m = rep.min_stroke_m;
  e.max_stroke_m = rep.max_stroke_m;
  e.verification_m = rep.verification_max_diff_m;
  e.message = rep.converged ? "" : rep.message;
  return e;
}

// This thread's CPU time [s].
double ThreadCpuS() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

// The part of a chain's start read back from a table entry (StartFromStored,
// StartFromKept): its axis, temperature, strokes and actuator statuses; no stress-held
// cables (a stress-held node starts tracking: the active set finds its cable again).
void StartOfEntry(const models::ReflectorModel& model, const Vec3& axis, double temperature_c, const double* strokes_m,
                  const std::int8_t* status, CalibrationResult* start) {
  const int na = model.num_nodes();
  start->axis = axis;
  start->temperature_c = temperature_c;
  start->strokes_m = Eigen::Map<const Eigen::VectorXd>(strokes_m, na);
  start->status.resize(na);
  for (int a = 0; a < na; ++a) start->status[a] = static_cast<NodeStatus>(status[a]);
  start->stress_cable.clear();
  start->stress_follows.clear();
}

// A solved start read back from a table (a database entry: strokes and actuator
// statuses, no state): the state of `model` at those strokes by a forward solve from
// the base state. False if that solve does not converge.
// The forward solve is the calibrator's own when `cal` is given (just reset: the same on
// any thread), else a fresh solver's (mid-chain, where the calibrator's kept factor
// must not change). Counts the solve in `work`.
bool StartFromStored(const models::ReflectorModel& model, VirtualCalibrator* cal, const Vec3& axis, double temperature_c,
                     const double* strokes_m, const std::int8_t* status, CalibrationResult* start, BuildWork* work) {
  const double c0 = ThreadCpuS();
  StartOfEntry(model, axis, temperature_c, strokes_m, status, start);
  fem::EquilibriumSummary fs;
  if (cal) {
    fs = cal->ForwardSolve(start->strokes_m, temperature_c, &start->state);
  } else {
    fem::EquilibriumSolver fwd(model.structure());
    fs = fwd.Solve(model.BaseLoadCase(), model.MakeLoadCase(start->strokes_m, temperature_c), &start->state);
  }
  work->chain_starts++;
  work->chain_start_iterations += fs.iterations;
  work->chain_start_factorizations += fs.factorizations;
  work->chain_start_cpu_s += ThreadCpuS() - c0;
  return fs.converged;
}

// A warm-started chain's start from its parent's first entry (issue 16): the stored
// strokes and actuator statuses (stress-held nodes start tracking, as for any status
// read back from a table) with the parent chain's converged state u_m, kept in memory
// and in the journal. No solve: the same bits as the parent's calibration left them.
void StartFromKept(const models::ReflectorModel& model, const Vec3& axis, double temperature_c, const double* strokes_m,
                   const std::int8_t* status, Eigen::VectorXd u_m, CalibrationResult* start) {
  StartOfEntry(model, axis, temperature_c, strokes_m, status, start);
  start->state.u = std::move(u_m);
  start->report = CalibrationReport();
}

// The warm-started build's start of entry (t, p) (issue 16): the chain neighbour's new
// solution `nb` (at (t_nb, p_nb)) moved by the old database's change between the two
// entries, s = s_nb + (s_old(t, p) - s_old(t_nb, p_nb)), each node moved along its radial
// direction by minus its stroke change (it follows its actuator nearly one to one). The
// old change carries the fine structure of the step (elastic part, released nodes), the
// new neighbour the model change. A node whose old status differs between the two
// entries takes the old entry's status (a stress-held one starts tracking: the active
// set finds its cable). The calibrator adds the geometric stroke change S_G(entry) -
// S_G(nb) and its radial motion to a warm start (CalibrationOptions::geometric_predictor):
// that part is subtracted here so that the start it solves from is this prediction.
CalibrationResult PredictFromOld(const models::ReflectorModel& model, const CalibrationOptions& co, const CalibrationResult& nb,
                                 const Vec3& axis, const database::Database& old, int t_nb, int p_nb, int t, int p) {
  const int na = model.num_nodes();
  const fem::Structure& st = model.structure();
  CalibrationResult start = nb;
  start.report = CalibrationReport();
  const double* s_old = old.Strokes(t, p);
  const double* s_old_nb = old.Strokes(t_nb, p_nb);
  const std::int8_t* st_old = old.actuator_status.data() + (static_cast<size_t>(t) * old.num_points + p) * na;
  const std::int8_t* st_old_nb = old.actuator_status.data() + (static_cast<size_t>(t_nb) * old.num_points + p_nb) * na;
  const bool cables = start.stress_cable.size() == static_cast<size_t>(na) && start.stress_follows.size() == static_cast<size_t>(na);
  for (int a = 0; a < na; ++a) {
    if (st_old[a] == st_old_nb[a] || static_cast<NodeStatus>(st_old[a]) == NodeStatus::kMaxMainStress) continue;
    start.status[a] = static_cast<NodeStatus>(st_old[a]);
    if (cables) start.stress_cable[a] = -1, start.stress_follows[a] = 0;
  }
  Eigen::VectorXd dsg = Eigen::VectorXd::Zero(na);
  if (co.geometric_predictor) {
    const models::ModelConfig& cfg = model.config();
    const TargetSurface to(Paraboloid(models::ParaboloidOf(cfg), axis), model.geometry().nodes_m, co.aperture_from_current_direction);
    const TargetSurface from(Paraboloid(models::ParaboloidOf(cfg), nb.axis), model.geometry().nodes_m, co.aperture_from_current_direction);
    dsg = to.GeometricStrokes() - from.GeometricStrokes();
  }
  const fem::State nb_state = nb.state;
  for (int a = 0; a < na; ++a) {
    const bool held = start.status[a] == NodeStatus::kMinStroke || start.status[a] == NodeStatus::kMaxStroke;
    const double move = (s_old[a] - s_old_nb[a]) - (held ? 0.0 : dsg[a]);
    if (move == 0) continue;
    start.strokes_m[a] += move;
    const Vec3 radial = nb_state.Position(st, a).normalized();
    for (int k = 0; k < 3; ++k) start.state.u[st.Dof(a, k)] -= move * radial[k];
  }
  return start;
}

}  // namespace

BuildSummary RunBuild(const models::ReflectorModel& model, const mesh::Layout& layout, const std::vector<double>& temps,
                      const BuildOptions& o, const std::function<void(const BuildProgress&)>& progress) {
  const auto t_start = std::chrono::steady_clock::now();
  std::string why;
  if (!o.Check(&why)) throw std::invalid_argument("BuildOptions: " + why);
  BuildSummary sum;
  const int np = static_cast<int>(layout.points.size()), nt = static_cast<int>(temps.size()), na = model.num_nodes();
  if (np == 0) throw std::invalid_argument("build: the layout has no points");
  const models::ModelConfig& mc = model.config();
  if (!database::CheckTemperatureList(temps, mc.min_temperature_c, mc.max_temperature_c, &why))
    throw std::invalid_argument(fmt::format("build: temperatures: {} (model {})", why, mc.path));
  for (int p = 0; p < np; ++p) {
    const double zen = layout.points[p].zenith_deg;
    if (!(std::isfinite(zen) && zen >= 0 && zen <= mc.max_zenith_deg + 1e-9))
      throw std::invalid_argument(
          fmt::format("build: layout point {} (azimuth {} deg, zenith {} deg) is outside the model's "
                      "apex domain: zenith_deg must be in [0, {}] (ModelConfig::max_zenith_deg)",
                      p, layout.points[p].azimuth_deg, zen, mc.max_zenith_deg));
  }
  if (fs::is_directory(o.out_path)) throw std::runtime_error(fmt::format("{}: is a directory; give a database file name", o.out_path));
  if (fs::exists(o.out_path) && !o.resume && !o.overwrite)
    throw std::runtime_error(fmt::format("{}: the database exists; use --overwrite to replace it (or --resume)", o.out_path));
  // Snapshots go to OUT.partial, never over OUT: an existing database (--overwrite) stays
  // whole until the new one is complete.
  const std::string partial_path = o.out_path + ".partial";
  const std::string journal_path = o.out_path + ".journal";

  database::DatabaseHeader h = MakeDatabaseHeader(model, layout, temps, model.base_strokes());
  h.software_version = o.software_version;
  h.shard = fmt::format("{}/{}", o.shard_index + 1, o.shard_count);
  char host[256] = {0};
  ::gethostname(host, sizeof host - 1);
  h.host = host;
  // The warm-start database: the same layout, temperatures and actuators.
  std::unique_ptr<database::Database> old;
  std::string warm_sha256;
  if (!o.warm_start_path.empty()) {
    const auto t0 = std::chrono::steady_clock::now();
    old = std::make_unique<database::Database>(database::ReadDatabase(o.warm_start_path, true));
    if (old->header.layout_sha256 != h.layout_sha256)
      throw std::invalid_argument(fmt::format(
          "--warm-start {}: its layout and temperature list (layout sha256 {}, {} apexes x {} temperatures) differ from this build's "
          "(layout sha256 {}, {} apexes x {} temperatures)",
          o.warm_start_path, old->header.layout_sha256, old->num_points, old->num_temperatures, h.layout_sha256, np, nt));
    if (old->num_actuators != na || old->header.actuator_ids != h.actuator_ids)
      throw std::invalid_argument(
          fmt::format("--warm-start {}: its {} actuators are not this model's {}", o.warm_start_path, old->num_actuators, na));
    warm_sha256 = util::Sha256FileHex(o.warm_start_path);
    sum.times.read_old_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  // Merge compares this text up to its "shard" field, which must stay last.
  h.build_options_json =
      fmt::format("{{\"calibration\": \"{}\", \"retry\": \"{}\", \"order\": \"{}\", {}\"shard\": \"{}\"}}",
                  CalibrationOptionsText(o.calibration), CalibrationOptionsText(o.retry), old ? kWarmBuildOrder : kBuildOrder,
                  old ? fmt::format("\"warm_start_sha256\": \"{}\", ", warm_sha256) : std::string(), h.shard);
  const std::string identity = BuildIdentity(h.model_sha256, h.layout_sha256, o, warm_sha256);

  // --resume of a build that already completed (no journal, OUT is this build's complete
  // database): nothing to do, and say so.
  if (o.resume && !fs::exists(journal_path) && fs::exists(o.out_path)) {
    const database::Database done = database::ReadDatabase(o.out_path, false);
    if (done.complete && done.header.model_sha256 == h.model_sha256 && done.header.layout_sha256 == h.layout_sha256 &&
        done.header.shard == h.shard && done.header.build_options_json == h.build_options_json) {
      for (auto st : done.status) {
        if (st == database::EntryStatus::kPending) continue;
        sum.entries_total++;
        sum.entries_resumed++;
        if (st == database::EntryStatus::kFailed) sum.entries_failed++;
      }
      sum.ok = sum.entries_failed == 0;
      sum.message = fmt::format("already complete: {} is this build's complete database, nothing to resume", o.out_path);
      sum.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
      return sum;
    }
    if (!o.overwrite)
      throw std::runtime_error(fmt::format(
          "{}: exists and is not this build's complete database, and there is no journal to resume; use --overwrite to replace it",
          o.out_path));
  }

  std::vector<int> parent, depth;
  LayoutTree(layout, &parent, &depth);
  // Warm start: the points another chain starts from. Their chain's first entry keeps its
  // converged state (in memory and in the journal) for the children's starts.
  std::vector<char> has_child(np, 0);
  for (int p = 0; p < np; ++p)
    if (parent[p] >= 0) has_child[parent[p]] = 1;
  const Eigen::Index num_dofs = model.structure().num_free_dofs();

  // The journal, and what it already holds (only complete chains count).
  const auto t_journal = std::chrono::steady_clock::now();
  std::vector<database::EntryRecord> recovered;
  std::vector<database::StateRecord> recovered_states;
  int dropped = 0;
  bool started = false;
  database::Journal journal(journal_path, identity, o.resume, &recovered, &dropped, &started, old ? &recovered_states : nullptr);
  // A killed run's temporary files (.OUT.tmpPID, .OUT.partial.tmpPID) whose process is gone.
  const std::vector<std::string> stale = database::RemoveStaleTemporaries(o.out_path);
  std::vector<database::EntryRecord> entries(static_cast<size_t>(nt) * np);
  std::vector<bool> have(static_cast<size_t>(nt) * np, false);
  // Warm start: the state of (T_0, p) for the points with children (freed when their
  // children's level is done).
  std::vector<Eigen::VectorXd> first_state(np);
  {
    for (auto& st : recovered_states)
      if (st.t_index == 0 && st.p_index >= 0 && st.p_index < np && static_cast<Eigen::Index>(st.u_m.size()) == num_dofs)
        first_state[st.p_index] = Eigen::Map<const Eigen::VectorXd>(st.u_m.data(), num_dofs);
    recovered_states.clear();
    // A chain is complete when the journal holds an entry at each of its temperatures
    // (a chain recomputed after a torn append may appear twice: the same bits) and, in a
    // warm-started build, the state of its first entry if that converged and another
    // chain starts from it.
    std::vector<std::set<int>> temps_of(np);
    std::vector<const database::EntryRecord*> first_of(np, nullptr);
    for (const auto& e : recovered)
      if (e.t_index >= 0 && e.t_index < nt && e.p_index >= 0 && e.p_index < np) {
        temps_of[e.p_index].insert(e.t_index);
        if (e.t_index == 0) first_of[e.p_index] = &e;
      }
    auto complete = [&](int p) {
      if (static_cast<int>(temps_of[p].size()) != nt) return false;
      return !old || !has_child[p] || first_of[p]->status != database::EntryStatus::kConverged || first_state[p].size() == num_dofs;
    };
    for (const auto& e : recovered)
      if (e.t_index >= 0 && e.t_index < nt && e.p_index >= 0 && e.p_index < np && complete(e.p_index)) {
        entries[static_cast<size_t>(e.t_index) * np + e.p_index] = e;
        have[static_cast<size_t>(e.t_index) * np + e.p_index] = true;
      }
    for (int p = 0; p < np; ++p)
      if (!have[p]) first_state[p].resize(0);
  }
  sum.times.journal_open_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_journal).count();
  h.created_utc = util::UtcNow();
  const std::vector<int> mine = ShardPoints(layout, o.shard_index, o.shard_count);
  std::vector<bool> in_shard(np, false);
  for (int p : mine) in_shard[p] = true;
  // A shard needs the (T_0) entry of every ancestor of its points: ancestors are in
  // the shared top levels or in the same subtree, so they are in the shard.
  int max_depth = 0;
  for (int p : mine) max_depth = std::max(max_depth, depth[p]);
  sum.entries_total = static_cast<int>(mine.size()) * nt;
  for (int p : mine)
    if (have[p]) sum.entries_resumed += nt;

  std::mutex mu;
  std::atomic<int> done{0}, failed{0};
  for (int p : mine)
    if (have[p])
      for (int j = 0; j < nt; ++j)
        if (entries[static_cast<size_t>(j) * np + p].status == database::EntryStatus::kFailed) failed++;
  auto last_report = std::chrono::steady_clock::now() - std::chrono::hours(1);
  auto last_snapshot = std::chrono::steady_clock::now();
  const int to_do = sum.entries_total - sum.entries_resumed;
  auto report = [&](bool force) {
    const auto now = std::chrono::steady_clock::now();
    if (!progress || (!force && now - last_report < std::chrono::seconds(2))) return;
    last_report = now;
    progress({done.load(), to_do, failed.load(), sum.entries_resumed, std::chrono::duration<double>(now - t_start).count()});
  };
  auto snapshot = [&]() {
    const auto t0 = std::chrono::steady_clock::now();
    std::vector<database::EntryRecord> list;
    for (size_t k = 0; k < have.size(); ++k)
      if (have[k]) list.push_back(entries[k]);
    database::WriteDatabase(partial_path, h, list, o.write);
    sum.times.snapshots++;
    sum.times.snapshot_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  report(true);
  // The calling thread's OpenMP thread count, as before the workers were std::threads
  // (callers' later OpenMP regions rely on it).
  if (o.threads > 0) omp_set_num_threads(o.threads);
  if (openblas_set_num_threads) openblas_set_num_threads(1);
  // The workers: std::threads, not an OpenMP team. The chains' code opens OpenMP regions
  // (CHOLMOD's supernodal factorisation: ~5300 per factorisation); from a thread outside
  // any OpenMP region linalg::SerialOpenMp runs them directly on the thread, where inside
  // a team's worker libgomp starts a nested one-thread team for each (futex calls, ~25 %
  // of a factorisation). Either way each region's body runs on one thread alone: the same
  // bits. Each worker sets its OpenMP thread count to 1, so a region outside a
  // SerialOpenMp scope is a one-thread team too, as a nested region of the team was.
  const int num_threads = o.threads > 0 ? o.threads : std::max(1, omp_get_max_threads());
  // One calibrator per thread, Reset() at the start of every chain: a chain's result
  // does not depend on which thread ran it or what ran before.
  std::vector<std::unique_ptr<VirtualCalibrator>> calibrators(num_threads);
  // The journal's appends (fsync'ed) under their own lock, so that a thread waiting for
  // the disk does not hold up the other threads' entries (they take `mu` after each).
  std::mutex journal_mu;
  const auto t_loop = std::chrono::steady_clock::now();

  std::string first_error;
  for (int d = 0; d <= max_depth && first_error.empty(); ++d) {
    std::vector<int> level;
    for (int p : mine)
      if (depth[p] == d && !have[p]) level.push_back(p);
    // The kept states of the level above the parents are no longer needed.
    for (int p : mine)
      if (depth[p] < d - 1) first_state[p] = Eigen::VectorXd();
    // The level's chains, dealt one at a time to the first free worker.
    std::atomic<size_t> next_chain{0};
    auto run_chains = [&](int worker) {
      omp_set_num_threads(1);
      for (size_t k = next_chain++; k < level.size(); k = next_chain++) {
        {
          std::lock_guard<std::mutex> lock(mu);
          if (!first_error.empty()) continue;
        }
        const int p = level[k];
        try {
          const Vec3 axis = layout.points[p].direction;
          std::vector<database::EntryRecord> chain;
          auto& slot = calibrators[worker];
          if (!slot) slot = std::make_unique<VirtualCalibrator>(model, o.calibration);
          VirtualCalibrator& cal = *slot;
          // A warm-started chain does not forward-solve its parent's strokes: its
          // verification solver starts without a factor (it factorises at the chain's first
          // verification) instead of at the base state.
          cal.Reset(/*prepare_verifier=*/old == nullptr);
          BuildWork cw;  // this chain's work
          // The chain's neighbour: the parent's lowest-temperature entry, then the entry
          // before. The cold build recomputes the parent's state by a forward solve of its
          // stored strokes from the base state, by the calibrator's own forward solver, just
          // reset: the same on any thread. The warm build takes the parent's converged state
          // kept from its chain (first_state; in the journal for a resume): the same bits
          // whoever computed it and whenever.
          CalibrationResult warm;
          bool have_warm = false;
          int warm_t = 0, warm_p = parent[p];
          if (parent[p] >= 0) {
            database::EntryRecord pe;
            Eigen::VectorXd pu;
            {
              std::lock_guard<std::mutex> lock(mu);
              pe = entries[static_cast<size_t>(0) * np + parent[p]];
              if (old) pu = first_state[parent[p]];
            }
            if (pe.status == database::EntryStatus::kConverged && old) {
              if (pu.size() != num_dofs)
                throw std::logic_error(fmt::format("build: the kept state of point {} (the parent of {}) is missing", parent[p], p));
              StartFromKept(model, layout.points[parent[p]].direction, temps[0], pe.strokes_m.data(), pe.actuator_status.data(),
                            std::move(pu), &warm);
              cw.chain_starts_kept++;
              have_warm = true;
            } else if (pe.status == database::EntryStatus::kConverged) {
              have_warm = StartFromStored(model, &cal, layout.points[parent[p]].direction, temps[0], pe.strokes_m.data(),
                                          pe.actuator_status.data(), &warm, &cw);
            }
          }
          Eigen::VectorXd kept_state;  // warm: this chain's first entry's converged state, if a chain starts from it
          auto old_converged = [&](int t, int q) {
            return old && old->status[static_cast<size_t>(t) * np + q] == database::EntryStatus::kConverged;
          };
          // This apex's last entries along the chain (at most kChainPredictorEntries,
          // consecutive, converged): the cold build starts each entry from their
          // extrapolation in temperature (issue 18, calib/chain_predictor.h).
          std::vector<CalibrationResult> along;
          auto old_status = [&](int t, int q) { return old->actuator_status.data() + (static_cast<size_t>(t) * np + q) * na; };
          for (int j = 0; j < nt; ++j) {
            const auto t0 = std::chrono::steady_clock::now();
            const double c0 = ThreadCpuS();
            // The cold build's start: the apex's last entries extrapolated in temperature,
            // or the neighbour. Warm start (issue 16): that extrapolation corrected by the
            // old chain's extrapolation error at this temperature (calib/chain_predictor.h,
            // ExtrapolateWithOldChain); where the chain has fewer than two entries (or their
            // old entries failed), the neighbour moved by the old database's change; with no
            // neighbour, the old entry itself (its state by a forward solve); an old entry
            // that failed: the cold build's start.
            const CalibrationResult* start = have_warm ? &warm : nullptr;
            CalibrationResult predicted;
            std::vector<const CalibrationResult*> prev;
            for (const CalibrationResult& a : along) prev.push_back(&a);
            bool old_along = old && old_converged(j, p) && prev.size() >= 2;
            for (int a = 0; old_along && a < static_cast<int>(prev.size()); ++a)
              old_along = old_converged(j - static_cast<int>(prev.size()) + a, p);
            if (old_along) {
              std::vector<const double*> os;
              std::vector<const std::int8_t*> ost;
              for (int t = j - static_cast<int>(prev.size()); t <= j; ++t)
                os.push_back(old->Strokes(t, p)), ost.push_back(old_status(t, p));
              predicted = ExtrapolateWithOldChain(model.structure(), prev, os, ost, temps[j]);
              start = &predicted;
            } else if (old && old_converged(j, p) && have_warm && old_converged(warm_t, warm_p)) {
              predicted = PredictFromOld(model, o.calibration, warm, axis, *old, warm_t, warm_p, j, p);
              start = &predicted;
            } else if (old && old_converged(j, p) && !have_warm &&
                       StartFromStored(model, nullptr, axis, temps[j], old->Strokes(j, p), old_status(j, p), &predicted, &cw)) {
              start = &predicted;
            } else if (prev.size() >= 2) {
              predicted = ExtrapolateAlongTemperature(model.structure(), prev, temps[j]);
              start = &predicted;
            }
            const double c1 = ThreadCpuS();
            cw.prediction_cpu_s += c1 - c0;
            CalibrationResult r = cal.Calibrate(axis, temps[j], start);
            int attempts = 1;
            cw.entries++;
            auto count = [&cw](const CalibrationReport& rep) {
              cw.newton_iterations += rep.iterations;
              cw.active_set_rounds += rep.active_set_rounds;
              cw.krylov_iterations += rep.krylov_iterations;
              cw.factorizations += rep.factorizations;
              cw.lu_factorizations += rep.lu_factorizations;
              cw.verification_iterations += rep.verification_iterations;
              cw.verification_factorizations += rep.verification_factorizations;
              cw.verification_s += rep.verification_time_s;
            };
            count(r.report);
            if (!r.report.converged) {
              // Retry with more robust settings: a cold start with a finer continuation.
              VirtualCalibrator robust(model, o.retry);
              r = robust.Calibrate(axis, temps[j], nullptr);
              attempts = 2;
              cw.retries++;
              count(r.report);
            }
            cw.calibration_cpu_s += ThreadCpuS() - c1;
            database::EntryRecord e = ToRecord(j, p, r, attempts, na);
            const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            if (old && j == 0 && has_child[p] && r.report.converged) kept_state = r.state.u;
            if (r.report.converged) {
              if (attempts == 1) {
                along.push_back(r);
                if (along.size() > kChainPredictorEntries) along.erase(along.begin());
              } else {
                along.clear();  // a retried entry's solution may lie on another branch of the active set
              }
              warm = std::move(r);
              have_warm = true;
              warm_t = j, warm_p = p;
            } else {
              along.clear();
              failed++;
            }
            e.time_s = wall;  // informational; not part of the deterministic table
            chain.push_back(std::move(e));
            done++;
            std::lock_guard<std::mutex> lock(mu);
            report(false);
          }
          // The chain's records, then (warm) its first entry's state: a chain counts as
          // done on resume only with both.
          std::string bytes;
          for (const auto& e : chain) bytes += EncodeRecord(e);
          if (kept_state.size() > 0)
            bytes += database::EncodeStateRecord({0, p, std::vector<double>(kept_state.data(), kept_state.data() + kept_state.size())});
          {
            const auto a0 = std::chrono::steady_clock::now();
            std::lock_guard<std::mutex> jlock(journal_mu);
            journal.Append(bytes);
            const double a = std::chrono::duration<double>(std::chrono::steady_clock::now() - a0).count();
            std::lock_guard<std::mutex> lock(mu);
            sum.times.journal_append_s += a;
            sum.times.journal_bytes += static_cast<double>(bytes.size());
          }
          std::lock_guard<std::mutex> lock(mu);
          sum.work.Add(cw);
          if (kept_state.size() > 0) first_state[p] = std::move(kept_state);
          for (auto& e : chain) {
            const size_t idx = static_cast<size_t>(e.t_index) * np + e.p_index;
            entries[idx] = std::move(e);
            have[idx] = true;
          }
          // Snapshots on time, not only between tree levels (one level can take hours).
          if (std::chrono::steady_clock::now() - last_snapshot > std::chrono::duration<double>(o.snapshot_interval_s)) {
            snapshot();
            last_snapshot = std::chrono::steady_clock::now();
          }
        } catch (const std::exception& ex) {
          std::lock_guard<std::mutex> lock(mu);
          if (first_error.empty()) first_error = ex.what();
        }
      }
    };
    std::vector<std::thread> workers;
    for (int t = 0; t < num_threads && static_cast<size_t>(t) < level.size(); ++t) workers.emplace_back(run_chains, t);
    for (std::thread& w : workers) w.join();
    if (!first_error.empty()) break;
    if (std::chrono::steady_clock::now() - last_snapshot > std::chrono::duration<double>(o.snapshot_interval_s)) {
      snapshot();
      last_snapshot = std::chrono::steady_clock::now();
    }
  }
  report(true);
  sum.times.chains_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_loop).count();
  sum.entries_done = done.load();
  sum.entries_failed = failed.load();
  for (int p : mine)
    for (int j = 0; j < nt; ++j) {
      const database::EntryRecord& e = entries[static_cast<size_t>(j) * np + p];
      if (have[static_cast<size_t>(j) * np + p] && e.status == database::EntryStatus::kFailed)
        sum.failures.push_back(fmt::format("T = {} degC, apex {} (az {:.3f}, zen {:.3f} deg): {}", temps[j], p,
                                           layout.points[p].azimuth_deg, layout.points[p].zenith_deg, e.message));
    }
  auto keep_note = [&](const std::string& what) {
    // The entries the journal holds (resumed or appended by this run): not `done`, which
    // also counts the entries of chains in flight that never reached the journal.
    int kept = 0;
    for (int p : mine)
      for (int j = 0; j < nt; ++j) kept += have[static_cast<size_t>(j) * np + p] ? 1 : 0;
    return fmt::format(
        "{}\n  the {} entries computed so far are safe in {}.journal: fix the cause and run the same "
        "command with --resume",
        what, kept, o.out_path);
  };
  if (!first_error.empty()) {
    try {
      snapshot();
    } catch (const std::exception&) {
    }
    throw std::runtime_error(keep_note(first_error));
  }
  try {
    const auto t0 = std::chrono::steady_clock::now();
    std::vector<database::EntryRecord> list;
    for (size_t k = 0; k < have.size(); ++k)
      if (have[k]) list.push_back(entries[k]);
    database::WriteDatabase(o.out_path, h, list, o.write);
    sum.times.final_write_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  } catch (const std::exception& e) {
    throw std::runtime_error(keep_note(e.what()));
  }
  std::remove(partial_path.c_str());
  journal.Remove();
  sum.ok = sum.entries_failed == 0;
  sum.message = sum.ok ? "every entry converged" : fmt::format("{} entries failed", sum.entries_failed);
  if (dropped > 0) sum.message += fmt::format("; dropped a torn journal tail of {} bytes", dropped);
  if (o.resume && started) sum.message += "; there was no journal to resume: started the build";
  if (!stale.empty()) sum.message += fmt::format("; removed {} temporary files of killed runs", stale.size());
  sum.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  return sum;
}

}  // namespace fastcal::calib
