// The SQLite run store (see store.hpp for the durability choices).
#include "efeplan/server/sqlite_store.hpp"

#include <cstdio>

#include <fcntl.h>
#include <sqlite3.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <stdexcept>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>

namespace efeplan::server {

bool StoreError::busy() const {
  if (kind_ != Kind::kOther) return kind_ == Kind::kBusy;
  const int primary = code_ & 0xff;
  return primary == SQLITE_BUSY || primary == SQLITE_LOCKED;
}

bool StoreError::disk_full() const {
  if (kind_ != Kind::kOther) return kind_ == Kind::kDiskFull;
  const int primary = code_ & 0xff;
  // SQLite reports a short or ENOSPC write as SQLITE_FULL; growing the -shm
  // file or truncating reports SQLITE_IOERR_* with the errno kept aside.
  return primary == SQLITE_FULL ||
         (primary == SQLITE_IOERR && (errno_ == ENOSPC || errno_ == EDQUOT));
}

namespace {

// Schema migrations, applied in order inside one transaction each; entry i
// takes user_version i to i + 1. Never edit an entry once released: add one.
struct Migration {
  const char* const* statements;
  std::size_t count;
};

constexpr const char* kMigration1[] = {
    // One row per run. seq orders runs (newest first) and is never reused;
    // id is the public identifier. Times are milliseconds since the epoch.
    "CREATE TABLE runs ("
    "  seq INTEGER PRIMARY KEY AUTOINCREMENT,"
    "  id TEXT NOT NULL UNIQUE,"
    "  name TEXT NOT NULL,"
    "  status TEXT NOT NULL CHECK (status IN "
    "    ('queued', 'running', 'done', 'failed', 'cancelled')),"
    "  config TEXT NOT NULL,"
    "  config_hash TEXT NOT NULL,"
    "  total INTEGER NOT NULL CHECK (total >= 0),"
    "  completed INTEGER NOT NULL DEFAULT 0 CHECK (completed >= 0),"
    "  summary TEXT,"
    "  reason TEXT,"
    "  message TEXT,"
    "  created_at INTEGER NOT NULL,"
    "  started_at INTEGER,"
    "  finished_at INTEGER,"
    "  updated_at INTEGER NOT NULL)",
    "CREATE INDEX runs_by_status ON runs (status)",
    "CREATE INDEX runs_by_config_hash ON runs (config_hash)",
    // One row per finished trial (agent x repetition), written together with
    // the run's progress counter.
    "CREATE TABLE trials ("
    "  run_seq INTEGER NOT NULL REFERENCES runs (seq) ON DELETE CASCADE,"
    "  agent INTEGER NOT NULL CHECK (agent >= 0),"
    "  agent_name TEXT NOT NULL,"
    "  rep INTEGER NOT NULL CHECK (rep >= 0),"
    "  ok INTEGER NOT NULL,"
    "  message TEXT NOT NULL,"
    "  data TEXT NOT NULL,"
    "  created_at INTEGER NOT NULL,"
    "  PRIMARY KEY (run_seq, agent, rep))",
};

constexpr const char* kMigration2[] = {
    // Sweeps (api.md "Sweeps"): the request as given, and its points' run
    // ids in point order (a JSON array), which the runs table holds.
    "CREATE TABLE sweeps ("
    "  seq INTEGER PRIMARY KEY AUTOINCREMENT,"
    "  id TEXT NOT NULL UNIQUE,"
    "  name TEXT NOT NULL,"
    "  spec TEXT NOT NULL,"
    "  run_ids TEXT NOT NULL,"
    "  created_at INTEGER NOT NULL)",
};

constexpr const char* kMigration3[] = {
    // Agents (api.md "Agents"): the normalised config, and the state every
    // acknowledged step replaces (idx: the index of its last step).
    "CREATE TABLE agents ("
    "  seq INTEGER PRIMARY KEY AUTOINCREMENT,"
    "  id TEXT NOT NULL UNIQUE,"
    "  name TEXT NOT NULL,"
    "  config TEXT NOT NULL,"
    "  idx INTEGER NOT NULL CHECK (idx >= 0),"
    "  state TEXT NOT NULL,"
    "  created_at INTEGER NOT NULL,"
    "  updated_at INTEGER NOT NULL)",
    // Its acknowledged steps (0: the creation): the request's hash, the
    // response text (a retry of the same request answers it again) and the
    // history record; the oldest are pruned past --max-agent-steps.
    "CREATE TABLE agent_steps ("
    "  agent_seq INTEGER NOT NULL REFERENCES agents (seq) ON DELETE CASCADE,"
    "  idx INTEGER NOT NULL CHECK (idx >= 0),"
    "  request_hash TEXT NOT NULL,"
    "  response TEXT NOT NULL,"
    "  record TEXT NOT NULL,"
    "  created_at INTEGER NOT NULL,"
    "  PRIMARY KEY (agent_seq, idx))",
};

constexpr const char* kMigration4[] = {
    // A step writes one row: its step row. The agent's index is its last
    // step's, its state is in that step's record
    // (api::agent_state_from_record) and its update time is that step's;
    // the agents row is written once.
    "ALTER TABLE agents DROP COLUMN state",
    "ALTER TABLE agents DROP COLUMN idx",
    "ALTER TABLE agents DROP COLUMN updated_at",
    // The steps keyed by the table's own rowid, (agent seq << 32) + idx
    // (EFEPLAN_STEP_KEY), instead of a (agent_seq, idx) primary key, which
    // SQLite keeps as a second b-tree that every step wrote too. An agent's
    // steps are one key range (EFEPLAN_STEPS_OF), removed with the agent
    // (delete_agent). response and record: CBOR BLOBs (api::agent_stored);
    // older rows' JSON text is kept and read as it is.
    "CREATE TABLE agent_steps_by_key ("
    "  step_key INTEGER PRIMARY KEY,"
    "  request_hash TEXT NOT NULL,"
    "  response BLOB NOT NULL,"
    "  record BLOB NOT NULL,"
    "  created_at INTEGER NOT NULL)",
    ("INSERT INTO agent_steps_by_key SELECT (agent_seq << 32) + idx, request_hash, response, "
     "record, created_at FROM agent_steps"),
    "DROP TABLE agent_steps",
    "ALTER TABLE agent_steps_by_key RENAME TO agent_steps",
};

constexpr Migration kMigrations[] = {
    {kMigration1, std::size(kMigration1)},
    {kMigration2, std::size(kMigration2)},
    {kMigration3, std::size(kMigration3)},
    {kMigration4, std::size(kMigration4)},
};
static_assert(std::size(kMigrations) == kSchemaVersion);

[[noreturn]] void fail(sqlite3* db, int rc, std::string_view what) {
  std::string msg(what);
  msg += ": ";
  msg += db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
  const int code = db != nullptr ? sqlite3_extended_errcode(db) : rc;
  const int os_errno = db != nullptr ? sqlite3_system_errno(db) : 0;
  if ((code & 0xff) == SQLITE_FULL || os_errno == ENOSPC || os_errno == EDQUOT) {
    msg += " (the disk holding the database is full)";
  }
  throw StoreError(msg, code, os_errno);
}

// Space the file system still offers an unprivileged writer in `folder`;
// nullopt when it cannot tell.
std::optional<std::uintmax_t> available_bytes(const std::filesystem::path& folder) {
  struct statvfs st {};
  if (::statvfs(folder.c_str(), &st) != 0) return std::nullopt;
  return static_cast<std::uintmax_t>(st.f_bavail) * static_cast<std::uintmax_t>(st.f_frsize);
}

}  // namespace

namespace detail {

// A connection with its cache of prepared statements.
class Connection {
 public:
  explicit Connection(sqlite3* db) : db_(db) {}
  ~Connection() {
    for (auto& [sql, stmt] : cache_) sqlite3_finalize(stmt);
    sqlite3_close_v2(db_);
  }
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  [[nodiscard]] sqlite3* db() const { return db_; }

