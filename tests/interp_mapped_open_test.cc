// The mapped open (Interpolator::Open with OpenOptions::map_file, the default): the
// stroke table stays in a read-only mapping of the file and S_C = S - (S0 + S_G) is
// formed in the query's kernels. Its strokes and rates are those of the copied table
// and of the in-memory constructor bit for bit (every method, at the knots and between
// them), also when HDF5 put the chunks at addresses that are not 8-byte aligned; the
// chunks never written read as the fill value; a file replaced by rename leaves an open
// Interpolator intact (the mapping's contract, docs/interpolation.md).
#include "interp/interpolator.h"

#include "database/database.h"
#include "tests/strokes_rewrite.h"
#include "tests/synthetic_database.h"

#include <gtest/gtest.h>
#include <hdf5.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

namespace fastcal::interp {
namespace {

namespace fs = std::filesystem;

bool SameBits(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), sizeof(double) * a.size()) == 0;
}

// Strokes (QueryAxisInto) and strokes + rates (QueryRateInto) over the patch: apexes
// between the points and at them, temperatures at the knots and between, all methods.
std::vector<Eigen::VectorXd> Probe(const Interpolator& ip, const SyntheticDb& s) {
  std::vector<Eigen::VectorXd> out;
  const auto& pts = s.header.layout.points;
  for (size_t p = 0; p + 1 < pts.size(); p += 2)
    for (const double w : {0.0, 0.3})
      for (const double t : {0.0, 7.3, 10.0, 20.0, 23.9, 30.0})
        for (const Method m : {Method::kImproved, Method::kInitial, Method::kEdgeModel}) {
          const Eigen::Vector3d axis = (pts[p].direction + w * pts[p + 1].direction).normalized();
          QueryResult r;
          ip.QueryAxisInto(axis, t, m, &r);
          EXPECT_TRUE(r.ok()) << r.message;
          out.push_back(r.strokes_m);
          Eigen::VectorXd rate;
          ip.QueryRateInto(axis, Eigen::Vector3d(1e-4, -2e-4, 0.5e-4), t, 1e-3, m, &r, &rate);
          EXPECT_TRUE(r.ok()) << r.message;
          out.push_back(r.strokes_m);
          out.push_back(rate);
        }
  return out;
}

void ExpectSameBits(const std::vector<Eigen::VectorXd>& got, const std::vector<Eigen::VectorXd>& want, const std::string& what) {
  ASSERT_EQ(got.size(), want.size()) << what;
  for (size_t k = 0; k < got.size(); ++k) ASSERT_TRUE(SameBits(got[k], want[k])) << what << ": probe " << k;
}

TEST(InterpMappedOpen, MappedCopiedAndInMemoryTablesGiveTheSameBits) {
  const SyntheticDb s = MakeSynthetic("m_plain");
  OpenSummary mapped_sum, copy_sum;
  const auto mapped = Interpolator::Open(s.path, {}, &mapped_sum);
  OpenOptions no_map;
  no_map.map_file = false;
  const auto copy = Interpolator::Open(s.path, no_map, &copy_sum);
  const Interpolator memory(database::ReadDatabase(s.path, /*load_tables=*/true));
  EXPECT_TRUE(mapped_sum.tables.mapped);
  EXPECT_TRUE(mapped->stroke_table_mapped());
  EXPECT_FALSE(copy_sum.tables.mapped);
  EXPECT_FALSE(copy->stroke_table_mapped());
  EXPECT_FALSE(memory.stroke_table_mapped());
  const size_t table = static_cast<size_t>(mapped->header().temperatures_c.size()) * s.header.layout.points.size() * 2226 * sizeof(double);
  EXPECT_EQ(mapped->mapped_table_bytes(), table);
  EXPECT_EQ(copy->mapped_table_bytes(), 0u);
  // The copy holds the table in its own memory; the mapped one only its fill row.
  EXPECT_EQ(copy->table_bytes() + 2226 * sizeof(double), mapped->table_bytes() + table);
  const auto want = Probe(memory, s);
  ASSERT_FALSE(want.empty());
  ExpectSameBits(Probe(*mapped, s), want, "mapped");
  ExpectSameBits(Probe(*copy, s), want, "copied");
  // S_C rows (the edge fit's input) agree too.
  std::vector<double> a(2226), b(2226);
  for (int t = 0; t < 4; ++t)
    for (const int p : {0, 5, static_cast<int>(s.header.layout.points.size()) - 1}) {
      mapped->CorrectedStrokes(t, p, a.data());
      memory.CorrectedStrokes(t, p, b.data());
      ASSERT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(double)), 0) << t << " " << p;
    }
  EXPECT_THROW(mapped->CorrectedStrokes(4, 0, a.data()), std::out_of_range);
  fs::remove(s.path);
}

