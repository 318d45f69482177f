// The PostgreSQL run store (see pg_store.hpp for the choices).
#include "efeplan/server/pg_store.hpp"

#include <libpq-fe.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <thread>
#include <type_traits>
#include <utility>

namespace efeplan::server {

namespace {

// The database's clock in milliseconds since the epoch.
#define EFEPLAN_DBNOW "(floor(extract(epoch from clock_timestamp()) * 1000))::bigint"

struct Migration {
  const char* const* statements;
  std::size_t count;
};

// Entry i takes version i to i + 1, as in SQLite's list. Never edit an entry
// once released: add one.
constexpr const char* kMigration1[] = {
    "CREATE TABLE runs ("
    "  seq BIGSERIAL PRIMARY KEY,"
    "  id TEXT NOT NULL UNIQUE,"
    "  name BYTEA NOT NULL,"
    "  status TEXT NOT NULL CHECK (status IN "
    "    ('queued', 'running', 'done', 'failed', 'cancelled')),"
    "  config TEXT NOT NULL,"
    "  config_hash TEXT NOT NULL,"
    "  total INTEGER NOT NULL CHECK (total >= 0),"
    "  completed INTEGER NOT NULL DEFAULT 0 CHECK (completed >= 0),"
    "  summary TEXT,"
    "  reason TEXT,"
    "  message TEXT,"
    "  created_at BIGINT NOT NULL,"
    "  started_at BIGINT,"
    "  finished_at BIGINT,"
    "  updated_at BIGINT NOT NULL)",
    "CREATE INDEX runs_by_status ON runs (status)",
    "CREATE INDEX runs_by_config_hash ON runs (config_hash)",
    "CREATE TABLE trials ("
    "  run_seq BIGINT NOT NULL REFERENCES runs (seq) ON DELETE CASCADE,"
    "  agent INTEGER NOT NULL CHECK (agent >= 0),"
    "  agent_name TEXT NOT NULL,"
    "  rep INTEGER NOT NULL CHECK (rep >= 0),"
    "  ok BOOLEAN NOT NULL,"
    "  message TEXT NOT NULL,"
    "  data TEXT NOT NULL,"
    "  created_at BIGINT NOT NULL,"
    "  PRIMARY KEY (run_seq, agent, rep))",
    // The job queue: one row per trial not yet stored. owner and lease_until
    // (the database's clock, ms) are set while a server works on it; a row
    // whose lease has passed is free again. The row goes when the trial is
    // stored, or when its run is cancelled, fails or is deleted.
    "CREATE TABLE claims ("
    "  run_seq BIGINT NOT NULL REFERENCES runs (seq) ON DELETE CASCADE,"
    "  agent INTEGER NOT NULL,"
    "  rep INTEGER NOT NULL,"
    "  owner TEXT,"
    "  lease_until BIGINT,"
    "  attempts INTEGER NOT NULL DEFAULT 0,"
    "  PRIMARY KEY (run_seq, agent, rep))",
    "CREATE INDEX claims_in_order ON claims (run_seq, rep, agent)",
    "CREATE INDEX claims_by_owner ON claims (owner)",
};

constexpr const char* kMigration2[] = {
    "CREATE TABLE sweeps ("
    "  seq BIGSERIAL PRIMARY KEY,"
    "  id TEXT NOT NULL UNIQUE,"
    "  name BYTEA NOT NULL,"
    "  spec TEXT NOT NULL,"
    "  run_ids TEXT NOT NULL,"
    "  created_at BIGINT NOT NULL)",
};

constexpr const char* kMigration3[] = {
    // Agents and their acknowledged steps (see store.cpp's migration 3).
    "CREATE TABLE agents ("
    "  seq BIGSERIAL PRIMARY KEY,"
    "  id TEXT NOT NULL UNIQUE,"
    "  name BYTEA NOT NULL,"
    "  config TEXT NOT NULL,"
    "  idx BIGINT NOT NULL CHECK (idx >= 0),"
    "  state TEXT NOT NULL,"
    "  created_at BIGINT NOT NULL,"
    "  updated_at BIGINT NOT NULL)",
    "CREATE TABLE agent_steps ("
    "  agent_seq BIGINT NOT NULL REFERENCES agents (seq) ON DELETE CASCADE,"
    "  idx BIGINT NOT NULL CHECK (idx >= 0),"
    "  request_hash TEXT NOT NULL,"
    "  response TEXT NOT NULL,"
    "  record TEXT NOT NULL,"
    "  created_at BIGINT NOT NULL,"
    "  PRIMARY KEY (agent_seq, idx))",
};

constexpr const char* kMigration4[] = {
    // The state is in the last step's record (see store.cpp's migration 4);
    // idx and updated_at stay: the conditional UPDATE on idx is how racing
    // servers decide. Answers and records are CBOR (api::agent_stored);
    // older rows' JSON text becomes its UTF-8 bytes, read as it is.
    "ALTER TABLE agents DROP COLUMN state",
    ("ALTER TABLE agent_steps ALTER COLUMN response TYPE BYTEA USING convert_to(response, "
     "'UTF8'), ALTER COLUMN record TYPE BYTEA USING convert_to(record, 'UTF8')"),
};

constexpr Migration kMigrations[] = {
    {kMigration1, std::size(kMigration1)},
    {kMigration2, std::size(kMigration2)},
    {kMigration3, std::size(kMigration3)},
    {kMigration4, std::size(kMigration4)},
};
static_assert(std::size(kMigrations) == kSchemaVersion);

// A failed statement, before it is classified for the caller.
struct PgFailure {
  std::string message;
  std::string sqlstate;
  bool connection_lost = false;

