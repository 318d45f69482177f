// efeplan::plan, the MAP control sequence of Eq. (MAP): bounds respected,
// the returned EFE no worse than at zeros, than 20 random control sequences
// and than 20 random starts of the solver; the returned breakdown and
// gradient against an independent computation; warm starts, the receding
// horizon shift, the time limit, cancellation and invalid inputs.
#include "test_support.hpp"  // first: see the note on -Wnull-dereference

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <iostream>
#include <limits>
#include <thread>
#include <vector>

#include "efeplan/planner.hpp"
#include "efeplan/presets.hpp"

namespace efeplan_test {
namespace {

using efeplan::Code;
using efeplan::Gaussian;
using efeplan::Objective;
using efeplan::PlanOptions;
using efeplan::PlanResult;
using efeplan::SolverStatus;

std::vector<double> flat(const Eigen::MatrixXd& U) {
  std::vector<double> u(static_cast<size_t>(U.size()));
  for (int t = 0; t < U.rows(); ++t)
    for (int j = 0; j < U.cols(); ++j) u[static_cast<size_t>(t * U.cols() + j)] = U(t, j);
  return u;
}

double efe_at(const efeplan::Scenario& sc, const Objective& obj, int T,
              const std::vector<double>& u) {
  efeplan::EfeEvaluator ev(sc.model, sc.initial_belief, sc.goal, obj, T);
  double v = std::numeric_limits<double>::quiet_NaN();
  if (!ev.evaluate(u.data(), nullptr, v).ok()) return std::numeric_limits<double>::infinity();
  return v;
}

Eigen::MatrixXd random_in_box(int T, const efeplan::ControlBounds& b, TestRng& rng) {
  Eigen::MatrixXd U(T, b.lower.size());
  for (int t = 0; t < T; ++t)
    for (int j = 0; j < U.cols(); ++j) U(t, j) = rng.uniform(b.lower(j), b.upper(j));
  return U;
}

struct Setting {
  std::string name;
  Objective obj;
  PlanOptions opt;
};

std::vector<Setting> settings() {
  const efeplan::Scenario sc = efeplan::presets::kouw2024();
  std::vector<Setting> out;
  for (const char* n : {"EFE1", "EFE2", "EFER", "EFEU", "MPC"}) {
    const efeplan::Agent a = efeplan::presets::kouw2024_agent(n);
    out.push_back({std::string(n) + " lbfgs", a.objective, sc.plan});
    PlanOptions o = sc.plan;
    o.solver.algorithm = efeplan::Algorithm::kSLSQP;
    o.bounds.lower << -0.3, -1.0;
    o.bounds.upper << 0.8, 0.4;
    out.push_back({std::string(n) + " slsqp asym", a.objective, o});
  }
  return out;
}

TEST(Planner, BoundsZerosRandomPointsAndRandomStarts) {
  const efeplan::Scenario sc = efeplan::presets::kouw2024();
  TestRng rng(501);
  for (const Setting& s : settings()) {
    const int T = s.opt.horizon;
    PlanResult pr;
    const efeplan::Status st =
        efeplan::plan(sc.model, sc.initial_belief, sc.goal, s.obj, s.opt, pr);
    ASSERT_TRUE(st.ok()) << s.name << ": " << st.message;
    ASSERT_EQ(pr.controls.rows(), T);
    ASSERT_EQ(pr.controls.cols(), 2);
    for (int t = 0; t < T; ++t) {
      for (int j = 0; j < 2; ++j) {
        EXPECT_GE(pr.controls(t, j), s.opt.bounds.lower(j)) << s.name;
        EXPECT_LE(pr.controls(t, j), s.opt.bounds.upper(j)) << s.name;
      }
    }
    EXPECT_TRUE(efeplan::solver_status_usable(pr.solver_status))
        << s.name << " " << pr.solver_message;
    EXPECT_GT(pr.evaluations, 0);
    // The reported EFE is the EFE of the returned controls, by the
    // independent computation.
    const std::vector<double> u = flat(pr.controls);
    const RefEfe ref = ref_efe(sc.model, Vec(sc.initial_belief.mean), Mat(sc.initial_belief.cov),
                               Vec(sc.goal.mean), Mat(sc.goal.cov), s.obj, T, u);
    EXPECT_NEAR(pr.efe.total, ref.total, 1e-9 * std::max(1.0, std::abs(ref.total)) + ref.tol)
        << s.name;
    ASSERT_EQ(static_cast<int>(pr.efe.steps.size()), T);
    const double f = pr.efe.total;
    const double tol = 1e-9 * std::max(1.0, std::abs(f));
    const double f_zero =
        efe_at(sc, s.obj, T, std::vector<double>(static_cast<size_t>(2 * T), 0.0));
    EXPECT_LE(f, f_zero + tol) << s.name;
    double best_point = std::numeric_limits<double>::infinity(), best_start = best_point;
    int better_starts = 0;
    for (int k = 0; k < 20; ++k) {
      const Eigen::MatrixXd U0 = random_in_box(T, s.opt.bounds, rng);
      best_point = std::min(best_point, efe_at(sc, s.obj, T, flat(U0)));
      PlanOptions o = s.opt;
      o.initial_controls = U0;
      PlanResult rk;
      if (efeplan::plan(sc.model, sc.initial_belief, sc.goal, s.obj, o, rk).ok()) {
        best_start = std::min(best_start, rk.efe.total);
        if (rk.efe.total < f - 1e-6 * std::max(1.0, std::abs(f))) ++better_starts;
      }
    }
    EXPECT_LE(f, best_point + tol) << s.name << ": a random control sequence beats the plan";
    // Random starts of the solver: the plan from zeros must be as good as the
    // best of them (up to a small tolerance).
    const double start_tol = 1e-6 * std::max(1.0, std::abs(f));
    EXPECT_LE(f, best_start + start_tol)
        << s.name << ": plan from zeros " << f << ", best of 20 random starts " << best_start
        << " (" << better_starts << " starts better)";
    std::cout << "[plan] " << s.name << ": EFE " << f << " (zeros " << f_zero
              << ", best random point " << best_point << ", best random start " << best_start
              << ", " << better_starts << "/20 starts better), "
              << efeplan::solver_status_name(pr.solver_status) << ", " << pr.evaluations
              << " evaluations, " << pr.time_ms << " ms\n";
  }
}

// The returned gradient against central differences of the returned EFE
// (the plan's EFE itself is checked against the independent computation
// above; that computation forms C = Sigma - Gamma^T S^-1 Gamma from its
// definition, which cancels to about 1e-9 relative, too noisy to
// difference), and first-order optimality in the box (projected gradient)
// for converged plans.
TEST(Planner, ReturnedGradientAndOptimality) {
  const efeplan::Scenario sc = efeplan::presets::kouw2024();
  for (const Setting& s : settings()) {
    PlanResult pr;
    ASSERT_TRUE(efeplan::plan(sc.model, sc.initial_belief, sc.goal, s.obj, s.opt, pr).ok());
    const int T = s.opt.horizon, n = 2 * T;
    const std::vector<double> u = flat(pr.controls);
    efeplan::EfeEvaluator ev(sc.model, sc.initial_belief, sc.goal, s.obj, T);
    double f0 = 0;
    ASSERT_TRUE(ev.evaluate(u.data(), nullptr, f0).ok());
    EXPECT_NEAR(f0, pr.efe.total, 1e-12 * std::abs(f0));  // summed in another order
    // UT at alpha = 1e-3: its values carry ~1e-9 of rounding, so a larger step.
    const double h = s.obj.approximation == efeplan::Approximation::kUT ? 2e-2 : 1e-4;
    Vec fd(n);
    for (int i = 0; i < n; ++i) {
      fd(i) = central_diff(
          [&](double t) {
            std::vector<double> v = u;
            v[static_cast<size_t>(i)] += t;
            Vec out(1);
            EXPECT_TRUE(ev.evaluate(v.data(), nullptr, out(0)).ok());
            return out;
          },
          h)(0);
    }
    const Vec g = Eigen::Map<const Vec>(flat(pr.gradient).data(), n);
    const double noise = (s.obj.approximation == efeplan::Approximation::kUT ? 1e-8 : 0.0) +
                         15 * std::numeric_limits<double>::epsilon() * std::abs(pr.efe.total) / h;
    EXPECT_LE((g - fd).norm(), 1e-6 * fd.norm() + noise * std::sqrt(double(n)) * 1.5)
        << s.name << "\nlib " << g.transpose() << "\nfd  " << fd.transpose();
    if (pr.solver_status != SolverStatus::kConverged) continue;
    // Projected gradient: zero in the interior, pointing out of the box at
    // an active bound.
    double worst = 0;
    for (int t = 0; t < T; ++t) {
      for (int j = 0; j < 2; ++j) {
        const double x = pr.controls(t, j), gj = pr.gradient(t, j);
        const double lo = s.opt.bounds.lower(j), hi = s.opt.bounds.upper(j);
        double viol = std::abs(gj);
        if (x <= lo + 1e-6) viol = std::max(0.0, -gj);
        if (x >= hi - 1e-6) viol = std::max(0.0, gj);
        worst = std::max(worst, viol);
      }
    }
    EXPECT_LE(worst, 1e-2 * std::max(1.0, fd.norm())) << s.name;
    std::cout << "[plan KKT] " << s.name << ": max projected-gradient violation " << worst
              << " (|grad| " << fd.norm() << ")\n";
  }
}

TEST(Planner, ShiftPlanDropsTheFirstRowAndRepeatsTheLast) {
  Eigen::MatrixXd U(3, 2);
  U << 1, 2, 3, 4, 5, 6;
  Eigen::MatrixXd expected(3, 2);
  expected << 3, 4, 5, 6, 5, 6;
  EXPECT_EQ(efeplan::shift_plan(U), expected);
  Eigen::MatrixXd one(1, 2);
  one << 7, 8;
  EXPECT_EQ(efeplan::shift_plan(one), one);
}

TEST(Planner, WarmStartFromThePreviousPlanIsNoWorse) {
  const efeplan::Scenario sc = efeplan::presets::kouw2024();
  for (const Setting& s : settings()) {
    PlanResult first;
    ASSERT_TRUE(efeplan::plan(sc.model, sc.initial_belief, sc.goal, s.obj, s.opt, first).ok());
    PlanOptions o = s.opt;
    o.initial_controls = first.controls;
    PlanResult again;
    ASSERT_TRUE(efeplan::plan(sc.model, sc.initial_belief, sc.goal, s.obj, o, again).ok());
    EXPECT_LE(again.efe.total, first.efe.total + 1e-9 * std::max(1.0, std::abs(first.efe.total)))
        << s.name;
    // Starting outside the box is clamped into it.
    o.initial_controls = Eigen::MatrixXd::Constant(s.opt.horizon, 2, 5.0);
    PlanResult clamped;
    ASSERT_TRUE(efeplan::plan(sc.model, sc.initial_belief, sc.goal, s.obj, o, clamped).ok());
    EXPECT_LE(clamped.controls.maxCoeff(), s.opt.bounds.upper.maxCoeff());
  }
}

TEST(Planner, InvalidInputsAndCancellation) {
  const efeplan::Scenario sc = efeplan::presets::kouw2024();
  const Objective obj = efeplan::presets::kouw2024_agent("EFE2").objective;
  PlanResult pr;
  PlanOptions o = sc.plan;
  o.horizon = 0;
  EXPECT_FALSE(efeplan::plan(sc.model, sc.initial_belief, sc.goal, obj, o, pr).ok());
  o = sc.plan;
  o.bounds.lower << 1.0, -1.0;
  o.bounds.upper << -1.0, 1.0;
  EXPECT_EQ(efeplan::plan(sc.model, sc.initial_belief, sc.goal, obj, o, pr).code,
            Code::kInvalidArgument);
  o = sc.plan;
  o.bounds = efeplan::ControlBounds::symmetric(3, 1.0);
  EXPECT_FALSE(efeplan::plan(sc.model, sc.initial_belief, sc.goal, obj, o, pr).ok());
  o = sc.plan;
  o.initial_controls = Eigen::MatrixXd::Zero(o.horizon + 1, 2);
  EXPECT_FALSE(efeplan::plan(sc.model, sc.initial_belief, sc.goal, obj, o, pr).ok());
  o = sc.plan;
  o.initial_controls = Eigen::MatrixXd::Constant(o.horizon, 2, std::nan(""));
  EXPECT_FALSE(efeplan::plan(sc.model, sc.initial_belief, sc.goal, obj, o, pr).ok());
  o = sc.plan;
  o.solver.max_evaluations = 0;
  EXPECT_EQ(efeplan::plan(sc.model, sc.initial_belief, sc.goal, obj, o, pr).code,
            Code::kInvalidArgument);
  // A belief on the station: no usable plan, a clear status, no NaN controls.
  Gaussian at = sc.initial_belief;
  at.mean.setZero();
  PlanResult bad;
  const efeplan::Status st = efeplan::plan(sc.model, at, sc.goal, obj, sc.plan, bad);
  EXPECT_FALSE(st.ok());
  EXPECT_EQ(st.code, Code::kSingularSensor) << st.message;
  EXPECT_FALSE(bad.controls.hasNaN());
  // Cancelled before the first evaluation.
  std::atomic<bool> cancel{true};
  PlanResult cr;
  const efeplan::Status cs =
      efeplan::plan(sc.model, sc.initial_belief, sc.goal, obj, sc.plan, cr, &cancel);
  EXPECT_EQ(cs.code, Code::kCancelled);
  EXPECT_EQ(cr.solver_status, SolverStatus::kCancelled);
}

TEST(Planner, TimeLimitIsHonoured) {
  const efeplan::Scenario sc = efeplan::presets::kouw2024();
  Objective obj = efeplan::presets::kouw2024_agent("EFEU").objective;
  for (efeplan::Algorithm a :
       {efeplan::Algorithm::kMMA, efeplan::Algorithm::kCCSAQ, efeplan::Algorithm::kLBFGS}) {
    PlanOptions o = sc.plan;
    o.horizon = 10;
    o.solver.algorithm = a;
    o.solver.relative_tolerance = 0;  // no convergence test: only the limits stop it
    o.solver.max_evaluations = 100000000;
    o.solver.time_limit_ms = 5;
    PlanResult pr;
    ASSERT_TRUE(efeplan::plan(sc.model, sc.initial_belief, sc.goal, obj, o, pr).ok());
    // Slack for one evaluation, the final breakdown and a loaded machine.
    EXPECT_LE(pr.time_ms, 5.0 + 100.0) << efeplan::algorithm_name(a);
    // A run that went clearly past the limit must say so.
    if (pr.time_ms > 5.0 + 5.0) {
      EXPECT_EQ(pr.solver_status, SolverStatus::kTimeLimit) << efeplan::algorithm_name(a);
    }
    std::cout << "[plan] " << efeplan::algorithm_name(a)
              << " time limit 5 ms, no tolerance: " << efeplan::solver_status_name(pr.solver_status)
              << " after " << pr.time_ms << " ms, " << pr.evaluations << " evaluations\n";
  }
}

TEST(Planner, ConcurrentPlansAreIdenticalToSequentialOnes) {
  const efeplan::Scenario sc = efeplan::presets::kouw2024();
  const auto ss = settings();
  std::vector<PlanResult> seq(ss.size()), par(ss.size());
  for (size_t i = 0; i < ss.size(); ++i)
    ASSERT_TRUE(
        efeplan::plan(sc.model, sc.initial_belief, sc.goal, ss[i].obj, ss[i].opt, seq[i]).ok());
  auto work = [&](size_t start) {
    for (size_t i = start; i < ss.size(); i += 2)
      (void)efeplan::plan(sc.model, sc.initial_belief, sc.goal, ss[i].obj, ss[i].opt, par[i]);
  };
  std::thread a(work, 0), b(work, 1);
  a.join();
  b.join();
  for (size_t i = 0; i < ss.size(); ++i) {
    EXPECT_EQ(seq[i].controls, par[i].controls) << ss[i].name;
    EXPECT_EQ(seq[i].efe.total, par[i].efe.total) << ss[i].name;
  }
}

}  // namespace
}  // namespace efeplan_test
