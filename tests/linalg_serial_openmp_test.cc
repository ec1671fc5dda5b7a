// SerialOpenMp: inside the scope OpenMP regions run their body once, on the calling
// thread, with the results of a one-thread team; outside it libgomp runs them as usual.
#include "linalg/serial_openmp.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <thread>
#include <vector>

namespace fastcal::fem {
namespace {

struct RegionReport {
  int team_size = 0;
  int max_thread_num = -1;
  long sum = 0;
  std::thread::id thread;
};

RegionReport RunRegion(int threads) {
  RegionReport rep;
  std::vector<int> seen(1024, 0);
#pragma omp parallel num_threads(threads)
  {
#pragma omp single
    rep.team_size = omp_get_num_threads();
#pragma omp critical
    {
      rep.max_thread_num = std::max(rep.max_thread_num, omp_get_thread_num());
      if (omp_get_thread_num() == 0) rep.thread = std::this_thread::get_id();
    }
  }
  long sum = 0;
#pragma omp parallel for num_threads(threads) reduction(+ : sum) schedule(dynamic, 7)
  for (int i = 0; i < 1024; ++i) {
    sum += i;
    seen[i] += 1;
  }
  for (int v : seen) EXPECT_EQ(v, 1);  // every iteration ran exactly once
  rep.sum = sum;
  return rep;
}

TEST(LinalgSerialOpenMp, RegionsInsideTheScopeRunOnTheCallingThreadAlone) {
  const int levels = omp_get_max_active_levels();
  EXPECT_FALSE(linalg::SerialOpenMp::Active());
  const long direct_before = linalg::SerialOpenMp::DirectRegions();
  {
    const linalg::SerialOpenMp serial;
    EXPECT_TRUE(linalg::SerialOpenMp::Active());
    const RegionReport rep = RunRegion(4);
    EXPECT_EQ(rep.team_size, 1);
    EXPECT_EQ(rep.max_thread_num, 0);
    EXPECT_EQ(rep.thread, std::this_thread::get_id());
    EXPECT_EQ(rep.sum, 1023L * 1024 / 2);
    EXPECT_EQ(linalg::SerialOpenMp::DirectRegions() - direct_before, 2);
    {
      const linalg::SerialOpenMp nested;
      EXPECT_EQ(RunRegion(3).team_size, 1);
    }
    EXPECT_TRUE(linalg::SerialOpenMp::Active());
  }
  EXPECT_FALSE(linalg::SerialOpenMp::Active());
  EXPECT_EQ(omp_get_max_active_levels(), levels);
  // Outside: a real team (libgomp's GOMP_parallel), no direct regions.
  const long direct_after = linalg::SerialOpenMp::DirectRegions();
  const RegionReport rep = RunRegion(2);
  EXPECT_EQ(rep.team_size, 2);
  EXPECT_EQ(rep.max_thread_num, 1);
  EXPECT_EQ(rep.sum, 1023L * 1024 / 2);
  EXPECT_EQ(linalg::SerialOpenMp::DirectRegions(), direct_after);
  // A disabled scope changes nothing.
  {
    const linalg::SerialOpenMp off(false);
    EXPECT_FALSE(linalg::SerialOpenMp::Active());
    EXPECT_EQ(RunRegion(2).team_size, 2);
  }
}

TEST(LinalgSerialOpenMp, OtherThreadsAreNotAffected) {
  const linalg::SerialOpenMp serial;
  int other_team = 0;
  bool other_active = true;
  std::thread t([&] {
    other_active = linalg::SerialOpenMp::Active();
    other_team = RunRegion(2).team_size;
  });
  t.join();
  EXPECT_FALSE(other_active);
  EXPECT_EQ(other_team, 2);
  EXPECT_EQ(RunRegion(2).team_size, 1);
}

// Inside an enclosing team, regions opened in the scope must still run every
// iteration once on the thread that opens them (not the enclosing team's share).
TEST(LinalgSerialOpenMp, InsideAnEnclosingTeamEveryIterationRunsOnce) {
  std::vector<RegionReport> reports(2);
  std::vector<int> levels(2, -1);
#pragma omp parallel num_threads(2)
  {
    const int t = omp_get_thread_num();
    const linalg::SerialOpenMp serial;
    levels[t] = omp_get_level();
    reports[t] = RunRegion(4);
  }
  for (int t = 0; t < 2; ++t) {
    if (levels[t] < 0) continue;  // the team had one thread
    EXPECT_EQ(reports[t].sum, 1023L * 1024 / 2) << "thread " << t;
    EXPECT_EQ(reports[t].team_size, 1) << "thread " << t;
  }
}

}  // namespace
}  // namespace fastcal::fem
