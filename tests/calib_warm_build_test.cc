// The warm-started build's kept chain starts (issue 16, calib/build.h): a chain starts
// from its parent's first entry with the state that entry's calibration converged to,
// kept in memory and in the journal (state records), instead of a forward solve of the
// parent's stored strokes. Checked on a one-ring patch at three temperatures, warm-started
// from the same model's cold database:
// - the warm table equals the cold one to the shape tolerance with the same statuses,
//   every non-root chain starts from a kept state and only the root forward-solves;
// - 1 and 2 threads give the same table bit for bit;
// - resumes from the complete journal cut at chain boundaries (after the root's entries
//   but before its state record; after each further chain), and from a journal with one
//   parent's state record removed, equal the uninterrupted build bit for bit; a chain
//   whose kept state is missing is recomputed (not counted as resumed);
// - the cold build writes no state record.
#include "calib/build.h"
#include "database/journal.h"
#include "mesh/layout_generator.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

namespace fastcal::calib {
namespace {

namespace fs = std::filesystem;

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void WriteAll(const fs::path& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

bool SameTable(const database::Database& a, const database::Database& b) {
  return a.strokes_m.size() == b.strokes_m.size() &&
         std::memcmp(a.strokes_m.data(), b.strokes_m.data(), a.strokes_m.size() * sizeof(double)) == 0 &&
         a.actuator_status == b.actuator_status && a.status == b.status;
}

// One record of a journal: where it ends, and what it is.
struct Piece {
  size_t end = 0;
  bool state = false;
  int p_index = -1, t_index = -1;
};

std::vector<Piece> Pieces(const std::string& bytes, size_t* header) {
  std::uint32_t n = 0;
  std::memcpy(&n, bytes.data() + 4, 4);
  *header = 8 + n;
  std::vector<Piece> out;
  const char* cursor = bytes.data() + *header;
  const char* end = bytes.data() + bytes.size();
  while (cursor < end) {
    database::EntryRecord e;
    database::StateRecord s;
    Piece piece;
    if (database::DecodeRecord(&cursor, end, &e)) {
      piece.p_index = e.p_index, piece.t_index = e.t_index;
    } else if (database::DecodeStateRecord(&cursor, end, &s)) {
      piece.state = true, piece.p_index = s.p_index, piece.t_index = s.t_index;
    } else {
      ADD_FAILURE() << "undecodable journal bytes at " << (cursor - bytes.data());
      break;
    }
    piece.end = static_cast<size_t>(cursor - bytes.data());
    out.push_back(piece);
  }
  return out;
}

class CalibWarmBuild : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::temp_directory_path() / ("fastcal_warm_build_test_" + std::to_string(::getpid())));
    fs::create_directories(*dir_);
    model_ = new models::ReflectorModel(models::ReflectorModel::Load(models::DefaultModelPath()));
    layout_ = new mesh::Layout(mesh::SmallLayout(30, 15, 12.4, 1));
    BuildOptions o = Options("cold.h5", "", 2);
    cold_ = new BuildSummary(RunBuild(*model_, *layout_, kTemps, o));
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete cold_;
    delete layout_;
    delete model_;
    delete dir_;
  }
  static BuildOptions Options(const std::string& out, const std::string& warm, int threads) {
    BuildOptions o;
    o.out_path = (*dir_ / out).string();
    o.warm_start_path = warm.empty() ? "" : (*dir_ / warm).string();
    o.threads = threads;
    o.overwrite = true;
    o.software_version = "test";
    o.retry.cold_start_step = 0.1;
    o.retry.max_continuation_halvings = 10;
    o.retry.max_newton_iterations = 60;
    return o;
  }
  // A warm build from cold.h5; with keep_journal, OUT.journal as it was when every chain
  // had finished (copied by the last progress report, before the final write removes it).
  static BuildSummary Warm(const std::string& out, int threads, bool resume = false, const fs::path& keep_journal = {}) {
    BuildOptions o = Options(out, "cold.h5", threads);
    o.resume = resume;
    const std::string journal = o.out_path + ".journal";
    return RunBuild(*model_, *layout_, kTemps, o, [&](const BuildProgress& p) {
      if (!keep_journal.empty() && p.total > 0 && p.done == p.total)
        fs::copy_file(journal, keep_journal, fs::copy_options::overwrite_existing);
    });
  }
  static database::Database Read(const std::string& name) { return database::ReadDatabase((*dir_ / name).string(), true); }

  static inline const std::vector<double> kTemps = {10, 20, 30};
  static fs::path* dir_;
  static models::ReflectorModel* model_;
  static mesh::Layout* layout_;
  static BuildSummary* cold_;
};

fs::path* CalibWarmBuild::dir_ = nullptr;
models::ReflectorModel* CalibWarmBuild::model_ = nullptr;
mesh::Layout* CalibWarmBuild::layout_ = nullptr;
BuildSummary* CalibWarmBuild::cold_ = nullptr;

