// `fastcal track` and `fastcal slew` on a small geometric database: outputs, exit codes
// (0 ok, 1 error, 2 limit exceeded, 3 refused) and the messages of bad input.
#include "tests/tracking_geometric_db.h"
#include "tracking/astrometry.h"
#include "util/file.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <sys/wait.h>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace fastcal::tracking {
namespace {

namespace fs = std::filesystem;

std::string Slurp(const fs::path& p) { return util::ReadFile(p.string()); }

class TrackingCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("fastcal_track_cli_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
    // The database stores the bundled model's text (site and limits from it).
    db_ = new GeoDb(MakeGeometricDb("trk_cli", Slurp(fs::path(FASTCAL_SOURCE_DIR) / "models/fast/model.toml")));
  }
  static void TearDownTestSuite() {
    fs::remove(db_->path);
    delete db_;
    fs::remove_all(dir_);
  }
  // Runs fastcal with `args`; returns the exit code, stderr in *err.
  static int Run(const std::string& args, std::string* err = nullptr) {
    const std::string cmd = std::string(FASTCAL_BINARY) + " -q " + args + " 2> " + (dir_ / "err.txt").string();
    const int st = std::system(cmd.c_str());
    if (err) *err = Slurp(dir_ / "err.txt");
    return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  }
  static std::string Db() { return " --db " + db_->path; }
  static std::string Out(const std::string& n) { return " --out " + (dir_ / n).string(); }
  static nlohmann::json Json(const std::string& n) { return nlohmann::json::parse(Slurp(dir_ / (n + ".json"))); }
  static void Write(const std::string& n, const std::string& text) { std::ofstream(dir_ / n) << text; }
  static inline fs::path dir_;
  static inline GeoDb* db_ = nullptr;
};

TEST_F(TrackingCli, FixedPointingWithinLimitsExitsZeroAndWritesCsvAndJson) {
  ASSERT_EQ(Run("track" + Db() + Out("fixed") +
                " --azimuth-deg 100 --zenith-deg 12 --start 2026-01-15T16:00:00Z --duration-s 60 "
                "--temperature-c 15"),
            0);
  const auto j = Json("fixed");
  EXPECT_EQ(j["steps"], 121);  // 0.5 s: the model's control cycle
  EXPECT_EQ(j["options"]["step_s"], 0.5);
  EXPECT_DOUBLE_EQ(j["max_fd_speed_m_s"].get<double>(), 0.0);
  EXPECT_NEAR(j["time_in_cap_s"].get<double>(), 60.0, 1e-9);
  const std::string csv = Slurp(dir_ / "fixed.csv");
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 122);
  EXPECT_EQ(csv.rfind("t_s,utc,compass_azimuth_deg,model_azimuth_deg,zenith_deg", 0), 0u);
  // The HDF5 trajectory: strokes [N][A] equal to the closed form, time and ids as scales.
  const std::string py =
      std::string(FASTCAL_PYTHON) + " -c \"import h5py; a = lambda x: x.decode() if isinstance(x, bytes) else str(x); f = h5py.File('" +
      (dir_ / "fixed.h5").string() +
      "'); s = f['strokes_m']; assert s.shape == (121, 600), s.shape; assert a(f.attrs['format']) == 'fastcal-trajectory', f.attrs['format']; "
      "assert s.dims[0][0].name == '/time_s' and s.dims[1][0].name == '/actuator_ids', (s.dims[0][0].name, s.dims[1][0].name); "
      "assert a(f['zenith_deg'].attrs['units']) == 'deg'; print(repr(float(s[7, 3])))\" > " +
      (dir_ / "py.txt").string();
  ASSERT_EQ(std::system(py.c_str()), 0) << py;
  // The bundled model's frame (+x east, right-handed) makes model = east-north-up.
  const Eigen::VectorXd ref = ClosedForm(*db_, tracking::FromCompassAzZen(100, 12).enu, 15);
  EXPECT_NEAR(std::stod(Slurp(dir_ / "py.txt")), ref[3], 1e-12);
}