  // A prepared statement, reset and unbound on destruction so the cached
  // statement is ready for the next use.
  class Stmt {
   public:
    Stmt(sqlite3* db, sqlite3_stmt* s) : db_(db), s_(s) {}
    ~Stmt() {
      sqlite3_reset(s_);
      sqlite3_clear_bindings(s_);
    }
    Stmt(const Stmt&) = delete;
    Stmt& operator=(const Stmt&) = delete;

    Stmt& bind(int i, std::string_view v) {
      check(sqlite3_bind_text(s_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT));
      return *this;
    }
    Stmt& bind_blob(int i, std::string_view v) {
      check(sqlite3_bind_blob(s_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT));
      return *this;
    }
    Stmt& bind(int i, int64_t v) {
      check(sqlite3_bind_int64(s_, i, v));
      return *this;
    }
    Stmt& bind(int i, int v) { return bind(i, static_cast<int64_t>(v)); }
    Stmt& bind_null(int i) {
      check(sqlite3_bind_null(s_, i));
      return *this;
    }
    // true while there is a row.
    bool step() {
      const int rc = sqlite3_step(s_);
      if (rc == SQLITE_ROW) return true;
      if (rc == SQLITE_DONE) return false;
      fail(db_, rc, "sqlite3_step");
    }
    void run() {
      while (step()) {
      }
    }
    [[nodiscard]] int64_t i64(int col) const { return sqlite3_column_int64(s_, col); }
    [[nodiscard]] int i32(int col) const { return sqlite3_column_int(s_, col); }
    [[nodiscard]] bool is_null(int col) const {
      return sqlite3_column_type(s_, col) == SQLITE_NULL;
    }
    [[nodiscard]] std::string text(int col) const {
      const auto* p = sqlite3_column_text(s_, col);
      const int n = sqlite3_column_bytes(s_, col);
      return p != nullptr ? std::string(reinterpret_cast<const char*>(p), static_cast<size_t>(n))
                          : std::string();
    }
    [[nodiscard]] std::string blob(int col) const {
      const auto* p = sqlite3_column_blob(s_, col);
      const int n = sqlite3_column_bytes(s_, col);
      return p != nullptr ? std::string(static_cast<const char*>(p), static_cast<size_t>(n))
                          : std::string();
    }
    [[nodiscard]] std::optional<std::string> opt_text(int col) const {
      if (is_null(col)) return std::nullopt;
      return text(col);
    }
    [[nodiscard]] std::optional<int64_t> opt_i64(int col) const {
      if (is_null(col)) return std::nullopt;
      return i64(col);
    }

   private:
    void check(int rc) const {
      if (rc != SQLITE_OK) fail(db_, rc, "sqlite3_bind");
    }
    sqlite3* db_;
    sqlite3_stmt* s_;
  };

  Stmt prepare(const char* sql) {
    auto it = cache_.find(sql);
    if (it == cache_.end()) {
      sqlite3_stmt* s = nullptr;
      const int rc = sqlite3_prepare_v3(db_, sql, -1, SQLITE_PREPARE_PERSISTENT, &s, nullptr);
      if (rc != SQLITE_OK) fail(db_, rc, "sqlite3_prepare");
      it = cache_.emplace(sql, s).first;
    }
    return {db_, it->second};
  }

  // A statement without parameters, run to completion.
  void exec(const char* sql) { prepare(sql).run(); }

  [[nodiscard]] int changes() const { return sqlite3_changes(db_); }

 private:
  sqlite3* db_;
  // Keyed by the SQL text's address: every statement is a string literal.
  std::unordered_map<const char*, sqlite3_stmt*> cache_;
};

}  // namespace detail

using detail::Connection;
using Stmt = Connection::Stmt;

namespace {

// BEGIN IMMEDIATE ... COMMIT, rolled back unless committed.
class Transaction {
 public:
  explicit Transaction(Connection& c) : c_(c) { c_.exec("BEGIN IMMEDIATE"); }
  ~Transaction() {
    if (!done_) {
      try {
        c_.exec("ROLLBACK");
      } catch (const StoreError&) {  // nothing more can be done; SQLite rolls back on close
      }
    }
  }
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  void commit() {
    c_.exec("COMMIT");
    done_ = true;
  }

