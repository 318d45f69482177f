// Wire types <-> core types: the validated readers (JSON in) and the
// canonical writers (JSON out) for every object of api.md's "Common objects".
// A reader either returns a core value that the core accepts or throws
// ApiError(422) with the pointer of the offending field. A writer produces the
// canonical form, which its reader maps back to the same core value (runs
// store their config in this form).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "efeplan/api/api.hpp"
#include "efeplan/efe.hpp"
#include "efeplan/filter.hpp"
#include "efeplan/landscape.hpp"
#include "efeplan/planner.hpp"
#include "field.hpp"
#include "plugins.hpp"

namespace efeplan {

// Canonical JSON forms of core values (found by ADL: `json j = belief;`).
void to_json(nlohmann::json& j, const Gaussian& g);
void to_json(nlohmann::json& j, const LinearDynamics& d);
void to_json(nlohmann::json& j, const Model& m);
void to_json(nlohmann::json& j, const Goal& g);
void to_json(nlohmann::json& j, const UtParams& ut);
void to_json(nlohmann::json& j, const Objective& o);
void to_json(nlohmann::json& j, const ControlBounds& b);
void to_json(nlohmann::json& j, const SolverOptions& s);

}  // namespace efeplan

namespace efeplan::api::detail {

const char* sqrt_name(UtParams::Sqrt s);               // "symmetric", "cholesky"
// The API's algorithm names (LD_TNEWTON for NLopt's LD_TNEWTON_PRECOND_RESTART).
const char* algorithm_wire_name(Algorithm a);

LinearDynamics parse_dynamics(const Field& f);
Model parse_model(const Field& f);
// N(mean, cov) over the model's state: mean D_x, cov D_x x D_x SPD.
Gaussian parse_belief(const Field& f, const Model& model);

struct GoalWire {
  Goal goal;
  std::optional<StateVec> state;  // given in the {state, cov} form
};
GoalWire parse_goal(const Field& f, const Model& model);

// `goal_state` (from a goal in the {state, cov} form) is the default goal
// state of the MPC shorthand.
Objective parse_objective(const Field& f, const Model& model, const StateVec* goal_state);
// The objective of an agent shorthand name ("EFE2"), or nullopt.
std::optional<Objective> shorthand_objective(std::string_view name, int dx);
// The agent names, from the planner's table.
std::vector<std::string> agent_names();

ControlBounds parse_bounds(const Field& f, int du);
SolverOptions parse_solver(const Field& f);
// horizon (required), control_bounds, solver, initial_controls from `request`.
PlanOptions parse_plan_options(const Field& request, const Model& model, const Limits& limits);

// A symmetric (relative 1e-9) positive definite (or, with `semidefinite`,
// positive semi-definite) n x n matrix.
StateMat state_covariance(const Field& f, int n, std::string_view what, bool semidefinite = false);
ObsMat obs_covariance(const Field& f, int n, std::string_view what);

// A failed core Status, from data the request gave, as ApiError(422) at `path`
// (503 for a cancellation).
[[noreturn]] void core_failure(const Status& s, const std::string& path, std::string_view what);

}  // namespace efeplan::api::detail
