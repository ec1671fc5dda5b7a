#include "tracking/pointing.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>
#include <fmt/ranges.h>

namespace fastcal::tracking {

namespace {

constexpr double kDeg = M_PI / 180.0;

class SourcePath : public PointingPath {
 public:
  SourcePath(const IcrsSource& s, const SiteConfig& site, const AstrometryOptions& o, const UtcTime& start)
      : source_(s), observer_(site, o), start_(start) {}
  ObservedDirection At(double t_s) override { return observer_.Observe(source_, AddSeconds(start_, t_s)); }
  std::string Describe() const override {
    return fmt::format("ICRS source {} (RA {:.6f} deg, Dec {:.6f} deg)", source_.name.empty() ? "-" : source_.name, source_.ra_deg,
                       source_.dec_deg);
  }

 private:
  IcrsSource source_;
  Observer observer_;
  UtcTime start_;
};

class FixedPath : public PointingPath {
 public:
  FixedPath(double az, double zen) : d_(FromCompassAzZen(az, zen)) {}
  ObservedDirection At(double) override { return d_; }
  std::string Describe() const override {
    return fmt::format("fixed direction (compass azimuth {} deg, zenith {} deg)", d_.compass_azimuth_deg, d_.zenith_deg);
  }

 private:
  ObservedDirection d_;
};

class TablePath : public PointingPath {
 public:
  explicit TablePath(PointingTable t) : t_(std::move(t)) {}
  ObservedDirection At(double t_s) override {
    const auto& ts = t_.t_s;
    if (!(t_s >= ts.front() - 1e-9 && t_s <= ts.back() + 1e-9))
      throw std::invalid_argument(fmt::format("{}: time {:.3f} s after the start is outside the table ({:.3f} .. {:.3f} s)", t_.origin, t_s,
                                              ts.front(), ts.back()));
    size_t i = std::upper_bound(ts.begin(), ts.end(), t_s) - ts.begin();
    i = std::clamp<size_t>(i, 1, ts.size() - 1) - 1;
    const Eigen::Vector3d &a = t_.enu[i], &b = t_.enu[i + 1];
    const double h = ts[i + 1] - ts[i], s = (t_s - ts[i]) / h;
    const double omega = std::atan2(a.cross(b).norm(), a.dot(b));  // the arc [rad]
    Eigen::Vector3d p, dp;
    if (omega < 1e-12) {
      p = a;
      dp.setZero();
    } else {
      const double so = std::sin(omega);
      p = (std::sin((1 - s) * omega) * a + std::sin(s * omega) * b) / so;
      dp = (-std::cos((1 - s) * omega) * a + std::cos(s * omega) * b) * (omega / so / h);
    }
    ObservedDirection d = FromEnu(p);
    d.enu_rate_per_s = dp;
    return d;
  }
  std::string Describe() const override { return fmt::format("pointing table {} ({} rows)", t_.origin, t_.t_s.size()); }

