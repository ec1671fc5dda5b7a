// The build identity (calib/build.h) covers every option that changes a stored number: changing any one of them makes a resume refuse the journal, naming the field;
// the options that cannot change a result leave the identity unchanged. Then one real
// RunBuild resume of a foreign journal is refused, and RunBuild enforces the temperature
// list and apex-domain contracts before any calibration.
#include "calib/build.h"
#include "calib/database_header.h"
#include "database/journal.h"

#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <functional>
#include <stdexcept>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

namespace fastcal::calib {
namespace {

namespace fs = std::filesystem;
using Mutation = std::pair<std::string, std::function<void(BuildOptions*)>>;

// One mutation per result-changing field of CalibrationOptions, applied to `pick`.
void AddCalibrationMutations(const std::string& prefix, CalibrationOptions* (*pick)(BuildOptions*), std::vector<Mutation>* m) {
  auto add = [&](const std::string& key, std::function<void(CalibrationOptions*)> f) {
    m->emplace_back(prefix + key, [pick, f](BuildOptions* o) { f(pick(o)); });
  };
  add("shape_tolerance_m", [](CalibrationOptions* c) { c->shape_tolerance_m *= 2; });
  add("force_tolerance_n", [](CalibrationOptions* c) { c->force_tolerance_n *= 2; });
  add("step_tolerance_m", [](CalibrationOptions* c) { c->step_tolerance_m *= 2; });
  add("max_newton_iterations", [](CalibrationOptions* c) { c->max_newton_iterations += 1; });
  add("max_active_set_rounds", [](CalibrationOptions* c) { c->max_active_set_rounds += 1; });
  add("max_status_changes", [](CalibrationOptions* c) { c->max_status_changes += 1; });
  add("shape_weight_n_per_m", [](CalibrationOptions* c) { c->shape_weight_n_per_m *= 2; });
  add("max_stroke_step_m", [](CalibrationOptions* c) { c->max_stroke_step_m /= 2; });
  add("cold_start_step", [](CalibrationOptions* c) { c->cold_start_step /= 2; });
  add("max_continuation_halvings", [](CalibrationOptions* c) { c->max_continuation_halvings += 1; });
  add("limit_tolerance_n", [](CalibrationOptions* c) { c->limit_tolerance_n *= 2; });
  add("verify", [](CalibrationOptions* c) { c->verify = !c->verify; });
  add("reuse_factorization", [](CalibrationOptions* c) { c->reuse_factorization = !c->reuse_factorization; });
  add("reduced_preconditioner", [](CalibrationOptions* c) { c->reduced_preconditioner = !c->reduced_preconditioner; });
  add("keep_factorization_between_calls",
      [](CalibrationOptions* c) { c->keep_factorization_between_calls = !c->keep_factorization_between_calls; });
  add("max_krylov_iterations", [](CalibrationOptions* c) { c->max_krylov_iterations += 1; });
  add("krylov_refactor_iterations", [](CalibrationOptions* c) { c->krylov_refactor_iterations += 1; });
  add("max_krylov_forcing", [](CalibrationOptions* c) { c->max_krylov_forcing /= 2; });
  add("geometric_predictor", [](CalibrationOptions* c) { c->geometric_predictor = !c->geometric_predictor; });
  add("max_stalled_iterations", [](CalibrationOptions* c) { c->max_stalled_iterations += 1; });
  add("aperture_from_current_direction",
      [](CalibrationOptions* c) { c->aperture_from_current_direction = !c->aperture_from_current_direction; });
  add("verification.force_tolerance_n", [](CalibrationOptions* c) { c->verification.force_tolerance_n *= 2; });
  add("verification.step_tolerance_m", [](CalibrationOptions* c) { c->verification.step_tolerance_m *= 2; });
  add("verification.max_iterations", [](CalibrationOptions* c) { c->verification.max_iterations += 1; });
  add("verification.min_iterations", [](CalibrationOptions* c) { c->verification.min_iterations += 1; });
  add("verification.max_step_halvings", [](CalibrationOptions* c) { c->verification.max_step_halvings += 1; });
  add("verification.max_line_search_steps", [](CalibrationOptions* c) { c->verification.max_line_search_steps += 1; });
  add("verification.reuse_factorization",
      [](CalibrationOptions* c) { c->verification.reuse_factorization = !c->verification.reuse_factorization; });
  add("verification.max_cg_iterations", [](CalibrationOptions* c) { c->verification.max_cg_iterations += 1; });
  add("verification.cg_relative_tolerance", [](CalibrationOptions* c) { c->verification.cg_relative_tolerance *= 2; });
  add("verification.cg_loosest_relative_tolerance", [](CalibrationOptions* c) { c->verification.cg_loosest_relative_tolerance /= 2; });
  add("verification.modify_factor", [](CalibrationOptions* c) { c->verification.modify_factor = !c->verification.modify_factor; });
  add("verification.max_factor_modifications", [](CalibrationOptions* c) { c->verification.max_factor_modifications += 1; });
  add("verification.linear_predictor", [](CalibrationOptions* c) { c->verification.linear_predictor = !c->verification.linear_predictor; });
  add("verification.predictor_step", [](CalibrationOptions* c) { c->verification.predictor_step *= 2; });
  add("verification.cholesky.ordering",
      [](CalibrationOptions* c) { c->verification.cholesky.ordering = linalg::SparseCholeskyOptions::Ordering::kAmd; });
  add("verification.cholesky.supernodal",
      [](CalibrationOptions* c) { c->verification.cholesky.supernodal = !c->verification.cholesky.supernodal; });
  add("verification.cholesky.serial", [](CalibrationOptions* c) { c->verification.cholesky.serial = !c->verification.cholesky.serial; });
}

std::vector<Mutation> ResultChangingMutations() {
  std::vector<Mutation> m;
  m.emplace_back("shard", [](BuildOptions* o) { o->shard_index = 1, o->shard_count = 2; });
  m.emplace_back("software_version", [](BuildOptions* o) { o->software_version = "other"; });
  AddCalibrationMutations(
      "calibration.", [](BuildOptions* o) { return &o->calibration; }, &m);
  AddCalibrationMutations(
      "retry.", [](BuildOptions* o) { return &o->retry; }, &m);
  return m;
}

BuildOptions Base() {
  BuildOptions o;
  o.out_path = "x.h5";
  o.software_version = "test";
  return o;
}

class CalibBuildIdentity : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("fastcal_identity_" + std::to_string(::getpid()) + "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

// Adding a field to CalibrationOptions (or its EquilibriumOptions) changes its size:
// then add the field to the identity (CalibrationFields in calib/build.cc) and to
// AddCalibrationMutations above, or say there why it cannot change a result, and update
// the size here.
TEST_F(CalibBuildIdentity, EveryCalibrationFieldIsListed) {
  EXPECT_EQ(sizeof(CalibrationOptions), 208u) << "CalibrationOptions changed: see the comment of this test";
  EXPECT_EQ(sizeof(fem::EquilibriumOptions), 88u) << "EquilibriumOptions changed: see the comment of this test";
}

TEST_F(CalibBuildIdentity, EveryResultChangingFieldRefusesTheResume) {
  const std::string base = BuildIdentity("M", "L", Base());
  const std::string path = (dir_ / "x.h5.journal").string();
  std::vector<database::EntryRecord> recovered;
  int dropped = 0;
  { database::Journal create(path, base, false, &recovered, &dropped); }
  const auto mutations = ResultChangingMutations();
  EXPECT_EQ(mutations.size(), 2u + 2u * 38u);
  for (const auto& [key, mutate] : mutations) {
    BuildOptions o = Base();
    mutate(&o);
    std::string why;
    ASSERT_TRUE(o.Check(&why)) << key << ": " << why;
    const std::string id = BuildIdentity("M", "L", o);
    EXPECT_NE(id, base) << key;
    const std::string diff = database::IdentityDifference(base, id);
    EXPECT_EQ(diff.substr(0, key.size() + 2), key + " (") << "changing " << key << " gives the difference: " << diff;
    EXPECT_EQ(diff.find(';'), std::string::npos) << "changing " << key << " changes more than one key: " << diff;
    try {
      database::Journal resume(path, id, true, &recovered, &dropped);
      ADD_FAILURE() << "a journal resumed after changing " << key;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("Differing: " + key + " ("), std::string::npos) << e.what();
    }
  }
  // The model and the layout (with the temperature list) are part of it too.
  for (const auto& [m, l, key] : {std::tuple{"M2", "L", "model"}, std::tuple{"M", "L2", "layout"}}) {
    const std::string diff = database::IdentityDifference(base, BuildIdentity(m, l, Base()));
    EXPECT_EQ(diff, std::string(key) + " (journal: " + (key == std::string("model") ? "M" : "L") +
                        ", this build: " + (key == std::string("model") ? m : l) + ")");
  }
  // The unchanged identity resumes (no records yet).
  database::Journal same(path, base, true, &recovered, &dropped);
  EXPECT_TRUE(recovered.empty());
  EXPECT_EQ(dropped, 0);
}

TEST_F(CalibBuildIdentity, OptionsThatCannotChangeAResultAreNotInIt) {
  const std::string base = BuildIdentity("M", "L", Base());
  std::vector<Mutation> neutral;
  neutral.emplace_back("out_path", [](BuildOptions* o) { o->out_path = "elsewhere.h5"; });
  neutral.emplace_back("resume", [](BuildOptions* o) { o->resume = true; });
  neutral.emplace_back("overwrite", [](BuildOptions* o) { o->overwrite = true; });
  neutral.emplace_back("threads", [](BuildOptions* o) { o->threads = 7; });
  neutral.emplace_back("snapshot_interval_s", [](BuildOptions* o) { o->snapshot_interval_s = 1; });
  // The final file is rewritten whole from the journal with the resuming run's filter.
  neutral.emplace_back("write.strokes_deflate_level", [](BuildOptions* o) { o->write.strokes_deflate_level = 4; });
  for (const auto& [key, mutate] : neutral) {
    BuildOptions o = Base();
    mutate(&o);
    EXPECT_EQ(BuildIdentity("M", "L", o), base) << key;
  }
}

TEST_F(CalibBuildIdentity, ValuesAreExactAndOneLineEach) {
  BuildOptions a = Base(), b = Base();
  b.calibration.shape_tolerance_m = std::nextafter(a.calibration.shape_tolerance_m, 1.0);
  EXPECT_NE(BuildIdentity("M", "L", a), BuildIdentity("M", "L", b));
  b = Base();
  b.software_version = "1.0\nshard=9/9";
  const std::string id = BuildIdentity("M", "L", b);
  // The newline is escaped: the value cannot forge a "shard" line.
  EXPECT_EQ(database::IdentityDifference(BuildIdentity("M", "L", a), id), "software_version (journal: test, this build: 1.0\\nshard=9/9)");
  EXPECT_EQ(BuildIdentityFields("M", "L", a).size(), 5u + 2u * 38u);
}

// A warm-started build (issue 16): the old file's sha256 and the warm order are in the
// identity, so a resume continues only the same warm-started build; the sha256 must be
// given with the path, and only then.
TEST_F(CalibBuildIdentity, AWarmStartIsInTheIdentity) {
  const std::string cold = BuildIdentity("M", "L", Base());
  BuildOptions w = Base();
  w.warm_start_path = "old.h5";
  const std::string a = BuildIdentity("M", "L", w, "aaaa"), b = BuildIdentity("M", "L", w, "bbbb");
  EXPECT_NE(a.find("\nwarm_start=aaaa\n"), std::string::npos) << a;
  EXPECT_NE(a.find("warm start: from the third entry the apex's last three new entries extrapolated in temperature plus the old chain's "
                   "extrapolation error"),
            std::string::npos)
      << a;
  // A journal of the earlier warm start (each entry from the neighbour plus the old change)
  // is refused, naming the order.
  const std::string now_order = a.substr(a.find("\norder=") + 7, a.find('\n', a.find("\norder=") + 1) - a.find("\norder=") - 7);
  std::string earlier = a;
  earlier.replace(earlier.find(now_order), now_order.size(),
                  "breadth-first tree from the zenith point; chains over increasing temperature; warm start: the neighbour's new entry "
                  "plus the old database's change along the chain");
  EXPECT_EQ(database::IdentityDifference(earlier, a).rfind("order (journal: breadth-first", 0), 0u) << database::IdentityDifference(earlier, a);
  // The fifth wave's warm start (a chain's parent state by a forward solve of its stored
  // strokes; no state records in its journal) is refused too, naming the order.
  EXPECT_NE(now_order.find("a chain's first entry from its parent's first entry with the state its calibration converged to (kept in "
                           "the journal)"),
            std::string::npos)
      << now_order;
  std::string fifth = a;
  fifth.replace(fifth.find(now_order), now_order.size(), now_order.substr(0, now_order.find("; a chain's first entry")));
  EXPECT_EQ(database::IdentityDifference(fifth, a).rfind("order (journal: breadth-first", 0), 0u) << database::IdentityDifference(fifth, a);
  EXPECT_EQ(cold.find("warm"), std::string::npos) << cold;
  EXPECT_EQ(database::IdentityDifference(a, b), "warm_start (journal: aaaa, this build: bbbb)");
  EXPECT_EQ(BuildIdentityFields("M", "L", w, "aaaa").size(), 6u + 2u * 38u);
  // Where the old file is does not matter, what it holds does.
  w.warm_start_path = "/elsewhere/old.h5";
  EXPECT_EQ(BuildIdentity("M", "L", w, "aaaa"), a);
  EXPECT_THROW(BuildIdentity("M", "L", w), std::invalid_argument);
  EXPECT_THROW(BuildIdentity("M", "L", Base(), "aaaa"), std::invalid_argument);
}

TEST_F(CalibBuildIdentity, BuildOptionsCheckNamesTheField) {
  auto why_of = [](const std::function<void(BuildOptions*)>& f) {
    BuildOptions o = Base();
    f(&o);
    std::string why;
    EXPECT_FALSE(o.Check(&why));
    return why;
  };
  EXPECT_NE(why_of([](BuildOptions* o) { o->out_path.clear(); }).find("out_path"), std::string::npos);
  EXPECT_NE(why_of([](BuildOptions* o) { o->threads = -1; }).find("threads"), std::string::npos);
  EXPECT_NE(why_of([](BuildOptions* o) { o->shard_index = 2; }).find("shard_index"), std::string::npos);
  EXPECT_NE(why_of([](BuildOptions* o) { o->snapshot_interval_s = 0; }).find("snapshot_interval_s"), std::string::npos);
  EXPECT_NE(why_of([](BuildOptions* o) { o->write.strokes_deflate_level = 10; }).find("write: strokes_deflate_level"), std::string::npos);
  EXPECT_NE(why_of([](BuildOptions* o) { o->retry.max_newton_iterations = 0; }).find("retry: "), std::string::npos);
}

// A real build: its resume of a journal made with another option is refused before any
// calibration, and so are a bad temperature list and an apex outside the model's cap.
TEST_F(CalibBuildIdentity, RunBuildRefusesForeignJournalsAndBadInput) {
  const models::ReflectorModel model = models::ReflectorModel::Load(models::DefaultModelPath());
  mesh::Layout layout;
  layout.points.push_back(mesh::Layout::PointFromAzZen(0, 0));
  const std::vector<double> temps = {20};
  BuildOptions o = Base();
  o.out_path = (dir_ / "db.h5").string();
  BuildOptions other = o;
  other.calibration.max_newton_iterations += 1;
  {
    const database::DatabaseHeader h = MakeDatabaseHeader(model, layout, temps, model.base_strokes());
    std::vector<database::EntryRecord> recovered;
    int dropped = 0;
    database::Journal j(o.out_path + ".journal", BuildIdentity(h.model_sha256, h.layout_sha256, other), false, &recovered, &dropped);
  }
  o.resume = true;
  auto expect_error = [&](const std::vector<double>& t, const mesh::Layout& l, const std::string& fragment, bool runtime) {
    try {
      RunBuild(model, l, t, o);
      ADD_FAILURE() << "no error; expected " << fragment;
    } catch (const std::invalid_argument& e) {
      EXPECT_FALSE(runtime) << e.what();
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    } catch (const std::runtime_error& e) {
      EXPECT_TRUE(runtime) << e.what();
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    }
  };
  expect_error(temps, layout, "Differing: calibration.max_newton_iterations (journal: 41, this build: 40)", true);
  EXPECT_FALSE(fs::exists(o.out_path));
  expect_error({}, layout, "the temperature list is empty", false);
  expect_error({10, 20, 20}, layout, "temperatures_c[2] = 20 degC is not above temperatures_c[1] = 20 degC", false);
  expect_error({20, 60}, layout, "temperatures_c[1] = 60 degC is outside the model's temperature range [-20, 50] degC", false);
  mesh::Layout far = layout;
  far.points.push_back(mesh::Layout::PointFromAzZen(10, 41));
  expect_error(temps, far, "layout point 1 (azimuth 10 deg, zenith 41 deg) is outside the model's apex domain", false);
  expect_error(temps, mesh::Layout{}, "the layout has no points", false);
}

}  // namespace
}  // namespace fastcal::calib
