// The run stores on their own: migrations, transitions, one transaction per
// trial, concurrent writers, recovery after a crash. The tests of the Store
// interface run against both stores (TEST_P, "sqlite" and "postgresql": a
// real PostgreSQL 15 cluster in a temporary folder, skipped with the reason
// where it cannot start); the claims and leases are PostgreSQL's; the file's
// space and vacuuming are SQLite's.
#include "efeplan/server/store.hpp"
#include "efeplan/api/agents.hpp"
#include "efeplan/server/pg_store.hpp"
#include "efeplan/server/sqlite_store.hpp"

#include <gtest/gtest.h>
#include <sqlite3.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <map>
#include <memory>
#include <set>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

namespace fs = std::filesystem;
#include "../common/pg_cluster.hpp"

using efeplan::server::Claim;
using efeplan::server::NewRun;
using efeplan::server::PgStore;
using efeplan::server::SqliteStore;
using efeplan::server::Store;
using efeplan::server::StoreError;
using efeplan::server::RunFilter;
using efeplan::server::RunRecord;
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

TEST(SqliteStore, CreatesFolderAndMigrates) {
  TempDir dir;
  const fs::path db = dir.path() / "nested" / "deeper" / "runs.db";
  {
    SqliteStore store(db);
    EXPECT_TRUE(fs::exists(db));
    EXPECT_EQ(store.schema_version(), efeplan::server::kSchemaVersion);
    EXPECT_EQ(store.journal_mode(), "wal");
    EXPECT_TRUE(store.ping());
    EXPECT_EQ(store.integrity_check(), "ok");
  }
  // Reopening an up-to-date file is a no-op migration.
  SqliteStore again(db);
  EXPECT_EQ(again.schema_version(), efeplan::server::kSchemaVersion);
}

TEST(SqliteStore, RefusesNewerSchema) {
  TempDir dir;
  const fs::path db = dir.path() / "runs.db";
  { SqliteStore store(db); }
  sqlite3* h = nullptr;
  ASSERT_EQ(sqlite3_open(db.c_str(), &h), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(h, "PRAGMA user_version = 99", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(h);
  EXPECT_THROW(SqliteStore{db}, StoreError);
}

namespace {

// Both stores behind the interface: a SQLite file in a temporary folder, or
// a fresh database on a PostgreSQL cluster of this test process's own.
class StoreTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    if (GetParam() == "postgresql") {
      pg_ = std::make_unique<efeplan::test::PgCluster>();
      if (!pg_->ok()) GTEST_SKIP() << "PostgreSQL cannot start here: " << pg_->why();
      uri_ = pg_->create_database("store_test");
    }
    reopen();
  }
  void reopen() {
    store_.reset();
    if (GetParam() == "postgresql") {
      store_ = std::make_unique<PgStore>(uri_);
    } else {
      store_ = std::make_unique<SqliteStore>(dir_.path() / "runs.db");
    }
  }
  // Rows of `table`, counted on a connection of its own.
  std::string raw_count(const std::string& table) {
    const std::string sql = "SELECT COUNT(*) FROM " + table;
    if (GetParam() == "postgresql") return pg_->exec("store_test", sql);
    return raw_query(dir_.path() / "runs.db", sql.c_str());
  }
  PgStore& pg_store() { return dynamic_cast<PgStore&>(*store_); }

  TempDir dir_;
  std::unique_ptr<efeplan::test::PgCluster> pg_;
  std::string uri_;
  std::unique_ptr<Store> store_;
};

}  // namespace

namespace {
std::string store_name(const ::testing::TestParamInfo<std::string>& p) { return p.param; }
}  // namespace

INSTANTIATE_TEST_SUITE_P(BothStores, StoreTest, ::testing::Values("sqlite", "postgresql"),
                         store_name);

TEST_P(StoreTest, RunLifecycle) {
  Store& store = *store_;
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
  EXPECT_EQ(raw_count("trials"), "0");
}

