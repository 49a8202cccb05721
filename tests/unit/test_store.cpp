// The SQLite store: round trips, log order and paging, durability across reopen and kill -9,
// concurrent appends, and refusal of files it must not touch.
#include <doctest/doctest.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "rapid/store/store.hpp"

namespace fs = std::filesystem;
using rapid::store::OnConflict;
using rapid::store::RaceRecord;
using rapid::store::Store;
using rapid::store::StoreOptions;
using rapid::store::TrackRecord;

namespace {

// A fresh directory per test, removed at the end.
struct TempDir {
  fs::path path;
  TempDir() {
    std::string pattern = (fs::temp_directory_path() / "rapid_store_XXXXXX").string();
    REQUIRE(mkdtemp(pattern.data()) != nullptr);
    path = pattern;
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  std::string str() const { return path.string(); }
};

std::unique_ptr<Store> open_ok(const std::string& dir, const StoreOptions& options = {}) {
  std::string error;
  auto store = Store::open(dir, &error, options);
  INFO(error);
  REQUIRE(store != nullptr);
  return store;
}

// A body whose content is a function of (race, seq), so a reader can check it is intact.
std::string body_for(int race, std::int64_t seq, std::size_t pad = 64) {
  return "{\"race\":" + std::to_string(race) + ",\"seq\":" + std::to_string(seq) + ",\"pad\":\"" +
         std::string(pad + static_cast<std::size_t>(seq % 17), 'x') + "\"}";
}

struct LogEntry {
  std::int64_t seq;
  std::string kind, body;
};

std::vector<LogEntry> read_all(Store& store, const std::string& id, std::int64_t from = 1,
                               std::int64_t limit = -1) {
  std::vector<LogEntry> out;
  std::string error;
  CHECK(store.read_log(
      id, from, limit,
      [&](std::int64_t seq, std::string_view kind, std::string_view body) {
        out.push_back({seq, std::string(kind), std::string(body)});
        return true;
      },
      &error));
  CHECK(error.empty());
  return out;
}

void set_user_version(const std::string& db_path, int version) {
  sqlite3* db = nullptr;
  REQUIRE(sqlite3_open(db_path.c_str(), &db) == SQLITE_OK);
  const std::string sql = "PRAGMA user_version = " + std::to_string(version);
  CHECK(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, nullptr) == SQLITE_OK);
  sqlite3_close(db);
}

}  // namespace

TEST_CASE("open creates the directory and a sound WAL file") {
  TempDir tmp;
  const std::string dir = (tmp.path / "a" / "b").string();
  auto store = open_ok(dir);
  CHECK(store->path() == (fs::path(dir) / "rapid.db").string());
  CHECK(fs::exists(store->path()));
  CHECK(store->integrity_check() == "ok");
  CHECK(store->tracks().empty());
  CHECK(store->races().empty());
}

TEST_CASE("tracks round trip, in name order; duplicates refused unless replaced") {
  TempDir tmp;
  auto store = open_ok(tmp.str());
  std::string error;
  const std::string csv = "# x_m,y_m,w_tr_right_m,w_tr_left_m\n0,0,1,1\n1,0,1,1\n";
  CHECK(store->put_track({"zeta", "csv", csv, 10}, &error));
  CHECK(store->put_track({"alpha", "json", "{\"centerline\":[]}", 20}, &error));
  CHECK(store->put_track({"empty", "csv", "", 30}, &error));  // empty strings are strings

  CHECK_FALSE(store->put_track({"zeta", "json", "{}", 40}, &error));
  CHECK(error.find("'zeta' exists") != std::string::npos);
  CHECK(store->track("zeta")->source == csv);  // unchanged

  const auto all = store->tracks();
  REQUIRE(all.size() == 3);
  CHECK(all[0].name == "alpha");
  CHECK(all[1].name == "empty");
  CHECK(all[1].source.empty());
  CHECK(all[2].name == "zeta");
  CHECK(all[2].format == "csv");
  CHECK(all[2].source == csv);
  CHECK(all[2].created_ms == 10);

  CHECK(store->put_track({"zeta", "json", "{}", 40}, &error, OnConflict::kReplace));
  const auto zeta = store->track("zeta");
  REQUIRE(zeta);
  CHECK(zeta->format == "json");
  CHECK(zeta->source == "{}");
  CHECK(zeta->created_ms == 40);
  CHECK_FALSE(store->track("nope"));

  CHECK(store->delete_track("alpha"));
  CHECK_FALSE(store->delete_track("alpha"));
  CHECK(store->tracks().size() == 2);
}

