#include "rapid/store/store.hpp"

#include <sqlite3.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <filesystem>
#include <limits>
#include <mutex>
#include <system_error>
#include <thread>
#include <unordered_map>

#include "journal.hpp"

namespace rapid::store {
namespace {

// kMigrations[v] takes a file from schema version v to v + 1; [0] creates the schema on an empty
// file. A later version appends a step here and bumps kSchemaVersion.
//
// Log rows name their race by the integer key (small rows, integer compares); seqs of a race are
// 1..n without gaps (only whole logs are cleared), so MAX(seq) is both the next seq's base and the
// log's size, one index probe each.
constexpr const char* kMigrations[] = {
    R"sql(
CREATE TABLE tracks(
  name TEXT PRIMARY KEY NOT NULL,
  format TEXT NOT NULL,
  source TEXT NOT NULL,
  created_ms INTEGER NOT NULL);
CREATE TABLE races(
  pos INTEGER PRIMARY KEY,
  id TEXT NOT NULL UNIQUE,
  definition TEXT NOT NULL,
  created_ms INTEGER NOT NULL);
CREATE TABLE log(
  race_pos INTEGER NOT NULL REFERENCES races(pos),
  seq INTEGER NOT NULL,
  kind TEXT NOT NULL,
  body TEXT NOT NULL,
  UNIQUE(race_pos, seq));
)sql",
};
static_assert(std::size(kMigrations) == kSchemaVersion);

// The journal's records reach SQLite in batches (journal.hpp): every fold interval, or as soon as
// kFoldBatch records wait. Beyond kMaxPending unfolded records (SQLite failing for a long time)
// appends are refused with the fold's error rather than holding ever more in memory.
constexpr std::size_t kFoldBatch = 1024;
constexpr std::size_t kMaxPending = 200'000;

constexpr std::int64_t kReadChunk = 256;  // records copied per lock hold in read_log

// WAL checkpoints (copy the WAL into the file, fsync both) cost milliseconds: SQLite's automatic
// one runs inside an unlucky append (measured: p99 0.4-4 ms, max 30 ms). A background thread with
// its own connection runs them instead once the WAL holds kCheckpointPages (SQLite's default);
// PASSIVE checkpoints do not block the writer. The WAL restarts from its beginning at the first
// commit after a complete checkpoint (that commit fsyncs the WAL header: the one fsync left on the
// writer's side, once per cycle). Appends back to back leave no moment for a checkpoint to
// complete, so past kForcePages the checkpointer finishes one holding the store's mutex: writers
// wait for that remainder (a few ms) instead of the WAL growing without bound.
constexpr int kCheckpointPages = 1000;
constexpr int kForcePages = 4 * kCheckpointPages;

void set_error(std::string* error, std::string message) {
  if (error) *error = std::move(message);
}

// Resets a statement (and drops its bindings) on every way out of a call.
class StatementUse {
 public:
  explicit StatementUse(sqlite3_stmt* s) : s_(s) {}
  ~StatementUse() {
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
  }
  StatementUse(const StatementUse&) = delete;
  StatementUse& operator=(const StatementUse&) = delete;
  sqlite3_stmt* get() const { return s_; }

 private:
  sqlite3_stmt* s_;
};

void bind_text(sqlite3_stmt* s, int index, std::string_view text) {
  // A null data pointer would bind SQL NULL; an empty view is an empty string.
  sqlite3_bind_text64(s, index, text.data() ? text.data() : "", text.size(), SQLITE_STATIC,
                      SQLITE_UTF8);
}

std::string_view column_text(sqlite3_stmt* s, int column) {
  const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(s, column));
  return p ? std::string_view(p, static_cast<std::size_t>(sqlite3_column_bytes(s, column)))
           : std::string_view();
}

bool is_unique_violation(int rc) {
  return rc == SQLITE_CONSTRAINT_PRIMARYKEY || rc == SQLITE_CONSTRAINT_UNIQUE;
}

}  // namespace

std::string StoreOptions::validate() const {
  std::string out;
  if (max_log_records_per_race < 1) out += "max_log_records_per_race: must be >= 1\n";
  if (busy_timeout_ms < 0) out += "busy_timeout_ms: must be >= 0\n";
  if (journal_fold_interval_ms < 1) out += "journal_fold_interval_ms: must be >= 1\n";
  return out;
}

