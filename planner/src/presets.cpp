#include "efeplan/presets.hpp"

#include <stdexcept>

namespace efeplan::presets {

namespace {

Model kouw_model() {
  Model m;
  m.dynamics = double_integrator_2d(0.5, 0.1, 0.1);
  m.sensor = Sensor::range_bearing(Vec2::Zero());
  m.R = ObsMat::Identity(2, 2) * (1e-3 * 1e-3);
  return m;
}

Goal goal_at(const Model& m, const StateVec& state, double var) {
  Goal g;
  Status st = m.sensor.value(state, g.mean);
  if (!st.ok()) throw std::logic_error(st.message);
  g.cov = ObsMat::Identity(m.obs_dim(), m.obs_dim()) * var;
  return g;
}

}  // namespace

Scenario kouw2024() {
  Scenario s;
  s.model = kouw_model();
  s.initial_state = StateVec::Zero(4);
  s.initial_state(1) = -1.0;
  s.initial_belief.mean = s.initial_state;
  s.initial_belief.cov = StateMat::Identity(4, 4) * 0.5;
  StateVec goal_state = StateVec::Zero(4);
  goal_state(1) = 1.0;
  s.goal = goal_at(s.model, goal_state, 0.5);
  s.goal_position = goal_state.head<2>();
  s.steps = 30;
  s.plan.horizon = 5;
  s.plan.bounds = ControlBounds::symmetric(2, 1.0);
  // The paper's solver: one bound-constrained quasi-Newton run from zeros
  // each step (the companion code's), so the published numbers reproduce;
  // runs may ask for the default strategy ("solver": {"strategy": "auto"}).
  s.plan.solver.strategy = Strategy::kSingle;
  s.plan.solver.algorithm = Algorithm::kLBFGS;
  s.plan.solver.max_evaluations = 1000;
  s.plan.solver.relative_tolerance = 1e-8;
  // No wall-clock limit: the evaluation budget bounds the work, so runs are
  // reproducible whatever the machine's load.
  s.plan.solver.time_limit_ms = 0;
  s.warm_start = WarmStart::kZeros;
  s.lost_threshold = 0.5;
  return s;
}

Agent kouw2024_agent(const std::string& name) {
  auto o = agent_objective(name, 4);
  if (!o) throw std::invalid_argument("unknown agent " + name);
  Agent a;
  a.name = name;
  a.objective = *o;
  a.objective.control_precision = 1e-8;
  a.objective.wrap_angles = false;  // the paper's plain treatment of the bearing
  a.filter = Approximation::kET2;   // every agent filters with ET2
  if (name == "MPC") {
    a.objective.goal_state = StateVec::Zero(4);
    a.objective.goal_state(1) = 1.0;
  }
  return a;
}

std::vector<Agent> kouw2024_agents() {
  return {kouw2024_agent("EFE1"), kouw2024_agent("EFE2"), kouw2024_agent("EFER")};
}

Scenario mpc_example() {
  Scenario s = kouw2024();
  s.steps = 10;
  return s;
}

Agent mpc_agent() {
  Agent a = kouw2024_agent("MPC");
  a.filter = Approximation::kET1;  // an extended Kalman filter
  return a;
}

Figure2 figure2() {
  Figure2 f;
  f.model = kouw_model();
  f.model.R = ObsMat::Identity(2, 2) * 1e-6;
  StateVec goal_state = StateVec::Zero(4);
  goal_state(1) = 1.0;
  f.goal = goal_at(f.model, goal_state, 0.5);
  f.cov = StateMat::Identity(4, 4);
  f.base_state = StateVec::Zero(4);
  f.x = GridAxis{-1.5, 1.5, 100};
  f.y = GridAxis{-0.8, 2.2, 100};
  for (const char* name : {"EFE1", "EFER", "EFE2", "EFEU"}) {
    auto o = agent_objective(name, 4);
    o->wrap_angles = false;
    f.objectives.push_back(*o);
  }
  return f;
}

}  // namespace efeplan::presets
