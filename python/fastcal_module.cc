// The `fastcal` Python module (docs/python.md): the controller's query on a database,
// bound with pybind11 on the lean query library (fastcal_query: no FE stack).
//
//   db = fastcal.open(path, threads=0, edge_model=False)  # RuntimeError with the C++ message
//   db.temperatures_c, db.actuator_ids, db.s0_m, db.node_positions_m, db.identity,
//   db.layout_azimuth_deg, db.layout_zenith_deg, db.layout_triangles, db.entry_qa
//   strokes, flags = db.query(az_deg, zen_deg, t_c, method="improved")
//   strokes, status = db.query_batch(az[N], zen[N], t[N], method="improved", out=None)
//
// query_batch releases the GIL for the whole batch (tests/python: a second Python thread
// runs while it works) and allocates nothing per point; `out` (a writable C-contiguous
// float64 [N][A] array) is written in place of a new result, so repeated batches reuse
// one buffer. A new result's pages are mapped in one call before the loop
// (database::PrefaultForWrite), not faulted one by one by the queries.
//
// The answers are the C++ Interpolator's, bit for bit (the same calls). Bad input
// raises: TypeError for a wrong dtype (float64 required, no silent casts), ValueError
// for a wrong shape, a non-finite value or an unknown method, each naming the argument.
// A refusal (outside the cap or layout, temperature out of range, failed entries) is
// not an exception: strokes are NaN and the flags / status say why.
//
// The edge-model method's model is fitted once, on the first edge-model query (a pause
// of ~0.45 s on the full database, with the GIL released), or during the open with
// edge_model=True; the other methods never pay for it.
#include "database/database.h"
#include "geometry/paraboloid.h"
#include "interp/interpolator.h"
#include "mesh/layout.h"

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <limits>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>

namespace py = pybind11;
using fastcal::interp::Interpolator;
using fastcal::interp::Method;
using fastcal::interp::QueryResult;
using fastcal::interp::QueryStatus;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

Method ParseMethod(const std::string& m) {
  Method method = Method::kImproved;
  if (!fastcal::interp::ParseMethod(m, &method))
    throw py::value_error(fmt::format("method: expected 'improved', 'initial' or 'edge-model', got '{}'", m));
  return method;
}

void RequireFinite(const char* name, double v) {
  if (!std::isfinite(v)) throw py::value_error(fmt::format("{} must be a finite number (got {})", name, v));
}

// A numpy float64 array of any shape (no casts: a wrong type or dtype is the caller's
// error, a TypeError naming the argument).
py::array RequireFloat64Array(const char* name, const py::object& o) {
  if (!py::isinstance<py::array>(o))
    throw py::type_error(fmt::format("{}: expected a numpy float64 array, got {}", name, std::string(py::str(o.get_type()))));
  py::array a = o.cast<py::array>();
  if (!a.dtype().is(py::dtype::of<double>()))
    throw py::type_error(fmt::format("{}: expected dtype float64, got {}", name, std::string(py::str(a.dtype()))));
  return a;
}

// A 1-D float64 array (RequireFloat64Array, then a ValueError for another shape).
py::array_t<double> RequireVector(const char* name, const py::object& o) {
  const py::array a = RequireFloat64Array(name, o);
  if (a.ndim() != 1) throw py::value_error(fmt::format("{}: expected a 1-D array of shape (N,), got {} dimensions", name, a.ndim()));
  return py::array_t<double>::ensure(a);
}

template <typename T>
py::array_t<T> Copy(const std::vector<T>& v) {
  py::array_t<T> out(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), out.mutable_data());
  return out;
}

class PyDatabase {
 public:
  PyDatabase(const std::string& path, int threads, bool edge_model) : path_(path) {
    fastcal::interp::OpenOptions o;
    o.threads = threads;
    o.fit_edge_model = edge_model;
    if (!o.Check()) throw py::value_error(fmt::format("threads must be >= 0 (got {})", threads));
    ip_ = Interpolator::Open(path, o, &summary_);
  }

