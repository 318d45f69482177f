// The default planning strategy (SolverOptions::strategy = kAuto) and the
// solver's report: the projected gradient against its closed form, saddle
// points left along negative curvature on functions whose minimisers are
// known, the budget as a hard limit, "converged" only where the first-order
// conditions hold, the same plan on any number of threads, and the short
// planning-quality benchmark (bench/plan_quality) as a regression test.
#include "test_support.hpp"  // first: see the note on -Wnull-dereference

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <thread>
#include <vector>

#include "efeplan/optimizer.hpp"
#include "efeplan/planner.hpp"
#include "problems.hpp"

namespace efeplan_test {
namespace {

using efeplan::Curvature;
using efeplan::MinimizeResult;
using efeplan::SolverOptions;
using efeplan::SolverStatus;
using efeplan::Strategy;

// Measured on the first 40 problems of seed 1 when the default was designed
// (bench/plan_quality: efeplan-plan-quality --problems 40).
constexpr int kQualityWithin = 37;
constexpr double kQualityWorstGap = 0.115;

class Counting : public efeplan::ObjectiveFunction {
 public:
  int calls = 0;
  double evaluate(const double* x, double* grad, int n) override {
    ++calls;
    return value(x, grad, n);
  }
  virtual double value(const double* x, double* grad, int n) = 0;
};

// sum_i (x_i^2 - 1)^2 + c sum_i x_i x_{i+1}: with c = 0 the minimisers are
// the 2^n sign patterns of +-1 (f = 0) and the origin is a stationary point
// with Hessian -4 I.
class DoubleWells : public Counting {
 public:
  double c = 0.0;
  double value(const double* x, double* grad, int n) override {
    double f = 0;
    for (int i = 0; i < n; ++i) {
      const double a = x[i] * x[i] - 1;
      f += a * a;
      if (grad != nullptr) grad[i] = 4 * a * x[i];
    }
    for (int i = 0; i + 1 < n; ++i) {
      f += c * x[i] * x[i + 1];
      if (grad != nullptr) {
        grad[i] += c * x[i + 1];
        grad[i + 1] += c * x[i];
      }
    }
    return f;
  }
};

// (x^2 - 1)^2 + y^2 on the line x = 0: a saddle at (0, 0), minima at (+-1, 0).
class Saddle2 : public Counting {
 public:
  double value(const double* x, double* grad, int /*n*/) override {
    const double a = x[0] * x[0] - 1;
    if (grad != nullptr) {
      grad[0] = 4 * a * x[0];
      grad[1] = 2 * x[1];
    }
    return a * a + x[1] * x[1];
  }
};

TEST(Strategy, ProjectedGradientNormMatchesItsDefinition) {
  // Interior: the largest |g_i|; on a bound, a component counts only when
  // descent (-g) points into the box.
  const std::vector<double> lo = {-1, -1, -1, -1}, hi = {1, 1, 1, 1};
  {
    const std::vector<double> x = {0, 0, 0, 0}, g = {0.1, -0.3, 0.2, 0};
    EXPECT_DOUBLE_EQ(efeplan::projected_gradient_norm(x.data(), g.data(), lo.data(), hi.data(), 4),
                     0.3);
  }
  {
    // x0 on the upper bound, pushed out (g < 0): held. x1 on the lower bound,
    // pushed out (g > 0): held. x2 on the upper bound with g > 0: descent goes
    // inside, counts. x3 interior: counts.
    const std::vector<double> x = {1, -1, 1, 0.5}, g = {-5, 7, 0.25, -0.125};
    EXPECT_DOUBLE_EQ(efeplan::projected_gradient_norm(x.data(), g.data(), lo.data(), hi.data(), 4),
                     0.25);
  }
  {
    // Scaling f (and g) by c scales the measure by c: with the tolerance
    // relative to |f|, the test is unchanged.
    const std::vector<double> x = {0.2, -1, 0.9, 1}, g = {3e-7, 4.0, -2e-7, -9.0};
    const double a = efeplan::projected_gradient_norm(x.data(), g.data(), lo.data(), hi.data(), 4);
    std::vector<double> gc = g;
    for (double& v : gc) v *= 1e20;
    const double b = efeplan::projected_gradient_norm(x.data(), gc.data(), lo.data(), hi.data(), 4);
    EXPECT_DOUBLE_EQ(a, 3e-7);
    EXPECT_DOUBLE_EQ(b, 3e-7 * 1e20);
  }
}

// The measure recomputed from its definition, for the plan tests below.
double pg_of(const Eigen::MatrixXd& u, const Eigen::MatrixXd& g, const efeplan::ControlBounds& b) {
  double m = 0;
  for (Eigen::Index t = 0; t < u.rows(); ++t) {
    for (Eigen::Index j = 0; j < u.cols(); ++j) {
      const double w = std::max(1.0, b.upper(j) - b.lower(j));
      const bool held = (u(t, j) <= b.lower(j) + 1e-9 * w && g(t, j) > 0) ||
                        (u(t, j) >= b.upper(j) - 1e-9 * w && g(t, j) < 0);
      if (!held) m = std::max(m, std::abs(g(t, j)));
    }
  }
  return m;
}

TEST(Strategy, SingleRunStopsOnTheSaddleAutoLeavesIt) {
  const std::vector<double> lo = {-2, -2}, hi = {2, 2}, x0 = {0.0, 0.7};
  SolverOptions single;
  single.strategy = Strategy::kSingle;
  single.relative_tolerance = 1e-14;
  Saddle2 f1;
  const MinimizeResult s = efeplan::minimize(f1, x0, lo, hi, single);
  // The gradient in x is exactly zero on x = 0: one run never leaves it.
  EXPECT_EQ(s.x[0], 0.0);
  EXPECT_NEAR(s.value, 1.0, 1e-9);
  EXPECT_EQ(s.curvature, Curvature::kNotChecked);

  SolverOptions automatic;
  automatic.starts = 0;  // only x0 and the origin, both on the line
  Saddle2 f2;
  const MinimizeResult a = efeplan::minimize(f2, x0, lo, hi, automatic);
  EXPECT_EQ(a.status, SolverStatus::kConverged) << a.message;
  EXPECT_NEAR(std::abs(a.x[0]), 1.0, 1e-5);
  EXPECT_NEAR(a.x[1], 0.0, 1e-5);
  EXPECT_LT(a.value, 1e-9);
  EXPECT_GE(a.escapes, 1);
  EXPECT_EQ(a.curvature, Curvature::kMinimum);
  // The Hessian at the minimum is diag(8, 2): the smallest Ritz value is 2.
  EXPECT_NEAR(a.min_curvature, 2.0, 1e-3);
  EXPECT_LE(a.projected_gradient_norm, a.gradient_tolerance);
  EXPECT_EQ(a.evaluations, f2.calls);
}

TEST(Strategy, EscapesRepeatedlyFromADegenerateSaddle) {
  for (int n : {3, 6, 10}) {
    for (double c : {0.0, 0.1}) {
      DoubleWells f;
      f.c = c;
      const std::vector<double> lo(static_cast<size_t>(n), -3.0), hi(static_cast<size_t>(n), 3.0),
          x0(static_cast<size_t>(n), 0.0);
      SolverOptions o;
      o.starts = 0;
      o.max_escapes = 16;
      const MinimizeResult r = efeplan::minimize(f, x0, lo, hi, o);
      EXPECT_EQ(r.status, SolverStatus::kConverged) << n << " " << r.message;
      EXPECT_EQ(r.curvature, Curvature::kMinimum) << n;
      // Every coordinate left the origin for a well near +-1.
      for (double v : r.x) EXPECT_GT(std::abs(v), 0.9) << n << " c " << c;
      EXPECT_LT(r.value, 1.0) << n;  // the origin has f = n
      EXPECT_GE(r.escapes, 1);
    }
  }
}

TEST(Strategy, BudgetIsAHardLimitAndTheReportNamesIt) {
  for (int budget : {1, 5, 17, 60}) {
    DoubleWells f;
    f.c = 0.3;
    const std::vector<double> lo(8, -3.0), hi(8, 3.0), x0(8, 0.1);
    SolverOptions o;
    o.max_evaluations = budget;
    const MinimizeResult r = efeplan::minimize(f, x0, lo, hi, o);
    EXPECT_LE(f.calls, budget);
    EXPECT_EQ(r.evaluations, f.calls);
    if (r.status != SolverStatus::kConverged) {
      EXPECT_EQ(r.status, SolverStatus::kMaxEvaluations) << budget << " " << r.message;
    } else {
      EXPECT_LE(r.projected_gradient_norm, r.gradient_tolerance);
    }
  }
}

// One SLSQP run on a badly scaled problem stops at once (NLopt's tolerances):
// the report says so instead of "converged".
TEST(Strategy, AStopShortOfTheFirstOrderConditionsIsNotConverged) {
  class Scaled : public Counting {
   public:
    double value(const double* x, double* grad, int n) override {
      double f = 0;
      for (int i = 0; i < n; ++i) {
        const double w = std::pow(10.0, 2 * i);
        f += w * (x[i] - 0.3) * (x[i] - 0.3);
        if (grad != nullptr) grad[i] = 2 * w * (x[i] - 0.3);
      }
      return f;
    }
  };
  SolverOptions o;
  o.strategy = Strategy::kSingle;
  o.algorithm = efeplan::Algorithm::kSLSQP;
  o.relative_tolerance = 1e-2;
  o.max_evaluations = 3;
  Scaled f;
  const std::vector<double> lo(4, -1.0), hi(4, 1.0), x0(4, -0.9);
  const MinimizeResult r = efeplan::minimize(f, x0, lo, hi, o);
  ASSERT_TRUE(r.have_projected_gradient);
  EXPECT_GT(r.projected_gradient_norm, r.gradient_tolerance);
  EXPECT_NE(r.status, SolverStatus::kConverged) << r.message;
  // The default from the same start reaches the minimiser 0.3.
  SolverOptions d;
  Scaled g;
  const MinimizeResult a = efeplan::minimize(g, x0, lo, hi, d);
  EXPECT_EQ(a.status, SolverStatus::kConverged) << a.message;
  for (double v : a.x) EXPECT_NEAR(v, 0.3, 1e-4);
}

// The planning-quality problems: every default plan that says "converged" has
// a projected gradient within its tolerance (recomputed here from the plan's
// own gradient), and the same plans come out on one thread and on four.
TEST(Strategy, ConvergedMeansFirstOrderAndPlansAreTheSameOnAnyThread) {
  const int count = 48;
  std::vector<efeplan::quality::Problem> problems;
  for (int k = 0; k < count; ++k) problems.push_back(efeplan::quality::make_problem(7, k));
  SolverOptions o;  // the default
  o.time_limit_ms = 0;  // bit for bit needs no wall-clock stop
  std::vector<efeplan::quality::Outcome> one(count), four(count);
  for (int k = 0; k < count; ++k) one[static_cast<size_t>(k)] = efeplan::quality::solve(problems[static_cast<size_t>(k)], o);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t]() {
      for (int k = t; k < count; k += 4) {
        four[static_cast<size_t>(k)] = efeplan::quality::solve(problems[static_cast<size_t>(k)], o);
      }
    });
  }
  for (auto& th : threads) th.join();
  int converged = 0;
  for (int k = 0; k < count; ++k) {
    const auto& a = one[static_cast<size_t>(k)];
    const auto& b = four[static_cast<size_t>(k)];
    ASSERT_TRUE(a.ok) << k;
    ASSERT_TRUE(b.ok) << k;
    EXPECT_EQ(a.plan.controls, b.plan.controls) << k;
    EXPECT_EQ(a.efe, b.efe) << k;
    EXPECT_EQ(a.plan.evaluations, b.plan.evaluations) << k;
    const auto& p = problems[static_cast<size_t>(k)];
    const double pg = pg_of(a.plan.controls, a.plan.gradient, p.bounds);
    EXPECT_DOUBLE_EQ(pg, a.plan.projected_gradient_norm) << k;
    EXPECT_NEAR(a.plan.gradient_tolerance, 1e-6 * std::max(1.0, std::abs(a.efe)), 1e-15);
    if (a.plan.converged()) {
      ++converged;
      EXPECT_LE(pg, a.plan.gradient_tolerance) << k << " " << p.label;
    } else {
      EXPECT_NE(a.plan.solver_status, SolverStatus::kConverged);
    }
  }
  std::cout << "[strategy] " << converged << " of " << count << " plans converged\n";
  EXPECT_GE(converged, count * 3 / 4);
}

