// The run store: every Monte Carlo run, its normalised config (with the hash
// that identifies it), its progress, the trajectories of each finished trial
// and the summary. One interface, two implementations:
// - SqliteStore (sqlite_store.hpp): one file, the embedded default, one
//   server (--db PATH).
// - PgStore (pg_store.hpp): a PostgreSQL database shared by several servers
//   (--db postgresql://...); it is also their job queue: the trials of a run
//   are claimed one at a time with a lease (TrialLeases below).
// Both keep their schema as a numbered list of migrations, each applied in
// one transaction, and refuse a database whose version is newer than the
// build knows. Every statement is a prepared or parameterised statement with
// bound parameters; no SQL leaves the implementations.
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

// A database error; busy() is true when the lock could not be taken within
// the busy timeout, or the database cannot be reached for now (the server
// answers 503 then); disk_full() when the disk holding the database has no
// space left (the server answers 507).
class StoreError : public std::runtime_error {
 public:
  // How a PostgreSQL error is classified (SQLite's come with their code).
  enum class Kind { kOther, kBusy, kDiskFull };
  StoreError(const std::string& what, int sqlite_code, int system_errno = 0)
      : std::runtime_error(what), code_(sqlite_code), errno_(system_errno) {}
  StoreError(const std::string& what, Kind kind)
      : std::runtime_error(what), code_(0), errno_(0), kind_(kind) {}
  [[nodiscard]] int sqlite_code() const { return code_; }
  // The OS error behind an I/O error (0 when there was none).
  [[nodiscard]] int system_errno() const { return errno_; }
  [[nodiscard]] bool busy() const;
  [[nodiscard]] bool disk_full() const;

 private:
  int code_;
  int errno_;
  Kind kind_ = Kind::kOther;
};

// Both stores: 1 runs and trials (and, in PostgreSQL, the trials' claims),
// 2 sweeps, 3 agents and their steps, 4 a step writes its row only (no
// state column; answers and records as CBOR).
inline constexpr int kSchemaVersion = 4;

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
  // The trials' shape, for a store that queues them (PgStore: one claim per
  // agent and repetition). 0: one agent, `total` repetitions.
  int agents = 0;
  int repetitions = 0;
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

// --- agents (api.md "Agents: a robot in the loop") ---
// One acknowledged step (index 0: the creation): the hash of the request
// that made it, the response it was answered with (what a retry of the same
// request answers again) and the history record, both as
// api::agent_stored encodes them (CBOR; JSON text in older rows).
struct AgentStepRecord {
  int64_t index = 0;
  std::string request_hash;
  std::string response;  // api::agent_stored bytes
  std::string record;    // api::agent_stored bytes
  int64_t created_ms = 0;
};

// An agent's row: its normalised config, and its index (its last stored
// step's) and times as the stores read them; get_agent reads its last step
// with it (one statement, so that a concurrent step or pruning cannot come
// between them), whose history record holds its state (belief, last
// control, plan: api::agent_state_from_record).
struct AgentRecord {
  std::string id;
  std::string name;
  std::string config;  // JSON text
  int64_t index = 0;
  int64_t steps_stored = 0;  // rows in its history (filled by get_agent and list_agents)
  int64_t created_ms = 0;
  int64_t updated_ms = 0;  // its last step's time
  AgentStepRecord last;    // filled by get_agent
};

// The stores' limits on an agent's numbers: its seq (the order of
// creation) and its steps' indices fit SQLite's step key (store.cpp,
// migration 4), in PostgreSQL too, so that both stores take the same agents.
inline constexpr int64_t kMaxAgentSeq = 2147483647;    // 2^31 - 1
inline constexpr int64_t kMaxAgentIndex = 4294967295;  // 2^32 - 1

// Pruning of an agent's history (both stores): with its stored steps
// first..index after a step and at most `max_steps` kept (0: all), the index
// through which the oldest go, or -1. They go max(1, max_steps / 64) at a
// time, so that most steps only insert their row (a deletion that empties a
// page is several page writes): between max_steps - max_steps / 64 + 1 and
// max_steps steps stay stored, the newest always among them.
[[nodiscard]] constexpr int64_t prune_through(int64_t first, int64_t index, int64_t max_steps) {
  if (max_steps <= 0 || index - first + 1 <= max_steps) return -1;
  const int64_t batch = max_steps / 64 > 1 ? max_steps / 64 : 1;
  return index - max_steps + batch - 1;
}

