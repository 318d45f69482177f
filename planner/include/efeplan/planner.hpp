// The MAP control sequence of Eq. (MAP): argmin over the box of
// sum_t J_t(u_t) - ln p(u_t), by a gradient-based NLopt algorithm on the
// exact gradient of the expected free energy.
#pragma once

#include <atomic>
#include <optional>

#include "efeplan/efe.hpp"
#include "efeplan/keep_out.hpp"
#include "efeplan/optimizer.hpp"

namespace efeplan {

// Box bounds per control component, the same for every step.
struct ControlBounds {
  ControlVec lower;
  ControlVec upper;
  [[nodiscard]] Status validate(int du) const;
  static ControlBounds symmetric(int du, double limit);
};

struct PlanOptions {
  int horizon = 5;
  ControlBounds bounds = ControlBounds::symmetric(2, 1.0);
  SolverOptions solver;
  // Starting controls (horizon x D_u); zeros when absent.
  std::optional<Eigen::MatrixXd> initial_controls;
  // Chance constraints on the predicted positions (keep_out.hpp); none when
  // it has no disk.
  KeepOut keep_out;
};

struct PlanResult {
  Eigen::MatrixXd controls;   // horizon x D_u
  Eigen::MatrixXd gradient;   // d EFE / d controls at the plan
  EfeBreakdown efe;
  SolverStatus solver_status = SolverStatus::kFailure;
  std::string solver_message;
  int evaluations = 0;
  double time_ms = 0;
  // The solver's report at the plan (see optimizer.hpp): the first-order
  // measure and its tolerance, the second-order check, what was run.
  double projected_gradient_norm = 0;
  double gradient_tolerance = 0;
  Curvature curvature = Curvature::kNotChecked;
  double min_curvature = 0;
  int starts = 0, local_solves = 0, escapes = 0;
  Algorithm algorithm = Algorithm::kLBFGS;  // the local algorithm that found the plan
  // With keep-out constraints: the probabilities of the plan (per step, the
  // largest over the disks), whether they hold, and the largest multiplier.
  bool constrained = false;
  KeepOutReport keep_out;
  int outer_iterations = 0;   // augmented-Lagrangian updates (0 when SQP's point is returned)
  double max_multiplier = 0;  // the largest Lagrange multiplier estimate
  [[nodiscard]] bool converged() const { return solver_status == SolverStatus::kConverged; }
};

// Status is not ok for invalid inputs or when no usable plan was found.
// With options.keep_out disks the plan is solved under the chance
// constraints (plan_keep_out); `infeasible` is then a usable status.
Status plan(const Model& model, const Gaussian& belief, const Goal& goal,
            const Objective& objective, const PlanOptions& options, PlanResult& out,
            const std::atomic<bool>* cancel = nullptr);

// The constrained planner (keep_out_plan.cpp): SQP under the constraints,
// an augmented Lagrangian around the strategy of minimize() where SQP stops
// short. plan() calls it when there are disks.
Status plan_keep_out(const Model& model, const Gaussian& belief, const Goal& goal,
                     const Objective& objective, const PlanOptions& options, PlanResult& out,
                     const std::atomic<bool>* cancel = nullptr);

// The receding-horizon warm start: drop the first row, repeat the last one.
Eigen::MatrixXd shift_plan(const Eigen::MatrixXd& controls);

}  // namespace efeplan