TEST_CASE("races round trip in creation order; replace keeps the log and the place") {
  TempDir tmp;
  auto store = open_ok(tmp.str());
  std::string error;
  for (const char* id : {"r-c", "r-a", "r-b"}) {
    CHECK(store->put_race({id, std::string("{\"id\":\"") + id + "\"}", 5}, &error));
  }
  CHECK_FALSE(store->put_race({"r-a", "{}", 6}, &error));
  CHECK(error.find("'r-a' exists") != std::string::npos);

  auto all = store->races();
  REQUIRE(all.size() == 3);
  CHECK(all[0].id == "r-c");
  CHECK(all[1].id == "r-a");
  CHECK(all[2].id == "r-b");
  CHECK(all[1].definition == "{\"id\":\"r-a\"}");
  CHECK(all[1].created_ms == 5);

  CHECK(store->append_log("r-a", "plan", "{}", &error) == 1);
  CHECK(store->put_race({"r-a", "{\"v\":2}", 7}, &error, OnConflict::kReplace));
  all = store->races();
  REQUIRE(all.size() == 3);
  CHECK(all[1].id == "r-a");
  CHECK(all[1].definition == "{\"v\":2}");
  CHECK(store->log_size("r-a") == 1);
  CHECK_FALSE(store->race("missing"));
}

TEST_CASE("log: seqs 1, 2, ... per race, read in order with from and limit") {
  TempDir tmp;
  auto store = open_ok(tmp.str());
  std::string error;
  REQUIRE(store->put_race({"a", "{}", 0}, &error));
  REQUIRE(store->put_race({"b", "{}", 0}, &error));
  // More than one read chunk (256), interleaved between two races.
  constexpr int kRecords = 700;
  for (int k = 1; k <= kRecords; ++k) {
    CHECK(store->append_log("a", "plan", body_for(0, k), &error) == k);
    if (k % 2 == 0) CHECK(store->append_log("b", "state", body_for(1, k / 2), &error) == k / 2);
  }
  CHECK(store->log_size("a") == kRecords);
  CHECK(store->log_size("b") == kRecords / 2);
  CHECK(store->log_size("unknown") == 0);

  const auto a = read_all(*store, "a");
  REQUIRE(a.size() == kRecords);
  for (int k = 1; k <= kRecords; ++k) {
    CHECK(a[k - 1].seq == k);
    CHECK(a[k - 1].kind == "plan");
    CHECK(a[k - 1].body == body_for(0, k));
  }

  const auto page = read_all(*store, "a", 300, 260);  // crosses a chunk boundary
  REQUIRE(page.size() == 260);
  CHECK(page.front().seq == 300);
  CHECK(page.back().seq == 559);
  CHECK(read_all(*store, "a", 690, 100).size() == 11);
  CHECK(read_all(*store, "a", kRecords + 1).empty());
  CHECK(read_all(*store, "a", 1, 0).empty());
  CHECK(read_all(*store, "a", -5, 2).front().seq == 1);
  CHECK(read_all(*store, "unknown").empty());

  // The visitor stops the stream, and may call the store (no lock is held while it runs).
  int seen = 0;
  CHECK(store->read_log("b", 1, -1, [&](std::int64_t seq, std::string_view kind, std::string_view) {
    CHECK(kind == "state");
    CHECK(store->log_size("b") == kRecords / 2);
    ++seen;
    return seq < 10;
  }));
  CHECK(seen == 10);
}