// What Store::record_agent_step did.
enum class AgentWrite {
  kStored,    // the step row (and what it pruned), in one transaction
  kConflict,  // the agent's index was not the expected one: nothing written
  kGone,      // no such agent: nothing written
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

// One claimed trial (TrialLeases::claim): run `run_id`'s agent `agent`,
// repetition `rep`, under a lease held by the claimer until renewed or
// expired. finalize: no trial was left to claim, but the run has all its
// trials stored and no summary yet (its finisher died): the claimer writes
// the summary.
struct Claim {
  std::string run_id;
  std::string config;  // the run's normalised config (JSON text)
  int total = 0;
  int agent = 0;
  int rep = 0;
  bool finalize = false;
};

// What recording a claimed trial did.
struct Recorded {
  bool stored = false;  // false: the lease was lost (taken over) or the run stopped
  int completed = 0;    // the run's stored trials after this one
  int total = 0;
};

// The shared job queue of several servers (PgStore): a run's trials are rows
// claimed one at a time (FOR UPDATE SKIP LOCKED) by an owner (one server)
// with a lease; a lease that is not renewed expires and the trial goes to the
// next claimer. Lease times are the database's clock, so servers' clocks
// need not agree.
class TrialLeases {
 public:
  virtual ~TrialLeases() = default;
  // The next trial of the oldest unfinished run (repetition-major, as
  // run_monte_carlo orders them), leased to `owner` for `lease_ms`; the run
  // becomes running. nullopt: nothing to do.
  virtual std::optional<Claim> claim(const std::string& owner, int lease_ms) = 0;
  // Extends every lease `owner` holds; returns the claims it still holds as
  // "run_id/agent/rep" (a trial missing from it was taken over, or its run
  // was cancelled or deleted).
  virtual std::vector<std::string> renew(const std::string& owner, int lease_ms) = 0;
  // One transaction: the trial's row, completed += 1 and the claim released,
  // only while `owner` holds the claim and the run is running.
  virtual Recorded record_claimed(const std::string& owner, const std::string& run_id,
                                  const TrialRecord& trial) = 0;
  // Gives a claim back at once (the trial was cancelled locally).
  virtual void release(const std::string& owner, const std::string& run_id, int agent,
                       int rep) = 0;
};

class Store {
 public:
  virtual ~Store() = default;
  Store() = default;
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  // "sqlite PATH" or "postgresql HOST:PORT/DB" (never a password).
  [[nodiscard]] virtual std::string describe() const = 0;
  // The shared queue, when the store is one (PostgreSQL); nullptr for SQLite.
  virtual TrialLeases* leases() { return nullptr; }

  // --- runs ---
  virtual void create_run(const NewRun& run) = 0;
  // queued -> running; false when the run is gone or not queued.
  virtual bool mark_running(const std::string& id) = 0;
  // One transaction: the trial's row and completed += 1. False (nothing
  // written) when the run is gone or no longer running.
  virtual bool record_trial(const std::string& id, const TrialRecord& trial) = 0;
  // running -> done with the summary; false when the run is gone.
  virtual bool finish_run(const std::string& id, const std::string& summary) = 0;
  // queued/running -> failed (or cancelled) with a reason; false when the
  // run is gone or already finished.
  virtual bool fail_run(const std::string& id, const std::string& status,
                        const std::string& reason, const std::string& message) = 0;
  // cancelled with the summary of the trials it has: a run cancelled by
  // POST /v1/runs/{id}/cancel keeps what it finished. False when the run is
  // gone or not cancelled.
  virtual bool set_cancelled_summary(const std::string& id, const std::string& summary) = 0;
  // Removes the run and its trials; false when there was none.
  virtual bool delete_run(const std::string& id) = 0;
  // Start-up recovery of a single server: every run left running -> failed /
  // "interrupted". Returns how many. (A shared store does not call it: the
  // leases of a dead server expire instead.)
  virtual int mark_interrupted(const std::string& message) = 0;

