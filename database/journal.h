// The build journal (docs/database.md, "Checkpoint"): a header holding the build's
// identity, then one record per finished entry, each with its length and CRC-32, appended
// and fsync'ed. A kill -9 at any moment leaves a readable prefix: a torn or corrupt last
// record is dropped on resume.
//
//   file   := u32 magic "FCJ1", u32 n, n bytes identity, (record | state)*
//   record := u32 magic "REC1", u32 len, len bytes payload, u32 crc32(payload)
//   state  := u32 magic "STA1", u32 len, len bytes payload, u32 crc32(payload)
//
// A state record (issue 16) holds the free displacements of one solved entry: a
// warm-started build keeps the converged state of each chain's first entry that another
// chain starts from, so that a resumed build starts those chains from the very bits an
// uninterrupted one does. Only warm-started builds write state records; their identity's
// build order differs from every earlier build's, so an earlier fastcal refuses such a
// journal on its identity before it reads a record (it would take "STA1" for a torn
// tail).
//
// Integers are little-endian (the host's order: the journal is a local checkpoint, not
// an exchange format). The identity is text, one "key=value" per line (BuildIdentity in
// calib/build.h): a journal whose identity differs from the build's is refused with the
// keys that differ.
//
// Exclusion: a Journal holds an exclusive flock on PATH.lock (which holds its PID) from
// construction to destruction, so a second build or resume of the same output, in any
// process, is refused with the holder's PID. The kernel drops the lock when a holder is
// killed, so a stale PATH.lock never blocks.
#pragma once

#include "database/database.h"

#include <cstdio>
#include <string>
#include <vector>

namespace fastcal::database {

// One entry as a journal record (magic, length, payload, CRC-32).
std::string EncodeRecord(const EntryRecord& entry);
// Decodes the record at *cursor (< end) into *entry and advances *cursor past it; false
// (cursor unchanged) if the bytes from *cursor are not a whole record with a good CRC.
bool DecodeRecord(const char** cursor, const char* end, EntryRecord* entry);

// The state of one solved entry: its free displacements [m] (fem::State::u).
struct StateRecord {
  int t_index = 0, p_index = 0;
  std::vector<double> u_m;
};
// As EncodeRecord / DecodeRecord, for a state record.
std::string EncodeStateRecord(const StateRecord& state);
bool DecodeStateRecord(const char** cursor, const char* end, StateRecord* state);

// The keys whose values differ between two identities ("key=value" lines), as
// "key (journal: a, this build: b)" joined by "; "; keys present in one only count as
// differing. Empty if the identities are equal.
std::string IdentityDifference(const std::string& journal_identity, const std::string& build_identity);

class Journal {
 public:
  // First takes the lock (throws std::runtime_error naming the holder's PID if another
  // Journal holds it).
  // resume = false: creates `path` with the identity header; throws std::runtime_error
  // if `path` exists (an interrupted build) or cannot be written.
  // resume = true ("start or continue"): if `path` is missing, creates it as above
  // (*started = true if not null); otherwise reads it, throws std::runtime_error if it is
  // not a journal or its identity differs from `identity` (the message names the
  // differing keys); appends every whole record to *recovered, truncates a torn tail at
  // the last whole record (its size in *dropped_bytes) and opens the file for appending.
  // The whole state records go to *recovered_states (in file order; skipped if null).
  Journal(const std::string& path, const std::string& identity, bool resume, std::vector<EntryRecord>* recovered, int* dropped_bytes,
          bool* started = nullptr, std::vector<StateRecord>* recovered_states = nullptr);
  ~Journal();
  Journal(const Journal&) = delete;
  Journal& operator=(const Journal&) = delete;

  // Appends bytes (whole records) and fsyncs; throws std::runtime_error naming the path
  // and the cause on failure (the records written before are kept).
  void Append(const std::string& bytes);
  // Closes and deletes the journal and its lock file (the build is complete).
  void Remove();
  const std::string& path() const { return path_; }

 private:
  struct Lock {  // the flock'ed PATH.lock (closed, so released, on destruction)
    int fd = -1;
    ~Lock();
  };
  std::string path_;
  Lock lock_;
  std::FILE* file_ = nullptr;
};

}  // namespace fastcal::database
