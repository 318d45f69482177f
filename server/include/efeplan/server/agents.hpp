// Agents as a service (api.md, "Agents: a robot in the loop"): create, step,
// read, list, history, delete, on either store.
//
// - Every acknowledged step is in the store before its answer: one
//   transaction writes the step row (the request's hash, the answer, the
//   history record, which holds the new state), conditional on the index it
//   was computed from (Store::record_agent_step).
// - Agents are kept in memory once read (their parsed config and state); a
//   step of one agent holds that agent's lock, so steps of different agents
//   run in parallel and two steps of one agent one after the other.
// - `index` (optional) must be the agent's index + 1, else 409
//   index_conflict. The same index again with the same body (its canonical
//   JSON's SHA-256) answers the stored text and changes nothing; with
//   another body it is 409. A server whose copy is stale (another server
//   stepped the agent on a shared PostgreSQL database) loses the
//   conditional write, reads the agent again and decides once more.
// - Limits: --max-agents agents (409 too_many_agents beyond), and
//   --max-agent-steps steps of history per agent (the oldest are pruned as
//   new ones are stored; the agent goes on).
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <unordered_map>

#include "efeplan/api/agents.hpp"
#include "efeplan/server/store.hpp"

namespace efeplan::server {

class AgentService {
 public:
  struct Options {
    api::Limits limits;
    int64_t max_agents = 1000;
    int64_t max_steps = 10000;
  };
  AgentService(Store& store, Options options);

  // POST /v1/agents: the answer's text ({"id", "index": 0, ...}) and its id.
  std::string create(const api::json& request, std::string& id);
  // POST /v1/agents/{id}/steps: the answer's text. Throws ApiError (404, 409,
  // 422); on any failure nothing is stored.
  std::string step(const std::string& id, const api::json& request);
  // GET /v1/agents/{id}; throws 404.
  [[nodiscard]] api::json get(const std::string& id) const;
  // GET /v1/agents, newest first.
  [[nodiscard]] api::json list(int limit, int offset) const;
  // GET /v1/agents/{id}/steps: the text of one page of the history.
  [[nodiscard]] std::string history(const std::string& id, int limit, int offset) const;
  // DELETE /v1/agents/{id}; throws 404.
  void remove(const std::string& id);

 private:
  struct Entry {
    std::mutex mutex;
    bool gone = false;
    api::AgentSpec spec;
    AgentState state;
    std::string last_hash;      // of the request of step state.index
    std::string last_response;  // its answer's text
  };
  std::shared_ptr<Entry> entry(const std::string& id);
  // Reads the agent from the store into `e` (false: there is none).
  bool load(const std::string& id, Entry& e) const;
  std::string new_id();

  Store& store_;
  Options options_;
  std::mutex cache_mutex_;
  std::unordered_map<std::string, std::shared_ptr<Entry>> cache_;
  std::mutex id_mutex_;
  std::mt19937_64 id_rng_;
};

}  // namespace efeplan::server
