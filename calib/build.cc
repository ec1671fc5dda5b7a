#include "calib/build.h"

#include "calib/database_header.h"
#include "util/file.h"

#include <omp.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <deque>
#include <filesystem>
#include <limits>
#include <map>
#include <mutex>
#include <set>
#include <stdexcept>

#include <fmt/format.h>

// OpenBLAS (Debian's libblas alternative) threads change CHOLMOD's round-off: the
// build pins them to 1 so that the table does not depend on them. Weak: absent with
// another BLAS.
extern "C" void openblas_set_num_threads(int) __attribute__((weak));

namespace fastcal::calib {

namespace fs = std::filesystem;

bool BuildOptions::Check(std::string* why) const {
  auto fail = [why](const std::string& m) { if (why) *why = m; return false; };
  if (out_path.empty()) return fail("the output path is empty");
  if (threads < 0) return fail("threads must be >= 0");
  if (shard_count < 1 || shard_index < 0 || shard_index >= shard_count)
    return fail(fmt::format("shard {}/{} is not k/N with 1 <= k <= N", shard_index + 1, shard_count));
  if (!(snapshot_interval_s > 0)) return fail("snapshot_interval_s must be > 0");
  std::string w;
  if (!calibration.Check(&w) || !retry.Check(&w)) return fail("calibration options: " + w);
  if (!write.Check(&w)) return fail(w);
  return true;
}

std::string BuildSummary::BriefReport() const {
  return fmt::format("build: {} ({}): {} entries in this shard, {} computed, {} resumed, {} failed, {:.1f} s",
                     ok ? "complete" : "INCOMPLETE", message, entries_total, entries_done, entries_resumed, entries_failed, time_s);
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
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return layout.points[a].zenith_deg < layout.points[b].zenith_deg; });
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

// ---- The journal: a header, then one record per entry, CRC-32 protected. ----
constexpr std::uint32_t kJournalMagic = 0x314a4346;  // "FCJ1"
constexpr std::uint32_t kRecordMagic = 0x31434552;   // "REC1"

struct Writer {
  std::string bytes;
  template <class T>
  void Put(const T& v) { bytes.append(reinterpret_cast<const char*>(&v), sizeof v); }
  void PutString(const std::string& s) {
    Put(static_cast<std::uint32_t>(s.size()));
    bytes += s;
  }
};

struct ReaderBuf {
  const char* p;
  const char* end;
  template <class T>
  bool Get(T* v) {
    if (end - p < static_cast<std::ptrdiff_t>(sizeof(T))) return false;
    std::memcpy(v, p, sizeof(T));
    p += sizeof(T);
    return true;
  }
  bool GetString(std::string* s) {
    std::uint32_t n;
    if (!Get(&n) || end - p < static_cast<std::ptrdiff_t>(n)) return false;
    s->assign(p, n);
    p += n;
    return true;
  }
};

std::string EncodeRecord(const database::EntryRecord& e) {
  Writer w;
  w.Put(static_cast<std::uint32_t>(e.t_index));
  w.Put(static_cast<std::uint32_t>(e.p_index));
  w.Put(static_cast<std::int8_t>(e.status));
  w.Put(e.iterations);
  w.Put(e.attempts);
  w.Put(e.released_count);
  w.Put(e.safe);
  for (double v : {e.shape_rms_m, e.shape_rms_tracking_m, e.max_shape_error_m, e.equilibrium_residual_n, e.min_down_tension_n,
                   e.max_down_tension_n, e.min_main_stress_pa, e.max_main_stress_pa, e.min_stroke_m, e.max_stroke_m,
                   e.verification_m, e.time_s})
    w.Put(v);
  w.PutString(e.message);
  w.Put(static_cast<std::uint32_t>(e.strokes_m.size()));
  w.bytes.append(reinterpret_cast<const char*>(e.strokes_m.data()), e.strokes_m.size() * sizeof(double));
  w.bytes.append(reinterpret_cast<const char*>(e.actuator_status.data()), e.actuator_status.size());
  Writer rec;
  rec.Put(kRecordMagic);
  rec.Put(static_cast<std::uint32_t>(w.bytes.size()));
  rec.bytes += w.bytes;
  rec.Put(static_cast<std::uint32_t>(crc32(0L, reinterpret_cast<const Bytef*>(w.bytes.data()), w.bytes.size())));
  return rec.bytes;
}