  [[nodiscard]] bool retryable() const {
    if (connection_lost) return true;
    const std::string_view s(sqlstate);
    return s.starts_with("08") || s == "57P01" || s == "57P02" || s == "57P03" ||
           s == "40001" || s == "40P01" || s == "53300";
  }
  [[nodiscard]] StoreError to_error() const {
    const StoreError::Kind kind = sqlstate == "53100"  ? StoreError::Kind::kDiskFull
                                  : retryable()        ? StoreError::Kind::kBusy
                                                       : StoreError::Kind::kOther;
    return {"postgresql: " + message + (sqlstate.empty() ? "" : " [" + sqlstate + "]"), kind};
  }
};

// One parameter: text, bytes (sent as binary BYTEA), or NULL.
struct Param {
  std::string value;
  bool binary = false;
  bool null = false;
};
Param text(std::string_view v) { return {std::string(v), false, false}; }
Param bytes(std::string_view v) { return {std::string(v), true, false}; }
Param num(int64_t v) { return {std::to_string(v), false, false}; }
Param null_param() { return {std::string(), false, true}; }

int hex_digit(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return 0;
}

}  // namespace

namespace detail {

// A result: rows of text values.
class PgResult {
 public:
  explicit PgResult(PGresult* r) : r_(r) {}
  ~PgResult() { PQclear(r_); }
  PgResult(PgResult&& o) noexcept : r_(std::exchange(o.r_, nullptr)) {}
  PgResult(const PgResult&) = delete;
  PgResult& operator=(const PgResult&) = delete;
  PgResult& operator=(PgResult&&) = delete;

  [[nodiscard]] int rows() const { return PQntuples(r_); }
  [[nodiscard]] bool is_null(int row, int col) const { return PQgetisnull(r_, row, col) == 1; }
  [[nodiscard]] std::string str(int row, int col) const {
    return {PQgetvalue(r_, row, col), static_cast<std::size_t>(PQgetlength(r_, row, col))};
  }
  [[nodiscard]] std::optional<std::string> opt_str(int row, int col) const {
    if (is_null(row, col)) return std::nullopt;
    return str(row, col);
  }
  [[nodiscard]] int64_t i64(int row, int col) const {
    return std::strtoll(PQgetvalue(r_, row, col), nullptr, 10);
  }
  [[nodiscard]] int i32(int row, int col) const { return static_cast<int>(i64(row, col)); }
  [[nodiscard]] std::optional<int64_t> opt_i64(int row, int col) const {
    if (is_null(row, col)) return std::nullopt;
    return i64(row, col);
  }
  [[nodiscard]] bool boolean(int row, int col) const { return PQgetvalue(r_, row, col)[0] == 't'; }
  // A BYTEA column in the hex output format ("\x4142").
  [[nodiscard]] std::string bytea(int row, int col) const {
    const char* v = PQgetvalue(r_, row, col);
    const auto n = static_cast<std::size_t>(PQgetlength(r_, row, col));
    std::string out;
    if (n >= 2 && v[0] == '\\' && v[1] == 'x') {
      out.reserve((n - 2) / 2);
      for (std::size_t i = 2; i + 1 < n; i += 2) {
        out.push_back(static_cast<char>(hex_digit(v[i]) * 16 + hex_digit(v[i + 1])));
      }
    } else {
      out.assign(v, n);
    }
    return out;
  }
  [[nodiscard]] int affected() const {
    const char* n = PQcmdTuples(r_);
    return n != nullptr && *n != '\0' ? std::atoi(n) : 0;
  }

 private:
  PGresult* r_;
};

class PgConnection {
 public:
  explicit PgConnection(PGconn* c) : c_(c) {}
  ~PgConnection() { PQfinish(c_); }
  PgConnection(const PgConnection&) = delete;
  PgConnection& operator=(const PgConnection&) = delete;

  [[nodiscard]] bool ok() const { return PQstatus(c_) == CONNECTION_OK; }
  [[nodiscard]] PGconn* raw() const { return c_; }