  [[nodiscard]] virtual std::optional<RunRecord> get_run(const std::string& id) const = 0;
  // The runs `filter` selects, newest first. The records carry in `config`
  // only {"agents": [names], "repetitions"}, and in `summary` the headline
  // (per agent, the final and min-station distance means and standard
  // errors) when there is a summary.
  [[nodiscard]] virtual std::vector<RunRecord> list_runs(const RunFilter& filter, int limit,
                                                         int offset) const = 0;
  // How many runs `filter` selects.
  [[nodiscard]] virtual int64_t count_runs(const RunFilter& filter) const = 0;
  // Every run (no filter).
  [[nodiscard]] std::vector<RunRecord> list_runs(int limit, int offset) const {
    return list_runs(RunFilter{}, limit, offset);
  }
  [[nodiscard]] int64_t count_runs() const { return count_runs(RunFilter{}); }
  // Queued runs, oldest first, with their config (for resuming after a restart).
  [[nodiscard]] virtual std::vector<RunRecord> queued_runs() const = 0;
  [[nodiscard]] virtual std::map<std::string, int64_t> count_by_status() const = 0;
  [[nodiscard]] virtual std::vector<TrialRecord> trials(const std::string& id,
                                                        const TrialFilter& filter) const = 0;
  [[nodiscard]] virtual int64_t count_trials(const std::string& id) const = 0;
  // Trials of the run that `filter`'s agent and rep select (its limit,
  // offset and byte bound aside).
  [[nodiscard]] virtual int64_t count_trials(const std::string& id,
                                             const TrialFilter& filter) const = 0;

  // --- sweeps (api.md "Sweeps"): a sweep row and its points' run ids ---
  virtual void create_sweep(const std::string& id, const std::string& name,
                            const std::string& spec, const std::vector<std::string>& run_ids) = 0;
  // {spec, run ids in point order}; nullopt when there is none.
  struct SweepRecord {
    std::string id;
    std::string name;
    std::string spec;
    std::vector<std::string> run_ids;
    int64_t created_ms = 0;
  };
  [[nodiscard]] virtual std::optional<SweepRecord> get_sweep(const std::string& id) const = 0;
  [[nodiscard]] virtual std::vector<SweepRecord> list_sweeps(int limit, int offset) const = 0;
  [[nodiscard]] virtual int64_t count_sweeps() const = 0;
  virtual bool delete_sweep(const std::string& id) = 0;

  // --- agents ---
  // One transaction: the agent row and its step 0, unless the store holds
  // `max_agents` agents already (then false, nothing written; 0: no limit).
  virtual bool create_agent(const AgentRecord& agent, const AgentStepRecord& first,
                            int64_t max_agents) = 0;
  // One transaction, conditional on the index: the step row (index
  // step.index, at most kMaxAgentIndex) only when the agent's index is
  // expected_index, so of two racing writers, also on two servers sharing a
  // PostgreSQL database, one wins; past `max_steps` stored steps, the oldest
  // ones removed (prune_through; 0: keep all).
  virtual AgentWrite record_agent_step(const std::string& id, int64_t expected_index,
                                       const AgentStepRecord& step, int64_t max_steps) = 0;
  [[nodiscard]] virtual std::optional<AgentRecord> get_agent(const std::string& id) const = 0;
  // Newest first; the records carry no config.
  [[nodiscard]] virtual std::vector<AgentRecord> list_agents(int limit, int offset) const = 0;
  [[nodiscard]] virtual int64_t count_agents() const = 0;
  // Removes the agent and its steps; false when there was none.
  virtual bool delete_agent(const std::string& id) = 0;
  // One stored step; nullopt when the agent or the step is not stored.
  [[nodiscard]] virtual std::optional<AgentStepRecord> agent_step(const std::string& id,
                                                                  int64_t index) const = 0;
  // Its stored steps in index order from the `offset`-th stored one.
  [[nodiscard]] virtual std::vector<AgentStepRecord> agent_steps(const std::string& id, int limit,
                                                                 int offset) const = 0;

  // --- health ---
  // true when a reader can run a query.
  [[nodiscard]] virtual bool ping() const = 0;
  // true while writes that add data are refused for want of disk space.
  [[nodiscard]] virtual bool disk_full() const = 0;
  [[nodiscard]] virtual int schema_version() const = 0;

  static int64_t now_ms();
};

namespace detail {
// A JSON array of run ids (hex strings) and back, for the sweeps tables.
std::string join_id_array(const std::vector<std::string>& ids);
std::vector<std::string> split_id_array(const std::string& text);
}  // namespace detail

// Opens `db`: a postgresql:// or postgres:// URI (or "host=... dbname=..."
// with a leading "postgresql:") is a PgStore, anything else a SQLite path.
std::unique_ptr<Store> open_store(const std::string& db);
// Whether `db` names a PostgreSQL database.
bool is_postgres_uri(const std::string& db);
// `db` without its password (for logs and the start-up banner).
std::string redact_db(const std::string& db);

}  // namespace efeplan::server