bool DecodeRecord(ReaderBuf* in, database::EntryRecord* e) {
  std::uint32_t magic, len;
  if (!in->Get(&magic) || magic != kRecordMagic || !in->Get(&len) || in->end - in->p < static_cast<std::ptrdiff_t>(len) + 4)
    return false;
  const char* payload = in->p;
  std::uint32_t crc;
  std::memcpy(&crc, payload + len, 4);
  if (crc != crc32(0L, reinterpret_cast<const Bytef*>(payload), len)) return false;
  ReaderBuf r{payload, payload + len};
  std::uint32_t t, p, na;
  std::int8_t st;
  double* fields[] = {&e->shape_rms_m, &e->shape_rms_tracking_m, &e->max_shape_error_m, &e->equilibrium_residual_n,
                      &e->min_down_tension_n, &e->max_down_tension_n, &e->min_main_stress_pa, &e->max_main_stress_pa,
                      &e->min_stroke_m, &e->max_stroke_m, &e->verification_m, &e->time_s};
  bool ok = r.Get(&t) && r.Get(&p) && r.Get(&st) && r.Get(&e->iterations) && r.Get(&e->attempts) && r.Get(&e->released_count) &&
            r.Get(&e->safe);
  for (double* f : fields) ok = ok && r.Get(f);
  ok = ok && r.GetString(&e->message) && r.Get(&na);
  if (!ok || r.end - r.p != static_cast<std::ptrdiff_t>(na) * 9) return false;
  e->t_index = static_cast<int>(t);
  e->p_index = static_cast<int>(p);
  e->status = static_cast<database::EntryStatus>(st);
  e->strokes_m.resize(na);
  std::memcpy(e->strokes_m.data(), r.p, na * sizeof(double));
  e->actuator_status.assign(r.p + na * sizeof(double), r.p + na * 9);
  in->p = payload + len + 4;
  return true;
}

class Journal {
 public:
  // Opens (resume) or creates the journal; `identity` must match an existing one.
  Journal(const std::string& path, const std::string& identity, bool resume, std::vector<database::EntryRecord>* recovered,
          int* dropped_bytes)
      : path_(path) {
    *dropped_bytes = 0;
    if (resume) {
      FILE* f = std::fopen(path.c_str(), "rb");
      if (!f) throw std::runtime_error(fmt::format("{}: no journal to resume from (start the build without --resume)", path));
      std::string bytes;
      char buf[1 << 16];
      size_t n;
      while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) bytes.append(buf, n);
      std::fclose(f);
      ReaderBuf in{bytes.data(), bytes.data() + bytes.size()};
      std::uint32_t magic;
      std::string id;
      if (!in.Get(&magic) || magic != kJournalMagic || !in.GetString(&id))
        throw std::runtime_error(fmt::format("{}: not a fastcal build journal (or its header is corrupt)", path));
      if (id != identity)
        throw std::runtime_error(fmt::format(
            "{}: this journal belongs to a build of another model, layout, temperature list, options or shard; "
            "refusing to resume it.\n  journal: {}\n  this build: {}", path, id, identity));
      database::EntryRecord e;
      while (in.p < in.end && DecodeRecord(&in, &e)) recovered->push_back(e);
      const size_t good = static_cast<size_t>(in.p - bytes.data());
      *dropped_bytes = static_cast<int>(bytes.size() - good);
      if (::truncate(path.c_str(), static_cast<off_t>(good)) != 0)
        throw std::runtime_error(fmt::format("{}: cannot truncate the torn tail of the journal", path));
      file_ = std::fopen(path.c_str(), "ab");
    } else {
      if (fs::exists(path))
        throw std::runtime_error(fmt::format("{}: a build journal exists (an interrupted build): continue it with --resume, "
                                             "or remove it to start over", path));
      file_ = std::fopen(path.c_str(), "wb");
      if (file_) {
        Writer w;
        w.Put(kJournalMagic);
        w.PutString(identity);
        Append(w.bytes);
      }
    }
    if (!file_) throw std::runtime_error(fmt::format("{}: cannot write the build journal here", path));
  }
  ~Journal() {
    if (file_) std::fclose(file_);
  }
  void Append(const std::string& bytes) {
    if (std::fwrite(bytes.data(), 1, bytes.size(), file_) != bytes.size() || std::fflush(file_) != 0 || ::fsync(fileno(file_)) != 0)
      throw std::runtime_error(fmt::format("{}: writing the build journal failed ({}; disk full?); the entries written so "
                                           "far are safe: fix the cause and run again with --resume", path_, std::strerror(errno)));
  }
  void Remove() {
    std::fclose(file_);
    file_ = nullptr;
    std::remove(path_.c_str());
  }

 private:
  std::string path_;
  FILE* file_ = nullptr;
};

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