TEST_F(TrackingCli, ASourceIsTrackedAndAFastPlannerTableIsFlaggedWithExitTwo) {
  // The Crab passes 3.6 deg from the zenith at FAST: through its transit.
  ASSERT_EQ(Run("track" + Db() + Out("crab") +
                " --ra-deg 83.633221 --dec-deg 22.014461 --name crab --start 2026-01-15T15:50:00Z "
                "--duration-s 1200 --step-s 1 --temperature-c 10"),
            0);
  const auto j = Json("crab");
  EXPECT_GT(j["max_fd_speed_m_s"].get<double>(), 0.0);
  EXPECT_LT(j["max_fd_speed_m_s"].get<double>(), 0.0008);
  EXPECT_LT(std::abs(j["max_fd_speed_m_s"].get<double>() - j["max_analytic_speed_m_s"].get<double>()), 1e-3 * 0.0008);
  Write("fast.csv", "utc,azimuth_deg,zenith_deg\n2026-01-15T16:00:00Z,30,5\n2026-01-15T16:00:20Z,30,5.5\n2026-01-15T16:01:00Z,30,5.6\n");
  std::string err;
  EXPECT_EQ(Run("track" + Db() + Out("fast") + " --pointing-csv " + (dir_ / "fast.csv").string() +
                    " --pointing-frame model --start 2026-01-15T16:00:00Z --duration-s 60 --temperature-c 10",
                &err),
            2)
      << err;
  const auto f = Json("fast");
  ASSERT_EQ(f["speed_exceeded"].size(), 1u);
  EXPECT_DOUBLE_EQ(f["speed_exceeded"][0]["start_s"].get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(f["speed_exceeded"][0]["end_s"].get<double>(), 19.5);
  EXPECT_NE(err.find("limits exceeded"), std::string::npos);
}

TEST_F(TrackingCli, LeavingTheCapExitsThreeWithTheReason) {
  Write("out.csv", "utc,azimuth_deg,zenith_deg\n2026-01-15T16:00:00Z,30,38\n2026-01-15T16:01:40Z,30,42\n");
  std::string err;
  EXPECT_EQ(Run("track" + Db() + Out("leave") + " --pointing-csv " + (dir_ / "out.csv").string() +
                    " --start 2026-01-15T16:00:00Z --duration-s 100 --step-s 1 --temperature-c 10",
                &err),
            3);
  const auto j = Json("leave");
  ASSERT_EQ(j["refused"].size(), 1u);
  EXPECT_EQ(j["refused"][0]["reason"], "apex outside the calibrated cap");
  EXPECT_DOUBLE_EQ(j["refused"][0]["start_s"].get<double>(), 51.0);
  EXPECT_NE(err.find("refused"), std::string::npos);
}

TEST_F(TrackingCli, BadInputGivesAClearError) {
  const std::string fixed = " --azimuth-deg 100 --zenith-deg 12 --temperature-c 15";
  Write("temp.csv", "utc,temperature_c\n2026-01-15T16:00:00Z,10\n2026-01-15T16:00:30Z,11\n");
  const std::vector<std::pair<std::string, std::string>> cases = {
      {" --start 15/01/2026 --duration-s 60" + fixed, "unknown format"},
      {" --start 1850-01-01T00:00:00Z --duration-s 60" + fixed, "outside [1900, 2200]"},
      {" --start 2500-01-01T00:00:00Z --duration-s 60" + fixed, "outside [1900, 2200]"},
      {" --start 2026-01-15T16:00:00Z --duration-s 60 --step-s 0" + fixed, "--step-s 0 must be > 0"},
      {" --start 2026-01-15T16:00:00Z --duration-s 60 --step-s 90" + fixed, "longer than the track"},
      {" --start 2026-01-15T16:00:00Z --duration-s -5" + fixed, "--duration-s -5 must be > 0"},
      {" --start 2026-01-15T16:00:00Z --duration-s 60 --ra-deg 10 --dec-deg -30 --temperature-c 10", "never enters the calibrated cap"},
      {" --start 2026-01-15T16:00:00Z --duration-s 60 --azimuth-deg 100 --zenith-deg 12 --temperature-csv " + (dir_ / "temp.csv").string(),
       "the temperature table covers 0.000 .. 30.000 s after the start, the track needs 0.000 .. 60.000 s"},
      {" --start 2026-01-15T16:00:00Z --duration-s 60 --azimuth-deg 100 --zenith-deg 12", "exactly one of --temperature-c"},
      // More of issue 15's bad-input list: other time formats, a span ending after 2200,
      // a northern declination never in the cap, a temperature table starting late, a
      // negative step, a pointing table not covering the span, too many steps.
      {" --start 2026-01-15 --duration-s 60" + fixed, "unknown format"},
      {" --start 2026-01-15T16:00:00+08:00 --duration-s 60" + fixed, "unknown format"},
      {" --start 2026-01-15T16:00:00Z --duration-s 60 --step-s 0.5 --ra-deg 10 --dec-deg 70 --temperature-c 10",
       "its smallest zenith angle is 44.347 deg > 40 deg"},
      {" --start 2200-12-31T23:59:00Z --duration-s 120" + fixed, "the track ends at 2201-01-01T00:01:00.000Z"},
      {" --start 2026-01-15T15:59:50Z --duration-s 30 --azimuth-deg 100 --zenith-deg 12 --temperature-csv " + (dir_ / "temp.csv").string(),
       "the temperature table covers 10.000 .. 40.000 s after the start, the track needs 0.000 .. 30.000 s"},
      {" --start 2026-01-15T16:00:00Z --duration-s 60 --step-s -0.5" + fixed, "--step-s -0.5 must be > 0"},
      {" --start 2026-01-15T16:00:00Z --duration-s 120 --temperature-c 10 --pointing-csv " + (dir_ / "short.csv").string(),
       "is outside the table"},
      {" --start 2026-01-15T16:00:00Z --duration-s 14400 --step-s 0.0001" + fixed, "is more than 2e7"},
  };
  Write("short.csv", "utc,azimuth_deg,zenith_deg\n2026-01-15T16:00:00Z,30,5\n2026-01-15T16:01:00Z,30,6\n");
  for (const auto& [args, message] : cases) {
    std::string err;
    EXPECT_EQ(Run("track" + Db() + Out("bad") + args, &err), 1) << args;
    EXPECT_NE(err.find(message), std::string::npos) << args << "\n" << err;
  }
}

// ERFA's "dubious year" (UTC-TAI unknown beyond its leap-second table) is not an error
// but is surfaced: in the summary's warnings and on stderr.
TEST_F(TrackingCli, ErfaDubiousYearIsSurfacedAsAWarning) {
  std::string err;
  const int rc = Run("track" + Db() + Out("y2150") +
                         " --ra-deg 83.633221 --dec-deg 22.014461 --start 2150-01-15T15:50:00Z --duration-s 60 --step-s 1 "
                         "--temperature-c 10",
                     &err);
  EXPECT_TRUE(rc == 0 || rc == 3) << rc << "\n" << err;  // the Crab may or may not be in the coarse cap then; not an error
  const auto j = Json("y2150");
  bool parse = false, context = false;
  for (const auto& w : j["warnings"]) {
    parse = parse || w.get<std::string>().find("'2150-01-15T15:50:00Z': ERFA: dubious year") != std::string::npos;
    context = context || w.get<std::string>().find("ERFA: dubious year (UTC-TAI extrapolated") != std::string::npos;
  }
  EXPECT_TRUE(parse) << j["warnings"].dump();
  EXPECT_TRUE(context) << j["warnings"].dump();
  EXPECT_NE(err.find("dubious year"), std::string::npos) << err;
}

TEST_F(TrackingCli, SlewBetweenTwoPointingsKeepsTheSlewingLimit) {
  std::string err;
  ASSERT_EQ(Run("slew" + Db() + Out("slew") +
                    " --from-azimuth-deg 0 --from-zenith-deg 5 --to-azimuth-deg 180 --to-zenith-deg 10 "
                    "--temperature-c 20",
                &err),
            0)
      << err;
  const auto j = Json("slew");
  EXPECT_TRUE(j["ok"].get<bool>());
  EXPECT_LE(j["max_fd_speed_m_s"].get<double>(), 0.0016 * (1 + 1e-9));
  EXPECT_GE(j["paraboloid_duration_s"].get<double>(), j["linear_duration_s"].get<double>());
  EXPECT_EQ(j["path"], "paraboloid");
  // From the end of a track (its JSON) to a fixed pointing, on the straight line.
  ASSERT_EQ(Run("track" + Db() + Out("t1") +
                " --azimuth-deg 100 --zenith-deg 12 --start 2026-01-15T16:00:00Z --duration-s 10 "
                "--temperature-c 20 --strokes none"),
            0);
  ASSERT_EQ(Run("slew" + Db() + Out("slew2") + " --from-track " + (dir_ / "t1.json").string() +
                    " --to-azimuth-deg 180 --to-zenith-deg 10 --temperature-c 20 --path linear",
                &err),
            0)
      << err;
  const auto k = Json("slew2");
  EXPECT_EQ(k["path"], "linear");
  EXPECT_EQ(k["start_utc"], "2026-01-15T16:00:10.000Z");
  EXPECT_LE(k["max_fd_speed_m_s"].get<double>(), 0.0016 * (1 + 1e-9));
  EXPECT_FALSE(fs::exists(dir_ / "t1.h5"));
}

}  // namespace
}  // namespace fastcal::tracking
