// The keep-out planner: the EFE plan under the chance constraints
// g_i(u) = z_i(m_t(u)) - z* <= 0 of keep_out.hpp.
//
//  1. The unconstrained plan (plan() without disks, the caller's strategy,
//     half of the evaluations and of the time). When it satisfies the
//     constraints it is the constrained optimum too (the constrained minimum
//     is never below the unconstrained one) and is returned as it is, unless
//     its half of the budget cut it short.
//  2. Feasibility: the `auto` strategy of minimize() (under `single` too) on
//     V(u) = sum_i max(0, c_i)^2, c_i = g_i + margin, from the unconstrained
//     plan, the caller's start and the default starts. It needs no EFE evaluation (microseconds). When no
//     start reaches V = 0, the answer is `infeasible` with the plan of the
//     smallest V: the least-violating plan.
//  3. SQP: NLopt's SLSQP on the EFE under c_i <= 0 and the control box, with
//     the exact gradients of both (the constraints' Jacobian by one adjoint
//     pass per constraint), from the feasible point and, under `auto`, from
//     the unconstrained plan, the caller's start and the origin (the outside
//     of a disk is not convex: going round it on either side are two local
//     minima). Each run keeps its best point that satisfies every g_i <= 0;
//     multipliers are fitted there to the near-active constraints by
//     non-negative least squares on the free controls, and the point is
//     tested for the KKT conditions below. The lowest EFE that passes is the
//     answer.
//  4. Only when no SQP run passes: an augmented Lagrangian
//     (Powell-Hestenes-Rockafellar) with the strategy of minimize() as the
//     inner solver, warm from SQP's best feasible point and its multipliers:
//        L(u) = f(u) + (1 / 2 rho) sum_i (max(0, lambda_i + rho c_i)^2 - lambda_i^2),
//     lambda_i <- max(0, lambda_i + rho c_i) after each inner solve, rho x 10
//     when the largest violation did not fall to a quarter. The first inner
//     solve runs from SQP's point, the unconstrained plan and the feasible
//     point, the later ones from the last point.
//
// The report is true: `converged` means the KKT conditions hold at the
// returned controls: every c_i <= 0 (so every bound is at most
// max_probability), the projected gradient of the Lagrangian
// f + sum lambda_i c_i is within gradient_tolerance * max(1, |f|), and
// complementarity |lambda_i c_i| is within the same tolerance. Whichever
// phase found the multipliers (SQP's fit, or the augmented Lagrangian's
// updates), the test is the same. On the seeded problems of
// bench/plan_quality (--keep-out) SQP settles almost every problem in 5 to
// 60 evaluations a run, where the augmented Lagrangian took 200 to 2,000.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cmath>
#include <limits>
#include <cstring>
#include <string>

#include <Eigen/Dense>
#include <nlopt.hpp>

#include "efeplan/keep_out.hpp"
#include "efeplan/planner.hpp"

namespace efeplan {

namespace {

using Clock = std::chrono::steady_clock;

// The internal constraints are c_i = g_i + kMargin: a plan that meets them
// meets g_i <= 0 with room for the last bits of z*.
constexpr double kMargin = 1e-7;
// The feasibility phase aims this far inside (standard deviations), so that
// its first-order stop lands on a plan that satisfies the constraints.
constexpr double kFeasibilityMargin = 1e-3;
constexpr int kMaxOuter = 25;
constexpr double kMaxRho = 1e9;

class FeasibilityObjective final : public ObjectiveFunction {
 public:
  explicit FeasibilityObjective(KeepOutEvaluator& k)
      : k_(k), g_(static_cast<size_t>(k.num_constraints())), w_(g_.size()) {}
  double evaluate(const double* x, double* grad, int n) override {
    if (!k_.evaluate(x, g_.data()).ok()) return std::numeric_limits<double>::quiet_NaN();
    double v = 0;
    for (size_t i = 0; i < g_.size(); ++i) {
      const double c = std::max(0.0, g_[i] + kFeasibilityMargin);
      v += c * c;
      w_[i] = 2.0 * c;
    }
    if (grad != nullptr) {
      std::fill(grad, grad + n, 0.0);
      k_.gradient(w_.data(), grad);
    }
    return v;
  }

