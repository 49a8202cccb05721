#pragma once
// The store's log journal: the hot path of Store::append_log. One write() per record into an
// append-only file, so an append costs a system call instead of an SQLite transaction; the store's
// folder thread moves the records into SQLite in batches and then empties the file.
//
// Two files, DIR/rapid.journal.0 and .1: appends go to the active one; a fold switches the active
// file when the other is empty, so one file can be emptied while the other takes appends. A file
// is emptied (truncated) only once every record in it is in SQLite.
//
// Durability is that of a write(): a record whose append returned is in the OS's page cache and
// survives the death of the process (crash, kill -9); the next open reads it back. An OS crash or
// power loss may lose the last records (no fsync); a torn or damaged tail is detected (length and
// CRC-32 per record) and ignored, never read as data.
//
// Record layout, host byte order (the files are a crash journal of this machine, not an exchange
// format): u32 magic "RJL1", u32 payload length, u32 CRC-32 of the payload; payload: i64 race pos,
// i64 seq, u32 kind length, kind, body.
//
// Not thread-safe: the store guards it with its journal mutex. The first file is locked (flock)
// while open, so a second store on the same directory, in this process or another, is refused.
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace rapid::store {

struct JournalRecord {
  std::int64_t pos = 0;  // the race's key in the races table
  std::int64_t seq = 0;
  std::string kind, body;
  int file = 0;  // which journal file holds it
};

class Journal {
 public:
  // Opens or creates both files in `dir` and reads every intact record into *recovered (file 0's,
  // then file 1's, each in append order). nullptr and *error if a file cannot be opened or the
  // directory's journal is locked by another store.
  static std::unique_ptr<Journal> open(const std::string& dir,
                                       std::vector<JournalRecord>* recovered, std::string* error);
  ~Journal();
  Journal(const Journal&) = delete;
  Journal& operator=(const Journal&) = delete;

  // Appends one record to the active file with a single write(); returns the file's index, or -1
  // and *error (the file is cut back to its previous end, so a failed append leaves no partial
  // record).
  int append(std::int64_t pos, std::int64_t seq, std::string_view kind, std::string_view body,
             std::string* error);

  // Makes the other file the active one if it holds nothing.
  void switch_if_empty();
  // `n` records of `file` are in SQLite now.
  void mark_folded(int file, std::int64_t n);
  // Empties every file whose records are all in SQLite (and not empty already).
  void truncate_folded();
  // Empties both files (every record they hold is in SQLite).
  void truncate_all();

  std::int64_t unfolded() const;  // records appended and not yet marked folded
  bool empty() const;             // both files hold nothing

 private:
  struct File {
    int fd = -1;
    std::int64_t bytes = 0;    // its size
    std::int64_t records = 0;  // records in it
    std::int64_t folded = 0;   // of which are in SQLite
    std::string path;
  };
  Journal() = default;
  bool truncate(File& f);

  std::array<File, 2> files_;
  int active_ = 0;
  std::string buffer_;  // one record, reused
};

}  // namespace rapid::store
