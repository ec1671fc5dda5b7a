#include "tracking/trajectory_file.h"

#include <hdf5.h>
#include <hdf5_hl.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::tracking {

namespace {

// Rows of strokes per chunk: 256 x 2226 float64 = 4.6 MB (2.3 MB float32). Whole chunks
// are written directly (H5Dwrite_chunk: no chunk cache, no type conversion or filter
// pass in the library), so a 4-hour track at 0.5 s is 113 writes.
constexpr hsize_t kChunkRows = 256;

void Check(bool ok, const std::string& path, const std::string& what) {
  if (!ok) throw std::runtime_error(fmt::format("{}: HDF5 {} failed (disk full or not writable?)", path, what));
}

void StringAttr(hid_t obj, const char* name, const std::string& value, const std::string& path) {
  const hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, std::max<size_t>(1, value.size()));
  H5Tset_strpad(type, H5T_STR_NULLTERM);
  const hid_t space = H5Screate(H5S_SCALAR);
  const hid_t attr = H5Acreate2(obj, name, type, space, H5P_DEFAULT, H5P_DEFAULT);
  const std::string v = value.empty() ? std::string(1, '\0') : value;
  const bool ok = attr >= 0 && H5Awrite(attr, type, v.data()) >= 0;
  if (attr >= 0) H5Aclose(attr);
  H5Sclose(space);
  H5Tclose(type);
  Check(ok, path, fmt::format("attribute {}", name));
}

}  // namespace

struct TrajectoryWriter::Impl {
  std::string path, tmp;
  hid_t file = -1, strokes = -1;
  int n = 0, na = 0;
  bool float32 = false;
  hsize_t chunk_rows = 0;
  std::vector<double> buffer;   // chunk_rows x A, the chunk being filled (float64 files)
  std::vector<float> buffer32;  // the same for float32 files
  int buffered_from = 0, buffered = 0;
  std::vector<std::string> ids;

  // Writes the buffered rows as one whole chunk (rows past the last step are NaN, outside
  // the dataset's extent: HDF5 stores edge chunks whole and ignores them).
  void Flush() {
    if (buffered == 0) return;
    const hsize_t offset[2] = {static_cast<hsize_t>(buffered_from), 0};
    const size_t bytes = float32 ? buffer32.size() * sizeof(float) : buffer.size() * sizeof(double);
    const void* data = float32 ? static_cast<const void*>(buffer32.data()) : static_cast<const void*>(buffer.data());
    Check(H5Dwrite_chunk(strokes, H5P_DEFAULT, 0, offset, bytes, data) >= 0, tmp, "write /strokes_m");
    buffered_from += buffered;
    buffered = 0;
    if (float32)
      std::fill(buffer32.begin(), buffer32.end(), NAN);
    else
      std::fill(buffer.begin(), buffer.end(), NAN);
  }

