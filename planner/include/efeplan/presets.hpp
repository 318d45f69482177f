// The paper's set-ups (see docs/paper-parameters.md for the sources).
#pragma once

#include <vector>

#include "efeplan/landscape.hpp"
#include "efeplan/simulation.hpp"

namespace efeplan::presets {

// Section 5: double integrator (dt 0.5, sigma 0.1), range-bearing station at
// the origin, rho = 1e-3, x0 = [0, -1, 0, 0], x* = [0, 1, 0, 0], m0 = x0,
// S0 = 0.5 I, goal prior N(g(x*), 0.5 I), 30 steps, horizon 5, controls in
// [-1, 1], LD_LBFGS from zeros each step, every agent filtering with ET2,
// angles in the risk as plain numbers (wrap_angles = false) as published.
Scenario kouw2024();
// EFE1, EFE2, EFER with kouw2024's eta and wrap_angles.
std::vector<Agent> kouw2024_agents();
Agent kouw2024_agent(const std::string& name);  // EFE1, EFE2, EFER, EFEU, MPC

// Section 2's example: the same robot, an MPC agent with an extended Kalman
// filter (ET1), cost diag(1, 1, 0, 0), 10 steps.
Scenario mpc_example();
Agent mpc_agent();

// Figure 2: S_t = I, R = 1e-6 I, S* = 0.5 I, x1 in [-1.5, 1.5],
// x2 in [-0.8, 2.2], 100 x 100.
struct Figure2 {
  Model model;
  Goal goal;
  StateMat cov;
  StateVec base_state;
  GridAxis x, y;
  std::vector<Objective> objectives;  // EFE1, EFER, EFE2, EFEU
};
Figure2 figure2();

}  // namespace efeplan::presets