struct Store::Impl {
  std::string path;
  StoreOptions options;
  sqlite3* db = nullptr;
  std::mutex mutex;  // guards db and every statement

  sqlite3_stmt* insert_track = nullptr;
  sqlite3_stmt* upsert_track = nullptr;
  sqlite3_stmt* select_track = nullptr;
  sqlite3_stmt* select_tracks = nullptr;
  sqlite3_stmt* delete_track = nullptr;
  sqlite3_stmt* insert_race = nullptr;
  sqlite3_stmt* upsert_race = nullptr;
  sqlite3_stmt* select_race = nullptr;
  sqlite3_stmt* select_races = nullptr;
  sqlite3_stmt* delete_race_log = nullptr;
  sqlite3_stmt* delete_race = nullptr;
  sqlite3_stmt* select_race_pos = nullptr;
  sqlite3_stmt* select_logs = nullptr;
  sqlite3_stmt* insert_log = nullptr;
  sqlite3_stmt* read_log = nullptr;
  sqlite3_stmt* begin = nullptr;
  sqlite3_stmt* commit = nullptr;
  sqlite3_stmt* rollback = nullptr;

  // The background checkpointer (see kCheckpointPages).
  sqlite3* checkpoint_db = nullptr;
  std::thread checkpointer;
  std::mutex checkpoint_mutex;  // guards the two flags
  std::condition_variable checkpoint_cv;
  bool checkpoint_wanted = false;
  bool stopping = false;

  // The log journal (journal.hpp) and what the store knows of every race's log. Lock order:
  // fold_mutex, then journal_mutex, then mutex.
  struct LogState {
    std::int64_t pos = 0;   // races.pos
    std::int64_t last = 0;  // its last seq, in SQLite or the journal
  };
  std::mutex fold_mutex;     // one fold at a time
  std::mutex journal_mutex;  // guards journal, logs, pending, fold_error and folder_stopping
  std::unique_ptr<Journal> journal;
  std::unordered_map<std::string, LogState> logs;  // by race id
  std::vector<JournalRecord> pending;              // in the journal, not yet in SQLite
  std::string fold_error;                          // the last failed fold's, "" after a success
  std::thread folder;
  std::condition_variable fold_cv;
  bool folder_stopping = false;

  ~Impl() {
    if (folder.joinable()) {
      {
        std::lock_guard lock(journal_mutex);
        folder_stopping = true;
      }
      fold_cv.notify_one();
      folder.join();
    }
    if (journal) {
      std::lock_guard lock(fold_mutex);
      fold(nullptr, nullptr);  // what is left stays in the journal if this fails
    }
    if (checkpointer.joinable()) {
      {
        std::lock_guard lock(checkpoint_mutex);
        stopping = true;
      }
      checkpoint_cv.notify_one();
      checkpointer.join();
    }
    sqlite3_close(checkpoint_db);
    for (sqlite3_stmt* s : statements()) sqlite3_finalize(s);
    sqlite3_close(db);  // the last connection checkpoints the WAL into the file and removes it
  }

  // Called by SQLite on the writer's thread after each commit, with the WAL's size in pages.
  static int on_commit(void* self, sqlite3*, const char*, int pages) {
    if (pages >= kCheckpointPages) {
      auto* impl = static_cast<Impl*>(self);
      {
        std::lock_guard lock(impl->checkpoint_mutex);
        impl->checkpoint_wanted = true;
      }
      impl->checkpoint_cv.notify_one();
    }
    return SQLITE_OK;
  }

  void run_checkpointer() {
    std::unique_lock lock(checkpoint_mutex);
    while (true) {
      checkpoint_cv.wait(lock, [&] { return stopping || checkpoint_wanted; });
      if (stopping) return;
      checkpoint_wanted = false;
      lock.unlock();
      // A failure (e.g. SQLITE_BUSY from another process's checkpoint) is retried at the next
      // wake-up.
      int wal_pages = 0, copied = 0;
      const int rc = sqlite3_wal_checkpoint_v2(checkpoint_db, nullptr, SQLITE_CHECKPOINT_PASSIVE,
                                               &wal_pages, &copied);
      if (rc == SQLITE_OK && copied < wal_pages && wal_pages >= kForcePages) {
        std::lock_guard store_lock(mutex);
        sqlite3_wal_checkpoint_v2(checkpoint_db, nullptr, SQLITE_CHECKPOINT_PASSIVE, nullptr,
                                  nullptr);
      }
      lock.lock();
    }
  }

