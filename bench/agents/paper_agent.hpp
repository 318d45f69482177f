// The paper's agent as a POST /v1/agents body (kouw2024: the double
// integrator with dt 0.5, the range-bearing station, EFE2 with the plain
// bearing, T = 5, LD_LBFGS from the shifted plan, 50 ms a step): what the
// load client creates and what BM_StepJson parses.
#pragma once

namespace efeplan::bench {

inline constexpr const char* kPaperAgentRequest = R"({
 "name": "load",
 "model": {"dynamics": {"preset": "double_integrator_2d", "dt": 0.5, "sigma": [0.1, 0.1]},
           "sensor": {"type": "range_bearing", "station": [0, 0], "R": [[1e-6, 0], [0, 1e-6]]}},
 "belief": {"mean": [0, -1, 0, 0], "cov": [[0.5,0,0,0],[0,0.5,0,0],[0,0,0.5,0],[0,0,0,0.5]]},
 "goal": {"state": [0, 1, 0, 0], "cov": [[0.5, 0], [0, 0.5]]},
 "objective": {"agent": "EFE2", "wrap_angles": false},
 "horizon": 5, "control_bounds": {"lower": [-1, -1], "upper": [1, 1]},
 "solver": {"strategy": "single", "algorithm": "LD_LBFGS", "time_limit_ms": 50}})";

}  // namespace efeplan::bench
