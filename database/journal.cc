#include "database/journal.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>
#include <zlib.h>

#include <cerrno>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <map>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::database {

namespace {

namespace fs = std::filesystem;

constexpr std::uint32_t kJournalMagic = 0x314a4346;  // "FCJ1"
constexpr std::uint32_t kRecordMagic = 0x31434552;   // "REC1"
constexpr std::uint32_t kStateMagic = 0x31415453;    // "STA1"

struct Writer {
  std::string bytes;
  template <class T>
  void Put(const T& v) {
    bytes.append(reinterpret_cast<const char*>(&v), sizeof v);
  }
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

std::map<std::string, std::string> IdentityFields(const std::string& identity) {
  std::map<std::string, std::string> out;
  size_t start = 0;
  while (start < identity.size()) {
    size_t end = identity.find('\n', start);
    if (end == std::string::npos) end = identity.size();
    const std::string line = identity.substr(start, end - start);
    const auto eq = line.find('=');
    if (!line.empty()) out[eq == std::string::npos ? line : line.substr(0, eq)] = eq == std::string::npos ? "" : line.substr(eq + 1);
    start = end + 1;
  }
  return out;
}

}  // namespace

std::string EncodeRecord(const EntryRecord& e) {
  Writer w;
  w.Put(static_cast<std::uint32_t>(e.t_index));
  w.Put(static_cast<std::uint32_t>(e.p_index));
  w.Put(static_cast<std::int8_t>(e.status));
  w.Put(e.iterations);
  w.Put(e.attempts);
  w.Put(e.released_count);
  w.Put(e.safe);
  for (double v :
       {e.shape_rms_m, e.shape_rms_tracking_m, e.max_shape_error_m, e.equilibrium_residual_n, e.min_down_tension_n, e.max_down_tension_n,
        e.min_main_stress_pa, e.max_main_stress_pa, e.min_stroke_m, e.max_stroke_m, e.verification_m, e.time_s})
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

bool DecodeRecord(const char** cursor, const char* end, EntryRecord* e) {
  ReaderBuf in{*cursor, end};
  std::uint32_t magic, len;
  if (!in.Get(&magic) || magic != kRecordMagic || !in.Get(&len) || in.end - in.p < static_cast<std::ptrdiff_t>(len) + 4) return false;
  const char* payload = in.p;
  std::uint32_t crc;
  std::memcpy(&crc, payload + len, 4);
  if (crc != crc32(0L, reinterpret_cast<const Bytef*>(payload), len)) return false;
  ReaderBuf r{payload, payload + len};
  std::uint32_t t = 0, p = 0, na = 0;
  std::int8_t st = 0;
  double* fields[] = {&e->shape_rms_m,        &e->shape_rms_tracking_m, &e->max_shape_error_m,  &e->equilibrium_residual_n,
                      &e->min_down_tension_n, &e->max_down_tension_n,   &e->min_main_stress_pa, &e->max_main_stress_pa,
                      &e->min_stroke_m,       &e->max_stroke_m,         &e->verification_m,     &e->time_s};
  bool ok =
      r.Get(&t) && r.Get(&p) && r.Get(&st) && r.Get(&e->iterations) && r.Get(&e->attempts) && r.Get(&e->released_count) && r.Get(&e->safe);
  for (double* f : fields) ok = ok && r.Get(f);
  ok = ok && r.GetString(&e->message) && r.Get(&na);
  if (!ok || r.end - r.p != static_cast<std::ptrdiff_t>(na) * 9) return false;
  e->t_index = static_cast<int>(t);
  e->p_index = static_cast<int>(p);
  e->status = static_cast<EntryStatus>(st);
  e->strokes_m.resize(na);
  std::memcpy(e->strokes_m.data(), r.p, na * sizeof(double));
  e->actuator_status.assign(r.p + na * sizeof(double), r.p + na * 9);
  *cursor = payload + len + 4;
  return true;
}

std::string EncodeStateRecord(const StateRecord& st) {
  Writer w;
  w.Put(static_cast<std::uint32_t>(st.t_index));
  w.Put(static_cast<std::uint32_t>(st.p_index));
  w.Put(static_cast<std::uint32_t>(st.u_m.size()));
  w.bytes.append(reinterpret_cast<const char*>(st.u_m.data()), st.u_m.size() * sizeof(double));
  Writer rec;
  rec.Put(kStateMagic);
  rec.Put(static_cast<std::uint32_t>(w.bytes.size()));
  rec.bytes += w.bytes;
  rec.Put(static_cast<std::uint32_t>(crc32(0L, reinterpret_cast<const Bytef*>(w.bytes.data()), w.bytes.size())));
  return rec.bytes;
}

bool DecodeStateRecord(const char** cursor, const char* end, StateRecord* st) {
  ReaderBuf in{*cursor, end};
  std::uint32_t magic, len;
  if (!in.Get(&magic) || magic != kStateMagic || !in.Get(&len) || in.end - in.p < static_cast<std::ptrdiff_t>(len) + 4) return false;
  const char* payload = in.p;
  std::uint32_t crc;
  std::memcpy(&crc, payload + len, 4);
  if (crc != crc32(0L, reinterpret_cast<const Bytef*>(payload), len)) return false;
  ReaderBuf r{payload, payload + len};
  std::uint32_t t = 0, p = 0, n = 0;
  if (!(r.Get(&t) && r.Get(&p) && r.Get(&n)) || r.end - r.p != static_cast<std::ptrdiff_t>(n) * 8) return false;
  st->t_index = static_cast<int>(t);
  st->p_index = static_cast<int>(p);
  st->u_m.resize(n);
  std::memcpy(st->u_m.data(), r.p, n * sizeof(double));
  *cursor = payload + len + 4;
  return true;
}

std::string IdentityDifference(const std::string& journal_identity, const std::string& build_identity) {
  const auto a = IdentityFields(journal_identity), b = IdentityFields(build_identity);
  std::string out;
  auto add = [&out](const std::string& key, const std::string& va, const std::string& vb) {
    if (!out.empty()) out += "; ";
    out += fmt::format("{} (journal: {}, this build: {})", key, va, vb);
  };
  for (const auto& [key, va] : a) {
    const auto it = b.find(key);
    if (it == b.end())
      add(key, va, "absent");
    else if (it->second != va)
      add(key, va, it->second);
  }
  for (const auto& [key, vb] : b)
    if (!a.count(key)) add(key, "absent", vb);
  return out;
}

Journal::Lock::~Lock() {
  if (fd >= 0) ::close(fd);
}

Journal::Journal(const std::string& path, const std::string& identity, bool resume, std::vector<EntryRecord>* recovered, int* dropped_bytes,
                 bool* started, std::vector<StateRecord>* recovered_states)
    : path_(path) {
  *dropped_bytes = 0;
  if (started) *started = false;
  const std::string lock_path = path + ".lock";
  lock_.fd = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (lock_.fd < 0) throw std::runtime_error(fmt::format("{}: cannot create the build's lock file ({})", lock_path, std::strerror(errno)));
  if (::flock(lock_.fd, LOCK_EX | LOCK_NB) != 0) {
    char pid[32] = {0};
    const ssize_t n = ::pread(lock_.fd, pid, sizeof pid - 1, 0);
    throw std::runtime_error(fmt::format("{}: another fastcal process (PID {}) is building this database now; refusing to join it", path,
                                         n > 0 ? std::string(pid, static_cast<size_t>(n)) : std::string("unknown")));
  }
  const std::string me = std::to_string(::getpid());
  if (::ftruncate(lock_.fd, 0) != 0 || ::pwrite(lock_.fd, me.data(), me.size(), 0) != static_cast<ssize_t>(me.size()))
    throw std::runtime_error(fmt::format("{}: cannot write the build's lock file ({})", lock_path, std::strerror(errno)));
  if (resume && !fs::exists(path)) {
    resume = false;  // nothing to continue: start
    if (started) *started = true;
  }
  if (resume) {
    std::FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) throw std::runtime_error(fmt::format("{}: cannot read the journal ({})", path, std::strerror(errno)));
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
      throw std::runtime_error(
          fmt::format("{}: this journal belongs to a build of another model, layout, temperature list, options or shard; "
                      "refusing to resume it. Differing: {}",
                      path, IdentityDifference(id, identity)));
    EntryRecord e;
    StateRecord st;
    const char* cursor = in.p;
    while (cursor < in.end) {
      if (DecodeRecord(&cursor, in.end, &e)) {
        recovered->push_back(e);
      } else if (DecodeStateRecord(&cursor, in.end, &st)) {
        if (recovered_states) recovered_states->push_back(std::move(st));
      } else {
        break;
      }
    }
    const size_t good = static_cast<size_t>(cursor - bytes.data());
    *dropped_bytes = static_cast<int>(bytes.size() - good);
    if (::truncate(path.c_str(), static_cast<off_t>(good)) != 0)
      throw std::runtime_error(fmt::format("{}: cannot truncate the torn tail of the journal", path));
    file_ = std::fopen(path.c_str(), "ab");
  } else {
    if (fs::exists(path))
      throw std::runtime_error(
          fmt::format("{}: a build journal exists (an interrupted build): continue it with --resume, "
                      "or remove it to start over",
                      path));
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

Journal::~Journal() {
  if (file_) std::fclose(file_);
}

void Journal::Append(const std::string& bytes) {
  if (std::fwrite(bytes.data(), 1, bytes.size(), file_) != bytes.size() || std::fflush(file_) != 0 || ::fsync(fileno(file_)) != 0)
    throw std::runtime_error(
        fmt::format("{}: writing the build journal failed ({}; disk full?); the entries written so "
                    "far are safe: fix the cause and run again with --resume",
                    path_, std::strerror(errno)));
}

void Journal::Remove() {
  if (file_) std::fclose(file_);
  file_ = nullptr;
  std::remove(path_.c_str());
  std::remove((path_ + ".lock").c_str());
}

}  // namespace fastcal::database