  void Dataset1(const char* name, hid_t mem, hid_t file_type, const void* data, const char* units, const char* desc, hid_t scale) {
    const hsize_t dims[1] = {static_cast<hsize_t>(n)};
    const hid_t space = H5Screate_simple(1, dims, nullptr);
    const hid_t ds = H5Dcreate2(file, name, file_type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    Check(ds >= 0 && H5Dwrite(ds, mem, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) >= 0, tmp, fmt::format("write {}", name));
    StringAttr(ds, "units", units, tmp);
    StringAttr(ds, "description", desc, tmp);
    if (scale >= 0) H5DSattach_scale(ds, scale, 0);
    H5Dclose(ds);
    H5Sclose(space);
  }
};

TrajectoryWriter::TrajectoryWriter(const std::string& path, int num_steps, const std::vector<std::string>& ids, bool float32)
    : impl_(new Impl) {
  Impl& m = *impl_;
  m.path = path;
  m.tmp = path + fmt::format(".tmp-{}", ::getpid());
  m.n = num_steps;
  m.na = static_cast<int>(ids.size());
  m.float32 = float32;
  m.ids = ids;
  m.file = H5Fcreate(m.tmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  Check(m.file >= 0, m.tmp, "create file");
  const hsize_t dims[2] = {static_cast<hsize_t>(m.n), static_cast<hsize_t>(m.na)};
  const hsize_t chunk[2] = {std::min<hsize_t>(kChunkRows, dims[0]), dims[1]};
  const hid_t space = H5Screate_simple(2, dims, nullptr);
  const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
  H5Pset_chunk(dcpl, 2, chunk);
  const double nan = NAN;
  H5Pset_fill_value(dcpl, H5T_NATIVE_DOUBLE, &nan);
  // Whole chunks are written directly: no chunk cache.
  const hid_t dapl = H5Pcreate(H5P_DATASET_ACCESS);
  H5Pset_chunk_cache(dapl, 0, 0, 1.0);
  m.strokes = H5Dcreate2(m.file, "strokes_m", float32 ? H5T_IEEE_F32LE : H5T_IEEE_F64LE, space, H5P_DEFAULT, dcpl, dapl);
  H5Pclose(dapl);
  H5Pclose(dcpl);
  H5Sclose(space);
  Check(m.strokes >= 0, m.tmp, "create /strokes_m");
  StringAttr(m.strokes, "units", "m", m.tmp);
  StringAttr(m.strokes, "description", "actuator strokes per step (positive toward the sphere centre), NaN where the step was refused",
             m.tmp);
  m.chunk_rows = chunk[0];
  if (float32)
    m.buffer32.assign(static_cast<size_t>(chunk[0]) * m.na, NAN);
  else
    m.buffer.assign(static_cast<size_t>(chunk[0]) * m.na, NAN);
}

TrajectoryWriter::~TrajectoryWriter() {
  if (impl_->strokes >= 0) H5Dclose(impl_->strokes);
  if (impl_->file >= 0) {
    H5Fclose(impl_->file);
    std::remove(impl_->tmp.c_str());  // not finished: no partial file
  }
}

void TrajectoryWriter::Append(int k, const Eigen::VectorXd& s) {
  Impl& m = *impl_;
  if (k != m.buffered_from + m.buffered || s.size() != m.na || k >= m.n)
    throw std::logic_error(fmt::format("TrajectoryWriter::Append: step {} out of order or of wrong size", k));
  const size_t row = static_cast<size_t>(m.buffered) * m.na;
  if (m.float32)
    for (int a = 0; a < m.na; ++a) m.buffer32[row + a] = static_cast<float>(s[a]);
  else
    std::copy(s.data(), s.data() + m.na, m.buffer.data() + row);
  if (++m.buffered == static_cast<int>(m.chunk_rows)) m.Flush();
}

void TrajectoryWriter::Finish(const std::vector<TrackStep>& steps, const std::string& start_utc, const std::string& database,
                              const std::string& summary_json, const std::string& software_version) {
  Impl& m = *impl_;
  m.Flush();
  if (static_cast<int>(steps.size()) != m.n || m.buffered_from != m.n)
    throw std::logic_error("TrajectoryWriter::Finish: not every step was appended");
  auto col = [&](auto get) {
    using T = decltype(get(steps[0]));
    std::vector<T> v;
    v.reserve(steps.size());
    for (const auto& s : steps) v.push_back(get(s));
    return v;
  };
  // The time axis as a dimension scale.
  const auto t = col([](const TrackStep& s) { return s.t_s; });
  m.Dataset1("time_s", H5T_NATIVE_DOUBLE, H5T_IEEE_F64LE, t.data(), "s", "time after start_utc (SI seconds)", -1);
  const hid_t time = H5Dopen2(m.file, "time_s", H5P_DEFAULT);
  H5DSset_scale(time, "time_s");
  // Actuator ids as the scale of strokes' second dimension.
  {
    size_t len = 1;
    for (const auto& id : m.ids) len = std::max(len, id.size() + 1);
    std::vector<char> buf(len * m.ids.size(), '\0');
    for (size_t i = 0; i < m.ids.size(); ++i) std::copy(m.ids[i].begin(), m.ids[i].end(), buf.begin() + i * len);
    const hid_t type = H5Tcopy(H5T_C_S1);
    H5Tset_size(type, len);
    const hsize_t dims[1] = {m.ids.size()};
    const hid_t space = H5Screate_simple(1, dims, nullptr);
    const hid_t ds = H5Dcreate2(m.file, "actuator_ids", type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    Check(ds >= 0 && H5Dwrite(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data()) >= 0, m.tmp, "write /actuator_ids");
    StringAttr(ds, "units", "1", m.tmp);
    StringAttr(ds, "description", "actuator (node) ids, the columns of strokes_m", m.tmp);
    H5DSset_scale(ds, "actuator_ids");
    H5DSattach_scale(m.strokes, ds, 1);
    H5DSattach_scale(m.strokes, time, 0);
    H5Dclose(ds);
    H5Sclose(space);
    H5Tclose(type);
  }
  const hid_t f64 = H5T_IEEE_F64LE, i32 = H5T_STD_I32LE;
  auto d = [&](const char* name, auto get, const char* units, const char* desc) {
    const auto v = col(get);
    m.Dataset1(name, H5T_NATIVE_DOUBLE, f64, v.data(), units, desc, time);
  };
  auto i = [&](const char* name, auto get, const char* units, const char* desc) {
    const auto v = col(get);
    m.Dataset1(name, H5T_NATIVE_INT, i32, v.data(), units, desc, time);
  };
  d(
      "compass_azimuth_deg", [](const TrackStep& s) { return s.compass_azimuth_deg; }, "deg", "source azimuth from north through east");
  d(
      "model_azimuth_deg", [](const TrackStep& s) { return s.model_azimuth_deg; }, "deg",
      "source azimuth in the model frame, from +x toward +y");
  d(
      "zenith_deg", [](const TrackStep& s) { return s.zenith_deg; }, "deg", "source (apex) zenith angle");
  d(
      "temperature_c", [](const TrackStep& s) { return s.temperature_c; }, "degC", "ambient temperature used for the query");
  d(
      "fd_max_speed_m_s", [](const TrackStep& s) { return s.fd_max_speed_m_s; }, "m/s",
      "largest |S(k+1) - S(k)| / step over the actuators (NaN: last step or refused neighbour)");
  d(
      "analytic_max_speed_m_s", [](const TrackStep& s) { return s.analytic_max_speed_m_s; }, "m/s",
      "largest |dS/dt| of the interpolant at the step");
  d(
      "fd_vs_analytic_m_s", [](const TrackStep& s) { return s.fd_vs_analytic_m_s; }, "m/s",
      "largest |FD - mean of the analytic speeds at both ends| over actuators not crossing the aperture rim");
  i(
      "fd_max_actuator", [](const TrackStep& s) { return s.fd_max_actuator; }, "1", "index into actuator_ids of fd_max_speed (-1: none)");
  i(
      "analytic_max_actuator", [](const TrackStep& s) { return s.analytic_max_actuator; }, "1", "index into actuator_ids (-1: none)");
  i(
      "released_count", [](const TrackStep& s) { return s.released_count; }, "1",
      "distinct released actuators of the contributing entries");
  i(
      "triangle", [](const TrackStep& s) { return s.triangle; }, "1", "layout triangle used (-1: refused)");
  {
    const auto st = col([](const TrackStep& s) { return static_cast<std::int8_t>(s.status); });
    m.Dataset1("status", H5T_NATIVE_INT8, H5T_STD_I8LE, st.data(), "1",
               "interp::QueryStatus: 0 ok, 1 outside cap, 2 outside layout, 3 temperature out of range, 4 invalid, 5 failed entries", time);
    const auto fl = col([](const TrackStep& s) { return s.flags; });
    m.Dataset1("flags", H5T_NATIVE_UINT32, H5T_STD_U32LE, fl.data(), "1",
               "bits: 1 refused, 2 speed limit, 4 stroke limit, 8 released nodes, 16 outside full aperture, 32 rim sliver, "
               "64 triangle change, 128 aperture-rim crossing",
               time);
  }
  H5Dclose(time);
  StringAttr(m.file, "format", "fastcal-trajectory", m.tmp);
  {
    const int version = 1;
    const hid_t space = H5Screate(H5S_SCALAR);
    const hid_t attr = H5Acreate2(m.file, "format_version", H5T_NATIVE_INT, space, H5P_DEFAULT, H5P_DEFAULT);
    H5Awrite(attr, H5T_NATIVE_INT, &version);
    H5Aclose(attr);
    H5Sclose(space);
  }
  StringAttr(m.file, "software_version", software_version, m.tmp);
  StringAttr(m.file, "database", database, m.tmp);
  StringAttr(m.file, "start_utc", start_utc, m.tmp);
  StringAttr(m.file, "summary", summary_json, m.tmp);
  H5Dclose(m.strokes);
  m.strokes = -1;
  Check(H5Fclose(m.file) >= 0, m.tmp, "close");
  m.file = -1;
  std::error_code ec;
  std::filesystem::rename(m.tmp, m.path, ec);
  if (ec) throw std::runtime_error(fmt::format("{}: cannot rename {} to it: {}", m.path, m.tmp, ec.message()));
}

}  // namespace fastcal::tracking