 private:
  KeepOutEvaluator& k_;
  std::vector<double> g_, w_;
};

class LagrangianObjective final : public ObjectiveFunction {
 public:
  LagrangianObjective(EfeEvaluator& e, KeepOutEvaluator& k)
      : e_(e),
        k_(k),
        g_(static_cast<size_t>(k.num_constraints())),
        w_(g_.size()),
        lambda(g_.size(), 0.0) {}
  double evaluate(const double* x, double* grad, int n) override {
    double f = 0;
    Status st = e_.evaluate(x, grad, f);
    if (!st.ok()) {
      last_error = st;
      return std::numeric_limits<double>::quiet_NaN();
    }
    st = k_.evaluate(x, g_.data());
    if (!st.ok()) {
      last_error = st;
      return std::numeric_limits<double>::quiet_NaN();
    }
    double pen = 0;
    for (size_t i = 0; i < g_.size(); ++i) {
      const double s = std::max(0.0, lambda[i] + rho * (g_[i] + kMargin));
      pen += (s * s - lambda[i] * lambda[i]) / (2.0 * rho);
      w_[i] = s;
    }
    if (grad != nullptr) k_.gradient(w_.data(), grad);
    (void)n;
    return f + pen;
  }

  KeepOutEvaluator& keep_out() { return k_; }

 private:
  EfeEvaluator& e_;
  KeepOutEvaluator& k_;
  std::vector<double> g_, w_;

