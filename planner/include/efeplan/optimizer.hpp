// Bound-constrained gradient-based minimisation with NLopt, with its quirks
// contained: ROUNDOFF_LIMITED keeps the best point, exceptions thrown by the
// objective never escape as "nlopt failure", a NaN or failed evaluation stops
// the solver instead of steering it, and the best finite point seen is what
// is returned. Each call builds its own nlopt::opt, so calls on different
// threads share nothing.
#pragma once

#include <atomic>
#include <string>
#include <vector>

#include "efeplan/types.hpp"

namespace efeplan {

enum class Algorithm { kSLSQP, kLBFGS, kMMA, kCCSAQ, kTNewton, kVar2 };
const char* algorithm_name(Algorithm a);  // "LD_SLSQP", ...
bool parse_algorithm(const std::string& name, Algorithm& out);

struct SolverOptions {
  Algorithm algorithm = Algorithm::kSLSQP;
  int max_evaluations = 2000;
  double relative_tolerance = 1e-8;  // on the objective (ftol_rel)
  double absolute_tolerance = 0.0;   // on the objective (ftol_abs), 0 = off
  double x_tolerance = 0.0;          // relative on the controls (xtol_rel), 0 = off
  double time_limit_ms = 1000.0;     // wall clock, 0 = none
  [[nodiscard]] Status validate() const;
};

enum class SolverStatus {
  kConverged,        // a tolerance was met (or NLopt's SUCCESS)
  kMaxEvaluations,   // the evaluation budget ran out: best point returned
  kTimeLimit,        // the wall-clock limit: best point returned
  kRoundoffLimited,  // NLopt could not make progress for roundoff: best point returned
  kObjectiveFailed,  // an evaluation failed, threw or gave NaN: best point before it
  kCancelled,        // the caller's cancel flag
  kInvalidArgument,  // NLopt rejected the problem
  kOutOfMemory,
  kFailure,          // NLopt's generic failure (often an L-BFGS line search that
                     // could not progress): the best point seen is returned
};
const char* solver_status_name(SolverStatus s);  // "converged", ...
// Statuses whose best point is returned as a plan (when some evaluation gave
// a finite value): all but cancelled, invalid argument and out of memory.
bool solver_status_usable(SolverStatus s);
inline constexpr int kNumSolverStatuses = 9;

// An objective: returns f(x) and, with grad non-null, df/dx. It may throw or
// return a non-finite value; minimise() contains both.
class ObjectiveFunction {
 public:
  virtual ~ObjectiveFunction() = default;
  virtual double evaluate(const double* x, double* grad, int n) = 0;
};

struct MinimizeResult {
  std::vector<double> x;   // best finite point seen (x0 if none)
  double value = 0;        // f(x)
  bool have_value = false; // some evaluation gave a finite value
  SolverStatus status = SolverStatus::kFailure;
  std::string message;
  int evaluations = 0;
  double time_ms = 0;
};

// Minimise f over lower <= x <= upper from x0 (clamped into the box).
MinimizeResult minimize(ObjectiveFunction& f, const std::vector<double>& x0,
                        const std::vector<double>& lower, const std::vector<double>& upper,
                        const SolverOptions& options, const std::atomic<bool>* cancel = nullptr);

}  // namespace efeplan