 private:
  Connection& c_;
  bool done_ = false;
};

}  // namespace

class SqliteStore::Reader {
 public:
  Reader(const SqliteStore& store, std::unique_ptr<Connection> c) : store_(store), c_(std::move(c)) {}
  ~Reader() {
    if (c_) {
      std::lock_guard lock(store_.pool_mutex_);
      store_.readers_.push_back(std::move(c_));
    }
  }
  Reader(Reader&&) = default;
  Reader(const Reader&) = delete;
  Reader& operator=(const Reader&) = delete;
  Reader& operator=(Reader&&) = delete;
  Connection* operator->() const { return c_.get(); }

 private:
  const SqliteStore& store_;
  std::unique_ptr<Connection> c_;
};

SqliteStore::SqliteStore(const std::filesystem::path& path) : SqliteStore(path, Options{}) {}

SqliteStore::SqliteStore(std::filesystem::path path, Options options)
    : path_(std::move(path)), options_(options) {
  if (path_.has_parent_path()) {
    std::error_code ec;
    std::filesystem::create_directories(path_.parent_path(), ec);
    if (ec) {
      throw StoreError(
          "cannot create the database folder " + path_.parent_path().string() + ": " + ec.message(),
          SQLITE_CANTOPEN);
    }
  }
  writer_ = open_connection(true);
  if (options_.reserve_bytes > 0) {
    reserve_path_ = path_;
    reserve_path_ += "-reserve";
    // A disk already full at start-up: status changes may still commit,
    // data waits for space (see write()).
    disk_full_ = !take_reserve();
  }
  migrate();
  enable_incremental_vacuum();
  if (options_.checkpoint_pages > 0) {
    // The commit only writes its pages to the -wal; copying them into the
    // file (and the fsyncs that go with it) is the checkpoint thread's job.
    checkpointer_conn_ = open_connection(false);
    sqlite3_wal_hook(writer_->db(), &SqliteStore::on_commit, this);
    checkpointer_ = std::thread([this] { checkpoint_loop(); });
  }
}

namespace {
// The checkpoint thread's passes at most, and the -wal pages a commit's
// catch-up may be left with (see checkpoint_loop).
constexpr int kCheckpointPasses = 6;
constexpr int kCatchUpPages = 48;
}  // namespace

int SqliteStore::on_commit(void* self, sqlite3* db, const char* /*name*/, int wal_pages) {
  auto* store = static_cast<SqliteStore*>(self);
  const int mark = store->options_.checkpoint_pages;
  // The thread's checkpoint copies the pages the -wal had when it began;
  // commits go on meanwhile, and the -wal restarts from its beginning only
  // after a checkpoint that left nothing behind. So the first commit after
  // each of the thread's checkpoints copies the few pages added meanwhile
  // itself, with no other writer in the way. The same when the thread fell
  // behind (commits faster than it copies, a machine too busy to schedule
  // it), as SQLite's automatic checkpoint would: then after the thread's
  // pass in progress, if any; a catch-up is not worth waiting for.
  const bool behind = wal_pages >= 8 * mark;
  if (store->catch_up_.load() || behind) {
    std::unique_lock lock(store->checkpoint_mutex_, std::defer_lock);
    if (behind) {
      lock.lock();
    } else {
      (void)lock.try_lock();
    }
    if (lock.owns_lock()) {
      store->catch_up_ = false;
      if (sqlite3_wal_checkpoint_v2(db, nullptr, SQLITE_CHECKPOINT_PASSIVE, nullptr, nullptr) ==
          SQLITE_OK) {
        ++store->inline_checkpoints_;
      }
      return SQLITE_OK;  // a failed checkpoint leaves the commit committed
    }
  }
  if (wal_pages >= mark) {
    {
      std::lock_guard lock(store->wake_mutex_);
      store->checkpoint_wanted_ = true;
    }
    store->wake_cv_.notify_one();
  }
  return SQLITE_OK;
}

void SqliteStore::checkpoint_loop() {
  std::unique_lock lock(wake_mutex_);
  for (;;) {
    wake_cv_.wait(lock, [this] { return checkpoint_wanted_ || checkpoint_stop_; });
    if (checkpoint_stop_) return;
    lock.unlock();
    // PASSIVE: copies what no reader still needs, never waits for a lock;
    // busy (another process checkpointing) or a full disk leave the pages in
    // the -wal, where they are as durable, for the next attempt. Each pass
    // copies the pages the -wal had when it began; passes go on while the
    // previous one saw many pages arrive, so that the commit's catch-up
    // (on_commit) has only a few left to copy.
    int last_log = -1;
    bool copied_some = false;
    for (int pass = 0; pass < kCheckpointPasses; ++pass) {
      int log = 0;
      int copied = 0;
      std::lock_guard ck(checkpoint_mutex_);
      if (sqlite3_wal_checkpoint_v2(checkpointer_conn_->db(), nullptr, SQLITE_CHECKPOINT_PASSIVE,
                                    &log, &copied) != SQLITE_OK) {
        break;
      }
      ++checkpoints_;
      copied_some = true;
      if (last_log >= 0 && log - last_log <= kCatchUpPages) break;
      last_log = log;
    }
    lock.lock();
    // The commits made meanwhile asked again: the next commit's catch-up
    // (on_commit) takes their pages. After a failed pass (a full disk,
    // another process checkpointing) the next commit past the mark asks
    // the thread again instead.
    checkpoint_wanted_ = false;
    if (copied_some) catch_up_ = true;
  }
}

void SqliteStore::stop_checkpointer() {
  if (!checkpointer_.joinable()) return;
  {
    std::lock_guard lock(wake_mutex_);
    checkpoint_stop_ = true;
  }
  wake_cv_.notify_one();
  checkpointer_.join();
  {
    std::lock_guard lock(write_mutex_);
    sqlite3_wal_hook(writer_->db(), nullptr, nullptr);
  }
  checkpointer_conn_.reset();
}

void SqliteStore::enable_incremental_vacuum() {
  std::lock_guard lock(write_mutex_);
  {
    auto s = writer_->prepare("PRAGMA auto_vacuum");
    if (s.step() && s.i32(0) == 2) return;  // INCREMENTAL already
  }
  // Freed pages go back to the file system (delete_run runs
  // incremental_vacuum). The setting takes effect through a VACUUM: on a new
  // file at once; on a file made before it was set, VACUUM rebuilds it,
  // which needs room for a copy: without it the file keeps working as before
  // and the next start tries again. (Setting the pragma alone writes, so it
  // is not done when the file has it already: a start on a full disk.)
  try {
    writer_->exec("PRAGMA auto_vacuum = INCREMENTAL");
    writer_->exec("VACUUM");
  } catch (const StoreError& e) {
    std::fprintf(stderr, "store: %s stays without incremental vacuum for now: %s\n",
                 path_.c_str(), e.what());
  }
}

void SqliteStore::checkpoint_truncate() {
  std::lock_guard ck(checkpoint_mutex_);  // not busy because of the thread
  try {
    writer_->exec("PRAGMA wal_checkpoint(TRUNCATE)");
  } catch (const StoreError& e) {
    if (!e.disk_full() && !e.busy()) throw;
  }
}

bool SqliteStore::take_reserve() {
  if (reserve_path_.empty()) return true;
  const auto no_space = [](int e) { return e == ENOSPC || e == EDQUOT; };
  const int fd = ::open(reserve_path_.c_str(), O_WRONLY | O_CREAT | O_CLOEXEC, 0600);
  if (fd < 0) {
    if (no_space(errno)) return false;
    // The folder refuses the file for another reason: run without a reserve
    // rather than mistake that for a full disk.
    reserve_path_.clear();
    return true;
  }
  // Real blocks, not a sparse file: posix_fallocate (glibc writes the blocks
  // itself on file systems without fallocate).
  const int rc = ::posix_fallocate(fd, 0, static_cast<off_t>(options_.reserve_bytes));
  if (rc != 0) {
    // Whatever part was allocated goes back to the database.
    (void)::ftruncate(fd, 0);
    ::close(fd);
    ::unlink(reserve_path_.c_str());
    reserve_held_ = false;
    if (no_space(rc)) return false;
    reserve_path_.clear();
    return true;
  }
  ::close(fd);
  reserve_held_ = true;
  return true;
}

bool SqliteStore::release_reserve() {
  if (!reserve_held_) return false;
  reserve_held_ = false;
  return ::unlink(reserve_path_.c_str()) == 0;
}

// The full-disk rules (store.hpp): after a write failed for want of space,
// writes that add data are refused until the file system has room for the
// reserve again plus as much for data; the reserve's space, given back at
// the failure, lets status changes through.
template <typename Body>
auto SqliteStore::write(Write kind, Body&& body) {
  std::lock_guard lock(write_mutex_);
  if (disk_full_.load()) {
    const std::uintmax_t margin = std::max<std::uintmax_t>(options_.reserve_bytes, 64 * 1024);
    const auto room = available_bytes(path_.has_parent_path() ? path_.parent_path() : ".");
    if (room && *room >= options_.reserve_bytes + margin && take_reserve()) {
      disk_full_ = false;  // space is back
    } else if (kind == Write::kGrowth) {
      throw StoreError("the disk holding " + path_.string() +
                           " is full; new data is refused until space is freed",
                       SQLITE_FULL);
    }
  }
  try {
    return body();
  } catch (const StoreError& e) {
    if (!e.disk_full()) throw;
    disk_full_ = true;
    const bool released = release_reserve();  // room for the status changes that follow
    if (kind == Write::kGrowth || !released) throw;
  }
  // A status change that failed for want of space: once more, with the
  // reserve's space.
  return body();
}

SqliteStore::~SqliteStore() {
  stop_checkpointer();
  std::lock_guard lock(write_mutex_);
  std::lock_guard pool(pool_mutex_);
  readers_.clear();
  if (writer_) {
    // Fold the WAL back into the database so a clean stop leaves one file.
    try {
      writer_->exec("PRAGMA wal_checkpoint(TRUNCATE)");
    } catch (const StoreError&) {  // another process holds a read lock; SQLite copes
    }
    writer_.reset();
  }
}

std::unique_ptr<SqliteStore::Connection> SqliteStore::open_connection(bool writer) const {
  sqlite3* db = nullptr;
  const int flags = SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX | (writer ? SQLITE_OPEN_CREATE : 0);
  const int rc = sqlite3_open_v2(path_.c_str(), &db, flags, nullptr);
  if (rc != SQLITE_OK) {
    std::string msg = "cannot open " + path_.string() + ": " +
                      (db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc));
    sqlite3_close_v2(db);
    throw StoreError(msg, rc);
  }
  auto c = std::make_unique<Connection>(db);
  sqlite3_busy_timeout(db, options_.busy_timeout_ms);
  sqlite3_extended_result_codes(db, 1);
  c->exec("PRAGMA foreign_keys = ON");
  // Debian builds SQLite with secure_delete on: every freed page would be
  // overwritten, so deleting a run would write as much as it frees, and on
  // a full disk could not commit. Off, a DELETE writes a few b-tree pages.
  c->exec("PRAGMA secure_delete = OFF");
  if (writer) {
    {
      auto s = c->prepare("PRAGMA journal_mode = WAL");
      if (!s.step() || s.text(0) != "wal") {
        throw StoreError("cannot switch " + path_.string() + " to WAL", SQLITE_ERROR);
      }
    }
  }
  c->exec("PRAGMA synchronous = NORMAL");
  c->exec("PRAGMA temp_store = MEMORY");
  return c;
}

