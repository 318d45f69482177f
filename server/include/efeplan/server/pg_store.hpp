// The PostgreSQL run store (store.hpp), through libpq: one database shared by
// several efeplan servers, which is also their job queue (TrialLeases).
//
// - Schema: the same numbered migrations as SQLite's (1 runs, trials and the
//   trials' claims; 2 sweeps), each in one transaction, the version in the
//   table efeplan_schema; a transaction-scoped advisory lock makes servers
//   that start together migrate one after the other. A database whose
//   version is newer than the build knows is refused.
// - Names are BYTEA (a run's name may hold any byte, NUL too, as in SQLite);
//   JSON documents are TEXT as the api layer wrote them, so they come back
//   byte for byte.
// - Time stamps and leases use the database's clock (clock_timestamp() in
//   milliseconds), so the servers' clocks need not agree.
// - Connections: a pool, one connection per caller at a time. A statement
//   that fails because the connection broke or the server is restarting
//   (SQLSTATE classes 08 and 57P0x, too many connections), or a transaction
//   that lost a deadlock or a serialisation race, is retried in a new
//   transaction on a new connection with a growing back-off until
//   Options::retry_ms has passed; after that the error is busy() (503).
//   A write whose COMMIT was cut off may have committed: the writes are made
//   so that doing them twice is harmless, or reports what happened (a
//   record whose claim is gone reads as not stored; the trial is there).
// - Lock order: claims before runs in every transaction that touches both,
//   so recording, claiming and cancelling do not deadlock.
// - Claiming, renewing, giving back and recording a claimed trial commit
//   without waiting for the WAL flush (synchronous_commit off for those
//   transactions; the database's other commits are as it is configured).
//   A crash of PostgreSQL can lose the last of them, never corrupt or split
//   one: a lost claim is claimed again, a lost record takes its claim's
//   removal with it, so the trial's claim comes back when its lease passes
//   and the trial is run again from its seed; and a run's summary commits
//   durably, which flushes every record before it. This is the trade the
//   SQLite store makes with synchronous = NORMAL: it saves a disk flush per
//   claim and per trial.
#pragma once

#include <atomic>
#include <chrono>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "efeplan/server/store.hpp"

namespace efeplan::server {

namespace detail {
class PgConnection;
}  // namespace detail

class PgStore final : public Store, public TrialLeases {
 public:
  struct Options {
    // How long a failing statement is retried (reconnecting) before it is
    // reported busy.
    int retry_ms = 15000;
    // Idle connections kept in the pool.
    int max_idle = 8;
  };

  // `conninfo`: a postgresql:// URI or key=value connection string. Connects,
  // migrates; throws StoreError.
  explicit PgStore(std::string conninfo);
  PgStore(std::string conninfo, Options options);
  ~PgStore() override;

  [[nodiscard]] std::string describe() const override;
  TrialLeases* leases() override { return this; }

  void create_run(const NewRun& run) override;
  bool mark_running(const std::string& id) override;
  bool record_trial(const std::string& id, const TrialRecord& trial) override;
  bool finish_run(const std::string& id, const std::string& summary) override;
  bool fail_run(const std::string& id, const std::string& status, const std::string& reason,
                const std::string& message) override;
  bool set_cancelled_summary(const std::string& id, const std::string& summary) override;
  bool delete_run(const std::string& id) override;
  int mark_interrupted(const std::string& message) override;

  [[nodiscard]] std::optional<RunRecord> get_run(const std::string& id) const override;
  using Store::count_runs;
  using Store::list_runs;
  // Newest first, the runs `filter` selects (see Store::list_runs).
  [[nodiscard]] std::vector<RunRecord> list_runs(const RunFilter& filter, int limit,
                                                 int offset) const override;
  [[nodiscard]] int64_t count_runs(const RunFilter& filter) const override;
  [[nodiscard]] std::vector<RunRecord> queued_runs() const override;
  [[nodiscard]] std::map<std::string, int64_t> count_by_status() const override;
  [[nodiscard]] std::vector<TrialRecord> trials(const std::string& id,
                                                const TrialFilter& filter) const override;
  [[nodiscard]] int64_t count_trials(const std::string& id) const override;
  [[nodiscard]] int64_t count_trials(const std::string& id,
                                     const TrialFilter& filter) const override;

  void create_sweep(const std::string& id, const std::string& name, const std::string& spec,
                    const std::vector<std::string>& run_ids) override;
  [[nodiscard]] std::optional<SweepRecord> get_sweep(const std::string& id) const override;
  [[nodiscard]] std::vector<SweepRecord> list_sweeps(int limit, int offset) const override;
  [[nodiscard]] int64_t count_sweeps() const override;
  bool delete_sweep(const std::string& id) override;

  // --- agents ---
  bool create_agent(const AgentRecord& agent, const AgentStepRecord& first,
                    int64_t max_agents) override;
  AgentWrite record_agent_step(const std::string& id, int64_t expected_index,
                               const AgentStepRecord& step, int64_t max_steps) override;
  [[nodiscard]] std::optional<AgentRecord> get_agent(const std::string& id) const override;
  [[nodiscard]] std::vector<AgentRecord> list_agents(int limit, int offset) const override;
  [[nodiscard]] int64_t count_agents() const override;
  bool delete_agent(const std::string& id) override;
  [[nodiscard]] std::optional<AgentStepRecord> agent_step(const std::string& id,
                                                          int64_t index) const override;
  [[nodiscard]] std::vector<AgentStepRecord> agent_steps(const std::string& id, int limit,
                                                         int offset) const override;

  [[nodiscard]] bool ping() const override;
  [[nodiscard]] bool disk_full() const override { return disk_full_.load(); }
  [[nodiscard]] int schema_version() const override;

  // TrialLeases
  std::optional<Claim> claim(const std::string& owner, int lease_ms) override;
  std::vector<std::string> renew(const std::string& owner, int lease_ms) override;
  Recorded record_claimed(const std::string& owner, const std::string& run_id,
                          const TrialRecord& trial) override;
  void release(const std::string& owner, const std::string& run_id, int agent,
               int rep) override;

 private:
  using Connection = detail::PgConnection;
  std::unique_ptr<Connection> acquire() const;
  void give_back(std::unique_ptr<Connection> c) const;
  // kDurable: COMMIT waits for the WAL to be flushed (synchronous_commit as
  // the server has it). kRelaxed: it does not (SET LOCAL synchronous_commit
  // TO OFF), for the queue's own transactions (see below).
  enum class Commit { kDurable, kRelaxed };
  // Runs body(connection) inside BEGIN ... COMMIT with the retry rules above.
  template <typename Body>
  auto transact(Body&& body, Commit commit = Commit::kDurable) const;
  void migrate();

  std::string conninfo_;
  Options options_;
  mutable std::atomic<bool> disk_full_{false};
  mutable std::mutex pool_mutex_;
  mutable std::vector<std::unique_ptr<Connection>> idle_;
};

}  // namespace efeplan::server
