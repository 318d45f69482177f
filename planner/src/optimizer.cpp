#include "efeplan/optimizer.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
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

const std::vector<AlgorithmInfo>& algorithms() {
  static const std::vector<AlgorithmInfo> table = {
      {Algorithm::kLBFGS, "LD_LBFGS", "limited-memory BFGS with bound constraints (the default)"},
      {Algorithm::kSLSQP, "LD_SLSQP", "sequential least-squares quadratic programming"},
      {Algorithm::kMMA, "LD_MMA", "method of moving asymptotes"},
      {Algorithm::kCCSAQ, "LD_CCSAQ", "conservative convex separable quadratic approximations"},
      {Algorithm::kTNewton, "LD_TNEWTON",
       "preconditioned truncated Newton with restarts (NLopt's LD_TNEWTON_PRECOND_RESTART)"},
      {Algorithm::kVar2, "LD_VAR2", "shifted limited-memory variable metric, rank 2"},
  };
  return table;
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

const char* strategy_name(Strategy s) {
  switch (s) {
    case Strategy::kAuto: return "auto";
    case Strategy::kSingle: return "single";
  }
  return "unknown";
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
    case SolverStatus::kStalled: return "stalled";
    case SolverStatus::kInfeasible: return "infeasible";
  }
  return "unknown";
}

const char* solver_status_meaning(SolverStatus s) {
  switch (s) {
    case SolverStatus::kConverged:
      return "the box-constrained first-order conditions hold at the returned controls: "
             "projected_gradient_norm <= gradient_tolerance";
    case SolverStatus::kMaxEvaluations:
      return "the evaluation budget (max_evaluations) ran out before the first-order conditions "
             "held; the best point found is returned";
    case SolverStatus::kTimeLimit:
      return "the wall-clock limit (time_limit_ms) ran out before the first-order conditions "
             "held; the best point found is returned";
    case SolverStatus::kRoundoffLimited:
      return "NLopt could make no progress because of roundoff before the first-order "
             "conditions held; the best point found is returned";
    case SolverStatus::kObjectiveFailed:
      return "an evaluation failed (a non-finite value or a model error); the best point "
             "before it is returned";
    case SolverStatus::kCancelled: return "the request was cancelled; no plan";
    case SolverStatus::kInvalidArgument: return "NLopt rejected the problem; no plan";
    case SolverStatus::kOutOfMemory: return "out of memory; no plan";
    case SolverStatus::kFailure:
      return "an unexpected error inside NLopt; the best point found is returned";
    case SolverStatus::kStalled:
      return "every local solver stopped (its tolerances, a failed line search) before the "
             "first-order conditions held; the best point found is returned";
    case SolverStatus::kInfeasible:
      return "no plan satisfying the keep-out constraints was found; the least-violating plan "
             "(the smallest sum of squared violations, in standard deviations) is returned";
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
    case SolverStatus::kFailure:
    case SolverStatus::kStalled:
    case SolverStatus::kInfeasible:
      return true;
    default:
      return false;
  }
}

const char* curvature_name(Curvature c) {
  switch (c) {
    case Curvature::kNotChecked: return "not_checked";
    case Curvature::kMinimum: return "minimum";
    case Curvature::kNegative: return "negative";
  }
  return "unknown";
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
  if (!std::isfinite(gradient_tolerance) || gradient_tolerance <= 0) {
    return Status::Error(Code::kInvalidArgument, "gradient_tolerance must be finite and positive");
  }
  if (!std::isfinite(time_limit_ms) || time_limit_ms < 0) {
    return Status::Error(Code::kInvalidArgument, "time_limit_ms must be finite and non-negative");
  }
  if (starts < 0 || max_escapes < 0) {
    return Status::Error(Code::kInvalidArgument, "starts and max_escapes must be non-negative");
  }
  return Status::Ok();
}

double projected_gradient_norm(const double* x, const double* g, const double* lower,
                               const double* upper, int n) {
  double m = 0.0;
  for (int i = 0; i < n; ++i) {
    const double w = upper[i] - lower[i];
    const double eps = kActiveBoundTolerance * (std::isfinite(w) ? std::max(1.0, w) : 1.0);
    const bool held_low = x[i] <= lower[i] + eps && g[i] > 0;  // descent would leave below
    const bool held_high = x[i] >= upper[i] - eps && g[i] < 0;  // ... or above
    if (!held_low && !held_high) m = std::max(m, std::abs(g[i]));
  }
  return m;
}