TEST_CASE("log appends are refused for an unknown race and beyond the cap") {
  TempDir tmp;
  StoreOptions options;
  options.max_log_records_per_race = 3;
  auto store = open_ok(tmp.str(), options);
  std::string error;
  CHECK(store->append_log("ghost", "plan", "{}", &error) == 0);
  CHECK(error.find("'ghost' does not exist") != std::string::npos);

  REQUIRE(store->put_race({"r", "{}", 0}, &error));
  for (int k = 1; k <= 3; ++k) CHECK(store->append_log("r", "plan", "{}", &error) == k);
  error.clear();
  CHECK(store->append_log("r", "plan", "{}", &error) == 0);
  CHECK(error.find("is full (3 records") != std::string::npos);
  CHECK(store->log_size("r") == 3);

  CHECK(store->clear_log("r", &error));
  CHECK(store->log_size("r") == 0);
  CHECK(store->append_log("r", "plan", "{\"fresh\":1}", &error) == 1);
  CHECK(read_all(*store, "r").at(0).body == "{\"fresh\":1}");
  CHECK_FALSE(store->clear_log("ghost"));

  StoreOptions bad;
  bad.max_log_records_per_race = 0;
  CHECK(Store::open(tmp.str(), &error, bad) == nullptr);
  CHECK(error.find("max_log_records_per_race") != std::string::npos);
}

TEST_CASE("delete_race removes the race and its log, nothing else") {
  TempDir tmp;
  auto store = open_ok(tmp.str());
  std::string error;
  REQUIRE(store->put_race({"gone", "{}", 0}, &error));
  REQUIRE(store->put_race({"kept", "{}", 0}, &error));
  for (int k = 0; k < 5; ++k) {
    store->append_log("gone", "plan", "{}", &error);
    store->append_log("kept", "plan", "{}", &error);
  }
  CHECK(store->delete_race("gone", &error));
  CHECK_FALSE(store->delete_race("gone", &error));
  CHECK_FALSE(store->race("gone"));
  CHECK(store->log_size("gone") == 0);
  CHECK(store->log_size("kept") == 5);

  // A race re-created under the same id starts with an empty log.
  REQUIRE(store->put_race({"gone", "{}", 0}, &error));
  CHECK(store->log_size("gone") == 0);
  CHECK(store->append_log("gone", "plan", "{}", &error) == 1);
  CHECK(store->integrity_check() == "ok");
}

TEST_CASE("reopening keeps tracks, races and logs") {
  TempDir tmp;
  std::string error;
  {
    auto store = open_ok(tmp.str());
    REQUIRE(store->put_track({"t", "csv", "0,0,1,1\n", 1}, &error));
    REQUIRE(store->put_race({"r1", "{\"a\":1}", 2}, &error));
    REQUIRE(store->put_race({"r2", "{\"a\":2}", 3}, &error));
    for (int k = 1; k <= 50; ++k) REQUIRE(store->append_log("r1", "plan", body_for(1, k), &error));
  }
  {
    auto store = open_ok(tmp.str());
    REQUIRE(store->tracks().size() == 1);
    CHECK(store->track("t")->source == "0,0,1,1\n");
    const auto races = store->races();
    REQUIRE(races.size() == 2);
    CHECK(races[0].id == "r1");
    CHECK(races[1].definition == "{\"a\":2}");
    const auto log = read_all(*store, "r1");
    REQUIRE(log.size() == 50);
    CHECK(log[49].body == body_for(1, 50));
    CHECK(store->append_log("r1", "plan", "{}", &error) == 51);  // seq continues
    CHECK(store->integrity_check() == "ok");
  }
}

