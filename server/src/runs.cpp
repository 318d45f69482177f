// Run submission, execution and reads (see runs.hpp).
#include "efeplan/server/runs.hpp"

#include <algorithm>
#include <cstdio>
#include <ctime>
#include <exception>
#include <utility>

#include "efeplan/rng.hpp"

#include "efeplan/simulation.hpp"

namespace efeplan::server {

namespace {

api::ApiError not_found(const std::string& id) {
  return {404, "not_found", "no run with id '" + id + "'", ""};
}

api::RunRecord to_wire(const RunRecord& r, bool with_config) {
  api::RunRecord w;
  w.id = r.id;
  w.name = r.name;
  w.status = r.status;
  w.created_at = format_time(r.created_ms);
  w.updated_at = format_time(r.updated_ms);
  w.completed = r.completed;
  w.total = r.total;
  w.config_hash = r.config_hash;
  // Stored text was written by api::dump, so it parses.
  w.config = with_config && !r.config.empty() ? api::json::parse(r.config) : api::json(nullptr);
  w.summary = with_config && r.summary ? api::json::parse(*r.summary) : api::json(nullptr);
  w.error = r.reason.value_or("");
  return w;
}

// Fields beyond the api layer's Run schema (additive): start and finish
// times and the failure's detail.
void add_details(api::json& j, const RunRecord& r) {
  j["started_at"] = r.started_ms ? api::json(format_time(*r.started_ms)) : api::json(nullptr);
  j["finished_at"] = r.finished_ms ? api::json(format_time(*r.finished_ms)) : api::json(nullptr);
  if (r.message) j["error_message"] = *r.message;
}

// A list item's summary headline: per agent, the final distance to the goal
// and the minimum distance to a station (mean and standard error), and the
// collision fraction of a run with keep-out disks; null while the run has
// no summary.
api::json headline(const std::optional<std::string>& summary) {
  if (!summary) return nullptr;
  const api::json s = api::json::parse(*summary, nullptr, false);
  if (!s.is_object()) return nullptr;
  api::json out = api::json::object();
  for (const auto& [agent, v] : s.items()) {
    if (!v.is_object()) continue;
    api::json h = api::json::object();
    for (const char* key : {"repetitions", "final_distance_mean", "final_distance_se",
                            "min_station_distance_mean", "min_station_distance_se"}) {
      h[key] = v.value(key, api::json(nullptr));
    }
    // Only a run with keep-out constraints has it.
    if (v.contains("collision_fraction")) h["collision_fraction"] = v["collision_fraction"];
    out[agent] = std::move(h);
  }
  return out;
}

void log_line(const std::string& text) {
  std::fprintf(stderr, "%s\n", text.c_str());
  std::fflush(stderr);
}

}  // namespace

std::string format_time(int64_t ms) {
  const auto secs = static_cast<std::time_t>(ms / 1000);
  std::tm tm{};
  gmtime_r(&secs, &tm);
  char buf[64];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900,
                tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec,
                static_cast<int>(ms % 1000));
  return buf;
}

RunService::RunService(Store& store, JobQueue& queue, Options options)
    : store_(store), queue_(queue), options_(std::move(options)), leases_(store.leases()) {
  std::random_device rd;
  std::seed_seq seq{rd(), rd(), rd(), rd(), rd(), rd(), rd(), rd()};
  id_rng_.seed(seq);
}

RunService::~RunService() { stop_cluster(); }

void RunService::start_cluster() {
  if (leases_ == nullptr || cluster_) return;
  ClusterWorkers::Options o;
  o.workers = options_.cluster_workers;
  o.lease_ms = options_.lease_ms;
  o.poll_ms = options_.poll_ms;
  o.owner = options_.owner;
  o.limits = options_.limits;
  cluster_ = std::make_unique<ClusterWorkers>(
      store_, *leases_, o,
      [this](const std::string& id, const api::RunSpec& spec) { finalize(id, spec); });
  cluster_->start();
}

std::optional<ClusterWorkers::Stats> RunService::cluster_stats() const {
  if (!cluster_) return std::nullopt;
  return cluster_->stats();
}

void RunService::stop_cluster() {
  if (cluster_) cluster_->stop();
}

void RunService::finalize(const std::string& id, const api::RunSpec& spec) {
  store_.finish_run(id, summary_from_store(id, spec));
}