namespace {

using Clock = std::chrono::steady_clock;
using VecX = Eigen::VectorXd;

nlopt::algorithm to_nlopt(Algorithm a) {
  switch (a) {
    case Algorithm::kSLSQP: return nlopt::LD_SLSQP;
    case Algorithm::kLBFGS: return nlopt::LD_LBFGS;
    case Algorithm::kMMA: return nlopt::LD_MMA;
    case Algorithm::kCCSAQ: return nlopt::LD_CCSAQ;
    case Algorithm::kTNewton: return nlopt::LD_TNEWTON_PRECOND_RESTART;
    case Algorithm::kVar2: return nlopt::LD_VAR2;
  }
  return nlopt::LD_LBFGS;
}

// A deterministic pseudo-random stream (SplitMix64): the starts and the
// Lanczos start vector depend on the problem's size only.
class SplitMix {
 public:
  explicit SplitMix(uint64_t seed) : s_(seed) {}
  double uniform() {  // [0, 1)
    uint64_t z = (s_ += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30U)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27U)) * 0x94D049BB133111EBULL;
    z ^= z >> 31U;
    return static_cast<double>(z >> 11U) * 0x1.0p-53;
  }

 private:
  uint64_t s_;
};

constexpr double kPolishRelativeTolerance = 1e-13;

// Why one local run (or a whole chain of them) ended.
enum class End {
  kFirstOrder,   // the first-order test held at its best point
  kTolerance,    // NLopt's ftol / xtol / success
  kRoundoff,
  kLineSearch,   // NLopt's generic FAILURE (usually a line search that cannot progress)
  kBudget,       // the global budget or this run's share of it
  kTime,
  kCancelled,
  kObjectiveFailed,
  kInvalid,
  kOutOfMemory,
  kUnexpected,
};

// Counts and contains every evaluation of the objective, for all the runs of
// one minimize() call.
class Evaluator {
 public:
  Evaluator(ObjectiveFunction& f, const std::vector<double>& lo, const std::vector<double>& hi,
            const SolverOptions& o, const std::atomic<bool>* cancel, Clock::time_point t0)
      : f_(f), lo_(lo), hi_(hi), n_(static_cast<int>(lo.size())), opt_(o), cancel_(cancel) {
    has_deadline_ = o.time_limit_ms > 0;
    if (has_deadline_) {
      deadline_ = t0 + std::chrono::duration_cast<Clock::duration>(
                           std::chrono::duration<double, std::milli>(o.time_limit_ms));
    }
  }

  [[nodiscard]] int n() const { return n_; }
  [[nodiscard]] int evaluations() const { return evaluations_; }
  [[nodiscard]] int remaining() const { return opt_.max_evaluations - evaluations_; }
  [[nodiscard]] bool stopped() const { return failed_ || cancelled_ || budget_spent_ || time_spent_; }
  [[nodiscard]] bool failed() const { return failed_; }
  [[nodiscard]] bool cancelled() const { return cancelled_; }
  [[nodiscard]] bool budget_spent() const { return budget_spent_; }
  [[nodiscard]] bool time_spent() const { return time_spent_; }
  [[nodiscard]] const std::string& failure() const { return failure_; }
  [[nodiscard]] const std::vector<double>& lower() const { return lo_; }
  [[nodiscard]] const std::vector<double>& upper() const { return hi_; }
  [[nodiscard]] double remaining_seconds() const {
    if (!has_deadline_) return 0.0;
    return std::max(1e-6, std::chrono::duration<double>(deadline_ - Clock::now()).count());
  }

  // The absolute first-order tolerance at value v.
  [[nodiscard]] double tolerance(double v) const {
    return opt_.gradient_tolerance * std::max(1.0, std::abs(v));
  }
  [[nodiscard]] double pg(const double* x, const double* g) const {
    return projected_gradient_norm(x, g, lo_.data(), hi_.data(), n_);
  }

