// The query engine on a database: exactness at the standard paraboloids, continuity
// across triangle edges, refusals, failed entries, corrupt files, thread safety.
#include "interp/interpolator.h"

#include "database/database.h"
#include "tests/interp_query_checks.h"
#include "tests/synthetic_database.h"

#include <gtest/gtest.h>
#include <hdf5.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <thread>

namespace fastcal::interp {
namespace {

namespace fs = std::filesystem;

TEST(InterpQuery, ReturnsTheStoredStrokesAtEveryStandardParaboloid) {
  const SyntheticDb s = MakeSynthetic("q_exact");
  const auto ip = Interpolator::Open(s.path);
  const int np = static_cast<int>(s.header.layout.points.size());
  const double worst = std::max(LargestErrorAtStandardParaboloids(*ip, s, Method::kImproved),
                                LargestErrorAtStandardParaboloids(*ip, s, Method::kInitial));
  EXPECT_LE(worst, 1e-12);
  std::printf("%d x %zu entries: largest |query - stored| %.3g m\n", np, s.header.temperatures_c.size(), worst);
  fs::remove(s.path);
}

// Between the knots the moment form of the spline equals the spline weights of eq.
// 7-11 applied to the stored strokes (single-precision moments: within 1e-9 m).
TEST(InterpQuery, TemperatureInterpolationEqualsTheNaturalSplineWeights) {
  const SyntheticDb s = MakeSynthetic("q_spline");
  const auto ip = Interpolator::Open(s.path);
  const NaturalCubicSpline spline(s.header.temperatures_c);
  const int np = static_cast<int>(s.header.layout.points.size());
  double worst = 0;
  for (int p = 0; p < np; p += 7)
    for (double t : {0.3, 4.9, 12.5, 17.0, 29.99}) {
      std::vector<double> w;
      ASSERT_EQ(spline.Weights(t, &w), SplineStatus::kOk);
      const QueryResult r = ip->QueryAxis(s.header.layout.points[p].direction, t, Method::kInitial);
      ASSERT_TRUE(r.ok());
      for (int a = 0; a < 2226; a += 5) {
        double ref = 0;
        for (size_t j = 0; j < w.size(); ++j) ref += w[j] * s.entries[j * np + p].strokes_m[a];
        worst = std::max(worst, std::abs(r.strokes_m[a] - ref));
      }
    }
  EXPECT_LE(worst, 1e-9);
  std::printf("moment form vs spline weights: largest difference %.3g m\n", worst);
  fs::remove(s.path);
}

TEST(InterpQuery, IsContinuousAcrossTriangleEdges) {
  const SyntheticDb s = MakeSynthetic("q_cont");
  const auto ip = Interpolator::Open(s.path);
  const EdgeJump jump = LargestJumpAcrossSharedEdges(*ip, s.header.layout, 13.0, Method::kImproved);
  EXPECT_GT(jump.edge_points, 50);
  EXPECT_LE(jump.largest_m, 1e-7);  // a jump of the interpolant would be ~1e-4 here
  std::printf("%d points on shared edges: largest difference across the edge %.3g m\n", jump.edge_points, jump.largest_m);
  fs::remove(s.path);
}

TEST(InterpQuery, RefusesWhatItCannotInterpolate) {
  const SyntheticDb s = MakeSynthetic("q_refuse", 1, 0);
  const auto ip = Interpolator::Open(s.path);
  EXPECT_EQ(ip->Query(30.0, 41.0, 10.0).status, QueryStatus::kOutsideCap);
  EXPECT_EQ(ip->Query(200.0, 30.0, 10.0).status, QueryStatus::kOutsideLayout);  // the small layout covers a patch
  EXPECT_EQ(ip->Query(30.0, 15.0, 31.0).status, QueryStatus::kTemperatureOutOfRange);
  EXPECT_EQ(ip->Query(30.0, 15.0, -0.5).status, QueryStatus::kTemperatureOutOfRange);
  EXPECT_EQ(ip->Query(NAN, 15.0, 10.0).status, QueryStatus::kInvalidInput);
  EXPECT_EQ(ip->Query(30.0, 15.0, NAN).status, QueryStatus::kInvalidInput);
  // Point 0 (the centre) failed at 10 degC: every triangle around it is refused.
  const QueryResult r = ip->Query(30.0, 15.0, 20.0);
  EXPECT_EQ(r.status, QueryStatus::kFailedEntries);
  EXPECT_TRUE(r.any_failed);
  fs::remove(s.path);
  // A released node in a contributing entry is flagged.
  const SyntheticDb ok = MakeSynthetic("q_released");
  const auto ip2 = Interpolator::Open(ok.path);
  const QueryResult q = ip2->QueryAxis(ok.header.layout.points[1].direction, 20.0);
  EXPECT_TRUE(q.ok());
  EXPECT_TRUE(q.any_released);
  fs::remove(ok.path);
}

TEST(InterpQuery, CorruptOrForeignFilesAreClearErrors) {
  const std::string garbage = (fs::temp_directory_path() / "q_garbage.h5").string();
  std::ofstream(garbage) << "not hdf5";
  EXPECT_THROW(
      {
        try {
          Interpolator::Open(garbage);
        } catch (const std::runtime_error& e) {
          EXPECT_NE(std::string(e.what()).find("not an HDF5 file"), std::string::npos) << e.what();
          throw;
        }
      },
      std::runtime_error);
  fs::remove(garbage);
  const SyntheticDb s = MakeSynthetic("q_version");
  {
    const hid_t f = H5Fopen(s.path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    H5Adelete(f, "format_version");
    const hid_t sp = H5Screate(H5S_SCALAR);
    const hid_t at = H5Acreate2(f, "format_version", H5T_NATIVE_INT, sp, H5P_DEFAULT, H5P_DEFAULT);
    const int v = database::kFormatVersion + 1;  // versions 1 to kFormatVersion are read
    H5Awrite(at, H5T_NATIVE_INT, &v);
    H5Aclose(at);
    H5Sclose(sp);
    H5Fclose(f);
  }
  try {
    Interpolator::Open(s.path);
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("format version " + std::to_string(database::kFormatVersion + 1) + " is not supported"),
              std::string::npos)
        << e.what();
  }
  // Truncated file.
  fs::resize_file(s.path, fs::file_size(s.path) / 2);
  EXPECT_THROW(Interpolator::Open(s.path), std::runtime_error);
  fs::remove(s.path);
}

TEST(InterpQuery, ConcurrentQueriesAgreeWithSerialOnes) {
  const SyntheticDb s = MakeSynthetic("q_threads");
  const auto ip = Interpolator::Open(s.path);
  std::vector<QueryResult> serial(200), parallel(200);
  auto q = [&](int k) { return ip->Query(30.0 + 0.01 * k, 14.0 + 0.01 * k, 5.0 + 0.1 * k); };
  for (int k = 0; k < 200; ++k) serial[k] = q(k);
  std::thread t1([&] {
    for (int k = 0; k < 200; k += 2) parallel[k] = q(k);
  });
  std::thread t2([&] {
    for (int k = 1; k < 200; k += 2) parallel[k] = q(k);
  });
  t1.join();
  t2.join();
  for (int k = 0; k < 200; ++k) {
    ASSERT_EQ(serial[k].status, parallel[k].status);
    if (serial[k].ok()) {
      EXPECT_EQ(serial[k].strokes_m, parallel[k].strokes_m);
    }
  }
  fs::remove(s.path);
}

// QueryRateInto shares QueryAxisInto's triangle, weights and row kernels: the same
// strokes bit for bit (both methods, apexes over the patch, temperatures between and at
// the knots), and it reuses its buffers (no reallocation after the first call).
TEST(InterpQuery, RateQueryGivesTheSameStrokesBitForBitWithoutReallocating) {
  const SyntheticDb s = MakeSynthetic("q_rate_same");
  const auto ip = Interpolator::Open(s.path);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> az(20, 40), zen(10, 20), temp(-10, 40);
  QueryResult ra, rr;
  Eigen::VectorXd rate;
  const double* strokes_buffer = nullptr;
  const double* rate_buffer = nullptr;
  int compared = 0;
  for (int k = 0; k < 400; ++k) {
    const Eigen::Vector3d axis = geometry::AxisFromPointing(az(rng), zen(rng));
    const Eigen::Vector3d axis_rate(1e-5 * (k % 7 - 3), 2e-5, -1e-5);
    const double t = k % 5 == 0 ? s.header.temperatures_c[k % s.header.temperatures_c.size()] : temp(rng);
    for (const Method m : {Method::kImproved, Method::kInitial}) {
      ip->QueryAxisInto(axis, t, m, &ra);
      ip->QueryRateInto(axis, axis_rate, t, 0.01, m, &rr, &rate);
      ASSERT_EQ(ra.status, rr.status);
      if (!ra.ok()) continue;
      ASSERT_EQ(ra.triangle, rr.triangle);
      for (int a = 0; a < 2226; ++a) ASSERT_EQ(ra.strokes_m[a], rr.strokes_m[a]) << "actuator " << a << " query " << k;
      ASSERT_TRUE(rate.allFinite());
      if (!strokes_buffer) strokes_buffer = rr.strokes_m.data(), rate_buffer = rate.data();
      EXPECT_EQ(rr.strokes_m.data(), strokes_buffer);
      EXPECT_EQ(rate.data(), rate_buffer);
      ++compared;
    }
  }
  EXPECT_GT(compared, 300);
  fs::remove(s.path);
}

}  // namespace
}  // namespace fastcal::interp
