// The SQLite run store on its own: migrations, transitions, one transaction
// per trial, concurrent writers, recovery after a crash.
#include "efeplan/server/store.hpp"

#include <gtest/gtest.h>
#include <sqlite3.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

namespace fs = std::filesystem;
using efeplan::server::NewRun;
using efeplan::server::Store;
using efeplan::server::StoreError;
using efeplan::server::TrialFilter;
using efeplan::server::TrialRecord;

namespace {

class TempDir {
 public:
  TempDir() {
    std::string tmpl = (fs::temp_directory_path() / "efeplan-store-XXXXXX").string();
    char* p = mkdtemp(tmpl.data());
    if (p == nullptr) throw std::runtime_error("mkdtemp failed");
    path_ = p;
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  [[nodiscard]] const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

NewRun make_run(const std::string& id, int total = 4) {
  return NewRun{id, "run " + id, R"({"repetitions":2})", "hash-" + id, total};
}

TrialRecord make_trial(int agent, int rep) {
  return TrialRecord{agent, agent == 0 ? "EFE1" : "EFE2", rep, true,
                     "",    R"({"true_states":[[0,1]]})"};
}

// Runs one query on a separate raw connection (as another process would).
std::string raw_query(const fs::path& db, const char* sql) {
  sqlite3* h = nullptr;
  EXPECT_EQ(sqlite3_open_v2(db.c_str(), &h, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  sqlite3_stmt* s = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(h, sql, -1, &s, nullptr), SQLITE_OK);
  std::string out;
  if (sqlite3_step(s) == SQLITE_ROW) {
    const auto* t = sqlite3_column_text(s, 0);
    out = t != nullptr ? reinterpret_cast<const char*>(t) : "";
  }
  sqlite3_finalize(s);
  sqlite3_close(h);
  return out;
}

}  // namespace

TEST(Store, CreatesFolderAndMigrates) {
  TempDir dir;
  const fs::path db = dir.path() / "nested" / "deeper" / "runs.db";
  {
    Store store(db);
    EXPECT_TRUE(fs::exists(db));
    EXPECT_EQ(store.schema_version(), efeplan::server::kSchemaVersion);
    EXPECT_EQ(store.journal_mode(), "wal");
    EXPECT_TRUE(store.ping());
    EXPECT_EQ(store.integrity_check(), "ok");
  }
  // Reopening an up-to-date file is a no-op migration.
  Store again(db);
  EXPECT_EQ(again.schema_version(), efeplan::server::kSchemaVersion);
}

TEST(Store, RefusesNewerSchema) {
  TempDir dir;
  const fs::path db = dir.path() / "runs.db";
  { Store store(db); }
  sqlite3* h = nullptr;
  ASSERT_EQ(sqlite3_open(db.c_str(), &h), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(h, "PRAGMA user_version = 99", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(h);
  EXPECT_THROW(Store{db}, StoreError);
}

TEST(Store, RunLifecycle) {
  TempDir dir;
  Store store(dir.path() / "runs.db");
  store.create_run(make_run("a", 2));
  auto r = store.get_run("a");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, "queued");
  EXPECT_EQ(r->completed, 0);
  EXPECT_EQ(r->total, 2);
  EXPECT_EQ(r->config, R"({"repetitions":2})");
  EXPECT_EQ(r->config_hash, "hash-a");
  EXPECT_FALSE(r->started_ms);
  EXPECT_GT(r->created_ms, 0);

  // A trial cannot be recorded before the run is running.
  EXPECT_FALSE(store.record_trial("a", make_trial(0, 0)));
  EXPECT_TRUE(store.mark_running("a"));
  EXPECT_FALSE(store.mark_running("a"));  // only queued -> running
  EXPECT_TRUE(store.record_trial("a", make_trial(0, 0)));
  EXPECT_TRUE(store.record_trial("a", make_trial(1, 0)));
  // The same trial twice violates the primary key and leaves progress alone.
  EXPECT_THROW(store.record_trial("a", make_trial(1, 0)), StoreError);
  r = store.get_run("a");
  EXPECT_EQ(r->status, "running");
  EXPECT_EQ(r->completed, 2);
  EXPECT_TRUE(r->started_ms);
  EXPECT_EQ(store.count_trials("a"), 2);

  EXPECT_TRUE(store.finish_run("a", R"({"EFE1":{}})"));
  r = store.get_run("a");
  EXPECT_EQ(r->status, "done");
  EXPECT_EQ(r->summary.value_or(""), R"({"EFE1":{}})");
  EXPECT_TRUE(r->finished_ms);
  EXPECT_FALSE(store.fail_run("a", "failed", "x", "y"));  // done stays done

  const auto t = store.trials("a", TrialFilter{});
  ASSERT_EQ(t.size(), 2U);
  EXPECT_EQ(t[0].agent_name, "EFE1");
  EXPECT_EQ(t[1].agent_name, "EFE2");
  EXPECT_EQ(t[0].data, R"({"true_states":[[0,1]]})");
  TrialFilter only;
  only.agent_name = "EFE2";
  EXPECT_EQ(store.trials("a", only).size(), 1U);
  only.rep = 3;
  EXPECT_TRUE(store.trials("a", only).empty());

  EXPECT_TRUE(store.delete_run("a"));
  EXPECT_FALSE(store.delete_run("a"));
  EXPECT_FALSE(store.get_run("a"));
  // The trials went with the run (foreign key, ON DELETE CASCADE).
  EXPECT_EQ(raw_query(store.path(), "SELECT COUNT(*) FROM trials"), "0");
}

TEST(Store, ListsNewestFirstWithPaging) {
  TempDir dir;
  Store store(dir.path() / "runs.db");
  for (int i = 0; i < 5; ++i) store.create_run(make_run("r" + std::to_string(i)));
  EXPECT_EQ(store.count_runs(), 5);
  auto page = store.list_runs(2, 0);
  ASSERT_EQ(page.size(), 2U);
  EXPECT_EQ(page[0].id, "r4");
  EXPECT_EQ(page[1].id, "r3");
  // Listings keep of the config only the agents' names and the repetitions.
  EXPECT_EQ(page[0].config, R"({"agents":[],"repetitions":2})");
  page = store.list_runs(10, 4);
  ASSERT_EQ(page.size(), 1U);
  EXPECT_EQ(page[0].id, "r0");
  const auto queued = store.queued_runs();
  ASSERT_EQ(queued.size(), 5U);
  EXPECT_EQ(queued[0].id, "r0");  // oldest first for resuming
  EXPECT_FALSE(queued[0].config.empty());
  EXPECT_EQ(store.count_by_status().at("queued"), 5);
}

TEST(Store, DuplicateIdIsRejected) {
  TempDir dir;
  Store store(dir.path() / "runs.db");
  store.create_run(make_run("same"));
  EXPECT_THROW(store.create_run(make_run("same")), StoreError);
  EXPECT_EQ(store.count_runs(), 1);
}

TEST(Store, DeletedRunRefusesLateTrials) {
  TempDir dir;
  Store store(dir.path() / "runs.db");
  store.create_run(make_run("gone"));
  ASSERT_TRUE(store.mark_running("gone"));
  ASSERT_TRUE(store.delete_run("gone"));
  EXPECT_FALSE(store.record_trial("gone", make_trial(0, 0)));
  EXPECT_FALSE(store.finish_run("gone", "{}"));
  EXPECT_EQ(raw_query(store.path(), "SELECT COUNT(*) FROM trials"), "0");
}

TEST(Store, InterruptedRunsAreMarkedFailed) {
  TempDir dir;
  const fs::path db = dir.path() / "runs.db";
  {
    Store store(db);
    store.create_run(make_run("r"));
    store.create_run(make_run("q"));
    ASSERT_TRUE(store.mark_running("r"));
    ASSERT_TRUE(store.record_trial("r", make_trial(0, 0)));
  }
  Store store(db);
  EXPECT_EQ(store.mark_interrupted("the server stopped"), 1);
  const auto r = store.get_run("r");
  EXPECT_EQ(r->status, "failed");
  EXPECT_EQ(r->reason.value_or(""), "interrupted");
  EXPECT_EQ(r->completed, 1);
  EXPECT_EQ(store.count_trials("r"), 1);
  EXPECT_EQ(store.get_run("q")->status, "queued");
}

TEST(Store, ConcurrentTrialWritersKeepProgressExact) {
  TempDir dir;
  Store store(dir.path() / "runs.db");
  constexpr int kThreads = 4, kPerThread = 25;
  store.create_run(make_run("c", kThreads * kPerThread));
  ASSERT_TRUE(store.mark_running("c"));
  std::vector<std::thread> threads;
  std::atomic<int> failures{0};
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < kPerThread; ++i) {
        if (!store.record_trial("c", make_trial(t, i))) ++failures;
        if (!store.get_run("c")) ++failures;  // readers alongside the writer
      }
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(failures.load(), 0);
  EXPECT_EQ(store.get_run("c")->completed, kThreads * kPerThread);
  EXPECT_EQ(store.count_trials("c"), kThreads * kPerThread);
}

TEST(Store, StoresArbitraryTextExactly) {
  TempDir dir;
  Store store(dir.path() / "runs.db");
  NewRun run = make_run("t");
  run.name = std::string("quote ' \" and \0 nul", 19) + " and ünïcode; DROP TABLE runs; --";
  store.create_run(run);
  EXPECT_EQ(store.get_run("t")->name, run.name);
  EXPECT_EQ(store.count_runs(), 1);
}

namespace {

// A raw statement on a read-write connection of its own.
void raw_exec(const fs::path& db, const char* sql) {
  sqlite3* h = nullptr;
  ASSERT_EQ(sqlite3_open_v2(db.c_str(), &h, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr),
            SQLITE_OK);
  char* err = nullptr;
  EXPECT_EQ(sqlite3_exec(h, sql, nullptr, nullptr, &err), SQLITE_OK) << (err ? err : "");
  sqlite3_free(err);
  sqlite3_close(h);
}

std::uintmax_t db_bytes(const fs::path& db) {
  std::error_code ec;
  std::uintmax_t n = fs::file_size(db, ec);
  fs::path wal = db;
  wal += "-wal";
  n += fs::exists(wal, ec) ? fs::file_size(wal, ec) : 0;
  return n;
}

// Trials of about 40 KB each (overflow pages, as real trajectories are).
void store_big_run(Store& store, const std::string& id, int trials) {
  store.create_run(make_run(id, trials));
  ASSERT_TRUE(store.mark_running(id));
  for (int i = 0; i < trials; ++i) {
    TrialRecord t = make_trial(0, i);
    t.data = "[" + std::string(40000, '1') + "]";
    ASSERT_TRUE(store.record_trial(id, t));
  }
}

}  // namespace

TEST(Store, DeletingARunGivesItsSpaceBackToTheFileSystem) {
  TempDir dir;
  const fs::path db = dir.path() / "runs.db";
  Store store(db);
  EXPECT_EQ(raw_query(db, "PRAGMA auto_vacuum"), "2");  // incremental
  store_big_run(store, "small", 2);
  const std::uintmax_t with_small = db_bytes(db);
  store_big_run(store, "big", 100);
  const std::uintmax_t with_big = db_bytes(db);
  EXPECT_GT(with_big, with_small + 3'000'000);
  ASSERT_TRUE(store.delete_run("big"));
  const std::uintmax_t after = db_bytes(db);
  std::printf("[store] %ju bytes with a 4 MB run, %ju after deleting it (%ju before it)\n",
              with_big, after, with_small);
  EXPECT_LT(after, with_small + 200'000);
  EXPECT_EQ(raw_query(db, "PRAGMA freelist_count"), "0");
  EXPECT_EQ(store.count_trials("small"), 2);
  EXPECT_EQ(store.integrity_check(), "ok");
}

TEST(Store, AnOlderFileWithoutAutoVacuumIsConvertedOnce) {
  TempDir dir;
  const fs::path db = dir.path() / "runs.db";
  {
    Store store(db);
    store_big_run(store, "kept", 3);
  }
  // As a file made before the store set auto_vacuum: none.
  raw_exec(db, "PRAGMA auto_vacuum = NONE; VACUUM;");
  ASSERT_EQ(raw_query(db, "PRAGMA auto_vacuum"), "0");
  Store store(db);
  EXPECT_EQ(raw_query(db, "PRAGMA auto_vacuum"), "2");
  EXPECT_EQ(store.count_trials("kept"), 3);
  EXPECT_EQ(store.integrity_check(), "ok");
}