  // Without a second connection SQLite's automatic checkpoint stays in place: slower tail, same
  // data.
  void start_checkpointer() {
    const int flags = SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX;
    if (sqlite3_open_v2(path.c_str(), &checkpoint_db, flags, nullptr) != SQLITE_OK) {
      sqlite3_close(checkpoint_db);
      checkpoint_db = nullptr;
      return;
    }
    sqlite3_busy_timeout(checkpoint_db, options.busy_timeout_ms);
    // A connection learns that the file is in WAL mode at its first read; until then a
    // checkpoint through it is a silent no-op.
    if (sqlite3_exec(checkpoint_db, "SELECT COUNT(*) FROM sqlite_schema", nullptr, nullptr,
                     nullptr) != SQLITE_OK) {
      sqlite3_close(checkpoint_db);
      checkpoint_db = nullptr;
      return;
    }
    checkpointer = std::thread([this] { run_checkpointer(); });
    sqlite3_wal_hook(db, &Impl::on_commit, this);  // replaces the automatic checkpoint
  }

  std::vector<sqlite3_stmt*> statements() const {
    return {insert_track,    upsert_track, select_track, select_tracks,   delete_track, insert_race,
            upsert_race,     select_race,  select_races, delete_race_log, delete_race,  insert_log,
            select_race_pos, select_logs,  read_log,     begin,           commit,       rollback};
  }

  // One journal record into the log table (inside the caller's transaction); false on failure.
  bool insert_record(const JournalRecord& r) {
    StatementUse use(insert_log);
    sqlite3_bind_int64(insert_log, 1, r.pos);
    sqlite3_bind_int64(insert_log, 2, r.seq);
    bind_text(insert_log, 3, r.kind);
    bind_text(insert_log, 4, r.body);
    return sqlite3_step(insert_log) == SQLITE_DONE;
  }

  // Moves the pending records into SQLite in one transaction, then empties the journal files
  // whose records are all there. The caller holds fold_mutex, and journal_mutex iff `held` (then
  // appends wait for the whole fold; otherwise only for the moments the batch is taken and
  // settled). On failure the batch stays pending (and in the journal) for the next fold.
  bool fold(std::unique_lock<std::mutex>* held, std::string* error) {
    std::vector<JournalRecord> batch;
    {
      std::unique_lock<std::mutex> own;
      if (!held) own = std::unique_lock(journal_mutex);
      if (pending.empty()) {
        journal->truncate_folded();
        return true;
      }
      batch.swap(pending);
      journal->switch_if_empty();  // appends meanwhile go to the other file, if it is free
    }
    std::string why;
    bool ok;
    {
      std::lock_guard lock(mutex);
      ok = transaction(&why, [&] {
        for (const JournalRecord& r : batch) {
          if (!insert_record(r)) {
            why = failure("moving log records from the journal into SQLite");
            return false;
          }
        }
        return true;
      });
    }
    std::unique_lock<std::mutex> own;
    if (!held) own = std::unique_lock(journal_mutex);
    if (!ok) {
      fold_error = why;
      set_error(error, why);
      pending.insert(pending.begin(), std::make_move_iterator(batch.begin()),
                     std::make_move_iterator(batch.end()));
      return false;
    }
    fold_error.clear();
    for (const JournalRecord& r : batch) journal->mark_folded(r.file, 1);
    journal->truncate_folded();
    return true;
  }

  void run_folder() {
    std::unique_lock lock(journal_mutex);
    while (!folder_stopping) {
      fold_cv.wait_for(lock, std::chrono::milliseconds(options.journal_fold_interval_ms),
                       [&] { return folder_stopping || pending.size() >= kFoldBatch; });
      if (folder_stopping || pending.empty()) continue;
      lock.unlock();
      {
        std::lock_guard fold_lock(fold_mutex);
        fold(nullptr, nullptr);  // a failure is kept in fold_error and retried
      }
      lock.lock();
    }
  }

  // Folds everything and empties the journal, holding the journal: a clear or delete that
  // follows cannot be undone by old records read back at the next open. Caller holds fold_mutex.
  bool drain(std::unique_lock<std::mutex>& journal_lock, std::string* error) {
    if (!fold(&journal_lock, error)) return false;
    if (!journal->empty()) {
      set_error(error, path + ": cannot empty the log journal (truncate failed)");
      return false;
    }
    return true;
  }

