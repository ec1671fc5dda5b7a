#include "tracking/astrometry.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <regex>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::tracking {

namespace {

constexpr double kDegToRad = M_PI / 180.0;
constexpr double kMasToRad = M_PI / (180.0 * 3600.0 * 1000.0);
constexpr double kArcsecToRad = M_PI / (180.0 * 3600.0);
constexpr double kDaySeconds = 86400.0;
constexpr double kEarthRotationRadPerS = 7.2921150e-5;  // sidereal (IERS Conventions)

}  // namespace

UtcTime ParseUtc(const std::string& text, std::vector<std::string>* warnings) {
  static const std::regex re(R"(^\s*(\d{4})-(\d{2})-(\d{2})[T ](\d{2}):(\d{2})(?::(\d{2}(?:\.\d+)?))?(Z|\+00:00|\+00)?\s*$)");
  std::smatch m;
  if (!std::regex_match(text, m, re))
    throw std::invalid_argument(fmt::format("time '{}': unknown format (expected ISO 8601 UTC, e.g. 2026-01-15T16:30:00Z)", text));
  const int iy = std::stoi(m[1]), im = std::stoi(m[2]), id = std::stoi(m[3]), ih = std::stoi(m[4]), imin = std::stoi(m[5]);
  const double sec = m[6].matched ? std::stod(m[6]) : 0.0;
  if (iy < 1900 || iy > 2200)
    throw std::invalid_argument(fmt::format("time '{}': year {} is outside [1900, 2200] (no UTC and Earth orientation there)", text, iy));
  UtcTime t;
  const int j = eraDtf2d("UTC", iy, im, id, ih, imin, sec, &t.jd1, &t.jd2);
  switch (j) {
    case 0:
      break;
    case 1:
      if (warnings)
        warnings->push_back(
            fmt::format("time '{}': ERFA: dubious year (UTC-TAI not known then: before 1960 or after the "
                        "leap-second table; leap seconds assumed as at the table's end)",
                        text));
      break;
    case 2:
      throw std::invalid_argument(fmt::format("time '{}': seconds {} are beyond the day's leap second", text, sec));
    case 3:
      throw std::invalid_argument(fmt::format("time '{}': seconds {} are out of range [0, 60)", text, sec));
    case -1:
      throw std::invalid_argument(fmt::format("time '{}': bad year", text));
    case -2:
      throw std::invalid_argument(fmt::format("time '{}': bad month {}", text, im));
    case -3:
      throw std::invalid_argument(fmt::format("time '{}': bad day {}", text, id));
    case -4:
      throw std::invalid_argument(fmt::format("time '{}': bad hour {}", text, ih));
    case -5:
      throw std::invalid_argument(fmt::format("time '{}': bad minute {}", text, imin));
    case -6:
      throw std::invalid_argument(fmt::format("time '{}': bad second {}", text, sec));
    default:
      throw std::invalid_argument(fmt::format("time '{}': ERFA status {}", text, j));
  }
  return t;
}

std::string FormatUtc(const UtcTime& t, int decimals) {
  int iy, im, id, ihmsf[4];
  if (eraD2dtf("UTC", decimals, t.jd1, t.jd2, &iy, &im, &id, ihmsf) < 0) return "invalid";
  if (decimals <= 0) return fmt::format("{:04d}-{:02d}-{:02d}T{:02d}:{:02d}:{:02d}Z", iy, im, id, ihmsf[0], ihmsf[1], ihmsf[2]);
  return fmt::format("{:04d}-{:02d}-{:02d}T{:02d}:{:02d}:{:02d}.{:0{}d}Z", iy, im, id, ihmsf[0], ihmsf[1], ihmsf[2], ihmsf[3], decimals);
}

UtcTime AddSeconds(const UtcTime& t, double seconds) {
  double a1, a2;
  eraUtctai(t.jd1, t.jd2, &a1, &a2);
  a2 += seconds / kDaySeconds;
  UtcTime out;
  eraTaiutc(a1, a2, &out.jd1, &out.jd2);
  return out;
}

double SecondsBetween(const UtcTime& a, const UtcTime& b) {
  double a1, a2, b1, b2;
  eraUtctai(a.jd1, a.jd2, &a1, &a2);
  eraUtctai(b.jd1, b.jd2, &b1, &b2);
  return ((b1 - a1) + (b2 - a2)) * kDaySeconds;
}

bool IcrsSource::Check(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(ra_deg >= 0 && ra_deg < 360)) return fail(fmt::format("ra_deg {} must be in [0, 360)", ra_deg));
  if (!(std::abs(dec_deg) <= 90)) return fail(fmt::format("dec_deg {} must be in [-90, 90]", dec_deg));
  if (!std::isfinite(pm_ra_cosdec_mas_per_yr) || !std::isfinite(pm_dec_mas_per_yr)) return fail("proper motion must be finite");
  if (!(parallax_mas >= 0 && std::isfinite(parallax_mas))) return fail("parallax_mas must be >= 0");
  if (!std::isfinite(radial_velocity_km_s)) return fail("radial_velocity_km_s must be finite");
  return true;
}