void SqliteStore::migrate() {
  std::lock_guard lock(write_mutex_);
  Transaction txn(*writer_);
  int version = 0;
  {
    auto s = writer_->prepare("PRAGMA user_version");
    if (s.step()) version = s.i32(0);
  }
  if (version > kSchemaVersion) {
    throw StoreError(path_.string() + " has schema version " + std::to_string(version) +
                         "; this build knows up to " + std::to_string(kSchemaVersion),
                     SQLITE_ERROR);
  }
  for (int v = version; v < kSchemaVersion; ++v) {
    const Migration& m = kMigrations[v];
    for (std::size_t i = 0; i < m.count; ++i) writer_->exec(m.statements[i]);
  }
  if (version != kSchemaVersion) {
    // PRAGMA takes no bound parameters; the value is this build's constant.
    static_assert(kSchemaVersion == 4, "extend the user_version statement below");
    writer_->exec("PRAGMA user_version = 4");
  }
  txn.commit();
}

SqliteStore::Reader SqliteStore::reader() const {
  std::unique_ptr<Connection> c;
  {
    std::lock_guard lock(pool_mutex_);
    if (!readers_.empty()) {
      c = std::move(readers_.back());
      readers_.pop_back();
    }
  }
  if (!c) c = open_connection(false);
  return {*this, std::move(c)};
}

