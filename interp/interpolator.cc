#include "interp/interpolator.h"

#include "interp/spatial_weights.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <stdexcept>
#include <thread>

#include <fmt/format.h>

namespace fastcal::interp {

const char* QueryStatusName(QueryStatus s) {
  switch (s) {
    case QueryStatus::kOk:
      return "ok";
    case QueryStatus::kOutsideCap:
      return "apex outside the calibrated cap";
    case QueryStatus::kOutsideLayout:
      return "apex outside the layout's triangles";
    case QueryStatus::kTemperatureOutOfRange:
      return "temperature outside the database range";
    case QueryStatus::kInvalidInput:
      return "invalid input";
    case QueryStatus::kFailedEntries:
      return "failed entries in the triangle used";
    case QueryStatus::kUnsafeEntries:
      return "entries that break a safety limit in the triangle used";
  }
  return "?";
}

const char* MethodName(Method m) {
  switch (m) {
    case Method::kInitial:
      return "initial";
    case Method::kImproved:
      return "improved";
    case Method::kEdgeModel:
      return "edge-model";
  }
  return "?";
}

bool ParseMethod(const std::string& name, Method* m) {
  for (const Method c : {Method::kInitial, Method::kImproved, Method::kEdgeModel})
    if (name == MethodName(c)) {
      *m = c;
      return true;
    }
  return false;
}

bool OpenOptions::Check(std::string* why) const {
  if (threads < 0) {
    if (why) *why = "OpenOptions.threads must be >= 0";
    return false;
  }
  return edge_model.Check(why);
}

namespace {

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The query's row kernels, cloned per instruction-set level (AVX-512, AVX2, baseline
// SSE2; chosen at load time). Every clone does the same IEEE operations in the same
// order (this file is compiled without FMA contraction, interp/CMakeLists.txt), so the
// strokes are identical bit for bit on every machine and between QueryAxisInto and
// QueryRateInto.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define FASTCAL_QUERY_CLONES __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"), flatten))
#else
#define FASTCAL_QUERY_CLONES
#endif

using database::UnalignedDouble;

// The kernels read the stored strokes S (rows y0, y1 at T_j, T_j+1: possibly unaligned,
// in the file's mapping) and form S_C = S - (S0 + S_G(P_k)) on the fly with the same
// IEEE operations as the table of S_C the open used to store (d = s0 + g, then y - d):
// the strokes are those of that table bit for bit.

// s += wa S_C0 + wb S_C1 + wca m0 + wcb m1 (one node's four rows: S_C at T_j, T_j+1 and their spline moments).
FASTCAL_QUERY_CLONES
void AddRows(int n, double wa, double wb, double wca, double wcb, const UnalignedDouble* __restrict y0, const UnalignedDouble* __restrict y1,
             const float* __restrict m0, const float* __restrict m1, const double* __restrict s0, const double* __restrict g,
             double* __restrict s) {
  for (int a = 0; a < n; ++a) {
    const double d = s0[a] + g[a];
    s[a] += wa * (y0[a] - d) + wb * (y1[a] - d) + wca * m0[a] + wcb * m1[a];
  }
}

// The same for the strokes and, with the coefficients' time derivatives, their rate, in one pass.
FASTCAL_QUERY_CLONES
void AddRowsAndRate(int n, const double w[4], const double dw[4], const UnalignedDouble* __restrict y0, const UnalignedDouble* __restrict y1,
                    const float* __restrict m0, const float* __restrict m1, const double* __restrict s0, const double* __restrict g,
                    double* __restrict s, double* __restrict v) {
  const double wa = w[0], wb = w[1], wca = w[2], wcb = w[3], a0 = dw[0], a1 = dw[1], b0 = dw[2], b1 = dw[3];
  for (int a = 0; a < n; ++a) {
    const double d = s0[a] + g[a];
    const double p0 = y0[a] - d, p1 = y1[a] - d;
    const double q0 = m0[a], q1 = m1[a];
    s[a] += wa * p0 + wb * p1 + wca * q0 + wcb * q1;
    v[a] += a0 * p0 + a1 * p1 + b0 * q0 + b1 * q1;
  }
}

// The rate only (a node of zero weight: it adds exactly 0 to the strokes).
FASTCAL_QUERY_CLONES
void AddRate(int n, const double dw[4], const UnalignedDouble* __restrict y0, const UnalignedDouble* __restrict y1, const float* __restrict m0,
             const float* __restrict m1, const double* __restrict s0, const double* __restrict g, double* __restrict v) {
  const double a0 = dw[0], a1 = dw[1], b0 = dw[2], b1 = dw[3];
  for (int a = 0; a < n; ++a) {
    const double d = s0[a] + g[a];
    v[a] += a0 * (y0[a] - d) + a1 * (y1[a] - d) + b0 * m0[a] + b1 * m1[a];
  }
}

// The edge-model method's rows: s += wa S_C0 + wb S_C1 + wca m0 + wcb m1 - w e, with e =
// float(kappa S_G(P_k)) formed here from the node's S_G row g (the value the table of
// kappa S_G the query used to read held, bit for bit: no extra stream), and, if v, v +=
// the same with the rates' coefficients dw and dwk (a node of zero weight w skips the
// strokes: it adds exactly 0 to them).
FASTCAL_QUERY_CLONES
void AddEdgeRows(int n, double w, const double ws[4], double dwk, const double* dws, const UnalignedDouble* __restrict y0,
                 const UnalignedDouble* __restrict y1, const float* __restrict m0, const float* __restrict m1,
                 const double* __restrict kappa, const double* __restrict s0, const double* __restrict g, double* __restrict s,
                 double* __restrict v) {
  const double wa = ws[0], wb = ws[1], wca = ws[2], wcb = ws[3];
  if (w != 0.0 && v) {
    const double a0 = dws[0], a1 = dws[1], b0 = dws[2], b1 = dws[3];
    for (int a = 0; a < n; ++a) {
      const double d = s0[a] + g[a];
      const double p0 = y0[a] - d, p1 = y1[a] - d;
      const double q0 = m0[a], q1 = m1[a];
      const double e = static_cast<float>(kappa[a] * g[a]);
      s[a] += wa * p0 + wb * p1 + wca * q0 + wcb * q1 - w * e;
      v[a] += a0 * p0 + a1 * p1 + b0 * q0 + b1 * q1 - dwk * e;
    }
    return;
  }
  if (w != 0.0)
    for (int a = 0; a < n; ++a) {
      const double d = s0[a] + g[a];
      const double e = static_cast<float>(kappa[a] * g[a]);
      s[a] += wa * (y0[a] - d) + wb * (y1[a] - d) + wca * m0[a] + wcb * m1[a] - w * e;
    }
  if (v) {
    const double a0 = dws[0], a1 = dws[1], b0 = dws[2], b1 = dws[3];
    for (int a = 0; a < n; ++a) {
      const double d = s0[a] + g[a];
      const double e = static_cast<float>(kappa[a] * g[a]);
      v[a] += a0 * (y0[a] - d) + a1 * (y1[a] - d) + b0 * m0[a] + b1 * m1[a] - dwk * e;
    }
  }
}

// s = S0 + S_G(n) and, if v, v = dS_G/dt for unit node directions (x, y, z): S_G =
// -(rho(c) - R) inside the aperture (c = node . n >= cos_rim), 0 outside; dS_G/dt =
// -rho'(c) node . dn. Branch-free (rho is defined for every |c| <= 1) so that it
// vectorises; the values are those of Interpolator::GeometricStrokes plus S0.
FASTCAL_QUERY_CLONES
void GeometricKernel(int n, const geometry::Paraboloid& para, const double* __restrict x, const double* __restrict y,
                     const double* __restrict z, const double* __restrict s0, const double dn[3], double* __restrict s,
                     double* __restrict v) {
  const double cos_rim = para.rim_cos(), r = para.sphere_radius_m();
  const double n0 = para.axis().x(), n1 = para.axis().y(), n2 = para.axis().z();
  if (v) {
    const double d0 = dn[0], d1 = dn[1], d2 = dn[2];
    for (int a = 0; a < n; ++a) {
      const double c = x[a] * n0 + y[a] * n1 + z[a] * n2, dc = x[a] * d0 + y[a] * d1 + z[a] * d2;
      double rho, rho_prime;
      para.RhoAndPrime(c, &rho, &rho_prime);
      const double g = r - rho, dg = -rho_prime * dc;  // r - rho == -(rho - r) exactly
      const bool in = c >= cos_rim;
      s[a] = (in ? g : 0.0) + s0[a];
      v[a] = in ? dg : 0.0;
    }
  } else {
    for (int a = 0; a < n; ++a) {
      const double c = x[a] * n0 + y[a] * n1 + z[a] * n2, g = r - para.Rho(c);
      s[a] = (c >= cos_rim ? g : 0.0) + s0[a];
    }
  }
}

// The edge-model method's first terms for every actuator, in one pass over the node
// directions (docs/interpolation.md "The edge-model query's passes"): with c = node . n
// and S_G = -d(theta) inside the aperture (c >= cos_rim, the paraboloid's) else 0,
//   s = S0 + S_G + float(kappa S_G),
// and, if v, v = inside ? -(1 + kappa) rho'(c) node . dn : 0; differ[a] = 1 where the six
// nodes of the triangle are all outside or all inside (tm 0 / 1; 2: mixed) and the apex
// (hp = c >= cos_rim_h, the database's rim) is not (an edge that cuts the triangle
// between its nodes: rare), else 0. Branch-free (rho is defined for every |c| <= 1) so
// that it vectorises; the same IEEE operations as Interpolator::GeometricStrokes and
// Paraboloid::RhoPrime.
FASTCAL_QUERY_CLONES
void EdgeGeometricKernel(int n, const geometry::Paraboloid& para, double cos_rim_h, const double* __restrict x, const double* __restrict y,
                         const double* __restrict z, const double* __restrict s0, const double* __restrict kappa,
                         const std::uint8_t* __restrict tm, const double dn[3], double* __restrict s, double* __restrict v,
                         std::uint8_t* __restrict differ) {
  const double cos_rim = para.rim_cos(), r = para.sphere_radius_m();
  const double n0 = para.axis().x(), n1 = para.axis().y(), n2 = para.axis().z();
  if (v) {
    const double d0 = dn[0], d1 = dn[1], d2 = dn[2];
    for (int a = 0; a < n; ++a) {
      const double c = x[a] * n0 + y[a] * n1 + z[a] * n2, dc = x[a] * d0 + y[a] * d1 + z[a] * d2;
      double rho, rho_prime;
      para.RhoAndPrime(c, &rho, &rho_prime);
      const bool in = c >= cos_rim;
      const double g = in ? -(rho - r) : 0.0;  // -para.Deviation(c)
      const int hp = c >= cos_rim_h, t = tm[a];
      s[a] = s0[a] + g + static_cast<double>(static_cast<float>(kappa[a] * g));
      v[a] = in ? -(1.0 + kappa[a]) * rho_prime * dc : 0.0;
      differ[a] = hp != t && t != 2;
    }
  } else {
    for (int a = 0; a < n; ++a) {
      const double c = x[a] * n0 + y[a] * n1 + z[a] * n2;
      const double deviation = para.Deviation(c);  // evaluated for every node (so that the select vectorises)
      const double g = c >= cos_rim ? -deviation : 0.0;
      const int hp = c >= cos_rim_h, t = tm[a];
      s[a] = s0[a] + g + static_cast<double>(static_cast<float>(kappa[a] * g));
      differ[a] = hp != t && t != 2;
    }
  }
}

// The steps' sums of a triangle's mixed actuators (Interpolator::EdgeState::lists):
// acc[i] = sum_k w[k] (hp_i - in[k][i]) st[k][i], hp_i = (x y z)_i . n >= cos_rim, with the
// terms in the order of k (the caller passes the six nodes' arrays in the order of the
// weights) and the sum from +0, as the scalar loop over the actuators did.
FASTCAL_QUERY_CLONES
void MixedStepsKernel(int n, const double axis[3], double cos_rim, const double* __restrict x, const double* __restrict y,
                      const double* __restrict z, const std::uint8_t* const in[6], const float* const st[6], const double w[6],
                      double* __restrict acc) {
  const double n0 = axis[0], n1 = axis[1], n2 = axis[2];
  const std::uint8_t* __restrict i0 = in[0], * __restrict i1 = in[1], * __restrict i2 = in[2], * __restrict i3 = in[3], * __restrict i4 = in[4], * __restrict i5 = in[5];
  const float* __restrict s0 = st[0], * __restrict s1 = st[1], * __restrict s2 = st[2], * __restrict s3 = st[3], * __restrict s4 = st[4], * __restrict s5 = st[5];
  const double w0 = w[0], w1 = w[1], w2 = w[2], w3 = w[3], w4 = w[4], w5 = w[5];
  for (int i = 0; i < n; ++i) {
    const double c = x[i] * n0 + y[i] * n1 + z[i] * n2;
    const int hp = c >= cos_rim;
    double a = 0;
    a += w0 * (hp - i0[i]) * s0[i];
    a += w1 * (hp - i1[i]) * s1[i];
    a += w2 * (hp - i2[i]) * s2[i];
    a += w3 * (hp - i3[i]) * s3[i];
    a += w4 * (hp - i4[i]) * s4[i];
    a += w5 * (hp - i5[i]) * s5[i];
    acc[i] = a;
  }
}

// True if the released branches have records in triangle t.
bool HasReleasedRecords(const ReleasedBranches& rb, int t) { return !rb.tri_begin.empty() && rb.tri_begin[t] != rb.tri_begin[t + 1]; }

}  // namespace

std::string OpenSummary::BriefReport() const {
  return fmt::format(
      "open {:.2f} s: header {:.2f} s, allocate {:.2f} s, tables {:.2f} s on {} thread{} ({} blocks of {} points, {}, {}; "
      "summed over the workers: read+decode {:.2f} s, S_G+S_C+moments {:.2f} s), locator+spline {:.3f} s, {}",
      total_s, header_s, allocate_s, tables_s, tables.threads, tables.threads == 1 ? "" : "s", tables.blocks, tables.block_points,
      tables.filters, tables.direct_reads ? "chunks read straight into the table by the workers"
      : tables.raw_chunks  ? "raw chunks decoded in the workers"
                           : "HDF5 reads", read_s, convert_s, finish_s,
      edge_model_fitted ? fmt::format("edge-model fit {:.2f} s", edge_model.time_s) : std::string("edge model not fitted (on first use)"));
}

std::unique_ptr<Interpolator> Interpolator::Open(const std::string& path, const OpenOptions& options, OpenSummary* summary) {
  std::string why;
  if (!options.Check(&why)) throw std::invalid_argument(why);
  using Clock = std::chrono::steady_clock;
  const auto t_start = Clock::now();
  OpenSummary sum;
  std::unique_ptr<Interpolator> ip(new Interpolator());
  ip->db_ = database::ReadDatabase(path, /*load_tables=*/false);
  sum.header_s = SecondsSince(t_start);
  auto t0 = Clock::now();
  ip->Init();
  sum.allocate_s = SecondsSince(t0);
  t0 = Clock::now();
  const int max_threads = options.threads > 0 ? options.threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  std::vector<double> read_s(max_threads, 0.0), convert_s(max_threads, 0.0);
  std::vector<Clock::time_point> last(max_threads, t0);
  database::TableReadOptions topt;
  topt.threads = options.threads;
  // The reader calls back after reading each block; the time since the worker's last
  // callback ended is its reading time.
  sum.tables = database::ReadStrokeTable(
      path, ip->db_, &ip->strokes_,
      [&](const database::TableBlock& b) {
        const auto tc = Clock::now();
        read_s[b.worker] += std::chrono::duration<double>(tc - last[b.worker]).count();
        ip->ConvertBlock(b.p_begin, b.p_end, b.actuator_status, b.status_t_stride);
        last[b.worker] = Clock::now();
        convert_s[b.worker] += std::chrono::duration<double>(last[b.worker] - tc).count();
      },
      topt, options.map_file);
  sum.tables_s = SecondsSince(t0);
  for (int w = 0; w < max_threads; ++w) sum.read_s += read_s[w], sum.convert_s += convert_s[w];
  t0 = Clock::now();
  ip->locator_ = std::make_unique<TriangleLocator>(ip->db_.header.layout);
  const auto& tk = ip->db_.header.temperatures_c;
  ip->spline_ = std::make_unique<NaturalCubicSpline>(tk.size() >= 2 ? tk : std::vector<double>{tk[0], tk[0] + 1});
  sum.finish_s = SecondsSince(t0);
  ip->edge_options_ = options.edge_model;
  ip->edge_threads_ = max_threads;
  if (options.fit_edge_model) {
    sum.edge_model = ip->edge_model().summary;
    sum.edge_model_fitted = true;
  }
  sum.total_s = SecondsSince(t_start);
  if (summary) *summary = sum;
  return ip;
}

Interpolator::Interpolator(database::Database db, const EdgeModelOptions& edge_model) : db_(std::move(db)) {
  std::string why;
  if (!edge_model.Check(&why)) throw std::invalid_argument(why);
  const size_t n = static_cast<size_t>(db_.num_temperatures) * db_.num_points * db_.num_actuators;
  if (db_.strokes_m.size() != n || db_.actuator_status.size() != n)
    throw std::runtime_error("interpolator: the database was read without its stroke table");
  Init();
  strokes_ = database::StrokeTable::FromVector(std::move(db_.strokes_m), nt_, np_, na_);
  db_.strokes_m = {};
  const size_t slab = static_cast<size_t>(np_) * na_;
  for (int p0 = 0; p0 < np_; p0 += 16)
    ConvertBlock(p0, std::min(np_, p0 + 16), db_.actuator_status.data() + static_cast<size_t>(p0) * na_, slab);
  db_.actuator_status = {};
  locator_ = std::make_unique<TriangleLocator>(db_.header.layout);
  const auto& tk = db_.header.temperatures_c;
  spline_ = std::make_unique<NaturalCubicSpline>(tk.size() >= 2 ? tk : std::vector<double>{tk[0], tk[0] + 1});
  edge_options_ = edge_model;
  edge_threads_ = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
}

const Interpolator::EdgeState& Interpolator::Edge() const {
  if (const EdgeState* e = edge_ready_.load(std::memory_order_acquire)) return *e;
  std::lock_guard<std::mutex> lock(edge_mutex_);
  if (const EdgeState* e = edge_ready_.load(std::memory_order_relaxed)) return *e;  // fitted by another thread meanwhile
  edge_state_ = FitEdge();  // a throw leaves nothing stored
  edge_ready_.store(edge_state_.get(), std::memory_order_release);
  return *edge_state_;
}

bool Interpolator::FitEdgeModelNow() const {
  if (edge_model_fitted()) return false;
  std::lock_guard<std::mutex> lock(edge_mutex_);
  if (edge_ready_.load(std::memory_order_relaxed)) return false;
  edge_state_ = FitEdge();
  edge_ready_.store(edge_state_.get(), std::memory_order_release);
  return true;
}

std::unique_ptr<Interpolator::EdgeState> Interpolator::FitEdge() const {
  const EdgeModelOptions& options = edge_options_;
  const int threads = edge_threads_;
  // The temperature knot nearest the middle of the range.
  const auto& tk = db_.header.temperatures_c;
  const double mid = 0.5 * (tk.front() + tk.back());
  int t_ref = 0;
  for (int t = 1; t < nt_; ++t)
    if (std::abs(tk[t] - mid) < std::abs(tk[t_ref] - mid)) t_ref = t;
  EdgeModelInput in;
  in.layout = &db_.header.layout;
  in.node_dirs = &node_dirs_;
  in.paraboloid = para_;
  in.sg = sg_.as<double>();
  in.inside = inside_.get();
  in.num_points = np_;
  in.num_actuators = na_;
  in.t_index = t_ref;
  // S_C of the reference temperature, formed for the fit (freed after it).
  std::vector<double> sc_ref(static_cast<size_t>(np_) * na_);
  for (int p = 0; p < np_; ++p) CorrectedStrokes(t_ref, p, sc_ref.data() + static_cast<size_t>(p) * na_);
  in.sc = [&](int p) { return sc_ref.data() + static_cast<size_t>(p) * na_; };
  in.excluded = [&](int p, int a) {
    const size_t e = static_cast<size_t>(t_ref) * np_ + p;
    if (db_.status[e] != database::EntryStatus::kConverged) return true;
    const std::vector<int>& r = released_actuators_[e];
    return std::binary_search(r.begin(), r.end(), a);
  };
  auto state = std::make_unique<EdgeState>();
  state->model = FitEdgeModel(in, options, std::max(1, threads));
  const auto& L = db_.header.layout;
  state->tri_membership.reset(new std::uint8_t[L.triangles.size() * na_]);
  for (size_t t = 0; t < L.triangles.size(); ++t) {
    std::uint8_t* tm = state->tri_membership.get() + t * na_;
    for (int a = 0; a < na_; ++a) {
      int n_in = 0;
      for (int k = 0; k < 6; ++k) n_in += inside_[static_cast<size_t>(L.triangles[t][k]) * na_ + a];
      tm[a] = n_in == 0 ? 0 : n_in == 6 ? 1 : 2;
    }
  }
  ReleasedBranchesInput rin;
  rin.layout = &L;
  rin.num_temperatures = nt_;
  rin.num_points = np_;
  rin.num_actuators = na_;
  // S_C formed element by element as CorrectedStrokes does (the same bits): the branches
  // read a few actuators of many entries.
  const double* s0 = db_.header.s0_m.data();
  rin.sc = [&](int t, int p, int a) {
    const double d = s0[a] + sg_.as<double>()[static_cast<size_t>(p) * na_ + a];
    return Row(t, p)[a] - d;
  };
  rin.converged = [&](int t, int p) { return db_.status[static_cast<size_t>(t) * np_ + p] == database::EntryStatus::kConverged; };
  rin.released = [&](int t, int p) -> const std::vector<int>& { return released_actuators_[static_cast<size_t>(t) * np_ + p]; };
  rin.edge = &state->model;
  rin.sg = sg_.as<double>();
  rin.inside = inside_.get();
  state->released = FitReleasedBranches(rin, options, std::max(1, threads));
  EdgeModelSummary& es = state->model.summary;
  es.released_records = state->released.records();
  es.released_wanted = state->released.wanted;
  es.released_fitted = state->released.fitted;
  es.released_zeroed = state->released.zeroed;
  es.released_time_s = state->released.time_s;
  es.time_s += state->released.time_s;
  if (!state->model.gap_m.empty()) {
    std::vector<float>& st = state->model.step_m;
    for (size_t i = 0; i < st.size(); ++i) st[i] = static_cast<float>(static_cast<double>(st[i]) + state->model.gap_m[i]);
    state->model.gap_m = {};
  }
  // The triangles' mixed lists (EdgeState::lists), with the final steps (gaps included).
  {
    EdgeState::TriangleLists& tl = state->lists;
    const std::vector<float>& st = state->model.step_m;
    tl.begin.assign(L.triangles.size() + 1, 0);
    for (size_t t = 0; t < L.triangles.size(); ++t) {
      const std::uint8_t* tm = state->tri_membership.get() + t * na_;
      for (int a = 0; a < na_; ++a) {
        if (tm[a] != 2) continue;
        tl.actuator.push_back(a);
        tl.node_x.push_back(node_x_[a]);
        tl.node_y.push_back(node_y_[a]);
        tl.node_z.push_back(node_z_[a]);
        for (int k = 0; k < 6; ++k) {
          const size_t pk = static_cast<size_t>(L.triangles[t][k]) * na_ + a;
          tl.inside[k].push_back(inside_[pk]);
          tl.step_m[k].push_back(st[pk]);
        }
      }
      tl.begin[t + 1] = static_cast<int>(tl.actuator.size());
      tl.max_entries = std::max(tl.max_entries, tl.begin[t + 1] - tl.begin[t]);
    }
  }
  return state;
}

void Interpolator::Init() {
  const database::DatabaseHeader& h = db_.header;
  nt_ = db_.num_temperatures;
  np_ = db_.num_points;
  na_ = db_.num_actuators;
  if (nt_ < 1 || np_ < 1 || na_ < 1) throw std::runtime_error("interpolator: the database has an empty table");
  if (h.node_positions_m.size() != static_cast<size_t>(3 * na_)) throw std::runtime_error("interpolator: node positions missing");
  // The scheme the file declares (version 3; older files carry the default) must be this one.
  if (const database::InterpolationScheme& is = h.interpolation; !(is == database::InterpolationScheme{}))
    throw std::runtime_error(
        fmt::format("interpolator: the database asks for another interpolation scheme than this query implements (/interpolation: "
                    "{} nodes per triangle of order {}, {} area coordinates, temperature spline of degree {} with end S'' = {}, "
                    "improved_subtracts_geometric = {}; this query: 6, 2, gnomonic, 3, 0, 1)",
                    is.spatial_nodes_per_triangle, is.spatial_order, is.area_coordinates, is.temperature_spline_degree,
                    is.temperature_end_second_derivative, is.improved_subtracts_geometric));
  para_.sphere_radius_m = h.sphere_radius_m;
  para_.convention = h.paraboloid_convention == "cumcm" ? geometry::ParaboloidConvention::kCumcm : geometry::ParaboloidConvention::kFast;
  para_.focal_ratio = h.focal_ratio;
  para_.cumcm_focal_fraction = h.cumcm_focal_fraction;
  para_.aperture_diameter_m = h.aperture_diameter_m;
  rim_cos_ = geometry::Paraboloid(para_, Eigen::Vector3d(0, 0, -1)).rim_cos();
  node_dirs_.resize(na_, 3);
  for (int a = 0; a < na_; ++a) {
    const Eigen::Vector3d x(h.node_positions_m[3 * a], h.node_positions_m[3 * a + 1], h.node_positions_m[3 * a + 2]);
    node_dirs_.row(a) = x.normalized().transpose();
  }
  node_x_.resize(na_);
  node_y_.resize(na_);
  node_z_.resize(na_);
  for (int a = 0; a < na_; ++a) node_x_[a] = node_dirs_(a, 0), node_y_[a] = node_dirs_(a, 1), node_z_[a] = node_dirs_(a, 2);
  // Natural-spline moments along T for every (point, actuator), by the Thomas
  // algorithm: for interior knots
  //   h_{j-1} M_{j-1} + 2 (h_{j-1} + h_j) M_j + h_j M_{j+1} = 6 (d_j - d_{j-1}),
  // d_j = (y_{j+1} - y_j) / h_j, and M_0 = M_{N-1} = 0. The factors depend on the
  // temperatures only.
  if (nt_ >= 3) {
    const auto& tk = h.temperatures_c;
    const int n = nt_ - 2;  // unknowns M_1 .. M_{N-2}
    thomas_cprime_.assign(n, 0.0);
    thomas_denom_.assign(n, 0.0);
    for (int k = 0; k < n; ++k) {
      const int j = k + 1;
      const double hl = tk[j] - tk[j - 1], hr = tk[j + 1] - tk[j];
      thomas_denom_[k] = 2 * (hl + hr) - (k > 0 ? hl * thomas_cprime_[k - 1] : 0.0);
      thomas_cprime_[k] = hr / thomas_denom_[k];
    }
  }
  // The tables, uninitialised: every element is written by ConvertBlock (the pages are
  // first touched by the workers, in parallel).
  table_size_ = static_cast<size_t>(nt_) * np_ * na_;
  // (Transparent huge pages were measured slower here: compaction on first touch.)
  // (The stroke table S is not copied here: Open maps it from the file, or reads it into
  // strokes_.owned; the constructor from a Database takes its vector. S_C is formed in
  // the kernels.) The tables below are anonymous mappings of their own, released in
  // slices (database/mapped_memory.h).
  moments_ = database::PageBuffer(table_size_ * sizeof(float));
  sg_ = database::PageBuffer(static_cast<size_t>(np_) * na_ * sizeof(double));
  inside_.reset(new std::uint8_t[static_cast<size_t>(np_) * na_]);
  entry_released_.assign(static_cast<size_t>(nt_) * np_, 0);
  entry_unsafe_.assign(static_cast<size_t>(nt_) * np_, 0);
  if (db_.reports.size() == entry_unsafe_.size())
    for (size_t e = 0; e < entry_unsafe_.size(); ++e)
      entry_unsafe_[e] = db_.status[e] == database::EntryStatus::kConverged && db_.reports[e].safe == 0;
  released_actuators_.assign(static_cast<size_t>(nt_) * np_, {});
}

void Interpolator::ConvertBlock(int p0, int p1, const std::int8_t* status, size_t status_t_stride) {
  const database::DatabaseHeader& h = db_.header;
  const size_t slab = static_cast<size_t>(np_) * na_;
  // The block's rows of the moment and S_G tables are first written here.
  database::PrefaultForWrite(sg_.as<double>() + static_cast<size_t>(p0) * na_, static_cast<size_t>(p1 - p0) * na_ * sizeof(double));
  for (int t = 0; t < nt_; ++t)
    database::PrefaultForWrite(moments_.as<float>() + t * slab + static_cast<size_t>(p0) * na_,
                               static_cast<size_t>(p1 - p0) * na_ * sizeof(float));
  // S_G of the block's standard paraboloids, and the released flags.
  for (int p = p0; p < p1; ++p)
    GeometricStrokes(h.layout.points[p].direction, sg_.as<double>() + static_cast<size_t>(p) * na_, nullptr,
                     inside_.get() + static_cast<size_t>(p) * na_);
  for (int t = 0; t < nt_; ++t)
    for (int p = p0; p < p1; ++p) {
      const size_t e = static_cast<size_t>(t) * np_ + p;
      const std::int8_t* st = status + t * status_t_stride + static_cast<size_t>(p - p0) * na_;
      std::int8_t released = 0;
      for (int a = 0; a < na_; ++a) released |= st[a];
      entry_released_[e] = released != 0;
      // (Each worker writes only its own block's entries.)
      if (released)
        for (int a = 0; a < na_; ++a)
          if (st[a] != 0) released_actuators_[e].push_back(a);
    }
  // Spline moments, point by point, from its rows of S_C (formed here, in cache).
  const int n = nt_ - 2;
  thread_local std::vector<double> m, sc;
  for (int p = p0; p < p1; ++p) {
    const size_t off = static_cast<size_t>(p) * na_;
    if (n >= 1) {
      sc.resize(static_cast<size_t>(nt_) * na_);
      for (int t = 0; t < nt_; ++t) CorrectedStrokes(t, p, sc.data() + static_cast<size_t>(t) * na_);
    }
    std::fill_n(moments_.as<float>() + off, na_, 0.0f);
    std::fill_n(moments_.as<float>() + static_cast<size_t>(nt_ - 1) * slab + off, na_, 0.0f);
    if (n < 1) continue;
    const auto& tk = h.temperatures_c;
    m.resize(static_cast<size_t>(n) * na_);
    for (int k = 0; k < n; ++k) {
      const int j = k + 1;
      const double hl = tk[j] - tk[j - 1], hr = tk[j + 1] - tk[j];
      // Reciprocals instead of divisions in the inner loop (a few ulp of difference;
      // the moments are stored in single precision).
      const double lower = hl, inv_denom = 1.0 / thomas_denom_[k], six_hr = 6.0 / hr, six_hl = 6.0 / hl;
      double* mk = m.data() + static_cast<size_t>(k) * na_;
      const double* yl = sc.data() + static_cast<size_t>(j - 1) * na_;
      const double* yc = sc.data() + static_cast<size_t>(j) * na_;
      const double* yr = sc.data() + static_cast<size_t>(j + 1) * na_;
      if (k == 0) {
        for (int i = 0; i < na_; ++i) mk[i] = ((yr[i] - yc[i]) * six_hr - (yc[i] - yl[i]) * six_hl) * inv_denom;
      } else {
        const double* prev = m.data() + static_cast<size_t>(k - 1) * na_;
        for (int i = 0; i < na_; ++i) mk[i] = ((yr[i] - yc[i]) * six_hr - (yc[i] - yl[i]) * six_hl - lower * prev[i]) * inv_denom;
      }
    }
    for (int k = n - 2; k >= 0; --k) {
      double* mk = m.data() + static_cast<size_t>(k) * na_;
      const double* next = m.data() + static_cast<size_t>(k + 1) * na_;
      for (int i = 0; i < na_; ++i) mk[i] -= thomas_cprime_[k] * next[i];
    }
    for (int k = 0; k < n; ++k) {
      float* out = moments_.as<float>() + static_cast<size_t>(k + 1) * slab + off;
      const double* mk = m.data() + static_cast<size_t>(k) * na_;
      for (int i = 0; i < na_; ++i) out[i] = static_cast<float>(mk[i]);
    }
  }
}

void Interpolator::CorrectedStrokes(int t_index, int point, double* out) const {
  if (t_index < 0 || t_index >= nt_ || point < 0 || point >= np_)
    throw std::out_of_range(fmt::format("entry (temperature {}, point {}) is not in the database ({} x {})", t_index, point, nt_, np_));
  const UnalignedDouble* y = Row(t_index, point);
  const double* s0 = db_.header.s0_m.data();
  const double* g = sg_.as<double>() + static_cast<size_t>(point) * na_;
  for (int a = 0; a < na_; ++a) {
    const double d = s0[a] + g[a];
    out[a] = y[a] - d;
  }
}

const std::vector<int>& Interpolator::ReleasedActuators(int t_index, int point) const {
  if (t_index < 0 || t_index >= nt_ || point < 0 || point >= np_)
    throw std::out_of_range(fmt::format("entry (temperature {}, point {}) is not in the database ({} x {})", t_index, point, nt_, np_));
  return released_actuators_[static_cast<size_t>(t_index) * np_ + point];
}

size_t Interpolator::mapped_table_bytes() const { return strokes_.mapped() ? table_size_ * sizeof(double) : 0; }

size_t Interpolator::table_bytes() const {
  const size_t pa = static_cast<size_t>(np_) * na_;
  size_t bytes = strokes_.owned_bytes() + pa * sizeof(double) + table_size_ * sizeof(float) + entry_released_.size() + pa /* inside_ */ +
                 strokes_.rows.size() * sizeof(void*);
  if (const EdgeState* e = edge_ready_.load(std::memory_order_acquire))
    bytes += e->model.step_m.size() * sizeof(float) + e->model.kappa.size() * sizeof(double) +
             db_.header.layout.triangles.size() * na_ /* tri_membership */ + e->lists.bytes() + e->released.bytes() +
             e->model.coupling_bytes();
  return bytes;
}

void Interpolator::GeometricStrokes(const Eigen::Vector3d& axis, double* out) const { GeometricStrokes(axis, out, nullptr, nullptr); }

void Interpolator::GeometricStrokes(const Eigen::Vector3d& axis, double* out, double* cos_out, std::uint8_t* inside_out) const {
  const geometry::Paraboloid para(para_, axis);
  const double cos_rim = para.rim_cos(), n0 = para.axis().x(), n1 = para.axis().y(), n2 = para.axis().z();
  const double *x = node_x_.data(), *y = node_y_.data(), *z = node_z_.data();
  for (int a = 0; a < na_; ++a) {
    const double c = x[a] * n0 + y[a] * n1 + z[a] * n2;
    out[a] = c >= cos_rim ? -para.Deviation(c) : 0.0;
    if (cos_out) cos_out[a] = c;
    if (inside_out) inside_out[a] = c >= cos_rim;
  }
}

void Interpolator::AddEdgeSteps(const EdgeState& edge, const geometry::Paraboloid& para, int triangle, const std::array<int, 6>& ids,
                                const std::array<double, 6>& w, const std::uint8_t* differ, double* out) const {
  const double cos_rim = rim_cos_, n0 = para.axis().x(), n1 = para.axis().y(), n2 = para.axis().z();
  const mesh::TriangleNodes& nodes = db_.header.layout.triangles[triangle];
  // Where node ids[k] is in the lists' copies (the layout's order of the triangle's
  // nodes; ids is that order too, as the locator's weights are, but nothing here relies
  // on it): every sum is taken in the order of ids.
  std::array<int, 6> at;
  for (int k = 0; k < 6; ++k) {
    int j = 0;
    while (j < 5 && nodes[j] != ids[k]) ++j;
    at[k] = j;
  }
  // The mixed actuators: the apex's membership (0 or 1) always differs from 2.
  const EdgeState::TriangleLists& tl = edge.lists;
  const int b = tl.begin[triangle], n = tl.begin[triangle + 1] - b;
  if (n > 0) {
    thread_local std::vector<double> acc;
    if (acc.size() < static_cast<size_t>(tl.max_entries)) acc.resize(tl.max_entries);  // once per thread (and database)
    const std::uint8_t* in[6];
    const float* st[6];
    for (int k = 0; k < 6; ++k) in[k] = tl.inside[at[k]].data() + b, st[k] = tl.step_m[at[k]].data() + b;
    const double axis[3] = {n0, n1, n2};
    MixedStepsKernel(n, axis, cos_rim, tl.node_x.data() + b, tl.node_y.data() + b, tl.node_z.data() + b, in, st, w.data(), acc.data());
    for (int i = 0; i < n; ++i) out[tl.actuator[b + i]] += acc[i];
  }
  // The flagged ones (all six nodes on one side, the apex on the other), eight flags at a time.
  for (int a0 = 0; a0 < na_; a0 += 8) {
    std::uint64_t word;
    std::memcpy(&word, differ + a0, sizeof(word));
    if (word == 0) continue;
    for (int a = a0; a < std::min(na_, a0 + 8); ++a) {
      if (!differ[a]) continue;
      const std::uint8_t tm = inside_[static_cast<size_t>(ids[0]) * na_ + a];  // the six nodes' common membership
      const int hp = 1 - tm;
      double acc = 0;
      for (int k = 0; k < 6; ++k) {
        const size_t pk = static_cast<size_t>(ids[k]) * na_ + a;
        acc += w[k] * (hp - inside_[pk]) * edge.model.step_m[pk];
      }
      out[a] += acc;
    }
  }
}

void Interpolator::AddCouplingSteps(const EdgeState& edge, const geometry::Paraboloid& para, int triangle, const std::array<int, 6>& ids,
                                    const std::array<double, 6>& w, double* out) const {
  const EdgeModel& m = edge.model;
  if (m.tri_source_begin.empty()) return;
  const double cos_rim = rim_cos_, n0 = para.axis().x(), n1 = para.axis().y(), n2 = para.axis().z();
  const std::uint8_t* tm = edge.tri_membership.get() + static_cast<size_t>(triangle) * na_;
  const float* jp[6];
  const std::uint8_t* in[6];
  for (int k = 0; k < 6; ++k) {
    jp[k] = m.jump_m.data() + static_cast<size_t>(ids[k]) * na_;
    in[k] = inside_.get() + static_cast<size_t>(ids[k]) * na_;
  }
  for (int i = m.tri_source_begin[triangle]; i < m.tri_source_begin[triangle + 1]; ++i) {
    const int b = m.tri_source[i];
    // The source's membership at the apex, as the edge kernels decide it (the node's
    // cosine to the axis against the database's rim).
    const int hp = node_x_[b] * n0 + node_y_[b] * n1 + node_z_[b] * n2 >= cos_rim;
    if (hp == tm[b]) continue;
    double d = 0;
    for (int k = 0; k < 6; ++k) d += w[k] * (hp - in[k][b]) * jp[k][b];
    for (int c = m.coupling_begin[b]; c < m.coupling_begin[b + 1]; ++c) out[m.coupled[c]] += m.coupling[c] * d;
  }
}

void Interpolator::AddReleasedBranches(const EdgeState& edge, const QueryResult& r, const SplineFactors& f, const Eigen::Vector3d& L,
                                       const Eigen::Vector3d& dL, double dfa, double dfb, double* s, double* v) const {
  const ReleasedBranches& rb = edge.released;
  if (!HasReleasedRecords(rb, r.triangle)) return;
  std::array<double, 6> pw, dpw;
  PiecewiseLinearWeights(L, dL, &pw, v ? &dpw : nullptr);
  // The six-node weights' rates (the strokes' own weights are r.spatial_weights).
  const std::array<double, 6> dqw = {(4 * L[0] - 1) * dL[0], (4 * L[1] - 1) * dL[1], (4 * L[2] - 1) * dL[2],
                                     4 * (L[0] * dL[1] + L[1] * dL[0]), 4 * (L[1] * dL[2] + L[2] * dL[1]), 4 * (L[2] * dL[0] + L[0] * dL[2])};
  const int choice = edge_options_.released_choice;
  const double width = edge_options_.released_switch_width;
  for (int rec = rb.tri_begin[r.triangle]; rec < rb.tri_begin[r.triangle + 1]; ++rec) {
    const int a = rb.actuator[rec];
    double dc0 = 0, dc1 = 0;
    const double* g = rb.gap_m.data() + static_cast<size_t>(rec) * nt_ * 6;
    const double c0 = ReleasedCorrection(g + f.j * 6, rb.sign[rec], pw, r.spatial_weights, &dpw, &dqw, choice, width, v ? &dc0 : nullptr);
    const double c1 = f.j1 == f.j ? c0
                                  : ReleasedCorrection(g + f.j1 * 6, rb.sign[rec], pw, r.spatial_weights, &dpw, &dqw, choice, width,
                                                       v ? &dc1 : nullptr);
    if (f.j1 == f.j) dc1 = dc0;
    s[a] += f.fa * c0 + f.fb * c1;
    if (v) v[a] += f.fa * dc0 + f.fb * dc1 + dfa * c0 + dfb * c1;
  }
}

void Interpolator::EdgeModelPart(const EdgeState& edge, const Eigen::Vector3d& n, const Eigen::Vector3d& dn, const QueryResult& r,
                                 const std::array<double, 6>* dw, double* s, double* v) const {
  // S0 + k_a S_G(P) - kappa_a sum_k w_k S_G(P_k) + sum_k w_k (H(P) - H_k) s_k + (the
  // caller's loop) sum_k w_k S_C,k. The gain term kappa_a S_G is rounded to single
  // precision here as at the nodes in the row kernel AddEdgeRows (so that it cancels
  // exactly at the standard paraboloids); its sum over the nodes is taken there.
  const geometry::Paraboloid para(para_, n);
  const double d[3] = {dn.x(), dn.y(), dn.z()};
  thread_local std::vector<std::uint8_t> differ;
  if (differ.size() != static_cast<size_t>(na_ + 8)) differ.assign(na_ + 8, 0);  // the padding stays 0
  EdgeGeometricKernel(na_, para, rim_cos_, node_x_.data(), node_y_.data(), node_z_.data(), db_.header.s0_m.data(), edge.model.kappa.data(),
                      edge.tri_membership.get() + static_cast<size_t>(r.triangle) * na_, d, s, v, differ.data());
  AddEdgeSteps(edge, para, r.triangle, r.point_ids, r.spatial_weights, differ.data(), s);
  AddCouplingSteps(edge, para, r.triangle, r.point_ids, r.spatial_weights, s);
  if (v) {
    AddEdgeSteps(edge, para, r.triangle, r.point_ids, *dw, differ.data(), v);
    AddCouplingSteps(edge, para, r.triangle, r.point_ids, *dw, v);
  }
}

void Interpolator::GeometricPart(const Eigen::Vector3d& n, const Eigen::Vector3d& dn, double* s, double* v) const {
  const geometry::Paraboloid para(para_, n);
  const double d[3] = {dn.x(), dn.y(), dn.z()};
  GeometricKernel(na_, para, node_x_.data(), node_y_.data(), node_z_.data(), db_.header.s0_m.data(), d, s, v);
}

QueryResult Interpolator::Query(double azimuth_deg, double zenith_deg, double temperature_c, Method method) const {
  if (!std::isfinite(azimuth_deg) || !std::isfinite(zenith_deg)) {
    QueryResult r;
    r.status = QueryStatus::kInvalidInput;
    r.message = fmt::format("apex ({}, {}) deg is not finite", azimuth_deg, zenith_deg);
    return r;
  }
  if (zenith_deg < 0 || zenith_deg > 180) {
    // Not reinterpreted as the direction (azimuth + 180, -zenith): that is another apex.
    QueryResult r;
    r.status = QueryStatus::kInvalidInput;
    r.message = fmt::format("zenith {} deg is outside [0, 180] deg (a zenith angle is never negative)", zenith_deg);
    return r;
  }
  return QueryAxis(geometry::AxisFromPointing(azimuth_deg, zenith_deg), temperature_c, method);
}

QueryResult Interpolator::QueryAxis(const Eigen::Vector3d& axis, double temperature_c, Method method) const {
  QueryResult r;
  QueryAxisInto(axis, temperature_c, method, &r);
  return r;
}

bool Interpolator::Locate(const Eigen::Vector3d& axis, double temperature_c, QueryResult* r) const {
  r->any_released = r->any_failed = r->any_unsafe = r->rim_sliver = false;
  r->triangle = -1;
  r->message.clear();
  if (!std::isfinite(temperature_c) || !axis.allFinite() || axis.norm() == 0) {
    r->status = QueryStatus::kInvalidInput;
    r->message = "non-finite apex or temperature";
    return false;
  }
  if (nt_ >= 2) {
    if (spline_->Weights(temperature_c, &r->temperature_weights) != SplineStatus::kOk) {
      r->status = QueryStatus::kTemperatureOutOfRange;
      r->message = fmt::format("temperature {} degC is outside the database range [{}, {}] degC", temperature_c,
                               db_.header.temperatures_c.front(), db_.header.temperatures_c.back());
      return false;
    }
  } else {
    if (temperature_c != db_.header.temperatures_c[0]) {
      r->status = QueryStatus::kTemperatureOutOfRange;
      r->message = fmt::format("the database holds only {} degC", db_.header.temperatures_c[0]);
      return false;
    }
    r->temperature_weights.assign(1, 1.0);
  }
  const SpatialWeights sw = ComputeSpatialWeights(db_.header.layout, *locator_, axis.normalized());
  if (sw.location.status == LocateStatus::kOutsideCap || sw.location.status == LocateStatus::kOutsideLayout ||
      sw.location.status == LocateStatus::kInvalidDirection) {
    r->status = sw.location.status == LocateStatus::kOutsideCap      ? QueryStatus::kOutsideCap
                : sw.location.status == LocateStatus::kOutsideLayout ? QueryStatus::kOutsideLayout
                                                                     : QueryStatus::kInvalidInput;
    r->message = fmt::format("apex at zenith {:.6g} deg: {}", sw.location.zenith_deg, LocateStatusName(sw.location.status));
    return false;
  }
  r->rim_sliver = sw.location.status == LocateStatus::kRimSliver;
  r->triangle = sw.location.triangle;
  for (int k = 0; k < 6; ++k) {
    r->point_ids[k] = sw.weights.ids[k];
    r->spatial_weights[k] = sw.weights.weights[k];
  }
  for (int t = 0; t < nt_; ++t)
    for (int k = 0; k < 6; ++k) {
      const size_t e = static_cast<size_t>(t) * np_ + r->point_ids[k];
      if (db_.status[e] != database::EntryStatus::kConverged) r->any_failed = true;
      if (entry_released_[e]) r->any_released = true;
      if (entry_unsafe_[e]) r->any_unsafe = true;
    }
  if (r->any_failed) {
    r->status = QueryStatus::kFailedEntries;
    r->message = fmt::format("triangle {} uses entries that failed or are pending; no strokes", r->triangle);
    return false;
  }
  return true;
}

Interpolator::SplineFactors Interpolator::FactorsAt(double temperature_c) const {
  const auto& tk = db_.header.temperatures_c;
  SplineFactors f;
  while (f.j + 2 < nt_ && temperature_c > tk[f.j + 1]) ++f.j;
  f.j1 = std::min(f.j + 1, nt_ - 1);
  if (nt_ >= 2) {
    f.h = tk[f.j1] - tk[f.j];
    f.fa = (tk[f.j1] - temperature_c) / f.h;
  }
  f.fb = 1.0 - f.fa;
  f.ca = (f.fa * f.fa * f.fa - f.fa) * f.h * f.h / 6;
  f.cb = (f.fb * f.fb * f.fb - f.fb) * f.h * f.h / 6;
  return f;
}

Interpolator::NodeRows Interpolator::RowsOf(const SplineFactors& f, int p) const {
  const size_t slab = static_cast<size_t>(np_) * na_, off = static_cast<size_t>(p) * na_;
  const float* moments = moments_.as<const float>();
  return {Row(f.j, p), Row(f.j1, p), moments + f.j * slab + off, moments + f.j1 * slab + off, sg_.as<const double>() + off};
}

void Interpolator::QueryAxisInto(const Eigen::Vector3d& axis, double temperature_c, Method method, QueryResult* r) const {
  if (!Locate(axis, temperature_c, r)) return;
  r->strokes_m.resize(na_);
  double* s = r->strokes_m.data();
  // S0 + (improved: S_G(P); initial: sum_k w_k S_G(P_k)) + sum_t sum_k w_t w_k S_C.
  const EdgeState* edge = method == Method::kEdgeModel ? &Edge() : nullptr;
  if (method == Method::kImproved) {
    GeometricPart(axis.normalized(), Eigen::Vector3d::Zero(), s, nullptr);
  } else if (method == Method::kEdgeModel) {
    EdgeModelPart(*edge, axis.normalized(), Eigen::Vector3d::Zero(), *r, nullptr, s, nullptr);
  } else {
    const std::vector<double>& s0 = db_.header.s0_m;
    for (int a = 0; a < na_; ++a) s[a] = s0[a];
    for (int k = 0; k < 6; ++k) {
      const double w = r->spatial_weights[k];
      const double* g = sg_.as<double>() + static_cast<size_t>(r->point_ids[k]) * na_;
      for (int a = 0; a < na_; ++a) s[a] += w * g[a];
    }
  }
  const SplineFactors f = FactorsAt(temperature_c);
  const double* s0 = db_.header.s0_m.data();
  for (int k = 0; k < 6; ++k) {
    const double w = r->spatial_weights[k];
    if (w == 0.0) continue;
    const auto [y0, y1, m0, m1, g] = RowsOf(f, r->point_ids[k]);
    if (method == Method::kEdgeModel) {
      const double ws[4] = {w * f.fa, w * f.fb, w * f.ca, w * f.cb};
      AddEdgeRows(na_, w, ws, 0.0, nullptr, y0, y1, m0, m1, edge->model.kappa.data(), s0, g, s, nullptr);
    } else {
      AddRows(na_, w * f.fa, w * f.fb, w * f.ca, w * f.cb, y0, y1, m0, m1, s0, g, s);
    }
  }
  if (method == Method::kEdgeModel && HasReleasedRecords(edge->released, r->triangle))
    AddReleasedBranches(*edge, *r, f, TriangleAreaCoordinates(db_.header.layout, r->triangle, axis), Eigen::Vector3d::Zero(), 0, 0, s,
                        nullptr);
  r->status = QueryStatus::kOk;
}

void Interpolator::QueryRateInto(const Eigen::Vector3d& axis, const Eigen::Vector3d& axis_rate, double temperature_c,
                                 double temperature_rate_c_per_s, Method method, QueryResult* r, Eigen::VectorXd* rate) const {
  if (!Locate(axis, temperature_c, r)) return;
  r->strokes_m.resize(na_);
  rate->resize(na_);
  double* __restrict s = r->strokes_m.data();
  double* __restrict v = rate->data();
  // The unit apex and its rate: n = p / |p|, dn = (I - n n^T) dp / |p|.
  const double len = axis.norm();
  const Eigen::Vector3d n = axis / len;
  const Eigen::Vector3d dn = (axis_rate - n * n.dot(axis_rate)) / len;
  // Gnomonic coordinates lambda_i = V_i / sum V, V_i = p . c_i (c_1 = v2 x v3, ...):
  // d lambda_i = (c_i . dp - lambda_i sum_j c_j . dp) / sum V (homogeneous of degree 0,
  // so p = n, dp = dn).
  const auto& L = db_.header.layout;
  const Eigen::Vector3d& v1 = L.NodeDirection(r->triangle, 0);
  const Eigen::Vector3d& v2 = L.NodeDirection(r->triangle, 1);
  const Eigen::Vector3d& v3 = L.NodeDirection(r->triangle, 2);
  const Eigen::Vector3d c[3] = {v2.cross(v3), v3.cross(v1), v1.cross(v2)};
  const Eigen::Vector3d vol(n.dot(c[0]), n.dot(c[1]), n.dot(c[2]));
  const Eigen::Vector3d dvol(dn.dot(c[0]), dn.dot(c[1]), dn.dot(c[2]));
  const double sum = vol.sum(), dsum = dvol.sum();
  const Eigen::Vector3d lam = vol / sum;
  const Eigen::Vector3d dlam = (dvol - lam * dsum) / sum;
  // Shape functions: Phi_i = L_i (2 L_i - 1), Phi_4 = 4 L1 L2, Phi_5 = 4 L2 L3, Phi_6 = 4 L3 L1.
  const std::array<double, 6> dw = {(4 * lam[0] - 1) * dlam[0],
                                    (4 * lam[1] - 1) * dlam[1],
                                    (4 * lam[2] - 1) * dlam[2],
                                    4 * (lam[0] * dlam[1] + lam[1] * dlam[0]),
                                    4 * (lam[1] * dlam[2] + lam[2] * dlam[1]),
                                    4 * (lam[2] * dlam[0] + lam[0] * dlam[2])};
  // The first terms: S0 + S_G and dS_G/dt (improved), or S0 + sum_k w_k S_G(P_k) and its
  // rate (initial), in the order of QueryAxisInto.
  const EdgeState* edge = method == Method::kEdgeModel ? &Edge() : nullptr;
  if (method == Method::kImproved) {
    GeometricPart(n, dn, s, v);
  } else if (method == Method::kEdgeModel) {
    // The strokes' first terms as in QueryAxisInto; their rate: k_a dS_G = -(1 + kappa_a)
    // rho'(c) node_dir . dn inside the aperture, and the steps' weights move with dw.
    EdgeModelPart(*edge, n, dn, *r, &dw, s, v);
  } else {
    const double* s0 = db_.header.s0_m.data();
    for (int a = 0; a < na_; ++a) s[a] = s0[a], v[a] = 0.0;
    for (int k = 0; k < 6; ++k) {
      const double w = r->spatial_weights[k], dwk = dw[k];
      const double* __restrict g = sg_.as<double>() + static_cast<size_t>(r->point_ids[k]) * na_;
      for (int a = 0; a < na_; ++a) s[a] += w * g[a], v[a] += dwk * g[a];
    }
  }
  // The spline interval, its factors and their time derivatives.
  const SplineFactors f = FactorsAt(temperature_c);
  const double tr = nt_ >= 2 ? temperature_rate_c_per_s : 0.0;
  const double dfa = -tr / f.h, dfb = tr / f.h, dca = -(3 * f.fa * f.fa - 1) * f.h / 6 * tr, dcb = (3 * f.fb * f.fb - 1) * f.h / 6 * tr;
  // One pass over the four rows of each node for the strokes and their rate. A node of
  // zero weight adds exactly 0 to the strokes (as QueryAxisInto, which skips it) but
  // its shape function's derivative need not vanish.
  const double* s0 = db_.header.s0_m.data();
  for (int k = 0; k < 6; ++k) {
    const double w = r->spatial_weights[k];
    const auto [y0, y1, m0, m1, g] = RowsOf(f, r->point_ids[k]);
    const double ws[4] = {w * f.fa, w * f.fb, w * f.ca, w * f.cb};
    const double dws[4] = {dw[k] * f.fa + w * dfa, dw[k] * f.fb + w * dfb, dw[k] * f.ca + w * dca, dw[k] * f.cb + w * dcb};
    if (method == Method::kEdgeModel) {
      // As QueryAxisInto's edge-model loop (the same bits for the strokes), and its rate.
      AddEdgeRows(na_, w, ws, dw[k], dws, y0, y1, m0, m1, edge->model.kappa.data(), s0, g, s, v);
    } else if (w == 0.0) {
      AddRate(na_, dws, y0, y1, m0, m1, s0, g, v);
    } else {
      AddRowsAndRate(na_, ws, dws, y0, y1, m0, m1, s0, g, s, v);
    }
  }
  // The strokes' area coordinates as QueryAxisInto's (the same bits), their rate dlam.
  if (method == Method::kEdgeModel && HasReleasedRecords(edge->released, r->triangle))
    AddReleasedBranches(*edge, *r, f, TriangleAreaCoordinates(L, r->triangle, axis), dlam, dfa, dfb, s, v);
  r->status = QueryStatus::kOk;
}

}  // namespace fastcal::interp