TEST_P(StoreTest, ListsNewestFirstWithPaging) {
  Store& store = *store_;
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

// GET /v1/runs?status=&name=: the runs the filter selects, newest first,
// paged, and counted alike (the list's total).
TEST_P(StoreTest, ListsRunsByStatusAndName) {
  Store& store = *store_;
  // r0..r5: names "run even" / "run odd"; r1, r3 done, r4 failed, the rest queued.
  for (int i = 0; i < 6; ++i) {
    NewRun run = make_run("r" + std::to_string(i));
    run.name = i % 2 == 0 ? "run even" : "run odd";
    store.create_run(run);
  }
  for (const char* id : {"r1", "r3"}) {
    ASSERT_TRUE(store.mark_running(id));
    ASSERT_TRUE(store.finish_run(id, "{}"));
  }
  ASSERT_TRUE(store.fail_run("r4", "failed", "error", "broken"));

  const auto ids = [](const std::vector<RunRecord>& runs) {
    std::vector<std::string> out;
    for (const RunRecord& r : runs) out.push_back(r.id);
    return out;
  };
  RunFilter done;
  done.status = "done";
  EXPECT_EQ(ids(store.list_runs(done, 10, 0)), (std::vector<std::string>{"r3", "r1"}));
  EXPECT_EQ(store.count_runs(done), 2);
  RunFilter even;
  even.name = "run even";
  EXPECT_EQ(ids(store.list_runs(even, 10, 0)), (std::vector<std::string>{"r4", "r2", "r0"}));
  EXPECT_EQ(ids(store.list_runs(even, 1, 1)), (std::vector<std::string>{"r2"}));
  EXPECT_EQ(store.count_runs(even), 3);
  RunFilter both = even;
  both.status = "queued";
  EXPECT_EQ(ids(store.list_runs(both, 10, 0)), (std::vector<std::string>{"r2", "r0"}));
  EXPECT_EQ(store.count_runs(both), 2);
  both.status = "done";
  EXPECT_TRUE(store.list_runs(both, 10, 0).empty());
  EXPECT_EQ(store.count_runs(both), 0);
  // A name is matched exactly, byte for byte (no pattern, no prefix).
  RunFilter prefix;
  prefix.name = "run";
  EXPECT_EQ(store.count_runs(prefix), 0);
  prefix.name = "run %";
  EXPECT_EQ(store.count_runs(prefix), 0);
  // No filter: every run, as list_runs(limit, offset).
  EXPECT_EQ(store.count_runs(RunFilter{}), 6);
  EXPECT_EQ(ids(store.list_runs(RunFilter{}, 2, 0)), ids(store.list_runs(2, 0)));
}

TEST_P(StoreTest, DuplicateIdIsRejected) {
  Store& store = *store_;
  store.create_run(make_run("same"));
  EXPECT_THROW(store.create_run(make_run("same")), StoreError);
  EXPECT_EQ(store.count_runs(), 1);
}

TEST_P(StoreTest, DeletedRunRefusesLateTrials) {
  Store& store = *store_;
  store.create_run(make_run("gone"));
  ASSERT_TRUE(store.mark_running("gone"));
  ASSERT_TRUE(store.delete_run("gone"));
  EXPECT_FALSE(store.record_trial("gone", make_trial(0, 0)));
  EXPECT_FALSE(store.finish_run("gone", "{}"));
  EXPECT_EQ(raw_count("trials"), "0");
}

TEST_P(StoreTest, InterruptedRunsAreMarkedFailed) {
  {
    Store& first = *store_;
    first.create_run(make_run("r"));
    first.create_run(make_run("q"));
    ASSERT_TRUE(first.mark_running("r"));
    ASSERT_TRUE(first.record_trial("r", make_trial(0, 0)));
  }
  reopen();
  Store& store = *store_;
  EXPECT_EQ(store.mark_interrupted("the server stopped"), 1);
  const auto r = store.get_run("r");
  EXPECT_EQ(r->status, "failed");
  EXPECT_EQ(r->reason.value_or(""), "interrupted");
  EXPECT_EQ(r->completed, 1);
  EXPECT_EQ(store.count_trials("r"), 1);
  EXPECT_EQ(store.get_run("q")->status, "queued");
}

TEST_P(StoreTest, ConcurrentTrialWritersKeepProgressExact) {
  Store& store = *store_;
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

TEST_P(StoreTest, StoresArbitraryTextExactly) {
  Store& store = *store_;
  NewRun run = make_run("t");
  run.name = std::string("quote ' \" and \0 nul", 19) + " and ünïcode; DROP TABLE runs; --";
  store.create_run(run);
  EXPECT_EQ(store.get_run("t")->name, run.name);
  EXPECT_EQ(store.count_runs(), 1);
}

TEST_P(StoreTest, RefusesNewerSchema) {
  EXPECT_EQ(store_->schema_version(), efeplan::server::kSchemaVersion);
  store_.reset();
  if (GetParam() == "postgresql") {
    pg_->exec("store_test", "UPDATE efeplan_schema SET version = 99");
    EXPECT_THROW(PgStore{uri_}, StoreError);
  } else {
    sqlite3* h = nullptr;
    const fs::path db = dir_.path() / "runs.db";
    ASSERT_EQ(sqlite3_open(db.c_str(), &h), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(h, "PRAGMA user_version = 99", nullptr, nullptr, nullptr), SQLITE_OK);
    sqlite3_close(h);
    EXPECT_THROW(SqliteStore{db}, StoreError);
  }
}

TEST_P(StoreTest, ReopeningMigratesNothing) {
  store_->create_run(make_run("kept"));
  reopen();
  EXPECT_EQ(store_->schema_version(), efeplan::server::kSchemaVersion);
  EXPECT_EQ(store_->count_runs(), 1);
  EXPECT_TRUE(store_->ping());
}

TEST_P(StoreTest, CancelledRunKeepsItsTrialsAndSummary) {
  Store& store = *store_;
  store.create_run(make_run("c", 4));
  ASSERT_TRUE(store.mark_running("c"));
  ASSERT_TRUE(store.record_trial("c", make_trial(0, 0)));
  EXPECT_FALSE(store.set_cancelled_summary("c", "{}"));  // not cancelled yet
  ASSERT_TRUE(store.fail_run("c", "cancelled", "cancelled", "by a test"));
  EXPECT_FALSE(store.record_trial("c", make_trial(0, 1)));  // nothing after the cancel
  EXPECT_TRUE(store.set_cancelled_summary("c", R"({"EFE1":{"repetitions":1}})"));
  const auto r = store.get_run("c");
  EXPECT_EQ(r->status, "cancelled");
  EXPECT_EQ(r->completed, 1);
  EXPECT_EQ(r->summary.value_or(""), R"({"EFE1":{"repetitions":1}})");
  EXPECT_EQ(store.count_trials("c"), 1);
  // The listing carries the summary (RunService takes its headline).
  const auto page = store.list_runs(10, 0);
  ASSERT_EQ(page.size(), 1U);
  EXPECT_EQ(page[0].summary.value_or(""), R"({"EFE1":{"repetitions":1}})");
  EXPECT_FALSE(store.fail_run("c", "failed", "x", "y"));  // cancelled stays cancelled
}

TEST_P(StoreTest, ListingReducesTheConfigAlike) {
  NewRun run = make_run("agents");
  run.config = R"({"agents":[{"name":"EFE1","x":1},{"name":"EF\"E2"}],"repetitions":7,"seed":3})";
  store_->create_run(run);
  const auto page = store_->list_runs(1, 0);
  ASSERT_EQ(page.size(), 1U);
  EXPECT_EQ(page[0].config, R"({"agents":["EFE1","EF\"E2"],"repetitions":7})");
}