  // Every race's pos and last seq from SQLite (at open).
  bool load_logs(std::string* error) {
    StatementUse use(select_logs);
    int rc;
    while ((rc = sqlite3_step(select_logs)) == SQLITE_ROW) {
      logs[std::string(column_text(select_logs, 0))] =
          LogState{sqlite3_column_int64(select_logs, 1), sqlite3_column_int64(select_logs, 2)};
    }
    if (rc != SQLITE_DONE) {
      set_error(error, failure("reading the races' logs"));
      return false;
    }
    return true;
  }

  // Puts the records read back from the journal at open into SQLite: those that continue their
  // race's log (the others are in SQLite already, or belong to no race), then empties it.
  bool replay(std::vector<JournalRecord>& recovered, std::string* error) {
    if (recovered.empty()) {
      journal->truncate_all();
      return true;
    }
    std::unordered_map<std::int64_t, LogState*> by_pos;
    for (auto& [id, state] : logs) by_pos[state.pos] = &state;
    std::stable_sort(recovered.begin(), recovered.end(),
                     [](const JournalRecord& a, const JournalRecord& b) {
                       return a.pos != b.pos ? a.pos < b.pos : a.seq < b.seq;
                     });
    const bool ok = transaction(error, [&] {
      for (const JournalRecord& r : recovered) {
        const auto it = by_pos.find(r.pos);
        if (it == by_pos.end() || r.seq != it->second->last + 1) continue;
        if (!insert_record(r)) {
          set_error(error, failure("replaying the log journal"));
          return false;
        }
        it->second->last = r.seq;
      }
      return true;
    });
    if (ok) journal->truncate_all();
    return ok;
  }

  std::string failure(std::string_view what) const {
    return path + ": " + std::string(what) + ": " + sqlite3_errmsg(db);
  }

  bool exec(const char* sql, std::string* error) {
    char* message = nullptr;
    if (sqlite3_exec(db, sql, nullptr, nullptr, &message) == SQLITE_OK) return true;
    set_error(error, path + ": " + (message ? message : sqlite3_errmsg(db)));
    sqlite3_free(message);
    return false;
  }

  // The first column of the first row of `sql` (a pragma read).
  bool query_int(const char* sql, std::int64_t* out, std::string* error) {
    sqlite3_stmt* s = nullptr;
    if (sqlite3_prepare_v2(db, sql, -1, &s, nullptr) != SQLITE_OK) {
      set_error(error, failure(sql));
      return false;
    }
    const int rc = sqlite3_step(s);
    if (rc == SQLITE_ROW) *out = sqlite3_column_int64(s, 0);
    sqlite3_finalize(s);
    if (rc != SQLITE_ROW) {
      set_error(error, failure(sql));
      return false;
    }
    return true;
  }

  bool prepare(const char* sql, sqlite3_stmt** out, std::string* error) {
    if (sqlite3_prepare_v3(db, sql, -1, SQLITE_PREPARE_PERSISTENT, out, nullptr) == SQLITE_OK) {
      return true;
    }
    set_error(error, failure("preparing a statement"));
    return false;
  }

  bool prepare_all(std::string* error) {
    return prepare("INSERT INTO tracks(name, format, source, created_ms) VALUES(?1, ?2, ?3, ?4)",
                   &insert_track, error) &&
           prepare(
               "INSERT INTO tracks(name, format, source, created_ms) VALUES(?1, ?2, ?3, ?4) "
               "ON CONFLICT(name) DO UPDATE SET format = excluded.format, "
               "source = excluded.source, created_ms = excluded.created_ms",
               &upsert_track, error) &&
           prepare("SELECT name, format, source, created_ms FROM tracks WHERE name = ?1",
                   &select_track, error) &&
           prepare("SELECT name, format, source, created_ms FROM tracks ORDER BY name",
                   &select_tracks, error) &&
           prepare("DELETE FROM tracks WHERE name = ?1", &delete_track, error) &&
           prepare("INSERT INTO races(id, definition, created_ms) VALUES(?1, ?2, ?3)", &insert_race,
                   error) &&
           prepare(
               "INSERT INTO races(id, definition, created_ms) VALUES(?1, ?2, ?3) "
               "ON CONFLICT(id) DO UPDATE SET definition = excluded.definition, "
               "created_ms = excluded.created_ms",
               &upsert_race, error) &&
           prepare("SELECT id, definition, created_ms FROM races WHERE id = ?1", &select_race,
                   error) &&
           prepare("SELECT id, definition, created_ms FROM races ORDER BY pos", &select_races,
                   error) &&
           prepare("DELETE FROM log WHERE race_pos = (SELECT pos FROM races WHERE id = ?1)",
                   &delete_race_log, error) &&
           prepare("DELETE FROM races WHERE id = ?1", &delete_race, error) &&
           prepare("SELECT pos FROM races WHERE id = ?1", &select_race_pos, error) &&
           prepare(
               "SELECT r.id, r.pos, COALESCE((SELECT MAX(seq) FROM log WHERE race_pos = r.pos), "
               "0) FROM races r",
               &select_logs, error) &&
           prepare("INSERT INTO log(race_pos, seq, kind, body) VALUES(?1, ?2, ?3, ?4)", &insert_log,
                   error) &&
           prepare(
               "SELECT seq, kind, body FROM log WHERE race_pos = (SELECT pos FROM races "
               "WHERE id = ?1) AND seq >= ?2 ORDER BY seq LIMIT ?3",
               &read_log, error) &&
           prepare("BEGIN IMMEDIATE", &begin, error) && prepare("COMMIT", &commit, error) &&
           prepare("ROLLBACK", &rollback, error);
  }

