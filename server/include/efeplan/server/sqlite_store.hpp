// The SQLite run store (store.hpp): one file holding every run, for one
// server.
//
// Durability choices (documented in server/README.md):
// - WAL journal: readers never block the writer and a crash (kill -9) never
//   corrupts the file; readers see the last committed transaction.
// - synchronous = NORMAL: with WAL a commit is durable against a crash of
//   this process; only an OS crash or power loss can lose the last few
//   commits (never corrupt). A run can be replayed from its stored config, so
//   that trade buys an fsync per trial.
// - Every write runs in BEGIN IMMEDIATE ... COMMIT: a trial row and the
//   progress counter change together or not at all.
// - Checkpoints (copying the -wal into the file, with its fsyncs) run on a
//   thread of their own (PRAGMA wal_checkpoint(PASSIVE) on its own
//   connection) once the -wal holds Options::checkpoint_pages pages, not in
//   the commit that crosses the mark: a commit writes its pages to the -wal
//   and returns. The -wal stays bounded: it restarts from its beginning at
//   the first write after a complete checkpoint: the thread's checkpoint
//   copies the pages the -wal had when it began, and the next commit copies
//   the few that came meanwhile (and checkpoints itself when it finds 8
//   times the mark: the thread fell behind).
// - busy_timeout so a second process (a test opening the file, the sqlite3
//   shell) waits instead of failing at once.
// - temp_store = MEMORY: SQLite's temporary files (sorts, statement
//   journals) never touch a disk, so only the database, its -wal and its
//   -shm need space, all in the database's folder.
// - A full disk (SQLITE_FULL, or an I/O error with errno ENOSPC / EDQUOT) is
//   a StoreError with disk_full(). A reserve file next to the database
//   (<db>-reserve, Options::reserve_bytes) is given back to the file system
//   at the first full-disk failure so that the small status changes (a run
//   marked failed or done, start-up recovery) still commit; until the
//   reserve can be allocated again, writes that add data (new runs, trials)
//   are refused at once with disk_full(). Reads are never affected.
//
// The class is thread-safe: one writer connection behind a mutex, and a pool
// of reader connections handed to one caller at a time. Every statement is a
// prepared statement with bound parameters; no SQL leaves this class.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "efeplan/server/store.hpp"

struct sqlite3;

namespace efeplan::server {

namespace detail {
class Connection;  // a SQLite connection with its prepared statements
}  // namespace detail

class SqliteStore final : public Store {
 public:
  struct Options {
    int busy_timeout_ms = 5000;
    // Size of <db>-reserve, the space kept back for status changes when the
    // disk fills up; 0: no reserve file.
    std::uintmax_t reserve_bytes = 256 * 1024;
    // -wal pages that wake the checkpoint thread (see above); 0: no thread,
    // SQLite's automatic checkpoint inside the commit (at 1000 pages). 4000
    // pages (16 MB): the commit's catch-up and the first commit after the
    // -wal restarts (each with its fsyncs, a few ms on a virtual disk) come
    // once every ~700 agent steps rather than every ~170.
    int checkpoint_pages = 4000;
  };

  // Opens (creating the file and its folder) and migrates the schema.
  // Throws StoreError; refuses a file whose user_version is newer than this
  // build knows.
  explicit SqliteStore(const std::filesystem::path& path);
  SqliteStore(std::filesystem::path path, Options options);
  ~SqliteStore() override;

  [[nodiscard]] const std::filesystem::path& path() const { return path_; }

  // --- runs ---
  void create_run(const NewRun& run) override;
  // queued -> running; false when the run is gone or not queued.
  bool mark_running(const std::string& id) override;
  // One transaction: the trial's row and completed += 1. False (nothing
  // written) when the run is gone or no longer running.
  bool record_trial(const std::string& id, const TrialRecord& trial) override;
  // running -> done with the summary; false when the run is gone.
  bool finish_run(const std::string& id, const std::string& summary) override;
  // -> failed (or cancelled) with a reason; false when the run is gone.
  bool fail_run(const std::string& id, const std::string& status, const std::string& reason,
                const std::string& message) override;
  // Removes the run and its trials; false when there was none. Commits on a
  // full disk too (secure_delete off, the reserve), and gives the freed
  // pages back to the file system (auto_vacuum = INCREMENTAL), so deleting
  // the run that filled the disk frees its space.
  bool delete_run(const std::string& id) override;
  // Start-up recovery: every run left running -> failed / "interrupted".
  // Returns how many.
  int mark_interrupted(const std::string& message) override;