 public:
  std::vector<double> lambda;
  double rho = 10.0;
  Status last_error;
};


// Multiplier estimates at x for the constraints within kActive of their
// limit: the non-negative least-squares fit of grad f + J^T lambda = 0 over
// the variables not on a bound (an active-set loop that drops the most
// negative multiplier until all are >= 0). Whether they make x a KKT point
// is decided by the test of plan_keep_out, not here.
constexpr double kActive = 1e-5;  // standard deviations
std::vector<double> estimate_multipliers(const std::vector<double>& x, const std::vector<double>& gf,
                                         const std::vector<double>& jac,
                                         const std::vector<double>& c,
                                         const std::vector<double>& lower,
                                         const std::vector<double>& upper) {
  const auto n = x.size();
  const auto m = c.size();
  std::vector<double> lambda(m, 0.0);
  std::vector<size_t> free_vars, active;
  for (size_t j = 0; j < n; ++j) {
    const double w = upper[j] - lower[j];
    const double eps = kActiveBoundTolerance * (std::isfinite(w) ? std::max(1.0, w) : 1.0);
    if (x[j] > lower[j] + eps && x[j] < upper[j] - eps) free_vars.push_back(j);
  }
  for (size_t i = 0; i < m; ++i) {
    if (c[i] >= -kActive) active.push_back(i);
  }
  while (!active.empty() && !free_vars.empty()) {
    Eigen::MatrixXd M(free_vars.size(), active.size());
    Eigen::VectorXd rhs(free_vars.size());
    for (size_t r = 0; r < free_vars.size(); ++r) {
      rhs(static_cast<Eigen::Index>(r)) = -gf[free_vars[r]];
      for (size_t k = 0; k < active.size(); ++k) {
        M(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(k)) = jac[active[k] * n + free_vars[r]];
      }
    }
    const Eigen::VectorXd l = M.completeOrthogonalDecomposition().solve(rhs);
    Eigen::Index worst = 0;
    const double most_negative = l.minCoeff(&worst);
    if (most_negative >= 0 || !l.allFinite()) {
      if (l.allFinite()) {
        for (size_t k = 0; k < active.size(); ++k) lambda[active[k]] = l(static_cast<Eigen::Index>(k));
      }
      break;
    }
    active.erase(active.begin() + worst);
  }
  return lambda;
}

// The KKT test of plan_keep_out at x, the point of kev's last evaluate()
// (constraint values g), with the EFE's value f and gradient gf there and
// multipliers lambda: c_i = g_i + kMargin <= kMargin (every bound within its
// limit), the projected gradient of f + sum lambda_i c_i within
// gradient_tolerance * max(1, |f|), and complementarity |lambda_i c_i|
// within the same.
struct Kkt {
  double violation = 0;        // max_i c_i (or 0)
  double projected_gradient = 0;
  double complementarity = 0;
  double tolerance = 0;
  double largest_multiplier = 0;
  [[nodiscard]] bool holds() const {
    return violation <= kMargin && projected_gradient <= tolerance && complementarity <= tolerance;
  }
};
Kkt kkt_at(const KeepOutEvaluator& kev, const std::vector<double>& x, const std::vector<double>& g,
           double f, std::vector<double> gf, const std::vector<double>& lambda,
           const std::vector<double>& lower, const std::vector<double>& upper,
           double gradient_tolerance) {
  Kkt k;
  for (size_t i = 0; i < g.size(); ++i) {
    const double c = g[i] + kMargin;
    k.violation = std::max(k.violation, c);
    k.complementarity = std::max(k.complementarity, std::abs(lambda[i] * c));
    k.largest_multiplier = std::max(k.largest_multiplier, lambda[i]);
  }
  kev.gradient(lambda.data(), gf.data());
  k.projected_gradient = projected_gradient_norm(x.data(), gf.data(), lower.data(), upper.data(),
                                                 static_cast<int>(x.size()));
  k.tolerance = gradient_tolerance * std::max(1.0, std::abs(f));
  return k;
}

// One run of NLopt's SLSQP on the EFE under the constraints c_i = g_i +
// kMargin <= 0 and the control box. It keeps the best point that satisfies
// g_i <= 0 (the lowest EFE among them); every evaluation is counted against
// the caller's budget and clock, and a failed or non-finite one stops it.
struct SqpResult {
  bool have_feasible = false;
  std::vector<double> x;
  double f = std::numeric_limits<double>::infinity();
  int evaluations = 0;
  bool cancelled = false;
  bool stopped_by_budget = false;  // the evaluation cap or the clock
  Status error;                    // an evaluation that failed
};

class Sqp {
 public:
  Sqp(EfeEvaluator& ev, KeepOutEvaluator& kev, int n, int cap, Clock::time_point deadline,
      bool has_deadline, const std::atomic<bool>* cancel)
      : ev_(ev),
        kev_(kev),
        n_(n),
        m_(kev.num_constraints()),
        cap_(cap),
        deadline_(deadline),
        has_deadline_(has_deadline),
        cancel_(cancel),
        xc_(static_cast<size_t>(n)),
        gc_(static_cast<size_t>(m_)) {}

  SqpResult run(const std::vector<double>& x0, const std::vector<double>& lower,
                const std::vector<double>& upper) {
    std::vector<double> x = x0;
    for (size_t j = 0; j < x.size(); ++j) x[j] = std::clamp(x[j], lower[j], upper[j]);
    try {
      nlopt::opt opt(nlopt::LD_SLSQP, static_cast<unsigned>(n_));
      opt_ = &opt;
      opt.set_lower_bounds(lower);
      opt.set_upper_bounds(upper);
      opt.set_min_objective(&Sqp::objective, this);
      opt.add_inequality_mconstraint(&Sqp::constraints, this,
                                     std::vector<double>(static_cast<size_t>(m_), 0.0));
      opt.set_ftol_rel(1e-13);
      opt.set_xtol_rel(1e-12);
      opt.set_maxeval(cap_ + 1);  // the hard limit is the callback's
      if (has_deadline_) {
        opt.set_maxtime(std::max(1e-6, std::chrono::duration<double>(deadline_ - Clock::now()).count()));
      }
      double f = 0;
      const nlopt::result r = opt.optimize(x, f);
      if (r == nlopt::MAXEVAL_REACHED || r == nlopt::MAXTIME_REACHED) res_.stopped_by_budget = true;
    } catch (const std::bad_alloc&) {
      throw;
    } catch (const std::exception&) {
      // forced stops (budget, clock, cancel, a failed evaluation), roundoff
      // and NLopt's generic failure: what was seen is kept in res_.
    }
    opt_ = nullptr;
    return res_;
  }