bool AstrometryOptions::Check(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(std::abs(dut1_s) < 1)) return fail("dut1_s (UT1-UTC) must be in (-1, 1) s");
  if (!(std::abs(xp_arcsec) < 2 && std::abs(yp_arcsec) < 2)) return fail("xp_arcsec and yp_arcsec must be in (-2, 2)");
  if (!(pressure_hpa >= 0 && pressure_hpa < 1200)) return fail("pressure_hpa must be in [0, 1200) (0: no refraction)");
  if (!(std::abs(ambient_temperature_c) < 80)) return fail("ambient_temperature_c must be in (-80, 80)");
  if (!(relative_humidity >= 0 && relative_humidity <= 1)) return fail("relative_humidity must be in [0, 1]");
  if (!(wavelength_um > 0 && std::isfinite(wavelength_um))) return fail("wavelength_um must be > 0");
  if (!(context_refresh_s >= 0 && context_refresh_s <= 600)) return fail("context_refresh_s must be in [0, 600]");
  return true;
}

ObservedDirection FromEnu(const Eigen::Vector3d& enu_unit) {
  ObservedDirection d;
  d.enu = enu_unit.normalized();
  d.zenith_deg = std::acos(std::clamp(d.enu.z(), -1.0, 1.0)) / kDegToRad;
  double az = std::atan2(d.enu.x(), d.enu.y()) / kDegToRad;
  if (az < 0) az += 360;
  d.compass_azimuth_deg = az >= 360 ? 0 : az;
  return d;
}

ObservedDirection FromCompassAzZen(double compass_azimuth_deg, double zenith_deg) {
  const double a = compass_azimuth_deg * kDegToRad, z = zenith_deg * kDegToRad;
  ObservedDirection d = FromEnu(Eigen::Vector3d(std::sin(z) * std::sin(a), std::sin(z) * std::cos(a), std::cos(z)));
  d.compass_azimuth_deg = compass_azimuth_deg;
  d.zenith_deg = zenith_deg;
  return d;
}

Observer::Observer(const SiteConfig& site, const AstrometryOptions& options) : site_(site), options_(options) {
  std::string why;
  if (!site_.Check(&why)) throw std::invalid_argument("SiteConfig: " + why);
  if (!options_.Check(&why)) throw std::invalid_argument("AstrometryOptions: " + why);
}

void Observer::Refresh(const UtcTime& utc) {
  double eo;
  const int j = eraApco13(utc.jd1, utc.jd2, options_.dut1_s, site_.longitude_deg * kDegToRad, site_.latitude_deg * kDegToRad,
                          site_.height_m, options_.xp_arcsec * kArcsecToRad, options_.yp_arcsec * kArcsecToRad, options_.pressure_hpa,
                          options_.ambient_temperature_c, options_.relative_humidity, options_.wavelength_um, &astrom_, &eo);
  if (j < 0) throw std::invalid_argument(fmt::format("ERFA eraApco13: unacceptable date {} (status {})", FormatUtc(utc), j));
  context_status_ = j;
  context_utc_ = utc;
  have_context_ = true;
}

ObservedDirection Observer::Observe(const IcrsSource& source, const UtcTime& utc) {
  std::string why;
  if (!source.Check(&why)) throw std::invalid_argument(fmt::format("source '{}': {}", source.name, why));
  if (!have_context_ || options_.context_refresh_s == 0 || std::abs(SecondsBetween(context_utc_, utc)) > options_.context_refresh_s) {
    Refresh(utc);
  } else {
    double u1, u2;
    if (eraUtcut1(utc.jd1, utc.jd2, options_.dut1_s, &u1, &u2) < 0)
      throw std::invalid_argument(fmt::format("ERFA eraUtcut1: unacceptable date {}", FormatUtc(utc)));
    eraAper13(u1, u2, &astrom_);
  }
  const double dec = source.dec_deg * kDegToRad;
  const double pr = source.pm_ra_cosdec_mas_per_yr * kMasToRad / std::max(std::cos(dec), 1e-12);
  const double pd = source.pm_dec_mas_per_yr * kMasToRad;
  double ri, di, aob, zob, hob, dob, rob;
  eraAtciq(source.ra_deg * kDegToRad, dec, pr, pd, source.parallax_mas * 1e-3, source.radial_velocity_km_s, &astrom_, &ri, &di);
  eraAtioq(ri, di, &astrom_, &aob, &zob, &hob, &dob, &rob);
  ObservedDirection d;
  d.compass_azimuth_deg = eraAnp(aob) / kDegToRad;
  if (d.compass_azimuth_deg >= 360) d.compass_azimuth_deg = 0;
  d.zenith_deg = zob / kDegToRad;
  d.enu = Eigen::Vector3d(std::sin(zob) * std::sin(aob), std::sin(zob) * std::cos(aob), std::cos(zob));
  // The sky turns westward about the celestial pole: d(enu)/dt = -omega x enu, with the
  // Earth's rotation vector omega = Omega (0, cos phi, sin phi) in east-north-up.
  const double phi = site_.latitude_deg * kDegToRad;
  const Eigen::Vector3d omega = kEarthRotationRadPerS * Eigen::Vector3d(0, std::cos(phi), std::sin(phi));
  d.enu_rate_per_s = -omega.cross(d.enu);
  d.erfa_status = context_status_;
  return d;
}

double TransitZenithDeg(double dec_deg, double latitude_deg) { return std::abs(dec_deg - latitude_deg); }

}  // namespace fastcal::tracking