std::string RunService::summary_from_store(const std::string& id,
                                           const api::RunSpec& spec) const {
  api::json summary = api::json::object();
  for (const Agent& agent : spec.agents) {
    TrialFilter f;
    f.agent_name = agent.name;
    std::vector<Trial> trials;
    for (const TrialRecord& t : store_.trials(id, f)) {
      trials.push_back(api::trial_from_json(api::json::parse(t.data)));
    }
    summary[agent.name] = api::summary_to_json(summarize(spec.scenario, agent.name, trials));
  }
  return api::dump(summary);
}

std::string RunService::new_id() {
  std::lock_guard lock(id_mutex_);
  char buf[33];
  std::snprintf(buf, sizeof buf, "%016llx%016llx", static_cast<unsigned long long>(id_rng_()),
                static_cast<unsigned long long>(id_rng_()));
  return buf;
}

api::json RunService::submit(const api::json& request) {
  auto spec = std::make_shared<const api::RunSpec>(api::parse_run(request, options_.limits));
  if (clustered()) return submit_shared(*spec, true);
  std::shared_ptr<void> ticket = take_cost(api::run_cost(*spec).evaluations);
  auto slot = queue_.reserve();
  if (!slot) {
    throw SaturatedError(
        503, "queue_full",
        "the run queue is full (" + std::to_string(queue_.capacity()) + " waiting); retry later",
        10);
  }
  const std::string id = new_id();
  NewRun row;
  row.id = id;
  row.name = spec->name;
  row.config = api::dump(spec->config);
  row.config_hash = spec->config_hash;
  row.total = static_cast<int>(spec->agents.size()) * spec->repetitions;
  row.agents = static_cast<int>(spec->agents.size());
  row.repetitions = spec->repetitions;
  store_.create_run(row);
  if (!enqueue(std::move(*slot), id, spec, std::move(ticket))) {
    store_.delete_run(id);
    throw SaturatedError(503, "shutting_down", "the server is stopping; retry later", 5);
  }
  api::json out = api::json::object();
  out["id"] = id;
  out["status"] = kQueued;
  out["config_hash"] = spec->config_hash;
  return out;
}

api::json RunService::submit_point(const api::json& request) {
  if (!clustered()) return submit(request);
  return submit_shared(api::parse_run(request, options_.limits), false);
}

api::json RunService::submit_shared(const api::RunSpec& spec, bool bounded_by_queue) {
  // The database is the queue: --queue-size bounds the runs waiting in it,
  // whichever server accepted them.
  const auto counts = bounded_by_queue ? store_.count_by_status() : std::map<std::string, int64_t>{};
  if (bounded_by_queue && counts.at(kQueued) >= static_cast<int64_t>(queue_.capacity())) {
    throw SaturatedError(503, "queue_full",
                         "the shared run queue is full (" + std::to_string(counts.at(kQueued)) +
                             " runs waiting, --queue-size " + std::to_string(queue_.capacity()) +
                             "); retry later",
                         10);
  }
  NewRun row;
  row.id = new_id();
  row.name = spec.name;
  row.config = api::dump(spec.config);
  row.config_hash = spec.config_hash;
  row.total = static_cast<int>(spec.agents.size()) * spec.repetitions;
  row.agents = static_cast<int>(spec.agents.size());
  row.repetitions = spec.repetitions;
  store_.create_run(row);
  if (cluster_) cluster_->wake();
  api::json out = api::json::object();
  out["id"] = row.id;
  out["status"] = kQueued;
  out["config_hash"] = spec.config_hash;
  return out;
}

bool RunService::enqueue(JobQueue::Reservation&& slot, const std::string& id,
                         const std::shared_ptr<const api::RunSpec>& spec,
                         std::shared_ptr<void> ticket) {
  // The ticket lives as long as the job: its cost is given back once the
  // run has executed, or when the job is dropped (deleted while queued,
  // shutdown).
  return queue_.submit(std::move(slot), id,
                       [this, id, spec, ticket = std::move(ticket)](const CancelToken& token) {
                         execute(id, *spec, token);
                         (void)ticket;  // held, not used: its release is the point
                       });
}

std::shared_ptr<void> RunService::take_cost(unsigned long long cost) {
  std::lock_guard lock(*cost_mutex_);
  const unsigned long long limit = options_.max_queued_cost;
  if (limit > 0 && *queued_cost_ > 0 && (cost > limit || *queued_cost_ > limit - cost)) {
    throw SaturatedError(
        503, "queue_full",
        "the runs queued or executing may cost " + std::to_string(*queued_cost_) +
            " step evaluations; this one's " + std::to_string(cost) +
            " would go past this server's queued cost quota of " + std::to_string(limit) +
            " (--max-queued-cost); retry once they are done",
        10);
  }
  *queued_cost_ += cost;
  // Holds the counter and its mutex, so a ticket may outlive the service.
  return {nullptr, [mutex = cost_mutex_, total = queued_cost_, cost](void*) {
            std::lock_guard l(*mutex);
            *total -= std::min(*total, cost);
          }};
}

