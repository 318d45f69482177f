#include "efeplan/planner.hpp"

#include <chrono>
#include <cmath>
#include <limits>
#include <string>

namespace efeplan {

Status ControlBounds::validate(int du) const {
  if (lower.size() != du || upper.size() != du) {
    return Status::Error(Code::kInvalidArgument,
                         "control bounds must have " + std::to_string(du) + " components");
  }
  for (int j = 0; j < du; ++j) {
    if (!std::isfinite(lower(j)) || !std::isfinite(upper(j))) {
      return Status::Error(Code::kInvalidArgument, "control bounds must be finite");
    }
    if (!(lower(j) <= upper(j))) {
      return Status::Error(Code::kInvalidArgument, "control bounds need lower <= upper");
    }
  }
  return Status::Ok();
}

ControlBounds ControlBounds::symmetric(int du, double limit) {
  ControlBounds b;
  b.lower = ControlVec::Constant(du, -limit);
  b.upper = ControlVec::Constant(du, limit);
  return b;
}

namespace {

class EfeObjective final : public ObjectiveFunction {
 public:
  explicit EfeObjective(EfeEvaluator& ev) : ev_(ev) {}
  double evaluate(const double* x, double* grad, int /*n*/) override {
    double total = 0.0;
    Status st = ev_.evaluate(x, grad, total);
    if (!st.ok()) {
      last_error_ = st;
      return std::numeric_limits<double>::quiet_NaN();
    }
    return total;
  }
  [[nodiscard]] const Status& last_error() const { return last_error_; }

 private:
  EfeEvaluator& ev_;
  Status last_error_;
};

}  // namespace

Status plan(const Model& model, const Gaussian& belief, const Goal& goal,
            const Objective& objective, const PlanOptions& options, PlanResult& out,
            const std::atomic<bool>* cancel) {
  if (!options.keep_out.empty()) {
    return plan_keep_out(model, belief, goal, objective, options, out, cancel);
  }
  const auto t0 = std::chrono::steady_clock::now();
  EfeEvaluator ev(model, belief, goal, objective, options.horizon);
  if (!ev.status().ok()) return ev.status();
  const int du = ev.control_dim();
  const int T = ev.horizon();
  Status st = options.bounds.validate(du);
  if (!st.ok()) return st;
  st = options.solver.validate();
  if (!st.ok()) return st;

  const auto n = static_cast<size_t>(T) * static_cast<size_t>(du);
  // Flat, step-major index of control component j at step t.
  const auto idx = [du](int t, int j) {
    return static_cast<size_t>(t) * static_cast<size_t>(du) + static_cast<size_t>(j);
  };
  std::vector<double> x0(n, 0.0), lower(n), upper(n);
  if (options.initial_controls) {
    const Eigen::MatrixXd& u0 = *options.initial_controls;
    if (u0.rows() != T || u0.cols() != du) {
      return Status::Error(Code::kInvalidArgument,
                           "initial_controls must be " + std::to_string(T) + "x" +
                               std::to_string(du));
    }
    if (!u0.allFinite()) return Status::Error(Code::kNonFinite, "initial_controls not finite");
    for (int t = 0; t < T; ++t) {
      for (int j = 0; j < du; ++j) x0[idx(t, j)] = u0(t, j);
    }
  }
  for (int t = 0; t < T; ++t) {
    for (int j = 0; j < du; ++j) {
      lower[idx(t, j)] = options.bounds.lower(j);
      upper[idx(t, j)] = options.bounds.upper(j);
    }
  }

  EfeObjective f(ev);
  // The default strategy's starts: the caller's (or zeros), the origin, and
  // constant-control and uniform sequences over the control box.
  MinimizeResult mr =
      minimize(f, default_starts(x0, lower, upper, options.solver.starts, du), lower, upper,
               options.solver, cancel);
  out.solver_status = mr.status;
  out.solver_message = mr.message;
  out.evaluations = mr.evaluations;
  out.starts = mr.starts;
  out.local_solves = mr.local_solves;
  out.escapes = mr.escapes;
  out.curvature = mr.curvature;
  out.min_curvature = mr.min_curvature;
  out.algorithm = mr.algorithm;
  out.gradient_tolerance = mr.gradient_tolerance;
  if (mr.status == SolverStatus::kObjectiveFailed && !f.last_error().ok()) {
    out.solver_message = f.last_error().message;
  }
  if (mr.status == SolverStatus::kCancelled) {
    return Status::Error(Code::kCancelled, "planning cancelled");
  }
  if (!mr.have_value || !solver_status_usable(mr.status)) {
    const Status& fe = f.last_error();
    if (!fe.ok()) return fe;
    return Status::Error(Code::kInvalidArgument, "planning failed: " + out.solver_message);
  }
  out.controls.resize(T, du);
  for (int t = 0; t < T; ++t) {
    for (int j = 0; j < du; ++j) out.controls(t, j) = mr.x[idx(t, j)];
  }
  // The plan's gradient: the solver's evaluation at its best point (the
  // evaluator is deterministic, so it is the one a new evaluation would
  // give); one more evaluation, outside the solver's count, when the best
  // point came without it.
  std::vector<double> g = mr.gradient;
  if (g.size() != n) {
    g.assign(n, 0.0);
    double total = 0.0;
    st = ev.evaluate(mr.x.data(), g.data(), total);
    if (!st.ok()) return st;
  }
  out.gradient.resize(T, du);
  for (int t = 0; t < T; ++t) {
    for (int j = 0; j < du; ++j) out.gradient(t, j) = g[idx(t, j)];
  }
  // The first-order measure of the returned plan, from this evaluation's
  // gradient (the same point the solver reported on).
  out.projected_gradient_norm = projected_gradient_norm(mr.x.data(), g.data(), lower.data(),
                                                        upper.data(), static_cast<int>(n));
  if (out.solver_status == SolverStatus::kConverged &&
      !(out.projected_gradient_norm <= out.gradient_tolerance)) {
    out.solver_status = SolverStatus::kStalled;  // never claim what does not hold
  }
  st = ev.breakdown(mr.x.data(), out.efe);
  if (!st.ok()) return st;
  out.time_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return Status::Ok();
}

Eigen::MatrixXd shift_plan(const Eigen::MatrixXd& controls) {
  Eigen::MatrixXd s = controls;
  const auto T = controls.rows();
  if (T > 1) {
    s.topRows(T - 1) = controls.bottomRows(T - 1);
    s.row(T - 1) = controls.row(T - 1);
  }
  return s;
}

}  // namespace efeplan