int64_t Store::now_ms() {
  using namespace std::chrono;
  return duration_cast<milliseconds>(system_clock::now().time_since_epoch()).count();
}

void SqliteStore::create_run(const NewRun& run) {
  return write(Write::kGrowth, [&] {
    Transaction txn(*writer_);
    const int64_t now = now_ms();
    writer_
        ->prepare(
            "INSERT INTO runs (id, name, status, config, config_hash, total, completed, "
            "created_at, updated_at) VALUES (?1, ?2, 'queued', ?3, ?4, ?5, 0, ?6, ?6)")
        .bind(1, run.id)
        .bind(2, run.name)
        .bind(3, run.config)
        .bind(4, run.config_hash)
        .bind(5, run.total)
        .bind(6, now)
        .run();
    txn.commit();
  });
}

bool SqliteStore::mark_running(const std::string& id) {
  return write(Write::kStatus, [&] {
    Transaction txn(*writer_);
    const int64_t now = now_ms();
    writer_
        ->prepare(
            "UPDATE runs SET status = 'running', started_at = ?2, updated_at = ?2 "
            "WHERE id = ?1 AND status = 'queued'")
        .bind(1, id)
        .bind(2, now)
        .run();
    const bool changed = writer_->changes() > 0;
    txn.commit();
    return changed;
  });
}

bool SqliteStore::record_trial(const std::string& id, const TrialRecord& trial) {
  return write(Write::kGrowth, [&] {
    Transaction txn(*writer_);
    const int64_t now = now_ms();
    writer_
        ->prepare(
            "UPDATE runs SET completed = completed + 1, updated_at = ?2 "
            "WHERE id = ?1 AND status = 'running'")
        .bind(1, id)
        .bind(2, now)
        .run();
    if (writer_->changes() == 0) return false;  // rolled back by txn
    writer_
        ->prepare(
            "INSERT INTO trials (run_seq, agent, agent_name, rep, ok, message, data, created_at) "
            "SELECT seq, ?2, ?3, ?4, ?5, ?6, ?7, ?8 FROM runs WHERE id = ?1")
        .bind(1, id)
        .bind(2, trial.agent)
        .bind(3, trial.agent_name)
        .bind(4, trial.rep)
        .bind(5, trial.ok ? 1 : 0)
        .bind(6, trial.message)
        .bind(7, trial.data)
        .bind(8, now)
        .run();
    if (writer_->changes() != 1) return false;
    txn.commit();
    return true;
  });
}

bool SqliteStore::finish_run(const std::string& id, const std::string& summary) {
  return write(Write::kStatus, [&] {
    Transaction txn(*writer_);
    const int64_t now = now_ms();
    writer_
        ->prepare(
            "UPDATE runs SET status = 'done', summary = ?2, finished_at = ?3, updated_at = ?3 "
            "WHERE id = ?1 AND status = 'running'")
        .bind(1, id)
        .bind(2, summary)
        .bind(3, now)
        .run();
    const bool changed = writer_->changes() > 0;
    txn.commit();
    return changed;
  });
}

bool SqliteStore::fail_run(const std::string& id, const std::string& status, const std::string& reason,
                     const std::string& message) {
  return write(Write::kStatus, [&] {
    Transaction txn(*writer_);
    const int64_t now = now_ms();
    writer_
        ->prepare(
            "UPDATE runs SET status = ?2, reason = ?3, message = ?4, finished_at = ?5, "
            "updated_at = ?5 WHERE id = ?1 AND status IN ('queued', 'running')")
        .bind(1, id)
        .bind(2, status)
        .bind(3, reason)
        .bind(4, message)
        .bind(5, now)
        .run();
    const bool changed = writer_->changes() > 0;
    txn.commit();
    return changed;
  });
}

bool SqliteStore::set_cancelled_summary(const std::string& id, const std::string& summary) {
  return write(Write::kStatus, [&] {
    Transaction txn(*writer_);
    writer_
        ->prepare(
            "UPDATE runs SET summary = ?2, updated_at = ?3 WHERE id = ?1 AND status = 'cancelled'")
        .bind(1, id)
        .bind(2, summary)
        .bind(3, now_ms())
        .run();
    const bool changed = writer_->changes() > 0;
    txn.commit();
    return changed;
  });
}

bool SqliteStore::delete_run(const std::string& id) {
  const bool changed = write(Write::kStatus, [&] {
    Transaction txn(*writer_);
    writer_->prepare("DELETE FROM runs WHERE id = ?1").bind(1, id).run();
    const bool removed = writer_->changes() > 0;
    // In the same transaction, the freed pages leave the file: its commit
    // records the smaller size, so the -wal gets only the pages that stay
    // (a few b-tree pages, and those moved down), never the freed ones, and
    // the checkpoint below writes nothing past the new end. A DELETE alone
    // would leave the file as large, and on a full disk its checkpoint
    // could not even copy the -wal back.
    if (removed) writer_->exec("PRAGMA incremental_vacuum");
    txn.commit();
    return removed;
  });
  if (changed) {
    std::lock_guard lock(write_mutex_);
    checkpoint_truncate();  // the -wal's space back too
  }
  return changed;
}

int SqliteStore::mark_interrupted(const std::string& message) {
  return write(Write::kStatus, [&] {
    Transaction txn(*writer_);
    const int64_t now = now_ms();
    writer_
        ->prepare(
            "UPDATE runs SET status = 'failed', reason = 'interrupted', message = ?1, "
            "finished_at = ?2, updated_at = ?2 WHERE status = 'running'")
        .bind(1, message)
        .bind(2, now)
        .run();
    const int n = writer_->changes();
    txn.commit();
    return n;
  });
}

namespace {

RunRecord read_run(const Stmt& s) {
  RunRecord r;
  r.id = s.text(0);
  r.name = s.text(1);
  r.status = s.text(2);
  r.completed = s.i32(3);
  r.total = s.i32(4);
  r.config = s.text(5);
  r.config_hash = s.text(6);
  r.summary = s.opt_text(7);
  r.reason = s.opt_text(8);
  r.message = s.opt_text(9);
  r.created_ms = s.i64(10);
  r.started_ms = s.opt_i64(11);
  r.finished_ms = s.opt_i64(12);
  r.updated_ms = s.i64(13);
  return r;
}

}  // namespace