TEST_P(StoreTest, SweepsAreStoredListedAndDeleted) {
  Store& store = *store_;
  store.create_sweep("s1", "first", R"({"grid":[]})", {"a1", "a2", "a3"});
  store.create_sweep("s2", std::string("n\0ul", 4), "{}", {});
  EXPECT_EQ(store.count_sweeps(), 2);
  const auto s = store.get_sweep("s1");
  ASSERT_TRUE(s);
  EXPECT_EQ(s->name, "first");
  EXPECT_EQ(s->spec, R"({"grid":[]})");
  EXPECT_EQ(s->run_ids, (std::vector<std::string>{"a1", "a2", "a3"}));
  EXPECT_GT(s->created_ms, 0);
  const auto list = store.list_sweeps(10, 0);
  ASSERT_EQ(list.size(), 2U);
  EXPECT_EQ(list[0].id, "s2");  // newest first
  EXPECT_EQ(list[0].name, std::string("n\0ul", 4));
  EXPECT_TRUE(list[0].run_ids.empty());
  EXPECT_THROW(store.create_sweep("s1", "again", "{}", {}), StoreError);
  EXPECT_THROW(store.create_sweep("s3", "bad id", "{}", {"a\"b"}), StoreError);
  EXPECT_TRUE(store.delete_sweep("s1"));
  EXPECT_FALSE(store.delete_sweep("s1"));
  EXPECT_FALSE(store.get_sweep("s1"));
}

// --- PostgreSQL's claims and leases ---

