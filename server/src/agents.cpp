// The agents service (agents.hpp).
#include "efeplan/server/agents.hpp"

#include <cstdio>
#include <string>
#include <utility>

#include "efeplan/server/runs.hpp"

namespace efeplan::server {

using api::ApiError;
using api::json;

namespace {

std::string request_hash(const json& request) { return api::sha256_hex(api::dump(request)); }

[[noreturn]] void not_found(const std::string& id) {
  throw ApiError(404, "not_found", "no agent '" + id + "'");
}

[[noreturn]] void index_conflict(int64_t current, const std::string& why) {
  throw ApiError(409, "index_conflict",
                 why + "; the agent's index is " + std::to_string(current) +
                     ", so the next step is index " + std::to_string(current + 1),
                 "/index");
}

}  // namespace

AgentService::AgentService(Store& store, Options options)
    : store_(store), options_(std::move(options)) {
  std::random_device rd;
  std::seed_seq seq{rd(), rd(), rd(), rd(), rd(), rd(), rd(), rd()};
  id_rng_.seed(seq);
}

std::string AgentService::new_id() {
  std::lock_guard lock(id_mutex_);
  char buf[33];
  std::snprintf(buf, sizeof buf, "%016llx%016llx", static_cast<unsigned long long>(id_rng_()),
                static_cast<unsigned long long>(id_rng_()));
  return buf;
}

bool AgentService::load(const std::string& id, Entry& e) const {
  const auto rec = store_.get_agent(id);
  if (!rec) return false;
  e.spec = api::agent_from_config(json::parse(rec->config), options_.limits);
  e.state = api::agent_state_from_record(api::agent_stored_json(rec->last.record));
  e.last_hash = rec->last.request_hash;
  e.last_response = api::agent_stored_text(rec->last.response);
  e.gone = false;
  return true;
}

std::shared_ptr<AgentService::Entry> AgentService::entry(const std::string& id) {
  {
    std::lock_guard lock(cache_mutex_);
    if (auto it = cache_.find(id); it != cache_.end()) return it->second;
  }
  auto e = std::make_shared<Entry>();
  if (!load(id, *e)) not_found(id);
  std::lock_guard lock(cache_mutex_);
  // Another request may have read it meanwhile: keep the first copy.
  auto [it, inserted] = cache_.emplace(id, e);
  return it->second;
}

std::string AgentService::create(const json& request, std::string& id) {
  const api::AgentSpec spec = api::parse_agent(request, options_.limits);
  AgentState state;
  PlanResult plan;
  AgentConfig first = spec.core;
  first.plan.initial_controls = spec.initial_controls;
  if (const Status st = agent_start(first, spec.initial_belief, state, plan); !st.ok()) {
    throw ApiError(422, st.code == Code::kSingularSensor ? "singular_sensor" : "plan_failed",
                   std::string("no usable first plan (solver status ") +
                       solver_status_name(plan.solver_status) + "): " + st.message,
                   "/belief");
  }
  id = new_id();
  json answer = api::agent_created_json(spec, state, plan);
  answer["id"] = id;
  answer["name"] = spec.name;
  const std::string text = api::dump(answer);
  AgentRecord row;
  row.id = id;
  row.name = spec.name;
  row.config = api::dump(spec.config);
  row.index = 0;
  AgentStepRecord step0;
  step0.index = 0;
  step0.request_hash = request_hash(request);
  step0.response = api::agent_stored(answer);
  step0.record = api::agent_stored(api::agent_created_record(spec, state, plan));
  if (!store_.create_agent(row, step0, options_.max_agents)) {
    throw ApiError(409, "too_many_agents",
                   "this server's store holds " + std::to_string(options_.max_agents) +
                       " agents, its limit (--max-agents); delete one (DELETE /v1/agents/{id}) "
                       "first");
  }
  auto e = std::make_shared<Entry>();
  e->spec = spec;
  e->state = state;
  e->last_hash = step0.request_hash;
  e->last_response = text;
  std::lock_guard lock(cache_mutex_);
  cache_[id] = std::move(e);
  return text;
}

std::string AgentService::step(const std::string& id, const json& request) {
  const std::shared_ptr<Entry> e = entry(id);
  std::lock_guard lock(e->mutex);
  if (e->gone) not_found(id);
  const api::AgentStepRequest in = api::parse_agent_step(request, e->spec);
  const std::string hash = request_hash(request);
  // The copy in memory may be stale when another server shares the store:
  // an index that does not fit it, or a lost conditional write, reads the
  // agent again once before deciding.
  const auto drop = [&] {
    e->gone = true;
    std::lock_guard cl(cache_mutex_);
    cache_.erase(id);
  };
  bool fresh = false;
  for (int attempt = 0; attempt < 3; ++attempt) {
    if (in.index && *in.index != e->state.index + 1) {
      if (!fresh) {
        fresh = true;
        if (!load(id, *e)) {
          drop();
          not_found(id);
        }
        continue;
      }
      if (*in.index == e->state.index) {
        if (hash == e->last_hash) return e->last_response;  // a retry: the stored answer
        index_conflict(e->state.index, "step " + std::to_string(*in.index) +
                                           " was taken by another request");
      }
      index_conflict(e->state.index, "index " + std::to_string(*in.index) + " does not follow");
    }
    if (e->state.index >= kMaxAgentIndex) {
      throw ApiError(409, "index_exhausted",
                     "the agent has taken " + std::to_string(e->state.index) +
                         " steps, the most an agent takes; create a new one from its belief");
    }
    AgentStepResult result;
    AgentState next;
    if (const Status st = agent_step(e->spec.core, e->state, in.input, result, next); !st.ok()) {
      api::agent_step_failure(st, result.plan, in);
    }
    const json answer = api::agent_step_json(e->spec, in, result, next);
    std::string text = api::dump(answer);
    AgentStepRecord row;
    row.index = next.index;
    row.request_hash = hash;
    row.response = api::agent_stored(answer);
    row.record = api::agent_stored(api::agent_step_record(e->spec, in, result, next));
    const AgentWrite w = store_.record_agent_step(id, e->state.index, row, options_.max_steps);
    if (w == AgentWrite::kStored) {
      e->state = std::move(next);
      e->last_hash = hash;
      e->last_response = text;
      return text;
    }
    if (w == AgentWrite::kGone || !load(id, *e)) {
      drop();
      not_found(id);
    }
    fresh = true;  // and without an index, the step applies to the state just read
  }
  index_conflict(e->state.index, "another request stepped the agent meanwhile");
}

json AgentService::get(const std::string& id) const {
  const auto rec = store_.get_agent(id);
  if (!rec) not_found(id);
  const json state =
      api::agent_state_json(api::agent_state_from_record(api::agent_stored_json(rec->last.record)));
  json out = json::object();
  out["id"] = rec->id;
  out["name"] = rec->name;
  out["index"] = rec->index;
  out["belief"] = state.at("belief");
  out["control"] = state.at("control");
  out["plan"] = state.at("plan");
  out["config"] = json::parse(rec->config);
  out["steps_stored"] = rec->steps_stored;
  out["created_at"] = format_time(rec->created_ms);
  out["updated_at"] = format_time(rec->updated_ms);
  return out;
}

json AgentService::list(int limit, int offset) const {
  json agents = json::array();
  for (const AgentRecord& r : store_.list_agents(limit, offset)) {
    json a = json::object();
    a["id"] = r.id;
    a["name"] = r.name;
    a["index"] = r.index;
    a["steps_stored"] = r.steps_stored;
    a["created_at"] = format_time(r.created_ms);
    a["updated_at"] = format_time(r.updated_ms);
    agents.push_back(std::move(a));
  }
  json out = json::object();
  out["agents"] = std::move(agents);
  out["limit"] = limit;
  out["offset"] = offset;
  const int64_t total = store_.count_agents();
  const int64_t next = static_cast<int64_t>(offset) + static_cast<int64_t>(out["agents"].size());
  out["total"] = total;
  out["next_offset"] = !out["agents"].empty() && next < total ? json(next) : json(nullptr);
  out["max_agents"] = options_.max_agents;
  return out;
}

std::string AgentService::history(const std::string& id, int limit, int offset) const {
  const auto rec = store_.get_agent(id);
  if (!rec) not_found(id);
  const auto steps = store_.agent_steps(id, limit, offset);
  // The records' JSON texts are spliced.
  std::string text = "{\"id\":" + json(id).dump() + ",\"index\":" + std::to_string(rec->index) +
                     ",\"limit\":" + std::to_string(limit) + ",\"offset\":" +
                     std::to_string(offset) + ",\"total\":" + std::to_string(rec->steps_stored) +
                     ",\"max_steps\":" + std::to_string(options_.max_steps) + ",\"next_offset\":";
  const int64_t next = static_cast<int64_t>(offset) + static_cast<int64_t>(steps.size());
  text += next < rec->steps_stored && !steps.empty() ? std::to_string(next) : "null";
  text += ",\"steps\":[";
  for (std::size_t i = 0; i < steps.size(); ++i) {
    if (i > 0) text += ',';
    text += api::agent_stored_text(steps[i].record);
  }
  text += "]}";
  return text;
}

void AgentService::remove(const std::string& id) {
  std::shared_ptr<Entry> e;
  {
    std::lock_guard lock(cache_mutex_);
    if (auto it = cache_.find(id); it != cache_.end()) e = it->second;
  }
  if (e) {
    std::lock_guard lock(e->mutex);  // after a step in progress
    const bool removed = store_.delete_agent(id);
    e->gone = true;
    {
      std::lock_guard cl(cache_mutex_);
      cache_.erase(id);
    }
    if (!removed) not_found(id);
    return;
  }
  if (!store_.delete_agent(id)) not_found(id);
}

}  // namespace efeplan::server
