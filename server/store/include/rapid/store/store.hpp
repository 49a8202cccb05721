#pragma once
// The daemon's persistence: uploaded tracks, race definitions and each race's log in one SQLite
// file, DIR/rapid.db, with a log journal beside it (DIR/rapid.journal.0 and .1). The store keeps
// strings (JSON text, track sources); it knows nothing of their meaning, of the solver, HTTP or
// JSON.
//
// Durability. The SQLite file is in WAL mode with synchronous=NORMAL: every call that writes
// tracks or races is one transaction, committed (written to the WAL file) before it returns. Log
// appends, the hot path (one per plan served), are one write() each into the journal, an
// append-only file of checksummed records; a thread of the store moves them into SQLite in
// batches (every 50 ms) and empties the journal. Either way a write whose call returned survives
// the death of the process (crash, kill -9): the data is in the OS's page cache, and the next open
// replays the WAL and then the journal. An OS crash or power loss may lose the last writes before
// it (nothing is fsynced per call; the WAL is at checkpoints), but never corrupts the file, and a
// torn journal record is detected and dropped. This is the price of an append that costs a few
// microseconds instead of an fsync (or of an SQLite commit, ~150 us on a cold cache).
//
// One store per directory: the journal is locked (flock) while a store has it open, so a second
// open, from this process or another, is refused with a clear error.
//
// Errors. No exception crosses this API. Calls that can fail take an optional `error` (nullable);
// on failure they return false / nullptr / a negative value and set *error to a message that
// names the file and the object. Programmer errors (a callback that throws) are not caught.
//
// Threads. A Store may be used from any number of threads: one connection behind a mutex, the
// journal behind another (appends do not wait for SQLite). read_log drops the mutexes between
// chunks and while running its callback, so a slow reader does not stall appends and the callback
// may call the store. The store runs two threads of its own: the journal's folder, and (with a
// second connection) WAL checkpoints, so that appends do not pay for copying the WAL into the file
// and its fsyncs. Do not use a Store across fork().
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace rapid::store {

// Written to PRAGMA user_version. A file with a newer version is refused; older ones are migrated
// on open (none exist yet).
inline constexpr int kSchemaVersion = 1;
// Written to PRAGMA application_id ("RAPD"), so a foreign SQLite file is refused, not altered.
inline constexpr std::int32_t kApplicationId = 0x52415044;

struct StoreOptions {
  // A race's log refuses appends beyond this many records (an error, never silent dropping);
  // clear_log starts it again. 1e6 is about 28 h of planning at 10 Hz.
  std::int64_t max_log_records_per_race = 1'000'000;
  // How long a call waits for a lock held by another process on the same file [ms].
  int busy_timeout_ms = 5000;
  // How often the journal's records are moved into SQLite [ms] (also at 1024 waiting records,
  // before any read or clear of a log, and at close).
  int journal_fold_interval_ms = 50;

  // Field errors, one per line ("field: why"); empty when valid.
  std::string validate() const;
};

struct TrackRecord {
  std::string name;             // unique key
  std::string format;           // "csv" | "json" (not checked here)
  std::string source;           // the file's text as uploaded
  std::int64_t created_ms = 0;  // caller's clock; the store does not read the clock
};

struct RaceRecord {
  std::string id;          // unique key
  std::string definition;  // JSON text
  std::int64_t created_ms = 0;
};

// What a put does when the key exists.
enum class OnConflict {
  kFail,     // an error, nothing changes
  kReplace,  // overwrite the fields; a race keeps its log and its place in races()
};

// Called for each log record in seq order; return false to stop. The views are valid during the
// call only.
using LogVisitor =
    std::function<bool(std::int64_t seq, std::string_view kind, std::string_view body)>;

class Store {
 public:
  // Opens DIR/rapid.db, creating DIR and the schema if needed. nullptr (and *error) if DIR cannot
  // be made, the file is not an SQLite database or not a RAPID store, or its schema is newer.
  static std::unique_ptr<Store> open(const std::string& dir, std::string* error,
                                     const StoreOptions& options = {});
  ~Store();
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  const std::string& path() const;  // DIR/rapid.db

  // --- tracks, in name order ---
  bool put_track(const TrackRecord& track, std::string* error,
                 OnConflict on_conflict = OnConflict::kFail);
  std::optional<TrackRecord> track(const std::string& name, std::string* error = nullptr);
  std::vector<TrackRecord> tracks(std::string* error = nullptr);
  // false: no such track (error untouched) or a failure (error set).
  bool delete_track(const std::string& name, std::string* error = nullptr);

  // --- races, in creation order (the order of their first put_race) ---
  bool put_race(const RaceRecord& race, std::string* error,
                OnConflict on_conflict = OnConflict::kFail);
  std::optional<RaceRecord> race(const std::string& id, std::string* error = nullptr);
  std::vector<RaceRecord> races(std::string* error = nullptr);
  // Deletes the race and its log in one transaction. false: no such race or a failure (error set).
  bool delete_race(const std::string& id, std::string* error = nullptr);

  // --- race logs ---
  // Appends one record (kind, e.g. "plan"; body, one JSON object's text) to a race's log and
  // returns its seq: 1, 2, ... per race, assigned here. In the journal before it returns: a record
  // whose seq was returned survives kill -9. 0 (and *error) if the race does not exist, its log is
  // full (StoreOptions::max_log_records_per_race), the write failed, or SQLite has been refusing
  // the journal's records for so long that 200 000 wait (the error says why).
  std::int64_t append_log(const std::string& race_id, std::string_view kind, std::string_view body,
                          std::string* error = nullptr);
  // Records in the race's log (= its last seq: seqs have no gaps), journal included; 0 for an
  // unknown race. Kept in memory: never fails (the -1 of the signature is kept for callers).
  std::int64_t log_size(const std::string& race_id, std::string* error = nullptr);
  // Visits the records with seq >= from_seq in seq order, at most `limit` of them (negative: no
  // limit); every record appended before the call is seen. Reads in chunks, not one snapshot:
  // records appended meanwhile may be seen; after a clear_log meanwhile the visit goes on with the
  // new log from the seq it had reached (usually nothing yet, so it ends). false on failure; an
  // unknown race visits nothing and returns true.
  bool read_log(const std::string& race_id, std::int64_t from_seq, std::int64_t limit,
                const LogVisitor& visit, std::string* error = nullptr);
  // Empties a race's log (a simulation reset); the next append gets seq 1. false: no such race or
  // a failure (error set).
  bool clear_log(const std::string& race_id, std::string* error = nullptr);

  // PRAGMA integrity_check's answer: "ok" when the file is sound.
  std::string integrity_check();

 private:
  struct Impl;
  explicit Store(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace rapid::store