std::string NowUtc() {
  const std::time_t t = std::time(nullptr);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

std::string OptionsText(const CalibrationOptions& o) {
  return fmt::format("shape_tol={:.17g} force_tol={:.17g} step_tol={:.17g} newton={} rounds={} changes={} wg={:.17g} "
                     "max_ds={:.17g} limit_tol={:.17g} cold_step={:.17g} halvings={} verify={}",
                     o.shape_tolerance_m, o.force_tolerance_n, o.step_tolerance_m, o.max_newton_iterations,
                     o.max_active_set_rounds, o.max_status_changes, o.shape_weight_n_per_m, o.max_stroke_step_m,
                     o.limit_tolerance_n, o.cold_start_step, o.max_continuation_halvings, o.verify) +
         (o.aperture_from_current_direction ? " aperture_from_current_direction=true" : "");
}

}  // namespace

BuildSummary RunBuild(const models::ReflectorModel& model, const mesh::Layout& layout, const std::vector<double>& temps,
                      const BuildOptions& o, const std::function<void(const BuildProgress&)>& progress) {
  const auto t_start = std::chrono::steady_clock::now();
  std::string why;
  if (!o.Check(&why)) throw std::invalid_argument("BuildOptions: " + why);
  BuildSummary sum;
  const int np = static_cast<int>(layout.points.size()), nt = static_cast<int>(temps.size()), na = model.num_nodes();
  if (np == 0 || nt == 0) throw std::invalid_argument("build: empty layout or temperature list");
  if (fs::exists(o.out_path) && !o.resume && !o.overwrite)
    throw std::runtime_error(fmt::format("{}: the database exists; use --overwrite to replace it (or --resume)", o.out_path));

  database::DatabaseHeader h = MakeDatabaseHeader(model, layout, temps, model.base_strokes());
  h.software_version = o.software_version;
  h.shard = fmt::format("{}/{}", o.shard_index + 1, o.shard_count);
  char host[256] = {0};
  ::gethostname(host, sizeof host - 1);
  h.host = host;
  h.build_options_json = fmt::format(
      "{{\"calibration\": \"{}\", \"retry\": \"{}\", \"order\": \"breadth-first tree from the zenith point; chains over "
      "increasing temperature\", \"shard\": \"{}\"}}",
      OptionsText(o.calibration), OptionsText(o.retry), h.shard);
  const std::string identity = fmt::format("model {} layout {} shard {} options {}", h.model_sha256, h.layout_sha256, h.shard,
                                           util::Sha256Hex(h.build_options_json));

  // The journal, and what it already holds (only complete chains count).
  std::vector<database::EntryRecord> recovered;
  int dropped = 0;
  Journal journal(o.out_path + ".journal", identity, o.resume, &recovered, &dropped);
  std::vector<database::EntryRecord> entries(static_cast<size_t>(nt) * np);
  std::vector<bool> have(static_cast<size_t>(nt) * np, false);
  {
    std::map<int, int> per_point;
    for (const auto& e : recovered) per_point[e.p_index]++;
    for (const auto& e : recovered)
      if (per_point[e.p_index] == nt && e.t_index < nt && e.p_index < np) {
        entries[static_cast<size_t>(e.t_index) * np + e.p_index] = e;
        have[static_cast<size_t>(e.t_index) * np + e.p_index] = true;
      }
  }
  h.created_utc = NowUtc();

  std::vector<int> parent, depth;
  LayoutTree(layout, &parent, &depth);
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
    std::vector<database::EntryRecord> list;
    for (size_t k = 0; k < have.size(); ++k)
      if (have[k]) list.push_back(entries[k]);
    database::WriteDatabase(o.out_path, h, list, o.write);
  };
  report(true);
  if (o.threads > 0) omp_set_num_threads(o.threads);
  if (openblas_set_num_threads) openblas_set_num_threads(1);
  // One calibrator per thread, Reset() at the start of every chain: a chain's result
  // does not depend on which thread ran it or what ran before.
  std::vector<std::unique_ptr<VirtualCalibrator>> calibrators(omp_get_max_threads());

  std::string first_error;
  for (int d = 0; d <= max_depth && first_error.empty(); ++d) {
    std::vector<int> level;
    for (int p : mine)
      if (depth[p] == d && !have[p]) level.push_back(p);
#pragma omp parallel for schedule(dynamic, 1)
    for (size_t k = 0; k < level.size(); ++k) {
      {
        std::lock_guard<std::mutex> lock(mu);
        if (!first_error.empty()) continue;
      }
      const int p = level[k];
      try {
        const Vec3 axis = layout.points[p].direction;
        std::vector<database::EntryRecord> chain;
        auto& slot = calibrators[omp_get_thread_num()];
        if (!slot) slot = std::make_unique<VirtualCalibrator>(model, o.calibration);
        VirtualCalibrator& cal = *slot;
        cal.Reset();
        // The warm start of the chain: the parent's lowest-temperature entry, its state
        // recomputed by a forward solve from the base state.
        CalibrationResult warm;
        bool have_warm = false;
        if (parent[p] >= 0) {
          database::EntryRecord pe;
          {
            std::lock_guard<std::mutex> lock(mu);
            pe = entries[static_cast<size_t>(0) * np + parent[p]];
          }
          if (pe.status == database::EntryStatus::kConverged) {
            warm.axis = layout.points[parent[p]].direction;
            warm.temperature_c = temps[0];
            warm.strokes_m = Eigen::Map<const Eigen::VectorXd>(pe.strokes_m.data(), na);
            warm.status.resize(na);
            for (int a = 0; a < na; ++a) warm.status[a] = static_cast<NodeStatus>(pe.actuator_status[a]);
            fem::EquilibriumSolver fwd(model.structure());
            const auto fs_sum = fwd.Solve(model.BaseLoadCase(), model.MakeLoadCase(warm.strokes_m, temps[0]), &warm.state);
            have_warm = fs_sum.converged;
          }
        }
        for (int j = 0; j < nt; ++j) {
          const auto t0 = std::chrono::steady_clock::now();
          CalibrationResult r = cal.Calibrate(axis, temps[j], have_warm ? &warm : nullptr);
          int attempts = 1;
          if (!r.report.converged) {
            // Retry with more robust settings: a cold start with a finer continuation.
            VirtualCalibrator robust(model, o.retry);
            r = robust.Calibrate(axis, temps[j], nullptr);
            attempts = 2;
          }
          database::EntryRecord e = ToRecord(j, p, r, attempts, na);
          const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
          if (r.report.converged) {
            warm = std::move(r);
            have_warm = true;
          } else {
            failed++;
          }
          e.time_s = wall;  // informational; not part of the deterministic table
          chain.push_back(std::move(e));
          done++;
          std::lock_guard<std::mutex> lock(mu);
          report(false);
        }
        std::string bytes;
        for (const auto& e : chain) bytes += EncodeRecord(e);
        std::lock_guard<std::mutex> lock(mu);
        journal.Append(bytes);
        for (auto& e : chain) {
          const size_t idx = static_cast<size_t>(e.t_index) * np + e.p_index;
          entries[idx] = std::move(e);
          have[idx] = true;
        }
      } catch (const std::exception& ex) {
        std::lock_guard<std::mutex> lock(mu);
        if (first_error.empty()) first_error = ex.what();
      }
    }
    if (!first_error.empty()) break;
    if (std::chrono::steady_clock::now() - last_snapshot > std::chrono::duration<double>(o.snapshot_interval_s)) {
      snapshot();
      last_snapshot = std::chrono::steady_clock::now();
    }
  }
  report(true);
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
    return fmt::format("{}\n  the {} entries computed so far are safe in {}.journal: fix the cause and run the same "
                       "command with --resume", what, sum.entries_resumed + done.load(), o.out_path);
  };
  if (!first_error.empty()) {
    try {
      snapshot();
    } catch (const std::exception&) {
    }
    throw std::runtime_error(keep_note(first_error));
  }
  try {
    snapshot();
  } catch (const std::exception& e) {
    throw std::runtime_error(keep_note(e.what()));
  }
  journal.Remove();
  sum.ok = sum.entries_failed == 0;
  sum.message = sum.ok ? "every entry converged" : fmt::format("{} entries failed", sum.entries_failed);
  if (dropped > 0) sum.message += fmt::format("; dropped a torn journal tail of {} bytes", dropped);
  sum.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  return sum;
}