 private:
  bool stop() {
    if (res_.evaluations >= cap_) {
      res_.stopped_by_budget = true;
      return true;
    }
    if (cancel_ != nullptr && cancel_->load(std::memory_order_relaxed)) {
      res_.cancelled = true;
      return true;
    }
    if (has_deadline_ && Clock::now() >= deadline_) {
      res_.stopped_by_budget = true;
      return true;
    }
    return false;
  }

  // Constraint values at x (reused when the objective was just called there).
  bool constraints_at(const double* x) {
    if (have_c_ && std::memcmp(x, xc_.data(), sizeof(double) * static_cast<size_t>(n_)) == 0) return true;
    const Status st = kev_.evaluate(x, gc_.data());
    if (!st.ok()) {
      res_.error = st;
      return false;
    }
    std::copy(x, x + n_, xc_.begin());
    have_c_ = true;
    return true;
  }

  static double objective(unsigned n, const double* x, double* grad, void* data) {
    auto* s = static_cast<Sqp*>(data);
    const double fallback = s->res_.have_feasible ? s->res_.f : 1e300;
    if (!s->res_.error.ok() || s->stop()) {
      if (grad != nullptr) std::fill(grad, grad + n, 0.0);
      s->opt_->force_stop();
      return fallback;
    }
    ++s->res_.evaluations;
    double f = 0;
    Status st = s->ev_.evaluate(x, grad, f);
    bool finite = st.ok() && std::isfinite(f);
    for (unsigned j = 0; finite && grad != nullptr && j < n; ++j) finite = std::isfinite(grad[j]);
    if (!finite || !s->constraints_at(x)) {
      if (s->res_.error.ok()) {
        s->res_.error = st.ok() ? Status::Error(Code::kNonFinite, "the EFE or its gradient was not finite") : st;
      }
      if (grad != nullptr) std::fill(grad, grad + n, 0.0);
      s->opt_->force_stop();
      return fallback;
    }
    double worst = -std::numeric_limits<double>::infinity();
    for (double g : s->gc_) worst = std::max(worst, g);
    if (worst <= 0 && f < s->res_.f) {
      s->res_.have_feasible = true;
      s->res_.f = f;
      s->res_.x.assign(x, x + n);
    }
    return f;
  }

  static void constraints(unsigned m, double* result, unsigned n, const double* x, double* grad,
                          void* data) {
    auto* s = static_cast<Sqp*>(data);
    if (!s->constraints_at(x)) {
      std::fill(result, result + m, 0.0);
      if (grad != nullptr) std::fill(grad, grad + static_cast<size_t>(m) * n, 0.0);
      s->opt_->force_stop();
      return;
    }
    for (unsigned i = 0; i < m; ++i) result[i] = s->gc_[i] + kMargin;
    if (grad != nullptr) s->kev_.jacobian(grad);
  }