  // One counted evaluation. False (and nothing is evaluated) once the budget,
  // the time or the cancel flag has stopped the minimisation, or when the
  // evaluation fails; a failure stops everything after it.
  bool evaluate(const double* x, double* grad, double& v) {
    if (stopped()) return false;
    if (evaluations_ >= opt_.max_evaluations) {
      budget_spent_ = true;
      return false;
    }
    if (cancel_ != nullptr && cancel_->load(std::memory_order_relaxed)) {
      cancelled_ = true;
      return false;
    }
    if (has_deadline_ && Clock::now() >= deadline_) {
      time_spent_ = true;
      return false;
    }
    ++evaluations_;
    try {
      v = f_.evaluate(x, grad, n_);
    } catch (const std::exception& e) {
      failed_ = true;
      failure_ = std::string("objective threw: ") + e.what();
      return false;
    } catch (...) {
      failed_ = true;
      failure_ = "objective threw an unknown exception";
      return false;
    }
    bool finite = std::isfinite(v);
    if (finite && grad != nullptr) {
      for (int i = 0; i < n_; ++i) finite = finite && std::isfinite(grad[i]);
    }
    if (!finite) {
      failed_ = true;
      failure_ = "objective returned a non-finite value or gradient";
      return false;
    }
    return true;
  }

 private:
  ObjectiveFunction& f_;
  const std::vector<double>& lo_;
  const std::vector<double>& hi_;
  int n_;
  SolverOptions opt_;
  const std::atomic<bool>* cancel_;
  bool has_deadline_ = false;
  Clock::time_point deadline_;
  int evaluations_ = 0;
  bool failed_ = false, cancelled_ = false, budget_spent_ = false, time_spent_ = false;
  std::string failure_;
};

// The best point of a local run or of a chain of runs.
struct Point {
  std::vector<double> x, g;
  double f = std::numeric_limits<double>::infinity();
  bool have = false;
  bool have_g = false;
  double pg = std::numeric_limits<double>::infinity();
  End end = End::kUnexpected;
  Algorithm algorithm = Algorithm::kLBFGS;
  std::string message;
};

struct RunContext {
  Evaluator* ev = nullptr;
  nlopt::opt* opt = nullptr;
  Point* best = nullptr;
  bool stop_at_first_order = true;
  int cap = 0;          // this run's share of the budget
  int used = 0;
  bool cap_spent = false;
  bool first_order = false;
};

// NLopt's callback: never lets an exception or a NaN reach NLopt. A stopped
// or failed evaluation forces NLopt to stop, and what NLopt sees meanwhile is
// the best value so far (finite), so it cannot be steered by garbage.
double callback(unsigned n, const double* x, double* grad, void* data) {
  auto* c = static_cast<RunContext*>(data);
  const double fallback = c->best->have ? c->best->f : std::numeric_limits<double>::max();
  auto stop = [&]() {
    if (grad != nullptr) std::fill(grad, grad + n, 0.0);
    c->opt->force_stop();
    return fallback;
  };
  if (c->first_order) return stop();
  if (c->used >= c->cap) {
    c->cap_spent = true;
    return stop();
  }
  double v = 0.0;
  if (!c->ev->evaluate(x, grad, v)) return stop();
  ++c->used;
  if (v < c->best->f) {
    Point& b = *c->best;
    b.f = v;
    b.have = true;
    b.x.assign(x, x + n);
    b.have_g = grad != nullptr;
    if (b.have_g) {
      b.g.assign(grad, grad + n);
      b.pg = c->ev->pg(x, grad);
      if (c->stop_at_first_order && b.pg <= c->ev->tolerance(v)) {
        // Stop at the next call; this one's value and gradient are returned
        // to NLopt as they are.
        c->first_order = true;
      }
    } else {
      b.g.clear();
      b.pg = std::numeric_limits<double>::infinity();
    }
  }
  return v;
}