  // Runs a statement that returns no rows; SQLITE_DONE or the error code.
  static int run(sqlite3_stmt* s) {
    StatementUse use(s);
    return sqlite3_step(s);
  }

  // Runs `body` inside BEGIN IMMEDIATE ... COMMIT, rolling back if it returns false.
  template <class F>
  bool transaction(std::string* error, F&& body) {
    if (run(begin) != SQLITE_DONE) {
      set_error(error, failure("beginning a transaction"));
      return false;
    }
    if (!body()) {
      run(rollback);
      return false;
    }
    if (run(commit) != SQLITE_DONE) {
      set_error(error, failure("committing"));
      run(rollback);
      return false;
    }
    return true;
  }

  // Creates or migrates the schema. Checks once before writing anything (so a foreign or newer
  // file is refused untouched) and again inside the write transaction (another process may have
  // created the schema in between).
  bool check_version(std::int64_t* version, std::string* error) {
    std::int64_t app_id = 0, tables = 0;
    if (!query_int("PRAGMA application_id", &app_id, error) ||
        !query_int("PRAGMA user_version", version, error) ||
        !query_int("SELECT COUNT(*) FROM sqlite_schema", &tables, error)) {
      return false;
    }
    if (app_id != 0 && app_id != kApplicationId) {
      set_error(error, path +
                           ": not a RAPID store (an SQLite file of another application, "
                           "application_id " +
                           std::to_string(app_id) + ")");
      return false;
    }
    if (app_id == 0 && (*version != 0 || tables != 0)) {
      set_error(error, path + ": not a RAPID store (an SQLite file with other tables)");
      return false;
    }
    if (*version > kSchemaVersion) {
      set_error(error, path + ": schema version " + std::to_string(*version) +
                           " is newer than this build's (" + std::to_string(kSchemaVersion) +
                           "); refusing to open it: use a newer RAPID");
      return false;
    }
    return true;
  }

  bool migrate(std::string* error) {
    std::int64_t version = 0;
    if (!check_version(&version, error)) return false;
    if (version == kSchemaVersion) return true;
    if (!exec("BEGIN IMMEDIATE", error)) return false;
    bool ok = check_version(&version, error);
    for (std::int64_t v = version; ok && v < kSchemaVersion; ++v) ok = exec(kMigrations[v], error);
    ok = ok && exec(("PRAGMA application_id = " + std::to_string(kApplicationId)).c_str(), error) &&
         exec(("PRAGMA user_version = " + std::to_string(kSchemaVersion)).c_str(), error) &&
         exec("COMMIT", error);
    if (!ok) exec("ROLLBACK", nullptr);
    return ok;
  }