// The short planning-quality benchmark: the default plan against the dense
// multi-start reference on 40 seeded problems. The counts are those measured
// when the strategy was designed; fewer matches or a larger worst gap is a
// regression.
TEST(Strategy, PlanQualityDoesNotRegress) {
  const int count = 40;
  int within = 0;
  double worst = 0;
  SolverOptions o;
  o.time_limit_ms = 0;
  for (int k = 0; k < count; ++k) {
    const auto p = efeplan::quality::make_problem(1, k);
    const auto d = efeplan::quality::solve(p, o);
    const auto r = efeplan::quality::reference(p);
    ASSERT_TRUE(d.ok && r.ok) << k;
    const double gap = efeplan::quality::relative_gap(d.efe, r.efe);
    if (gap <= 1e-6) {
      ++within;
    } else {
      std::cout << "[quality] #" << k << " " << p.label << ": " << d.efe << " vs " << r.efe
                << " (gap " << gap << ")\n";
    }
    worst = std::max(worst, gap);
  }
  std::cout << "[quality] within 1e-6 of the reference: " << within << " of " << count
            << ", worst gap " << worst << "\n";
  RecordProperty("within", within);
  EXPECT_GE(within, kQualityWithin);
  EXPECT_LE(worst, kQualityWorstGap);
}

}  // namespace
}  // namespace efeplan_test