  const Interpolator& ip() const { return *ip_; }
  const std::string& path() const { return path_; }
  double open_s() const { return summary_.total_s; }

  // The per-entry QA of the database ([T][P] arrays), read on first use (header only).
  py::dict EntryQa() {
    if (!qa_) {
      const fastcal::database::Database db = fastcal::database::ReadDatabase(path_, /*load_tables=*/false);
      const py::ssize_t nt = db.num_temperatures, np = db.num_points;
      auto column = [&](auto field) {
        using V = std::decay_t<decltype(field(db.reports[0]))>;
        py::array_t<V> a({nt, np});
        V* p = a.mutable_data();
        for (size_t i = 0; i < db.reports.size(); ++i) p[i] = field(db.reports[i]);
        return a;
      };
      py::dict d;
      py::array_t<std::int8_t> status({nt, np});
      for (size_t i = 0; i < db.status.size(); ++i) status.mutable_data()[i] = static_cast<std::int8_t>(db.status[i]);
      d["status"] = status;  // 0 pending, 1 converged, 2 failed
      d["iterations"] = column([](const auto& e) { return e.iterations; });
      d["released_count"] = column([](const auto& e) { return e.released_count; });
      d["shape_rms_m"] = column([](const auto& e) { return e.shape_rms_m; });
      d["shape_rms_tracking_m"] = column([](const auto& e) { return e.shape_rms_tracking_m; });
      d["max_shape_error_m"] = column([](const auto& e) { return e.max_shape_error_m; });
      d["equilibrium_residual_n"] = column([](const auto& e) { return e.equilibrium_residual_n; });
      d["min_down_tension_n"] = column([](const auto& e) { return e.min_down_tension_n; });
      d["max_down_tension_n"] = column([](const auto& e) { return e.max_down_tension_n; });
      d["min_main_stress_pa"] = column([](const auto& e) { return e.min_main_stress_pa; });
      d["max_main_stress_pa"] = column([](const auto& e) { return e.max_main_stress_pa; });
      d["min_stroke_m"] = column([](const auto& e) { return e.min_stroke_m; });
      d["max_stroke_m"] = column([](const auto& e) { return e.max_stroke_m; });
      d["verification_m"] = column([](const auto& e) { return e.verification_m; });
      d["safe"] = column([](const auto& e) { return e.safe; });
      qa_ = d;
    }
    return *qa_;
  }

 private:
  std::string path_;
  std::unique_ptr<Interpolator> ip_;
  fastcal::interp::OpenSummary summary_;
  std::optional<py::dict> qa_;
};

// One field of every layout point, in layout order: a new float64 array [P].
py::array_t<double> LayoutColumn(const PyDatabase& d, double fastcal::mesh::ApexPoint::*field) {
  std::vector<double> v;
  for (const auto& p : d.ip().header().layout.points) v.push_back(p.*field);
  return Copy(v);
}

py::tuple QueryOne(const PyDatabase& d, double az, double zen, double t, const std::string& method) {
  RequireFinite("azimuth_deg", az);
  RequireFinite("zenith_deg", zen);
  RequireFinite("temperature_c", t);
  const Method m = ParseMethod(method);
  QueryResult r;
  {
    py::gil_scoped_release release;
    r = d.ip().Query(az, zen, t, m);
  }
  if (r.status == QueryStatus::kInvalidInput) throw py::value_error(r.message);
  const int na = d.ip().num_actuators();
  py::array_t<double> strokes(na);
  double* s = strokes.mutable_data();
  for (int a = 0; a < na; ++a) s[a] = r.ok() ? r.strokes_m[a] : kNaN;
  py::dict flags;
  flags["ok"] = r.ok();
  flags["status"] = fastcal::interp::QueryStatusName(r.status);
  flags["message"] = r.message;
  flags["triangle"] = r.triangle;
  flags["point_ids"] = r.point_ids;
  flags["spatial_weights"] = r.spatial_weights;
  flags["temperature_weights"] = r.temperature_weights;
  flags["rim_sliver"] = r.rim_sliver;
  flags["any_released"] = r.any_released;
  flags["any_failed"] = r.any_failed;
  return py::make_tuple(strokes, flags);
}