// One NLopt run of `a` from x0, with at most `cap` evaluations. `best`
// receives the best point of this run.
Point local_run(Evaluator& ev, Algorithm a, const std::vector<double>& x0,
                const SolverOptions& o, bool tolerances, bool stop_at_first_order, int cap) {
  Point best;
  best.algorithm = a;
  const auto n = static_cast<unsigned>(ev.n());
  RunContext ctx;
  ctx.ev = &ev;
  ctx.best = &best;
  ctx.stop_at_first_order = stop_at_first_order;
  ctx.cap = std::max(1, cap);
  std::vector<double> x = x0;
  End end = End::kUnexpected;
  std::string message;
  try {
    nlopt::opt opt(to_nlopt(a), n);
    ctx.opt = &opt;
    opt.set_lower_bounds(ev.lower());
    opt.set_upper_bounds(ev.upper());
    opt.set_maxeval(ctx.cap + 1);  // the hard limit is the callback's
    if (tolerances) {
      if (o.relative_tolerance > 0) opt.set_ftol_rel(o.relative_tolerance);
      if (o.absolute_tolerance > 0) opt.set_ftol_abs(o.absolute_tolerance);
      if (o.x_tolerance > 0) opt.set_xtol_rel(o.x_tolerance);
    } else {
      // A polishing run: past the caller's tolerances, stopped by the
      // first-order test, or when the objective stops moving well above its
      // roundoff (a minimum on a discontinuity, such as a plain bearing's
      // jump, has no first-order point to find).
      opt.set_ftol_rel(kPolishRelativeTolerance);
    }
    if (o.time_limit_ms > 0) opt.set_maxtime(ev.remaining_seconds());
    if (a == Algorithm::kLBFGS || a == Algorithm::kVar2 || a == Algorithm::kTNewton) {
      opt.set_vector_storage(std::min<unsigned>(n, 20U));
    }
    opt.set_min_objective(callback, &ctx);
    double fx = 0.0;
    const nlopt::result res = opt.optimize(x, fx);
    switch (res) {
      case nlopt::MAXEVAL_REACHED: end = End::kBudget; break;
      case nlopt::MAXTIME_REACHED: end = End::kTime; break;
      default: end = End::kTolerance; break;  // SUCCESS, STOPVAL, FTOL, XTOL
    }
    message = std::string("NLopt ") + algorithm_name(a) + " result " +
              std::to_string(static_cast<int>(res));
  } catch (const nlopt::roundoff_limited&) {
    end = End::kRoundoff;
    message = std::string("NLopt ") + algorithm_name(a) + ": roundoff limited progress";
  } catch (const nlopt::forced_stop&) {
    if (ctx.first_order) {
      end = End::kFirstOrder;
    } else if (ev.cancelled()) {
      end = End::kCancelled;
      message = "cancelled";
    } else if (ev.failed()) {
      end = End::kObjectiveFailed;
      message = ev.failure();
    } else if (ev.budget_spent() || ctx.cap_spent) {
      end = End::kBudget;
      message = "the evaluation budget was spent";
    } else if (ev.time_spent()) {
      end = End::kTime;
      message = "the time limit was reached";
    } else {
      end = End::kUnexpected;
      message = "NLopt forced stop";
    }
  } catch (const std::invalid_argument& e) {
    end = End::kInvalid;
    message = e.what();
  } catch (const std::bad_alloc&) {
    end = End::kOutOfMemory;
    message = "out of memory";
  } catch (const std::runtime_error& e) {
    // NLopt's generic FAILURE is thrown as std::runtime_error("nlopt failure").
    end = ev.failed() ? End::kObjectiveFailed : End::kLineSearch;
    message = ev.failed() ? ev.failure()
                          : std::string("NLopt ") + algorithm_name(a) + " failed (" + e.what() +
                                "), often a line search that could not progress";
  } catch (const std::exception& e) {
    end = ev.failed() ? End::kObjectiveFailed : End::kUnexpected;
    message = ev.failed() ? ev.failure() : e.what();
  }
  if (best.have && best.have_g && best.pg <= ev.tolerance(best.f)) end = End::kFirstOrder;
  best.end = end;
  best.message = std::move(message);
  return best;
}

bool retryable(End e) {
  return e == End::kTolerance || e == End::kRoundoff || e == End::kLineSearch ||
         e == End::kUnexpected;
}

// The fallbacks tried after `a` stops short: a different kind of method each.
std::vector<Algorithm> fallbacks(Algorithm a) {
  switch (a) {
    case Algorithm::kLBFGS: return {Algorithm::kSLSQP, Algorithm::kMMA};
    case Algorithm::kSLSQP: return {Algorithm::kLBFGS, Algorithm::kMMA};
    case Algorithm::kMMA:
    case Algorithm::kCCSAQ: return {Algorithm::kLBFGS, Algorithm::kSLSQP};
    case Algorithm::kTNewton:
    case Algorithm::kVar2: return {Algorithm::kLBFGS, Algorithm::kSLSQP};
  }
  return {Algorithm::kLBFGS};
}

