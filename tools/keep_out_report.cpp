// The paper's experiment (kouw2024, 100 repetitions, seed 1) with and without
// a keep-out disk of radius 0.3 at the station (P <= 0.05 at every planned
// step): EFE1, EFER and EFE2. Prints a markdown table (final distance to the
// goal, closest approach to the station, collision fraction, planning time,
// steps answered `infeasible`) and, given a directory, writes CSV files of
// the trajectories for scripts/make-figures.sh.
//
//   efeplan-keep-out-report [dir] [repetitions] [max_probability]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "efeplan/presets.hpp"

using namespace efeplan;

int main(int argc, char** argv) {
  const std::string dir = argc > 1 ? argv[1] : "";
  const int reps = argc > 2 ? std::atoi(argv[2]) : 100;
  const double pmax = argc > 3 ? std::atof(argv[3]) : 0.05;
  char label[64];
  std::snprintf(label, sizeof label, "r = 0.3, p = %g", pmax);
  std::printf("| agent | keep-out | final distance to goal | min distance to station | "
              "collision fraction | infeasible steps | plan ms median / p90 | run s |\n");
  std::printf("|---|---|---|---|---|---|---|---|\n");
  for (bool constrained : {false, true}) {
    Scenario sc = presets::kouw2024();
    if (constrained) {
      sc.plan.keep_out.disks = {Disk{Vec2(0, 0), 0.3}};
      sc.plan.keep_out.max_probability = pmax;
    }
    MonteCarloOptions opt;
    opt.repetitions = reps;
    opt.seed = 1;
    std::vector<Agent> agents = {presets::kouw2024_agent("EFE1"), presets::kouw2024_agent("EFER"),
                                 presets::kouw2024_agent("EFE2")};
    MonteCarloResult r;
    const auto t0 = std::chrono::steady_clock::now();
    const Status st = run_monte_carlo(sc, agents, opt, r);
    const double secs =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!st.ok()) {
      std::fprintf(stderr, "run failed: %s\n", st.message.c_str());
      return 1;
    }
    for (size_t a = 0; a < agents.size(); ++a) {
      const AgentSummary& s = r.summaries[a];
      // The collision share counted here from the trials, whatever the
      // scenario's disks: the same disk for both rows.
      int hits = 0, infeasible = 0, steps = 0;
      for (const Trial& t : r.trials[a]) {
        bool hit = false;
        for (const StateVec& x : t.true_states) hit = hit || Vec2(x(0), x(1)).norm() <= 0.3;
        hits += hit ? 1 : 0;
        for (SolverStatus ss : t.solver_status) {
          ++steps;
          if (ss == SolverStatus::kInfeasible) ++infeasible;
        }
      }
      std::printf("| %s | %s | %.3f +- %.3f | %.3f +- %.3f | %d%% | %.1f%% | %.2f / %.2f | %.1f |\n",
                  s.name.c_str(), constrained ? label : "none",
                  s.final_distance_mean, s.final_distance_se, s.min_station_distance_mean,
                  s.min_station_distance_se, 100 * hits / std::max(1, reps),
                  100.0 * infeasible / std::max(1, steps), s.plan_ms_median, s.plan_ms_p90, secs);
      if (constrained && std::abs(s.collision_fraction - static_cast<double>(hits) / reps) > 1e-12) {
        std::fprintf(stderr, "collision_fraction %g disagrees with the count %d\n",
                     s.collision_fraction, hits);
        return 1;
      }
      if (dir.empty() || dir == "-") continue;
      const std::string tag = std::string(constrained ? "keepout" : "free") + "-" + s.name;
      std::FILE* f = std::fopen((dir + "/" + tag + "-trials.csv").c_str(), "w");
      if (f == nullptr) return 1;
      for (const Trial& t : r.trials[a]) {
        for (const StateVec& x : t.true_states) std::fprintf(f, "%.6f %.6f\n", x(0), x(1));
        std::fprintf(f, "\n");
      }
      std::fclose(f);
      f = std::fopen((dir + "/" + tag + "-mean.csv").c_str(), "w");
      if (f == nullptr) return 1;
      for (Eigen::Index k = 0; k < s.true_mean.rows(); ++k) {
        std::fprintf(f, "%ld %.6f %.6f\n", static_cast<long>(k), s.true_mean(k, 0), s.true_mean(k, 1));
      }
      std::fclose(f);
    }
  }
  return 0;
}
