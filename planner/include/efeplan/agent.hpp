// A robot in the loop (api.md, "Agents"): an agent holds a model, goal,
// objective, planning options (keep-out constraints included) and the filter
// approximation of its belief update; its state is the belief, the last
// control it answered and the plan that control came from. One step takes
// the control the robot applied and (optionally) what it observed, predicts,
// corrects, and plans again warm-started from the previous plan shifted by
// one step. Steps are pure: agent_step() reads a state and writes the next
// one, so a caller can store the next state before adopting it.
#pragma once

#include <cstdint>
#include <optional>

#include "efeplan/filter.hpp"
#include "efeplan/planner.hpp"

namespace efeplan {

struct AgentConfig {
  Model model;
  Goal goal;
  Objective objective;
  PlanOptions plan;  // horizon, bounds, solver (strategy of the first plan), keep-out
  Approximation filter = Approximation::kET2;
  UtParams filter_ut;
  [[nodiscard]] Status validate() const;
};

struct AgentState {
  int64_t index = 0;          // 0 after creation, +1 per step
  Gaussian belief;            // the posterior after the last step
  ControlVec control;         // the last control answered (the plan's first row)
  Eigen::MatrixXd plan;       // horizon x D_u, the last plan
};

// How a step's plan was found.
enum class WarmStrategy {
  kWarm,       // one local solve from the shifted previous plan settled
  kWarmZeros,  // it was cut at its cap: a second solve from zeros, the better plan
  kCold,       // no previous plan (the first plan): the configured strategy
};
const char* warm_strategy_name(WarmStrategy s);  // "warm_start", "warm_start+zeros", "cold"

// The evaluations each local solve of a warm step may spend (n = horizon x
// D_u variables): 4 n + 20, above what a solve that settles needs (L-BFGS on
// the paper's robot, 4,000 steps: 99% within 43 of 60) and far below what
// one trapped against the jump of an unwrapped bearing spends (hundreds).
int warm_run_cap(int n);

struct AgentStepInput {
  // The control applied before the observation; nullopt: the agent's last
  // answered control.
  std::optional<ControlVec> control;
  // nullopt: a predict-only step (the measurement was dropped).
  std::optional<ObsVec> observation;
  // Wall-clock budget of the plan (ms); nullopt: the solver's time limit.
  // The best control found is always returned (the status says time_limit
  // when it ran out).
  std::optional<double> budget_ms;
};

struct AgentStepResult {
  ControlVec applied;          // the control the prediction used
  Gaussian predicted;
  bool corrected = false;      // an observation was given
  Correction correction;       // when corrected
  PlanResult plan;
  WarmStrategy strategy = WarmStrategy::kWarm;
  double filter_ms = 0, plan_ms = 0, total_ms = 0;
};

// The first plan from the initial belief, with the configured strategy
// (state.plan and state.control are set; index 0).
Status agent_start(const AgentConfig& config, const Gaussian& belief, AgentState& state,
                   PlanResult& plan);

// One control step from `state`: predict with the applied control, correct
// with the observation (when there is one) under config.filter, plan warm
// (see plan_warm). `next` is the state after it (index + 1). Status not ok
// (nothing in `next` is meaningful) when the filter or the planner fails.
Status agent_step(const AgentConfig& config, const AgentState& state, const AgentStepInput& in,
                  AgentStepResult& out, AgentState& next);

// The warm-started plan: one local solve (the options' algorithm, kSingle)
// from `previous` shifted by one step, within warm_run_cap evaluations
// (plans without keep-out constraints; those share the caller's budget).
// When it is cut at that cap (or fails) and the budget has time and
// evaluations left, a second solve from zeros with the same cap, and the
// better of the two (kWarmZeros). `previous` empty: the configured strategy
// from options.initial_controls (kCold).
Status plan_warm(const Model& model, const Gaussian& belief, const Goal& goal,
                 const Objective& objective, const PlanOptions& options,
                 const Eigen::MatrixXd& previous, std::optional<double> budget_ms,
                 PlanResult& out, WarmStrategy& strategy);

}  // namespace efeplan