// A local solve from x0: the chosen algorithm; if it stops short of the
// first-order conditions, a restart of it without objective tolerances from
// its best point, then each fallback algorithm from the best point so far.
Point local_chain(Evaluator& ev, const std::vector<double>& x0, const SolverOptions& o, int cap,
                  int& solves) {
  const int start_evals = ev.evaluations();
  auto left = [&]() { return cap - (ev.evaluations() - start_evals); };
  Point best = local_run(ev, o.algorithm, x0, o, true, true, left());
  ++solves;
  std::vector<Algorithm> chain = {o.algorithm};
  for (Algorithm a : fallbacks(o.algorithm)) chain.push_back(a);
  for (Algorithm a : chain) {
    if (!best.have || !retryable(best.end) || left() <= 0 || ev.stopped()) break;
    Point p = local_run(ev, a, best.x, o, false, true, left());
    ++solves;
    if (p.have && p.f <= best.f) {
      best = std::move(p);
    } else {
      // No better point: keep best's point and take the newer reason.
      best.end = p.end;
      best.message = p.message;
      if (best.have_g && best.pg <= ev.tolerance(best.f)) best.end = End::kFirstOrder;
    }
  }
  if (best.end == End::kBudget || (left() <= 0 && best.end != End::kFirstOrder)) {
    best.end = End::kBudget;
  }
  return best;
}

// Lanczos on Hessian-vector products (central differences of the exact
// gradient) over the free variables at p: the smallest Ritz value and its
// vector. False when the check could not be made (no free variable, the
// budget, a failed evaluation).
bool negative_curvature(Evaluator& ev, const Point& p, double& theta_min, VecX& direction,
                        double& theta_scale) {
  const int n = ev.n();
  const auto& lo = ev.lower();
  const auto& hi = ev.upper();
  std::vector<int> free;
  double min_dist = std::numeric_limits<double>::infinity();
  for (int i = 0; i < n; ++i) {
    const auto k = static_cast<size_t>(i);
    const double w = std::isfinite(hi[k] - lo[k]) ? hi[k] - lo[k] : 2.0;
    const double margin = 1e-4 * std::max(w, 1e-12);
    const double d = std::min(p.x[k] - lo[k], hi[k] - p.x[k]);
    if (d > margin) {
      free.push_back(i);
      min_dist = std::min(min_dist, d);
    }
  }
  const int m = static_cast<int>(free.size());
  if (m == 0) return false;
  double xmax = 0;
  for (int i : free) xmax = std::max(xmax, std::abs(p.x[static_cast<size_t>(i)]));
  const double h = std::min(1e-5 * std::max(1.0, xmax), 0.5 * min_dist);
  const int k_max = std::min(m, 20);
  if (ev.remaining() < 2 * k_max) return false;

  std::vector<double> xp(p.x), gp(static_cast<size_t>(n)), gm(static_cast<size_t>(n));
  auto hv = [&](const VecX& v, VecX& out) {
    for (int a = 0; a < m; ++a) {
      xp[static_cast<size_t>(free[static_cast<size_t>(a)])] =
          p.x[static_cast<size_t>(free[static_cast<size_t>(a)])] + h * v(a);
    }
    double fv = 0;
    if (!ev.evaluate(xp.data(), gp.data(), fv)) return false;
    for (int a = 0; a < m; ++a) {
      xp[static_cast<size_t>(free[static_cast<size_t>(a)])] =
          p.x[static_cast<size_t>(free[static_cast<size_t>(a)])] - h * v(a);
    }
    if (!ev.evaluate(xp.data(), gm.data(), fv)) return false;
    for (int a = 0; a < m; ++a) {
      const auto i = static_cast<size_t>(free[static_cast<size_t>(a)]);
      out(a) = (gp[i] - gm[i]) / (2 * h);
      xp[i] = p.x[i];
    }
    return true;
  };

  Eigen::MatrixXd Qm(m, k_max + 1);
  VecX alpha(k_max), beta(k_max);
  SplitMix rng(0xC0FFEEULL + static_cast<uint64_t>(m));
  VecX q(m);
  for (int a = 0; a < m; ++a) q(a) = rng.uniform() - 0.5 + 0.25;  // not orthogonal to 1
  q.normalize();
  Qm.col(0) = q;
  int k = 0;
  VecX w(m);
  for (; k < k_max; ++k) {
    if (!hv(Qm.col(k), w)) return false;
    alpha(k) = Qm.col(k).dot(w);
    w -= alpha(k) * Qm.col(k);
    if (k > 0) w -= beta(k - 1) * Qm.col(k - 1);
    for (int r = 0; r < 2; ++r) {  // full re-orthogonalisation, twice
      for (int j = 0; j <= k; ++j) w -= Qm.col(j).dot(w) * Qm.col(j);
    }
    beta(k) = w.norm();
    if (k + 1 == k_max || beta(k) <= 1e-10 * std::max(1.0, std::abs(alpha(k)))) {
      ++k;
      break;
    }
    Qm.col(k + 1) = w / beta(k);
  }
  Eigen::MatrixXd T = Eigen::MatrixXd::Zero(k, k);
  for (int j = 0; j < k; ++j) {
    T(j, j) = alpha(j);
    if (j + 1 < k) T(j, j + 1) = T(j + 1, j) = beta(j);
  }
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(T);
  if (eig.info() != Eigen::Success) return false;
  theta_min = eig.eigenvalues()(0);
  theta_scale = eig.eigenvalues().cwiseAbs().maxCoeff();
  const VecX ritz = Qm.leftCols(k) * eig.eigenvectors().col(0);
  direction = VecX::Zero(n);
  for (int a = 0; a < m; ++a) direction(free[static_cast<size_t>(a)]) = ritz(a);
  // A deterministic sign: the largest component positive.
  Eigen::Index imax = 0;
  direction.cwiseAbs().maxCoeff(&imax);
  if (direction(imax) < 0) direction = -direction;
  direction.normalize();
  return true;
}