std::optional<RunRecord> SqliteStore::get_run(const std::string& id) const {
  auto c = reader();
  auto s = c->prepare(
      "SELECT id, name, status, completed, total, config, config_hash, summary, reason, "
      "message, created_at, started_at, finished_at, updated_at FROM runs WHERE id = ?1");
  s.bind(1, id);
  if (!s.step()) return std::nullopt;
  return read_run(s);
}

// ?1 the status or NULL, ?2 the name or NULL: the WHERE clause that
// list_runs() and count_runs() share (a literal, spliced into theirs: the
// statement cache is keyed by the SQL text's address).
namespace {
template <typename Statement>
void bind_run_filter(Statement& s, const RunFilter& filter) {
  if (filter.status) {
    s.bind(1, *filter.status);
  } else {
    s.bind_null(1);
  }
  if (filter.name) {
    s.bind(2, *filter.name);
  } else {
    s.bind_null(2);
  }
}
}  // namespace

#define EFEPLAN_RUN_FILTER_WHERE " WHERE (?1 IS NULL OR status = ?1) AND (?2 IS NULL OR name = ?2) "

std::vector<RunRecord> SqliteStore::list_runs(const RunFilter& filter, int limit, int offset) const {
  auto c = reader();
  // The listing keeps of the config only the agents' names and the
  // repetitions: {"agents": [...], "repetitions"}; the summary whole (the
  // caller takes its headline).
  auto s = c->prepare(
      "SELECT id, name, status, completed, total, "
      "json_object('agents', (SELECT json_group_array(json_extract(a.value, '$.name')) "
      "FROM json_each(runs.config, '$.agents') AS a), "
      "'repetitions', json_extract(runs.config, '$.repetitions')), "
      "config_hash, summary, reason, message, "
      "created_at, started_at, finished_at, updated_at FROM runs" EFEPLAN_RUN_FILTER_WHERE
      "ORDER BY seq DESC LIMIT ?3 OFFSET ?4");
  bind_run_filter(s, filter);
  s.bind(3, limit).bind(4, offset);
  std::vector<RunRecord> out;
  while (s.step()) out.push_back(read_run(s));
  return out;
}

int64_t SqliteStore::count_runs(const RunFilter& filter) const {
  auto c = reader();
  auto s = c->prepare("SELECT COUNT(*) FROM runs" EFEPLAN_RUN_FILTER_WHERE);
  bind_run_filter(s, filter);
  return s.step() ? s.i64(0) : 0;
}
#undef EFEPLAN_RUN_FILTER_WHERE

std::vector<RunRecord> SqliteStore::queued_runs() const {
  auto c = reader();
  auto s = c->prepare(
      "SELECT id, name, status, completed, total, config, config_hash, summary, reason, "
      "message, created_at, started_at, finished_at, updated_at FROM runs "
      "WHERE status = 'queued' ORDER BY seq ASC");
  std::vector<RunRecord> out;
  while (s.step()) out.push_back(read_run(s));
  return out;
}

std::map<std::string, int64_t> SqliteStore::count_by_status() const {
  std::map<std::string, int64_t> out{
      {kQueued, 0}, {kRunning, 0}, {kDone, 0}, {kFailed, 0}, {kCancelled, 0}};
  auto c = reader();
  auto s = c->prepare("SELECT status, COUNT(*) FROM runs GROUP BY status");
  while (s.step()) out[s.text(0)] = s.i64(1);
  return out;
}

// ?1 the run id, ?2 the agent name or NULL, ?3 the repetition or NULL: the
// WHERE clause that trials() and count_trials() share.
template <typename Statement>
void bind_trial_filter(Statement& s, const std::string& id, const TrialFilter& filter) {
  s.bind(1, id);
  if (filter.agent_name) {
    s.bind(2, *filter.agent_name);
  } else {
    s.bind_null(2);
  }
  if (filter.rep) {
    s.bind(3, *filter.rep);
  } else {
    s.bind_null(3);
  }
}

std::vector<TrialRecord> SqliteStore::trials(const std::string& id, const TrialFilter& filter) const {
  auto c = reader();
  auto s = c->prepare(
      "SELECT t.agent, t.agent_name, t.rep, t.ok, t.message, t.data "
      "FROM trials t JOIN runs r ON r.seq = t.run_seq "
      "WHERE r.id = ?1 AND (?2 IS NULL OR t.agent_name = ?2) AND (?3 IS NULL OR t.rep = ?3) "
      "ORDER BY t.agent, t.rep LIMIT ?4 OFFSET ?5");
  bind_trial_filter(s, id, filter);
  s.bind(4, filter.limit).bind(5, filter.offset);
  std::vector<TrialRecord> out;
  std::size_t bytes = 0;
  while (s.step()) {
    TrialRecord t;
    t.agent = s.i32(0);
    t.agent_name = s.text(1);
    t.rep = s.i32(2);
    t.ok = s.i32(3) != 0;
    t.message = s.text(4);
    t.data = s.text(5);
    bytes += t.data.size();
    out.push_back(std::move(t));
    if (filter.max_bytes > 0 && bytes >= filter.max_bytes) break;
  }
  return out;
}

int64_t SqliteStore::count_trials(const std::string& id, const TrialFilter& filter) const {
  auto c = reader();
  auto s = c->prepare(
      "SELECT COUNT(*) FROM trials t JOIN runs r ON r.seq = t.run_seq "
      "WHERE r.id = ?1 AND (?2 IS NULL OR t.agent_name = ?2) AND (?3 IS NULL OR t.rep = ?3)");
  bind_trial_filter(s, id, filter);
  return s.step() ? s.i64(0) : 0;
}

int64_t SqliteStore::count_trials(const std::string& id) const {
  auto c = reader();
  auto s =
      c->prepare("SELECT COUNT(*) FROM trials t JOIN runs r ON r.seq = t.run_seq WHERE r.id = ?1");
  s.bind(1, id);
  return s.step() ? s.i64(0) : 0;
}