 private:
  PointingTable t_;
};

// A small CSV reader: a header, then rows; cells trimmed; '#' lines skipped.
struct Csv {
  std::map<std::string, int> columns;
  std::vector<std::vector<std::string>> rows;
  std::vector<int> lines;
};

std::string Trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r"), e = s.find_last_not_of(" \t\r");
  return b == std::string::npos ? std::string() : s.substr(b, e - b + 1);
}

Csv ReadCsv(const std::string& path, const std::vector<std::string>& required) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(fmt::format("{}: cannot open", path));
  Csv c;
  std::string line;
  int n = 0;
  bool header = false;
  while (std::getline(in, line)) {
    ++n;
    const std::string t = Trim(line);
    if (t.empty() || t[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream ss(t);
    std::string cell;
    while (std::getline(ss, cell, ',')) cells.push_back(Trim(cell));
    if (!header) {
      for (size_t i = 0; i < cells.size(); ++i) c.columns[cells[i]] = static_cast<int>(i);
      for (const auto& r : required)
        if (!c.columns.count(r)) throw std::runtime_error(fmt::format("{}: line {}: the header has no column '{}'", path, n, r));
      header = true;
      continue;
    }
    if (cells.size() < c.columns.size())
      throw std::runtime_error(fmt::format("{}: line {}: {} cells, the header has {}", path, n, cells.size(), c.columns.size()));
    c.rows.push_back(cells);
    c.lines.push_back(n);
  }
  if (!header) throw std::runtime_error(fmt::format("{}: empty (expected a header with {})", path, fmt::join(required, ", ")));
  return c;
}

double Number(const Csv& c, size_t row, const std::string& col, const std::string& path) {
  const std::string& s = c.rows[row][c.columns.at(col)];
  size_t used = 0;
  double v = NAN;
  try {
    v = std::stod(s, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != s.size() || !std::isfinite(v))
    throw std::runtime_error(fmt::format("{}: line {}: column {}: '{}' is not a finite number", path, c.lines[row], col, s));
  return v;
}

double RowTime(const Csv& c, size_t row, const std::string& path, const UtcTime& start) {
  try {
    return SecondsBetween(start, ParseUtc(c.rows[row][c.columns.at("utc")]));
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(fmt::format("{}: line {}: {}", path, c.lines[row], e.what()));
  }
}

void CheckIncreasing(const std::vector<double>& t, const Csv& c, const std::string& path) {
  if (t.size() < 2) throw std::runtime_error(fmt::format("{}: needs at least 2 rows", path));
  for (size_t i = 1; i < t.size(); ++i)
    if (!(t[i] > t[i - 1])) throw std::runtime_error(fmt::format("{}: line {}: times must increase strictly", path, c.lines[i]));
}

}  // namespace

std::unique_ptr<PointingPath> MakeSourcePath(const IcrsSource& source, const SiteConfig& site, const AstrometryOptions& options,
                                             const UtcTime& start) {
  return std::make_unique<SourcePath>(source, site, options, start);
}

std::unique_ptr<PointingPath> MakeFixedPath(double compass_azimuth_deg, double zenith_deg) {
  if (!std::isfinite(compass_azimuth_deg) || !(zenith_deg >= 0 && zenith_deg <= 90))
    throw std::invalid_argument(
        fmt::format("fixed pointing: azimuth {} must be finite and zenith {} in [0, 90] deg", compass_azimuth_deg, zenith_deg));
  return std::make_unique<FixedPath>(compass_azimuth_deg, zenith_deg);
}

PointingTable ReadPointingCsv(const std::string& path, const SiteConfig& site, bool model_frame, const UtcTime& start) {
  const Csv c = ReadCsv(path, {"utc", "azimuth_deg", "zenith_deg"});
  PointingTable t;
  t.origin = path;
  for (size_t r = 0; r < c.rows.size(); ++r) {
    t.t_s.push_back(RowTime(c, r, path, start));
    double az = Number(c, r, "azimuth_deg", path);
    const double zen = Number(c, r, "zenith_deg", path);
    if (!(zen >= 0 && zen <= 90))
      throw std::runtime_error(fmt::format("{}: line {}: zenith_deg {} is outside [0, 90]", path, c.lines[r], zen));
    if (model_frame) az = site.CompassAzimuthDeg(az);
    t.enu.push_back(FromCompassAzZen(az, zen).enu);
  }
  CheckIncreasing(t.t_s, c, path);
  return t;
}

std::unique_ptr<PointingPath> MakeTablePath(PointingTable table) {
  if (table.t_s.size() < 2 || table.t_s.size() != table.enu.size())
    throw std::invalid_argument(table.origin + ": a pointing table needs at least 2 rows");
  return std::make_unique<TablePath>(std::move(table));
}

TemperatureProfile::TemperatureProfile(double temperature_c) : fixed_c_(temperature_c) {
  if (!std::isfinite(temperature_c)) throw std::invalid_argument("temperature must be finite");
}

TemperatureProfile::TemperatureProfile(std::vector<double> t_s, std::vector<double> y, std::string origin)
    : t_(std::move(t_s)), y_(std::move(y)), origin_(std::move(origin)) {
  const size_t n = t_.size();
  if (n < 2 || y_.size() != n) throw std::invalid_argument(origin_ + ": a temperature table needs at least 2 rows");
  for (size_t i = 1; i < n; ++i)
    if (!(t_[i] > t_[i - 1])) throw std::invalid_argument(origin_ + ": times must increase strictly");
  // Natural spline moments (Thomas algorithm), M_0 = M_{n-1} = 0.
  m_.assign(n, 0.0);
  if (n >= 3) {
    std::vector<double> cp(n, 0.0), d(n, 0.0);
    for (size_t i = 1; i + 1 < n; ++i) {
      const double hl = t_[i] - t_[i - 1], hr = t_[i + 1] - t_[i];
      const double rhs = 6 * ((y_[i + 1] - y_[i]) / hr - (y_[i] - y_[i - 1]) / hl);
      const double den = 2 * (hl + hr) - (i > 1 ? hl * cp[i - 1] : 0.0);
      cp[i] = hr / den;
      d[i] = (rhs - (i > 1 ? hl * d[i - 1] : 0.0)) / den;
    }
    for (size_t i = n - 2; i >= 1; --i) {
      m_[i] = d[i] - cp[i] * m_[i + 1];
      if (i == 1) break;
    }
  }
}

TemperatureProfile TemperatureProfile::ReadCsv(const std::string& path, const UtcTime& start) {
  const Csv c = tracking::ReadCsv(path, {"utc", "temperature_c"});
  std::vector<double> t, y;
  for (size_t r = 0; r < c.rows.size(); ++r) {
    t.push_back(RowTime(c, r, path, start));
    y.push_back(Number(c, r, "temperature_c", path));
  }
  CheckIncreasing(t, c, path);
  return TemperatureProfile(t, y, path);
}

void TemperatureProfile::At(double t_s, double* temperature_c, double* rate) const {
  if (fixed()) {
    *temperature_c = fixed_c_;
    *rate = 0;
    return;
  }
  if (!(t_s >= t_.front() - 1e-9 && t_s <= t_.back() + 1e-9))
    throw std::invalid_argument(fmt::format("{}: time {:.3f} s after the start is outside the temperature table ({:.3f} .. {:.3f} s)",
                                            origin_, t_s, t_.front(), t_.back()));
  size_t i = std::upper_bound(t_.begin(), t_.end(), t_s) - t_.begin();
  i = std::clamp<size_t>(i, 1, t_.size() - 1) - 1;
  const double h = t_[i + 1] - t_[i], a = (t_[i + 1] - t_s) / h, b = 1 - a;
  *temperature_c = a * y_[i] + b * y_[i + 1] + ((a * a * a - a) * m_[i] + (b * b * b - b) * m_[i + 1]) * h * h / 6;
  *rate = (y_[i + 1] - y_[i]) / h + (-(3 * a * a - 1) * m_[i] + (3 * b * b - 1) * m_[i + 1]) * h / 6;
}

void TemperatureProfile::CheckCovers(double t0_s, double t1_s) const {
  if (fixed()) return;
  if (t0_s < t_.front() - 1e-9 || t1_s > t_.back() + 1e-9)
    throw std::invalid_argument(
        fmt::format("{}: the temperature table covers {:.3f} .. {:.3f} s after the start, the track needs {:.3f} .. {:.3f} s", origin_,
                    t_.front(), t_.back(), t0_s, t1_s));
}

std::string TemperatureProfile::Describe() const {
  if (fixed()) return fmt::format("fixed {} degC", fixed_c_);
  return fmt::format("table {} ({} rows, natural cubic spline)", origin_, t_.size());
}

}  // namespace fastcal::tracking