void MergeDatabases(const std::vector<std::string>& inputs, const std::string& out_path, bool overwrite, const database::WriteOptions& write) {
  if (inputs.empty()) throw std::invalid_argument("merge: no input databases");
  if (fs::exists(out_path) && !overwrite)
    throw std::runtime_error(fmt::format("{}: exists; use --overwrite to replace it", out_path));
  database::Database first = database::ReadDatabase(inputs[0]);
  const int nt = first.num_temperatures, np = first.num_points, na = first.num_actuators;
  std::vector<database::EntryRecord> entries(static_cast<size_t>(nt) * np);
  std::vector<bool> have(entries.size(), false);
  auto shard_free = [](const std::string& opts) {
    const auto at = opts.find("\"shard\"");
    return at == std::string::npos ? opts : opts.substr(0, at);
  };
  for (size_t k = 0; k < inputs.size(); ++k) {
    database::Database db = k == 0 ? std::move(first) : database::ReadDatabase(inputs[k]);
    if (k == 0) first.header = db.header;
    const database::DatabaseHeader& h = db.header;
    if (h.model_sha256 != first.header.model_sha256 || h.layout_sha256 != first.header.layout_sha256 ||
        shard_free(h.build_options_json) != shard_free(first.header.build_options_json) || db.num_actuators != na)
      throw std::runtime_error(fmt::format("{}: comes from another model, layout or options than {}; not merged", inputs[k], inputs[0]));
    for (size_t idx = 0; idx < db.status.size(); ++idx) {
      if (db.status[idx] == database::EntryStatus::kPending) continue;
      database::EntryRecord e = db.reports[idx];
      e.strokes_m.assign(db.strokes_m.begin() + idx * na, db.strokes_m.begin() + (idx + 1) * na);
      e.actuator_status.assign(db.actuator_status.begin() + idx * na, db.actuator_status.begin() + (idx + 1) * na);
      if (have[idx]) {
        const database::EntryRecord& o = entries[idx];
        const bool same = o.status == e.status && std::memcmp(o.strokes_m.data(), e.strokes_m.data(), na * sizeof(double)) == 0;
        if (!same)
          throw std::runtime_error(fmt::format("{}: entry (temperature {}, apex {}) differs from another shard's copy; not merged",
                                               inputs[k], e.t_index, e.p_index));
        continue;
      }
      entries[idx] = std::move(e);
      have[idx] = true;
    }
  }
  std::vector<database::EntryRecord> list;
  for (size_t k = 0; k < entries.size(); ++k)
    if (have[k]) list.push_back(std::move(entries[k]));
  database::DatabaseHeader h = first.header;
  h.shard = "1/1";
  h.build_options_json = shard_free(h.build_options_json) + "\"shard\": \"1/1\", \"merged_from\": " + std::to_string(inputs.size()) + "}";
  h.finished_utc.clear();
  database::WriteDatabase(out_path, h, list, write);
}

}  // namespace fastcal::calib
