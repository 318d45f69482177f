// The keep-out planner: the EFE plan under the chance constraints
// g_i(u) = z_i(m_t(u)) - z* <= 0 of keep_out.hpp.
//
//  1. The unconstrained plan (plan() without disks, the caller's strategy).
//     When it satisfies the constraints it is the constrained optimum too
//     (the constrained minimum is never below the unconstrained one) and is
//     returned as it is.
//  2. Feasibility: the strategy of minimize() on V(u) = sum_i max(0, c_i)^2,
//     c_i = g_i + margin, from the unconstrained plan, the caller's start and
//     the default starts. It needs no EFE evaluation (microseconds). When no
//     start reaches V = 0, the answer is `infeasible` with the plan of the
//     smallest V: the least-violating plan.
//  3. Augmented Lagrangian (Powell-Hestenes-Rockafellar) with the strategy of
//     minimize() as the inner solver:
//        L(u) = f(u) + (1 / 2 rho) sum_i (max(0, lambda_i + rho c_i)^2 - lambda_i^2),
//     lambda_i <- max(0, lambda_i + rho c_i) after each inner solve, rho x 10
//     when the largest violation did not fall to a quarter. The first inner
//     solve runs from every start (the unconstrained plan, the feasible
//     point, the default starts), the later ones from the last point.
//
// The report is true: `converged` means the KKT conditions hold at the
// returned controls: every c_i <= 0 (so every bound is at most
// max_probability), the projected gradient of the Lagrangian
// f + sum lambda_i c_i (which is the gradient of L at an inner solution) is
// within gradient_tolerance * max(1, |f|), and complementarity
// |lambda_i c_i| is within the same tolerance.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cmath>
#include <limits>
#include <string>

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
  PlanOptions free_options = options;
  free_options.keep_out = KeepOut{};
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
  if (rep.satisfied) {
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

  // 2. Feasibility.
  {
    FeasibilityObjective v(kev);
    SolverOptions o = options.solver;
    o.second_order = false;
    if (!budget(o)) {
      status = options.solver.time_limit_ms > 0 ? SolverStatus::kTimeLimit
                                                : SolverStatus::kMaxEvaluations;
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

  // 3. Augmented Lagrangian.
  EfeEvaluator ev(model, belief, goal, objective, T);
  if (!ev.status().ok()) return ev.status();
  LagrangianObjective L(ev, kev);
  if (have_feasible) {
    std::vector<double> g(static_cast<size_t>(m));
    double prev_violation = std::numeric_limits<double>::infinity();
    double f_free = free.efe.total;
    L.rho = std::clamp(10.0 * std::max(1.0, std::abs(f_free)) / std::max(1.0, static_cast<double>(m)),
                       1.0, 1e4);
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
        status = options.solver.time_limit_ms > 0 &&
                         std::chrono::duration<double, std::milli>(Clock::now() - t0).count() >=
                             options.solver.time_limit_ms
                     ? SolverStatus::kTimeLimit
                     : SolverStatus::kMaxEvaluations;
        break;
      }
      // The first solve starts from the unconstrained plan and the feasible
      // point, the later ones from the last point.
      std::vector<std::vector<double>> s = {x};
      if (outer == 0) s = {x_free, x_feasible};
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
      kev.gradient(L.lambda.data(), gf.data());  // at x: the last evaluate()
      lagrangian_pg = projected_gradient_norm(x.data(), gf.data(), lower.data(), upper.data(),
                                              static_cast<int>(n));
      tolerance = options.solver.gradient_tolerance * std::max(1.0, std::abs(f));
      double complementarity = 0;
      max_multiplier = 0;
      for (size_t i = 0; i < g.size(); ++i) {
        complementarity = std::max(complementarity, std::abs(L.lambda[i] * (g[i] + kMargin)));
        max_multiplier = std::max(max_multiplier, L.lambda[i]);
      }
      if (violation <= kMargin && lagrangian_pg <= tolerance && complementarity <= tolerance) {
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
  out.algorithm = options.solver.algorithm;
  out.projected_gradient_norm = lagrangian_pg;
  out.gradient_tolerance = tolerance;
  out.outer_iterations = outer;
  out.max_multiplier = max_multiplier;
  out.time_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  return Status::Ok();
}

}  // namespace efeplan