TEST_CASE("kill -9 mid-stream: every seq the writer was given survives") {
  TempDir tmp;
  const std::string dir = tmp.str();
  {
    auto store = open_ok(dir);
    std::string error;
    REQUIRE(store->put_race({"r", "{}", 0}, &error));
  }  // closed: the child is the only connection, as a daemon would be

  int fds[2];
  REQUIRE(pipe(fds) == 0);
  const pid_t child = fork();
  REQUIRE(child >= 0);
  if (child == 0) {
    // The writer. No doctest here: leave only through _exit or the signal.
    close(fds[0]);
    auto store = Store::open(dir, nullptr);
    if (!store) _exit(2);
    // Bodies of ~2 KB so WAL checkpoints happen while the stream runs.
    for (std::int64_t k = 1; k <= 1'000'000; ++k) {
      const std::int64_t seq = store->append_log("r", "plan", body_for(7, k, 2000));
      if (seq <= 0) _exit(3);
      if (write(fds[1], &seq, sizeof seq) != static_cast<ssize_t>(sizeof seq)) _exit(4);
    }
    _exit(5);
  }
  close(fds[1]);

  // Let it run past several checkpoints, then kill it without warning.
  std::vector<std::int64_t> reported;
  std::int64_t seq = 0;
  while (reported.size() < 3000 && read(fds[0], &seq, sizeof seq) == sizeof seq) {
    reported.push_back(seq);
  }
  REQUIRE(kill(child, SIGKILL) == 0);
  // Whatever reached the pipe before the kill was returned by append_log: it counts too.
  while (read(fds[0], &seq, sizeof seq) == sizeof seq) reported.push_back(seq);
  close(fds[0]);
  int status = 0;
  REQUIRE(waitpid(child, &status, 0) == child);
  CHECK(WIFSIGNALED(status));
  CHECK(WTERMSIG(status) == SIGKILL);
  REQUIRE(reported.size() >= 3000);

  auto store = open_ok(dir);
  CHECK(store->integrity_check() == "ok");
  const auto log = read_all(*store, "r");
  REQUIRE(log.size() >= reported.size());  // the last append may have committed unreported
  for (std::size_t i = 0; i < reported.size(); ++i) {
    CHECK(reported[i] == static_cast<std::int64_t>(i) + 1);
    CHECK(log[i].seq == reported[i]);
    CHECK(log[i].body == body_for(7, reported[i], 2000));
  }
  CHECK(store->log_size("r") == static_cast<std::int64_t>(log.size()));
  std::string error;
  CHECK(store->append_log("r", "plan", "{}", &error) == static_cast<std::int64_t>(log.size()) + 1);
}

TEST_CASE("concurrent appends from several threads all land") {
  TempDir tmp;
  auto store = open_ok(tmp.str());
  std::string error;
  constexpr int kThreads = 4, kPerThread = 300;
  for (int t = 0; t < kThreads; ++t)
    REQUIRE(store->put_race({"r" + std::to_string(t), "{}", 0}, &error));
  REQUIRE(store->put_race({"shared", "{}", 0}, &error));

  std::atomic<int> failures{0};
  std::vector<std::vector<std::int64_t>> shared_seqs(kThreads);
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      const std::string id = "r" + std::to_string(t);
      for (int k = 1; k <= kPerThread; ++k) {
        if (store->append_log(id, "plan", body_for(t, k)) != k) ++failures;
        const std::int64_t s = store->append_log("shared", "plan", body_for(t, k));
        if (s <= 0) ++failures;
        shared_seqs[t].push_back(s);
        if (k % 50 == 0) read_all(*store, id, 1, 10);  // readers interleave with writers
      }
    });
  }
  for (auto& th : threads) th.join();
  CHECK(failures == 0);

  for (int t = 0; t < kThreads; ++t) {
    const auto log = read_all(*store, "r" + std::to_string(t));
    REQUIRE(log.size() == kPerThread);
    for (int k = 1; k <= kPerThread; ++k) CHECK(log[k - 1].body == body_for(t, k));
  }
  // The shared race: every seq handed out once, 1..n without gaps.
  std::set<std::int64_t> all;
  for (const auto& v : shared_seqs) all.insert(v.begin(), v.end());
  CHECK(all.size() == kThreads * kPerThread);
  CHECK(*all.begin() == 1);
  CHECK(*all.rbegin() == kThreads * kPerThread);
  CHECK(store->log_size("shared") == kThreads * kPerThread);
  CHECK(store->integrity_check() == "ok");
}