  EfeEvaluator& ev_;
  KeepOutEvaluator& kev_;
  int n_, m_, cap_;
  Clock::time_point deadline_;
  bool has_deadline_;
  const std::atomic<bool>* cancel_;
  nlopt::opt* opt_ = nullptr;
  std::vector<double> xc_, gc_;
  bool have_c_ = false;
  SqpResult res_;
};

}  // namespace

Status plan_keep_out(const Model& model, const Gaussian& belief, const Goal& goal,
                     const Objective& objective, const PlanOptions& options, PlanResult& out,
                     const std::atomic<bool>* cancel) {
  const auto t0 = Clock::now();
  KeepOutEvaluator kev(model.dynamics, belief, options.keep_out, options.horizon);
  if (!kev.status().ok()) return kev.status();
  const int T = options.horizon;
  const int du = model.control_dim();
  const auto n = static_cast<size_t>(T) * static_cast<size_t>(du);
  const int m = kev.num_constraints();

  // 1. The unconstrained plan.
  // It may spend half of the budget (evaluations and time): the rest is
  // kept for the constrained phases when it violates the constraints.
  PlanOptions free_options = options;
  free_options.keep_out = KeepOut{};
  free_options.solver.max_evaluations = std::max(1, options.solver.max_evaluations / 2);
  if (options.solver.time_limit_ms > 0) free_options.solver.time_limit_ms = 0.5 * options.solver.time_limit_ms;
  PlanResult free;
  Status st = plan(model, belief, goal, objective, free_options, free, cancel);
  if (!st.ok()) {
    out = free;
    return st;
  }
  const auto flat = [&](const Eigen::MatrixXd& c) {
    std::vector<double> x(n);
    for (int t = 0; t < T; ++t) {
      for (int j = 0; j < du; ++j) x[static_cast<size_t>(t * du + j)] = c(t, j);
    }
    return x;
  };
  const std::vector<double> x_free = flat(free.controls);
  KeepOutReport rep;
  st = keep_out_report(kev, x_free.data(), rep, false);
  if (!st.ok()) return st;
  // A plan that satisfies the constraints is the answer, unless it was cut
  // short by its half of the budget: then the constrained phases go on from
  // it (it is their feasible point) with the other half.
  const bool free_cut = free.solver_status == SolverStatus::kMaxEvaluations ||
                        free.solver_status == SolverStatus::kTimeLimit;
  if (rep.satisfied && !free_cut) {
    st = keep_out_report(kev, x_free.data(), rep);
    if (!st.ok()) return st;
    out = std::move(free);
    out.constrained = true;
    out.keep_out = std::move(rep);
    out.time_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    return Status::Ok();
  }

  std::vector<double> lower(n), upper(n);
  for (int t = 0; t < T; ++t) {
    for (int j = 0; j < du; ++j) {
      lower[static_cast<size_t>(t * du + j)] = options.bounds.lower(j);
      upper[static_cast<size_t>(t * du + j)] = options.bounds.upper(j);
    }
  }
  int used = free.evaluations;
  int starts = free.starts, local_solves = free.local_solves;
  // What the rest of the strategy may still spend.
  const auto budget = [&](SolverOptions& o) {
    o.max_evaluations = options.solver.max_evaluations - used;
    if (options.solver.time_limit_ms > 0) {
      const double spent = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
      o.time_limit_ms = options.solver.time_limit_ms - spent;
      if (o.time_limit_ms <= 0) return false;
    }
    return o.max_evaluations >= 1;
  };
  // Which of the two ran out, once budget() says one has.
  const auto out_of_budget = [&]() {
    const double spent = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    return options.solver.time_limit_ms > 0 && spent >= options.solver.time_limit_ms
               ? SolverStatus::kTimeLimit
               : SolverStatus::kMaxEvaluations;
  };
  std::vector<std::vector<double>> start_list =
      default_starts(x_free, lower, upper, options.solver.starts, du);
  if (options.initial_controls) start_list.insert(start_list.begin() + 1, flat(*options.initial_controls));

  SolverStatus status = SolverStatus::kStalled;
  std::string message;
  std::vector<double> x = x_free;
  double max_multiplier = 0;
  double lagrangian_pg = std::numeric_limits<double>::infinity();
  double tolerance = 0;
  int outer = 0;
  bool have_feasible = false;
  std::vector<double> x_feasible;

  // 2. Feasibility, from every start also under `single`: its evaluations
  // are of the constraints only (microseconds), and a start that misses the
  // feasible set would make the answer `infeasible`.
  {
    FeasibilityObjective v(kev);
    SolverOptions o = options.solver;
    o.strategy = Strategy::kAuto;
    o.second_order = false;
    if (!budget(o)) {
      status = out_of_budget();
      message = "the budget ran out before a plan satisfying the keep-out constraints was "
                "found; the least-violating plan found is returned";
    } else {
      MinimizeResult mr = minimize(v, start_list, lower, upper, o, cancel);
      used += mr.evaluations;
      starts += mr.starts;
      local_solves += mr.local_solves;
      if (mr.status == SolverStatus::kCancelled) {
        return Status::Error(Code::kCancelled, "planning cancelled");
      }
      if (mr.have_value) {
        x = mr.x;
        KeepOutReport r;
        st = keep_out_report(kev, x.data(), r, false);
        if (!st.ok()) return st;
        have_feasible = r.satisfied;
        if (have_feasible) x_feasible = mr.x;
      }
      if (!have_feasible) {
        status = SolverStatus::kInfeasible;
        message = "no plan keeps every keep-out probability at or below " +
                  std::to_string(options.keep_out.max_probability) +
                  " (least summed squared violation " + std::to_string(mr.value) +
                  "); the least-violating plan is returned";
        if (mr.status == SolverStatus::kMaxEvaluations || mr.status == SolverStatus::kTimeLimit) {
          status = mr.status;
          message = "the budget ran out before a plan satisfying the keep-out constraints was "
                    "found; the least-violating plan found is returned";
        }
      }
    }
  }

  // 3. SQP, and the augmented Lagrangian where it stops short.
  EfeEvaluator ev(model, belief, goal, objective, T);
  if (!ev.status().ok()) return ev.status();
  LagrangianObjective L(ev, kev);
  Algorithm found_by = options.solver.algorithm;
  bool sqp_converged = false;
  // SQP's best feasible point short of KKT (if any) and its multipliers.
  std::vector<double> x_sqp, lambda_sqp;
  if (have_feasible) {
    // 3a. SLSQP on the constrained problem from the feasible point (and,
    // under `auto`, from the unconstrained plan too: the outside of a disk
    // is not convex, and the two may go round it on different sides). Its
    // best feasible point is tested for the KKT conditions with multipliers
    // fitted to the near-active constraints; the lowest EFE that passes is
    // the answer.
    std::vector<std::vector<double>> sqp_starts = {x_feasible};
    if (options.solver.strategy == Strategy::kAuto) {
      // start_list: the unconstrained plan, the caller's start (if any),
      // the origin projected into the box, then the pseudo-random starts.
      const size_t k = options.initial_controls ? 3 : 2;
      for (size_t i = 0; i < std::min(k, start_list.size()); ++i) {
        if (std::find(sqp_starts.begin(), sqp_starts.end(), start_list[i]) == sqp_starts.end()) {
          sqp_starts.push_back(start_list[i]);
        }
      }
    }
    std::vector<double> g(static_cast<size_t>(m)), c(static_cast<size_t>(m)),
        jac(static_cast<size_t>(m) * n), gf(n);
    double best_kkt = std::numeric_limits<double>::infinity();
    double best_other = std::numeric_limits<double>::infinity();
    for (const auto& start : sqp_starts) {
      SolverOptions o = options.solver;
      if (!budget(o)) break;
      const int cap = std::min(o.max_evaluations, 30 + 5 * static_cast<int>(n));
      const bool has_deadline = o.time_limit_ms > 0;
      const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                               std::chrono::duration<double, std::milli>(o.time_limit_ms));
      Sqp sqp(ev, kev, static_cast<int>(n), cap, deadline, has_deadline, cancel);
      const SqpResult r = sqp.run(start, lower, upper);
      used += r.evaluations;
      ++starts;
      ++local_solves;
      if (r.cancelled) return Status::Error(Code::kCancelled, "planning cancelled");
      if (!r.have_feasible) continue;
      st = kev.evaluate(r.x.data(), g.data());
      if (!st.ok()) return st;
      kev.jacobian(jac.data());
      double f = 0;
      st = ev.evaluate(r.x.data(), gf.data(), f);
      if (!st.ok()) return st;
      for (size_t i = 0; i < c.size(); ++i) c[i] = g[i] + kMargin;
      std::vector<double> lambda = estimate_multipliers(r.x, gf, jac, c, lower, upper);
      const Kkt k = kkt_at(kev, r.x, g, f, gf, lambda, lower, upper, options.solver.gradient_tolerance);
      if (k.holds() && f < best_kkt) {
        best_kkt = f;
        x = r.x;
        L.lambda = std::move(lambda);
        lagrangian_pg = k.projected_gradient;
        tolerance = k.tolerance;
        max_multiplier = k.largest_multiplier;
        sqp_converged = true;
      } else if (!k.holds() && f < best_other) {
        best_other = f;
        x_sqp = r.x;
        lambda_sqp = std::move(lambda);
      }
    }
    if (sqp_converged) {
      status = SolverStatus::kConverged;
      message = "KKT conditions hold under the keep-out constraints";
      found_by = Algorithm::kSLSQP;
    }
  }
  if (have_feasible && !sqp_converged) {
    // 3b. The augmented Lagrangian, warm from SQP's point and multipliers
    // when it found a feasible one.
    std::vector<double> g(static_cast<size_t>(m));
    double prev_violation = std::numeric_limits<double>::infinity();
    double f_free = free.efe.total;
    L.rho = std::clamp(10.0 * std::max(1.0, std::abs(f_free)) / std::max(1.0, static_cast<double>(m)),
                       1.0, 1e4);
    if (!x_sqp.empty()) L.lambda = lambda_sqp;
    status = SolverStatus::kStalled;
    for (outer = 0; outer < kMaxOuter; ++outer) {
      // Every inner solve is run to the first-order conditions of L (the
      // strategy's local chain: L-BFGS, its restart, SLSQP and MMA), also
      // under the `single` strategy: one NLopt run with its own stopping
      // rules leaves L's multipliers wrong. `single` keeps the first solve
      // to the unconstrained plan and the feasible point.
      SolverOptions o = options.solver;
      o.strategy = Strategy::kAuto;
      o.second_order = false;
      if (!budget(o)) {
        status = out_of_budget();
        break;
      }
      // The first solve starts from SQP's point (when it has one), the
      // unconstrained plan and the feasible point, the later ones from the
      // last point.
      std::vector<std::vector<double>> s = {x};
      if (outer == 0) {
        s = {x_free, x_feasible};
        if (!x_sqp.empty()) s.insert(s.begin(), x_sqp);
      }
      MinimizeResult mr = minimize(L, s, lower, upper, o, cancel);
      used += mr.evaluations;
      starts += mr.starts;
      local_solves += mr.local_solves;
      if (mr.status == SolverStatus::kCancelled) {
        return Status::Error(Code::kCancelled, "planning cancelled");
      }
      if (!mr.have_value) {
        status = mr.status;
        message = L.last_error.ok() ? mr.message : L.last_error.message;
        break;
      }
      x = mr.x;
      st = kev.evaluate(x.data(), g.data());
      if (!st.ok()) return st;
      double violation = 0;
      for (size_t i = 0; i < g.size(); ++i) {
        const double c = g[i] + kMargin;
        violation = std::max(violation, c);
        L.lambda[i] = std::max(0.0, L.lambda[i] + L.rho * c);
      }
      // The KKT test at x with the updated multipliers: the Lagrangian's
      // gradient is L's gradient there.
      std::vector<double> gf(n, 0.0);
      double f = 0;
      st = ev.evaluate(x.data(), gf.data(), f);
      if (!st.ok()) return st;
      const Kkt k = kkt_at(kev, x, g, f, std::move(gf), L.lambda, lower, upper,
                           options.solver.gradient_tolerance);
      lagrangian_pg = k.projected_gradient;
      tolerance = k.tolerance;
      max_multiplier = k.largest_multiplier;
      if (k.holds()) {
        status = SolverStatus::kConverged;
        message = "KKT conditions hold under the keep-out constraints";
        ++outer;
        break;
      }
      status = mr.status == SolverStatus::kConverged ? SolverStatus::kStalled : mr.status;
      message = mr.message;
      if (mr.status == SolverStatus::kMaxEvaluations || mr.status == SolverStatus::kTimeLimit ||
          mr.status == SolverStatus::kObjectiveFailed) {
        ++outer;
        break;
      }
      if (violation > kMargin && violation > 0.25 * prev_violation) L.rho = std::min(kMaxRho, 10.0 * L.rho);
      prev_violation = violation;
    }
    // The answer must satisfy the constraints whenever a point that does was
    // found: the feasible point of step 2 stands in for an AL point that
    // still violates them (its status says it is not a KKT point).
    KeepOutReport r;
    st = keep_out_report(kev, x.data(), r, false);
    if (!st.ok()) return st;
    if (!r.satisfied) {
      // A last feasibility solve from the AL point (no EFE evaluations)
      // moves it just inside; failing that, the feasible point of step 2.
      if (status == SolverStatus::kConverged) status = SolverStatus::kStalled;
      message = "the augmented Lagrangian stopped short of the KKT conditions; its plan, moved "
                "inside the keep-out constraints, is returned";
      FeasibilityObjective v(kev);
      SolverOptions o = options.solver;
      o.strategy = Strategy::kAuto;
      o.second_order = false;
      o.max_evaluations = std::min(200, options.solver.max_evaluations - used);
      o.time_limit_ms = 0;
      MinimizeResult mr;
      if (o.max_evaluations >= 1) {
        mr = minimize(v, std::vector<std::vector<double>>{x}, lower, upper, o, cancel);
        used += mr.evaluations;
        ++local_solves;
      }
      KeepOutReport rp;
      if (mr.have_value && keep_out_report(kev, mr.x.data(), rp, false).ok() && rp.satisfied) {
        x = mr.x;
      } else {
        x = x_feasible;
        message = "the augmented Lagrangian did not reach a feasible KKT point; the feasible plan "
                  "of the feasibility phase is returned";
      }
    }
  }

