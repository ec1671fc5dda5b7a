// The build journal's torn tail (issue 17, defect 2): a journal cut at any byte offset of
// its last two records resumes with exactly the whole records before the cut, is
// truncated at the last whole record (never inside one), and the records appended by that
// resume are all there at the next resume. The same for a journal whose records are
// interleaved with state records (issue 16, a warm-started build's kept states).
#include "database/journal.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

namespace fastcal::database {
namespace {

namespace fs = std::filesystem;

EntryRecord Entry(int p, int num_actuators) {
  EntryRecord e;
  e.t_index = 0;
  e.p_index = p;
  e.status = EntryStatus::kConverged;
  e.iterations = 3 + p;
  e.safe = 1;
  e.shape_rms_m = 1e-4 * p;
  e.message = p % 2 ? "" : "a message of some length";
  for (int a = 0; a < num_actuators; ++a) {
    e.strokes_m.push_back(0.001 * a - 0.01 * p);
    e.actuator_status.push_back(static_cast<std::int8_t>(a % 3));
  }
  return e;
}

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void WriteAll(const fs::path& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

class DatabaseJournal : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("fastcal_journal_test_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST_F(DatabaseJournal, DecodeLeavesTheCursorOnFailure) {
  const std::string rec = EncodeRecord(Entry(1, 5));
  for (size_t n = 0; n < rec.size(); ++n) {
    const char* cursor = rec.data();
    EntryRecord e;
    EXPECT_FALSE(DecodeRecord(&cursor, rec.data() + n, &e)) << "a record cut at " << n << " bytes decoded";
    EXPECT_EQ(cursor, rec.data()) << "the cursor moved on a record cut at " << n << " bytes";
  }
  const char* cursor = rec.data();
  EntryRecord e;
  ASSERT_TRUE(DecodeRecord(&cursor, rec.data() + rec.size(), &e));
  EXPECT_EQ(cursor, rec.data() + rec.size());
  EXPECT_EQ(e.p_index, 1);
  EXPECT_EQ(e.strokes_m, Entry(1, 5).strokes_m);
}

// Tears the journal at every byte offset of its last two records, resumes (appending two
// records), and resumes again: the second resume has every whole record and drops nothing.
TEST_F(DatabaseJournal, TornAtEveryOffsetOfTheLastTwoRecordsResumesTwice) {
  constexpr int kActuators = 7, kRecords = 5;
  const std::string identity = "model=M\nlayout=L\n";
  const fs::path full = dir_ / "full.journal";
  std::vector<size_t> record_end;  // byte offset after each record
  {
    std::vector<EntryRecord> recovered;
    int dropped = 0;
    Journal j(full.string(), identity, false, &recovered, &dropped);
    for (int p = 0; p < kRecords; ++p) j.Append(EncodeRecord(Entry(p, kActuators)));
  }
  const std::string bytes = ReadAll(full);
  const size_t header = 8 + identity.size();  // magic, length, identity
  size_t at = header;
  for (int p = 0; p < kRecords; ++p) record_end.push_back(at += EncodeRecord(Entry(p, kActuators)).size());
  ASSERT_EQ(record_end.back(), bytes.size());
  const size_t begin = record_end[kRecords - 3];
  const fs::path torn = dir_ / "torn.journal";
  for (size_t cut = begin; cut <= bytes.size(); ++cut) {
    WriteAll(torn, bytes.substr(0, cut));
    int whole = 0;
    while (whole < kRecords && record_end[whole] <= cut) ++whole;
    {
      std::vector<EntryRecord> recovered;
      int dropped = -1;
      Journal j(torn.string(), identity, true, &recovered, &dropped);
      ASSERT_EQ(static_cast<int>(recovered.size()), whole) << "cut at " << cut;
      EXPECT_EQ(dropped, static_cast<int>(cut - (whole ? record_end[whole - 1] : header))) << "cut at " << cut;
      EXPECT_EQ(fs::file_size(torn), whole ? record_end[whole - 1] : header) << "not truncated at the last whole record, cut " << cut;
      for (int i = 0; i < whole; ++i) EXPECT_EQ(recovered[i].p_index, i);
      j.Append(EncodeRecord(Entry(100, kActuators)));
      j.Append(EncodeRecord(Entry(101, kActuators)));
    }
    std::vector<EntryRecord> again;
    int dropped = -1;
    Journal j(torn.string(), identity, true, &again, &dropped);
    ASSERT_EQ(static_cast<int>(again.size()), whole + 2) << "the records appended by the first resume were lost, cut at " << cut;
    EXPECT_EQ(dropped, 0) << "cut at " << cut;
    EXPECT_EQ(again[whole].p_index, 100);
    EXPECT_EQ(again[whole + 1].p_index, 101);
    EXPECT_EQ(again[whole + 1].strokes_m, Entry(101, kActuators).strokes_m);
  }
}

StateRecord State(int p, int n) {
  StateRecord st;
  st.t_index = 0;
  st.p_index = p;
  for (int k = 0; k < n; ++k) st.u_m.push_back(std::ldexp(1.0 + k, -p - 3) * (k % 2 ? -1 : 1) + 1e-17 * k);
  return st;
}

TEST_F(DatabaseJournal, StateRecordRoundTripsBitForBitAndIsNotAnEntry) {
  const StateRecord st = State(4, 11);
  const std::string rec = EncodeStateRecord(st);
  for (size_t n = 0; n < rec.size(); ++n) {
    const char* cursor = rec.data();
    StateRecord got;
    EXPECT_FALSE(DecodeStateRecord(&cursor, rec.data() + n, &got)) << "a state record cut at " << n << " bytes decoded";
    EXPECT_EQ(cursor, rec.data());
  }
  const char* cursor = rec.data();
  StateRecord got;
  ASSERT_TRUE(DecodeStateRecord(&cursor, rec.data() + rec.size(), &got));
  EXPECT_EQ(cursor, rec.data() + rec.size());
  EXPECT_EQ(got.p_index, 4);
  EXPECT_EQ(got.t_index, 0);
  ASSERT_EQ(got.u_m.size(), st.u_m.size());
  EXPECT_EQ(std::memcmp(got.u_m.data(), st.u_m.data(), st.u_m.size() * sizeof(double)), 0);
  // Neither decoder takes the other's record.
  EntryRecord e;
  cursor = rec.data();
  EXPECT_FALSE(DecodeRecord(&cursor, rec.data() + rec.size(), &e));
  const std::string entry = EncodeRecord(Entry(1, 3));
  cursor = entry.data();
  EXPECT_FALSE(DecodeStateRecord(&cursor, entry.data() + entry.size(), &got));
  // A flipped payload byte fails the CRC.
  std::string bad = rec;
  bad[12] ^= 1;
  cursor = bad.data();
  EXPECT_FALSE(DecodeStateRecord(&cursor, bad.data() + bad.size(), &got));
}

// Entries and states interleaved, torn at every offset of the last entry and state: the
// resume keeps the whole ones of each kind, in order, truncates at the last whole record
// of either kind, and a reader that takes no states still reads every entry.
TEST_F(DatabaseJournal, TornAmongStateRecordsResumesWithTheWholeOnes) {
  constexpr int kActuators = 5, kDofs = 9;
  const std::string identity = "model=M\norder=warm\n";
  const fs::path full = dir_ / "states.journal";
  std::vector<std::string> recs;  // entry p, then state p, for p = 0, 1, 2
  for (int p = 0; p < 3; ++p) {
    recs.push_back(EncodeRecord(Entry(p, kActuators)));
    recs.push_back(EncodeStateRecord(State(p, kDofs)));
  }
  {
    std::vector<EntryRecord> recovered;
    int dropped = 0;
    Journal j(full.string(), identity, false, &recovered, &dropped);
    for (const auto& r : recs) j.Append(r);
  }
  const std::string bytes = ReadAll(full);
  const size_t header = 8 + identity.size();
  std::vector<size_t> end;
  size_t at = header;
  for (const auto& r : recs) end.push_back(at += r.size());
  ASSERT_EQ(end.back(), bytes.size());
  const fs::path torn = dir_ / "torn_states.journal";
  for (size_t cut = end[3]; cut <= bytes.size(); ++cut) {
    WriteAll(torn, bytes.substr(0, cut));
    int whole = 0;
    while (whole < 6 && end[whole] <= cut) ++whole;
    std::vector<EntryRecord> entries;
    std::vector<StateRecord> states;
    int dropped = -1;
    {
      Journal j(torn.string(), identity, true, &entries, &dropped, nullptr, &states);
      EXPECT_EQ(static_cast<int>(entries.size()), (whole + 1) / 2) << "cut at " << cut;
      ASSERT_EQ(static_cast<int>(states.size()), whole / 2) << "cut at " << cut;
      for (size_t k = 0; k < states.size(); ++k) {
        EXPECT_EQ(states[k].p_index, static_cast<int>(k));
        EXPECT_EQ(states[k].u_m, State(static_cast<int>(k), kDofs).u_m);
      }
      EXPECT_EQ(fs::file_size(torn), end[whole - 1]) << "cut at " << cut;
      EXPECT_EQ(dropped, static_cast<int>(cut - end[whole - 1]));
    }
    std::vector<EntryRecord> only;
    Journal j(torn.string(), identity, true, &only, &dropped);
    EXPECT_EQ(only.size(), entries.size()) << "a reader without states lost entries, cut at " << cut;
    EXPECT_EQ(dropped, 0);
  }
}

// Before: a second build --resume joined a live build and both computed the same entries.
TEST_F(DatabaseJournal, ASecondHolderIsRefusedWithThePid) {
  const std::string path = (dir_ / "x.h5.journal").string();
  std::vector<EntryRecord> recovered;
  int dropped = 0;
  {
    Journal first(path, "id", false, &recovered, &dropped);
    try {
      Journal second(path, "id", true, &recovered, &dropped);
      ADD_FAILURE() << "a second journal holder was let in";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("another fastcal process (PID " + std::to_string(::getpid()) + ")"), std::string::npos)
          << e.what();
    }
  }
  // The holder gone (a kill drops the lock the same way), the journal resumes.
  Journal again(path, "id", true, &recovered, &dropped);
  again.Remove();
  EXPECT_FALSE(fs::exists(path));
  EXPECT_FALSE(fs::exists(path + ".lock"));
}

// Before: --resume failed when there was no journal yet (a requeued task always passes it).
TEST_F(DatabaseJournal, ResumeWithoutAJournalStarts) {
  const std::string path = (dir_ / "y.h5.journal").string();
  std::vector<EntryRecord> recovered;
  int dropped = -1;
  bool started = false;
  {
    Journal j(path, "id", true, &recovered, &dropped, &started);
    EXPECT_TRUE(started);
    EXPECT_TRUE(recovered.empty());
    EXPECT_EQ(dropped, 0);
    j.Append(EncodeRecord(Entry(3, 2)));
  }
  Journal j(path, "id", true, &recovered, &dropped, &started);
  EXPECT_FALSE(started);
  ASSERT_EQ(recovered.size(), 1u);
  EXPECT_EQ(recovered[0].p_index, 3);
}

}  // namespace
}  // namespace fastcal::database