TEST_CASE("files the store must not use are refused with a clear error") {
  TempDir tmp;
  std::string error;

  SUBCASE("not an SQLite file") {
    {
      std::ofstream f(tmp.path / "rapid.db", std::ios::binary);
      for (int i = 0; i < 200; ++i) f << "this is not a database, just some text\n";
    }
    CHECK(Store::open(tmp.str(), &error) == nullptr);
    CHECK(error.find("rapid.db") != std::string::npos);
    CHECK(error.find("not a database") != std::string::npos);
  }
  SUBCASE("another application's SQLite file") {
    sqlite3* db = nullptr;
    REQUIRE(sqlite3_open((tmp.path / "rapid.db").c_str(), &db) == SQLITE_OK);
    CHECK(sqlite3_exec(db, "CREATE TABLE users(name TEXT)", nullptr, nullptr, nullptr) ==
          SQLITE_OK);
    sqlite3_close(db);
    CHECK(Store::open(tmp.str(), &error) == nullptr);
    CHECK(error.find("not a RAPID store") != std::string::npos);
  }
  SUBCASE("the directory is a file") {
    { std::ofstream f(tmp.path / "file"); }
    CHECK(Store::open((tmp.path / "file").string(), &error) == nullptr);
    CHECK(error.find("cannot create the store directory") != std::string::npos);
  }
}

TEST_CASE("a newer schema version is refused, the file left as it was") {
  TempDir tmp;
  std::string error;
  {
    auto store = open_ok(tmp.str());
    REQUIRE(store->put_race({"r", "{}", 0}, &error));
  }
  const std::string db = (tmp.path / "rapid.db").string();
  set_user_version(db, rapid::store::kSchemaVersion + 1);
  CHECK(Store::open(tmp.str(), &error) == nullptr);
  CHECK(error.find("schema version 2 is newer") != std::string::npos);

  set_user_version(db, rapid::store::kSchemaVersion);  // the data was not touched
  auto store = open_ok(tmp.str());
  CHECK(store->races().size() == 1);
}

TEST_CASE("many WAL cycles: the checkpointer keeps the WAL bounded and the log whole") {
  TempDir tmp;
  auto store = open_ok(tmp.str());
  std::string error;
  REQUIRE(store->put_race({"big", "{}", 0}, &error));
  // 5000 records of ~4 KB, ~17 KB of WAL each (index and overflow pages): ~85 MB through a WAL
  // that is checkpointed every ~4 MB and restarted by force past ~16 MB (its file then keeps its
  // high-water size, measured 18-33 MB). Without a working checkpointer it would hold all 85 MB:
  // the hook replaces SQLite's own checkpoint.
  constexpr int kRecords = 5000;
  std::atomic<bool> done{false};
  std::thread reader([&] {
    while (!done) read_all(*store, "big", std::max<std::int64_t>(1, store->log_size("big") - 5));
  });
  for (int k = 1; k <= kRecords; ++k) {
    if (store->append_log("big", "plan", body_for(3, k, 4000), &error) != k) {
      FAIL("append " << k << ": " << error);
    }
  }
  done = true;
  reader.join();
  const auto wal_bytes = fs::file_size(store->path() + "-wal");
  INFO("WAL bytes at the end: " << wal_bytes);
  CHECK(wal_bytes < 64u * 1024 * 1024);
  CHECK(store->integrity_check() == "ok");
  store.reset();

  store = open_ok(tmp.str());
  const auto log = read_all(*store, "big");
  REQUIRE(log.size() == kRecords);
  for (int k = 1; k <= kRecords; k += 997) CHECK(log[k - 1].body == body_for(3, k, 4000));
  CHECK(log.back().body == body_for(3, kRecords, 4000));
}