unsigned long long RunService::queued_cost() const {
  std::lock_guard lock(*cost_mutex_);
  return *queued_cost_;
}

int RunService::resume_queued() {
  if (clustered()) return 0;  // queued runs wait in the shared store's claims
  int resumed = 0;
  for (const RunRecord& r : store_.queued_runs()) {
    std::shared_ptr<const api::RunSpec> spec;
    try {
      spec = std::make_shared<const api::RunSpec>(
          api::run_from_config(api::json::parse(r.config), options_.limits));
    } catch (const std::exception& e) {
      // e.g. the limits were lowered since the run was accepted.
      store_.fail_run(r.id, kFailed, "invalid_config", e.what());
      continue;
    }
    std::shared_ptr<void> ticket;
    try {
      ticket = take_cost(api::run_cost(*spec).evaluations);
    } catch (const SaturatedError& e) {
      store_.fail_run(r.id, kFailed, "queue_full", e.what());
      continue;
    }
    auto slot = queue_.reserve();
    if (!slot) {
      store_.fail_run(r.id, kFailed, "queue_full",
                      "the run queue was full when the server restarted");
      continue;
    }
    if (enqueue(std::move(*slot), r.id, spec, std::move(ticket))) ++resumed;
  }
  return resumed;
}

void RunService::execute(const std::string& id, const api::RunSpec& spec,
                         const CancelToken& token) {
  if (token.cancelled() || !store_.mark_running(id)) return;  // deleted meanwhile
  std::mutex error_mutex;
  std::string storage_error;
  bool disk_full = false;  // the storage error was a full disk
  bool run_gone = false;

  MonteCarloOptions mc;
  mc.repetitions = spec.repetitions;
  mc.seed = spec.seed;
  mc.threads = options_.run_threads;
  mc.cancel = token.flag();
  mc.on_trial = [&](int agent, int rep, const Trial& trial) -> bool {
    if (trial.status.code == Code::kCancelled) return false;  // not a finished trial
    TrialRecord rec;
    rec.agent = agent;
    rec.agent_name = spec.agents.at(static_cast<std::size_t>(agent)).name;
    rec.rep = rep;
    rec.ok = trial.status.ok();
    rec.message = trial.status.message;
    try {
      rec.data = api::dump(api::trial_to_json(trial));
      if (!store_.record_trial(id, rec)) {
        std::lock_guard lock(error_mutex);
        run_gone = true;
        return false;
      }
    } catch (const std::exception& e) {
      std::lock_guard lock(error_mutex);
      if (storage_error.empty()) storage_error = e.what();
      const auto* se = dynamic_cast<const StoreError*>(&e);
      disk_full = disk_full || (se != nullptr && se->disk_full());
      return false;
    }
    return token.reason() == CancelToken::Reason::kNone;
  };

  MonteCarloResult result;
  Status status;
  try {
    status = run_monte_carlo(spec.scenario, spec.agents, mc, result);
  } catch (const std::exception& e) {
    log_line("run " + id + ": the simulation threw: " + e.what());
    store_.fail_run(id, kFailed, "internal_error", "the simulation stopped unexpectedly");
    return;
  }

  switch (token.reason()) {
    case CancelToken::Reason::kShutdown:
      store_.fail_run(id, kFailed, "interrupted",
                      "the server stopped while the run was in progress");
      return;
    case CancelToken::Reason::kDeleted:
      return;  // DELETE removes the rows once this returns
    case CancelToken::Reason::kNone:
      break;
  }
  if (run_gone) return;
  if (!storage_error.empty()) {
    log_line("run " + id + ": storing a trial failed: " + storage_error);
    store_.fail_run(id, kFailed, disk_full ? "disk_full" : "storage_error",
                    disk_full ? "the database's disk is full: a trial could not be stored"
                              : "a trial could not be stored");
    return;
  }
  if (!status.ok()) {
    store_.fail_run(id, kFailed, code_name(status.code), status.message);
    return;
  }
  // From the stored trials, as on a shared store (summary_from_store): the
  // same numbers whichever path ran them.
  store_.finish_run(id, summary_from_store(id, spec));
}