  bool open(std::string* error) {
    const int flags = SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX;
    if (sqlite3_open_v2(path.c_str(), &db, flags, nullptr) != SQLITE_OK) {
      set_error(error, db ? failure("opening") : path + ": opening: out of memory");
      return false;
    }
    sqlite3_extended_result_codes(db, 1);
    sqlite3_busy_timeout(db, options.busy_timeout_ms);
    // The version check is the first read: a file that is not a database fails here.
    std::int64_t version = 0;
    if (!check_version(&version, error)) return false;
    // The journal's lock also keeps a second store off the file from here on.
    std::vector<JournalRecord> recovered;
    journal = Journal::open(std::filesystem::path(path).parent_path().string(), &recovered, error);
    if (!journal) return false;

    sqlite3_stmt* s = nullptr;
    if (sqlite3_prepare_v2(db, "PRAGMA journal_mode = WAL", -1, &s, nullptr) != SQLITE_OK) {
      set_error(error, failure("setting WAL mode"));
      return false;
    }
    const bool wal = sqlite3_step(s) == SQLITE_ROW && column_text(s, 0) == "wal";
    sqlite3_finalize(s);
    if (!wal) {
      set_error(error, failure("setting WAL mode (the file system may not support it)"));
      return false;
    }
    // journal_size_limit: a WAL that a burst grew is truncated back when it restarts.
    if (!exec("PRAGMA synchronous = NORMAL", error) || !exec("PRAGMA foreign_keys = ON", error) ||
        !exec("PRAGMA journal_size_limit = 67108864", error) || !migrate(error) ||
        !prepare_all(error) || !load_logs(error) || !replay(recovered, error)) {
      return false;
    }
    start_checkpointer();
    folder = std::thread([this] { run_folder(); });
    return true;
  }
};

