// efeplan::minimize: box-constrained solutions against independently known
// minimisers, and each NLopt failure mode contained: an objective that
// throws, one that returns NaN, a solver stopped by roundoff or failure, the
// evaluation budget, the wall-clock limit, the cancel flag and invalid options.
#include "test_support.hpp"  // first: see the note on -Wnull-dereference

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <future>
#include <iostream>
#include <limits>
#include <stdexcept>
#include <thread>
#include <vector>

#include "efeplan/optimizer.hpp"

namespace efeplan_test {
namespace {

using efeplan::Algorithm;
using efeplan::MinimizeResult;
using efeplan::SolverOptions;
using efeplan::SolverStatus;

const std::vector<Algorithm> kAllAlgorithms = {Algorithm::kSLSQP,   Algorithm::kLBFGS,
                                               Algorithm::kMMA,     Algorithm::kCCSAQ,
                                               Algorithm::kTNewton, Algorithm::kVar2};

// Records every point it is asked about and the best finite value seen.
class Recording : public efeplan::ObjectiveFunction {
 public:
  std::vector<std::vector<double>> points;
  std::vector<double> best_x;
  double best = std::numeric_limits<double>::infinity();
  int calls = 0;
  bool bad_gradient = false;  // set by value() when it returns a non-finite gradient
  int first_bad_call = 0;     // the first call that returned a non-finite value or gradient

