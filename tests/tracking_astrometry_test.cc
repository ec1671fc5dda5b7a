// Astrometry for tracking: ERFA (tracking/astrometry.h) against astropy (an independent
// implementation, /usr/bin/python3, IERS-B bundled with astropy, no downloads), the
// Earth-rotation rate against finite differences, the azimuth conventions, time input.
#include "tracking/astrometry.h"
#include "util/file.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

namespace fastcal::tracking {
namespace {

namespace fs = std::filesystem;
constexpr double kDeg = M_PI / 180;

std::vector<std::vector<double>> ReadCsvNumbers(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);  // header
  std::vector<std::vector<double>> rows;
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::string cell;
    std::vector<double> r;
    while (std::getline(ss, cell, ',')) r.push_back(std::stod(cell));
    rows.push_back(r);
  }
  return rows;
}

// At least 100 random (source, time) pairs over 2021 (inside astropy's bundled IERS-B
// table), 1 in 4 with proper motion and parallax. Both sides use the same UT1-UTC and
// polar motion (astropy's IERS-B values, passed to ERFA), no refraction. Tolerance:
// 1 mas in azimuth * sin(zenith) and in zenith (the issue asks <= 1 arcsec; the two
// implementations share the IAU models, so they agree far better).
TEST(TrackingAstrometry, AgreesWithAstropyForRandomSourcesAndTimesOverAYear) {
  const SiteConfig site;
  const fs::path dir = fs::temp_directory_path() / ("fastcal_astropy_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::mt19937 rng(2021);
  std::uniform_real_distribution<double> u01(0, 1);
  struct Pair {
    std::string utc;
    IcrsSource s;
  };
  std::vector<Pair> pairs;
  const UtcTime t0 = ParseUtc("2021-01-01T00:00:00Z");
  for (int k = 0; k < 150; ++k) {
    Pair p;
    p.utc = FormatUtc(AddSeconds(t0, u01(rng) * 364 * 86400.0), 3);
    p.s.ra_deg = 360 * u01(rng);
    // Declinations that reach the sky above FAST (down to 60 deg south of its zenith).
    p.s.dec_deg = std::asin(-0.6 + 1.6 * u01(rng)) / kDeg;
    if (p.s.dec_deg > 89.9) p.s.dec_deg = 89.9;
    if (k % 4 == 0) {
      p.s.pm_ra_cosdec_mas_per_yr = 200 * (u01(rng) - 0.5);
      p.s.pm_dec_mas_per_yr = 200 * (u01(rng) - 0.5);
      p.s.parallax_mas = 0.2 + 5 * u01(rng);
    }
    pairs.push_back(p);
  }
  {
    std::ofstream f(dir / "in.csv");
    f.precision(17);
    f << "site," << site.longitude_deg << "," << site.latitude_deg << "," << site.height_m << "\n";
    f << "utc,ra_deg,dec_deg,pm_ra_cosdec_mas_yr,pm_dec_mas_yr,parallax_mas\n";
    for (const Pair& p : pairs)
      f << p.utc << "," << p.s.ra_deg << "," << p.s.dec_deg << "," << p.s.pm_ra_cosdec_mas_per_yr << "," << p.s.pm_dec_mas_per_yr << ","
        << p.s.parallax_mas << "\n";
  }
  const std::string cmd = std::string(FASTCAL_PYTHON) + " " + FASTCAL_SOURCE_DIR + "/tests/tracking_astropy_reference.py " +
                          (dir / "in.csv").string() + " " + (dir / "out.csv").string();
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  const auto ref = ReadCsvNumbers((dir / "out.csv").string());
  ASSERT_EQ(ref.size(), pairs.size());
  double worst_az = 0, worst_zen = 0;
  int above = 0;
  for (size_t k = 0; k < pairs.size(); ++k) {
    AstrometryOptions o;
    o.dut1_s = ref[k][2];
    o.xp_arcsec = ref[k][3];
    o.yp_arcsec = ref[k][4];
    o.context_refresh_s = 0;
    Observer obs(site, o);
    const ObservedDirection d = obs.Observe(pairs[k].s, ParseUtc(pairs[k].utc));
    double daz = std::remainder(d.compass_azimuth_deg - ref[k][0], 360.0) * std::sin(d.zenith_deg * kDeg) * 3600;
    const double dzen = (d.zenith_deg - ref[k][1]) * 3600;
    worst_az = std::max(worst_az, std::abs(daz));
    worst_zen = std::max(worst_zen, std::abs(dzen));
    above += d.zenith_deg < 90;
  }
  std::printf("%zu pairs (%d above the horizon): largest |d az| sin(zen) %.3g arcsec, |d zen| %.3g arcsec\n", pairs.size(), above, worst_az,
              worst_zen);
  EXPECT_LE(worst_az, 1e-3);
  EXPECT_LE(worst_zen, 1e-3);
  EXPECT_GE(above, 60);
  fs::remove_all(dir);
}

// Reusing ERFA's context (Earth rotation angle updated only) over 10 s changes the
// direction by < 0.3 mas (measured 0.12 mas); the Earth-rotation rate matches central differences of the
// full astrometry to 1e-4 of its size (aberration drift and precession neglected).
TEST(TrackingAstrometry, ContextReuseAndRateAreAccurate) {
  const SiteConfig site;
  AstrometryOptions fresh;
  fresh.context_refresh_s = 0;
  AstrometryOptions reuse;
  reuse.context_refresh_s = 10;
  Observer a(site, fresh), b(site, reuse);
  IcrsSource crab{"crab", 83.633221, 22.014461};  // PSR J0534+2200, 05:34:31.973 +22:00:52.06
  const UtcTime t0 = ParseUtc("2026-01-15T16:00:00Z");
  double worst = 0, worst_rate = 0;
  for (double s = 0; s < 600; s += 0.5) {
    const UtcTime t = AddSeconds(t0, s);
    const ObservedDirection da = a.Observe(crab, t), db = b.Observe(crab, t);
    worst = std::max(worst, (da.enu - db.enu).norm() / kDeg * 3.6e6);  // chord = angle here
    if (std::fmod(s, 50.0) == 0) {
      const Eigen::Vector3d fd = (a.Observe(crab, AddSeconds(t, 1.0)).enu - a.Observe(crab, AddSeconds(t, -1.0)).enu) / 2.0;
      worst_rate = std::max(worst_rate, (fd - da.enu_rate_per_s).norm() / da.enu_rate_per_s.norm());
    }
  }
  std::printf("context reuse: largest change %.3g mas; rate vs central difference: %.3g relative\n", worst, worst_rate);
  EXPECT_LE(worst, 0.3);
  EXPECT_LE(worst_rate, 1e-4);
}

TEST(TrackingAstrometry, AzimuthConventionsRoundTrip) {
  SiteConfig s;
  s.x_axis_azimuth_deg = 90;                        // +x east, right-handed: +y north
  EXPECT_NEAR(s.ModelAzimuthDeg(90), 0, 1e-12);     // east is +x
  EXPECT_NEAR(s.ModelAzimuthDeg(0), 90, 1e-12);     // north is +y
  EXPECT_NEAR(s.ModelAzimuthDeg(180), 270, 1e-12);  // south is -y
  const Eigen::Matrix3d m = s.ModelFromEnu();
  EXPECT_NEAR((m * Eigen::Vector3d(0, 1, 0) - Eigen::Vector3d(0, 1, 0)).norm(), 0, 1e-15);
  for (bool right : {true, false})
    for (double ax : {0.0, 37.0, 90.0, 200.0}) {
      s.right_handed = right;
      s.x_axis_azimuth_deg = ax;
      for (double a = 5; a < 360; a += 40) {
        EXPECT_NEAR(s.CompassAzimuthDeg(s.ModelAzimuthDeg(a)), a, 1e-9);
        // The matrix and the azimuth formula agree.
        const Eigen::Vector3d v = s.ModelFromEnu() * FromCompassAzZen(a, 30).enu;
        double alpha = std::atan2(v.y(), v.x()) / kDeg;
        if (alpha < 0) alpha += 360;
        EXPECT_NEAR(std::remainder(alpha - s.ModelAzimuthDeg(a), 360.0), 0, 1e-9) << right << " " << ax << " " << a;
      }
    }
}

TEST(TrackingAstrometry, TimeInputIsCheckedWithClearMessages) {
  EXPECT_NO_THROW(ParseUtc("2026-01-15T16:30:00Z"));
  EXPECT_NO_THROW(ParseUtc("2026-01-15 16:30"));
  EXPECT_EQ(FormatUtc(ParseUtc("2026-01-15T16:30:00.250Z")), "2026-01-15T16:30:00.250Z");
  auto message = [](const std::string& t) {
    try {
      ParseUtc(t);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message("15/01/2026 16:30").find("unknown format"), std::string::npos);
  EXPECT_NE(message("2026-01-15T16:30:00+08:00").find("unknown format"), std::string::npos);
  EXPECT_NE(message("1850-01-01T00:00:00Z").find("outside [1900, 2200]"), std::string::npos);
  EXPECT_NE(message("2500-01-01T00:00:00Z").find("outside [1900, 2200]"), std::string::npos);
  EXPECT_NE(message("2026-13-01T00:00:00Z").find("bad month"), std::string::npos);
  EXPECT_NE(message("2026-01-15T25:00:00Z").find("bad hour"), std::string::npos);
  std::vector<std::string> warnings;
  ParseUtc("2150-01-01T00:00:00Z", &warnings);
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("dubious year"), std::string::npos);
  // Steps are SI seconds through TAI: across the 2016-12-31 leap second.
  const UtcTime a = ParseUtc("2016-12-31T23:59:59Z"), b = ParseUtc("2017-01-01T00:00:01Z");
  EXPECT_NEAR(SecondsBetween(a, b), 3.0, 1e-6);
  EXPECT_EQ(FormatUtc(AddSeconds(a, 1.0), 0), "2016-12-31T23:59:60Z");
}

TEST(TrackingAstrometry, SiteIsReadFromTheModelTextWithClearErrors) {
  const std::string text = util::ReadFile(std::string(FASTCAL_SOURCE_DIR) + "/models/fast/model.toml");
  const SiteConfig s = SiteFromModelText(text, "model.toml");
  EXPECT_NEAR(s.longitude_deg, 106.856667, 1e-9);
  EXPECT_NEAR(s.latitude_deg, 25.652944, 1e-9);
  EXPECT_NEAR(s.speed_tracking_max_m_s, 0.0008, 1e-15);
  EXPECT_NEAR(s.speed_slewing_max_m_s, 0.0016, 1e-15);
  EXPECT_NEAR(s.control_cycle_s, 0.5, 1e-15);
  EXPECT_TRUE(s.right_handed);
  auto message = [](const std::string& t) {
    try {
      SiteFromModelText(t, "db: stored model text");
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const std::string no_site = text.substr(0, text.find("[site]"));
  EXPECT_NE(message(no_site).find("site.longitude: missing"), std::string::npos) << message(no_site);
  EXPECT_NE(message(no_site).find("--model"), std::string::npos);
  std::string bad = text;
  const std::string unit = "unit = \"m/s\"";
  bad.replace(bad.find(unit), unit.size(), "unit = \"km/h\"");
  EXPECT_NE(message(bad).find("actuator.speed_tracking_max: unit \"km/h\" is not accepted"), std::string::npos) << message(bad);
}

}  // namespace
}  // namespace fastcal::tracking