namespace {

// Runs `writer(store)` in a child process on `dir` with a fold interval of an hour (so its
// appends stay in the journal unless the writer reads or clears), then kills it with SIGKILL once
// it has reported ready: what the store must recover from the journal alone.
template <class F>
void crash_after(const std::string& dir, F writer) {
  int fds[2];
  REQUIRE(pipe(fds) == 0);
  const pid_t child = fork();
  REQUIRE(child >= 0);
  if (child == 0) {
    close(fds[0]);
    StoreOptions options;
    options.journal_fold_interval_ms = 3'600'000;
    auto store = Store::open(dir, nullptr, options);
    if (!store) _exit(2);
    if (!writer(*store)) _exit(3);
    const char ready = 'r';
    if (write(fds[1], &ready, 1) != 1) _exit(4);
    pause();
    _exit(5);
  }
  close(fds[1]);
  char ready = 0;
  const bool reported = read(fds[0], &ready, 1) == 1;
  close(fds[0]);
  kill(child, SIGKILL);
  int status = 0;
  REQUIRE(waitpid(child, &status, 0) == child);
  REQUIRE(reported);
  REQUIRE(WIFSIGNALED(status));
}

fs::path journal_file(const TempDir& tmp, int k) {
  return tmp.path / ("rapid.journal." + std::to_string(k));
}

}  // namespace

TEST_CASE("journal: appends not yet in SQLite survive kill -9; a clean close empties it") {
  TempDir tmp;
  std::string error;
  {
    auto store = open_ok(tmp.str());
    REQUIRE(store->put_race({"a", "{}", 0}, &error));
    REQUIRE(store->put_race({"b", "{}", 0}, &error));
    REQUIRE(store->append_log("a", "plan", body_for(1, 1), &error) == 1);
  }
  CHECK(fs::file_size(journal_file(tmp, 0)) == 0);
  CHECK(fs::file_size(journal_file(tmp, 1)) == 0);

  crash_after(tmp.str(), [](Store& s) {
    for (std::int64_t k = 2; k <= 40; ++k) {
      if (s.append_log("a", "plan", body_for(1, k)) != k) return false;
      if (s.append_log("b", "sim_step", body_for(2, k - 1)) != k - 1) return false;
    }
    return true;
  });
  // Nothing was folded: the records are in the journal only.
  CHECK(fs::file_size(journal_file(tmp, 0)) + fs::file_size(journal_file(tmp, 1)) > 78 * 64);

  auto store = open_ok(tmp.str());
  CHECK(store->integrity_check() == "ok");
  const auto a = read_all(*store, "a");
  const auto b = read_all(*store, "b");
  REQUIRE(a.size() == 40);
  REQUIRE(b.size() == 39);
  for (std::int64_t k = 1; k <= 40; ++k) CHECK(a[k - 1].body == body_for(1, k));
  for (std::int64_t k = 1; k <= 39; ++k) {
    CHECK(b[k - 1].kind == "sim_step");
    CHECK(b[k - 1].body == body_for(2, k));
  }
  CHECK(store->append_log("a", "plan", "{}", &error) == 41);
  // Replayed into SQLite at open: the journal starts empty again.
  CHECK(fs::file_size(journal_file(tmp, 0)) + fs::file_size(journal_file(tmp, 1)) < 200);
}

TEST_CASE("journal: a torn or damaged tail is dropped, the records before it kept") {
  TempDir tmp;
  std::string error;
  {
    auto store = open_ok(tmp.str());
    REQUIRE(store->put_race({"r", "{}", 0}, &error));
  }
  crash_after(tmp.str(), [](Store& s) {
    for (std::int64_t k = 1; k <= 10; ++k) {
      if (s.append_log("r", "plan", body_for(5, k)) != k) return false;
    }
    return true;
  });
  const fs::path file = journal_file(tmp, 0);  // the first file is the active one at open
  const auto size = fs::file_size(file);
  REQUIRE(size > 0);
  SUBCASE("a torn last record (the write cut short)") {
    fs::resize_file(file, size - 7);
    auto store = open_ok(tmp.str());
    const auto log = read_all(*store, "r");
    REQUIRE(log.size() == 9);
    CHECK(log.back().body == body_for(5, 9));
    CHECK(store->append_log("r", "plan", body_for(5, 10), &error) == 10);
  }
  SUBCASE("a flipped byte in the last record's body (CRC)") {
    {
      std::fstream f(file, std::ios::in | std::ios::out | std::ios::binary);
      f.seekp(static_cast<std::streamoff>(size - 3));
      f.put('#');
    }
    auto store = open_ok(tmp.str());
    const auto log = read_all(*store, "r");
    REQUIRE(log.size() == 9);
    for (std::int64_t k = 1; k <= 9; ++k) CHECK(log[k - 1].body == body_for(5, k));
  }
  SUBCASE("garbage appended after the last record") {
    {
      std::ofstream f(file, std::ios::app | std::ios::binary);
      f << "RJL1 and then nonsense that is no record at all";
    }
    auto store = open_ok(tmp.str());
    CHECK(read_all(*store, "r").size() == 10);
    CHECK(store->append_log("r", "plan", "{}", &error) == 11);
    store.reset();
    store = open_ok(tmp.str());
    CHECK(read_all(*store, "r").size() == 11);
  }
}

