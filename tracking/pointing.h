// Where the source is over time (docs/tracking.md "Inputs"): an ICRS source through
// ERFA, a fixed direction, or a table of (UTC, azimuth, zenith) from another planner;
// and the ambient temperature over time (fixed, or a table spline-interpolated).
// Times are seconds after the track's start (SI seconds, tracking/astrometry.h).
#pragma once

#include "tracking/astrometry.h"
#include "tracking/site.h"

#include <memory>
#include <string>
#include <vector>

namespace fastcal::tracking {

class PointingPath {
 public:
  virtual ~PointingPath() = default;
  // The observed direction of the source t_s seconds after the start, and its rate.
  // Throws std::invalid_argument naming the input if t_s is outside what it covers.
  virtual ObservedDirection At(double t_s) = 0;
  virtual std::string Describe() const = 0;
};

// An ICRS source observed from the site from `start` on.
std::unique_ptr<PointingPath> MakeSourcePath(const IcrsSource& source, const SiteConfig& site, const AstrometryOptions& options,
                                             const UtcTime& start);
// A fixed compass azimuth and zenith angle [deg] (rate 0).
std::unique_ptr<PointingPath> MakeFixedPath(double compass_azimuth_deg, double zenith_deg);

// A table of directions: rows (UTC, azimuth_deg, zenith_deg), times strictly
// increasing; between rows the direction moves along the great circle at a constant
// rate (its rate is that of the row interval; at a row, the later interval's).
// `model_frame`: the azimuths are in the model frame (from +x toward +y), else compass.
// Refuses (throws) times outside the table.
struct PointingTable {
  std::vector<double> t_s;           // seconds after `start`
  std::vector<Eigen::Vector3d> enu;  // unit, toward the source
  std::string origin;                // the file, for messages
};
// Reads a CSV with a header naming columns utc, azimuth_deg, zenith_deg (any order,
// other columns ignored). Throws std::runtime_error naming the file, line and column.
PointingTable ReadPointingCsv(const std::string& path, const SiteConfig& site, bool model_frame, const UtcTime& start);
std::unique_ptr<PointingPath> MakeTablePath(PointingTable table);

// The ambient temperature: a constant, or the natural cubic spline (second derivative
// zero at both ends) through a table of (UTC, temperature_c), with its time derivative.
class TemperatureProfile {
 public:
  explicit TemperatureProfile(double temperature_c);
  // Rows (t_s, T) with t_s strictly increasing, at least 2; throws naming `origin`.
  TemperatureProfile(std::vector<double> t_s, std::vector<double> temperature_c, std::string origin);
  // Reads a CSV with columns utc, temperature_c (header). Throws naming file and line.
  static TemperatureProfile ReadCsv(const std::string& path, const UtcTime& start);
  // Temperature [degC] and dT/dt [degC/s] at t_s; throws std::invalid_argument naming
  // the table if t_s is outside it.
  void At(double t_s, double* temperature_c, double* rate_c_per_s) const;
  // Throws unless the profile covers [t0_s, t1_s] (message names the table and the span).
  void CheckCovers(double t0_s, double t1_s) const;
  bool fixed() const { return t_.empty(); }
  std::string Describe() const;

 private:
  double fixed_c_ = 0;
  std::vector<double> t_, y_, m_;  // knots, values, second derivatives
  std::string origin_;
};

}  // namespace fastcal::tracking
