#include "efeplan/optimizer.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <nlopt.hpp>
#include <stdexcept>

namespace efeplan {

const char* algorithm_name(Algorithm a) {
  switch (a) {
    case Algorithm::kSLSQP: return "LD_SLSQP";
    case Algorithm::kLBFGS: return "LD_LBFGS";
    case Algorithm::kMMA: return "LD_MMA";
    case Algorithm::kCCSAQ: return "LD_CCSAQ";
    case Algorithm::kTNewton: return "LD_TNEWTON_PRECOND_RESTART";
    case Algorithm::kVar2: return "LD_VAR2";
  }
  return "unknown";
}

bool parse_algorithm(const std::string& name, Algorithm& out) {
  for (Algorithm a : {Algorithm::kSLSQP, Algorithm::kLBFGS, Algorithm::kMMA, Algorithm::kCCSAQ,
                      Algorithm::kTNewton, Algorithm::kVar2}) {
    if (name == algorithm_name(a)) {
      out = a;
      return true;
    }
  }
  if (name == "LD_TNEWTON") {
    out = Algorithm::kTNewton;
    return true;
  }
  return false;
}

const char* solver_status_name(SolverStatus s) {
  switch (s) {
    case SolverStatus::kConverged: return "converged";
    case SolverStatus::kMaxEvaluations: return "max_evaluations";
    case SolverStatus::kTimeLimit: return "time_limit";
    case SolverStatus::kRoundoffLimited: return "roundoff_limited";
    case SolverStatus::kObjectiveFailed: return "objective_failed";
    case SolverStatus::kCancelled: return "cancelled";
    case SolverStatus::kInvalidArgument: return "invalid_argument";
    case SolverStatus::kOutOfMemory: return "out_of_memory";
    case SolverStatus::kFailure: return "failure";
  }
  return "unknown";
}

bool solver_status_usable(SolverStatus s) {
  switch (s) {
    case SolverStatus::kConverged:
    case SolverStatus::kMaxEvaluations:
    case SolverStatus::kTimeLimit:
    case SolverStatus::kRoundoffLimited:
    case SolverStatus::kObjectiveFailed:
    case SolverStatus::kFailure:  // NLopt's generic failure (e.g. an L-BFGS line search)
      return true;
    default:
      return false;
  }
}

Status SolverOptions::validate() const {
  if (max_evaluations < 1) {
    return Status::Error(Code::kInvalidArgument, "max_evaluations must be at least 1");
  }
  if (!std::isfinite(relative_tolerance) || relative_tolerance < 0 ||
      !std::isfinite(absolute_tolerance) || absolute_tolerance < 0 ||
      !std::isfinite(x_tolerance) || x_tolerance < 0) {
    return Status::Error(Code::kInvalidArgument, "tolerances must be finite and non-negative");
  }
  if (!std::isfinite(time_limit_ms) || time_limit_ms < 0) {
    return Status::Error(Code::kInvalidArgument, "time_limit_ms must be finite and non-negative");
  }
  return Status::Ok();
}

namespace {

nlopt::algorithm to_nlopt(Algorithm a) {
  switch (a) {
    case Algorithm::kSLSQP: return nlopt::LD_SLSQP;
    case Algorithm::kLBFGS: return nlopt::LD_LBFGS;
    case Algorithm::kMMA: return nlopt::LD_MMA;
    case Algorithm::kCCSAQ: return nlopt::LD_CCSAQ;
    case Algorithm::kTNewton: return nlopt::LD_TNEWTON_PRECOND_RESTART;
    case Algorithm::kVar2: return nlopt::LD_VAR2;
  }
  return nlopt::LD_SLSQP;
}

struct Context {
  ObjectiveFunction* f = nullptr;
  nlopt::opt* opt = nullptr;
  const std::atomic<bool>* cancel = nullptr;
  std::vector<double> best_x;
  double best = std::numeric_limits<double>::infinity();
  bool have_best = false;
  bool failed = false;
  bool cancelled = false;
  bool budget_spent = false;
  int max_evaluations = 0;
  std::string failure;
  int evaluations = 0;
};

// Never lets an exception or a NaN reach NLopt: a failed evaluation stops
// the solver, and what NLopt sees is the best value so far (finite), so it
// cannot be steered by garbage while it winds down.
double callback(unsigned n, const double* x, double* grad, void* data) {
  auto* c = static_cast<Context*>(data);
  const double fallback = c->have_best ? c->best : std::numeric_limits<double>::max();
  auto stop = [&]() {
    if (grad != nullptr) std::fill(grad, grad + n, 0.0);
    c->opt->force_stop();
    return fallback;
  };
  if (c->failed || c->cancelled || c->budget_spent) return stop();
  // Some algorithms (LD_TNEWTON) ask for one evaluation past maxeval: the
  // budget is enforced here so that it is a hard limit for every algorithm.
  if (c->evaluations >= c->max_evaluations) {
    c->budget_spent = true;
    return stop();
  }
  if (c->cancel != nullptr && c->cancel->load(std::memory_order_relaxed)) {
    c->cancelled = true;
    return stop();
  }
  ++c->evaluations;
  double v = 0.0;
  try {
    v = c->f->evaluate(x, grad, static_cast<int>(n));
  } catch (const std::exception& e) {
    c->failed = true;
    c->failure = std::string("objective threw: ") + e.what();
    return stop();
  } catch (...) {
    c->failed = true;
    c->failure = "objective threw an unknown exception";
    return stop();
  }
  bool finite = std::isfinite(v);
  if (finite && grad != nullptr) {
    for (unsigned i = 0; i < n; ++i) finite = finite && std::isfinite(grad[i]);
  }
  if (!finite) {
    c->failed = true;
    c->failure = "objective returned a non-finite value or gradient";
    return stop();
  }
  if (v < c->best) {
    c->best = v;
    c->have_best = true;
    c->best_x.assign(x, x + n);
  }
  return v;
}

}  // namespace

MinimizeResult minimize(ObjectiveFunction& f, const std::vector<double>& x0,
                        const std::vector<double>& lower, const std::vector<double>& upper,
                        const SolverOptions& options, const std::atomic<bool>* cancel) {
  const auto t0 = std::chrono::steady_clock::now();
  MinimizeResult r;
  const size_t n = x0.size();
  auto finish = [&](SolverStatus s, std::string msg) {
    r.status = s;
    r.message = std::move(msg);
    r.time_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return r;
  };
  r.x = x0;
  Status st = options.validate();
  if (!st.ok()) return finish(SolverStatus::kInvalidArgument, st.message);
  if (n == 0 || lower.size() != n || upper.size() != n) {
    return finish(SolverStatus::kInvalidArgument, "bounds do not match the number of variables");
  }
  for (size_t i = 0; i < n; ++i) {
    if (!(lower[i] <= upper[i]) || !std::isfinite(x0[i])) {
      return finish(SolverStatus::kInvalidArgument, "need lower <= upper and a finite start");
    }
    r.x[i] = std::clamp(x0[i], lower[i], upper[i]);
  }
  Context ctx;
  ctx.f = &f;
  ctx.cancel = cancel;
  ctx.max_evaluations = options.max_evaluations;
  std::vector<double> x = r.x;
  SolverStatus status = SolverStatus::kFailure;
  std::string message;
  try {
    nlopt::opt opt(to_nlopt(options.algorithm), static_cast<unsigned>(n));
    ctx.opt = &opt;
    opt.set_lower_bounds(lower);
    opt.set_upper_bounds(upper);
    opt.set_maxeval(options.max_evaluations);
    if (options.relative_tolerance > 0) opt.set_ftol_rel(options.relative_tolerance);
    if (options.absolute_tolerance > 0) opt.set_ftol_abs(options.absolute_tolerance);
    if (options.x_tolerance > 0) opt.set_xtol_rel(options.x_tolerance);
    if (options.time_limit_ms > 0) opt.set_maxtime(options.time_limit_ms / 1000.0);
    if (options.algorithm == Algorithm::kLBFGS || options.algorithm == Algorithm::kVar2 ||
        options.algorithm == Algorithm::kTNewton) {
      opt.set_vector_storage(std::min<unsigned>(static_cast<unsigned>(n), 20U));
    }
    opt.set_min_objective(callback, &ctx);
    double fx = 0.0;
    const nlopt::result res = opt.optimize(x, fx);
    switch (res) {
      case nlopt::MAXEVAL_REACHED: status = SolverStatus::kMaxEvaluations; break;
      case nlopt::MAXTIME_REACHED: status = SolverStatus::kTimeLimit; break;
      default: status = SolverStatus::kConverged; break;  // SUCCESS, STOPVAL, FTOL, XTOL
    }
    message = "NLopt result " + std::to_string(static_cast<int>(res));
  } catch (const nlopt::roundoff_limited&) {
    status = SolverStatus::kRoundoffLimited;
    message = "NLopt stopped: roundoff limited progress; the best point found is returned";
  } catch (const nlopt::forced_stop&) {
    if (ctx.cancelled) {
      status = SolverStatus::kCancelled;
      message = "cancelled";
    } else if (ctx.budget_spent) {
      status = SolverStatus::kMaxEvaluations;
      message = "the evaluation budget was spent";
    } else if (ctx.failed) {
      status = SolverStatus::kObjectiveFailed;
      message = ctx.failure;
    } else {
      status = SolverStatus::kFailure;
      message = "NLopt forced stop";
    }
  } catch (const std::invalid_argument& e) {
    status = SolverStatus::kInvalidArgument;
    message = e.what();
  } catch (const std::bad_alloc&) {
    status = SolverStatus::kOutOfMemory;
    message = "out of memory";
  } catch (const std::exception& e) {
    status = ctx.failed ? SolverStatus::kObjectiveFailed : SolverStatus::kFailure;
    message = ctx.failed ? ctx.failure : e.what();
  }
  r.evaluations = ctx.evaluations;
  if (ctx.have_best) {
    r.x = ctx.best_x;
    r.value = ctx.best;
    r.have_value = true;
  }
  return finish(status, std::move(message));
}

}  // namespace efeplan
