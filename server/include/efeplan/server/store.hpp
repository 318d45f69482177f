// The run store: one SQLite file holding every Monte Carlo run, its
// normalised config (with the hash that identifies it), its progress, the
// trajectories of each finished trial and the summary.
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
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace efeplan::server {

namespace detail {
class Connection;  // a SQLite connection with its prepared statements
}  // namespace detail

// A database error; busy() is true when the lock could not be taken within
// the busy timeout (the server answers 503 then); disk_full() when the disk
// holding the database has no space left (the server answers 507).
class StoreError : public std::runtime_error {
 public:
  StoreError(const std::string& what, int sqlite_code, int system_errno = 0)
      : std::runtime_error(what), code_(sqlite_code), errno_(system_errno) {}
  [[nodiscard]] int sqlite_code() const { return code_; }
  // The OS error behind an I/O error (0 when there was none).
  [[nodiscard]] int system_errno() const { return errno_; }
  [[nodiscard]] bool busy() const;
  [[nodiscard]] bool disk_full() const;

 private:
  int code_;
  int errno_;
};

inline constexpr int kSchemaVersion = 1;

// Run states as stored and sent (api.md: queued, running, done, failed,
// cancelled).
inline constexpr const char* kQueued = "queued";
inline constexpr const char* kRunning = "running";
inline constexpr const char* kDone = "done";
inline constexpr const char* kFailed = "failed";
inline constexpr const char* kCancelled = "cancelled";

struct NewRun {
  std::string id;
  std::string name;
  std::string config;       // normalised config, JSON text
  std::string config_hash;  // hex SHA-256 of config
  int total = 0;            // trials: agents x repetitions
};

struct RunRecord {
  std::string id;
  std::string name;
  std::string status;
  int completed = 0;
  int total = 0;
  std::string config;
  std::string config_hash;
  std::optional<std::string> summary;  // JSON text, when done
  std::optional<std::string> reason;   // failure reason code (e.g. "interrupted")
  std::optional<std::string> message;  // failure detail
  int64_t created_ms = 0;
  std::optional<int64_t> started_ms;
  std::optional<int64_t> finished_ms;
  int64_t updated_ms = 0;
};

struct TrialRecord {
  int agent = 0;  // index into the run's agents
  std::string agent_name;
  int rep = 0;
  bool ok = true;  // false: the trial stopped early (its message says why)
  std::string message;
  std::string data;  // JSON text of the trajectories
};

struct TrialFilter {
  std::optional<std::string> agent_name;
  std::optional<int> rep;
  int limit = -1;  // -1: all
  int offset = 0;
  // Stops once the trials read hold more than this many bytes of stored
  // JSON (always at least one trial); 0: no bound.
  std::size_t max_bytes = 0;
};

// Which runs a listing selects: those with this status and/or this exact
// name (absent: any).
struct RunFilter {
  std::optional<std::string> status;
  std::optional<std::string> name;
};

class Store {
 public:
  struct Options {
    int busy_timeout_ms = 5000;
    // Size of <db>-reserve, the space kept back for status changes when the
    // disk fills up; 0: no reserve file.
    std::uintmax_t reserve_bytes = 256 * 1024;
  };

  // Opens (creating the file and its folder) and migrates the schema.
  // Throws StoreError; refuses a file whose user_version is newer than this
  // build knows.
  explicit Store(const std::filesystem::path& path);
  Store(std::filesystem::path path, Options options);
  ~Store();
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  [[nodiscard]] const std::filesystem::path& path() const { return path_; }

  // --- runs ---
  void create_run(const NewRun& run);
  // queued -> running; false when the run is gone or not queued.
  bool mark_running(const std::string& id);
  // One transaction: the trial's row and completed += 1. False (nothing
  // written) when the run is gone or no longer running.
  bool record_trial(const std::string& id, const TrialRecord& trial);
  // running -> done with the summary; false when the run is gone.
  bool finish_run(const std::string& id, const std::string& summary);
  // -> failed (or cancelled) with a reason; false when the run is gone.
  bool fail_run(const std::string& id, const std::string& status, const std::string& reason,
                const std::string& message);
  // Removes the run and its trials; false when there was none. Commits on a
  // full disk too (secure_delete off, the reserve), and gives the freed
  // pages back to the file system (auto_vacuum = INCREMENTAL), so deleting
  // the run that filled the disk frees its space.
  bool delete_run(const std::string& id);
  // Start-up recovery: every run left running -> failed / "interrupted".
  // Returns how many.
  int mark_interrupted(const std::string& message);

  [[nodiscard]] std::optional<RunRecord> get_run(const std::string& id) const;
  // Newest first. The records carry no config and summary (use get_run).
  [[nodiscard]] std::vector<RunRecord> list_runs(int limit, int offset) const;
  [[nodiscard]] int64_t count_runs() const;
  // The runs `filter` selects, newest first, and how many there are.
  [[nodiscard]] std::vector<RunRecord> list_runs(const RunFilter& filter, int limit,
                                                 int offset) const;
  [[nodiscard]] int64_t count_runs(const RunFilter& filter) const;
  // Queued runs, oldest first, with their config (for resuming after a restart).
  [[nodiscard]] std::vector<RunRecord> queued_runs() const;
  [[nodiscard]] std::map<std::string, int64_t> count_by_status() const;
  [[nodiscard]] std::vector<TrialRecord> trials(const std::string& id,
                                                const TrialFilter& filter) const;
  [[nodiscard]] int64_t count_trials(const std::string& id) const;
  // Trials of the run that `filter`'s agent and rep select (its limit,
  // offset and byte bound aside).
  [[nodiscard]] int64_t count_trials(const std::string& id, const TrialFilter& filter) const;

  // --- health ---
  // true when a reader can run a query.
  [[nodiscard]] bool ping() const;
  // true from a full-disk write failure until space is back (the reserve
  // could be allocated again); writes that add data are refused meanwhile.
  [[nodiscard]] bool disk_full() const { return disk_full_.load(); }
  // "ok" or the problems PRAGMA integrity_check reports.
  [[nodiscard]] std::string integrity_check() const;
  [[nodiscard]] int schema_version() const;
  [[nodiscard]] std::string journal_mode() const;

  static int64_t now_ms();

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
};

}  // namespace efeplan::server
