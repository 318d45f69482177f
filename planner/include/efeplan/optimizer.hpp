// Bound-constrained gradient-based minimisation with NLopt, with its quirks
// contained: ROUNDOFF_LIMITED keeps the best point, exceptions thrown by the
// objective never escape as "nlopt failure", a NaN or failed evaluation stops
// the solver instead of steering it, and the best finite point seen is what
// is returned. Each call builds its own nlopt::opt, so calls on different
// threads share nothing.
//
// The report is true: `converged` means that the box-constrained first-order
// (KKT) conditions hold at the returned point,
//   max_i |pg_i| <= gradient_tolerance * max(1, |f(x)|),
// with pg the projected gradient: g_i, except 0 where x_i sits on a bound
// (within 1e-9 of the box's width) and -g_i points out of the box there. Both
// sides scale with f, so the test does not change when the objective is
// multiplied by a constant. A solver that stopped for any other reason says
// why (max_evaluations, time_limit, stalled, roundoff_limited, ...).
//
// Two strategies:
//   - kSingle: one run of the chosen NLopt algorithm from x0;
//   - kAuto (the default): several deterministic starts (x0, the origin
//     projected into the box, pseudo-random points of the box from a fixed
//     seed), each polished by a restart and a fallback algorithm when it
//     stops short of the first-order conditions, then a second-order check of
//     the best point (Lanczos on Hessian-vector products from differences of
//     the exact gradient over the free variables) with an escape along a
//     direction of negative curvature and a new local solve, until the best
//     point is a local minimum or the budget is spent. Everything is
//     deterministic: the same problem gives the same point, bit for bit, on
//     any thread, unless the wall-clock limit cuts it short.
#pragma once

#include <atomic>
#include <string>
#include <vector>

#include "efeplan/types.hpp"

namespace efeplan {

enum class Algorithm { kSLSQP, kLBFGS, kMMA, kCCSAQ, kTNewton, kVar2 };
const char* algorithm_name(Algorithm a);  // "LD_SLSQP", ...
bool parse_algorithm(const std::string& name, Algorithm& out);
// The algorithms, one table: the API's name (LD_TNEWTON for NLopt's
// LD_TNEWTON_PRECOND_RESTART) and a one-line description.
struct AlgorithmInfo {
  Algorithm id;
  const char* wire_name;
  const char* description;
};
const std::vector<AlgorithmInfo>& algorithms();

enum class Strategy { kAuto, kSingle };
const char* strategy_name(Strategy s);  // "auto", "single"

struct SolverOptions {
  Strategy strategy = Strategy::kAuto;
  // The local algorithm (kAuto: the first one tried from every start).
  Algorithm algorithm = Algorithm::kLBFGS;
  int max_evaluations = 2000;        // for the whole strategy, a hard limit
  double relative_tolerance = 1e-8;  // on the objective (ftol_rel) of each local run
  double absolute_tolerance = 0.0;   // on the objective (ftol_abs), 0 = off
  double x_tolerance = 0.0;          // relative on the controls (xtol_rel), 0 = off
  double time_limit_ms = 1000.0;     // wall clock for the whole strategy, 0 = none
  // First-order test: max_i |pg_i| <= gradient_tolerance * max(1, |f|).
  double gradient_tolerance = 1e-6;
  int starts = 6;        // kAuto: pseudo-random starts beyond x0 and the origin
  int max_escapes = 4;   // kAuto: negative-curvature escapes from the best point
  // kAuto: the second-order check of the best point (false skips it, and the
  // report says `not_checked`; the keep-out solver's inner solves use this).
  bool second_order = true;
  [[nodiscard]] Status validate() const;
};

enum class SolverStatus {
  kConverged,        // the first-order conditions hold at the returned point
  kMaxEvaluations,   // the evaluation budget ran out first: best point returned
  kTimeLimit,        // the wall-clock limit: best point returned
  kRoundoffLimited,  // NLopt could not make progress for roundoff: best point returned
  kObjectiveFailed,  // an evaluation failed, threw or gave NaN: best point before it
  kCancelled,        // the caller's cancel flag
  kInvalidArgument,  // NLopt rejected the problem
  kOutOfMemory,
  kFailure,          // an unexpected error inside NLopt: the best point seen is returned
  kStalled,          // the solvers stopped (their tolerances, a failed line search)
                     // before the first-order conditions held: best point returned
  kInfeasible,       // (keep-out constraints) no plan satisfying the constraints was
                     // found: the least-violating plan is returned
};
const char* solver_status_name(SolverStatus s);  // "converged", ...
// Statuses whose best point is returned as a plan (when some evaluation gave
// a finite value): all but cancelled, invalid argument and out of memory.
bool solver_status_usable(SolverStatus s);
inline constexpr int kNumSolverStatuses = 11;
// A one-line meaning of each status, for the API's documentation.
const char* solver_status_meaning(SolverStatus s);

// What the second-order check said about the returned point.
enum class Curvature {
  kNotChecked,       // kSingle, no free variable, or the check was not reached
  kMinimum,          // no direction of negative curvature among the free variables
  kNegative,         // negative curvature found, and no escape along it lowered f
};
const char* curvature_name(Curvature c);  // "not_checked", "minimum", "negative"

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
  int evaluations = 0;     // every call of the objective
  double time_ms = 0;
  // The projected gradient's largest component at x, when the gradient is known.
  bool have_projected_gradient = false;
  double projected_gradient_norm = 0;
  std::vector<double> gradient;   // f's gradient at x, from the same evaluation (when known)
  double gradient_tolerance = 0;  // the absolute tolerance it was held to
  Curvature curvature = Curvature::kNotChecked;
  double min_curvature = 0;       // the smallest Ritz value found, when checked
  int starts = 0;                 // starts that were run
  int local_solves = 0;           // NLopt runs, restarts and fallbacks included
  int escapes = 0;                // negative-curvature escapes that lowered f
  Algorithm algorithm = Algorithm::kLBFGS;  // the local algorithm that found x
};

// Minimise f over lower <= x <= upper from x0 (clamped into the box); kAuto
// adds default_starts(x0, lower, upper, options.starts, 0).
MinimizeResult minimize(ObjectiveFunction& f, const std::vector<double>& x0,
                        const std::vector<double>& lower, const std::vector<double>& upper,
                        const SolverOptions& options, const std::atomic<bool>* cancel = nullptr);

// The same from the given starts (clamped into the box, duplicates dropped):
// kSingle uses the first only, kAuto runs them in order. The first one is
// what is returned when nothing can be evaluated.
MinimizeResult minimize(ObjectiveFunction& f, const std::vector<std::vector<double>>& starts,
                        const std::vector<double>& lower, const std::vector<double>& upper,
                        const SolverOptions& options, const std::atomic<bool>* cancel = nullptr);

// x0, the origin projected into the box, then `count` deterministic starts
// (a seed fixed by n and block): alternately a constant block repeated over
// the variables (for a control sequence with block = D_u: the same control
// at every step, on the boundary of the control box) and a uniform point of
// the box. Infinite bounds are replaced by x0 +- 1 for drawing.
std::vector<std::vector<double>> default_starts(const std::vector<double>& x0,
                                               const std::vector<double>& lower,
                                               const std::vector<double>& upper, int count,
                                               int block);

// max_i |pg_i| (see above): zero exactly at a first-order point of the box
// problem.
inline constexpr double kActiveBoundTolerance = 1e-9;
double projected_gradient_norm(const double* x, const double* g, const double* lower,
                               const double* upper, int n);

}  // namespace efeplan
