// Plans the first step of the paper's experiment with the EFE2 agent through
// the installed efeplan library and prints the first control.
#include <cstdio>

#include "efeplan/planner.hpp"
#include "efeplan/presets.hpp"

int main() {
  const efeplan::Scenario sc = efeplan::presets::kouw2024();
  const efeplan::Agent agent = efeplan::presets::kouw2024_agent("EFE2");
  efeplan::PlanResult r;
  const efeplan::Status st =
      efeplan::plan(sc.model, sc.initial_belief, sc.goal, agent.objective, sc.plan, r);
  if (!st.ok()) {
    std::printf("error: %s\n", st.message.c_str());
    return 1;
  }
  std::printf("first control %.6f %.6f, EFE %.6f, %s\n", r.controls(0, 0), r.controls(0, 1),
              r.efe.total, efeplan::solver_status_name(r.solver_status));
  return r.converged() ? 0 : 1;
}