namespace {

// ---------------------------------------------------------------- agents

efeplan::server::AgentRecord make_agent(const std::string& id) {
  efeplan::server::AgentRecord a;
  a.id = id;
  a.name = "robot " + id;
  a.config = R"({"horizon":5})";
  a.index = 0;
  return a;
}

efeplan::server::AgentStepRecord make_step(int64_t index, const std::string& tag = "") {
  efeplan::server::AgentStepRecord s;
  s.index = index;
  s.request_hash = "h" + std::to_string(index) + tag;
  s.response = R"({"index":)" + std::to_string(index) + "}" + tag;
  s.record = R"({"step":)" + std::to_string(index) + "}";
  return s;
}

TEST_P(StoreTest, AgentStepsAreConditionalOnTheIndexAndPruned) {
  using efeplan::server::AgentWrite;
  Store& store = *store_;
  ASSERT_TRUE(store.create_agent(make_agent("a"), make_step(0), 0));
  EXPECT_EQ(store.count_agents(), 1);
  {
    // One time for the agent's creation, its last update and its first
    // step: the store reads the clock once (the PostgreSQL store's
    // clock_timestamp() moves between calls, even within a statement).
    auto fresh = store.get_agent("a");
    ASSERT_TRUE(fresh);
    EXPECT_EQ(fresh->updated_ms, fresh->created_ms);
    EXPECT_EQ(fresh->last.created_ms, fresh->created_ms);
  }
  EXPECT_EQ(store.record_agent_step("a", 0, make_step(1), 3), AgentWrite::kStored);
  // A writer that read index 0 too loses: nothing is written.
  EXPECT_EQ(store.record_agent_step("a", 0, make_step(1, "b"), 3), AgentWrite::kConflict);
  EXPECT_EQ(store.record_agent_step("nobody", 0, make_step(1), 3), AgentWrite::kGone);
  auto a = store.get_agent("a");
  ASSERT_TRUE(a);
  EXPECT_EQ(a->index, 1);
  EXPECT_GE(a->updated_ms, a->created_ms);
  // Its last step, read with it.
  EXPECT_EQ(a->last.index, 1);
  EXPECT_EQ(a->last.request_hash, "h1");
  EXPECT_EQ(a->last.response, make_step(1).response);
  EXPECT_EQ(a->last.record, make_step(1).record);
  EXPECT_EQ(a->last.created_ms, a->updated_ms);
  EXPECT_EQ(a->name, "robot a");
  EXPECT_EQ(a->config, R"({"horizon":5})");
  EXPECT_EQ(store.agent_step("a", 1)->response, R"({"index":1})");
  // Past max_steps = 3 the oldest steps go.
  for (int64_t k = 2; k <= 5; ++k) {
    ASSERT_EQ(store.record_agent_step("a", k - 1, make_step(k), 3), AgentWrite::kStored);
  }
  const auto steps = store.agent_steps("a", 100, 0);
  ASSERT_EQ(steps.size(), 3u);
  EXPECT_EQ(steps[0].index, 3);
  EXPECT_EQ(steps[2].index, 5);
  EXPECT_EQ(store.get_agent("a")->steps_stored, 3);
  EXPECT_FALSE(store.agent_step("a", 2));
  EXPECT_EQ(store.agent_steps("a", 1, 1).at(0).index, 4);
  EXPECT_TRUE(store.delete_agent("a"));
  EXPECT_FALSE(store.delete_agent("a"));
  EXPECT_FALSE(store.get_agent("a"));
  EXPECT_TRUE(store.agent_steps("a", 100, 0).empty());
  EXPECT_EQ(raw_count("agent_steps"), "0");  // none left behind
}

// Past max_steps = 128 the oldest go two at a time (prune_through): the
// stored steps are always the newest 127 or 128, one step in two deletes.
TEST_P(StoreTest, AgentHistoryIsPrunedInBatchesWithinTheLimit) {
  using efeplan::server::AgentWrite;
  Store& store = *store_;
  ASSERT_TRUE(store.create_agent(make_agent("p"), make_step(0), 0));
  std::set<int64_t> counts;
  for (int64_t k = 1; k <= 300; ++k) {
    ASSERT_EQ(store.record_agent_step("p", k - 1, make_step(k), 128), AgentWrite::kStored);
    const auto a = store.get_agent("p");
    ASSERT_TRUE(a);
    ASSERT_EQ(a->index, k);
    ASSERT_LE(a->steps_stored, 128) << k;
    if (k >= 128) {
      ASSERT_GE(a->steps_stored, 127) << k;
      counts.insert(a->steps_stored);
    }
    const auto oldest = store.agent_steps("p", 1, 0);
    ASSERT_EQ(oldest.size(), 1u);
    ASSERT_EQ(oldest[0].index, k - a->steps_stored + 1) << k;  // no gap
  }
  EXPECT_EQ(counts, (std::set<int64_t>{127, 128}));
  EXPECT_EQ(efeplan::server::prune_through(0, 127, 128), -1);
  EXPECT_EQ(efeplan::server::prune_through(0, 128, 128), 1);
  EXPECT_EQ(efeplan::server::prune_through(5, 132, 128), -1);
  EXPECT_EQ(efeplan::server::prune_through(0, 3, 3), 0);
  EXPECT_EQ(efeplan::server::prune_through(0, 20000, 10000), 10155);
  EXPECT_EQ(efeplan::server::prune_through(0, 5, 0), -1);
}

TEST_P(StoreTest, AgentLimitAndListing) {
  Store& store = *store_;
  ASSERT_TRUE(store.create_agent(make_agent("a"), make_step(0), 2));
  ASSERT_TRUE(store.create_agent(make_agent("b"), make_step(0), 2));
  EXPECT_FALSE(store.create_agent(make_agent("c"), make_step(0), 2));
  EXPECT_EQ(store.count_agents(), 2);
  const auto list = store.list_agents(10, 0);
  ASSERT_EQ(list.size(), 2u);
  EXPECT_EQ(list[0].id, "b");  // newest first
  EXPECT_EQ(list[0].steps_stored, 1);
  EXPECT_TRUE(list[0].config.empty());
  EXPECT_EQ(store.list_agents(1, 1).at(0).id, "a");
}

TEST_P(StoreTest, RacingAgentWritersOneWinsPerIndex) {
  using efeplan::server::AgentWrite;
  Store& store = *store_;
  ASSERT_TRUE(store.create_agent(make_agent("r"), make_step(0), 0));
  constexpr int kThreads = 4, kSteps = 10;
  std::atomic<int> wins{0}, conflicts{0};
  for (int k = 1; k <= kSteps; ++k) {
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t) {
      threads.emplace_back([&, t, k] {
        const auto w = store.record_agent_step("r", k - 1, make_step(k, std::to_string(t)), 0);
        if (w == AgentWrite::kStored) ++wins;
        if (w == AgentWrite::kConflict) ++conflicts;
      });
    }
    for (auto& th : threads) th.join();
  }
  EXPECT_EQ(wins.load(), kSteps);
  EXPECT_EQ(conflicts.load(), kSteps * (kThreads - 1));
  EXPECT_EQ(store.get_agent("r")->index, kSteps);
  EXPECT_EQ(store.agent_steps("r", 100, 0).size(), static_cast<std::size_t>(kSteps + 1));
}

