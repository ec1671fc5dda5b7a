// Astrometry for tracking (docs/tracking.md "Astrometry"): ICRS (J2000) right
// ascension and declination, with optional proper motion, parallax and radial
// velocity, to the observed azimuth and zenith angle at the site for a UTC instant, by
// ERFA's eraApco13 + eraAtciq + eraAtioq (the steps of eraAtco13; IAU 2006/2000A
// precession-nutation, the Earth's barycentric motion from eraEpv00, light deflection
// by the Sun, annual and diurnal aberration, polar motion, refraction).
//
// Inputs with stated defaults (AstrometryOptions): UT1-UTC = 0 s (|error| < 0.9 s, i.e.
// < 13.5 arcsec of hour angle: pass the IERS Bulletin A value for better), polar motion
// 0 (|error| < 0.5 arcsec), refraction OFF (pressure 0). With pressure > 0 ERFA's
// model applies; wavelengths above 100 um use its radio formula.
//
// Times are UTC as two-part Julian dates (ERFA's quasi-JD for days with a leap second);
// durations are added in TAI, so a step across a leap second stays one SI second.
#pragma once

#include "tracking/site.h"

#include <erfa.h>
#include <Eigen/Core>

#include <string>
#include <vector>

namespace fastcal::tracking {

struct UtcTime {
  double jd1 = 0, jd2 = 0;  // UTC quasi-JD = jd1 + jd2 (ERFA convention)
};

// Parses an ISO 8601 UTC time: YYYY-MM-DDTHH:MM[:SS[.fff]] with an optional "Z" or
// "+00:00" (a space instead of "T" is accepted). Throws std::invalid_argument naming
// the text on an unknown format, an invalid field, or a year outside [1900, 2200];
// appends ERFA's "dubious year" warning (UTC-TAI not known: before 1960 or beyond the
// leap-second table) to `warnings` if given.
UtcTime ParseUtc(const std::string& text, std::vector<std::string>* warnings = nullptr);
// "YYYY-MM-DDTHH:MM:SS.fffZ" with `decimals` digits of seconds.
std::string FormatUtc(const UtcTime& t, int decimals = 3);
// t + seconds (SI seconds, through TAI).
UtcTime AddSeconds(const UtcTime& t, double seconds);
// b - a in SI seconds.
double SecondsBetween(const UtcTime& a, const UtcTime& b);

struct IcrsSource {
  std::string name;
  double ra_deg = 0, dec_deg = 0;                             // ICRS, epoch J2000.0
  double pm_ra_cosdec_mas_per_yr = 0, pm_dec_mas_per_yr = 0;  // proper motion (mu_alpha* = mu_alpha cos dec)
  double parallax_mas = 0, radial_velocity_km_s = 0;
  bool Check(std::string* why = nullptr) const;
};

struct AstrometryOptions {
  double dut1_s = 0;                    // UT1 - UTC [s], |.| < 1
  double xp_arcsec = 0, yp_arcsec = 0;  // polar motion [arcsec]
  double pressure_hpa = 0;              // 0: no refraction (the default; radio refraction off)
  double ambient_temperature_c = 10;    // for refraction only
  double relative_humidity = 0.5;       // 0..1, for refraction only
  double wavelength_um = 2.14e5;        // 21.4 cm (1.4 GHz), for refraction only (> 100 um: radio formula)
  // Recompute ERFA's full astrometry context every this many seconds and only the
  // Earth rotation angle in between (eraAper13); 0: every call. The error of reuse is
  // the drift of the annual and diurnal aberration: measured 0.12 mas at 10 s, 0.7 mas
  // at 60 s. (A full context costs ~180 us; a reuse ~10 us.)
  double context_refresh_s = 10;
  bool Check(std::string* why = nullptr) const;
};

// An observed direction of a source at the site.
struct ObservedDirection {
  double compass_azimuth_deg = 0;                  // from north through east, [0, 360)
  double zenith_deg = 0;                           // observed zenith angle
  Eigen::Vector3d enu = Eigen::Vector3d::UnitZ();  // unit vector toward the source, east-north-up
  // d(enu)/dt [1/s] from the Earth's rotation (omega = 7.2921150e-5 rad/s about the
  // celestial pole): exact to ~1e-5 relative (aberration drift, precession, proper motion).
  Eigen::Vector3d enu_rate_per_s = Eigen::Vector3d::Zero();
  int erfa_status = 0;  // +1: dubious year (ERFA), 0 ok
};

// The observed direction of a unit vector in the horizon frame (no astrometry).
ObservedDirection FromEnu(const Eigen::Vector3d& enu_unit);
// ... of a compass azimuth and zenith angle [deg].
ObservedDirection FromCompassAzZen(double compass_azimuth_deg, double zenith_deg);

// Observes ICRS sources from the site. Keeps ERFA's context for reuse (see
// AstrometryOptions::context_refresh_s): one Observer per thread.
class Observer {
 public:
  // Throws std::invalid_argument with the message of a failed Check.
  Observer(const SiteConfig& site, const AstrometryOptions& options);
  // Throws std::invalid_argument on an ERFA error (unacceptable date) or an invalid source.
  ObservedDirection Observe(const IcrsSource& source, const UtcTime& utc);
  const SiteConfig& site() const { return site_; }

 private:
  void Refresh(const UtcTime& utc);
  SiteConfig site_;
  AstrometryOptions options_;
  eraASTROM astrom_{};  // ERFA's star-independent context
  UtcTime context_utc_{};
  bool have_context_ = false;
  int context_status_ = 0;
};

// The smallest zenith angle a source at declination `dec_deg` reaches at latitude
// `latitude_deg` (upper transit, no refraction) [deg].
double TransitZenithDeg(double dec_deg, double latitude_deg);

}  // namespace fastcal::tracking