void SqliteStore::create_sweep(const std::string& id, const std::string& name,
                               const std::string& spec, const std::vector<std::string>& run_ids) {
  const std::string ids = detail::join_id_array(run_ids);
  write(Write::kGrowth, [&] {
    Transaction txn(*writer_);
    writer_
        ->prepare(
            "INSERT INTO sweeps (id, name, spec, run_ids, created_at) VALUES (?1, ?2, ?3, ?4, ?5)")
        .bind(1, id)
        .bind(2, name)
        .bind(3, spec)
        .bind(4, ids)
        .bind(5, now_ms())
        .run();
    txn.commit();
  });
}

namespace {

SqliteStore::SweepRecord read_sweep(const Stmt& s) {
  SqliteStore::SweepRecord r;
  r.id = s.text(0);
  r.name = s.text(1);
  r.spec = s.text(2);
  r.run_ids = detail::split_id_array(s.text(3));
  r.created_ms = s.i64(4);
  return r;
}

}  // namespace

std::optional<SqliteStore::SweepRecord> SqliteStore::get_sweep(const std::string& id) const {
  auto c = reader();
  auto s = c->prepare("SELECT id, name, spec, run_ids, created_at FROM sweeps WHERE id = ?1");
  s.bind(1, id);
  if (!s.step()) return std::nullopt;
  return read_sweep(s);
}

std::vector<SqliteStore::SweepRecord> SqliteStore::list_sweeps(int limit, int offset) const {
  auto c = reader();
  auto s = c->prepare(
      "SELECT id, name, spec, run_ids, created_at FROM sweeps ORDER BY seq DESC "
      "LIMIT ?1 OFFSET ?2");
  s.bind(1, limit).bind(2, offset);
  std::vector<SweepRecord> out;
  while (s.step()) out.push_back(read_sweep(s));
  return out;
}

int64_t SqliteStore::count_sweeps() const {
  auto c = reader();
  auto s = c->prepare("SELECT COUNT(*) FROM sweeps");
  return s.step() ? s.i64(0) : 0;
}

bool SqliteStore::delete_sweep(const std::string& id) {
  return write(Write::kStatus, [&] {
    Transaction txn(*writer_);
    writer_->prepare("DELETE FROM sweeps WHERE id = ?1").bind(1, id).run();
    const bool removed = writer_->changes() > 0;
    txn.commit();
    return removed;
  });
}

// ---------------------------------------------------------------- agents

// A step's key and an agent's key range (migration 4): the agent's seq in
// the high 32 bits, the step's index in the low 32.
#define EFEPLAN_STEP_KEY(seq, idx) "((" seq ") << 32) + (" idx ")"
#define EFEPLAN_STEPS_OF(seq) "BETWEEN (" seq ") << 32 AND ((" seq ") << 32) + 4294967295"

bool SqliteStore::create_agent(const AgentRecord& agent, const AgentStepRecord& first,
                               int64_t max_agents) {
  return write(Write::kGrowth, [&] {
    Transaction txn(*writer_);
    if (max_agents > 0) {
      auto n = writer_->prepare("SELECT COUNT(*) FROM agents");
      if (n.step() && n.i64(0) >= max_agents) return false;
    }
    const int64_t now = now_ms();
    int64_t seq = 0;
    {
      auto s = writer_->prepare(
          "INSERT INTO agents (id, name, config, created_at) VALUES (?1, ?2, ?3, ?4) "
          "RETURNING seq");
      s.bind(1, agent.id).bind(2, agent.name).bind(3, agent.config).bind(4, now);
      if (s.step()) seq = s.i64(0);
      s.run();
    }
    if (seq > kMaxAgentSeq) {  // the transaction is rolled back
      throw StoreError(path_.string() + " has numbered " + std::to_string(kMaxAgentSeq) +
                           " agents, all its step keys can tell apart",
                       SQLITE_FULL);
    }
    writer_
        ->prepare(
            "INSERT INTO agent_steps (step_key, request_hash, response, record, created_at) "
            "VALUES (" EFEPLAN_STEP_KEY("?1", "?2") ", ?3, ?4, ?5, ?6)")
        .bind(1, seq)
        .bind(2, first.index)
        .bind(3, first.request_hash)
        .bind_blob(4, first.response)
        .bind_blob(5, first.record)
        .bind(6, now)
        .run();
    txn.commit();
    return true;
  });
}

AgentWrite SqliteStore::record_agent_step(const std::string& id, int64_t expected_index,
                                          const AgentStepRecord& step, int64_t max_steps) {
  if (step.index > kMaxAgentIndex) {
    throw std::invalid_argument("agent step index " + std::to_string(step.index) +
                                " beyond the stores' limit");
  }
  return write(Write::kGrowth, [&] {
    Transaction txn(*writer_);
    int64_t seq = -1, last = -1, first = -1;
    {
      // Reads only: the step's one written row is the insert below (and,
      // now and then, a pruning), and the transaction (BEGIN IMMEDIATE)
      // keeps other writers out meanwhile.
      auto s = writer_->prepare(
          "SELECT a.seq, (SELECT s.step_key FROM agent_steps s WHERE s.step_key "
          EFEPLAN_STEPS_OF("a.seq") " ORDER BY s.step_key DESC LIMIT 1) - (a.seq << 32), "
          "(SELECT s.step_key FROM agent_steps s WHERE s.step_key " EFEPLAN_STEPS_OF("a.seq")
          " ORDER BY s.step_key LIMIT 1) - (a.seq << 32) FROM agents a WHERE a.id = ?1");
      s.bind(1, id);
      if (!s.step()) return AgentWrite::kGone;
      seq = s.i64(0);
      last = s.i64(1);
      first = s.i64(2);
    }
    if (last != expected_index || step.index != expected_index + 1) return AgentWrite::kConflict;
    writer_
        ->prepare(
            "INSERT INTO agent_steps (step_key, request_hash, response, record, created_at) "
            "VALUES (" EFEPLAN_STEP_KEY("?1", "?2") ", ?3, ?4, ?5, ?6)")
        .bind(1, seq)
        .bind(2, step.index)
        .bind(3, step.request_hash)
        .bind_blob(4, step.response)
        .bind_blob(5, step.record)
        .bind(6, now_ms())
        .run();
    if (const int64_t upto = prune_through(first, step.index, max_steps); upto >= 0) {
      writer_
          ->prepare("DELETE FROM agent_steps WHERE step_key BETWEEN ?1 << 32 AND " EFEPLAN_STEP_KEY(
              "?1", "?2"))
          .bind(1, seq)
          .bind(2, upto)
          .run();
    }
    txn.commit();
    return AgentWrite::kStored;
  });
}

