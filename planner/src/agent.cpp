#include "efeplan/agent.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>
#include <vector>

namespace efeplan {

namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// The plan `controls` as it stands (clamped into the box), with its EFE
// breakdown and gradient: what a step answers when its time budget ran out
// before the solver evaluated anything. status: time_limit.
Status plan_as_is(const Model& model, const Gaussian& belief, const Goal& goal,
                  const Objective& objective, const PlanOptions& options,
                  const Eigen::MatrixXd& controls, PlanResult& out) {
  const auto t0 = Clock::now();
  EfeEvaluator ev(model, belief, goal, objective, options.horizon);
  if (!ev.status().ok()) return ev.status();
  const int du = ev.control_dim(), T = ev.horizon();
  std::vector<double> u(static_cast<std::size_t>(T) * static_cast<std::size_t>(du));
  std::vector<double> g(u.size()), lower(u.size()), upper(u.size());
  for (int t = 0; t < T; ++t) {
    for (int j = 0; j < du; ++j) {
      const auto i = static_cast<std::size_t>(t) * static_cast<std::size_t>(du) + static_cast<std::size_t>(j);
      lower[i] = options.bounds.lower(j);
      upper[i] = options.bounds.upper(j);
      u[i] = std::clamp(controls(t, j), lower[i], upper[i]);
    }
  }
  double total = 0;
  Status st = ev.evaluate(u.data(), g.data(), total);
  if (!st.ok()) return st;
  out = PlanResult{};
  out.controls.resize(T, du);
  out.gradient.resize(T, du);
  for (int t = 0; t < T; ++t) {
    for (int j = 0; j < du; ++j) {
      const auto i = static_cast<std::size_t>(t) * static_cast<std::size_t>(du) + static_cast<std::size_t>(j);
      out.controls(t, j) = u[i];
      out.gradient(t, j) = g[i];
    }
  }
  st = ev.breakdown(u.data(), out.efe);
  if (!st.ok()) return st;
  out.solver_status = SolverStatus::kTimeLimit;
  out.solver_message = "the time budget ran out before the solver could improve the plan";
  out.evaluations = 1;
  out.algorithm = options.solver.algorithm;
  out.projected_gradient_norm =
      projected_gradient_norm(u.data(), g.data(), lower.data(), upper.data(), static_cast<int>(u.size()));
  out.time_ms = ms_since(t0);
  return Status::Ok();
}

}  // namespace

int warm_run_cap(int n) { return 4 * n + 20; }

const char* warm_strategy_name(WarmStrategy s) {
  switch (s) {
    case WarmStrategy::kWarm: return "warm_start";
    case WarmStrategy::kWarmZeros: return "warm_start+zeros";
    case WarmStrategy::kCold: return "cold";
  }
  return "cold";
}

Status AgentConfig::validate() const {
  Status st = model.validate();
  if (!st.ok()) return st;
  st = objective.validate(model);
  if (!st.ok()) return st;
  const int dy = model.obs_dim();
  if (goal.mean.size() != dy || goal.cov.rows() != dy || goal.cov.cols() != dy) {
    return Status::Error(Code::kInvalidArgument, "goal does not match the sensor");
  }
  if (plan.horizon < 1) return Status::Error(Code::kInvalidArgument, "horizon must be >= 1");
  st = plan.bounds.validate(model.control_dim());
  if (!st.ok()) return st;
  return plan.solver.validate();
}