// A step from p along +-d (projected into the box) that lowers f: the
// longest of a halving sequence that does, the better sign at that length.
bool escape(Evaluator& ev, const Point& p, const VecX& d, std::vector<double>& out) {
  const int n = ev.n();
  const auto& lo = ev.lower();
  const auto& hi = ev.upper();
  double wsum = 0;
  int cnt = 0;
  for (int i = 0; i < n; ++i) {
    if (d(i) == 0.0) continue;
    const auto k = static_cast<size_t>(i);
    wsum += std::isfinite(hi[k] - lo[k]) ? std::min(hi[k] - lo[k], 2.0) : 2.0;
    ++cnt;
  }
  if (cnt == 0) return false;
  double step = 0.5 * wsum / cnt;
  const double need = 1e-12 * std::max(1.0, std::abs(p.f));
  std::vector<double> x(static_cast<size_t>(n));
  for (int level = 0; level < 8; ++level, step *= 0.25) {
    double best = p.f - need;
    bool found = false;
    for (double s : {1.0, -1.0}) {
      for (int i = 0; i < n; ++i) {
        const auto k = static_cast<size_t>(i);
        x[k] = std::clamp(p.x[k] + s * step * d(i), lo[k], hi[k]);
      }
      double v = 0;
      if (!ev.evaluate(x.data(), nullptr, v)) return false;
      if (v < best) {
        best = v;
        out = x;
        found = true;
      }
    }
    if (found) return true;
  }
  return false;
}

SolverStatus status_of(End e) {
  switch (e) {
    case End::kFirstOrder: return SolverStatus::kConverged;
    case End::kTolerance:
    case End::kLineSearch: return SolverStatus::kStalled;
    case End::kRoundoff: return SolverStatus::kRoundoffLimited;
    case End::kBudget: return SolverStatus::kMaxEvaluations;
    case End::kTime: return SolverStatus::kTimeLimit;
    case End::kCancelled: return SolverStatus::kCancelled;
    case End::kObjectiveFailed: return SolverStatus::kObjectiveFailed;
    case End::kInvalid: return SolverStatus::kInvalidArgument;
    case End::kOutOfMemory: return SolverStatus::kOutOfMemory;
    case End::kUnexpected: return SolverStatus::kFailure;
  }
  return SolverStatus::kFailure;
}


}  // namespace