py::tuple QueryBatch(const PyDatabase& d, const py::object& az_o, const py::object& zen_o, const py::object& t_o,
                     const std::string& method, const py::object& out_o) {
  const py::array_t<double> az = RequireVector("azimuth_deg", az_o), zen = RequireVector("zenith_deg", zen_o),
                            t = RequireVector("temperature_c", t_o);
  const py::ssize_t n = az.shape(0);
  if (zen.shape(0) != n || t.shape(0) != n)
    throw py::value_error(
        fmt::format("azimuth_deg, zenith_deg and temperature_c must have the same length (got {}, {}, {})", n, zen.shape(0), t.shape(0)));
  const Method m = ParseMethod(method);
  auto a_az = az.unchecked<1>();
  auto a_zen = zen.unchecked<1>();
  auto a_t = t.unchecked<1>();
  for (py::ssize_t i = 0; i < n; ++i) {
    if (!std::isfinite(a_az(i)) || !std::isfinite(a_zen(i)) || !std::isfinite(a_t(i)))
      throw py::value_error(
          fmt::format("row {}: azimuth_deg, zenith_deg and temperature_c must be finite (got {}, {}, {})", i, a_az(i), a_zen(i), a_t(i)));
    if (a_zen(i) < 0 || a_zen(i) > 180)
      throw py::value_error(fmt::format("row {}: zenith_deg {} is outside [0, 180] deg (a zenith angle is never negative)", i, a_zen(i)));
  }
  const int na = d.ip().num_actuators();
  py::array_t<double> strokes;
  bool fresh = true;
  if (out_o.is_none()) {
    strokes = py::array_t<double>({n, static_cast<py::ssize_t>(na)});
  } else {
    const py::array o = RequireFloat64Array("out", out_o);
    if (o.ndim() != 2 || o.shape(0) != n || o.shape(1) != na)
      throw py::value_error(fmt::format("out: expected shape ({}, {}), got {}", n, na, std::string(py::str(o.attr("shape")))));
    if (!(o.flags() & py::array::c_style) || !o.writeable())
      throw py::value_error("out: expected a writable C-contiguous array");
    strokes = py::array_t<double>::ensure(o);
    fresh = false;
  }
  py::array_t<std::int8_t> status(n);
  double* s = strokes.mutable_data();
  std::int8_t* st = status.mutable_data();
  {
    py::gil_scoped_release release;
    if (fresh) fastcal::database::PrefaultForWrite(s, static_cast<size_t>(n) * na * sizeof(double));
    QueryResult r;
    for (py::ssize_t i = 0; i < n; ++i) {
      // As Interpolator::Query (finite input checked above): the same calls, the same bits.
      d.ip().QueryAxisInto(fastcal::geometry::AxisFromPointing(a_az(i), a_zen(i)), a_t(i), m, &r);
      st[i] = static_cast<std::int8_t>(r.status);
      double* row = s + i * na;
      if (r.ok())
        for (int a = 0; a < na; ++a) row[a] = r.strokes_m[a];
      else
        for (int a = 0; a < na; ++a) row[a] = kNaN;
    }
  }
  return py::make_tuple(strokes, status);
}

}  // namespace