TEST_F(CalibWarmBuild, KeptStartsEqualColdAndAreThreadIndependent) {
  ASSERT_TRUE(cold_->ok) << cold_->message;
  const int np = static_cast<int>(layout_->points.size());
  EXPECT_EQ(cold_->work.chain_starts_kept, 0);
  const BuildSummary w2 = Warm("warm2.h5", 2), w1 = Warm("warm1.h5", 1);
  ASSERT_TRUE(w2.ok) << w2.message;
  ASSERT_TRUE(w1.ok) << w1.message;
  // Only the root forward-solves (its old entry's strokes); every other chain starts from
  // its parent's kept state.
  EXPECT_EQ(w2.work.chain_starts, 1);
  EXPECT_EQ(w2.work.chain_starts_kept, np - 1);
  const database::Database cold = Read("cold.h5"), a = Read("warm2.h5"), b = Read("warm1.h5");
  EXPECT_TRUE(SameTable(a, b)) << "1 and 2 threads differ";
  double worst = 0;
  for (size_t k = 0; k < cold.strokes_m.size(); ++k) worst = std::max(worst, std::abs(cold.strokes_m[k] - a.strokes_m[k]));
  EXPECT_LT(worst, 1e-7) << "warm differs from cold by more than the shape tolerance";
  EXPECT_EQ(cold.actuator_status, a.actuator_status);
  EXPECT_EQ(cold.status, a.status);
  std::printf("largest warm-cold stroke difference %.3g m over %zu strokes\n", worst, cold.strokes_m.size());
}

TEST_F(CalibWarmBuild, ResumesFromCutJournalsEqualTheUninterruptedBuild) {
  const fs::path full = *dir_ / "full.journal";
  const BuildSummary ref = Warm("ref.h5", 2, false, full);
  ASSERT_TRUE(ref.ok) << ref.message;
  const database::Database want = Read("ref.h5");
  const std::string bytes = ReadAll(full);
  size_t header = 0;
  const std::vector<Piece> pieces = Pieces(bytes, &header);
  std::vector<int> parent, depth;
  LayoutTree(*layout_, &parent, &depth);
  const int np = static_cast<int>(layout_->points.size()), nt = static_cast<int>(kTemps.size());
  std::vector<char> has_child(np, 0);
  for (int p = 0; p < np; ++p)
    if (parent[p] >= 0) has_child[parent[p]] = 1;
  int states = 0;
  for (const Piece& piece : pieces) {
    states += piece.state;
    if (piece.state) {
      EXPECT_TRUE(has_child[piece.p_index]) << "a state record for leaf " << piece.p_index;
    }
  }
  int with_children = 0;
  for (int p = 0; p < np; ++p) with_children += has_child[p];
  ASSERT_EQ(states, with_children) << "one state record per point with children";
  ASSERT_EQ(static_cast<int>(pieces.size()), np * nt + states);

  // Cuts: after the root's entries (its state record not yet written), and after each of
  // the first chains' last record; then a journal without one parent's state record.
  std::vector<std::pair<std::string, std::string>> journals;  // (what, bytes)
  std::vector<int> resumed_chains;
  {
    int k = 0;
    while (k < static_cast<int>(pieces.size()) && !pieces[k].state) ++k;
    ASSERT_LT(k, static_cast<int>(pieces.size()));
    ASSERT_EQ(pieces[k].p_index, pieces[0].p_index) << "the first chain's state record follows its entries";
    journals.emplace_back("cut before the root's state record", bytes.substr(0, pieces[k - 1].end));
    resumed_chains.push_back(0);
    int chains = 0;
    for (size_t i = 0; i < pieces.size() && chains < 4; ++i) {
      const bool chain_end = i + 1 == pieces.size() || pieces[i + 1].p_index != pieces[i].p_index;
      if (!chain_end) continue;
      ++chains;
      journals.emplace_back("cut after chain " + std::to_string(chains), bytes.substr(0, pieces[i].end));
      resumed_chains.push_back(chains);
    }
    // The state record of a parent after the root removed (its entries kept).
    for (size_t i = 1; i < pieces.size(); ++i)
      if (pieces[i].state && pieces[i].p_index != pieces[0].p_index) {
        const size_t begin = pieces[i - 1].end;
        journals.emplace_back("without the state record of point " + std::to_string(pieces[i].p_index),
                              bytes.substr(0, begin) + bytes.substr(pieces[i].end));
        resumed_chains.push_back(np - 1);
        break;
      }
  }
  ASSERT_EQ(journals.size(), 6u);
  for (size_t c = 0; c < journals.size(); ++c) {
    SCOPED_TRACE(journals[c].first);
    const std::string out = "resumed" + std::to_string(c) + ".h5";
    WriteAll((*dir_ / out).string() + ".journal", journals[c].second);
    const BuildSummary r = Warm(out, 1, /*resume=*/true);
    ASSERT_TRUE(r.ok) << r.message;
    EXPECT_EQ(r.entries_resumed, resumed_chains[c] * nt);
    EXPECT_EQ(r.entries_done + r.entries_resumed, np * nt);
    EXPECT_TRUE(SameTable(Read(out), want)) << "the resumed build differs from the uninterrupted one";
  }
}

TEST_F(CalibWarmBuild, TheColdBuildWritesNoStateRecord) {
  const fs::path journal = *dir_ / "cold_full.journal";
  BuildOptions o = Options("cold_again.h5", "", 2);
  const std::string path = o.out_path + ".journal";
  const BuildSummary s = RunBuild(*model_, *layout_, kTemps, o, [&](const BuildProgress& p) {
    if (p.total > 0 && p.done == p.total) fs::copy_file(path, journal, fs::copy_options::overwrite_existing);
  });
  ASSERT_TRUE(s.ok) << s.message;
  size_t header = 0;
  for (const Piece& piece : Pieces(ReadAll(journal), &header)) EXPECT_FALSE(piece.state) << "point " << piece.p_index;
  EXPECT_TRUE(SameTable(Read("cold_again.h5"), Read("cold.h5")));
}

}  // namespace
}  // namespace fastcal::calib
