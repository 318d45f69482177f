// The planning-quality benchmark: the default plan of seeded random problems
// against a dense multi-start reference (problems.hpp). Prints one line per
// problem that misses and a summary: how often the default is within 1e-6
// relative of the reference, the worst gap, the statuses, the time per plan.
//
//   efeplan-plan-quality [--problems N] [--seed S] [--strategy auto|single]
//                        [--algorithm LD_SLSQP|LD_LBFGS|...] [--starts N] [--verbose]
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include "problems.hpp"

int main(int argc, char** argv) {
  using namespace efeplan;
  int problems = 240;
  uint64_t seed = 1;
  bool verbose = false;
  SolverOptions solver;  // the server's default
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> const char* {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "%s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--problems") {
      problems = std::atoi(value());
    } else if (a == "--seed") {
      seed = std::strtoull(value(), nullptr, 10);
    } else if (a == "--strategy") {
      const std::string s = value();
      solver.strategy = s == "single" ? Strategy::kSingle : Strategy::kAuto;
    } else if (a == "--algorithm") {
      if (!parse_algorithm(value(), solver.algorithm)) {
        std::fprintf(stderr, "unknown algorithm\n");
        return 2;
      }
    } else if (a == "--starts") {
      solver.starts = std::atoi(value());
    } else if (a == "--verbose") {
      verbose = true;
    } else {
      std::fprintf(stderr, "usage: %s [--problems N] [--seed S] [--strategy auto|single] "
                   "[--algorithm NAME] [--starts N] [--verbose]\n", argv[0]);
      return 2;
    }
  }
  std::printf("planning quality: %d problems, seed %llu, strategy %s, algorithm %s\n", problems,
              static_cast<unsigned long long>(seed), strategy_name(solver.strategy),
              algorithm_name(solver.algorithm));
  int within = 0, failed = 0, converged = 0, converged_false = 0;
  double worst = 0;
  std::string worst_label;
  std::vector<double> ms;
  std::map<std::string, int> statuses;
  double ref_ms = 0;
  for (int k = 0; k < problems; ++k) {
    const quality::Problem p = quality::make_problem(seed, k);
    const quality::Outcome d = quality::solve(p, solver);
    const auto t0 = std::chrono::steady_clock::now();
    const quality::Outcome r = quality::reference(p);
    ref_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    if (!d.ok || !r.ok) {
      ++failed;
      std::printf("  #%d %s: no plan (default %d, reference %d)\n", k, p.label.c_str(), d.ok, r.ok);
      continue;
    }
    ms.push_back(d.ms);
    ++statuses[solver_status_name(d.plan.solver_status)];
    if (d.plan.converged()) {
      ++converged;
      if (!(d.plan.projected_gradient_norm <= d.plan.gradient_tolerance)) ++converged_false;
    }
    const double gap = quality::relative_gap(d.efe, r.efe);
    if (gap <= 1e-6) ++within;
    if (gap > worst) {
      worst = gap;
      worst_label = "#" + std::to_string(k) + " " + p.label;
    }
    if (gap > 1e-6 || verbose) {
      std::printf("  #%d %s: default %.9g (%s, %d evals, %.3f ms) reference %.9g gap %.3g\n", k,
                  p.label.c_str(), d.efe, solver_status_name(d.plan.solver_status),
                  d.plan.evaluations, d.ms, r.efe, gap);
    }
  }
  std::sort(ms.begin(), ms.end());
  const auto q = [&](double f) { return ms.empty() ? 0.0 : ms[static_cast<size_t>(f * (ms.size() - 1))]; };
  const int solved = problems - failed;
  std::printf("within 1e-6 relative of the reference: %d of %d (%.1f%%)\n", within, solved,
              solved > 0 ? 100.0 * within / solved : 0.0);
  std::printf("worst relative gap: %.3g (%s)\n", worst, worst_label.c_str());
  std::printf("status:");
  for (const auto& [name, count] : statuses) std::printf(" %s %d", name.c_str(), count);
  std::printf("\nconverged plans whose projected gradient exceeds its tolerance: %d of %d\n",
              converged_false, converged);
  std::printf("time per default plan: median %.3f ms, p90 %.3f ms, max %.3f ms; reference %.1f ms per problem\n",
              q(0.5), q(0.9), q(1.0), problems > 0 ? ref_ms / problems : 0.0);
  std::printf("no plan: %d\n", failed);
  return 0;
}