PYBIND11_MODULE(fastcal, mod) {
  mod.doc() = "fastcal: the open-loop control database query of FAST (docs/python.md)";
  py::list names;
  for (int s = 0; s <= static_cast<int>(QueryStatus::kFailedEntries); ++s)
    names.append(fastcal::interp::QueryStatusName(static_cast<QueryStatus>(s)));
  mod.attr("STATUS_NAMES") = names;  // status code (query_batch) -> name (query's flags["status"])

  py::class_<PyDatabase>(mod, "Database")
      .def_property_readonly("path", &PyDatabase::path)
      .def_property_readonly("open_s", &PyDatabase::open_s, "Wall time of the open [s]")
      .def_property_readonly(
          "edge_model_fitted", [](const PyDatabase& d) { return d.ip().edge_model_fitted(); },
          "True once the edge-model method's model is fitted (at open with edge_model=True, else on its first query)")
      .def_property_readonly("num_actuators", [](const PyDatabase& d) { return d.ip().num_actuators(); })
      .def_property_readonly("temperatures_c", [](const PyDatabase& d) { return Copy(d.ip().header().temperatures_c); })
      .def_property_readonly("actuator_ids", [](const PyDatabase& d) { return d.ip().header().actuator_ids; })
      .def_property_readonly("s0_m", [](const PyDatabase& d) { return Copy(d.ip().header().s0_m); })
      .def_property_readonly("node_positions_m",
                             [](const PyDatabase& d) {
                               const auto& v = d.ip().header().node_positions_m;
                               py::array_t<double> a({static_cast<py::ssize_t>(v.size() / 3), py::ssize_t{3}});
                               std::copy(v.begin(), v.end(), a.mutable_data());
                               return a;
                             })
      .def_property_readonly("layout_azimuth_deg",
                             [](const PyDatabase& d) { return LayoutColumn(d, &fastcal::mesh::ApexPoint::azimuth_deg); })
      .def_property_readonly("layout_zenith_deg",
                             [](const PyDatabase& d) { return LayoutColumn(d, &fastcal::mesh::ApexPoint::zenith_deg); })
      .def_property_readonly("layout_triangles",
                             [](const PyDatabase& d) {
                               const auto& tr = d.ip().header().layout.triangles;
                               py::array_t<std::int32_t> a({static_cast<py::ssize_t>(tr.size()), py::ssize_t{6}});
                               std::int32_t* p = a.mutable_data();
                               for (const auto& t : tr) p = std::copy(t.begin(), t.end(), p);
                               return a;
                             })
      .def_property_readonly("cap_zenith_deg", [](const PyDatabase& d) { return d.ip().header().layout.cap_zenith_deg; })
      .def_property_readonly("identity",
                             [](const PyDatabase& d) {
                               const auto& h = d.ip().header();
                               py::dict i;
                               i["software_version"] = h.software_version;
                               i["model_name"] = h.model_name;
                               i["model_sha256"] = h.model_sha256;
                               i["layout_sha256"] = h.layout_sha256;
                               i["created_utc"] = h.created_utc;
                               i["finished_utc"] = h.finished_utc;
                               i["shard"] = h.shard;
                               i["host"] = h.host;
                               i["paraboloid_convention"] = h.paraboloid_convention;
                               i["build_options_json"] = h.build_options_json;
                               return i;
                             })
      .def_property_readonly("entry_qa", &PyDatabase::EntryQa,
                             "Per-entry QA, [T][P] numpy arrays (status 0 pending, 1 converged, 2 failed)")
      .def("query", &QueryOne, py::arg("azimuth_deg"), py::arg("zenith_deg"), py::arg("temperature_c"), py::arg("method") = "improved",
           "The strokes [A] (NaN if refused) and a dict of flags (ok, status, message, triangle, ...)")
      .def("query_batch", &QueryBatch, py::arg("azimuth_deg"), py::arg("zenith_deg"), py::arg("temperature_c"),
           py::arg("method") = "improved", py::arg("out") = py::none(),
           "[N] float64 arrays in: strokes [N][A] (NaN rows where refused; written into `out` if given, a float64 [N][A] "
           "C-contiguous array, and returned) and status codes [N] (STATUS_NAMES); releases the GIL");

  mod.def(
      "open",
      [](const std::string& path, int threads, bool edge_model) {
        py::gil_scoped_release release;
        return std::make_unique<PyDatabase>(path, threads, edge_model);
      },
      py::arg("path"), py::arg("threads") = 0, py::arg("edge_model") = false,
      "Opens a database (RuntimeError naming the file on a missing, corrupt or incompatible one); edge_model=True fits the "
      "edge-model method's model now instead of on its first query");
}