  double evaluate(const double* x, double* grad, int n) override {
    ++calls;
    points.emplace_back(x, x + n);
    bad_gradient = false;
    const double v = value(x, grad, n);
    if ((!std::isfinite(v) || bad_gradient) && first_bad_call == 0) first_bad_call = calls;
    if (std::isfinite(v) && !bad_gradient && v < best) {
      best = v;
      best_x.assign(x, x + n);
    }
    return v;
  }
  virtual double value(const double* x, double* grad, int n) = 0;
};

// sum_i w_i (x_i - c_i)^2: the box minimiser is clamp(c, lower, upper).
class Separable : public Recording {
 public:
  std::vector<double> w, c;
  double value(const double* x, double* grad, int n) override {
    double f = 0;
    for (int i = 0; i < n; ++i) {
      const double d = x[i] - c[static_cast<size_t>(i)];
      f += w[static_cast<size_t>(i)] * d * d;
      if (grad != nullptr) grad[i] = 2 * w[static_cast<size_t>(i)] * d;
    }
    return f;
  }
};

// (1/2) x^T P x - q^T x.
class Quadratic : public Recording {
 public:
  Mat P;
  Vec q;
  double value(const double* x, double* grad, int n) override {
    const Eigen::Map<const Vec> xv(x, n);
    if (grad != nullptr) Eigen::Map<Vec>(grad, n) = P * xv - q;
    return 0.5 * xv.dot(P * xv) - q.dot(xv);
  }
};

class Rosenbrock : public Recording {
 public:
  double value(const double* x, double* grad, int n) override {
    double f = 0;
    if (grad != nullptr) std::fill(grad, grad + n, 0.0);
    for (int i = 0; i + 1 < n; ++i) {
      const double a = x[i + 1] - x[i] * x[i], b = 1 - x[i];
      f += 100 * a * a + b * b;
      if (grad != nullptr) {
        grad[i] += -400 * a * x[i] - 2 * b;
        grad[i + 1] += 200 * a;
      }
    }
    return f;
  }
};

// The classic Rosenbrock start (-1.2, 1, -1.2, 1, ...); from all -1 some
// algorithms (CCSAQ) step onto the minimiser (1, ..., 1) at once.
std::vector<double> rosen_start(int n) {
  std::vector<double> x(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) x[static_cast<size_t>(i)] = i % 2 == 0 ? -1.2 : 1.0;
  return x;
}

bool within(const std::vector<double>& x, const std::vector<double>& lo,
            const std::vector<double>& hi) {
  for (size_t i = 0; i < x.size(); ++i)
    if (!(x[i] >= lo[i] && x[i] <= hi[i])) return false;
  return true;
}

// One run of one algorithm: what these tests are about.
SolverOptions options(Algorithm a) {
  SolverOptions o;
  o.strategy = efeplan::Strategy::kSingle;
  o.algorithm = a;
  o.time_limit_ms = 0;
  o.max_evaluations = 5000;
  o.relative_tolerance = 1e-12;
  return o;
}

TEST(Optimizer, AlgorithmAndStatusNames) {
  for (Algorithm a : kAllAlgorithms) {
    Algorithm b = Algorithm::kSLSQP;
    EXPECT_TRUE(efeplan::parse_algorithm(efeplan::algorithm_name(a), b))
        << efeplan::algorithm_name(a);
    EXPECT_EQ(a, b);
  }
  Algorithm b;
  EXPECT_FALSE(efeplan::parse_algorithm("LD_NOTHING", b));
  EXPECT_FALSE(efeplan::parse_algorithm("", b));
  EXPECT_STREQ(efeplan::algorithm_name(Algorithm::kSLSQP), "LD_SLSQP");
  EXPECT_STREQ(efeplan::algorithm_name(Algorithm::kLBFGS), "LD_LBFGS");
  EXPECT_STREQ(efeplan::algorithm_name(Algorithm::kMMA), "LD_MMA");
  EXPECT_STREQ(efeplan::algorithm_name(Algorithm::kCCSAQ), "LD_CCSAQ");
  for (SolverStatus s : {SolverStatus::kConverged, SolverStatus::kMaxEvaluations,
                         SolverStatus::kTimeLimit, SolverStatus::kRoundoffLimited}) {
    EXPECT_TRUE(efeplan::solver_status_usable(s)) << efeplan::solver_status_name(s);
  }
  for (SolverStatus s :
       {SolverStatus::kCancelled, SolverStatus::kInvalidArgument, SolverStatus::kOutOfMemory}) {
    EXPECT_FALSE(efeplan::solver_status_usable(s)) << efeplan::solver_status_name(s);
  }
}

TEST(Optimizer, BoxConstrainedMinimiserForEveryAlgorithm) {
  for (Algorithm a : kAllAlgorithms) {
    Separable f;
    f.w = {1.0, 3.0, 0.5, 2.0, 1.0, 10.0};
    f.c = {0.3, 2.5, -3.0, -0.2, 1.0, 0.999};
    const std::vector<double> lo = {-1, -1, -1, -1, -1, -1}, hi = {1, 1, 1, 0.5, 0.2, 1};
    const std::vector<double> x0 = {5.0, -5.0, 0.0, 0.1, -0.3, 0.0};  // partly outside: clamped
    const MinimizeResult r = efeplan::minimize(f, x0, lo, hi, options(a));
    EXPECT_TRUE(efeplan::solver_status_usable(r.status))
        << efeplan::algorithm_name(a) << " " << r.message;
    ASSERT_EQ(r.x.size(), 6u);
    for (size_t i = 0; i < 6; ++i) {
      const double expected = std::clamp(f.c[i], lo[i], hi[i]);
      EXPECT_NEAR(r.x[i], expected, 1e-4) << efeplan::algorithm_name(a) << " x" << i;
    }
    EXPECT_TRUE(within(r.x, lo, hi)) << efeplan::algorithm_name(a);
    for (const auto& p : f.points) EXPECT_TRUE(within(p, lo, hi)) << efeplan::algorithm_name(a);
    ASSERT_FALSE(f.points.empty());
    EXPECT_EQ(f.points[0][0], 1.0);  // x0 clamped into the box
    EXPECT_EQ(f.points[0][1], -1.0);
    EXPECT_TRUE(r.have_value);
    EXPECT_EQ(r.value, f.best);
    EXPECT_EQ(r.x, f.best_x);
    EXPECT_EQ(r.evaluations, f.calls);
    EXPECT_GE(r.time_ms, 0.0);
  }
}

// A coupled convex quadratic: the box minimiser from a long run of projected
// gradient descent (independent of NLopt).
TEST(Optimizer, CoupledQuadraticMatchesProjectedGradientDescent) {
  TestRng rng(401);
  for (int trial = 0; trial < 4; ++trial) {
    const int n = 5;
    Quadratic f;
    f.P = random_spd(n, 0.5, 5.0, rng);
    f.q = 3.0 * rng.normal_vec(n);
    const Vec lo = -Vec::Ones(n), hi = Vec::Ones(n);
    Vec x = Vec::Zero(n);
    const double step = 1.0 / 5.0;
    for (int it = 0; it < 200000; ++it) x = (x - step * (f.P * x - f.q)).cwiseMax(lo).cwiseMin(hi);
    for (Algorithm a : {Algorithm::kSLSQP, Algorithm::kLBFGS, Algorithm::kMMA, Algorithm::kCCSAQ}) {
      Quadratic g = f;
      g.points.clear();
      const MinimizeResult r =
          efeplan::minimize(g, std::vector<double>(static_cast<size_t>(n), 0.0),
                            std::vector<double>(lo.data(), lo.data() + n),
                            std::vector<double>(hi.data(), hi.data() + n), options(a));
      EXPECT_TRUE(efeplan::solver_status_usable(r.status)) << r.message;
      const Vec xr = Eigen::Map<const Vec>(r.x.data(), n);
      EXPECT_LE((xr - x).norm(), 1e-4) << efeplan::algorithm_name(a) << "\n"
                                       << xr.transpose() << "\n"
                                       << x.transpose();
    }
  }
}

class Throwing : public Rosenbrock {
 public:
  int throw_at = 5;
  bool std_exception = true;
  double value(const double* x, double* grad, int n) override {
    if (calls > throw_at) {
      if (std_exception) throw std::runtime_error("model blew up");
      throw 42;  // not a std::exception
    }
    return Rosenbrock::value(x, grad, n);
  }
};

TEST(Optimizer, ObjectiveThatThrowsKeepsTheBestPointAndNothingEscapes) {
  for (Algorithm a : kAllAlgorithms) {
    for (bool std_exc : {true, false}) {
      for (int at : {0, 5}) {
        Throwing f;
        f.throw_at = at;
        f.std_exception = std_exc;
        const std::vector<double> lo(4, -2.0), hi(4, 2.0), x0 = {-1.2, 1.0, -0.5, 0.3};
        MinimizeResult r;
        EXPECT_NO_THROW(r = efeplan::minimize(f, x0, lo, hi, options(a)));
        EXPECT_EQ(r.status, SolverStatus::kObjectiveFailed)
            << efeplan::algorithm_name(a) << " " << r.message;
        EXPECT_FALSE(r.message.empty());
        EXPECT_EQ(f.calls, at + 1) << "the solver kept calling a failed objective";
        EXPECT_EQ(r.evaluations, f.calls);
        if (at == 0) {
          EXPECT_FALSE(r.have_value);
          EXPECT_EQ(r.x, x0);
        } else {
          EXPECT_TRUE(r.have_value);
          EXPECT_EQ(r.x, f.best_x);
          EXPECT_EQ(r.value, f.best);
        }
      }
    }
  }
}

class NaNAfter : public Rosenbrock {
 public:
  int after = 5;
  int mode = 0;  // 0: NaN value, 1: +inf value, 2: NaN gradient with a finite value
  double value(const double* x, double* grad, int n) override {
    const double v = Rosenbrock::value(x, grad, n);
    if (calls <= after) return v;
    if (mode == 2) {
      if (grad != nullptr) {
        grad[0] = std::numeric_limits<double>::quiet_NaN();
        bad_gradient = true;
      }
      return v;
    }
    return mode == 0 ? std::numeric_limits<double>::quiet_NaN()
                     : std::numeric_limits<double>::infinity();
  }
};

TEST(Optimizer, NonFiniteObjectiveStopsPromptlyWithoutNaNControls) {
  for (Algorithm a : kAllAlgorithms) {
    for (int mode : {0, 1, 2}) {
      NaNAfter f;
      f.mode = mode;
      const std::vector<double> lo(4, -2.0), hi(4, 2.0), x0 = {-1.2, 1.0, -0.5, 0.3};
      SolverOptions o = options(a);
      o.max_evaluations = 1000000;  // only the library's own handling can stop it
      auto fut =
          std::async(std::launch::async, [&]() { return efeplan::minimize(f, x0, lo, hi, o); });
      ASSERT_EQ(fut.wait_for(std::chrono::seconds(60)), std::future_status::ready)
          << "minimize hangs";
      const MinimizeResult r = fut.get();
      if (f.first_bad_call == 0) {
        // (mode 2) the solver finished without asking for a gradient after the
        // switch: nothing non-finite was ever returned.
        EXPECT_TRUE(efeplan::solver_status_usable(r.status));
        continue;
      }
      EXPECT_EQ(r.status, SolverStatus::kObjectiveFailed)
          << efeplan::algorithm_name(a) << " mode " << mode << ": " << r.message;
      // Nothing is evaluated after the first non-finite answer.
      EXPECT_EQ(f.calls, f.first_bad_call) << efeplan::algorithm_name(a) << " mode " << mode;
      for (double v : r.x) EXPECT_TRUE(std::isfinite(v));
      EXPECT_TRUE(within(r.x, lo, hi));
      EXPECT_TRUE(std::isfinite(r.value));
      EXPECT_EQ(r.x, f.best_x);
      EXPECT_EQ(r.value, f.best);
    }
  }
}

// NLopt's gradient algorithms rarely report ROUNDOFF_LIMITED; what they do
// report for a broken problem is FAILURE. With an inconsistent gradient
// (LBFGS's line search fails) or a badly scaled objective (SLSQP gives up
// after one evaluation), minimize must return the best point seen with a
// status that says it stopped short (stalled, roundoff) and throw nothing.
class Inconsistent : public Recording {
 public:
  double scale = 1.0;
  bool wrong_gradient = true;
  double value(const double* x, double* grad, int n) override {
    double f = 0;
    for (int i = 0; i < n; ++i) f += (i + 1) * (x[i] - 0.3) * (x[i] - 0.3);
    if (grad != nullptr)
      for (int i = 0; i < n; ++i)
        grad[i] = scale * 2 * (i + 1) * (x[i] - (wrong_gradient ? 0.7 : 0.3));
    return scale * f;
  }
};

TEST(Optimizer, SolverFailureOrRoundoffKeepsTheBestPoint) {
  struct Case {
    Algorithm a;
    double scale;
    bool wrong;
  };
  int provoked = 0, roundoff = 0;
  for (const Case& c : {Case{Algorithm::kLBFGS, 1.0, true}, Case{Algorithm::kSLSQP, 1e20, false},
                        Case{Algorithm::kTNewton, 1.0, true}, Case{Algorithm::kVar2, 1.0, true},
                        Case{Algorithm::kSLSQP, 1.0, true}, Case{Algorithm::kMMA, 1.0, true}}) {
    Inconsistent f;
    f.scale = c.scale;
    f.wrong_gradient = c.wrong;
    const std::vector<double> lo(4, -1.0), hi(4, 1.0), x0(4, -0.5);
    MinimizeResult r;
    EXPECT_NO_THROW(r = efeplan::minimize(f, x0, lo, hi, options(c.a)));
    std::cout << "[optimizer] " << efeplan::algorithm_name(c.a) << " scale " << c.scale
              << " wrong gradient " << c.wrong << ": " << efeplan::solver_status_name(r.status)
              << " (" << r.message << "), " << f.calls << " evaluations\n";
    // NLopt's FAILURE (a line search that cannot progress) is reported as
    // "stalled": the run stopped short of the first-order conditions.
    if (r.status == SolverStatus::kStalled || r.status == SolverStatus::kFailure ||
        r.status == SolverStatus::kRoundoffLimited) {
      ++provoked;
      EXPECT_GT(r.projected_gradient_norm, r.gradient_tolerance);
    }
    EXPECT_NE(r.status, SolverStatus::kConverged) << "an inconsistent problem cannot converge";
    if (r.status == SolverStatus::kRoundoffLimited) ++roundoff;
    EXPECT_NE(r.status, SolverStatus::kObjectiveFailed);
    ASSERT_TRUE(r.have_value);
    EXPECT_EQ(r.x, f.best_x);
    EXPECT_EQ(r.value, f.best);
    EXPECT_TRUE(within(r.x, lo, hi));
    EXPECT_EQ(r.evaluations, f.calls);
  }
  // The first two cases are known to make NLopt 2.7 fail; at least those must
  // have reached the failure path.
  EXPECT_GE(provoked, 2);
  RecordProperty("roundoff_limited_provoked", roundoff);
}

class Sleepy : public Rosenbrock {
 public:
  int sleep_ms = 20;
  double value(const double* x, double* grad, int n) override {
    std::this_thread::sleep_for(std::chrono::milliseconds(sleep_ms));
    return Rosenbrock::value(x, grad, n);
  }
};

TEST(Optimizer, WallClockLimitIsHonoured) {
  for (Algorithm a : {Algorithm::kSLSQP, Algorithm::kLBFGS, Algorithm::kMMA, Algorithm::kCCSAQ}) {
    Sleepy f;
    const std::vector<double> lo(10, -2.0), hi(10, 2.0), x0 = rosen_start(10);
    SolverOptions o = options(a);
    o.time_limit_ms = 150;
    const auto t0 = std::chrono::steady_clock::now();
    const MinimizeResult r = efeplan::minimize(f, x0, lo, hi, o);
    const double wall =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_EQ(r.status, SolverStatus::kTimeLimit) << efeplan::algorithm_name(a) << " " << r.message;
    EXPECT_GE(r.time_ms, 150.0 - 1.0);
    // At most one evaluation past the limit, plus scheduling slack.
    EXPECT_LE(r.time_ms, 150.0 + 2 * f.sleep_ms + 100.0) << efeplan::algorithm_name(a);
    EXPECT_LE(r.time_ms, wall + 1.0);
    EXPECT_LE(f.calls, 150 / f.sleep_ms + 2);
    EXPECT_EQ(r.x, f.best_x);
    std::cout << "[optimizer] " << efeplan::algorithm_name(a) << " time limit 150 ms: time_ms "
              << r.time_ms << ", " << f.calls << " evaluations\n";
  }
}

TEST(Optimizer, EvaluationBudgetIsHonoured) {
  for (Algorithm a : kAllAlgorithms) {
    Rosenbrock f;
    SolverOptions o = options(a);
    o.max_evaluations = 7;
    const MinimizeResult r = efeplan::minimize(f, rosen_start(8), std::vector<double>(8, -2.0),
                                               std::vector<double>(8, 2.0), o);
    EXPECT_EQ(r.status, SolverStatus::kMaxEvaluations)
        << efeplan::algorithm_name(a) << " " << r.message;
    EXPECT_LE(f.calls, 7) << efeplan::algorithm_name(a);
    EXPECT_EQ(r.x, f.best_x);
  }
}

class Cancelling : public Rosenbrock {
 public:
  std::atomic<bool>* flag = nullptr;
  int at = 5;
  double value(const double* x, double* grad, int n) override {
    if (calls == at) flag->store(true);
    return Rosenbrock::value(x, grad, n);
  }
};

TEST(Optimizer, CancelFlagStopsTheSolver) {
  for (Algorithm a : kAllAlgorithms) {
    {
      std::atomic<bool> cancel{true};
      Rosenbrock f;
      const std::vector<double> x0 = {0.5, -3.0, 0.1};
      const MinimizeResult r = efeplan::minimize(f, x0, std::vector<double>(3, -2.0),
                                                 std::vector<double>(3, 2.0), options(a), &cancel);
      EXPECT_EQ(r.status, SolverStatus::kCancelled) << efeplan::algorithm_name(a);
      EXPECT_EQ(f.calls, 0);
      EXPECT_FALSE(r.have_value);
      EXPECT_EQ(r.x, (std::vector<double>{0.5, -2.0, 0.1}));  // clamped start
    }
    {
      std::atomic<bool> cancel{false};
      Cancelling f;
      f.flag = &cancel;
      const MinimizeResult r = efeplan::minimize(f, rosen_start(6), std::vector<double>(6, -2.0),
                                                 std::vector<double>(6, 2.0), options(a), &cancel);
      EXPECT_EQ(r.status, SolverStatus::kCancelled) << efeplan::algorithm_name(a);
      EXPECT_EQ(f.calls, 5);
      EXPECT_EQ(r.x, f.best_x);
    }
  }
}

TEST(Optimizer, InvalidOptionsAndProblemsAreRejectedWithoutEvaluating) {
  std::vector<SolverOptions> bad;
  auto with = [](auto change) {
    SolverOptions o;
    change(o);
    return o;
  };
  const double nan = std::numeric_limits<double>::quiet_NaN(),
               inf = std::numeric_limits<double>::infinity();
  bad.push_back(with([](SolverOptions& o) { o.max_evaluations = 0; }));
  bad.push_back(with([](SolverOptions& o) { o.max_evaluations = -5; }));
  bad.push_back(with([](SolverOptions& o) { o.relative_tolerance = -1; }));
  bad.push_back(with([&](SolverOptions& o) { o.relative_tolerance = nan; }));
  bad.push_back(with([&](SolverOptions& o) { o.absolute_tolerance = inf; }));
  bad.push_back(with([](SolverOptions& o) { o.x_tolerance = -1e-3; }));
  bad.push_back(with([](SolverOptions& o) { o.time_limit_ms = -1; }));
  bad.push_back(with([&](SolverOptions& o) { o.time_limit_ms = nan; }));
  for (const SolverOptions& o : bad) {
    EXPECT_FALSE(o.validate().ok());
    Rosenbrock f;
    MinimizeResult r;
    EXPECT_NO_THROW(r = efeplan::minimize(f, {0.0, 0.0}, {-1, -1}, {1, 1}, o));
    EXPECT_EQ(r.status, SolverStatus::kInvalidArgument);
    EXPECT_EQ(f.calls, 0);
    EXPECT_FALSE(r.message.empty());
  }
  EXPECT_TRUE(SolverOptions{}.validate().ok());
  const SolverOptions ok;
  struct Problem {
    std::vector<double> x0, lo, hi;
  };
  for (const Problem& p :
       {Problem{{0.0, 0.0}, {-1}, {1, 1}}, Problem{{0.0, 0.0}, {-1, -1}, {1}},
        Problem{{0.0, 0.0}, {1, -1}, {-1, 1}}, Problem{{nan, 0.0}, {-1, -1}, {1, 1}},
        Problem{{}, {}, {}}, Problem{{0.0, 0.0}, {nan, -1}, {1, 1}}}) {
    Rosenbrock f;
    MinimizeResult r;
    EXPECT_NO_THROW(r = efeplan::minimize(f, p.x0, p.lo, p.hi, ok));
    EXPECT_EQ(r.status, SolverStatus::kInvalidArgument);
    EXPECT_EQ(f.calls, 0);
  }
}

// Each call builds its own solver: concurrent calls give the same answers as
// sequential ones, bit for bit.
TEST(Optimizer, ConcurrentCallsShareNothing) {
  auto run = [](int i) {
    Rosenbrock f;
    std::vector<double> x0(6);
    for (int k = 0; k < 6; ++k) x0[static_cast<size_t>(k)] = -1.0 + 0.1 * i + 0.05 * k;
    return efeplan::minimize(f, x0, std::vector<double>(6, -2.0), std::vector<double>(6, 2.0),
                             options(i % 2 == 0 ? Algorithm::kLBFGS : Algorithm::kSLSQP));
  };
  std::vector<MinimizeResult> seq;
  for (int i = 0; i < 8; ++i) seq.push_back(run(i));
  std::vector<MinimizeResult> par(8);
  std::thread t1([&]() {
    for (int i = 0; i < 8; i += 2) par[static_cast<size_t>(i)] = run(i);
  });
  std::thread t2([&]() {
    for (int i = 1; i < 8; i += 2) par[static_cast<size_t>(i)] = run(i);
  });
  t1.join();
  t2.join();
  for (int i = 0; i < 8; ++i) {
    EXPECT_EQ(seq[static_cast<size_t>(i)].x, par[static_cast<size_t>(i)].x);
    EXPECT_EQ(seq[static_cast<size_t>(i)].value, par[static_cast<size_t>(i)].value);
    EXPECT_EQ(seq[static_cast<size_t>(i)].evaluations, par[static_cast<size_t>(i)].evaluations);
  }
}

}  // namespace
}  // namespace efeplan_test
