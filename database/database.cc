#include "database/database.h"

#include "database/fletcher32.h"
#include "database/mapped_memory.h"

#include "database/hdf5_exit.h"
#include "database/temperature_list.h"
#include "geometry/paraboloid.h"
#include "util/file.h"
#include "util/utc_time.h"

#include <hdf5.h>
#include <hdf5_hl.h>
#include <signal.h>
#include <sys/mman.h>
#include <unistd.h>
#include <zlib.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <exception>
#include <filesystem>
#include <functional>
#include <limits>
#include <mutex>
#include <stdexcept>
#include <thread>

#include <fmt/format.h>

namespace fastcal::database {

namespace {

// Version 3 (issue 13): HDF5 dimension scales on the tables, units "1" for every
// dimensionless dataset, the limits as /limits attributes, the derived paraboloid
// numbers and the interpolation scheme as structured attributes, every actuator status
// code in the description. Version 2 (issue 17): every dataset chunked with HDF5's
// Fletcher-32 checksum filter (the stroke and status tables per chunk, the small
// datasets as one chunk), object headers with metadata checksums (file format of HDF5
// 1.8), the actuator stroke range as /base attributes. Version 1 (no checksums) still
// opens; so does version 2.
constexpr int kOldestFormatVersion = 1;
constexpr const char* kFormatName = "fastcal-database";
// A stored stroke may exceed the actuator range by the calibration's own tolerance.
constexpr double kStrokeSlackM = 1e-9;

// The plausibility of a stored stroke (S0 on open, converged strokes in ReadTables): finite
// and inside the header's actuator range widened by kStrokeSlackM; any finite stroke where
// the file records no range (NaN limits).
struct StrokePlausibility {
  explicit StrokePlausibility(const DatabaseHeader& h)
      : min_m(h.stroke_min_m),
        max_m(h.stroke_max_m),
        lo_m(std::isfinite(min_m) ? min_m - kStrokeSlackM : -std::numeric_limits<double>::max()),
        hi_m(std::isfinite(max_m) ? max_m + kStrokeSlackM : std::numeric_limits<double>::max()) {}
  bool Plausible(double s_m) const { return s_m >= lo_m && s_m <= hi_m; }  // false for NaN and +-inf
  // The end of the message "... is {s_m} m": the range for a finite stroke, nothing else.
  std::string Outside(double s_m) const {
    return std::isfinite(s_m) ? fmt::format(", outside the stroke range [{}, {}] m", min_m, max_m) : "";
  }
  double min_m, max_m, lo_m, hi_m;
};

// An HDF5 handle closed on scope exit.
class H5 {
 public:
  H5(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  ~H5() {
    if (id_ >= 0) close_(id_);
  }
  H5(const H5&) = delete;
  H5& operator=(const H5&) = delete;
  operator hid_t() const { return id_; }
  bool ok() const { return id_ >= 0; }
  // Gives up ownership (the caller closes the id).
  hid_t release() {
    const hid_t id = id_;
    id_ = -1;
    return id;
  }

 private:
  hid_t id_;
  herr_t (*close_)(hid_t);
};

// Closes every object still open in `file`, then the file (H5F_CLOSE_STRONG semantics,
// whatever the file's close degree): on an error path (a full disk) HDF5 must not be
// left holding an open file, whose close at exit (H5F__close_cb) crashed. Returns the
// result of H5Fclose (< 0: the final flush failed; the file is closed nevertheless).
herr_t CloseFileAndObjects(hid_t file) {
  const unsigned types = H5F_OBJ_DATASET | H5F_OBJ_GROUP | H5F_OBJ_DATATYPE | H5F_OBJ_ATTR | H5F_OBJ_LOCAL;
  const ssize_t n = H5Fget_obj_count(file, types);
  if (n > 0) {
    std::vector<hid_t> ids(static_cast<size_t>(n));
    const ssize_t got = H5Fget_obj_ids(file, types, static_cast<size_t>(n), ids.data());
    for (ssize_t k = 0; k < got; ++k) {
      switch (H5Iget_type(ids[k])) {
        case H5I_DATASET:
          H5Dclose(ids[k]);
          break;
        case H5I_GROUP:
          H5Gclose(ids[k]);
          break;
        case H5I_DATATYPE:
          H5Tclose(ids[k]);
          break;
        case H5I_ATTR:
          H5Aclose(ids[k]);
          break;
        default:
          break;
      }
    }
  }
  return H5Fclose(file);
}

struct Ctx {
  std::string path;
  void Check(bool ok, const std::string& what) const {
    if (!ok) throw std::runtime_error(fmt::format("{}: HDF5 {} failed (disk full or not writable?)", path, what));
  }
};

void SetStringAttr(const Ctx& c, hid_t obj, const char* name, const std::string& value) {
  H5 type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type, value.empty() ? 1 : value.size());
  H5Tset_strpad(type, H5T_STR_NULLTERM);
  H5 space(H5Screate(H5S_SCALAR), H5Sclose);
  H5 attr(H5Acreate2(obj, name, type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  c.Check(attr.ok(), fmt::format("attribute {}", name));
  const std::string v = value.empty() ? std::string(1, '\0') : value;
  c.Check(H5Awrite(attr, type, v.data()) >= 0, fmt::format("attribute {}", name));
}

void SetDoubleAttr(const Ctx& c, hid_t obj, const char* name, double value) {
  H5 space(H5Screate(H5S_SCALAR), H5Sclose);
  H5 attr(H5Acreate2(obj, name, H5T_NATIVE_DOUBLE, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  c.Check(attr.ok() && H5Awrite(attr, H5T_NATIVE_DOUBLE, &value) >= 0, fmt::format("attribute {}", name));
}

void SetIntAttr(const Ctx& c, hid_t obj, const char* name, int value) {
  H5 space(H5Screate(H5S_SCALAR), H5Sclose);
  H5 attr(H5Acreate2(obj, name, H5T_NATIVE_INT, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  c.Check(attr.ok() && H5Awrite(attr, H5T_NATIVE_INT, &value) >= 0, fmt::format("attribute {}", name));
}

// Creates and writes a dataset; `chunk` (optional) sets the chunks (default: the
// whole dataset as one chunk), deflate_level > 0 (with `chunk`) shuffle + deflate at that
// level; every chunk carries a Fletcher-32 checksum (the last filter), verified by HDF5
// on every read and by ReadTables on its raw reads. A dataset with a zero dimension is
// contiguous (no data, nothing to check).
void WriteDataset(const Ctx& c, hid_t loc, const char* name, hid_t mem_type, hid_t file_type, const std::vector<hsize_t>& dims,
                  const void* data, const char* units, const char* description, const std::vector<hsize_t>& chunk = {},
                  const void* fill = nullptr, int deflate_level = 4) {
  H5 space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), H5Sclose);
  H5 dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  bool empty = false;
  for (hsize_t d : dims) empty = empty || d == 0;
  if (!empty) {
    const std::vector<hsize_t>& ch = chunk.empty() ? dims : chunk;
    H5Pset_chunk(dcpl, static_cast<int>(ch.size()), ch.data());
    if (!chunk.empty() && deflate_level > 0) {
      H5Pset_shuffle(dcpl);
      H5Pset_deflate(dcpl, static_cast<unsigned>(deflate_level));
    }
    c.Check(H5Pset_fletcher32(dcpl) >= 0, fmt::format("checksum filter of {}", name));
  }
  if (fill) H5Pset_fill_value(dcpl, mem_type, fill);
  H5 ds(H5Dcreate2(loc, name, file_type, space, H5P_DEFAULT, dcpl, H5P_DEFAULT), H5Dclose);
  c.Check(ds.ok(), fmt::format("create dataset {}", name));
  if (data) c.Check(H5Dwrite(ds, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) >= 0, fmt::format("write dataset {}", name));
  SetStringAttr(c, ds, "units", units);
  SetStringAttr(c, ds, "description", description);
}

// Makes the datasets `scales` (paths, with their scale names) HDF5 dimension scales and
// attaches them to the dimensions of every dataset of `targets`: dims[d] lists the
// scales of dimension d of a target (several per dimension are allowed), labels[d] its
// label (H5DS of the HDF5 high-level library).
struct ScaleSpec {
  const char* path;
  const char* name;
};
void AttachScales(const Ctx& c, hid_t file, const std::vector<std::string>& targets, const std::vector<std::vector<ScaleSpec>>& dims,
                  const std::vector<const char*>& labels) {
  for (const std::string& t : targets) {
    H5 ds(H5Dopen2(file, t.c_str(), H5P_DEFAULT), H5Dclose);
    c.Check(ds.ok(), fmt::format("open dataset {} for its dimension scales", t));
    for (size_t d = 0; d < dims.size(); ++d) {
      for (const ScaleSpec& sc : dims[d]) {
        H5 scale(H5Dopen2(file, sc.path, H5P_DEFAULT), H5Dclose);
        c.Check(scale.ok(), fmt::format("open dimension scale {}", sc.path));
        if (H5DSis_scale(scale) <= 0) c.Check(H5DSset_scale(scale, sc.name) >= 0, fmt::format("H5DSset_scale {}", sc.path));
        c.Check(H5DSattach_scale(ds, scale, static_cast<unsigned>(d)) >= 0, fmt::format("H5DSattach_scale {} to {}[{}]", sc.path, t, d));
      }
      c.Check(H5DSset_label(ds, static_cast<unsigned>(d), labels[d]) >= 0, fmt::format("H5DSset_label {}[{}]", t, d));
    }
  }
}

}  // namespace

const std::vector<std::string>& ActuatorStatusCodeNames() {
  static const std::vector<std::string> names = {"tracking",   "min_down_tension", "max_down_tension",
                                                 "min_stroke", "max_stroke",       "max_main_stress"};
  return names;
}

std::string LayoutHash(const mesh::Layout& layout, const std::vector<double>& temperatures_c) {
  std::string bytes;
  auto add = [&bytes](const void* p, size_t n) { bytes.append(static_cast<const char*>(p), n); };
  for (const auto& pt : layout.points) add(pt.direction.data(), 3 * sizeof(double));
  for (const auto& t : layout.triangles) add(t.data(), t.size() * sizeof(t[0]));
  add(temperatures_c.data(), temperatures_c.size() * sizeof(double));
  return util::Sha256Hex(bytes);
}

void SkipHdf5TerminationAtExit() { H5dont_atexit(); }

std::vector<std::string> RemoveStaleTemporaries(const std::string& path) {
  namespace fs = std::filesystem;
  const fs::path target(path);
  const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
  std::vector<std::string> removed;
  std::error_code ec;
  for (const std::string& base : {target.filename().string(), target.filename().string() + ".partial"}) {
    const std::string prefix = "." + base + ".tmp";
    for (const auto& entry : fs::directory_iterator(dir, ec)) {
      const std::string name = entry.path().filename().string();
      if (name.compare(0, prefix.size(), prefix) != 0 || name.size() == prefix.size()) continue;
      const std::string pid_text = name.substr(prefix.size());
      if (pid_text.find_first_not_of("0123456789") != std::string::npos) continue;
      const long pid = std::stol(pid_text);
      if (pid == ::getpid() || (::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM)) continue;  // alive
      if (fs::remove(entry.path(), ec)) removed.push_back(entry.path().string());
    }
  }
  return removed;
}

bool WriteOptions::Check(std::string* why) const {
  if (strokes_deflate_level < 0 || strokes_deflate_level > 9) {
    if (why) *why = fmt::format("strokes_deflate_level = {} is not in 0..9 (0: uncompressed, 1..9: zlib level)", strokes_deflate_level);
    return false;
  }
  return true;
}

void WriteDatabase(const std::string& path, const DatabaseHeader& h, const std::vector<EntryRecord>& entries, const WriteOptions& options) {
  namespace fs = std::filesystem;
  if (std::string why; !options.Check(&why)) throw std::invalid_argument("WriteDatabase: " + why);
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  const int nt = static_cast<int>(h.temperatures_c.size());
  const int np = static_cast<int>(h.layout.points.size());
  const int na = static_cast<int>(h.s0_m.size());
  const fs::path target(path);
  const std::string tmp = (target.has_parent_path() ? target.parent_path() : fs::path(".")).string() + "/." + target.filename().string() +
                          fmt::format(".tmp{}", ::getpid());
  Ctx c{path};
  {
    // HDF5 1.8 file format: object headers (and so the attributes) carry checksums.
    H5 fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
    H5Pset_libver_bounds(fapl, H5F_LIBVER_V18, H5F_LIBVER_V18);
    H5Pset_fclose_degree(fapl, H5F_CLOSE_STRONG);
    H5 file(H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl), H5Fclose);
    if (!file.ok()) {
      // H5Fcreate may have created the file before failing (its superblock write on a
      // full disk): never leave it behind.
      ::unlink(tmp.c_str());
      throw std::runtime_error(
          fmt::format("{}: cannot create the database file here (directory missing, not writable or disk full?)", path));
    }
    try {
      std::vector<bool> have(static_cast<size_t>(nt) * np, false);
      for (const auto& e : entries) have[static_cast<size_t>(e.t_index) * np + e.p_index] = true;
      bool complete = true;
      for (bool b : have) complete = complete && b;
      SetStringAttr(c, file, "format", kFormatName);
      SetIntAttr(c, file, "format_version", kFormatVersion);
      SetStringAttr(c, file, "software_version", h.software_version);
      SetStringAttr(c, file, "model_name", h.model_name);
      SetStringAttr(c, file, "model_sha256", h.model_sha256);
      SetStringAttr(c, file, "layout_sha256", h.layout_sha256);
      SetStringAttr(c, file, "created_utc", h.created_utc);
      SetStringAttr(c, file, "finished_utc", complete ? (h.finished_utc.empty() ? util::UtcNow() : h.finished_utc) : "");
      SetIntAttr(c, file, "complete", complete ? 1 : 0);
      SetStringAttr(c, file, "shard", h.shard);
      SetStringAttr(c, file, "description",
                    "FAST open-loop control database: strokes of the 2226 actuators (m, positive toward the sphere "
                    "centre) for every standard paraboloid (apex) and discrete temperature; see fastcal docs/database.md");
      {
        H5 g(H5Gcreate2(file, "base", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
        c.Check(g.ok(), "group base");
        WriteDataset(c, g, "s0_m", H5T_NATIVE_DOUBLE, H5T_IEEE_F64LE, {hsize_t(na)}, h.s0_m.data(), "m",
                     "base-sphere strokes S0 at T0 (positive toward the sphere centre)");
        SetDoubleAttr(c, g, "t0_c", h.t0_c);
        WriteDataset(c, g, "node_positions_m", H5T_NATIVE_DOUBLE, H5T_IEEE_F64LE, {hsize_t(na), 3}, h.node_positions_m.data(), "m",
                     "base-state node positions (origin at the sphere centre, z up)");
        SetDoubleAttr(c, g, "sphere_radius_m", h.sphere_radius_m);
        SetStringAttr(c, g, "paraboloid_convention", h.paraboloid_convention);
        SetDoubleAttr(c, g, "focal_ratio", h.focal_ratio);
        SetDoubleAttr(c, g, "cumcm_focal_fraction", h.cumcm_focal_fraction);
        SetDoubleAttr(c, g, "aperture_diameter_m", h.aperture_diameter_m);
        {
          // The convention as a number too, and the paraboloid it fixes (the same for
          // every pointing): focal length f, vertex offset h, the aperture's half angle.
          geometry::ParaboloidParams pp;
          pp.convention = geometry::ParseParaboloidConvention(h.paraboloid_convention);
          pp.sphere_radius_m = h.sphere_radius_m;
          pp.focal_ratio = h.focal_ratio;
          pp.cumcm_focal_fraction = h.cumcm_focal_fraction;
          pp.aperture_diameter_m = h.aperture_diameter_m;
          const geometry::Paraboloid para(pp, Eigen::Vector3d(0, 0, -1));
          SetIntAttr(c, g, "paraboloid_convention_code", static_cast<int>(pp.convention));
          SetDoubleAttr(c, g, "focal_length_m", para.focal_length_m());
          SetDoubleAttr(c, g, "vertex_offset_m", para.vertex_offset_m());
          SetDoubleAttr(c, g, "aperture_half_angle_deg", std::acos(para.rim_cos()) * 180 / M_PI);
        }
        size_t width = 1;
        for (const auto& id : h.actuator_ids) width = std::max(width, id.size());
        std::string ids(width * na, '\0');
        for (int i = 0; i < na; ++i) std::memcpy(&ids[i * width], h.actuator_ids[i].data(), h.actuator_ids[i].size());
        H5 st(H5Tcopy(H5T_C_S1), H5Tclose);
        H5Tset_size(st, width);
        H5Tset_strpad(st, H5T_STR_NULLPAD);
        WriteDataset(c, g, "actuator_ids", st, st, {hsize_t(na)}, ids.data(), "1",
                     "actuator (= node) ids of the CUMCM data, in table order");
      }
      {
        // The limits (NaN: not recorded, the attribute is left out).
        H5 g(H5Gcreate2(file, "limits", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
        c.Check(g.ok(), "group limits");
        SetStringAttr(c, g, "description",
                      "the model's safety limits the calibration held: actuator stroke range [m], down-cable tension bounds [N], "
                      "main-cable allowable stress [Pa]");
        const std::pair<const char*, double> limits[] = {{"stroke_min_m", h.stroke_min_m},
                                                         {"stroke_max_m", h.stroke_max_m},
                                                         {"down_min_tension_n", h.down_min_tension_n},
                                                         {"down_max_tension_n", h.down_max_tension_n},
                                                         {"main_allowable_stress_pa", h.main_allowable_stress_pa}};
        for (const auto& [name, v] : limits)
          if (std::isfinite(v)) SetDoubleAttr(c, g, name, v);
      }
      {
        H5 g(H5Gcreate2(file, "interpolation", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
        c.Check(g.ok(), "group interpolation");
        const InterpolationScheme& is = h.interpolation;
        SetStringAttr(c, g, "description",
                      "how the table is interpolated (docs/interpolation.md): in space by six-node quadratic spherical triangles "
                      "on gnomonic area coordinates, in temperature by the natural cubic spline; the improved method interpolates "
                      "S_C = S - S0 - S_G(P_i) and adds S0 + S_G(P)");
        SetIntAttr(c, g, "spatial_nodes_per_triangle", is.spatial_nodes_per_triangle);
        SetIntAttr(c, g, "spatial_order", is.spatial_order);
        SetStringAttr(c, g, "area_coordinates", is.area_coordinates);
        SetIntAttr(c, g, "temperature_spline_degree", is.temperature_spline_degree);
        SetDoubleAttr(c, g, "temperature_end_second_derivative", is.temperature_end_second_derivative);
        SetIntAttr(c, g, "improved_subtracts_geometric", is.improved_subtracts_geometric);
      }
      {
        H5 g(H5Gcreate2(file, "layout", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
        c.Check(g.ok(), "group layout");
        WriteDataset(c, g, "temperatures_c", H5T_NATIVE_DOUBLE, H5T_IEEE_F64LE, {hsize_t(nt)}, h.temperatures_c.data(), "degC",
                     "discrete ambient temperatures, strictly increasing (uniform spacing not required)");
        std::vector<std::int32_t> topo;
        for (const auto& t : h.layout.triangles) topo.insert(topo.end(), t.begin(), t.end());
        WriteDataset(c, g, "topology", H5T_NATIVE_INT32, H5T_STD_I32LE, {hsize_t(h.layout.triangles.size()), 6}, topo.data(), "1",
                     "six point ids per spherical triangle: vertices 1, 2, 3 (counterclockwise from outside), then the "
                     "midpoints of edges 1-2, 2-3, 3-1");
        std::vector<double> az(np), ze(np), dir(3 * np);
        for (int p = 0; p < np; ++p) {
          az[p] = h.layout.points[p].azimuth_deg;
          ze[p] = h.layout.points[p].zenith_deg;
          for (int k = 0; k < 3; ++k) dir[3 * p + k] = h.layout.points[p].direction[k];
        }
        WriteDataset(c, g, "azimuth_deg", H5T_NATIVE_DOUBLE, H5T_IEEE_F64LE, {hsize_t(np)}, az.data(), "deg",
                     "source azimuth of each standard paraboloid, from +x toward +y");
        WriteDataset(c, g, "zenith_deg", H5T_NATIVE_DOUBLE, H5T_IEEE_F64LE, {hsize_t(np)}, ze.data(), "deg", "source zenith angle");
        WriteDataset(c, g, "direction", H5T_NATIVE_DOUBLE, H5T_IEEE_F64LE, {hsize_t(np), 3}, dir.data(), "1",
                     "unit paraboloid axis (from the centre away from the source)");
        SetDoubleAttr(c, g, "trajectory_radius_m", h.layout.trajectory_radius_m);
        SetDoubleAttr(c, g, "cap_zenith_deg", h.layout.cap_zenith_deg);
      }
      {
        const double nan = std::numeric_limits<double>::quiet_NaN();
        const std::vector<hsize_t> dims3 = {hsize_t(nt), hsize_t(np), hsize_t(na)};
        // Chunks of 16 entries (~285 KB): few enough for a fast whole-table read, each
        // entry a contiguous hyperslab; a chunk cache that holds a row of chunks.
        const std::vector<hsize_t> chunk3 = {1, hsize_t(std::min(np, 16)), hsize_t(na)};
        WriteDataset(c, file, "strokes_m", H5T_NATIVE_DOUBLE, H5T_IEEE_F64LE, dims3, nullptr, "m",
                     "calibrated strokes [temperature][paraboloid][actuator], positive toward the sphere centre; NaN: not done", chunk3,
                     &nan, options.strokes_deflate_level);
        H5 dapl(H5Pcreate(H5P_DATASET_ACCESS), H5Pclose);
        H5Pset_chunk_cache(dapl, 12421, size_t(64) << 20, 1.0);
        H5 ds(H5Dopen2(file, "strokes_m", dapl), H5Dclose);
        H5 g(H5Gcreate2(file, "entries", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
        c.Check(g.ok(), "group entries");
        const std::int8_t zero8 = 0;
        WriteDataset(c, g, "actuator_status", H5T_NATIVE_INT8, H5T_STD_I8LE, dims3, nullptr, "1",
                     "per actuator: 0 tracking, 1 released at the minimum down-cable tension, 2 released at the maximum "
                     "down-cable tension, 3 released at the minimum stroke, 4 released at the maximum stroke, 5 released for a "
                     "main cable at the allowable stress (one end holds the stress, the other follows it)",
                     chunk3, &zero8);
        {
          std::string codes;
          for (size_t k = 0; k < ActuatorStatusCodeNames().size(); ++k)
            codes += fmt::format("{}{}={}", k ? "," : "", k, ActuatorStatusCodeNames()[k]);
          H5 as_attr(H5Dopen2(g, "actuator_status", H5P_DEFAULT), H5Dclose);
          SetStringAttr(c, as_attr, "codes", codes);
        }
        H5 as(H5Dopen2(g, "actuator_status", dapl), H5Dclose);
        H5 fspace(H5Dget_space(ds), H5Sclose);
        H5 aspace(H5Dget_space(as), H5Sclose);
        const hsize_t count[3] = {1, 1, hsize_t(na)};
        H5 mspace(H5Screate_simple(3, count, nullptr), H5Sclose);
        for (const auto& e : entries) {
          const hsize_t start[3] = {hsize_t(e.t_index), hsize_t(e.p_index), 0};
          H5Sselect_hyperslab(fspace, H5S_SELECT_SET, start, nullptr, count, nullptr);
          c.Check(H5Dwrite(ds, H5T_NATIVE_DOUBLE, mspace, fspace, H5P_DEFAULT, e.strokes_m.data()) >= 0, "write strokes");
          H5Sselect_hyperslab(aspace, H5S_SELECT_SET, start, nullptr, count, nullptr);
          c.Check(H5Dwrite(as, H5T_NATIVE_INT8, mspace, aspace, H5P_DEFAULT, e.actuator_status.data()) >= 0, "write status");
        }
        const size_t n2 = static_cast<size_t>(nt) * np;
        auto table = [&](const char* name, auto get, hid_t mt, hid_t ft, const char* units, const char* desc) {
          using T = decltype(get(EntryRecord{}));
          std::vector<T> v(n2, T{});
          for (const auto& e : entries) v[static_cast<size_t>(e.t_index) * np + e.p_index] = get(e);
          WriteDataset(c, g, name, mt, ft, {hsize_t(nt), hsize_t(np)}, v.data(), units, desc);
        };
        table(
            "status", [](const EntryRecord& e) { return static_cast<std::int8_t>(e.status); }, H5T_NATIVE_INT8, H5T_STD_I8LE, "1",
            "0 pending, 1 converged, 2 failed (never stored as converged)");
        table(
            "iterations", [](const EntryRecord& e) { return e.iterations; }, H5T_NATIVE_INT32, H5T_STD_I32LE, "1", "Newton iterations");
        table(
            "attempts", [](const EntryRecord& e) { return e.attempts; }, H5T_NATIVE_INT32, H5T_STD_I32LE, "1", "calibration attempts");
        table(
            "released_count", [](const EntryRecord& e) { return e.released_count; }, H5T_NATIVE_INT32, H5T_STD_I32LE, "1",
            "nodes released from tracking (held at a safety limit)");
        table(
            "safe", [](const EntryRecord& e) { return e.safe; }, H5T_NATIVE_INT8, H5T_STD_I8LE, "1", "1 if every safety limit holds");
        const struct {
          const char* name;
          double EntryRecord::*field;
          const char* units;
          const char* desc;
        } fields[] = {
            {"shape_rms_m", &EntryRecord::shape_rms_m, "m", "shape RMS over the aperture nodes"},
            {"shape_rms_tracking_m", &EntryRecord::shape_rms_tracking_m, "m", "shape RMS over the tracking aperture nodes"},
            {"max_shape_error_m", &EntryRecord::max_shape_error_m, "m", "largest shape error of a tracking node"},
            {"equilibrium_residual_n", &EntryRecord::equilibrium_residual_n, "N", "final equilibrium residual (max norm)"},
            {"min_down_tension_n", &EntryRecord::min_down_tension_n, "N", "smallest down-cable tension"},
            {"max_down_tension_n", &EntryRecord::max_down_tension_n, "N", "largest down-cable tension"},
            {"min_main_stress_pa", &EntryRecord::min_main_stress_pa, "Pa", "smallest main-cable stress"},
            {"max_main_stress_pa", &EntryRecord::max_main_stress_pa, "Pa", "largest main-cable stress"},
            {"min_stroke_m", &EntryRecord::min_stroke_m, "m", "smallest stroke"},
            {"max_stroke_m", &EntryRecord::max_stroke_m, "m", "largest stroke"},
            {"verification_m", &EntryRecord::verification_m, "m", "independent forward solve vs calibrated shape (max)"},
            {"time_s", &EntryRecord::time_s, "s", "calibration wall time"},
        };
        for (const auto& f : fields) {
          std::vector<double> v(n2, std::numeric_limits<double>::quiet_NaN());
          for (const auto& e : entries) v[static_cast<size_t>(e.t_index) * np + e.p_index] = e.*(f.field);
          WriteDataset(c, g, f.name, H5T_NATIVE_DOUBLE, H5T_IEEE_F64LE, {hsize_t(nt), hsize_t(np)}, v.data(), f.units, f.desc);
        }
      }
      {
        H5 g(H5Gcreate2(file, "provenance", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
        c.Check(g.ok(), "group provenance");
        SetStringAttr(c, g, "model_text", h.model_text);
        SetStringAttr(c, g, "build_options", h.build_options_json);
        SetStringAttr(c, g, "host", h.host);
      }
      {
        // Dimension scales: temperature, paraboloid (azimuth and zenith), actuator.
        const ScaleSpec temp{"layout/temperatures_c", "temperature_c"}, az{"layout/azimuth_deg", "azimuth_deg"},
            zen{"layout/zenith_deg", "zenith_deg"}, act{"base/actuator_ids", "actuator_id"};
        AttachScales(c, file, {"strokes_m", "entries/actuator_status"}, {{temp}, {az, zen}, {act}},
                     {"temperature", "paraboloid", "actuator"});
        std::vector<std::string> tables = {"entries/status", "entries/iterations", "entries/attempts", "entries/released_count",
                                           "entries/safe"};
        for (const char* f :
             {"shape_rms_m", "shape_rms_tracking_m", "max_shape_error_m", "equilibrium_residual_n", "min_down_tension_n",
              "max_down_tension_n", "min_main_stress_pa", "max_main_stress_pa", "min_stroke_m", "max_stroke_m", "verification_m", "time_s"})
          tables.push_back(std::string("entries/") + f);
        AttachScales(c, file, tables, {{temp}, {az, zen}}, {"temperature", "paraboloid"});
        AttachScales(c, file, {"base/s0_m", "base/node_positions_m"}, {{act}}, {"actuator"});
        AttachScales(c, file, {"layout/direction"}, {{az, zen}}, {"paraboloid"});
      }
      c.Check(H5Fflush(file, H5F_SCOPE_GLOBAL) >= 0, "flush");
    } catch (...) {
      CloseFileAndObjects(file.release());
      ::unlink(tmp.c_str());
      throw;
    }
    // The close writes the last metadata: a failure here (a full disk) is a failed write.
    if (CloseFileAndObjects(file.release()) < 0) {
      ::unlink(tmp.c_str());
      throw std::runtime_error(fmt::format("{}: HDF5 close (the final metadata write) failed (disk full or not writable?)", path));
    }
  }
  // fsync then rename over the target.
  if (FILE* f = std::fopen(tmp.c_str(), "rb")) {
    const int synced = ::fsync(fileno(f));
    std::fclose(f);
    if (synced != 0) {
      const int err = errno;
      ::unlink(tmp.c_str());
      throw std::runtime_error(fmt::format("{}: fsync of the new database failed ({})", path, std::strerror(err)));
    }
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    ::unlink(tmp.c_str());
    throw std::runtime_error(fmt::format("{}: cannot replace the database file ({})", path, std::strerror(errno)));
  }
}

namespace {

struct Reader {
  std::string path;
  hid_t file;
  [[noreturn]] void Fail(const std::string& what) const {
    throw std::runtime_error(fmt::format("{}: not a valid fastcal database: {}", path, what));
  }
  std::string StringAttr(hid_t obj, const char* name) const {
    if (H5Aexists(obj, name) <= 0) Fail(fmt::format("attribute '{}' missing", name));
    H5 attr(H5Aopen(obj, name, H5P_DEFAULT), H5Aclose);
    H5 type(H5Aget_type(attr), H5Tclose);
    if (H5Tget_class(type) != H5T_STRING || H5Tis_variable_str(type) > 0) Fail(fmt::format("attribute '{}' is not a fixed string", name));
    const size_t n = H5Tget_size(type);
    std::string s(n, '\0');
    if (H5Aread(attr, type, s.data()) < 0) Fail(fmt::format("attribute '{}' unreadable", name));
    s.resize(std::strlen(s.c_str()));
    return s;
  }
  int IntAttr(hid_t obj, const char* name) const {
    if (H5Aexists(obj, name) <= 0) Fail(fmt::format("attribute '{}' missing", name));
    H5 attr(H5Aopen(obj, name, H5P_DEFAULT), H5Aclose);
    int v = 0;
    if (H5Aread(attr, H5T_NATIVE_INT, &v) < 0) Fail(fmt::format("attribute '{}' unreadable", name));
    return v;
  }
  double DoubleAttr(hid_t obj, const char* name) const {
    if (H5Aexists(obj, name) <= 0) Fail(fmt::format("attribute '{}' missing", name));
    H5 attr(H5Aopen(obj, name, H5P_DEFAULT), H5Aclose);
    double v = 0;
    if (H5Aread(attr, H5T_NATIVE_DOUBLE, &v) < 0) Fail(fmt::format("attribute '{}' unreadable", name));
    return v;
  }
  std::vector<hsize_t> Dims(const char* name) const {
    if (H5Lexists(file, name, H5P_DEFAULT) <= 0) Fail(fmt::format("dataset '{}' missing", name));
    H5 ds(H5Dopen2(file, name, H5P_DEFAULT), H5Dclose);
    if (!ds.ok()) Fail(fmt::format("dataset '{}' unreadable", name));
    H5 sp(H5Dget_space(ds), H5Sclose);
    const int rank = H5Sget_simple_extent_ndims(sp);
    std::vector<hsize_t> d(rank > 0 ? rank : 0);
    if (rank > 0) H5Sget_simple_extent_dims(sp, d.data(), nullptr);
    return d;
  }
  template <class T>
  std::vector<T> Read(const char* name, hid_t mem_type, const std::vector<hsize_t>& expect) const {
    const auto d = Dims(name);
    if (d != expect) {
      std::string got, want;
      for (auto x : d) got += fmt::format("{} ", x);
      for (auto x : expect) want += fmt::format("{} ", x);
      Fail(fmt::format("dataset '{}' has shape [{}], expected [{}]", name, got, want));
    }
    size_t n = 1;
    for (auto x : d) n *= x;
    std::vector<T> v(n);
    H5 ds(H5Dopen2(file, name, H5P_DEFAULT), H5Dclose);
    if (H5Dread(ds, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()) < 0) Fail(fmt::format("dataset '{}' is corrupt", name));
    return v;
  }
};

}  // namespace

Database ReadDatabase(const std::string& path, bool load_tables) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  if (!std::filesystem::exists(path)) throw std::runtime_error(fmt::format("{}: no such database file", path));
  if (H5Fis_hdf5(path.c_str()) <= 0) throw std::runtime_error(fmt::format("{}: not an HDF5 file (or corrupt)", path));
  H5 file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (!file.ok()) throw std::runtime_error(fmt::format("{}: cannot open the HDF5 file (corrupt?)", path));
  Reader r{path, file};
  Database db;
  DatabaseHeader& h = db.header;
  if (r.StringAttr(file, "format") != kFormatName) r.Fail("the 'format' attribute is not fastcal-database");
  db.format_version = r.IntAttr(file, "format_version");
  if (db.format_version < kOldestFormatVersion || db.format_version > kFormatVersion)
    throw std::runtime_error(fmt::format("{}: database format version {} is not supported (this fastcal reads versions {} to {})", path,
                                         db.format_version, kOldestFormatVersion, kFormatVersion));
  h.software_version = r.StringAttr(file, "software_version");
  h.model_name = r.StringAttr(file, "model_name");
  h.model_sha256 = r.StringAttr(file, "model_sha256");
  h.layout_sha256 = r.StringAttr(file, "layout_sha256");
  h.created_utc = r.StringAttr(file, "created_utc");
  h.finished_utc = r.StringAttr(file, "finished_utc");
  h.shard = r.StringAttr(file, "shard");
  db.complete = r.IntAttr(file, "complete") == 1;
  const auto na_d = r.Dims("base/s0_m");
  const auto nt_d = r.Dims("layout/temperatures_c");
  const auto np_d = r.Dims("layout/azimuth_deg");
  const auto tri_d = r.Dims("layout/topology");
  if (na_d.size() != 1 || nt_d.size() != 1 || np_d.size() != 1 || tri_d.size() != 2 || tri_d[1] != 6)
    r.Fail("base/layout datasets have wrong ranks");
  const hsize_t na = na_d[0], nt = nt_d[0], np = np_d[0], ntri = tri_d[0];
  db.num_actuators = static_cast<int>(na);
  db.num_temperatures = static_cast<int>(nt);
  db.num_points = static_cast<int>(np);
  h.s0_m = r.Read<double>("base/s0_m", H5T_NATIVE_DOUBLE, {na});
  {
    H5 g(H5Gopen2(file, "base", H5P_DEFAULT), H5Gclose);
    h.t0_c = r.DoubleAttr(g, "t0_c");
    h.sphere_radius_m = r.DoubleAttr(g, "sphere_radius_m");
    h.paraboloid_convention = r.StringAttr(g, "paraboloid_convention");
    h.focal_ratio = r.DoubleAttr(g, "focal_ratio");
    h.cumcm_focal_fraction = r.DoubleAttr(g, "cumcm_focal_fraction");
    h.aperture_diameter_m = r.DoubleAttr(g, "aperture_diameter_m");
    if (db.format_version == 2 && H5Aexists(g, "stroke_min_m") > 0) {
      h.stroke_min_m = r.DoubleAttr(g, "stroke_min_m");
      h.stroke_max_m = r.DoubleAttr(g, "stroke_max_m");
      if (!(h.stroke_min_m < h.stroke_max_m)) r.Fail(fmt::format("base: stroke range [{}, {}] m is empty", h.stroke_min_m, h.stroke_max_m));
    }
    H5 ds(H5Dopen2(file, "base/actuator_ids", H5P_DEFAULT), H5Dclose);
    H5 type(H5Dget_type(ds), H5Tclose);
    const size_t width = H5Tget_size(type);
    std::string ids(width * na, '\0');
    if (r.Dims("base/actuator_ids") != std::vector<hsize_t>{na} || H5Dread(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, ids.data()) < 0)
      r.Fail("base/actuator_ids unreadable");
    for (hsize_t i = 0; i < na; ++i) h.actuator_ids.emplace_back(std::string(ids.data() + i * width, width).c_str());
  }
  if (db.format_version >= 3) {
    // The limits (an attribute left out: not recorded) and the interpolation scheme.
    H5 g(H5Gopen2(file, "limits", H5P_DEFAULT), H5Gclose);
    if (!g.ok()) r.Fail("group 'limits' missing");
    for (const auto& [name, v] : {std::pair<const char*, double*>{"stroke_min_m", &h.stroke_min_m},
                                  {"stroke_max_m", &h.stroke_max_m},
                                  {"down_min_tension_n", &h.down_min_tension_n},
                                  {"down_max_tension_n", &h.down_max_tension_n},
                                  {"main_allowable_stress_pa", &h.main_allowable_stress_pa}})
      if (H5Aexists(g, name) > 0) *v = r.DoubleAttr(g, name);
    if (std::isfinite(h.stroke_min_m) != std::isfinite(h.stroke_max_m) ||
        (std::isfinite(h.stroke_min_m) && !(h.stroke_min_m < h.stroke_max_m)))
      r.Fail(fmt::format("limits: stroke range [{}, {}] m is empty or half given", h.stroke_min_m, h.stroke_max_m));
    H5 gi(H5Gopen2(file, "interpolation", H5P_DEFAULT), H5Gclose);
    if (!gi.ok()) r.Fail("group 'interpolation' missing");
    InterpolationScheme& is = h.interpolation;
    is.spatial_nodes_per_triangle = r.IntAttr(gi, "spatial_nodes_per_triangle");
    is.spatial_order = r.IntAttr(gi, "spatial_order");
    is.area_coordinates = r.StringAttr(gi, "area_coordinates");
    is.temperature_spline_degree = r.IntAttr(gi, "temperature_spline_degree");
    is.temperature_end_second_derivative = r.DoubleAttr(gi, "temperature_end_second_derivative");
    is.improved_subtracts_geometric = r.IntAttr(gi, "improved_subtracts_geometric");
  }
  h.node_positions_m = r.Read<double>("base/node_positions_m", H5T_NATIVE_DOUBLE, {na, 3});
  h.temperatures_c = r.Read<double>("layout/temperatures_c", H5T_NATIVE_DOUBLE, {nt});
  const auto topo = r.Read<std::int32_t>("layout/topology", H5T_NATIVE_INT32, {ntri, 6});
  const auto az = r.Read<double>("layout/azimuth_deg", H5T_NATIVE_DOUBLE, {np});
  const auto ze = r.Read<double>("layout/zenith_deg", H5T_NATIVE_DOUBLE, {np});
  const auto dir = r.Read<double>("layout/direction", H5T_NATIVE_DOUBLE, {np, 3});
  {
    H5 g(H5Gopen2(file, "layout", H5P_DEFAULT), H5Gclose);
    h.layout.trajectory_radius_m = r.DoubleAttr(g, "trajectory_radius_m");
    h.layout.cap_zenith_deg = r.DoubleAttr(g, "cap_zenith_deg");
  }
  h.layout.points.resize(np);
  for (hsize_t p = 0; p < np; ++p) {
    h.layout.points[p].azimuth_deg = az[p];
    h.layout.points[p].zenith_deg = ze[p];
    h.layout.points[p].direction = Eigen::Vector3d(dir[3 * p], dir[3 * p + 1], dir[3 * p + 2]);
  }
  h.layout.triangles.resize(ntri);
  for (hsize_t t = 0; t < ntri; ++t)
    for (int k = 0; k < 6; ++k) {
      const int id = topo[6 * t + k];
      if (id < 0 || static_cast<hsize_t>(id) >= np) r.Fail(fmt::format("topology row {} refers to point {} (have {})", t, id, np));
      h.layout.triangles[t][k] = id;
    }
  {
    H5 g(H5Gopen2(file, "provenance", H5P_DEFAULT), H5Gclose);
    if (!g.ok()) r.Fail("group 'provenance' missing");
    h.model_text = r.StringAttr(g, "model_text");
    h.build_options_json = r.StringAttr(g, "build_options");
    h.host = r.StringAttr(g, "host");
  }
  // Plausibility: the base strokes, the temperature list and the layout's hash.
  const StrokePlausibility plausibility(h);
  for (hsize_t a = 0; a < na; ++a)
    if (!plausibility.Plausible(h.s0_m[a]))
      r.Fail(fmt::format("dataset 'base/s0_m' is corrupt: S0 of actuator {} ({}) is {} m{}", a, h.actuator_ids[a], h.s0_m[a],
                         plausibility.Outside(h.s0_m[a])));
  if (std::string why;
      !CheckTemperatureList(h.temperatures_c, -std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(), &why))
    r.Fail("dataset 'layout/temperatures_c' is corrupt: " + why);
  if (const std::string hash = LayoutHash(h.layout, h.temperatures_c); hash != h.layout_sha256)
    r.Fail(fmt::format("the layout tables or 'layout/temperatures_c' do not match the layout_sha256 attribute (recomputed {}, stored {})",
                       hash, h.layout_sha256));
  const auto st = r.Read<std::int8_t>("entries/status", H5T_NATIVE_INT8, {nt, np});
  db.status.resize(st.size());
  for (size_t k = 0; k < st.size(); ++k) {
    if (st[k] < 0 || st[k] > 2) r.Fail(fmt::format("entries/status holds {} at index {}", st[k], k));
    db.status[k] = static_cast<EntryStatus>(st[k]);
  }
  db.reports.resize(st.size());
  {
    const auto it = r.Read<std::int32_t>("entries/iterations", H5T_NATIVE_INT32, {nt, np});
    const auto at = r.Read<std::int32_t>("entries/attempts", H5T_NATIVE_INT32, {nt, np});
    const auto rc = r.Read<std::int32_t>("entries/released_count", H5T_NATIVE_INT32, {nt, np});
    const auto sf = r.Read<std::int8_t>("entries/safe", H5T_NATIVE_INT8, {nt, np});
    const struct {
      const char* name;
      double EntryRecord::*field;
    } fields[] = {{"entries/shape_rms_m", &EntryRecord::shape_rms_m},
                  {"entries/shape_rms_tracking_m", &EntryRecord::shape_rms_tracking_m},
                  {"entries/max_shape_error_m", &EntryRecord::max_shape_error_m},
                  {"entries/equilibrium_residual_n", &EntryRecord::equilibrium_residual_n},
                  {"entries/min_down_tension_n", &EntryRecord::min_down_tension_n},
                  {"entries/max_down_tension_n", &EntryRecord::max_down_tension_n},
                  {"entries/min_main_stress_pa", &EntryRecord::min_main_stress_pa},
                  {"entries/max_main_stress_pa", &EntryRecord::max_main_stress_pa},
                  {"entries/min_stroke_m", &EntryRecord::min_stroke_m},
                  {"entries/max_stroke_m", &EntryRecord::max_stroke_m},
                  {"entries/verification_m", &EntryRecord::verification_m},
                  {"entries/time_s", &EntryRecord::time_s}};
    for (size_t k = 0; k < st.size(); ++k) {
      EntryRecord& e = db.reports[k];
      e.t_index = static_cast<int>(k / np);
      e.p_index = static_cast<int>(k % np);
      e.status = db.status[k];
      e.iterations = it[k];
      e.attempts = at[k];
      e.released_count = rc[k];
      e.safe = sf[k];
    }
    for (const auto& f : fields) {
      const auto v = r.Read<double>(f.name, H5T_NATIVE_DOUBLE, {nt, np});
      for (size_t k = 0; k < st.size(); ++k) db.reports[k].*(f.field) = v[k];
    }
  }
  if (r.Dims("strokes_m") != std::vector<hsize_t>{nt, np, na}) r.Fail("dataset 'strokes_m' does not have the shape [T][P][A]");
  if (r.Dims("entries/actuator_status") != std::vector<hsize_t>{nt, np, na})
    r.Fail("dataset 'entries/actuator_status' does not have the shape [T][P][A]");
  if (load_tables) {
    db.strokes_m.resize(static_cast<size_t>(nt) * np * na);
    db.actuator_status.resize(db.strokes_m.size());
    ReadTables(path, db, db.strokes_m.data(), db.actuator_status.data(), nullptr);
  }
  return db;
}

bool TableReadOptions::Check(std::string* why) const {
  if (threads >= 0) return true;
  if (why) *why = fmt::format("threads must be >= 0 (0: all cores), got {}", threads);
  return false;
}

namespace {

// madvise(advice) over the whole pages covering [p, p + bytes); its result is ignored
// (the callers' advice only saves faults).
[[maybe_unused]] void AdvisePages(const void* p, size_t bytes, int advice) {
  const uintptr_t page = 4096, a = reinterpret_cast<uintptr_t>(p) & ~(page - 1);
  const uintptr_t b = (reinterpret_cast<uintptr_t>(p) + bytes + page - 1) & ~(page - 1);
  ::madvise(reinterpret_cast<void*>(a), b - a, advice);
}

}  // namespace

void PrefaultForWrite(void* p, size_t bytes) {
#ifdef MADV_POPULATE_WRITE
  AdvisePages(p, bytes, MADV_POPULATE_WRITE);
#else
  (void)p, (void)bytes;
#endif
}

namespace {

// Maps the file pages of [p, p + bytes) (already in the page cache: minor faults) in one
// call (MADV_POPULATE_READ, Linux 5.14+) instead of a fault per fault-around window; a
// no-op where unsupported or if it fails (the reads then fault as usual).
void PrefaultForRead(const void* p, size_t bytes) {
#ifdef MADV_POPULATE_READ
  AdvisePages(p, bytes, MADV_POPULATE_READ);
#else
  (void)p, (void)bytes;
#endif
}

// Reads all of [buf, buf + n) at file offset `offset`; false on an error or end of file.
bool PreadFull(int fd, void* buf, size_t n, off_t offset) {
  auto* p = static_cast<char*>(buf);
  while (n > 0) {
    const ssize_t got = ::pread(fd, p, n, offset);
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0) return false;
    p += got, n -= static_cast<size_t>(got), offset += got;
  }
  return true;
}

// One of the two [T][P][A] tables, read block by block (a block: points [p0, p1) at
// every temperature). Fast path: the chunks are [1][c][A] rows, the file type is the
// native one and the filters are shuffle, deflate and/or Fletcher-32: the chunk's bytes
// are read raw and decoded by the calling worker. A chunk with no filter but the
// checksum (the default database) is read straight into its final place by pread on the
// file's descriptor, outside the HDF5 lock (only its index lookup is under the lock),
// and its checksum verified there; other raw chunks by H5Dread_chunk under the lock.
// Otherwise H5Dread of the block's hyperslab (HDF5 decodes, serialised).
class TableReader {
 public:
  TableReader(const std::string& path, hid_t file, const char* name, hid_t native, int nt, int np, int na)
      : path_(path), name_(name), native_(native), nt_(nt), np_(np), na_(na), ds_(H5Dopen2(file, name, H5P_DEFAULT), H5Dclose) {
    if (!ds_.ok()) Fail("cannot open the dataset");
    esize_ = H5Tget_size(native);
    H5 ftype(H5Dget_type(ds_), H5Tclose);
    H5 dcpl(H5Dget_create_plist(ds_), H5Pclose);
    fill_.assign(esize_, 0);
    H5D_fill_value_t fstat;
    if (H5Pfill_value_defined(dcpl, &fstat) >= 0 && fstat != H5D_FILL_VALUE_UNDEFINED) H5Pget_fill_value(dcpl, native, fill_.data());
    bool raw = H5Tequal(ftype, native) > 0 && H5Pget_layout(dcpl) == H5D_CHUNKED;
    if (raw) {
      hsize_t cdims[3] = {0, 0, 0};
      raw = H5Pget_chunk(dcpl, 3, cdims) == 3 && cdims[0] == 1 && cdims[2] == static_cast<hsize_t>(na) && cdims[1] >= 1;
      chunk_points_ = raw ? static_cast<int>(cdims[1]) : 0;
    }
    const int nf = H5Pget_nfilters(dcpl);
    for (int i = 0; i < nf; ++i) {
      unsigned flags = 0, cd[8] = {0};
      size_t ncd = 8;
      char fname[64] = {0};
      const H5Z_filter_t id = H5Pget_filter2(dcpl, static_cast<unsigned>(i), &flags, &ncd, cd, sizeof fname, fname, nullptr);
      filters_.push_back(id);
      if (!filter_names_.empty()) filter_names_ += "+";
      if (id == H5Z_FILTER_DEFLATE)
        filter_names_ += fmt::format("deflate({})", ncd > 0 ? cd[0] : 0);
      else if (id == H5Z_FILTER_SHUFFLE)
        filter_names_ += "shuffle";
      else if (id == H5Z_FILTER_FLETCHER32)
        filter_names_ += "fletcher32";
      else {
        filter_names_ += fname[0] ? fname : fmt::format("filter {}", id);
        raw = false;
      }
    }
    if (filter_names_.empty()) filter_names_ = "none";
    raw_ = raw;
    fletcher_only_ = filters_.size() == 1 && filters_[0] == H5Z_FILTER_FLETCHER32;
    if (raw_ && (filters_.empty() || fletcher_only_) && np >= chunk_points_) SetUpDirectReads(file);
  }
  bool raw() const { return raw_; }
  bool direct() const { return fd_ >= 0; }
  int fd() const { return fd_; }
  // The dataset's fill value as one element (native type).
  const std::vector<char>& fill() const { return fill_; }
  // Mapped reading (only if direct()): the block's rows of every temperature as
  // pointers into `map` (the file mapped whole) at (*rows)[t * P + p], each chunk's
  // Fletcher-32 verified in place with ReadBlock's checks and messages; the rows of a
  // chunk never written point to fill_row.
  void MapBlock(int p0, int p1, const FileMapping& map, std::vector<const unsigned char*>* rows, const double* fill_row,
                std::mutex& h5_lock) const {
    const size_t row_bytes = static_cast<size_t>(na_) * esize_, chunk_bytes = static_cast<size_t>(chunk_points_) * row_bytes;
    for (int t = 0; t < nt_; ++t) {
      const auto* fill = reinterpret_cast<const unsigned char*>(fill_row);
      const unsigned char** out = rows->data() + static_cast<size_t>(t) * np_ + p0;
      const hsize_t offset[3] = {hsize_t(t), hsize_t(p0), 0};
      unsigned info_mask = 0;
      haddr_t addr = HADDR_UNDEF;
      hsize_t nbytes = 0;
      {
        std::lock_guard<std::mutex> lock(h5_lock);
        if (H5Dget_chunk_info_by_coord(ds_, offset, &info_mask, &addr, &nbytes) < 0)
          Fail(ChunkWhat(t, p0, "has an unreadable index entry (truncated file?)"));
      }
      if (addr == HADDR_UNDEF || nbytes == 0) {  // never written: the fill value
        for (int i = 0; i < p1 - p0; ++i) out[i] = fill;
        continue;
      }
      const bool summed = fletcher_only_ && !(info_mask & 1u);  // bit 0 set: the checksum was skipped
      if (nbytes != chunk_bytes + (summed ? 4 : 0)) Fail(ChunkWhat(t, p0, "has the wrong size"));
      const hsize_t at = base_ + addr;
      if (at > map.size() || nbytes > map.size() - at) Fail(ChunkWhat(t, p0, "unreadable (truncated file?)"));
      const unsigned char* c = map.data() + at;
      PrefaultForRead(c, nbytes);
      if (summed) {
        const unsigned char* tail = c + chunk_bytes;
        const std::uint32_t stored = static_cast<std::uint32_t>(tail[0]) | static_cast<std::uint32_t>(tail[1]) << 8 |
                                     static_cast<std::uint32_t>(tail[2]) << 16 | static_cast<std::uint32_t>(tail[3]) << 24;
        if (stored != Fletcher32(c, chunk_bytes)) Fail(ChunkWhat(t, p0, "fails its Fletcher-32 checksum"));
      }
      for (int i = 0; i < p1 - p0; ++i) out[i] = c + static_cast<size_t>(i) * row_bytes;
    }
  }
  int chunk_points() const { return chunk_points_; }
  const std::string& filters() const { return filter_names_; }
  // The block's rows for every temperature into dst[t * t_stride + i * A] (i < p1 - p0).
  // use_raw (only if raw()) needs p0 on a chunk boundary and p1 - p0 <= chunk_points.
  void ReadBlock(int p0, int p1, void* dst, size_t t_stride, std::mutex& h5_lock, std::vector<unsigned char>* raw_buf,
                 std::vector<unsigned char>* tmp_buf, bool use_raw) const {
    char* out = static_cast<char*>(dst);
    const size_t row_bytes = static_cast<size_t>(p1 - p0) * na_ * esize_;
    if (!use_raw) {
      std::lock_guard<std::mutex> lock(h5_lock);
      const hsize_t mdims[3] = {hsize_t(nt_), t_stride / na_, hsize_t(na_)};
      const hsize_t mstart[3] = {0, 0, 0}, fstart[3] = {0, hsize_t(p0), 0}, count[3] = {hsize_t(nt_), hsize_t(p1 - p0), hsize_t(na_)};
      H5 mspace(H5Screate_simple(3, mdims, nullptr), H5Sclose);
      H5 fspace(H5Dget_space(ds_), H5Sclose);
      if (H5Sselect_hyperslab(mspace, H5S_SELECT_SET, mstart, nullptr, count, nullptr) < 0 ||
          H5Sselect_hyperslab(fspace, H5S_SELECT_SET, fstart, nullptr, count, nullptr) < 0 ||
          H5Dread(ds_, native_, mspace, fspace, H5P_DEFAULT, out) < 0)
        Fail(fmt::format("points {}..{} unreadable", p0, p1 - 1));
      return;
    }
    const size_t chunk_bytes = static_cast<size_t>(chunk_points_) * na_ * esize_;
    for (int t = 0; t < nt_; ++t) {
      char* row = out + t * t_stride * esize_;
      PrefaultForWrite(row, row_bytes);
      const hsize_t offset[3] = {hsize_t(t), hsize_t(p0), 0};
      hsize_t nbytes = 0;
      uint32_t mask = 0;
      if (fd_ >= 0 && row_bytes == chunk_bytes) {
        // Straight into the destination: the index lookup under the lock, the read and
        // the checksum outside it (pread does not move a shared file position).
        unsigned info_mask = 0;
        haddr_t addr = HADDR_UNDEF;
        {
          std::lock_guard<std::mutex> lock(h5_lock);
          if (H5Dget_chunk_info_by_coord(ds_, offset, &info_mask, &addr, &nbytes) < 0)
            Fail(ChunkWhat(t, p0, "has an unreadable index entry (truncated file?)"));
        }
        if (addr == HADDR_UNDEF || nbytes == 0) {  // never written: the fill value
          for (size_t k = 0; k < row_bytes; k += esize_) std::memcpy(row + k, fill_.data(), esize_);
          continue;
        }
        const bool summed = fletcher_only_ && !(info_mask & 1u);  // bit 0 set: the checksum was skipped
        if (nbytes != chunk_bytes + (summed ? 4 : 0)) Fail(ChunkWhat(t, p0, "has the wrong size"));
        unsigned char tail[4];
        const off_t at = static_cast<off_t>(base_ + addr);
        if (!PreadFull(fd_, row, chunk_bytes, at) || (summed && !PreadFull(fd_, tail, 4, at + static_cast<off_t>(chunk_bytes))))
          Fail(ChunkWhat(t, p0, "unreadable (truncated file?)"));
        if (summed) {
          const std::uint32_t stored = static_cast<std::uint32_t>(tail[0]) | static_cast<std::uint32_t>(tail[1]) << 8 |
                                       static_cast<std::uint32_t>(tail[2]) << 16 | static_cast<std::uint32_t>(tail[3]) << 24;
          if (stored != Fletcher32(row, chunk_bytes)) Fail(ChunkWhat(t, p0, "fails its Fletcher-32 checksum"));
        }
        continue;
      }
      {
        std::lock_guard<std::mutex> lock(h5_lock);
        // Success with an undefined address: a chunk never written (a partial file).
        unsigned info_mask = 0;
        haddr_t addr = HADDR_UNDEF;
        if (H5Dget_chunk_info_by_coord(ds_, offset, &info_mask, &addr, &nbytes) < 0)
          Fail(ChunkWhat(t, p0, "has an unreadable index entry (truncated file?)"));
        if (addr == HADDR_UNDEF) nbytes = 0;
        if (nbytes > 0 && filters_.empty() && nbytes == chunk_bytes && row_bytes == chunk_bytes) {
          // Unfiltered and whole: straight into the destination.
          if (H5Dread_chunk(ds_, H5P_DEFAULT, offset, &mask, row) < 0) Fail(ChunkWhat(t, p0, "unreadable (truncated file?)"));
          continue;
        }
        if (nbytes > 0) {
          raw_buf->resize(nbytes);
          if (H5Dread_chunk(ds_, H5P_DEFAULT, offset, &mask, raw_buf->data()) < 0) Fail(ChunkWhat(t, p0, "unreadable (truncated file?)"));
        }
      }
      if (nbytes == 0) {  // never written: the fill value
        for (size_t k = 0; k < row_bytes; k += esize_) std::memcpy(row + k, fill_.data(), esize_);
        continue;
      }
      // Undo the filters in reverse order (a set mask bit: the filter was skipped).
      const unsigned char* cur = raw_buf->data();
      size_t cur_size = nbytes;
      bool in_tmp = false;
      for (int i = static_cast<int>(filters_.size()) - 1; i >= 0; --i) {
        if (mask & (1u << i)) continue;
        if (filters_[i] == H5Z_FILTER_FLETCHER32) {  // the checksum: the chunk's last 4 bytes, little-endian
          if (cur_size < 4) Fail(ChunkWhat(t, p0, "is too short for its checksum"));
          cur_size -= 4;
          const std::uint32_t stored = static_cast<std::uint32_t>(cur[cur_size]) | static_cast<std::uint32_t>(cur[cur_size + 1]) << 8 |
                                       static_cast<std::uint32_t>(cur[cur_size + 2]) << 16 |
                                       static_cast<std::uint32_t>(cur[cur_size + 3]) << 24;
          if (stored != Fletcher32(cur, cur_size)) Fail(ChunkWhat(t, p0, "fails its Fletcher-32 checksum"));
          continue;
        }
        if (filters_[i] == H5Z_FILTER_DEFLATE) {
          std::vector<unsigned char>& dest = in_tmp ? *raw_buf : *tmp_buf;
          dest.resize(chunk_bytes);
          uLongf len = chunk_bytes;
          const int zr = uncompress(dest.data(), &len, cur, cur_size);
          if (zr != Z_OK || len != chunk_bytes)
            Fail(ChunkWhat(t, p0, fmt::format("does not inflate ({})", zr == Z_OK ? "wrong size" : zError(zr))));
          cur = dest.data();
          cur_size = len;
          in_tmp = !in_tmp;
        } else {  // shuffle: byte k of element e at k * n + e
          if (cur_size != chunk_bytes) Fail(ChunkWhat(t, p0, "has the wrong size"));
          if (esize_ == 1) continue;
          const size_t n = chunk_bytes / esize_;
          if (i == 0) {  // the last step: straight into the destination
            Unshuffle(cur, n, reinterpret_cast<unsigned char*>(row), row_bytes / esize_);
            cur = nullptr;
            break;
          }
          std::vector<unsigned char>& dest = in_tmp ? *raw_buf : *tmp_buf;
          dest.resize(chunk_bytes);
          Unshuffle(cur, n, dest.data(), n);
          cur = dest.data();
          in_tmp = !in_tmp;
        }
      }
      if (cur) {
        if (cur_size != chunk_bytes) Fail(ChunkWhat(t, p0, "has the wrong size"));
        std::memcpy(row, cur, row_bytes);
      }
    }
  }
  [[noreturn]] void Fail(const std::string& what) const {
    throw std::runtime_error(fmt::format("{}: not a valid fastcal database: dataset '{}' is corrupt: {}", path_, name_, what));
  }

 private:
  // The file's descriptor and base address for direct reads (the sec2 driver: HDF5's
  // addresses are relative to the base, the user block's size), checked on the first
  // chunk against H5Dread_chunk; left off (fd_ = -1) if anything differs.
  void SetUpDirectReads(hid_t file) {
    H5 fapl(H5Fget_access_plist(file), H5Pclose);
    if (!fapl.ok() || H5Pget_driver(fapl) != H5FD_SEC2) return;
    void* handle = nullptr;
    if (H5Fget_vfd_handle(file, H5P_DEFAULT, &handle) < 0 || !handle) return;
    const int fd = *static_cast<int*>(handle);
    H5 fcpl(H5Fget_create_plist(file), H5Pclose);
    hsize_t userblock = 0;
    if (!fcpl.ok() || H5Pget_userblock(fcpl, &userblock) < 0) return;
    const hsize_t offset[3] = {0, 0, 0};
    unsigned info_mask = 0;
    haddr_t addr = HADDR_UNDEF;
    hsize_t nbytes = 0;
    if (H5Dget_chunk_info_by_coord(ds_, offset, &info_mask, &addr, &nbytes) < 0 || addr == HADDR_UNDEF || nbytes == 0) return;
    std::vector<unsigned char> a(nbytes), b(nbytes);
    uint32_t mask = 0;
    if (H5Dread_chunk(ds_, H5P_DEFAULT, offset, &mask, a.data()) < 0) return;
    if (!PreadFull(fd, b.data(), nbytes, static_cast<off_t>(userblock + addr)) || a != b) return;
    fd_ = fd;
    base_ = userblock;
  }
  std::string ChunkWhat(int t, int p0, const std::string& what) const {
    return fmt::format("the chunk of temperature {}, points {}..{} {}", t, p0, std::min(p0 + chunk_points_, np_) - 1, what);
  }
  void Unshuffle(const unsigned char* src, size_t n, unsigned char* dst, size_t n_out) const {
    const size_t es = esize_;
    if (es == 8) {
      const unsigned char* s[8];
      for (int k = 0; k < 8; ++k) s[k] = src + k * n;
      for (size_t e = 0; e < n_out; ++e) {
        unsigned char* d = dst + 8 * e;
        d[0] = s[0][e], d[1] = s[1][e], d[2] = s[2][e], d[3] = s[3][e], d[4] = s[4][e], d[5] = s[5][e], d[6] = s[6][e], d[7] = s[7][e];
      }
      return;
    }
    for (size_t e = 0; e < n_out; ++e)
      for (size_t k = 0; k < es; ++k) dst[es * e + k] = src[k * n + e];
  }
  std::string path_, name_;
  hid_t native_;
  int nt_, np_, na_;
  H5 ds_;
  size_t esize_ = 0;
  std::vector<char> fill_;
  bool raw_ = false, fletcher_only_ = false;
  int chunk_points_ = 0;
  int fd_ = -1;         // the file's descriptor for direct reads (-1: none; owned by HDF5)
  hsize_t base_ = 0;    // HDF5's base address in the file
  std::vector<H5Z_filter_t> filters_;
  std::string filter_names_;
};

}  // namespace

namespace {

// ReadTables and ReadStrokeTable: strokes_m the destination of a copy, or (table non-null)
// the stroke table's rows, mapped if `map` and the file allows, else read into table->owned.
TableReadSummary ReadTablesImpl(const std::string& path, const Database& db, double* strokes_m, StrokeTable* table, bool map,
                                std::int8_t* actuator_status, const std::function<void(const TableBlock&)>& on_block,
                                const TableReadOptions& options) {
  if (std::string why; !options.Check(&why)) throw std::invalid_argument("ReadTables: TableReadOptions: " + why);
  const auto t_start = std::chrono::steady_clock::now();
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  H5 file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (!file.ok()) throw std::runtime_error(fmt::format("{}: cannot open the HDF5 file (corrupt?)", path));
  const int nt = db.num_temperatures, np = db.num_points, na = db.num_actuators;
  if (db.status.size() != static_cast<size_t>(nt) * np)
    throw std::runtime_error(fmt::format("{}: ReadTables needs the entry statuses", path));
  const TableReader strokes(path, file, "strokes_m", H5T_NATIVE_DOUBLE, nt, np, na);
  const TableReader status(path, file, "entries/actuator_status", H5T_NATIVE_INT8, nt, np, na);
  TableReadSummary sum;
  sum.raw_chunks = strokes.raw();
  sum.direct_reads = strokes.direct();
  sum.filters = strokes.filters();
  const size_t num_entries = static_cast<size_t>(nt) * np;
  const bool mapped = table && map && strokes.direct();
  if (table) {
    table->rows.assign(num_entries, nullptr);
    table->mapping.reset();
    table->owned = PageBuffer();
    table->owned_vector = {};
    table->fill_row.clear();
    if (mapped) {
      table->mapping = FileMapping::Map(strokes.fd(), path);
      double fill = 0;
      std::memcpy(&fill, strokes.fill().data(), sizeof fill);
      table->fill_row.assign(na, fill);
      sum.direct_reads = false;  // mapped instead
    } else {
      table->owned = PageBuffer(num_entries * na * sizeof(double));
      strokes_m = table->owned.as<double>();
      for (size_t e = 0; e < num_entries; ++e) table->rows[e] = reinterpret_cast<const unsigned char*>(strokes_m + e * na);
    }
  }
  sum.mapped = mapped;
  sum.block_points = strokes.raw() ? strokes.chunk_points() : 16;
  const int bp = sum.block_points;
  // The status table is read raw only if its chunks line up with the blocks.
  const bool status_raw = status.raw() && status.chunk_points() == bp;
  sum.blocks = (np + bp - 1) / bp;
  const int hw = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  sum.threads = std::max(1, std::min(options.threads > 0 ? options.threads : hw, sum.blocks));
  const size_t slab = static_cast<size_t>(np) * na;
  const StrokePlausibility plausibility(db.header);
  std::mutex h5_lock;
  std::atomic<int> next{0};
  std::atomic<bool> abort{false};
  std::exception_ptr error;
  std::mutex error_lock;
  auto work = [&](int worker) {
    {
      std::lock_guard<std::mutex> lock(h5_lock);    // every HDF5 call of the workers under the lock
      H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);  // the error stack is per thread
    }
    std::vector<unsigned char> raw, tmp, raw8, tmp8;
    std::vector<std::int8_t> own_status;
    try {
      for (int b; !abort && (b = next++) < sum.blocks;) {
        const int p0 = b * bp, p1 = std::min(np, p0 + bp);
        if (mapped)
          strokes.MapBlock(p0, p1, *table->mapping, &table->rows, table->fill_row.data(), h5_lock);
        else
          strokes.ReadBlock(p0, p1, strokes_m + static_cast<size_t>(p0) * na, slab, h5_lock, &raw, &tmp, strokes.raw());
        TableBlock blk;
        blk.p_begin = p0;
        blk.p_end = p1;
        blk.worker = worker;
        if (actuator_status) {
          blk.actuator_status = actuator_status + static_cast<size_t>(p0) * na;
          blk.status_t_stride = slab;
        } else {
          own_status.resize(static_cast<size_t>(nt) * (p1 - p0) * na);
          blk.actuator_status = own_status.data();
          blk.status_t_stride = static_cast<size_t>(p1 - p0) * na;
        }
        status.ReadBlock(p0, p1, const_cast<std::int8_t*>(blk.actuator_status), blk.status_t_stride, h5_lock, &raw8, &tmp8, status_raw);
        for (int t = 0; t < nt; ++t)
          for (int p = p0; p < p1; ++p) {
            const size_t e = static_cast<size_t>(t) * np + p;
            if (db.status[e] != EntryStatus::kConverged) continue;
            const UnalignedDouble* s = mapped ? table->row(e) : strokes_m + e * na;
            bool plausible = true;
            for (int a = 0; a < na; ++a) plausible &= plausibility.Plausible(s[a]);
            if (!plausible) {
              int a = 0;
              while (plausibility.Plausible(s[a])) ++a;
              throw std::runtime_error(
                  fmt::format("{}: not a valid fastcal database: dataset 'strokes_m' is corrupt: entry {} (temperature {}, point {}) "
                              "is marked converged but the stroke of actuator {} is {} m{}",
                              path, e, t, p, a, s[a], plausibility.Outside(s[a])));
            }
          }
        if (on_block) on_block(blk);
      }
    } catch (...) {
      std::lock_guard<std::mutex> lock(error_lock);
      if (!error) error = std::current_exception();
      abort = true;
    }
  };
  if (sum.threads == 1) {
    work(0);
  } else {
    std::vector<std::thread> pool;
    for (int w = 0; w < sum.threads; ++w) pool.emplace_back(work, w);
    for (auto& th : pool) th.join();
  }
  if (error) std::rethrow_exception(error);
  sum.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  return sum;
}

}  // namespace

TableReadSummary ReadTables(const std::string& path, const Database& db, double* strokes_m, std::int8_t* actuator_status,
                            const std::function<void(const TableBlock&)>& on_block, const TableReadOptions& options) {
  return ReadTablesImpl(path, db, strokes_m, nullptr, false, actuator_status, on_block, options);
}

TableReadSummary ReadStrokeTable(const std::string& path, const Database& db, StrokeTable* table,
                                 const std::function<void(const TableBlock&)>& on_block, const TableReadOptions& options, bool map) {
  if (!table) throw std::invalid_argument("ReadStrokeTable: table is null");
  return ReadTablesImpl(path, db, nullptr, table, map, nullptr, on_block, options);
}

StrokeTable StrokeTable::FromVector(std::vector<double> strokes_m, int nt, int np, int na) {
  const size_t n = static_cast<size_t>(nt) * np;
  if (nt < 0 || np < 0 || na < 0 || strokes_m.size() != n * na)
    throw std::invalid_argument(fmt::format("StrokeTable::FromVector: {} strokes for a table of {} x {} x {}", strokes_m.size(), nt, np, na));
  StrokeTable t;
  t.owned_vector = std::move(strokes_m);
  t.rows.resize(n);
  for (size_t e = 0; e < n; ++e) t.rows[e] = reinterpret_cast<const unsigned char*>(t.owned_vector.data() + e * na);
  return t;
}

}  // namespace fastcal::database
