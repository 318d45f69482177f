// efeplan-demo: plans the first step of the paper's experiment with each of
// its agents and prints the plan and its expected free energy.
#include <cstdio>

#include "efeplan/planner.hpp"
#include "efeplan/presets.hpp"

int main() {
  using namespace efeplan;
  const Scenario sc = presets::kouw2024();
  for (const char* name : {"EFE1", "EFE2", "EFER", "EFEU"}) {
    const Agent agent = presets::kouw2024_agent(name);
    PlanResult r;
    const Status st = plan(sc.model, sc.initial_belief, sc.goal, agent.objective, sc.plan, r);
    if (!st.ok()) {
      std::printf("%s: %s\n", name, st.message.c_str());
      return 1;
    }
    std::printf("%s  EFE %.6f (risk %.6f, ambiguity %.6f, control %.6f)  %s, %d evaluations, %.3f ms\n",
                name, r.efe.total, r.efe.risk, r.efe.ambiguity, r.efe.control,
                solver_status_name(r.solver_status), r.evaluations, r.time_ms);
    for (int t = 0; t < r.controls.rows(); ++t) {
      const auto& m = r.efe.steps[static_cast<size_t>(t)].state.mean;
      std::printf("  t=%d  u = (%+.4f, %+.4f)  planned position (%+.4f, %+.4f)\n", t + 1,
                  r.controls(t, 0), r.controls(t, 1), m(0), m(1));
    }
  }
  return 0;
}
