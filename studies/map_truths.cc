#include "studies/map_truths.h"

#include "util/file.h"

#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::studies {

namespace {

constexpr char kMagic[] = "FCMAPTRUTH1\n";
constexpr size_t kMagicLen = 12;

struct Writer {
  std::string out;
  template <class T>
  void Put(const T& v) {
    out.append(reinterpret_cast<const char*>(&v), sizeof(T));
  }
  void Str(const std::string& s) {
    Put(static_cast<std::int32_t>(s.size()));
    out.append(s);
  }
};

struct Reader {
  const std::string& path;
  const std::string& in;
  size_t pos = 0;
  void Need(size_t n) {
    if (in.size() - pos < n) throw std::runtime_error(fmt::format("map truth file {}: truncated at byte {}", path, pos));
  }
  template <class T>
  T Get() {
    Need(sizeof(T));
    T v;
    std::memcpy(&v, in.data() + pos, sizeof(T));
    pos += sizeof(T);
    return v;
  }
  std::string Str() {
    const std::int32_t n = Get<std::int32_t>();
    if (n < 0) throw std::runtime_error(fmt::format("map truth file {}: negative string length at byte {}", path, pos));
    Need(static_cast<size_t>(n));
    std::string s = in.substr(pos, static_cast<size_t>(n));
    pos += static_cast<size_t>(n);
    return s;
  }
};

}  // namespace

void WriteMapTruths(const std::string& path, const std::vector<MapTruth>& truths, int num_actuators, double temperature_c) {
  Writer w;
  w.out.append(kMagic, kMagicLen);
  w.Put(static_cast<std::int32_t>(num_actuators));
  w.Put(temperature_c);
  w.Put(static_cast<std::int32_t>(truths.size()));
  for (size_t i = 0; i < truths.size(); ++i) {
    const MapTruth& t = truths[i];
    if (t.converged && (t.strokes_m.size() != num_actuators || static_cast<int>(t.status.size()) != num_actuators))
      throw std::invalid_argument(fmt::format("WriteMapTruths: truth {} ({}) has {} strokes, {} statuses, not {}", i, t.apex.label,
                                              t.strokes_m.size(), t.status.size(), num_actuators));
    w.Str(t.apex.label);
    w.Put(t.apex.azimuth_deg);
    w.Put(t.apex.zenith_deg);
    for (int k = 0; k < 3; ++k) w.Put(t.apex.axis[k]);
    w.Put(static_cast<std::int32_t>(t.chain));
    w.Put(static_cast<std::int8_t>(t.converged));
    w.Put(static_cast<std::int8_t>(t.cold_start));
    w.Put(t.time_s);
    w.Put(t.shape_rms_m);
    w.Put(static_cast<std::int32_t>(t.released));
    w.Str(t.message);
    if (!t.converged) continue;
    for (int a = 0; a < num_actuators; ++a) w.Put(t.strokes_m[a]);
    for (int a = 0; a < num_actuators; ++a) w.Put(static_cast<std::int8_t>(t.status[a]));
  }
  util::WriteFileAtomically(path, w.out);
}

MapTruthFile ReadMapTruths(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error(fmt::format("map truth file {}: cannot open", path));
  const std::string in((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  if (in.size() < kMagicLen || in.compare(0, kMagicLen, kMagic) != 0)
    throw std::runtime_error(fmt::format("map truth file {}: not a fastcal map truth file (no FCMAPTRUTH1 header)", path));
  Reader r{path, in, kMagicLen};
  MapTruthFile out;
  out.num_actuators = r.Get<std::int32_t>();
  out.temperature_c = r.Get<double>();
  const std::int32_t n = r.Get<std::int32_t>();
  if (out.num_actuators < 1 || n < 0)
    throw std::runtime_error(fmt::format("map truth file {}: bad counts ({} actuators, {} truths)", path, out.num_actuators, n));
  out.truths.resize(static_cast<size_t>(n));
  for (MapTruth& t : out.truths) {
    t.apex.label = r.Str();
    t.apex.azimuth_deg = r.Get<double>();
    t.apex.zenith_deg = r.Get<double>();
    for (int k = 0; k < 3; ++k) t.apex.axis[k] = r.Get<double>();
    t.chain = r.Get<std::int32_t>();
    t.converged = r.Get<std::int8_t>() != 0;
    t.cold_start = r.Get<std::int8_t>() != 0;
    t.time_s = r.Get<double>();
    t.shape_rms_m = r.Get<double>();
    t.released = r.Get<std::int32_t>();
    t.message = r.Str();
    if (!t.converged) continue;
    t.strokes_m.resize(out.num_actuators);
    for (int a = 0; a < out.num_actuators; ++a) t.strokes_m[a] = r.Get<double>();
    t.status.resize(out.num_actuators);
    for (int a = 0; a < out.num_actuators; ++a) {
      const int s = r.Get<std::int8_t>();
      if (s < 0 || s > static_cast<int>(calib::NodeStatus::kMaxMainStress))
        throw std::runtime_error(fmt::format("map truth file {}: truth {} actuator {}: status {} out of range", path, t.apex.label, a, s));
      t.status[a] = static_cast<calib::NodeStatus>(s);
    }
  }
  if (r.pos != in.size()) throw std::runtime_error(fmt::format("map truth file {}: {} bytes after the last truth", path, in.size() - r.pos));
  return out;
}

}  // namespace fastcal::studies
