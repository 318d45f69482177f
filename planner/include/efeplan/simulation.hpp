// Closed-loop simulation and Monte Carlo experiments (Section 5).
//
// A trial: the true system (its own model, process noise e ~ N(0, Q) and
// measurement noise v ~ N(0, R) from a seeded generator) starts at
// initial_state; the agent holds a Gaussian belief. Every step the agent plans
// a control sequence from its belief, applies the first control, the true
// state moves and is measured, and the agent filters (predict + correct).
//
// Monte Carlo: repetition r of every agent uses the same noise stream
// (derive_seed(seed, r)): common random numbers, so agents are compared on
// the same draws. Work is spread over threads per (agent, repetition); each
// trial depends only on its seed, so results are bit-for-bit the same for
// any thread count.
#pragma once

#include <array>
#include <atomic>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "efeplan/efe.hpp"
#include "efeplan/planner.hpp"

namespace efeplan {

struct Agent {
  std::string name;
  Objective objective;
  Approximation filter = Approximation::kET2;
  UtParams filter_ut;
};

enum class WarmStart {
  kZeros,  // every step starts from zero controls (the paper's companion code)
  kShift,  // receding horizon: the previous plan shifted by one step
};

struct Scenario {
  Model model;                     // the agent's model
  std::optional<Model> true_model; // the simulated system, when it differs
  StateVec initial_state;
  Gaussian initial_belief;
  Goal goal;                       // the EFE agents' goal prior
  PointVec goal_position = PointVec::Zero(2);  // where final distances are measured from
  int steps = 30;
  PlanOptions plan;                // horizon, bounds, solver
  WarmStart warm_start = WarmStart::kZeros;
  double lost_threshold = 0.5;     // estimation error that counts as lost track

  [[nodiscard]] const Model& truth() const { return true_model ? *true_model : model; }
  [[nodiscard]] Status validate() const;
};

struct Trial {
  std::vector<StateVec> true_states;   // steps + 1, x_0 first
  std::vector<ObsVec> observations;    // steps
  std::vector<ControlVec> controls;    // steps
  std::vector<Gaussian> estimates;     // steps + 1, the prior first
  std::vector<Eigen::MatrixXd> planned;  // steps, horizon x D_x planned means
  std::vector<SolverStatus> solver_status;
  std::vector<std::string> plan_errors;  // per step: empty, or why there was no plan
  std::vector<double> plan_ms;
  std::vector<int> evaluations;
  Status status;        // not ok if the trial stopped early (filter failure, cancel)
  int completed_steps = 0;
};

// Run one trial with noise from `seed`.
Status simulate_trial(const Scenario& scenario, const Agent& agent, uint64_t seed, Trial& out,
                      const std::atomic<bool>* cancel = nullptr);

struct AgentSummary {
  std::string name;
  int repetitions = 0;
  int failed_trials = 0;          // stopped early (not counted as lost)
  double final_distance_mean = 0, final_distance_se = 0;
  double min_station_distance_mean = 0, min_station_distance_se = 0;
  double estimation_error_mean = 0, estimation_error_se = 0;
  double lost_fraction = 0;       // trials that lost track or failed
  bool has_stations = true;       // min_station_distance is defined (not for `position`)
  // With keep-out disks (scenario.plan.keep_out): the share of repetitions
  // whose true position ever entered a disk (x_0 included).
  bool has_keep_out = false;
  double collision_fraction = 0;
  double plan_ms_median = 0, plan_ms_p90 = 0, plan_ms_max = 0;
  double evaluations_mean = 0;
  int unusable_plans = 0;         // planning steps with no plan (zero control applied)
  // Planning steps by solver status, indexed by SolverStatus.
  std::array<int, kNumSolverStatuses> solver_status_counts{};
  // Figure 3: per step (steps + 1 rows), mean and standard error of the true
  // and estimated positions over repetitions (2 columns each).
  Eigen::MatrixXd true_mean, true_se, estimate_mean, estimate_se;
};

AgentSummary summarize(const Scenario& scenario, const std::string& name,
                       const std::vector<Trial>& trials);

struct MonteCarloOptions {
  int repetitions = 100;
  uint64_t seed = 1;
  int threads = 0;  // 0: every core
  // Called from worker threads, once per finished trial (any order); must be
  // thread-safe. Returning false cancels the run.
  std::function<bool(int agent, int rep, const Trial& trial)> on_trial;
  // Set to true (by the caller, or by the run when on_trial returns false)
  // to cancel: every worker stops at its next planning evaluation.
  std::atomic<bool>* cancel = nullptr;
};

struct MonteCarloResult {
  std::vector<std::vector<Trial>> trials;  // [agent][rep]
  std::vector<AgentSummary> summaries;
};

Status run_monte_carlo(const Scenario& scenario, const std::vector<Agent>& agents,
                       const MonteCarloOptions& options, MonteCarloResult& out);

}  // namespace efeplan
