#include "interp/interpolator.h"

#include "interp/spatial_weights.h"

#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::interp {

const char* QueryStatusName(QueryStatus s) {
  switch (s) {
    case QueryStatus::kOk: return "ok";
    case QueryStatus::kOutsideCap: return "apex outside the calibrated cap";
    case QueryStatus::kOutsideLayout: return "apex outside the layout's triangles";
    case QueryStatus::kTemperatureOutOfRange: return "temperature outside the database range";
    case QueryStatus::kInvalidInput: return "invalid input";
    case QueryStatus::kFailedEntries: return "failed entries in the triangle used";
  }
  return "?";
}

std::unique_ptr<Interpolator> Interpolator::Open(const std::string& path) {
  return std::make_unique<Interpolator>(calib::ReadDatabase(path, /*load_tables=*/true));
}

Interpolator::Interpolator(calib::Database db) : db_(std::move(db)) {
  const calib::DatabaseHeader& h = db_.header;
  nt_ = db_.num_temperatures;
  np_ = db_.num_points;
  na_ = db_.num_actuators;
  if (db_.strokes_m.size() != static_cast<size_t>(nt_) * np_ * na_)
    throw std::runtime_error("interpolator: the database was read without its stroke table");
  if (h.node_positions_m.size() != static_cast<size_t>(3 * na_)) throw std::runtime_error("interpolator: node positions missing");
  para_config_.sphere_radius_m = h.sphere_radius_m;
  para_config_.paraboloid = h.paraboloid_convention == "cumcm" ? models::ParaboloidConvention::kCumcm : models::ParaboloidConvention::kFast;
  para_config_.focal_ratio = h.focal_ratio;
  para_config_.cumcm_focal_fraction = h.cumcm_focal_fraction;
  para_config_.aperture_diameter_m = h.aperture_diameter_m;
  node_dirs_.resize(na_, 3);
  for (int a = 0; a < na_; ++a) {
    const Eigen::Vector3d x(h.node_positions_m[3 * a], h.node_positions_m[3 * a + 1], h.node_positions_m[3 * a + 2]);
    node_dirs_.row(a) = x.normalized().transpose();
  }
  // S_G of every standard paraboloid, and S_C = S - S0 - S_G in place of S.
  sg_.resize(static_cast<size_t>(np_) * na_);
  for (int p = 0; p < np_; ++p) GeometricStrokes(h.layout.points[p].direction, sg_.data() + static_cast<size_t>(p) * na_);
  sc_ = std::move(db_.strokes_m);
  db_.strokes_m.clear();
  entry_released_.assign(static_cast<size_t>(nt_) * np_, 0);
  released_actuators_.assign(static_cast<size_t>(nt_) * np_, {});
  for (int t = 0; t < nt_; ++t)
    for (int p = 0; p < np_; ++p) {
      const size_t e = static_cast<size_t>(t) * np_ + p;
      double* s = sc_.data() + e * na_;
      const double* g = sg_.data() + static_cast<size_t>(p) * na_;
      for (int a = 0; a < na_; ++a) {
        s[a] -= h.s0_m[a] + g[a];
        if (db_.actuator_status[e * na_ + a] != 0) {
          entry_released_[e] = 1;
          released_actuators_[e].push_back(a);
        }
      }
    }
  db_.actuator_status.clear();
  db_.actuator_status.shrink_to_fit();
  // Natural-spline moments along T for every (point, actuator), by the Thomas
  // algorithm on whole [P x A] slabs: for interior knots
  //   h_{j-1} M_{j-1} + 2 (h_{j-1} + h_j) M_j + h_j M_{j+1} = 6 (d_j - d_{j-1}),
  // d_j = (y_{j+1} - y_j) / h_j, and M_0 = M_{N-1} = 0.
  const size_t slab = static_cast<size_t>(np_) * na_;
  moments_.assign(static_cast<size_t>(nt_) * slab, 0.0f);
  if (nt_ >= 3) {
    const auto& tk = h.temperatures_c;
    const int n = nt_ - 2;  // unknowns M_1 .. M_{N-2}
    std::vector<double> cprime(n), m(static_cast<size_t>(n) * slab);
    std::vector<double> denom(n);
    for (int k = 0; k < n; ++k) {
      const int j = k + 1;
      const double hl = tk[j] - tk[j - 1], hr = tk[j + 1] - tk[j];
      const double diag = 2 * (hl + hr), lower = hl, upper = hr;
      denom[k] = diag - (k > 0 ? lower * cprime[k - 1] : 0.0);
      cprime[k] = upper / denom[k];
      double* mk = m.data() + static_cast<size_t>(k) * slab;
      const double* yl = sc_.data() + static_cast<size_t>(j - 1) * slab;
      const double* yc = sc_.data() + static_cast<size_t>(j) * slab;
      const double* yr = sc_.data() + static_cast<size_t>(j + 1) * slab;
      const double* prev = k > 0 ? m.data() + static_cast<size_t>(k - 1) * slab : nullptr;
      for (size_t i = 0; i < slab; ++i) {
        const double rhs = 6 * ((yr[i] - yc[i]) / hr - (yc[i] - yl[i]) / hl);
        mk[i] = (rhs - (prev ? lower * prev[i] : 0.0)) / denom[k];
      }
    }
    for (int k = n - 2; k >= 0; --k) {
      double* mk = m.data() + static_cast<size_t>(k) * slab;
      const double* next = m.data() + static_cast<size_t>(k + 1) * slab;
      for (size_t i = 0; i < slab; ++i) mk[i] -= cprime[k] * next[i];
    }
    for (int k = 0; k < n; ++k)
      for (size_t i = 0; i < slab; ++i) moments_[static_cast<size_t>(k + 1) * slab + i] = static_cast<float>(m[static_cast<size_t>(k) * slab + i]);
  }
  locator_ = std::make_unique<TriangleLocator>(h.layout);
  spline_ = std::make_unique<NaturalCubicSpline>(h.temperatures_c.size() >= 2 ? h.temperatures_c
                                                                              : std::vector<double>{h.temperatures_c[0], h.temperatures_c[0] + 1});
}

