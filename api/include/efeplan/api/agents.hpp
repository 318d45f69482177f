// The wire of the agents resource (api.md, "Agents: a robot in the loop"):
// the create and step requests validated into core values (422 with a JSON
// pointer), the normalised config that is stored and read back after a
// restart, the stored state, and the answers and history records. The
// server's AgentService (server/src/agents.cpp) does the bookkeeping: ids,
// the store, the index, retries, limits.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "efeplan/agent.hpp"
#include "efeplan/api/api.hpp"

namespace efeplan::api {

struct AgentSpec {
  std::string name;
  json config;  // normalised: what is stored, and what agent_from_config reads
  AgentConfig core;
  Gaussian initial_belief;
  std::optional<Eigen::MatrixXd> initial_controls;  // of the first plan only
};

// POST /v1/agents: model, belief, goal, objective, horizon, control_bounds,
// solver, constraints, filter (+ filter_ut, filter_ckf, filter_gh), name,
// initial_controls.
AgentSpec parse_agent(const json& request, const Limits& limits);
// The agent of a stored config (its normalised form).
AgentSpec agent_from_config(const json& config, const Limits& limits);

// What the caller asked to get back from a step (or the creation):
// "response": {"plan": bool, "filter": bool, "time_ms": bool} or "full".
// By default a step answers index, control and belief only.
struct AgentResponseParts {
  bool plan = false;
  bool filter = false;
  bool time_ms = false;
};

struct AgentStepRequest {
  AgentStepInput input;
  std::optional<int64_t> index;
  std::optional<StateVec> true_state;  // where the client says the robot really is
  AgentResponseParts parts;
};
// POST /v1/agents/{id}/steps: observation (absent or null: predict only),
// control (absent: the agent's last control; outside the bounds is
// allowed), index, true_state, time_budget_ms, response.
AgentStepRequest parse_agent_step(const json& request, const AgentSpec& spec);

// The state and back (numbers round-trip exactly through the text).
json agent_state_json(const AgentState& state);
AgentState agent_state_from_json(const json& state);
// The state a step left, from that step's history record (its index,
// belief, control and plan's controls): what a server that reads the agent
// again continues from.
AgentState agent_state_from_record(const json& record);

// How the stores keep a step's answer and its history record: CBOR (RFC
// 8949) of the JSON value, about half the size of its text, every number
// exact (a double is written as a double, or as a float when that is the
// same number). agent_stored_text gives the JSON text back, the same bytes
// as dump() of the value; a stored value that is JSON text already (rows
// written before the stores kept CBOR) is given back as it is.
std::string agent_stored(const json& value);
std::string agent_stored_text(const std::string& stored);
json agent_stored_json(const std::string& stored);

// The creation's answer (without "id"): {"index": 0, "belief", "control",
// "plan"} and its history record (index 0).
json agent_created_json(const AgentSpec& spec, const AgentState& state, const PlanResult& plan);
json agent_created_record(const AgentSpec& spec, const AgentState& state, const PlanResult& plan);
// A step's answer (its parts as asked) and its history record.
json agent_step_json(const AgentSpec& spec, const AgentStepRequest& request,
                     const AgentStepResult& result, const AgentState& next);
json agent_step_record(const AgentSpec& spec, const AgentStepRequest& request,
                       const AgentStepResult& result, const AgentState& next);

// A failed core step (filter or plan), from the data the request gave, as
// ApiError(422) with the pointer of the field it is about (a plan that
// fails from the new belief: the observation, or the control of a
// predict-only step).
[[noreturn]] void agent_step_failure(const Status& st, const PlanResult& plan,
                                     const AgentStepRequest& request);

}  // namespace efeplan::api