 private:
  PGconn* c_;
};

}  // namespace detail

namespace {

using detail::PgConnection;
using detail::PgResult;

// Runs one statement with its parameters; throws PgFailure.
PgResult run(PgConnection& c, const char* sql, const std::vector<Param>& params = {}) {
  std::vector<const char*> values;
  std::vector<int> lengths;
  std::vector<int> formats;
  values.reserve(params.size());
  for (const Param& p : params) {
    values.push_back(p.null ? nullptr : p.value.data());
    lengths.push_back(static_cast<int>(p.value.size()));
    formats.push_back(p.binary ? 1 : 0);
  }
  PGresult* raw = PQexecParams(c.raw(), sql, static_cast<int>(params.size()), nullptr,
                               values.data(), lengths.data(), formats.data(), 0);
  const ExecStatusType st = raw != nullptr ? PQresultStatus(raw) : PGRES_FATAL_ERROR;
  if (st == PGRES_COMMAND_OK || st == PGRES_TUPLES_OK) return PgResult(raw);
  PgFailure f;
  f.message = raw != nullptr ? PQresultErrorMessage(raw) : PQerrorMessage(c.raw());
  while (!f.message.empty() && (f.message.back() == '\n' || f.message.back() == ' ')) {
    f.message.pop_back();
  }
  if (raw != nullptr) {
    const char* state = PQresultErrorField(raw, PG_DIAG_SQLSTATE);
    if (state != nullptr) f.sqlstate = state;
  }
  f.connection_lost = !c.ok();
  PQclear(raw);
  throw f;
}

RunRecord read_run(const PgResult& r, int row) {
  RunRecord out;
  out.id = r.str(row, 0);
  out.name = r.bytea(row, 1);
  out.status = r.str(row, 2);
  out.completed = r.i32(row, 3);
  out.total = r.i32(row, 4);
  out.config = r.str(row, 5);
  out.config_hash = r.str(row, 6);
  out.summary = r.opt_str(row, 7);
  out.reason = r.opt_str(row, 8);
  out.message = r.opt_str(row, 9);
  out.created_ms = r.i64(row, 10);
  out.started_ms = r.opt_i64(row, 11);
  out.finished_ms = r.opt_i64(row, 12);
  out.updated_ms = r.i64(row, 13);
  return out;
}

constexpr const char* kRunColumns =
    "id, name, status, completed, total, config, config_hash, summary, reason, message, "
    "created_at, started_at, finished_at, updated_at";

std::string sql_with_columns(const char* before, const char* after) {
  return std::string(before) + kRunColumns + after;
}

}  // namespace

PgStore::PgStore(std::string conninfo) : PgStore(std::move(conninfo), Options{}) {}

PgStore::PgStore(std::string conninfo, Options options)
    : conninfo_(std::move(conninfo)), options_(options) {
  migrate();
}

PgStore::~PgStore() {
  std::lock_guard lock(pool_mutex_);
  idle_.clear();
}

std::unique_ptr<PgStore::Connection> PgStore::acquire() const {
  {
    std::lock_guard lock(pool_mutex_);
    while (!idle_.empty()) {
      auto c = std::move(idle_.back());
      idle_.pop_back();
      if (c->ok()) return c;
    }
  }
  PGconn* raw = PQconnectdb(conninfo_.c_str());
  auto c = std::make_unique<Connection>(raw);
  if (raw == nullptr || !c->ok()) {
    PgFailure f;
    f.message = raw != nullptr ? PQerrorMessage(raw) : "out of memory";
    while (!f.message.empty() && f.message.back() == '\n') f.message.pop_back();
    f.connection_lost = true;
    throw f;
  }
  // Warnings (e.g. NOTICE of IF NOT EXISTS) are not the log's business.
  PQsetNoticeProcessor(raw, [](void*, const char*) {}, nullptr);
  return c;
}

void PgStore::give_back(std::unique_ptr<Connection> c) const {
  if (!c || !c->ok()) return;
  std::lock_guard lock(pool_mutex_);
  if (static_cast<int>(idle_.size()) < options_.max_idle) idle_.push_back(std::move(c));
}

template <typename Body>
auto PgStore::transact(Body&& body, Commit commit) const {
  using Result = std::invoke_result_t<Body&, PgConnection&>;
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::milliseconds(options_.retry_ms);
  int backoff_ms = 20;
  for (;;) {
    std::unique_ptr<Connection> c;
    try {
      c = acquire();
      run(*c, "BEGIN");
      if (commit == Commit::kRelaxed) run(*c, "SET LOCAL synchronous_commit TO OFF");
      if constexpr (std::is_void_v<Result>) {
        body(*c);
        run(*c, "COMMIT");
        give_back(std::move(c));
        return;
      } else {
        Result out = body(*c);
        run(*c, "COMMIT");
        give_back(std::move(c));
        return out;
      }
    } catch (const PgFailure& f) {
      if (c && c->ok()) {
        try {
          run(*c, "ROLLBACK");
          give_back(std::move(c));
        } catch (const PgFailure&) {  // the connection goes with c
        }
      }
      if (f.sqlstate == "53100") disk_full_ = true;
      if (!f.retryable() || std::chrono::steady_clock::now() >= deadline) throw f.to_error();
      std::this_thread::sleep_for(std::chrono::milliseconds(backoff_ms));
      backoff_ms = std::min(backoff_ms * 2, 500);
    }
  }
}

void PgStore::migrate() {
  transact([](PgConnection& c) {
    // One server migrates at a time; the others wait here and find it done.
    run(c, "SELECT pg_advisory_xact_lock(7302514862)");
    run(c, "CREATE TABLE IF NOT EXISTS efeplan_schema (version INTEGER NOT NULL)");
    PgResult v = run(c, "SELECT version FROM efeplan_schema");
    int version = 0;
    if (v.rows() == 0) {
      run(c, "INSERT INTO efeplan_schema (version) VALUES (0)");
    } else {
      version = v.i32(0, 0);
    }
    if (version > kSchemaVersion) {
      PgFailure f;
      f.message = "the database has schema version " + std::to_string(version) +
                  "; this build knows up to " + std::to_string(kSchemaVersion);
      throw f;
    }
    for (int i = version; i < kSchemaVersion; ++i) {
      const Migration& m = kMigrations[i];
      for (std::size_t k = 0; k < m.count; ++k) run(c, m.statements[k]);
    }
    run(c, "UPDATE efeplan_schema SET version = $1", {num(kSchemaVersion)});
  });
}

std::string PgStore::describe() const {
  try {
    auto c = acquire();
    std::string out = std::string("postgresql ") + PQhost(c->raw()) + ":" + PQport(c->raw()) +
                      "/" + PQdb(c->raw());
    give_back(std::move(c));
    return out;
  } catch (const PgFailure&) {
    return "postgresql " + redact_db(conninfo_);
  }
}

void PgStore::create_run(const NewRun& run_row) {
  const int agents = run_row.agents > 0 ? run_row.agents : 1;
  const int reps = run_row.agents > 0 ? run_row.repetitions : run_row.total;
  transact([&](PgConnection& c) {
    PgResult r = run(c,
                     "INSERT INTO runs (id, name, status, config, config_hash, total, completed, "
                     "created_at, updated_at) VALUES ($1, $2, 'queued', $3, $4, $5, 0, "
                     EFEPLAN_DBNOW ", " EFEPLAN_DBNOW ") RETURNING seq",
                     {text(run_row.id), bytes(run_row.name), text(run_row.config),
                      text(run_row.config_hash), num(run_row.total)});
    run(c,
        "INSERT INTO claims (run_seq, agent, rep) SELECT $1, a, r "
        "FROM generate_series(0, $2::int - 1) AS a, generate_series(0, $3::int - 1) AS r",
        {num(r.i64(0, 0)), num(agents), num(reps)});
  });
  disk_full_ = false;
}

bool PgStore::mark_running(const std::string& id) {
  return transact([&](PgConnection& c) {
    return run(c,
               "UPDATE runs SET status = 'running', started_at = " EFEPLAN_DBNOW
               ", updated_at = " EFEPLAN_DBNOW " WHERE id = $1 AND status = 'queued'",
               {text(id)})
               .affected() > 0;
  });
}

bool PgStore::record_trial(const std::string& id, const TrialRecord& trial) {
  return transact([&](PgConnection& c) {
    PgResult r = run(c,
                     "UPDATE runs SET completed = completed + 1, updated_at = " EFEPLAN_DBNOW
                     " WHERE id = $1 AND status = 'running' RETURNING seq",
                     {text(id)});
    if (r.rows() == 0) return false;
    run(c,
        "INSERT INTO trials (run_seq, agent, agent_name, rep, ok, message, data, created_at) "
        "VALUES ($1, $2, $3, $4, $5, $6, $7, " EFEPLAN_DBNOW ")",
        {num(r.i64(0, 0)), num(trial.agent), text(trial.agent_name), num(trial.rep),
         text(trial.ok ? "true" : "false"), text(trial.message), text(trial.data)});
    run(c, "DELETE FROM claims WHERE run_seq = $1 AND agent = $2 AND rep = $3",
        {num(r.i64(0, 0)), num(trial.agent), num(trial.rep)});
    return true;
  });
}

bool PgStore::finish_run(const std::string& id, const std::string& summary) {
  return transact([&](PgConnection& c) {
    return run(c,
               "UPDATE runs SET status = 'done', summary = $2, finished_at = " EFEPLAN_DBNOW
               ", updated_at = " EFEPLAN_DBNOW " WHERE id = $1 AND status = 'running'",
               {text(id), text(summary)})
               .affected() > 0;
  });
}

bool PgStore::fail_run(const std::string& id, const std::string& status,
                       const std::string& reason, const std::string& message) {
  return transact([&](PgConnection& c) {
    // Claims first (the lock order): no server claims or records its
    // trials once this commits.
    run(c,
        "DELETE FROM claims WHERE run_seq = (SELECT seq FROM runs WHERE id = $1 "
        "AND status IN ('queued', 'running'))",
        {text(id)});
    return run(c,
               "UPDATE runs SET status = $2, reason = $3, message = $4, finished_at = "
               EFEPLAN_DBNOW ", updated_at = " EFEPLAN_DBNOW
               " WHERE id = $1 AND status IN ('queued', 'running')",
               {text(id), text(status), text(reason), text(message)})
               .affected() > 0;
  });
}

bool PgStore::set_cancelled_summary(const std::string& id, const std::string& summary) {
  return transact([&](PgConnection& c) {
    return run(c,
               "UPDATE runs SET summary = $2, updated_at = " EFEPLAN_DBNOW
               " WHERE id = $1 AND status = 'cancelled'",
               {text(id), text(summary)})
               .affected() > 0;
  });
}

bool PgStore::delete_run(const std::string& id) {
  return transact([&](PgConnection& c) {
    run(c, "DELETE FROM claims WHERE run_seq = (SELECT seq FROM runs WHERE id = $1)",
        {text(id)});
    return run(c, "DELETE FROM runs WHERE id = $1", {text(id)}).affected() > 0;
  });
}

int PgStore::mark_interrupted(const std::string& message) {
  return transact([&](PgConnection& c) {
    run(c,
        "DELETE FROM claims WHERE run_seq IN (SELECT seq FROM runs WHERE status = 'running')");
    return run(c,
               "UPDATE runs SET status = 'failed', reason = 'interrupted', message = $1, "
               "finished_at = " EFEPLAN_DBNOW ", updated_at = " EFEPLAN_DBNOW
               " WHERE status = 'running'",
               {text(message)})
        .affected();
  });
}

std::optional<RunRecord> PgStore::get_run(const std::string& id) const {
  static const std::string sql = sql_with_columns("SELECT ", " FROM runs WHERE id = $1");
  return transact([&](PgConnection& c) -> std::optional<RunRecord> {
    PgResult r = run(c, sql.c_str(), {text(id)});
    if (r.rows() == 0) return std::nullopt;
    return read_run(r, 0);
  });
}

// The status ($1) and name ($2, BYTEA as stored) of a run filter, NULL for
// any: the WHERE clause list_runs() and count_runs() share.
#define EFEPLAN_PG_RUN_FILTER_WHERE \
  " WHERE ($1::text IS NULL OR status = $1) AND ($2::bytea IS NULL OR name = $2) "

namespace {
std::vector<Param> run_filter_params(const RunFilter& filter) {
  return {filter.status ? text(*filter.status) : null_param(),
          filter.name ? bytes(*filter.name) : null_param()};
}
}  // namespace

std::vector<RunRecord> PgStore::list_runs(const RunFilter& filter, int limit, int offset) const {
  return transact([&](PgConnection& c) {
    std::vector<Param> params = run_filter_params(filter);
    params.push_back(limit < 0 ? null_param() : num(limit));
    params.push_back(num(offset));
    // As SQLite's: the config reduced to {"agents": [names], "repetitions"}.
    PgResult r = run(
        c,
        // Compact, as SQLite's json_object writes it: {"agents":[...],"repetitions":N}.
        "SELECT id, name, status, completed, total, "
        "'{\"agents\":[' || COALESCE((SELECT string_agg(to_json(e.a->>'name')::text, ',' "
        "ORDER BY e.ord) FROM jsonb_array_elements(CASE WHEN "
        "jsonb_typeof(config::jsonb->'agents') = 'array' THEN config::jsonb->'agents' "
        "ELSE '[]'::jsonb END) WITH ORDINALITY AS e(a, ord)), '') || '],\"repetitions\":' || "
        "COALESCE((config::jsonb->'repetitions')::text, 'null') || '}', "
        "config_hash, summary, reason, message, created_at, started_at, finished_at, updated_at "
        "FROM runs" EFEPLAN_PG_RUN_FILTER_WHERE "ORDER BY seq DESC LIMIT $3 OFFSET $4",
        params);
    std::vector<RunRecord> out;
    out.reserve(static_cast<std::size_t>(r.rows()));
    for (int i = 0; i < r.rows(); ++i) out.push_back(read_run(r, i));
    return out;
  });
}

int64_t PgStore::count_runs(const RunFilter& filter) const {
  return transact([&](PgConnection& c) {
    return run(c, "SELECT COUNT(*) FROM runs" EFEPLAN_PG_RUN_FILTER_WHERE,
               run_filter_params(filter))
        .i64(0, 0);
  });
}
#undef EFEPLAN_PG_RUN_FILTER_WHERE

std::vector<RunRecord> PgStore::queued_runs() const {
  static const std::string sql =
      sql_with_columns("SELECT ", " FROM runs WHERE status = 'queued' ORDER BY seq ASC");
  return transact([&](PgConnection& c) {
    PgResult r = run(c, sql.c_str());
    std::vector<RunRecord> out;
    for (int i = 0; i < r.rows(); ++i) out.push_back(read_run(r, i));
    return out;
  });
}

std::map<std::string, int64_t> PgStore::count_by_status() const {
  std::map<std::string, int64_t> out{
      {kQueued, 0}, {kRunning, 0}, {kDone, 0}, {kFailed, 0}, {kCancelled, 0}};
  transact([&](PgConnection& c) {
    PgResult r = run(c, "SELECT status, COUNT(*) FROM runs GROUP BY status");
    for (int i = 0; i < r.rows(); ++i) out[r.str(i, 0)] = r.i64(i, 1);
  });
  return out;
}

namespace {

std::vector<Param> trial_filter_params(const std::string& id, const TrialFilter& filter) {
  return {text(id), filter.agent_name ? text(*filter.agent_name) : null_param(),
          filter.rep ? num(*filter.rep) : null_param()};
}

}  // namespace

std::vector<TrialRecord> PgStore::trials(const std::string& id, const TrialFilter& filter) const {
  return transact([&](PgConnection& c) {
    std::vector<Param> params = trial_filter_params(id, filter);
    params.push_back(filter.limit < 0 ? null_param() : num(filter.limit));
    params.push_back(num(filter.offset));
    PgResult r = run(c,
                     "SELECT t.agent, t.agent_name, t.rep, t.ok, t.message, t.data "
                     "FROM trials t JOIN runs r ON r.seq = t.run_seq "
                     "WHERE r.id = $1 AND ($2::text IS NULL OR t.agent_name = $2) "
                     "AND ($3::int IS NULL OR t.rep = $3) "
                     "ORDER BY t.agent, t.rep LIMIT $4 OFFSET $5",
                     params);
    std::vector<TrialRecord> out;
    std::size_t total_bytes = 0;
    for (int i = 0; i < r.rows(); ++i) {
      TrialRecord t;
      t.agent = r.i32(i, 0);
      t.agent_name = r.str(i, 1);
      t.rep = r.i32(i, 2);
      t.ok = r.boolean(i, 3);
      t.message = r.str(i, 4);
      t.data = r.str(i, 5);
      total_bytes += t.data.size();
      out.push_back(std::move(t));
      if (filter.max_bytes > 0 && total_bytes >= filter.max_bytes) break;
    }
    return out;
  });
}

int64_t PgStore::count_trials(const std::string& id, const TrialFilter& filter) const {
  return transact([&](PgConnection& c) {
    return run(c,
               "SELECT COUNT(*) FROM trials t JOIN runs r ON r.seq = t.run_seq "
               "WHERE r.id = $1 AND ($2::text IS NULL OR t.agent_name = $2) "
               "AND ($3::int IS NULL OR t.rep = $3)",
               trial_filter_params(id, filter))
        .i64(0, 0);
  });
}

int64_t PgStore::count_trials(const std::string& id) const {
  return transact([&](PgConnection& c) {
    return run(c,
               "SELECT COUNT(*) FROM trials t JOIN runs r ON r.seq = t.run_seq WHERE r.id = $1",
               {text(id)})
        .i64(0, 0);
  });
}

void PgStore::create_sweep(const std::string& id, const std::string& name,
                           const std::string& spec, const std::vector<std::string>& run_ids) {
  const std::string ids = detail::join_id_array(run_ids);
  transact([&](PgConnection& c) {
    run(c,
        "INSERT INTO sweeps (id, name, spec, run_ids, created_at) VALUES ($1, $2, $3, $4, "
        EFEPLAN_DBNOW ")",
        {text(id), bytes(name), text(spec), text(ids)});
  });
}

namespace {

Store::SweepRecord read_sweep(const PgResult& r, int row) {
  Store::SweepRecord s;
  s.id = r.str(row, 0);
  s.name = r.bytea(row, 1);
  s.spec = r.str(row, 2);
  s.run_ids = detail::split_id_array(r.str(row, 3));
  s.created_ms = r.i64(row, 4);
  return s;
}

}  // namespace

std::optional<Store::SweepRecord> PgStore::get_sweep(const std::string& id) const {
  return transact([&](PgConnection& c) -> std::optional<SweepRecord> {
    PgResult r =
        run(c, "SELECT id, name, spec, run_ids, created_at FROM sweeps WHERE id = $1", {text(id)});
    if (r.rows() == 0) return std::nullopt;
    return read_sweep(r, 0);
  });
}

std::vector<Store::SweepRecord> PgStore::list_sweeps(int limit, int offset) const {
  return transact([&](PgConnection& c) {
    PgResult r = run(c,
                     "SELECT id, name, spec, run_ids, created_at FROM sweeps ORDER BY seq DESC "
                     "LIMIT $1 OFFSET $2",
                     {limit < 0 ? null_param() : num(limit), num(offset)});
    std::vector<SweepRecord> out;
    for (int i = 0; i < r.rows(); ++i) out.push_back(read_sweep(r, i));
    return out;
  });
}

int64_t PgStore::count_sweeps() const {
  return transact(
      [](PgConnection& c) { return run(c, "SELECT COUNT(*) FROM sweeps").i64(0, 0); });
}

bool PgStore::delete_sweep(const std::string& id) {
  return transact([&](PgConnection& c) {
    return run(c, "DELETE FROM sweeps WHERE id = $1", {text(id)}).affected() > 0;
  });
}

// ---------------------------------------------------------------- agents

bool PgStore::create_agent(const AgentRecord& agent, const AgentStepRecord& first,
                           int64_t max_agents) {
  const bool stored = transact([&](PgConnection& c) {
    if (max_agents > 0) {
      // Creations take turns (also on other servers), so the count holds.
      run(c, "SELECT pg_advisory_xact_lock(7302514863)");
      if (run(c, "SELECT COUNT(*) FROM agents").i64(0, 0) >= max_agents) return false;
    }
    PgResult r = run(c,
                     "WITH clock AS (SELECT " EFEPLAN_DBNOW
                     " AS t) "
                     "INSERT INTO agents (id, name, config, idx, created_at, updated_at) "
                     "VALUES ($1, $2, $3, $4, (SELECT t FROM clock), (SELECT t FROM clock)) "
                     "RETURNING seq, created_at",
                     {text(agent.id), bytes(agent.name), text(agent.config), num(agent.index)});
    if (r.i64(0, 0) > kMaxAgentSeq) {  // the transaction is rolled back
      throw PgFailure{"the store has numbered " + std::to_string(kMaxAgentSeq) + " agents", "",
                      false};
    }
    // One time for the agent and its first step (clock_timestamp() moves
    // between calls).
    run(c,
        "INSERT INTO agent_steps (agent_seq, idx, request_hash, response, record, created_at) "
        "VALUES ($1, $2, $3, $4, $5, $6)",
        {num(r.i64(0, 0)), num(first.index), text(first.request_hash), bytes(first.response),
         bytes(first.record), num(r.i64(0, 1))});
    return true;
  });
  if (stored) disk_full_ = false;
  return stored;
}

AgentWrite PgStore::record_agent_step(const std::string& id, int64_t expected_index,
                                      const AgentStepRecord& step, int64_t max_steps) {
  if (step.index > kMaxAgentIndex) {
    throw std::invalid_argument("agent step index " + std::to_string(step.index) +
                                " beyond the stores' limit");
  }
  return transact([&](PgConnection& c) {
    PgResult r = run(c,
                     "UPDATE agents SET idx = $1, updated_at = " EFEPLAN_DBNOW
                     " WHERE id = $2 AND idx = $3 RETURNING seq, updated_at",
                     {num(step.index), text(id), num(expected_index)});
    if (r.rows() == 0) {
      return run(c, "SELECT 1 FROM agents WHERE id = $1", {text(id)}).rows() > 0
                 ? AgentWrite::kConflict
                 : AgentWrite::kGone;
    }
    const int64_t seq = r.i64(0, 0);
    // The step's time is the agent's new updated_at, read back: a second
    // clock_timestamp() could fall in the next millisecond.
    run(c,
        "INSERT INTO agent_steps (agent_seq, idx, request_hash, response, record, created_at) "
        "VALUES ($1, $2, $3, $4, $5, $6)",
        {num(seq), num(step.index), text(step.request_hash), bytes(step.response),
         bytes(step.record), num(r.i64(0, 1))});
    if (max_steps > 0 && step.index >= max_steps) {  // else all its steps fit
      const int64_t first =
          run(c, "SELECT MIN(idx) FROM agent_steps WHERE agent_seq = $1", {num(seq)}).i64(0, 0);
      if (const int64_t upto = prune_through(first, step.index, max_steps); upto >= 0) {
        run(c, "DELETE FROM agent_steps WHERE agent_seq = $1 AND idx <= $2", {num(seq), num(upto)});
      }
    }
    return AgentWrite::kStored;
  });
}

namespace {

// Columns: id, name, config, index, steps stored, created, updated, and
// when `full` the last step's request hash, response, record and time.
AgentRecord read_agent(const PgResult& r, int row, bool full) {
  AgentRecord a;
  a.id = r.str(row, 0);
  a.name = r.bytea(row, 1);
  a.index = r.i64(row, 3);
  a.steps_stored = r.i64(row, 4);
  a.created_ms = r.i64(row, 5);
  a.updated_ms = r.i64(row, 6);
  if (full) {
    a.config = r.str(row, 2);
    a.last.index = a.index;
    a.last.request_hash = r.str(row, 7);
    a.last.response = r.bytea(row, 8);
    a.last.record = r.bytea(row, 9);
    a.last.created_ms = r.i64(row, 10);
  }
  return a;
}

AgentStepRecord read_agent_step(const PgResult& r, int row) {
  AgentStepRecord s;
  s.index = r.i64(row, 0);
  s.request_hash = r.str(row, 1);
  s.response = r.bytea(row, 2);
  s.record = r.bytea(row, 3);
  s.created_ms = r.i64(row, 4);
  return s;
}

}  // namespace

std::optional<AgentRecord> PgStore::get_agent(const std::string& id) const {
  return transact([&](PgConnection& c) -> std::optional<AgentRecord> {
    PgResult r = run(c,
                     "SELECT a.id, a.name, a.config, a.idx, (SELECT COUNT(*) FROM "
                     "agent_steps s WHERE s.agent_seq = a.seq), a.created_at, a.updated_at, "
                     "l.request_hash, l.response, l.record, l.created_at FROM agents a JOIN "
                     "agent_steps l ON l.agent_seq = a.seq AND l.idx = a.idx WHERE a.id = $1",
                     {text(id)});
    if (r.rows() == 0) return std::nullopt;
    return read_agent(r, 0, true);
  });
}

std::vector<AgentRecord> PgStore::list_agents(int limit, int offset) const {
  return transact([&](PgConnection& c) {
    PgResult r = run(c,
                     "SELECT a.id, a.name, '', a.idx, (SELECT COUNT(*) FROM agent_steps s "
                     "WHERE s.agent_seq = a.seq), a.created_at, a.updated_at FROM agents a "
                     "ORDER BY a.seq DESC LIMIT $1 OFFSET $2",
                     {limit < 0 ? null_param() : num(limit), num(offset)});
    std::vector<AgentRecord> out;
    for (int i = 0; i < r.rows(); ++i) out.push_back(read_agent(r, i, false));
    return out;
  });
}

int64_t PgStore::count_agents() const {
  return transact(
      [](PgConnection& c) { return run(c, "SELECT COUNT(*) FROM agents").i64(0, 0); });
}

bool PgStore::delete_agent(const std::string& id) {
  return transact([&](PgConnection& c) {
    return run(c, "DELETE FROM agents WHERE id = $1", {text(id)}).affected() > 0;
  });
}

std::optional<AgentStepRecord> PgStore::agent_step(const std::string& id, int64_t index) const {
  return transact([&](PgConnection& c) -> std::optional<AgentStepRecord> {
    PgResult r = run(c,
                     "SELECT s.idx, s.request_hash, s.response, s.record, s.created_at FROM "
                     "agent_steps s JOIN agents a ON a.seq = s.agent_seq WHERE a.id = $1 AND "
                     "s.idx = $2",
                     {text(id), num(index)});
    if (r.rows() == 0) return std::nullopt;
    return read_agent_step(r, 0);
  });
}

std::vector<AgentStepRecord> PgStore::agent_steps(const std::string& id, int limit,
                                                  int offset) const {
  return transact([&](PgConnection& c) {
    PgResult r = run(c,
                     "SELECT s.idx, s.request_hash, s.response, s.record, s.created_at FROM "
                     "agent_steps s JOIN agents a ON a.seq = s.agent_seq WHERE a.id = $1 "
                     "ORDER BY s.idx LIMIT $2 OFFSET $3",
                     {text(id), num(limit), num(offset)});
    std::vector<AgentStepRecord> out;
    for (int i = 0; i < r.rows(); ++i) out.push_back(read_agent_step(r, i));
    return out;
  });
}

bool PgStore::ping() const {
  try {
    auto c = acquire();
    PgResult r = run(*c, "SELECT 1");
    const bool ok = r.rows() == 1 && r.i32(0, 0) == 1;
    give_back(std::move(c));
    return ok;
  } catch (const PgFailure&) {
    return false;
  }
}

int PgStore::schema_version() const {
  return transact(
      [](PgConnection& c) { return run(c, "SELECT version FROM efeplan_schema").i32(0, 0); });
}

std::optional<Claim> PgStore::claim(const std::string& owner, int lease_ms) {
  return transact([&](PgConnection& c) -> std::optional<Claim> {
    PgResult r = run(c,
                     "WITH pick AS (SELECT c.run_seq, c.agent, c.rep FROM claims c "
                     "JOIN runs r ON r.seq = c.run_seq "
                     "WHERE r.status IN ('queued', 'running') "
                     "AND (c.owner IS NULL OR c.lease_until < " EFEPLAN_DBNOW ") "
                     "ORDER BY c.run_seq, c.rep, c.agent LIMIT 1 FOR UPDATE OF c SKIP LOCKED) "
                     "UPDATE claims c SET owner = $1, lease_until = " EFEPLAN_DBNOW
                     " + $2, attempts = c.attempts + 1 FROM pick "
                     "WHERE c.run_seq = pick.run_seq AND c.agent = pick.agent "
                     "AND c.rep = pick.rep RETURNING c.run_seq, c.agent, c.rep",
                     {text(owner), num(lease_ms)});
    if (r.rows() == 1) {
      const int64_t seq = r.i64(0, 0);
      run(c,
          "UPDATE runs SET status = 'running', started_at = " EFEPLAN_DBNOW
          ", updated_at = " EFEPLAN_DBNOW " WHERE seq = $1 AND status = 'queued'",
          {num(seq)});
      PgResult run_row = run(c, "SELECT id, config, total FROM runs WHERE seq = $1", {num(seq)});
      Claim out;
      out.run_id = run_row.str(0, 0);
      out.config = run_row.str(0, 1);
      out.total = run_row.i32(0, 2);
      out.agent = r.i32(0, 1);
      out.rep = r.i32(0, 2);
      return out;
    }
    // Nothing to simulate: a run whose trials are all stored but that has no
    // summary, untouched for a lease (its finisher died), is finished here.
    // updated_at moves on, so the next claimer leaves it alone for a lease.
    PgResult f = run(c,
                     "UPDATE runs SET updated_at = " EFEPLAN_DBNOW " WHERE seq = ("
                     "SELECT seq FROM runs r WHERE status = 'running' AND completed >= total "
                     "AND updated_at < " EFEPLAN_DBNOW " - $1 "
                     "AND NOT EXISTS (SELECT 1 FROM claims c WHERE c.run_seq = r.seq) "
                     "ORDER BY seq LIMIT 1 FOR UPDATE SKIP LOCKED) RETURNING id, config, total",
                     {num(lease_ms)});
    if (f.rows() == 0) return std::nullopt;
    Claim out;
    out.run_id = f.str(0, 0);
    out.config = f.str(0, 1);
    out.total = f.i32(0, 2);
    out.finalize = true;
    return out;
  }, Commit::kRelaxed);
}

std::vector<std::string> PgStore::renew(const std::string& owner, int lease_ms) {
  return transact([&](PgConnection& c) {
    PgResult r = run(c,
                     "UPDATE claims c SET lease_until = " EFEPLAN_DBNOW " + $2 FROM runs r "
                     "WHERE r.seq = c.run_seq AND c.owner = $1 "
                     "AND r.status IN ('queued', 'running') RETURNING r.id, c.agent, c.rep",
                     {text(owner), num(lease_ms)});
    std::vector<std::string> out;
    for (int i = 0; i < r.rows(); ++i) {
      out.push_back(r.str(i, 0) + "/" + r.str(i, 1) + "/" + r.str(i, 2));
    }
    return out;
  }, Commit::kRelaxed);
}

Recorded PgStore::record_claimed(const std::string& owner, const std::string& run_id,
                                 const TrialRecord& trial) {
  Recorded out = transact([&](PgConnection& c) {
    Recorded rec;
    PgResult held = run(c,
                        "DELETE FROM claims c USING runs r WHERE r.seq = c.run_seq "
                        "AND r.id = $1 AND c.agent = $2 AND c.rep = $3 AND c.owner = $4 "
                        "AND r.status = 'running' RETURNING r.seq",
                        {text(run_id), num(trial.agent), num(trial.rep), text(owner)});
    if (held.rows() == 0) return rec;  // taken over, or the run stopped
    const int64_t seq = held.i64(0, 0);
    run(c,
        "INSERT INTO trials (run_seq, agent, agent_name, rep, ok, message, data, created_at) "
        "VALUES ($1, $2, $3, $4, $5, $6, $7, " EFEPLAN_DBNOW ") ON CONFLICT DO NOTHING",
        {num(seq), num(trial.agent), text(trial.agent_name), num(trial.rep),
         text(trial.ok ? "true" : "false"), text(trial.message), text(trial.data)});
    PgResult p = run(c,
                     "UPDATE runs SET completed = completed + 1, updated_at = " EFEPLAN_DBNOW
                     " WHERE seq = $1 RETURNING completed, total",
                     {num(seq)});
    rec.stored = true;
    rec.completed = p.i32(0, 0);
    rec.total = p.i32(0, 1);
    return rec;
  }, Commit::kRelaxed);
  if (out.stored) disk_full_ = false;
  return out;
}

void PgStore::release(const std::string& owner, const std::string& run_id, int agent, int rep) {
  transact([&](PgConnection& c) {
    run(c,
        "UPDATE claims SET owner = NULL, lease_until = NULL WHERE run_seq = "
        "(SELECT seq FROM runs WHERE id = $1) AND agent = $2 AND rep = $3 AND owner = $4",
        {text(run_id), num(agent), num(rep), text(owner)});
  }, Commit::kRelaxed);
}

}  // namespace efeplan::server