class PgClaims : public StoreTest {};

}  // namespace

INSTANTIATE_TEST_SUITE_P(PostgreSQL, PgClaims, ::testing::Values("postgresql"),
                         store_name);

TEST_P(PgClaims, TrialsAreClaimedInOrderOnceEach) {
  PgStore& store = pg_store();
  NewRun run = make_run("r", 4);
  run.agents = 2;
  run.repetitions = 2;
  store.create_run(run);
  store.create_run(make_run("later", 1));
  // Repetition-major within the oldest run: (0,0), (1,0), (0,1), (1,1).
  std::vector<std::pair<int, int>> order;
  for (int i = 0; i < 4; ++i) {
    const auto c = store.claim(i % 2 == 0 ? "A" : "B", 60000);
    ASSERT_TRUE(c);
    EXPECT_EQ(c->run_id, "r");
    EXPECT_EQ(c->total, 4);
    EXPECT_FALSE(c->finalize);
    EXPECT_EQ(c->config, R"({"repetitions":2})");
    order.emplace_back(c->agent, c->rep);
  }
  EXPECT_EQ(order, (std::vector<std::pair<int, int>>{{0, 0}, {1, 0}, {0, 1}, {1, 1}}));
  EXPECT_EQ(store.get_run("r")->status, "running");
  // Every trial of r is held: the next claim is the later run's.
  const auto next = store.claim("A", 60000);
  ASSERT_TRUE(next);
  EXPECT_EQ(next->run_id, "later");
  EXPECT_FALSE(store.claim("A", 60000));
  // A's claims, as renew reports them.
  const auto held = store.renew("A", 60000);
  EXPECT_EQ(std::set<std::string>(held.begin(), held.end()),
            (std::set<std::string>{"r/0/0", "r/0/1", "later/0/0"}));
  // B may not record A's trial; A may.
  TrialRecord t = make_trial(0, 0);
  EXPECT_FALSE(store.record_claimed("B", "r", t).stored);
  const auto rec = store.record_claimed("A", "r", t);
  EXPECT_TRUE(rec.stored);
  EXPECT_EQ(rec.completed, 1);
  EXPECT_EQ(rec.total, 4);
  EXPECT_FALSE(store.record_claimed("A", "r", t).stored);  // its claim is gone
  EXPECT_EQ(store.count_trials("r"), 1);
  EXPECT_EQ(raw_count("claims"), "4");
}