api::json RunService::get(const std::string& id) const {
  auto r = store_.get_run(id);
  if (!r) throw not_found(id);
  api::json j = api::run_to_json(to_wire(*r, true));
  add_details(j, *r);
  return j;
}

api::json RunService::list(int limit, int offset) const { return list(RunFilter{}, limit, offset); }

api::json RunService::list(const RunFilter& filter, int limit, int offset) const {
  const auto rows = store_.list_runs(filter, limit, offset);
  std::vector<api::RunRecord> wire;
  wire.reserve(rows.size());
  for (const RunRecord& r : rows) wire.push_back(to_wire(r, false));
  api::json j =
      api::run_list_to_json(wire, limit, offset, static_cast<int>(store_.count_runs(filter)));
  auto& runs = j["runs"];
  for (std::size_t i = 0; i < rows.size() && i < runs.size(); ++i) {
    add_details(runs[i], rows[i]);
    // list_runs() gives {"agents": [names], "repetitions"} in place of the config.
    const api::json brief = api::json::parse(rows[i].config, nullptr, false);
    if (brief.is_object()) {
      runs[i]["agents"] = brief.value("agents", api::json::array());
      runs[i]["repetitions"] = brief.value("repetitions", api::json(nullptr));
    }
    runs[i]["headline"] = headline(rows[i].summary);
  }
  return j;
}

std::string RunService::trajectories(const std::string& id, const TrialFilter& filter) const {
  if (!store_.get_run(id)) throw not_found(id);
  std::vector<api::StoredTrial> trials;
  {
    std::vector<TrialRecord> rows = store_.trials(id, filter);
    trials.reserve(rows.size());
    for (TrialRecord& t : rows) {
      trials.push_back({std::move(t.agent_name), t.rep, std::move(t.data)});
    }
  }
  return api::trajectories_text(id, trials, filter.limit, filter.offset,
                                store_.count_trials(id, filter));
}

std::string RunService::remove(const std::string& id) {
  auto r = store_.get_run(id);
  if (!r) throw not_found(id);
  std::string before = r->status;
  if ((before == kQueued || before == kRunning) && clustered()) {
    // Claims go with the status change; this server's trials stop now, the
    // others' at their next heartbeat (their records are refused).
    store_.fail_run(id, kCancelled, "cancelled", "deleted by a client");
    if (cluster_) cluster_->cancel_run(id);
  } else if (before == kQueued || before == kRunning) {
    // Visible as cancelled while the worker reaches its next check.
    store_.fail_run(id, kCancelled, "cancelled", "deleted by a client");
    const auto result = queue_.cancel(id, options_.cancel_wait);
    if (result == JobQueue::CancelResult::kStillRunning) {
      log_line("run " + id + ": still running after the cancel wait; removing its rows anyway");
    }
  }
  if (!store_.delete_run(id)) throw not_found(id);
  return before;
}

api::json RunService::cancel(const std::string& id) {
  auto r = store_.get_run(id);
  if (!r) throw not_found(id);
  if (r->status != kQueued && r->status != kRunning) {
    throw api::ApiError(409, "run_finished",
                        "run '" + id + "' is " + r->status + " already; there is nothing to cancel",
                        "");
  }
  if (!store_.fail_run(id, kCancelled, "cancelled", "cancelled by a client")) {
    // It finished (or went) between the read and the change.
    r = store_.get_run(id);
    if (!r) throw not_found(id);
    throw api::ApiError(409, "run_finished",
                        "run '" + id + "' is " + r->status + " already; there is nothing to cancel",
                        "");
  }
  if (clustered()) {
    if (cluster_) cluster_->cancel_run(id);
  } else {
    const auto result = queue_.cancel(id, options_.cancel_wait);
    if (result == JobQueue::CancelResult::kStillRunning) {
      log_line("run " + id + ": still running after the cancel wait; its late trials are refused");
    }
  }
  // No trial is recorded once the status is cancelled, so this summary of
  // the finished ones is final.
  try {
    const api::RunSpec spec = api::run_from_config(api::json::parse(r->config), options_.limits);
    store_.set_cancelled_summary(id, summary_from_store(id, spec));
  } catch (const api::ApiError& e) {
    // A config this server's limits no longer accept: cancelled, no summary.
    log_line("run " + id + ": no summary for the cancelled run: " + e.what());
  }
  return get(id);
}

}  // namespace efeplan::server
