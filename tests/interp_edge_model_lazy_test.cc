// The edge model is fitted lazily (interp/interpolator.h): not by Open unless asked,
// never by a query of another method, once on the first edge-model query (also when
// several threads make it at the same moment), and the answers are those of a model
// fitted at open, bit for bit.
#include "interp/interpolator.h"

#include "tests/synthetic_database.h"

#include <gtest/gtest.h>

#include <atomic>
#include <filesystem>
#include <thread>
#include <vector>

namespace fastcal::interp {
namespace {

namespace fs = std::filesystem;

TEST(InterpEdgeModelLazy, OpenDoesNotFitAndOtherMethodsNeverDo) {
  const SyntheticDb s = MakeSynthetic("em_lazy_other");
  OpenSummary sum;
  const auto ip = Interpolator::Open(s.path, {}, &sum);
  EXPECT_FALSE(ip->edge_model_fitted());
  EXPECT_FALSE(sum.edge_model_fitted);
  EXPECT_EQ(sum.edge_model.actuators, 0);
  EXPECT_NE(sum.BriefReport().find("not fitted"), std::string::npos) << sum.BriefReport();
  const size_t bytes_before = ip->table_bytes();
  const Eigen::Vector3d axis = s.header.layout.points[3].direction;
  Eigen::VectorXd rate;
  for (const Method m : {Method::kImproved, Method::kInitial}) {
    EXPECT_TRUE(ip->QueryAxis(axis, 12.0, m).ok());
    QueryResult r;
    ip->QueryRateInto(axis, Eigen::Vector3d(1e-4, 0, 0), 12.0, 0.0, m, &r, &rate);
    EXPECT_TRUE(r.ok()) << r.message;
  }
  // A refused edge-model query (outside the temperature range) does not fit either.
  EXPECT_EQ(ip->QueryAxis(axis, 1e3, Method::kEdgeModel).status, QueryStatus::kTemperatureOutOfRange);
  EXPECT_FALSE(ip->edge_model_fitted());
  EXPECT_EQ(ip->table_bytes(), bytes_before);
  // The first edge-model query fits it; the memory figure then counts its tables.
  EXPECT_TRUE(ip->QueryAxis(axis, 12.0, Method::kEdgeModel).ok());
  EXPECT_TRUE(ip->edge_model_fitted());
  EXPECT_GT(ip->table_bytes(), bytes_before);
  EXPECT_FALSE(ip->FitEdgeModelNow());  // already fitted: nothing to do
  fs::remove(s.path);
}

TEST(InterpEdgeModelLazy, FittedAtOpenWhenAskedAndTheSameBitForBit) {
  const SyntheticDb s = MakeSynthetic("em_lazy_eager");
  OpenOptions eager;
  eager.fit_edge_model = true;
  OpenSummary sum;
  const auto ie = Interpolator::Open(s.path, eager, &sum);
  EXPECT_TRUE(ie->edge_model_fitted());
  EXPECT_TRUE(sum.edge_model_fitted);
  EXPECT_GT(sum.edge_model.fitted, 0);
  EXPECT_EQ(sum.edge_model.fitted, ie->edge_model().summary.fitted);
  const auto il = Interpolator::Open(s.path);
  EXPECT_FALSE(il->edge_model_fitted());
  EXPECT_TRUE(il->FitEdgeModelNow());
  EXPECT_EQ(il->edge_model().kappa, ie->edge_model().kappa);
  EXPECT_EQ(il->edge_model().step_m, ie->edge_model().step_m);
  for (int p = 0; p < static_cast<int>(s.header.layout.points.size()); p += 7) {
    const Eigen::Vector3d axis = (s.header.layout.points[p].direction + Eigen::Vector3d(0.002, -0.001, 0)).normalized();
    const QueryResult re = ie->QueryAxis(axis, 7.5, Method::kEdgeModel), rl = il->QueryAxis(axis, 7.5, Method::kEdgeModel);
    ASSERT_EQ(re.status, rl.status);
    if (re.ok()) {
      EXPECT_EQ(re.strokes_m, rl.strokes_m) << "point " << p;
    }
  }
  fs::remove(s.path);
}

// Threads that make their first edge-model query together: one fit, and every answer is
// the one of an interpolator fitted before (the others wait for the fit, none reads a
// half-built model).
TEST(InterpEdgeModelLazy, ConcurrentFirstQueriesFitOnceAndAgree) {
  const SyntheticDb s = MakeSynthetic("em_lazy_threads");
  OpenOptions eager;
  eager.fit_edge_model = true;
  const auto ref = Interpolator::Open(s.path, eager);
  const auto ip = Interpolator::Open(s.path);
  ASSERT_FALSE(ip->edge_model_fitted());
  const int n_threads = 6;
  std::vector<Eigen::Vector3d> axes;
  for (int p = 0; p < static_cast<int>(s.header.layout.points.size()); p += 5)
    axes.push_back((s.header.layout.points[p].direction + Eigen::Vector3d(-0.001, 0.0015, 0)).normalized());
  std::atomic<int> ready{0}, mismatches{0}, checked{0};
  std::vector<const EdgeModel*> seen(n_threads, nullptr);  // the model each thread used: one object
  std::vector<std::thread> pool;
  for (int w = 0; w < n_threads; ++w)
    pool.emplace_back([&, w] {
      ++ready;
      while (ready < n_threads) std::this_thread::yield();
      for (size_t k = w; k < axes.size(); k += 1) {
        const QueryResult r = ip->QueryAxis(axes[k], 21.0, Method::kEdgeModel), q = ref->QueryAxis(axes[k], 21.0, Method::kEdgeModel);
        if (r.status != q.status || (r.ok() && r.strokes_m != q.strokes_m)) ++mismatches;
        ++checked;
      }
      seen[w] = &ip->edge_model();
    });
  for (auto& t : pool) t.join();
  EXPECT_EQ(mismatches, 0);
  EXPECT_GT(checked, 0);
  for (int w = 1; w < n_threads; ++w) EXPECT_EQ(seen[w], seen[0]);
  EXPECT_TRUE(ip->edge_model_fitted());
  EXPECT_FALSE(ip->FitEdgeModelNow());
  fs::remove(s.path);
}

}  // namespace
}  // namespace fastcal::interp