  // The answer: controls, the EFE breakdown and gradient, the keep-out report.
  out = PlanResult{};
  out.constrained = true;
  out.controls.resize(T, du);
  for (int t = 0; t < T; ++t) {
    for (int j = 0; j < du; ++j) out.controls(t, j) = x[static_cast<size_t>(t * du + j)];
  }
  std::vector<double> gf(n, 0.0);
  double total = 0;
  st = ev.evaluate(x.data(), gf.data(), total);
  if (!st.ok()) return st;
  out.gradient.resize(T, du);
  for (int t = 0; t < T; ++t) {
    for (int j = 0; j < du; ++j) out.gradient(t, j) = gf[static_cast<size_t>(t * du + j)];
  }
  st = ev.breakdown(x.data(), out.efe);
  if (!st.ok()) return st;
  st = keep_out_report(kev, x.data(), out.keep_out);
  if (!st.ok()) return st;
  if (status == SolverStatus::kConverged && !out.keep_out.satisfied) status = SolverStatus::kStalled;
  if (!have_feasible) {
    // The least-violating plan: the projected gradient reported is the
    // EFE's own (no multipliers apply).
    lagrangian_pg = projected_gradient_norm(x.data(), gf.data(), lower.data(), upper.data(),
                                            static_cast<int>(n));
    tolerance = options.solver.gradient_tolerance * std::max(1.0, std::abs(total));
  }
  out.solver_status = status;
  out.solver_message = message.empty() ? solver_status_meaning(status) : message;
  out.evaluations = used;
  out.starts = starts;
  out.local_solves = local_solves;
  out.escapes = free.escapes;
  out.curvature = Curvature::kNotChecked;
  out.algorithm = found_by;
  out.projected_gradient_norm = lagrangian_pg;
  out.gradient_tolerance = tolerance;
  out.outer_iterations = outer;
  out.max_multiplier = max_multiplier;
  out.time_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  return Status::Ok();
}

}  // namespace efeplan