std::vector<std::vector<double>> default_starts(const std::vector<double>& x0,
                                               const std::vector<double>& lower,
                                               const std::vector<double>& upper, int count,
                                               int block) {
  const size_t n = x0.size();
  std::vector<std::vector<double>> starts = {x0};
  if (lower.size() != n || upper.size() != n) return starts;
  std::vector<double> origin(n);
  for (size_t i = 0; i < n; ++i) origin[i] = std::clamp(0.0, lower[i], upper[i]);
  starts.push_back(origin);
  const auto b = static_cast<size_t>(block >= 1 && static_cast<size_t>(block) <= n ? block : n);
  auto range = [&](size_t i, double& a, double& c) {
    a = lower[i];
    c = upper[i];
    if (!std::isfinite(a) || !std::isfinite(c)) {
      a = std::max(a, x0[i] - 1.0);
      c = std::min(c, x0[i] + 1.0);
    }
  };
  SplitMix rng(0x5EEDULL + n * 131ULL + b);
  for (int s = 0; s < count; ++s) {
    std::vector<double> x(n);
    if (s % 2 == 0) {
      // A constant block (the same control at every step) on the boundary
      // of the block's box: "push that way" plans, which bounded problems
      // often end near.
      std::vector<double> dir(b);
      double m = 0;
      for (size_t j = 0; j < b; ++j) {
        dir[j] = 2.0 * rng.uniform() - 1.0;
        m = std::max(m, std::abs(dir[j]));
      }
      for (size_t i = 0; i < n; ++i) {
        double a = 0, c = 0;
        range(i, a, c);
        const double t = m > 0 ? dir[i % b] / m : 0.0;  // in [-1, 1], |t| = 1 somewhere
        x[i] = 0.5 * (a + c) + 0.5 * (c - a) * t;
      }
    } else {
      for (size_t i = 0; i < n; ++i) {
        double a = 0, c = 0;
        range(i, a, c);
        x[i] = a + (c - a) * rng.uniform();
      }
    }
    starts.push_back(std::move(x));
  }
  return starts;
}

MinimizeResult minimize(ObjectiveFunction& f, const std::vector<double>& x0,
                        const std::vector<double>& lower, const std::vector<double>& upper,
                        const SolverOptions& options, const std::atomic<bool>* cancel) {
  return minimize(f, default_starts(x0, lower, upper, options.starts, 0), lower, upper, options,
                  cancel);
}