Store::Store(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Store::~Store() = default;

const std::string& Store::path() const {
  return impl_->path;
}

std::unique_ptr<Store> Store::open(const std::string& dir, std::string* error,
                                   const StoreOptions& options) {
  if (const std::string problems = options.validate(); !problems.empty()) {
    set_error(error, "store options: " + problems);
    return nullptr;
  }
  std::error_code ec;
  // A directory the store makes is its owner's only (0700): the logs hold every plan.
  if (std::filesystem::create_directories(dir, ec) && !ec) {
    std::filesystem::permissions(dir, std::filesystem::perms::owner_all,
                                 std::filesystem::perm_options::replace, ec);
  }
  if (ec || !std::filesystem::is_directory(dir, ec)) {
    set_error(error, dir + ": cannot create the store directory" +
                         (ec ? ": " + ec.message() : std::string(": not a directory")));
    return nullptr;
  }
  auto impl = std::make_unique<Impl>();
  impl->path = (std::filesystem::path(dir) / "rapid.db").string();
  impl->options = options;
  if (!impl->open(error)) return nullptr;
  return std::unique_ptr<Store>(new Store(std::move(impl)));
}

// ---------------------------------------------------------------------------------------------
// tracks

bool Store::put_track(const TrackRecord& track, std::string* error, OnConflict on_conflict) {
  std::lock_guard lock(impl_->mutex);
  sqlite3_stmt* s = on_conflict == OnConflict::kReplace ? impl_->upsert_track : impl_->insert_track;
  StatementUse use(s);
  bind_text(s, 1, track.name);
  bind_text(s, 2, track.format);
  bind_text(s, 3, track.source);
  sqlite3_bind_int64(s, 4, track.created_ms);
  const int rc = sqlite3_step(s);
  if (rc == SQLITE_DONE) return true;
  set_error(error, is_unique_violation(rc) ? "track '" + track.name + "' exists"
                                           : impl_->failure("storing track '" + track.name + "'"));
  return false;
}

namespace {
TrackRecord track_row(sqlite3_stmt* s) {
  return {std::string(column_text(s, 0)), std::string(column_text(s, 1)),
          std::string(column_text(s, 2)), sqlite3_column_int64(s, 3)};
}
RaceRecord race_row(sqlite3_stmt* s) {
  return {std::string(column_text(s, 0)), std::string(column_text(s, 1)),
          sqlite3_column_int64(s, 2)};
}
}  // namespace

std::optional<TrackRecord> Store::track(const std::string& name, std::string* error) {
  std::lock_guard lock(impl_->mutex);
  StatementUse use(impl_->select_track);
  bind_text(use.get(), 1, name);
  const int rc = sqlite3_step(use.get());
  if (rc == SQLITE_ROW) return track_row(use.get());
  if (rc != SQLITE_DONE) set_error(error, impl_->failure("reading track '" + name + "'"));
  return std::nullopt;
}

std::vector<TrackRecord> Store::tracks(std::string* error) {
  std::lock_guard lock(impl_->mutex);
  StatementUse use(impl_->select_tracks);
  std::vector<TrackRecord> out;
  int rc;
  while ((rc = sqlite3_step(use.get())) == SQLITE_ROW) out.push_back(track_row(use.get()));
  if (rc != SQLITE_DONE) set_error(error, impl_->failure("listing tracks"));
  return out;
}

bool Store::delete_track(const std::string& name, std::string* error) {
  std::lock_guard lock(impl_->mutex);
  StatementUse use(impl_->delete_track);
  bind_text(use.get(), 1, name);
  if (sqlite3_step(use.get()) != SQLITE_DONE) {
    set_error(error, impl_->failure("deleting track '" + name + "'"));
    return false;
  }
  return sqlite3_changes(impl_->db) > 0;
}

// ---------------------------------------------------------------------------------------------
// races

bool Store::put_race(const RaceRecord& race, std::string* error, OnConflict on_conflict) {
  std::lock_guard journal_lock(impl_->journal_mutex);  // the race's log state changes with it
  std::lock_guard lock(impl_->mutex);
  sqlite3_stmt* s = on_conflict == OnConflict::kReplace ? impl_->upsert_race : impl_->insert_race;
  {
    StatementUse use(s);
    bind_text(s, 1, race.id);
    bind_text(s, 2, race.definition);
    sqlite3_bind_int64(s, 3, race.created_ms);
    const int rc = sqlite3_step(s);
    if (rc != SQLITE_DONE) {
      set_error(error, is_unique_violation(rc) ? "race '" + race.id + "' exists"
                                               : impl_->failure("storing race '" + race.id + "'"));
      return false;
    }
  }
  if (impl_->logs.count(race.id) != 0) return true;  // replaced: same pos, same log
  StatementUse use(impl_->select_race_pos);
  bind_text(impl_->select_race_pos, 1, race.id);
  if (sqlite3_step(impl_->select_race_pos) != SQLITE_ROW) {
    set_error(error, impl_->failure("reading back race '" + race.id + "'"));
    return false;
  }
  impl_->logs[race.id] = Impl::LogState{sqlite3_column_int64(impl_->select_race_pos, 0), 0};
  return true;
}

std::optional<RaceRecord> Store::race(const std::string& id, std::string* error) {
  std::lock_guard lock(impl_->mutex);
  StatementUse use(impl_->select_race);
  bind_text(use.get(), 1, id);
  const int rc = sqlite3_step(use.get());
  if (rc == SQLITE_ROW) return race_row(use.get());
  if (rc != SQLITE_DONE) set_error(error, impl_->failure("reading race '" + id + "'"));
  return std::nullopt;
}

std::vector<RaceRecord> Store::races(std::string* error) {
  std::lock_guard lock(impl_->mutex);
  StatementUse use(impl_->select_races);
  std::vector<RaceRecord> out;
  int rc;
  while ((rc = sqlite3_step(use.get())) == SQLITE_ROW) out.push_back(race_row(use.get()));
  if (rc != SQLITE_DONE) set_error(error, impl_->failure("listing races"));
  return out;
}

bool Store::delete_race(const std::string& id, std::string* error) {
  std::lock_guard fold_lock(impl_->fold_mutex);
  std::unique_lock journal_lock(impl_->journal_mutex);
  // Its records leave the journal first: none may come back at the next open.
  if (!impl_->drain(journal_lock, error)) return false;
  std::lock_guard lock(impl_->mutex);
  bool found = false;
  const bool ok = impl_->transaction(error, [&] {
    for (sqlite3_stmt* s : {impl_->delete_race_log, impl_->delete_race}) {
      StatementUse use(s);
      bind_text(s, 1, id);
      if (sqlite3_step(s) != SQLITE_DONE) {
        set_error(error, impl_->failure("deleting race '" + id + "'"));
        return false;
      }
    }
    found = sqlite3_changes(impl_->db) > 0;  // rows of the last statement: the race itself
    return true;
  });
  if (ok) impl_->logs.erase(id);
  return ok && found;
}

// ---------------------------------------------------------------------------------------------
// logs

std::int64_t Store::append_log(const std::string& race_id, std::string_view kind,
                               std::string_view body, std::string* error) {
  std::lock_guard lock(impl_->journal_mutex);
  const auto it = impl_->logs.find(race_id);
  if (it == impl_->logs.end()) {
    set_error(error, "race '" + race_id + "' does not exist");
    return 0;
  }
  Impl::LogState& log = it->second;
  if (log.last >= impl_->options.max_log_records_per_race) {
    set_error(error, "the log of race '" + race_id + "' is full (" + std::to_string(log.last) +
                         " records, StoreOptions::max_log_records_per_race): clear it");
    return 0;
  }
  if (impl_->pending.size() >= kMaxPending) {
    set_error(error, impl_->path + ": " + std::to_string(impl_->pending.size()) +
                         " log records could not be moved into SQLite: " + impl_->fold_error);
    return 0;
  }
  const std::int64_t seq = log.last + 1;
  const int file = impl_->journal->append(log.pos, seq, kind, body, error);
  if (file < 0) return 0;
  log.last = seq;
  impl_->pending.push_back(JournalRecord{log.pos, seq, std::string(kind), std::string(body), file});
  if (impl_->pending.size() == kFoldBatch) impl_->fold_cv.notify_one();
  return seq;
}

std::int64_t Store::log_size(const std::string& race_id, std::string* /*error*/) {
  std::lock_guard lock(impl_->journal_mutex);
  const auto it = impl_->logs.find(race_id);
  return it == impl_->logs.end() ? 0 : it->second.last;
}

bool Store::read_log(const std::string& race_id, std::int64_t from_seq, std::int64_t limit,
                     const LogVisitor& visit, std::string* error) {
  struct Row {
    std::int64_t seq;
    std::string kind, body;
  };
  {
    // Whatever was appended before this call is in SQLite after this fold.
    std::lock_guard fold_lock(impl_->fold_mutex);
    if (!impl_->fold(nullptr, error)) return false;
  }
  std::vector<Row> rows;
  std::int64_t remaining = limit < 0 ? std::numeric_limits<std::int64_t>::max() : limit;
  std::int64_t next = std::max<std::int64_t>(from_seq, 1);
  while (remaining > 0) {
    const std::int64_t want = std::min(remaining, kReadChunk);
    std::size_t n = 0;
    {
      std::lock_guard lock(impl_->mutex);
      sqlite3_stmt* s = impl_->read_log;
      StatementUse use(s);
      bind_text(s, 1, race_id);
      sqlite3_bind_int64(s, 2, next);
      sqlite3_bind_int64(s, 3, want);
      int rc;
      while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
        if (rows.size() <= n) rows.emplace_back();
        Row& row = rows[n++];  // reuses the strings' buffers chunk after chunk
        row.seq = sqlite3_column_int64(s, 0);
        row.kind.assign(column_text(s, 1));
        row.body.assign(column_text(s, 2));
      }
      if (rc != SQLITE_DONE) {
        set_error(error, impl_->failure("reading the log of race '" + race_id + "'"));
        return false;
      }
    }
    for (std::size_t i = 0; i < n; ++i) {
      if (!visit(rows[i].seq, rows[i].kind, rows[i].body)) return true;
    }
    if (static_cast<std::int64_t>(n) < want) break;
    remaining -= static_cast<std::int64_t>(n);
    next = rows[n - 1].seq + 1;
  }
  return true;
}