TEST_P(PgClaims, AnExpiredLeaseIsTakenOverAndTheOldOwnerRefused) {
  PgStore& store = pg_store();
  store.create_run(make_run("r", 1));
  ASSERT_TRUE(store.claim("dead", 300));
  EXPECT_FALSE(store.claim("alive", 300));  // leased
  // Bounded wait for the lease to pass on the database's clock.
  std::optional<Claim> taken;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (!taken && std::chrono::steady_clock::now() < deadline) {
    taken = store.claim("alive", 60000);
    if (!taken) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_TRUE(taken);
  EXPECT_EQ(taken->rep, 0);
  EXPECT_TRUE(store.renew("dead", 300).empty());
  EXPECT_FALSE(store.record_claimed("dead", "r", make_trial(0, 0)).stored);
  const auto rec = store.record_claimed("alive", "r", make_trial(0, 0));
  EXPECT_TRUE(rec.stored);
  EXPECT_EQ(rec.completed, rec.total);
  // All stored, no summary: once the run has been quiet for a lease, an idle
  // claimer is told to finish it, and only one claimer at a time.
  std::optional<Claim> fin;
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (!fin && std::chrono::steady_clock::now() < until) {
    fin = store.claim("other", 300);
    if (!fin) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_TRUE(fin);
  EXPECT_TRUE(fin->finalize);
  EXPECT_EQ(fin->run_id, "r");
  EXPECT_FALSE(store.claim("third", 300));  // not again within the lease
  EXPECT_TRUE(store.finish_run("r", "{}"));
  EXPECT_EQ(store.get_run("r")->status, "done");
}

TEST_P(PgClaims, CancellingRemovesTheClaimsOfEveryServer) {
  PgStore& store = pg_store();
  store.create_run(make_run("r", 3));
  ASSERT_TRUE(store.claim("A", 60000));
  ASSERT_TRUE(store.claim("B", 60000));
  ASSERT_TRUE(store.fail_run("r", "cancelled", "cancelled", "test"));
  EXPECT_TRUE(store.renew("A", 60000).empty());  // A's worker learns it at its heartbeat
  EXPECT_TRUE(store.renew("B", 60000).empty());
  EXPECT_FALSE(store.record_claimed("A", "r", make_trial(0, 0)).stored);
  EXPECT_FALSE(store.claim("C", 60000));
  EXPECT_EQ(raw_count("claims"), "0");
}

TEST_P(PgClaims, ConcurrentClaimersStoreEveryTrialExactlyOnce) {
  PgStore& store = pg_store();
  constexpr int kTrials = 120, kServers = 4;
  store.create_run(make_run("many", kTrials));
  std::atomic<int> stored{0};
  std::atomic<int> finals{0};
  std::vector<std::thread> servers;
  for (int s = 0; s < kServers; ++s) {
    servers.emplace_back([&, s] {
      const std::string owner = "server-" + std::to_string(s);
      for (int guard = 0; guard < 10 * kTrials; ++guard) {
        const auto c = store.claim(owner, 60000);
        if (!c) return;
        const auto r = store.record_claimed(owner, c->run_id, make_trial(c->agent, c->rep));
        if (r.stored) ++stored;
        if (r.stored && r.completed == r.total) ++finals;
      }
    });
  }
  for (auto& t : servers) t.join();
  EXPECT_EQ(stored.load(), kTrials);
  EXPECT_EQ(finals.load(), 1);  // exactly one server sees the last trial
  EXPECT_EQ(store.get_run("many")->completed, kTrials);
  EXPECT_EQ(store.count_trials("many"), kTrials);
  EXPECT_EQ(raw_count("claims"), "0");
}

TEST_P(PgClaims, AStatementSurvivesARestartOfPostgreSQL) {
  PgStore& store = pg_store();
  store.create_run(make_run("before"));
  ASSERT_TRUE(store.ping());  // a pooled connection exists
  // Down and up again: the pooled connections are dead; the next statement
  // reconnects (retrying while the server starts).
  ASSERT_TRUE(pg_->restart()) << "PostgreSQL did not come back";
  EXPECT_EQ(store.count_runs(), 1);
  store.create_run(make_run("after"));
  EXPECT_EQ(store.count_runs(), 2);
  // While it is down, a statement gives up after retry_ms as busy (503).
  PgStore::Options quick;
  quick.retry_ms = 300;
  PgStore short_wait(uri_, quick);
  ASSERT_TRUE(pg_->stop());
  try {
    (void)short_wait.count_runs();
    ADD_FAILURE() << "a query answered with the database down";
  } catch (const StoreError& e) {
    EXPECT_TRUE(e.busy()) << e.what();
  }
  EXPECT_FALSE(short_wait.ping());
  ASSERT_TRUE(pg_->start_again());
  EXPECT_EQ(short_wait.count_runs(), 2);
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
void store_big_run(SqliteStore& store, const std::string& id, int trials) {
  store.create_run(make_run(id, trials));
  ASSERT_TRUE(store.mark_running(id));
  for (int i = 0; i < trials; ++i) {
    TrialRecord t = make_trial(0, i);
    t.data = "[" + std::string(40000, '1') + "]";
    ASSERT_TRUE(store.record_trial(id, t));
  }
}

}  // namespace

TEST(SqliteStore, DeletingARunGivesItsSpaceBackToTheFileSystem) {
  TempDir dir;
  const fs::path db = dir.path() / "runs.db";
  SqliteStore store(db);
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

TEST(SqliteStore, AnOlderFileWithoutAutoVacuumIsConvertedOnce) {
  TempDir dir;
  const fs::path db = dir.path() / "runs.db";
  {
    SqliteStore store(db);
    store_big_run(store, "kept", 3);
  }
  // As a file made before the store set auto_vacuum: none.
  raw_exec(db, "PRAGMA auto_vacuum = NONE; VACUUM;");
  ASSERT_EQ(raw_query(db, "PRAGMA auto_vacuum"), "0");
  SqliteStore store(db);
  EXPECT_EQ(raw_query(db, "PRAGMA auto_vacuum"), "2");
  EXPECT_EQ(store.count_trials("kept"), 3);
  EXPECT_EQ(store.integrity_check(), "ok");
}

// Checkpoints run on the store's thread, off the commits' path, and the -wal
// stays bounded: 3,000 steps of ~4 KB (about 15,000 -wal pages without any
// checkpoint) with the mark at 200 pages. Every step is read back whole
// from a second connection and after reopening.
TEST(SqliteStore, CheckpointThreadKeepsTheWalBounded) {
  using efeplan::server::AgentWrite;
  TempDir dir;
  const fs::path db = dir.path() / "agents.db";
  fs::path wal = db;
  wal += "-wal";
  SqliteStore::Options options;
  options.checkpoint_pages = 200;
  const std::string big(3000, 'x');
  std::uintmax_t largest = 0;
  int64_t background = 0;
  {
    SqliteStore store(db, options);
    ASSERT_TRUE(store.create_agent(make_agent("a"), make_step(0), 0));
    for (int64_t k = 1; k <= 3000; ++k) {
      auto step = make_step(k);
      step.record = R"({"step":)" + std::to_string(k) + R"(,"pad":")" + big + "\"}";
      ASSERT_EQ(store.record_agent_step("a", k - 1, step, 0), AgentWrite::kStored);
      std::error_code ec;
      largest = std::max(largest, fs::file_size(wal, ec));
    }
    background = store.background_checkpoints();
    EXPECT_GT(background, 0) << "the thread never checkpointed";
    // At most the commits' own bound (8 times the mark) and one step's pages.
    EXPECT_LE(largest, (8u * 200u + 32u) * (4096u + 24u)) << largest;
    EXPECT_EQ(raw_query(db, "SELECT MAX(step_key) & 4294967295 FROM agent_steps"), "3000");
    EXPECT_EQ(raw_query(db, "SELECT COUNT(*) FROM agent_steps"), "3001");
    EXPECT_EQ(store.integrity_check(), "ok");
  }
  std::printf("largest -wal %ju bytes, %lld background checkpoints\n", largest,
              static_cast<long long>(background));
  SqliteStore again(db, options);
  EXPECT_EQ(again.get_agent("a")->index, 3000);
  EXPECT_EQ(again.agent_step("a", 2999)->record,
            std::string(R"({"step":2999,"pad":")") + big + "\"}");
}

// Without the thread (checkpoint_pages = 0) SQLite checkpoints in the
// commit as before, and the thread's counters stay at zero.
TEST(SqliteStore, CheckpointsInTheCommitWithoutTheThread) {
  TempDir dir;
  const fs::path db = dir.path() / "agents.db";
  SqliteStore::Options options;
  options.checkpoint_pages = 0;
  SqliteStore store(db, options);
  ASSERT_TRUE(store.create_agent(make_agent("a"), make_step(0), 0));
  const std::string big(3000, 'x');
  for (int64_t k = 1; k <= 600; ++k) {
    auto step = make_step(k);
    step.record = big;
    ASSERT_EQ(store.record_agent_step("a", k - 1, step, 0), efeplan::server::AgentWrite::kStored);
  }
  EXPECT_EQ(store.background_checkpoints(), 0);
  EXPECT_EQ(store.inline_checkpoints(), 0);
  fs::path wal = db;
  wal += "-wal";
  EXPECT_LE(fs::file_size(wal), (1000u + 16u) * (4096u + 24u));
}

namespace {

// The history record of the schema-3 agent "old"'s step 1, as JSON text.
const std::string kOldRecord =
    R"({"belief":{"cov":[[1.0,0.0],[0.0,2.0]],"mean":[0.5,-1.25]},"control":[0.25,-0.5],)"
    R"("index":1,"plan":{"controls":[[0.25,-0.5],[0.0,0.0]]}})";

// The schema-3 agent "old" (created at 1000 ms; steps 0 and 1, its last at
// 2000 ms, answers and records as JSON text) read after the migration to 4,
// then stepped once more.
void expect_migrated_agent(Store& store) {
  using efeplan::server::AgentWrite;
  namespace api = efeplan::api;
  EXPECT_EQ(store.schema_version(), 4);
  const auto a = store.get_agent("old");
  ASSERT_TRUE(a);
  EXPECT_EQ(a->index, 1);
  EXPECT_EQ(a->name, "robot");
  EXPECT_EQ(a->config, R"({"horizon":2})");
  EXPECT_EQ(a->steps_stored, 2);
  EXPECT_EQ(a->created_ms, 1000);
  EXPECT_EQ(a->updated_ms, 2000);
  const auto last = store.agent_step("old", 1);
  ASSERT_TRUE(last);
  // The old rows' text as it was, and the state a server continues from.
  EXPECT_EQ(api::agent_stored_text(last->response), R"({"index":1})");
  EXPECT_EQ(api::agent_stored_text(last->record), kOldRecord);
  const efeplan::AgentState state =
      api::agent_state_from_record(api::agent_stored_json(last->record));
  EXPECT_EQ(state.index, 1);
  EXPECT_EQ(state.belief.mean(1), -1.25);
  EXPECT_EQ(state.belief.cov(1, 1), 2.0);
  EXPECT_EQ(state.control(1), -0.5);
  EXPECT_EQ(state.plan.rows(), 2);
  EXPECT_EQ(state.plan(0, 0), 0.25);
  // The next step: a CBOR row after the text ones, the index from it.
  efeplan::server::AgentStepRecord next;
  next.index = 2;
  next.request_hash = "h2";
  next.response = api::agent_stored(api::json{{"index", 2}});
  next.record = api::agent_stored(api::json::parse(kOldRecord));
  EXPECT_EQ(store.record_agent_step("old", 0, next, 0), AgentWrite::kConflict);
  ASSERT_EQ(store.record_agent_step("old", 1, next, 0), AgentWrite::kStored);
  EXPECT_EQ(store.get_agent("old")->index, 2);
  const auto steps = store.agent_steps("old", 10, 0);
  ASSERT_EQ(steps.size(), 3u);
  EXPECT_EQ(steps[2].record, next.record);  // the bytes as written
  EXPECT_NE(steps[2].record[0], '{');       // CBOR: a map header
  EXPECT_LT(steps[2].record.size(), kOldRecord.size());
  EXPECT_EQ(api::agent_stored_text(steps[2].response), R"({"index":2})");
  EXPECT_EQ(api::agent_stored_text(steps[2].record), api::json::parse(kOldRecord).dump());
}

}  // namespace

// A file of schema 3 (agents with idx and state columns, steps' answers and
// records as JSON text) migrates to 4 (expect_migrated_agent).
TEST(SqliteStore, MigratesSchemaThreeAgentsAndReadsTheirJsonRows) {
  TempDir dir;
  const fs::path db = dir.path() / "v3.db";
  { SqliteStore store(db); }
  const std::string v3 =
      "DROP TABLE agent_steps; DROP TABLE agents;"
      "CREATE TABLE agents (seq INTEGER PRIMARY KEY AUTOINCREMENT, id TEXT NOT NULL UNIQUE,"
      " name TEXT NOT NULL, config TEXT NOT NULL, idx INTEGER NOT NULL CHECK (idx >= 0),"
      " state TEXT NOT NULL, created_at INTEGER NOT NULL, updated_at INTEGER NOT NULL);"
      "CREATE TABLE agent_steps (agent_seq INTEGER NOT NULL REFERENCES agents (seq) ON DELETE"
      " CASCADE, idx INTEGER NOT NULL CHECK (idx >= 0), request_hash TEXT NOT NULL,"
      " response TEXT NOT NULL, record TEXT NOT NULL, created_at INTEGER NOT NULL,"
      " PRIMARY KEY (agent_seq, idx));"
      "INSERT INTO agents VALUES (1, 'old', 'robot', '{\"horizon\":2}', 1, '{\"index\":1}', 1000,"
      " 2000);"
      "INSERT INTO agent_steps VALUES (1, 0, 'h0', '{\"index\":0}', '{\"index\":0}', 1000);"
      "INSERT INTO agent_steps VALUES (1, 1, 'h1', '{\"index\":1}', '" +
      kOldRecord +
      "', 2000);"
      "PRAGMA user_version = 3;";
  raw_exec(db, v3.c_str());
  SqliteStore store(db);
  expect_migrated_agent(store);
  EXPECT_EQ(store.integrity_check(), "ok");
}

// The same on PostgreSQL: a schema-3 database (agents.state, the steps'
// answers and records as TEXT) becomes 4, the columns BYTEA.
class PgSchema : public StoreTest {};

INSTANTIATE_TEST_SUITE_P(PostgreSQL, PgSchema, ::testing::Values("postgresql"), store_name);

TEST_P(PgSchema, MigratesSchemaThreeAgentsAndReadsTheirTextRows) {
  store_.reset();
  pg_->exec("store_test",
            "ALTER TABLE agents ADD COLUMN state TEXT NOT NULL DEFAULT '';"
            "ALTER TABLE agent_steps ALTER COLUMN response TYPE TEXT USING "
            "convert_from(response, 'UTF8'), ALTER COLUMN record TYPE TEXT USING "
            "convert_from(record, 'UTF8');"
            "INSERT INTO agents (seq, id, name, config, idx, state, created_at, updated_at) "
            "VALUES (1, 'old', 'robot', '{\"horizon\":2}', 1, '{\"index\":1}', 1000, 2000);"
            "INSERT INTO agent_steps VALUES (1, 0, 'h0', '{\"index\":0}', '{\"index\":0}', 1000);"
            "INSERT INTO agent_steps VALUES (1, 1, 'h1', '{\"index\":1}', '" +
                kOldRecord +
                "', 2000);"
                "UPDATE efeplan_schema SET version = 3;");
  reopen();
  EXPECT_EQ(pg_->exec("store_test",
                      "SELECT data_type FROM information_schema.columns WHERE table_name = "
                      "'agent_steps' AND column_name = 'record'"),
            "bytea");
  expect_migrated_agent(*store_);
}