Status plan_warm(const Model& model, const Gaussian& belief, const Goal& goal,
                 const Objective& objective, const PlanOptions& options,
                 const Eigen::MatrixXd& previous, std::optional<double> budget_ms,
                 PlanResult& out, WarmStrategy& strategy) {
  const auto t0 = Clock::now();
  PlanOptions o = options;
  if (budget_ms) o.solver.time_limit_ms = *budget_ms;
  if (previous.size() == 0 || previous.rows() != options.horizon ||
      previous.cols() != model.control_dim()) {
    strategy = WarmStrategy::kCold;
    const Status cold = plan(model, belief, goal, objective, o, out);
    if (!cold.ok() && out.solver_status == SolverStatus::kTimeLimit) {
      // Out of time before any evaluation: the start as it stands.
      return plan_as_is(model, belief, goal, objective, o,
                        o.initial_controls ? *o.initial_controls
                                           : Eigen::MatrixXd::Zero(o.horizon, model.control_dim()),
                        out);
    }
    return cold;
  }
  const double budget = o.solver.time_limit_ms;  // 0: none
  const int budget_evals = o.solver.max_evaluations;
  // Keep-out plans are not capped: their solver's phases (feasibility, SQP,
  // augmented Lagrangian) share the caller's budget themselves.
  const int cap = options.keep_out.empty()
                      ? std::min(budget_evals, warm_run_cap(options.horizon * model.control_dim()))
                      : budget_evals;
  o.initial_controls = shift_plan(previous);
  o.solver.strategy = Strategy::kSingle;
  o.solver.max_evaluations = cap;
  strategy = WarmStrategy::kWarm;
  Status st = plan(model, belief, goal, objective, o, out);
  if (st.code == Code::kCancelled) return st;
  const bool warm_ok = st.ok();
  // The local solve ended on its own terms (the first-order conditions, or
  // its tolerances with no further progress): that is the warm plan.
  const auto settled = [](SolverStatus s) {
    return s == SolverStatus::kConverged || s == SolverStatus::kStalled ||
           s == SolverStatus::kRoundoffLimited || s == SolverStatus::kInfeasible;
  };
  if (warm_ok && settled(out.solver_status)) return st;
  // It was cut at its cap (trapped against a jump of the objective, where a
  // line search creeps for hundreds of evaluations) or failed: a second
  // solve from zeros (the cold start) with the same cap and what is left of
  // the budget, and the better plan. When the caller's own budget (time or
  // evaluations) is what ran out, the warm plan is the answer.
  const int spent = warm_ok ? out.evaluations : 0;
  const double left = budget > 0 ? budget - ms_since(t0) : 0.0;
  const bool cut_at_cap = !warm_ok || (out.solver_status == SolverStatus::kMaxEvaluations &&
                                       cap < budget_evals);
  if (!cut_at_cap || (budget > 0 && left <= 0.05) || budget_evals - spent < 1) {
    if (warm_ok) return st;
    // Out of time before the solver evaluated anything: the shifted plan
    // as it stands is the best control found.
    return plan_as_is(model, belief, goal, objective, o, *o.initial_controls, out);
  }
  PlanOptions z = o;
  z.initial_controls = Eigen::MatrixXd::Zero(options.horizon, model.control_dim());
  z.solver.max_evaluations = std::min(budget_evals - spent, cap);
  z.solver.time_limit_ms = budget > 0 ? left : 0.0;
  PlanResult cold;
  const Status st2 = plan(model, belief, goal, objective, z, cold);
  if (st2.code == Code::kCancelled) return st2;
  if (!st2.ok()) {
    if (warm_ok) return st;
    if (cold.solver_status == SolverStatus::kTimeLimit) {
      return plan_as_is(model, belief, goal, objective, o, *o.initial_controls, out);
    }
    return st2;
  }
  strategy = WarmStrategy::kWarmZeros;
  const bool cold_settled = settled(cold.solver_status);
  if (!warm_ok || cold.efe.total < out.efe.total) {
    const int evaluations = spent;
    out = std::move(cold);
    out.evaluations += evaluations;
  } else {
    out.evaluations += cold.evaluations;
  }
  out.local_solves = 2;
  out.starts = 2;
  if (out.solver_status == SolverStatus::kMaxEvaluations && out.evaluations < budget_evals) {
    // The plan returned is one cut at the cap, not at the caller's budget.
    out.solver_status = SolverStatus::kStalled;
    out.solver_message =
        cold_settled
            ? "the solve from the shifted plan was cut at its cap of " + std::to_string(cap) +
                  " evaluations; the one from zeros settled at a higher EFE; the lower plan is "
                  "returned"
            : "neither the solve from the shifted plan nor the one from zeros settled within " +
                  std::to_string(cap) + " evaluations each; the lower plan is returned";
  }
  out.time_ms = ms_since(t0);
  return Status::Ok();
}

Status agent_start(const AgentConfig& config, const Gaussian& belief, AgentState& state,
                   PlanResult& plan_out) {
  Status st = config.validate();
  if (!st.ok()) return st;
  WarmStrategy strategy = WarmStrategy::kCold;
  st = plan_warm(config.model, belief, config.goal, config.objective, config.plan,
                 Eigen::MatrixXd(), std::nullopt, plan_out, strategy);
  if (!st.ok()) return st;
  state.index = 0;
  state.belief = belief;
  state.plan = plan_out.controls;
  state.control = plan_out.controls.row(0).transpose();
  return Status::Ok();
}

Status agent_step(const AgentConfig& config, const AgentState& state, const AgentStepInput& in,
                  AgentStepResult& out, AgentState& next) {
  const auto t0 = Clock::now();
  const int du = config.model.control_dim();
  out.applied = in.control ? *in.control : state.control;
  if (out.applied.size() != du) {
    return Status::Error(Code::kInvalidArgument,
                         "control must have " + std::to_string(du) + " components", "control");
  }
  Status st = predict(config.model.dynamics, state.belief, out.applied, out.predicted);
  if (!st.ok()) {
    st.field = "control";
    return st;
  }
  Gaussian posterior = out.predicted;
  out.corrected = in.observation.has_value();
  if (out.corrected) {
    st = correct(config.model, out.predicted, *in.observation, config.filter, config.filter_ut,
                 out.correction);
    if (!st.ok()) {
      st.field = "observation";
      return st;
    }
    posterior = out.correction.posterior;
  }
  out.filter_ms = ms_since(t0);
  const auto t1 = Clock::now();
  st = plan_warm(config.model, posterior, config.goal, config.objective, config.plan, state.plan,
                 in.budget_ms, out.plan, out.strategy);
  if (!st.ok()) return st;
  out.plan_ms = ms_since(t1);
  next.index = state.index + 1;
  next.belief = posterior;
  next.plan = out.plan.controls;
  next.control = out.plan.controls.row(0).transpose();
  out.total_ms = ms_since(t0);
  return Status::Ok();
}

}  // namespace efeplan