namespace {

// Columns: id, name, config, index, steps stored, created, updated, and
// when `full` the last step's request hash, response and record.
AgentRecord read_agent(const Stmt& s, bool full) {
  AgentRecord a;
  a.id = s.text(0);
  a.name = s.text(1);
  a.index = s.i64(3);
  a.steps_stored = s.i64(4);
  a.created_ms = s.i64(5);
  a.updated_ms = s.i64(6);
  if (full) {
    a.config = s.text(2);
    a.last.index = a.index;
    a.last.request_hash = s.text(7);
    a.last.response = s.blob(8);
    a.last.record = s.blob(9);
    a.last.created_ms = a.updated_ms;
  }
  return a;
}

AgentStepRecord read_agent_step(const Stmt& s) {
  AgentStepRecord r;
  r.index = s.i64(0);
  r.request_hash = s.text(1);
  r.response = s.blob(2);
  r.record = s.blob(3);
  r.created_ms = s.i64(4);
  return r;
}

}  // namespace

namespace {

// The statement that reads agents as read_agent takes them, from their row
// (a) and their last step (l): an agent always has one (step 0 at its
// creation; pruning keeps the newest). `config` and `last` are the config's
// column and the last step's extra ones.
std::string agent_select(const char* config, const char* last) {
  return std::string("SELECT a.id, a.name, ") + config +
         ", l.step_key - (a.seq << 32), (SELECT COUNT(*) FROM agent_steps s WHERE "
         "s.step_key " EFEPLAN_STEPS_OF("a.seq") "), a.created_at, l.created_at" +
         last +
         " FROM agents a JOIN agent_steps l ON l.step_key = (SELECT m.step_key FROM agent_steps "
         "m WHERE m.step_key " EFEPLAN_STEPS_OF("a.seq") " ORDER BY m.step_key DESC LIMIT 1)";
}

}  // namespace

std::optional<AgentRecord> SqliteStore::get_agent(const std::string& id) const {
  // (Connection::prepare caches by the text's address: one string for good.)
  static const std::string sql =
      agent_select("a.config", ", l.request_hash, l.response, l.record") + " WHERE a.id = ?1";
  auto c = reader();
  auto s = c->prepare(sql.c_str());
  s.bind(1, id);
  if (!s.step()) return std::nullopt;
  return read_agent(s, true);
}

std::vector<AgentRecord> SqliteStore::list_agents(int limit, int offset) const {
  static const std::string sql = agent_select("''", "") + " ORDER BY a.seq DESC LIMIT ?1 OFFSET ?2";
  auto c = reader();
  auto s = c->prepare(sql.c_str());
  s.bind(1, limit).bind(2, offset);
  std::vector<AgentRecord> out;
  while (s.step()) out.push_back(read_agent(s, false));
  return out;
}

int64_t SqliteStore::count_agents() const {
  auto c = reader();
  auto s = c->prepare("SELECT COUNT(*) FROM agents");
  return s.step() ? s.i64(0) : 0;
}

bool SqliteStore::delete_agent(const std::string& id) {
  return write(Write::kStatus, [&] {
    Transaction txn(*writer_);
    writer_
        ->prepare("DELETE FROM agent_steps WHERE step_key " EFEPLAN_STEPS_OF(
            "SELECT seq FROM agents WHERE id = ?1"))
        .bind(1, id)
        .run();
    writer_->prepare("DELETE FROM agents WHERE id = ?1").bind(1, id).run();
    const bool removed = writer_->changes() > 0;
    txn.commit();
    return removed;
  });
}

#define EFEPLAN_STEP_COLUMNS                                                                    \
  "SELECT s.step_key - (a.seq << 32), s.request_hash, s.response, s.record, s.created_at FROM " \
  "agent_steps s JOIN agents a "

std::optional<AgentStepRecord> SqliteStore::agent_step(const std::string& id,
                                                       int64_t index) const {
  if (index < 0 || index > kMaxAgentIndex) return std::nullopt;
  auto c = reader();
  auto s = c->prepare(EFEPLAN_STEP_COLUMNS
                      "ON s.step_key = " EFEPLAN_STEP_KEY("a.seq", "?2") " WHERE a.id = ?1");
  s.bind(1, id).bind(2, index);
  if (!s.step()) return std::nullopt;
  return read_agent_step(s);
}

std::vector<AgentStepRecord> SqliteStore::agent_steps(const std::string& id, int limit,
                                                      int offset) const {
  auto c = reader();
  auto s = c->prepare(EFEPLAN_STEP_COLUMNS "ON s.step_key " EFEPLAN_STEPS_OF(
      "a.seq") " WHERE a.id = ?1 ORDER BY s.step_key LIMIT ?2 OFFSET ?3");
  s.bind(1, id).bind(2, limit).bind(3, offset);
  std::vector<AgentStepRecord> out;
  while (s.step()) out.push_back(read_agent_step(s));
  return out;
}

#undef EFEPLAN_STEP_COLUMNS
#undef EFEPLAN_STEPS_OF
#undef EFEPLAN_STEP_KEY

bool SqliteStore::ping() const {
  try {
    auto c = reader();
    auto s = c->prepare("SELECT 1");
    return s.step() && s.i32(0) == 1;
  } catch (const StoreError&) {
    return false;
  }
}

std::string SqliteStore::integrity_check() const {
  auto c = reader();
  auto s = c->prepare("PRAGMA integrity_check");
  std::string out;
  while (s.step()) {
    if (!out.empty()) out += "; ";
    out += s.text(0);
  }
  return out;
}

int SqliteStore::schema_version() const {
  auto c = reader();
  auto s = c->prepare("PRAGMA user_version");
  return s.step() ? s.i32(0) : 0;
}

std::string SqliteStore::journal_mode() const {
  auto c = reader();
  auto s = c->prepare("PRAGMA journal_mode");
  return s.step() ? s.text(0) : std::string();
}

}  // namespace efeplan::server