  [[nodiscard]] std::optional<RunRecord> get_run(const std::string& id) const override;
  using Store::count_runs;
  using Store::list_runs;
  // Newest first, the runs `filter` selects (see Store::list_runs).
  [[nodiscard]] std::vector<RunRecord> list_runs(const RunFilter& filter, int limit,
                                                 int offset) const override;
  [[nodiscard]] int64_t count_runs(const RunFilter& filter) const override;
  // Queued runs, oldest first, with their config (for resuming after a restart).
  [[nodiscard]] std::vector<RunRecord> queued_runs() const override;
  [[nodiscard]] std::map<std::string, int64_t> count_by_status() const override;
  [[nodiscard]] std::vector<TrialRecord> trials(const std::string& id,
                                                const TrialFilter& filter) const override;
  [[nodiscard]] int64_t count_trials(const std::string& id) const override;
  // Trials of the run that `filter`'s agent and rep select (its limit,
  // offset and byte bound aside).
  [[nodiscard]] int64_t count_trials(const std::string& id, const TrialFilter& filter) const override;

  // --- health ---
  // true when a reader can run a query.
  [[nodiscard]] bool ping() const override;
  // true from a full-disk write failure until space is back (the reserve
  // could be allocated again); writes that add data are refused meanwhile.
  [[nodiscard]] bool disk_full() const override { return disk_full_.load(); }
  // "ok" or the problems PRAGMA integrity_check reports.
  [[nodiscard]] std::string integrity_check() const;
  [[nodiscard]] int schema_version() const override;
  [[nodiscard]] std::string journal_mode() const;
  // Checkpoints done by the checkpoint thread, and by commits that found the
  // -wal at 8 times Options::checkpoint_pages.
  [[nodiscard]] int64_t background_checkpoints() const { return checkpoints_.load(); }
  [[nodiscard]] int64_t inline_checkpoints() const { return inline_checkpoints_.load(); }

  bool set_cancelled_summary(const std::string& id, const std::string& summary) override;
  [[nodiscard]] std::string describe() const override { return "sqlite " + path_.string(); }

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

 private:
  class Reader;  // RAII lease of a reader connection
  using Connection = detail::Connection;

  // What a write does to the file's size: kGrowth adds rows (refused while
  // the disk is full), kStatus changes a few fields (allowed to use the
  // reserve).
  enum class Write { kGrowth, kStatus };

  std::unique_ptr<Connection> open_connection(bool writer) const;
  void migrate();
  // auto_vacuum = INCREMENTAL on a file made without it (one VACUUM).
  void enable_incremental_vacuum();
  // Copies the -wal into the file and empties it; best effort (a full disk,
  // a reader in the way). The caller holds the write lock.
  void checkpoint_truncate();
  Reader reader() const;
  // Runs `body` (which opens its own transaction) under the write lock with
  // the full-disk rules above.
  template <typename Body>
  auto write(Write kind, Body&& body);
  // The writer's commit hook (sqlite3_wal_hook): wakes the checkpoint thread.
  static int on_commit(void* self, sqlite3* db, const char* name, int wal_pages);
  void checkpoint_loop();
  void stop_checkpointer();
  // Allocates the reserve file; false when the disk cannot hold it.
  bool take_reserve();
  // Gives the reserve's space back; false when there was none to give.
  bool release_reserve();

  std::filesystem::path path_;
  Options options_;
  std::filesystem::path reserve_path_;
  bool reserve_held_ = false;  // guarded by write_mutex_
  std::atomic<bool> disk_full_{false};
  mutable std::mutex write_mutex_;
  std::unique_ptr<Connection> writer_;
  mutable std::mutex pool_mutex_;
  mutable std::vector<std::unique_ptr<Connection>> readers_;
  // The checkpoint thread and its connection; checkpoint_mutex_ is held by
  // whoever checkpoints (the thread, a commit, checkpoint_truncate).
  std::unique_ptr<Connection> checkpointer_conn_;
  std::thread checkpointer_;
  std::mutex checkpoint_mutex_;
  std::mutex wake_mutex_;
  std::condition_variable wake_cv_;
  bool checkpoint_wanted_ = false;     // guarded by wake_mutex_
  bool checkpoint_stop_ = false;       // guarded by wake_mutex_
  std::atomic<bool> catch_up_{false};  // the thread's last checkpoint was incomplete
  std::atomic<int64_t> checkpoints_{0};
  std::atomic<int64_t> inline_checkpoints_{0};
};

}  // namespace efeplan::server
