// The planning-quality benchmark: the default plan of seeded random problems
// against a dense multi-start reference (problems.hpp). Prints one line per
// problem that misses and a summary: how often the default is within 1e-6
// relative of the reference, the worst gap, the statuses, the time per plan.
//
//   efeplan-plan-quality [--problems N] [--seed S] [--strategy auto|single]
//                        [--algorithm LD_SLSQP|LD_LBFGS|...] [--starts N] [--verbose]
//                        [--keep-out]
//
// --keep-out: the same problems with a keep-out disk on their unconstrained
// path (keep_out.hpp), against a reference that calls NLopt's constrained
// solvers directly.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include "keep_out.hpp"
#include "problems.hpp"

namespace {

// What both versions count of the default plans: their statuses and times,
// and how they compare with the references.
struct Tally {
  int within = 0;
  double worst = 0;
  std::string worst_label;
  std::vector<double> ms;
  std::map<std::string, int> statuses;

  void count(const efeplan::quality::Outcome& d) {
    ms.push_back(d.ms);
    ++statuses[efeplan::solver_status_name(d.plan.solver_status)];
  }
  // Prints the problems that miss the reference (all with verbose).
  void compare(int k, const std::string& label, const efeplan::quality::Outcome& d,
               const efeplan::quality::Outcome& r, bool verbose) {
    const double gap = efeplan::quality::relative_gap(d.efe, r.efe);
    if (gap <= 1e-6) ++within;
    if (gap > worst) {
      worst = gap;
      worst_label = "#" + std::to_string(k) + " " + label;
    }
    if (gap > 1e-6 || verbose) {
      std::printf("  #%d %s: default %.9g (%s, %d evals, %.3f ms) reference %.9g gap %.3g\n", k,
                  label.c_str(), d.efe, efeplan::solver_status_name(d.plan.solver_status),
                  d.plan.evaluations, d.ms, r.efe, gap);
    }
  }
  void print_statuses() const {
    std::printf("status:");
    for (const auto& [name, n] : statuses) std::printf(" %s %d", name.c_str(), n);
    std::printf("\n");
  }
  void print_times(double reference_ms) {
    std::sort(ms.begin(), ms.end());
    const auto q = [&](double f) {
      return ms.empty() ? 0.0 : ms[static_cast<size_t>(f * static_cast<double>(ms.size() - 1))];
    };
    std::printf("time per default plan: median %.3f ms, p90 %.3f ms, max %.3f ms; reference %.1f ms per problem\n",
                q(0.5), q(0.9), q(1.0), reference_ms);
  }
};

// The keep-out version: the default plan of each problem against the
// reference when both found a feasible plan; how often the default answered
// `infeasible` where the reference found a feasible plan; whether every
// `converged` answer keeps its bounds (checked here from the plan's own
// per-step report and the bound recomputed by KeepOutEvaluator).
int keep_out_quality(int problems, uint64_t seed, const efeplan::SolverOptions& solver,
                     bool verbose) {
  using namespace efeplan;
  std::printf("keep-out planning quality: %d problems, seed %llu, strategy %s, algorithm %s\n",
              problems, static_cast<unsigned long long>(seed), strategy_name(solver.strategy),
              algorithm_name(solver.algorithm));
  int compared = 0, both_infeasible = 0, missed = 0, failed = 0, violating = 0;
  int augmented = 0;
  Tally tally;
  double ref_ms = 0;
  for (int k = 0; k < problems; ++k) {
    const quality::KeepOutProblem p = quality::make_keep_out_problem(seed, k);
    const quality::Outcome d = quality::solve_keep_out(p, solver);
    const auto t0 = std::chrono::steady_clock::now();
    const quality::Outcome r = quality::keep_out_reference(p);
    ref_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    if (!d.ok) {
      ++failed;
      std::printf("  #%d %s: no plan\n", k, p.label.c_str());
      continue;
    }
    tally.count(d);
    if (d.plan.outer_iterations > 0) ++augmented;
    const bool infeasible = d.plan.solver_status == SolverStatus::kInfeasible;
    if (!infeasible) {
      // Every answer that is not `infeasible` keeps every bound.
      KeepOutEvaluator kev(p.base.model.dynamics, p.base.belief, p.keep_out, p.base.horizon);
      std::vector<double> u(static_cast<size_t>(d.plan.controls.size()));
      for (int t = 0; t < d.plan.controls.rows(); ++t) {
        for (int j = 0; j < d.plan.controls.cols(); ++j) {
          u[static_cast<size_t>(t * d.plan.controls.cols() + j)] = d.plan.controls(t, j);
        }
      }
      std::vector<double> g(static_cast<size_t>(kev.num_constraints()));
      if (!kev.evaluate(u.data(), g.data()).ok() || *std::max_element(g.begin(), g.end()) > 0) {
        ++violating;
        std::printf("  #%d %s: answered %s with a bound above the limit\n", k, p.label.c_str(),
                    solver_status_name(d.plan.solver_status));
      }
    }
    if (!r.ok) {
      if (infeasible) ++both_infeasible;
      if (verbose) std::printf("  #%d %s: no feasible reference (default %s)\n", k, p.label.c_str(),
                               solver_status_name(d.plan.solver_status));
      continue;
    }
    if (infeasible) {
      ++missed;
      std::printf("  #%d %s: default infeasible, reference %.9g\n", k, p.label.c_str(), r.efe);
      continue;
    }
    ++compared;
    tally.compare(k, p.label, d, r, verbose);
  }
  std::printf("both feasible: %d; default within 1e-6 relative of the reference: %d (%.1f%%)\n",
              compared, tally.within, compared > 0 ? 100.0 * tally.within / compared : 0.0);
  std::printf("worst relative gap: %.3g (%s)\n", tally.worst, tally.worst_label.c_str());
  std::printf("default infeasible where the reference found a feasible plan: %d; both infeasible: %d\n",
              missed, both_infeasible);
  std::printf("answers other than infeasible with a bound above the limit: %d\n", violating);
  std::printf("answers that needed the augmented Lagrangian (SQP short of the KKT conditions): %d\n",
              augmented);
  tally.print_statuses();
  tally.print_times(problems > 0 ? ref_ms / problems : 0.0);
  std::printf("no plan: %d\n", failed);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace efeplan;
  int problems = 240;
  uint64_t seed = 1;
  bool verbose = false;
  bool keep_out = false;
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
    } else if (a == "--keep-out") {
      keep_out = true;
    } else {
      std::fprintf(stderr, "usage: %s [--problems N] [--seed S] [--strategy auto|single] "
                   "[--algorithm NAME] [--starts N] [--verbose] [--keep-out]\n", argv[0]);
      return 2;
    }
  }
  if (keep_out) return keep_out_quality(problems, seed, solver, verbose);
  std::printf("planning quality: %d problems, seed %llu, strategy %s, algorithm %s\n", problems,
              static_cast<unsigned long long>(seed), strategy_name(solver.strategy),
              algorithm_name(solver.algorithm));
  int failed = 0, converged = 0, converged_false = 0;
  Tally tally;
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
    tally.count(d);
    if (d.plan.converged()) {
      ++converged;
      if (!(d.plan.projected_gradient_norm <= d.plan.gradient_tolerance)) ++converged_false;
    }
    tally.compare(k, p.label, d, r, verbose);
  }
  const int solved = problems - failed;
  std::printf("within 1e-6 relative of the reference: %d of %d (%.1f%%)\n", tally.within, solved,
              solved > 0 ? 100.0 * tally.within / solved : 0.0);
  std::printf("worst relative gap: %.3g (%s)\n", tally.worst, tally.worst_label.c_str());
  tally.print_statuses();
  std::printf("converged plans whose projected gradient exceeds its tolerance: %d of %d\n",
              converged_false, converged);
  tally.print_times(problems > 0 ? ref_ms / problems : 0.0);
  std::printf("no plan: %d\n", failed);
  return 0;
}