TEST_CASE("journal: a cleared or deleted log does not come back from it after kill -9") {
  TempDir tmp;
  std::string error;
  {
    auto store = open_ok(tmp.str());
    REQUIRE(store->put_race({"c", "{}", 0}, &error));
    REQUIRE(store->put_race({"d", "{}", 0}, &error));
  }
  crash_after(tmp.str(), [](Store& s) {
    for (std::int64_t k = 1; k <= 5; ++k) {
      if (s.append_log("c", "plan", body_for(8, k)) != k) return false;
      if (s.append_log("d", "plan", body_for(9, k)) != k) return false;
    }
    if (!s.clear_log("c") || !s.delete_race("d")) return false;
    // A new race may take d's key (pos); old records of d must not land in its log.
    if (!s.put_race({"e", "{}", 0}, nullptr)) return false;
    return s.append_log("c", "plan", body_for(80, 1)) == 1 &&
           s.append_log("c", "plan", body_for(80, 2)) == 2 &&
           s.append_log("e", "plan", body_for(90, 1)) == 1;
  });
  auto store = open_ok(tmp.str());
  const auto c = read_all(*store, "c");
  REQUIRE(c.size() == 2);
  CHECK(c[0].body == body_for(80, 1));
  CHECK(c[1].body == body_for(80, 2));
  CHECK(store->log_size("d") == 0);
  CHECK_FALSE(store->race("d").has_value());
  const auto e = read_all(*store, "e");
  REQUIRE(e.size() == 1);
  CHECK(e[0].body == body_for(90, 1));
}

TEST_CASE("journal: a read sees every record appended before it, folded or not") {
  TempDir tmp;
  StoreOptions options;
  options.journal_fold_interval_ms = 3'600'000;
  auto store = open_ok(tmp.str(), options);
  std::string error;
  REQUIRE(store->put_race({"r", "{}", 0}, &error));
  for (std::int64_t k = 1; k <= 3000; ++k) {  // past the 1024-record batch, and not
    REQUIRE(store->append_log("r", "plan", body_for(4, k), &error) == k);
    if (k % 1000 == 7) {
      const auto log = read_all(*store, "r", k - 2);
      REQUIRE(log.size() == 3);
      CHECK(log.back().body == body_for(4, k));
    }
  }
  CHECK(store->log_size("r") == 3000);
  CHECK(read_all(*store, "r").size() == 3000);
}

TEST_CASE("a directory the store creates is its owner's only") {
  TempDir tmp;
  const fs::path dir = tmp.path / "new" / "state";
  auto store = open_ok(dir.string());
  CHECK(fs::status(dir).permissions() == fs::perms::owner_all);
  CHECK((fs::status(dir / "rapid.journal.0").permissions() &
         (fs::perms::group_all | fs::perms::others_all)) == fs::perms::none);
}

TEST_CASE("one store per directory: a second open is refused while the first is open") {
  TempDir tmp;
  auto first = open_ok(tmp.str());
  std::string error;
  CHECK(Store::open(tmp.str(), &error) == nullptr);
  CHECK(error.find("in use by another process") != std::string::npos);
  first.reset();
  CHECK(open_ok(tmp.str()) != nullptr);
}
