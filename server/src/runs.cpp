// Run submission, execution and reads (see runs.hpp).
#include "efeplan/server/runs.hpp"

#include <algorithm>
#include <cstdio>
#include <ctime>
#include <exception>
#include <utility>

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
    : store_(store), queue_(queue), options_(options) {
  std::random_device rd;
  std::seed_seq seq{rd(), rd(), rd(), rd(), rd(), rd(), rd(), rd()};
  id_rng_.seed(seq);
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
  api::json summary = api::json::object();
  for (const AgentSummary& s : result.summaries) summary[s.name] = api::summary_to_json(s);
  store_.finish_run(id, api::dump(summary));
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
  if (before == kQueued || before == kRunning) {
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

}  // namespace efeplan::server
