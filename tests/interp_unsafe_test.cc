// Unsafe entries in the answer (issue 17, defect 7): a query whose triangle uses a
// converged entry that breaks a safety limit (stored safe = 0) is flagged any_unsafe;
// one whose entries are all safe is not.
#include "interp/interpolator.h"
#include "tests/synthetic_database.h"

#include <gtest/gtest.h>

#include <filesystem>

namespace fastcal::interp {
namespace {

namespace fs = std::filesystem;

TEST(InterpUnsafe, AnEntryThatBreaksALimitIsFlagged) {
  SyntheticDb s = MakeSynthetic("q_unsafe");
  const int np = static_cast<int>(s.header.layout.points.size());
  for (auto& e : s.entries) e.safe = 1;
  s.entries[2 * np + 1].safe = 0;  // point 1 at 20 degC
  database::WriteDatabase(s.path, s.header, s.entries);
  const auto ip = Interpolator::Open(s.path);
  // At point 1 itself, at 20 degC: the unsafe entry is one of the triangle's nodes.
  const QueryResult at = ip->QueryAxis(s.header.layout.points[1].direction, 20.0);
  ASSERT_TRUE(at.ok()) << at.message;
  EXPECT_TRUE(at.any_unsafe);
  // The temperature spline uses every knot: at 0 degC the entry still contributes.
  EXPECT_TRUE(ip->QueryAxis(s.header.layout.points[1].direction, 0.0).any_unsafe);
  // A triangle without point 1 is not flagged.
  int clean = 0;
  for (int p = 0; p < np; ++p) {
    const QueryResult r = ip->QueryAxis(s.header.layout.points[p].direction, 20.0);
    if (!r.ok()) continue;
    bool uses = false;
    for (int id : r.point_ids) uses = uses || id == 1;
    EXPECT_EQ(r.any_unsafe, uses) << "point " << p;
    clean += !uses;
  }
  EXPECT_GT(clean, 0);
  // All safe: never flagged.
  s.entries[2 * np + 1].safe = 1;
  database::WriteDatabase(s.path, s.header, s.entries);
  EXPECT_FALSE(Interpolator::Open(s.path)->QueryAxis(s.header.layout.points[1].direction, 20.0).any_unsafe);
  fs::remove(s.path);
}

}  // namespace
}  // namespace fastcal::interp