MinimizeResult minimize(ObjectiveFunction& f, const std::vector<std::vector<double>>& start_list,
                        const std::vector<double>& lower, const std::vector<double>& upper,
                        const SolverOptions& options, const std::atomic<bool>* cancel) {
  const auto t0 = Clock::now();
  MinimizeResult r;
  if (start_list.empty()) {
    r.status = SolverStatus::kInvalidArgument;
    r.message = "no start";
    return r;
  }
  const std::vector<double>& x0 = start_list.front();
  const size_t n = x0.size();
  auto finish = [&](SolverStatus s, std::string msg) {
    r.status = s;
    r.message = std::move(msg);
    r.time_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    return r;
  };
  r.x = x0;
  r.algorithm = options.algorithm;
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
  for (const auto& x : start_list) {
    if (x.size() != n || !std::all_of(x.begin(), x.end(), [](double v) { return std::isfinite(v); })) {
      return finish(SolverStatus::kInvalidArgument, "every start needs n finite numbers");
    }
  }
  Evaluator ev(f, lower, upper, options, cancel, t0);
  if (cancel != nullptr && cancel->load(std::memory_order_relaxed)) {
    return finish(SolverStatus::kCancelled, "cancelled");
  }

  Point best;
  if (options.strategy == Strategy::kSingle) {
    // NLopt's own stopping rules only: the report checks the result.
    best = local_run(ev, options.algorithm, r.x, options, true, false, options.max_evaluations);
    r.local_solves = 1;
    r.starts = 1;
  } else {
    std::vector<std::vector<double>> starts;
    for (const auto& x : start_list) {
      std::vector<double> c(n);
      for (size_t i = 0; i < n; ++i) c[i] = std::clamp(x[i], lower[i], upper[i]);
      if (std::find(starts.begin(), starts.end(), c) == starts.end()) starts.push_back(std::move(c));
    }
    // Screening: every start gets a short run of the local algorithm; the
    // first start (the caller's) and the two lowest others are then solved
    // to the first-order conditions (a restart and the fallbacks when they
    // stop short), so the result is never behind a full run from the
    // caller's start. With one or two starts, each is solved in full.
    const bool screen = starts.size() > 2;
    const int screen_cap = std::max(10, 2 * static_cast<int>(n));
    std::vector<Point> found;
    for (const auto& x : starts) {
      if (ev.stopped()) break;
      const int share = std::max(1, ev.remaining() / 3);
      Point p = screen ? local_run(ev, options.algorithm, x, options, true, true,
                                   std::min(screen_cap, share))
                       : local_chain(ev, x, options, share, r.local_solves);
      if (screen) ++r.local_solves;
      ++r.starts;
      if (p.have) found.push_back(std::move(p));
    }
    // found[0] is the caller's start (when it could be evaluated): it stays
    // first, the others are ordered by their screened value.
    const bool first_is_x0 = !found.empty() && !starts.empty() && r.starts > 0 &&
                             found.size() == static_cast<size_t>(r.starts);
    std::stable_sort(found.begin() + (first_is_x0 ? 1 : 0), found.end(),
                     [](const Point& a, const Point& b) { return a.f < b.f; });
    const size_t keep = screen ? std::min<size_t>(first_is_x0 ? 3 : 2, found.size())
                               : found.size();
    for (size_t k = 0; k < keep; ++k) {
      Point p = std::move(found[k]);
      if (screen && p.end != End::kFirstOrder && !ev.stopped()) {
        const int share = std::max(1, ev.remaining() / static_cast<int>(keep - k + 1));
        Point q = local_chain(ev, p.x, options, share, r.local_solves);
        if (q.have && q.f <= p.f) p = std::move(q);
      }
      if (!best.have || p.f < best.f) best = std::move(p);
    }
    // The best point's share ran out before the first-order conditions held:
    // it continues with what the other starts left.
    if (best.have && best.end == End::kBudget && !ev.stopped() && ev.remaining() > 0) {
      Point p = local_chain(ev, best.x, options, ev.remaining(), r.local_solves);
      if (p.have && p.f <= best.f) best = std::move(p);
    }
    // Second order: escape from saddles of the best point.
    while (options.second_order && best.have && best.end == End::kFirstOrder && !ev.stopped()) {
      double theta = 0, scale = 0;
      VecX d;
      if (!negative_curvature(ev, best, theta, d, scale)) break;
      r.min_curvature = theta;
      if (theta >= -1e-6 * std::max(1.0, scale)) {
        r.curvature = Curvature::kMinimum;
        break;
      }
      r.curvature = Curvature::kNegative;
      if (r.escapes >= options.max_escapes) break;
      std::vector<double> xe;
      if (!escape(ev, best, d, xe)) break;
      Point p = local_chain(ev, xe, options, ev.remaining(), r.local_solves);
      if (p.have && p.f < best.f) {
        best = std::move(p);
        ++r.escapes;
        r.curvature = Curvature::kNotChecked;
      } else {
        break;
      }
    }
  }

  r.evaluations = ev.evaluations();
  r.algorithm = best.algorithm;
  if (best.have) {
    r.x = best.x;
    r.value = best.f;
    r.have_value = true;
    r.gradient_tolerance = ev.tolerance(best.f);
    if (!best.have_g && !ev.stopped()) {
      // The best point came from an evaluation without a gradient.
      std::vector<double> g(n);
      double v = 0;
      if (ev.evaluate(best.x.data(), g.data(), v)) {
        best.g = g;
        best.have_g = true;
        best.pg = ev.pg(best.x.data(), g.data());
      }
      r.evaluations = ev.evaluations();
    }
    if (best.have_g) {
      r.have_projected_gradient = true;
      r.projected_gradient_norm = best.pg;
      r.gradient = best.g;
    }
  }
  SolverStatus status = status_of(best.end);
  if (r.have_projected_gradient && r.projected_gradient_norm <= r.gradient_tolerance) {
    status = SolverStatus::kConverged;
  } else if (status == SolverStatus::kConverged) {
    status = SolverStatus::kStalled;
  }
  // A stop that ended everything (the cancel flag, a failed evaluation, the
  // budget, the time) is what the report names when the best point is not
  // a first-order point.
  if (ev.cancelled()) status = SolverStatus::kCancelled;
  if (status != SolverStatus::kConverged && status != SolverStatus::kCancelled) {
    if (ev.failed()) {
      status = SolverStatus::kObjectiveFailed;
    } else if (ev.budget_spent()) {
      status = SolverStatus::kMaxEvaluations;
    } else if (ev.time_spent()) {
      status = SolverStatus::kTimeLimit;
    }
  }
  std::string message = best.message;
  if (ev.failed()) message = ev.failure();
  if (status == SolverStatus::kConverged) {
    message = "first-order conditions hold";
  } else if (status == SolverStatus::kMaxEvaluations && message.empty()) {
    message = "the evaluation budget was spent";
  } else if (status == SolverStatus::kTimeLimit && message.empty()) {
    message = "the time limit was reached";
  }
  if (message.empty()) message = solver_status_meaning(status);
  return finish(status, std::move(message));
}

}  // namespace efeplan