const std::vector<int>& Interpolator::ReleasedActuators(int t_index, int point) const {
  if (t_index < 0 || t_index >= nt_ || point < 0 || point >= np_)
    throw std::out_of_range(fmt::format("entry (temperature {}, point {}) is not in the database ({} x {})", t_index, point, nt_, np_));
  return released_actuators_[static_cast<size_t>(t_index) * np_ + point];
}

size_t Interpolator::table_bytes() const {
  return (sc_.size() + sg_.size()) * sizeof(double) + moments_.size() * sizeof(float) + entry_released_.size();
}

void Interpolator::GeometricStrokes(const Eigen::Vector3d& axis, double* out) const {
  const calib::Paraboloid para(para_config_, axis);
  const double cos_rim = para.rim_cos();
  const Eigen::VectorXd c = node_dirs_ * para.axis();
  for (int a = 0; a < na_; ++a) out[a] = c[a] >= cos_rim ? -para.Deviation(c[a]) : 0.0;
}

QueryResult Interpolator::Query(double azimuth_deg, double zenith_deg, double temperature_c, Method method) const {
  if (!std::isfinite(azimuth_deg) || !std::isfinite(zenith_deg)) {
    QueryResult r;
    r.status = QueryStatus::kInvalidInput;
    r.message = fmt::format("apex ({}, {}) deg is not finite", azimuth_deg, zenith_deg);
    return r;
  }
  return QueryAxis(calib::AxisFromPointing(azimuth_deg, zenith_deg), temperature_c, method);
}

QueryResult Interpolator::QueryAxis(const Eigen::Vector3d& axis, double temperature_c, Method method) const {
  QueryResult r;
  QueryAxisInto(axis, temperature_c, method, &r);
  return r;
}