bool Store::clear_log(const std::string& race_id, std::string* error) {
  std::lock_guard fold_lock(impl_->fold_mutex);
  std::unique_lock journal_lock(impl_->journal_mutex);
  const auto it = impl_->logs.find(race_id);
  if (it == impl_->logs.end()) return false;
  // Its records leave the journal first: none may come back at the next open.
  if (!impl_->drain(journal_lock, error)) return false;
  std::lock_guard lock(impl_->mutex);
  StatementUse use(impl_->delete_race_log);
  bind_text(use.get(), 1, race_id);
  if (sqlite3_step(use.get()) != SQLITE_DONE) {
    set_error(error, impl_->failure("clearing the log of race '" + race_id + "'"));
    return false;
  }
  it->second.last = 0;
  return true;
}

std::string Store::integrity_check() {
  std::lock_guard lock(impl_->mutex);
  sqlite3_stmt* s = nullptr;
  if (sqlite3_prepare_v2(impl_->db, "PRAGMA integrity_check", -1, &s, nullptr) != SQLITE_OK) {
    return impl_->failure("integrity_check");
  }
  std::string out;
  int rc;
  while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
    if (!out.empty()) out += '\n';
    out += column_text(s, 0);
  }
  sqlite3_finalize(s);
  return rc == SQLITE_DONE ? out : impl_->failure("integrity_check");
}

}  // namespace rapid::store