// At a knot every spline factor but one is 0 (or 1), so the initial method's strokes are
// S0 + sum_k w_k S_G(P_k) + sum_k w_k S_C(P_k) with S_C = S - (S0 + S_G) formed as the
// previous open stored it: an independent transcription, equal value for value.
TEST(InterpMappedOpen, AtTheKnotsTheInitialMethodIsThePreviousStoredTableFormula) {
  const SyntheticDb s = MakeSynthetic("m_knots");
  const auto ip = Interpolator::Open(s.path);
  ASSERT_TRUE(ip->stroke_table_mapped());
  const database::Database db = database::ReadDatabase(s.path, /*load_tables=*/true);
  const int np = db.num_points, na = db.num_actuators;
  std::vector<double> sg(static_cast<size_t>(np) * na);
  for (int p = 0; p < np; ++p) ip->GeometricStrokes(s.header.layout.points[p].direction, sg.data() + static_cast<size_t>(p) * na);
  std::vector<double> sc = db.strokes_m;  // the table of S_C the previous open kept
  for (int t = 0; t < 4; ++t)
    for (int p = 0; p < np; ++p)
      for (int a = 0; a < na; ++a) sc[(static_cast<size_t>(t) * np + p) * na + a] -= db.header.s0_m[a] + sg[static_cast<size_t>(p) * na + a];
  int compared = 0;
  const auto& pts = s.header.layout.points;
  for (size_t p = 0; p + 1 < pts.size(); p += 3)
    for (int t = 1; t < 4; ++t) {  // knots 10, 20, 30 degC: the interval [T_t-1, T_t], factor 1 on T_t
      const Eigen::Vector3d axis = (pts[p].direction + 0.3 * pts[p + 1].direction).normalized();
      const QueryResult r = ip->QueryAxis(axis, s.header.temperatures_c[t], Method::kInitial);
      ASSERT_TRUE(r.ok()) << r.message;
      std::vector<double> want(db.header.s0_m);
      for (int k = 0; k < 6; ++k)
        for (int a = 0; a < na; ++a) want[a] += r.spatial_weights[k] * sg[static_cast<size_t>(r.point_ids[k]) * na + a];
      for (int k = 0; k < 6; ++k) {
        const double w = r.spatial_weights[k];
        if (w == 0.0) continue;
        const double* y1 = sc.data() + (static_cast<size_t>(t) * np + r.point_ids[k]) * na;
        for (int a = 0; a < na; ++a) want[a] += w * y1[a];
      }
      for (int a = 0; a < na; ++a) ASSERT_EQ(r.strokes_m[a], want[a]) << "point " << p << ", knot " << t << ", actuator " << a;
      ++compared;
    }
  EXPECT_GT(compared, 10);
  fs::remove(s.path);
}

int UnalignedChunks(const std::string& path) {
  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  const hid_t ds = H5Dopen2(f, "strokes_m", H5P_DEFAULT);
  const hid_t space = H5Dget_space(ds);
  hsize_t n = 0;
  H5Dget_num_chunks(ds, space, &n);
  int unaligned = 0;
  for (hsize_t k = 0; k < n; ++k) {
    hsize_t offset[3];
    unsigned mask = 0;
    haddr_t addr = 0;
    hsize_t size = 0;
    H5Dget_chunk_info(ds, space, k, offset, &mask, &addr, &size);
    unaligned += addr % 8 != 0;
  }
  H5Sclose(space);
  H5Dclose(ds);
  H5Fclose(f);
  return unaligned;
}

TEST(InterpMappedOpen, ChunksAtUnalignedAddressesAreMappedAndGiveTheSameBits) {
  const SyntheticDb s = MakeSynthetic("m_unaligned");
  // Chunks [1][16][A] with Fletcher-32, as the writer makes them, after a 3-byte dataset.
  testing::RewriteStrokes(s.path, {16, 0, true, 3});
  ASSERT_GT(UnalignedChunks(s.path), 0) << "the rewrite did not produce unaligned chunks; the test would not test them";
  OpenSummary sum;
  const auto mapped = Interpolator::Open(s.path, {}, &sum);
  EXPECT_TRUE(sum.tables.mapped);
  const Interpolator memory(database::ReadDatabase(s.path, /*load_tables=*/true));
  ExpectSameBits(Probe(*mapped, s), Probe(memory, s), "unaligned mapped");
  fs::remove(s.path);
}

TEST(InterpMappedOpen, ChunksNeverWrittenReadAsTheFillValue) {
  const SyntheticDb s = MakeSynthetic("m_full");
  const std::string partial = s.path + ".partial.h5";
  std::vector<database::EntryRecord> first;  // the chunks of 30 degC are never written
  for (const auto& e : s.entries)
    if (e.t_index < 3) first.push_back(e);
  database::WriteDatabase(partial, s.header, first);
  OpenSummary sum;
  const auto ip = Interpolator::Open(partial, {}, &sum);
  EXPECT_TRUE(sum.tables.mapped);
  std::vector<double> row(2226);
  ip->CorrectedStrokes(3, 4, row.data());
  for (double x : row) ASSERT_TRUE(std::isnan(x));
  ip->CorrectedStrokes(2, 4, row.data());
  for (double x : row) ASSERT_TRUE(std::isfinite(x));
  EXPECT_EQ(ip->QueryAxis(s.header.layout.points[2].direction, 25.0).status, QueryStatus::kFailedEntries);
  fs::remove(partial);
  fs::remove(s.path);
}

TEST(InterpMappedOpen, AFileReplacedByRenameLeavesTheOpenInterpolatorIntact) {
  SyntheticDb s = MakeSynthetic("m_rename");
  const auto ip = Interpolator::Open(s.path);
  ASSERT_TRUE(ip->stroke_table_mapped());
  const Eigen::Vector3d axis = (s.header.layout.points[3].direction + 0.2 * s.header.layout.points[4].direction).normalized();
  const QueryResult before = ip->QueryAxis(axis, 14.0);
  ASSERT_TRUE(before.ok());
  for (auto& e : s.entries)
    for (double& x : e.strokes_m) x += 1e-3;
  database::WriteDatabase(s.path, s.header, s.entries);  // a temporary file, then rename over the open one
  const QueryResult after = ip->QueryAxis(axis, 14.0);
  ASSERT_TRUE(after.ok());
  EXPECT_TRUE(SameBits(after.strokes_m, before.strokes_m));
  const QueryResult fresh = Interpolator::Open(s.path)->QueryAxis(axis, 14.0);
  ASSERT_TRUE(fresh.ok());
  EXPECT_NEAR(fresh.strokes_m[100] - before.strokes_m[100], 1e-3, 1e-9);
  fs::remove(s.path);
}

}  // namespace
}  // namespace fastcal::interp