void Interpolator::QueryAxisInto(const Eigen::Vector3d& axis, double temperature_c, Method method, QueryResult* r) const {
  r->any_released = r->any_failed = r->rim_sliver = false;
  r->triangle = -1;
  r->message.clear();
  if (!std::isfinite(temperature_c) || !axis.allFinite() || axis.norm() == 0) {
    r->status = QueryStatus::kInvalidInput;
    r->message = "non-finite apex or temperature";
    return;
  }
  if (nt_ >= 2) {
    if (spline_->Weights(temperature_c, &r->temperature_weights) != SplineStatus::kOk) {
      r->status = QueryStatus::kTemperatureOutOfRange;
      r->message = fmt::format("temperature {} degC is outside the database range [{}, {}] degC", temperature_c,
                               db_.header.temperatures_c.front(), db_.header.temperatures_c.back());
      return;
    }
  } else {
    if (temperature_c != db_.header.temperatures_c[0]) {
      r->status = QueryStatus::kTemperatureOutOfRange;
      r->message = fmt::format("the database holds only {} degC", db_.header.temperatures_c[0]);
      return;
    }
    r->temperature_weights.assign(1, 1.0);
  }
  const SpatialWeights sw = ComputeSpatialWeights(db_.header.layout, *locator_, axis.normalized());
  if (sw.location.status == LocateStatus::kOutsideCap || sw.location.status == LocateStatus::kOutsideLayout ||
      sw.location.status == LocateStatus::kInvalidDirection) {
    r->status = sw.location.status == LocateStatus::kOutsideCap ? QueryStatus::kOutsideCap
                : sw.location.status == LocateStatus::kOutsideLayout ? QueryStatus::kOutsideLayout
                                                                     : QueryStatus::kInvalidInput;
    r->message = fmt::format("apex at zenith {:.6g} deg: {}", sw.location.zenith_deg, LocateStatusName(sw.location.status));
    return;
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
      if (db_.status[e] != calib::EntryStatus::kConverged) r->any_failed = true;
      if (entry_released_[e]) r->any_released = true;
    }
  if (r->any_failed) {
    r->status = QueryStatus::kFailedEntries;
    r->message = fmt::format("triangle {} uses entries that failed or are pending; no strokes", r->triangle);
    return;
  }
  r->strokes_m.resize(na_);
  double* s = r->strokes_m.data();
  // S0 + (improved: S_G(P); initial: sum_k w_k S_G(P_k)) + sum_t sum_k w_t w_k S_C.
  const std::vector<double>& s0 = db_.header.s0_m;
  if (method == Method::kImproved) {
    GeometricStrokes(axis.normalized(), s);
    for (int a = 0; a < na_; ++a) s[a] += s0[a];
  } else {
    for (int a = 0; a < na_; ++a) s[a] = s0[a];
    for (int k = 0; k < 6; ++k) {
      const double w = r->spatial_weights[k];
      const double* g = sg_.data() + static_cast<size_t>(r->point_ids[k]) * na_;
      for (int a = 0; a < na_; ++a) s[a] += w * g[a];
    }
  }
  // The spline interval and its factors.
  const auto& tk = db_.header.temperatures_c;
  int j = 0;
  while (j + 2 < nt_ && temperature_c > tk[j + 1]) ++j;
  const int j1 = std::min(j + 1, nt_ - 1);
  const double h = nt_ >= 2 ? tk[j1] - tk[j] : 1.0;
  const double fa = nt_ >= 2 ? (tk[j1] - temperature_c) / h : 1.0, fb = 1.0 - fa;
  const double ca = (fa * fa * fa - fa) * h * h / 6, cb = (fb * fb * fb - fb) * h * h / 6;
  const size_t slab = static_cast<size_t>(np_) * na_;
  for (int k = 0; k < 6; ++k) {
    const double w = r->spatial_weights[k];
    if (w == 0.0) continue;
    const size_t off = static_cast<size_t>(r->point_ids[k]) * na_;
    const double* y0 = sc_.data() + j * slab + off;
    const double* y1 = sc_.data() + j1 * slab + off;
    const float* m0 = moments_.data() + j * slab + off;
    const float* m1 = moments_.data() + j1 * slab + off;
    const double wa = w * fa, wb = w * fb, wca = w * ca, wcb = w * cb;
    for (int a = 0; a < na_; ++a) s[a] += wa * y0[a] + wb * y1[a] + wca * m0[a] + wcb * m1[a];
  }
  r->status = QueryStatus::kOk;
}

}  // namespace fastcal::interp
