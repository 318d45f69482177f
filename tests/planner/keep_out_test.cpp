// Keep-out chance constraints: the probability bound against the exact disk
// probability (quadrature, Monte Carlo), its gradient against finite
// differences, the constraint Jacobian of a control sequence against finite
// differences and against Monte Carlo of the predicted Gaussians, and the
// constrained planner (feasible, infeasible, disks on the start, overlapping
// and several disks, probabilities near 0 and 1, and seeded random problems
// against a reference that calls NLopt's constrained solvers directly).
#include "test_support.hpp"

#include <Eigen/Cholesky>
#include <iostream>

#include "efeplan/keep_out.hpp"
#include "efeplan/planner.hpp"
#include "efeplan/presets.hpp"
#include "keep_out.hpp"  // bench/plan_quality

namespace {

using efeplan::Disk;
using efeplan::KeepOut;
using efeplan::KeepOutEvaluator;
using efeplan::Mat2;
using efeplan::PlanOptions;
using efeplan::PlanResult;
using efeplan::SolverStatus;
using efeplan::Vec2;
using efeplan_test::TestRng;

Mat2 random_spd(TestRng& rng, double scale) {
  Eigen::Matrix2d L;
  L << std::exp(rng.normal() * 0.7), 0, rng.normal() * 0.8, std::exp(rng.normal() * 0.7);
  return scale * scale * (L * L.transpose());
}

// P(X in disk) and P(n^T (X - c) <= r) for X ~ N(m, S) by Monte Carlo.
struct Mc {
  double disk = 0, half_plane = 0;
};
Mc monte_carlo(const Vec2& m, const Mat2& S, const Disk& d, const Vec2& n, int samples,
               TestRng& rng) {
  const Eigen::Matrix2d L = Eigen::LLT<Eigen::Matrix2d>(S).matrixL();
  int in_disk = 0, in_half = 0;
  for (int i = 0; i < samples; ++i) {
    const Eigen::Vector2d e(rng.normal(), rng.normal());
    const Eigen::Vector2d x = m + L * e;
    if ((x - d.center).squaredNorm() <= d.radius * d.radius) ++in_disk;
    if (n.dot(x - d.center) <= d.radius) ++in_half;
  }
  return {static_cast<double>(in_disk) / samples, static_cast<double>(in_half) / samples};
}

// The exact disk probability by brute force: a fine polar grid over the disk
// (midpoint rule in radius and angle) of the Gaussian density.
double polar_grid(const Vec2& m, const Mat2& S, const Disk& d, int nr, int na) {
  const Eigen::Matrix2d P = S.inverse();
  const double norm = 1.0 / (2.0 * efeplan_test::kPi * std::sqrt(S.determinant()));
  double sum = 0;
  const double dr = d.radius / nr, da = 2.0 * efeplan_test::kPi / na;
  for (int i = 0; i < nr; ++i) {
    const double rho = (i + 0.5) * dr;
    for (int j = 0; j < na; ++j) {
      const double a = (j + 0.5) * da;
      const Eigen::Vector2d x = d.center + rho * Eigen::Vector2d(std::cos(a), std::sin(a));
      const Eigen::Vector2d e = x - m;
      sum += norm * std::exp(-0.5 * e.dot(P * e)) * rho * dr * da;
    }
  }
  return sum;
}

TEST(KeepOut, NormalQuantileInvertsTheCdf) {
  // Closed forms: Phi^-1(0.975) = 1.959963984540054, Phi^-1(0.5) = 0.
  EXPECT_NEAR(efeplan::normal_quantile(0.975), 1.959963984540054, 1e-13);
  EXPECT_NEAR(efeplan::normal_quantile(0.025), -1.959963984540054, 1e-13);
  EXPECT_NEAR(efeplan::normal_quantile(0.5), 0.0, 1e-15);
  EXPECT_NEAR(efeplan::normal_quantile(0.05), -1.6448536269514722, 1e-13);
  for (double p : {1e-300, 1e-12, 1e-6, 0.01, 0.3, 0.7, 0.999, 1.0 - 1e-12}) {
    const double z = efeplan::normal_quantile(p);
    const double q = p > 0.5 ? 0.5 * std::erfc(z / std::sqrt(2.0)) : 0.5 * std::erfc(-z / std::sqrt(2.0));
    EXPECT_NEAR(q / (p > 0.5 ? 1.0 - p : p), 1.0, 1e-12) << p;
  }
  EXPECT_TRUE(std::isnan(efeplan::normal_quantile(0.0)));
  EXPECT_TRUE(std::isnan(efeplan::normal_quantile(1.0)));
}

TEST(KeepOut, QuadratureMatchesAPolarGridAndMonteCarlo) {
  TestRng rng(1301);
  for (int k = 0; k < 12; ++k) {
    const Disk d{Vec2(rng.normal(), rng.normal()), 0.05 + std::abs(rng.normal()) * 0.5};
    const Mat2 S = random_spd(rng, 0.05 + 0.3 * std::abs(rng.normal()));
    const Vec2 m = d.center + Vec2(rng.normal(), rng.normal()) * (0.3 + std::abs(rng.normal()) * 0.5);
    const double exact = efeplan::disk_probability(m, S, d);
    const double grid = polar_grid(m, S, d, 400, 400);
    EXPECT_NEAR(exact, grid, 2e-5 * std::max(grid, 1e-3)) << k;
    const Mc mc = monte_carlo(m, S, d, Vec2(1, 0), 200000, rng);
    const double se = std::sqrt(std::max(exact * (1 - exact), 1e-12) / 200000);
    EXPECT_NEAR(exact, mc.disk, 4.5 * se + 1e-6) << k;
  }
}

// A Gaussian much narrower than the disk, inside it, between the first
// quadrature samples: the probability is about 1 (closed form: the disk
// holds the 8-sigma ellipse), and about 1/2 on the edge.
TEST(KeepOut, QuadratureFindsNarrowGaussians) {
  const Disk d{Vec2(0, 0), 1.0};
  const Mat2 S = 1e-6 * Mat2::Identity();
  for (double x : {0.0, 0.137, -0.52, 0.9}) {
    EXPECT_NEAR(efeplan::disk_probability(Vec2(x, 0.01), S, d), 1.0, 1e-9) << x;
  }
  // On the edge: half the mass, less the curvature's sliver (O(sd / r)).
  EXPECT_NEAR(efeplan::disk_probability(Vec2(1.0, 0.0), S, d), 0.5, 2e-3);
  EXPECT_NEAR(efeplan::disk_probability(Vec2(0.0, -1.0), S, d), 0.5, 2e-3);
  Mat2 C;
  C << 1e-4, 0.99e-4, 0.99e-4, 1e-4;  // correlated, nearly singular
  EXPECT_NEAR(efeplan::disk_probability(Vec2(0.3, 0.3), C, d), 1.0, 1e-9);
  // On the edge with its long axis radial: the radial marginal's half.
  const double h = std::sqrt(0.5);
  EXPECT_NEAR(efeplan::disk_probability(Vec2(h, h), C, d), 0.5, 1e-3);
}

// The bound is P of the tangent half-plane (Monte Carlo of that event), is
// never below the exact disk probability, and the ratio is what the header
// documents.
TEST(KeepOut, BoundIsTheHalfPlaneProbabilityAndNeverUnderStates) {
  TestRng rng(1302);
  int checked = 0;
  double worst_ratio = 0;
  for (int k = 0; k < 3000; ++k) {
    const Disk d{Vec2(rng.normal(), rng.normal()), 0.02 + std::abs(rng.normal()) * 0.6};
    const Mat2 S = random_spd(rng, 0.02 + 0.4 * std::abs(rng.normal()));
    Vec2 m = d.center + Vec2(rng.normal(), rng.normal()) * std::abs(rng.normal());
    if (k % 50 == 0) m = d.center;  // the centre itself
    const efeplan::DiskBound b = efeplan::disk_bound(m, S, d);
    const double exact = efeplan::disk_probability(m, S, d);
    EXPECT_GE(b.probability, exact * (1 - 1e-9) - 1e-15) << k;
    if (exact > 1e-8) worst_ratio = std::max(worst_ratio, b.probability / exact);
    ++checked;
  }
  EXPECT_EQ(checked, 3000);
  std::cout << "[keep_out] largest bound / exact ratio over 3000 random cases (exact > 1e-8): "
            << worst_ratio << "\n";
  // The half-plane event by Monte Carlo: the bound is its probability.
  for (int k = 0; k < 8; ++k) {
    const Disk d{Vec2(0.2, -0.1), 0.3};
    const Mat2 S = random_spd(rng, 0.15);
    const Vec2 m = d.center + Vec2(rng.normal(), rng.normal()) * 0.5;
    const efeplan::DiskBound b = efeplan::disk_bound(m, S, d);
    const Vec2 n = (m - d.center).normalized();
    const Mc mc = monte_carlo(m, S, d, n, 200000, rng);
    const double se = std::sqrt(std::max(b.probability * (1 - b.probability), 1e-12) / 200000);
    EXPECT_NEAR(b.probability, mc.half_plane, 4.5 * se + 1e-6) << k;
    EXPECT_GE(b.probability + 4.5 * se, mc.disk) << k;
  }
}

// How conservative the bound is at the level the paper's set-up plans for:
// an isotropic S = s^2 I, a disk of radius 0.3, the mean where the exact
// probability is 0.05.
TEST(KeepOut, ConservatismAtTheFivePercentLevel) {
  for (double s : {0.05, 0.1, 0.2, 0.3, 0.6}) {
    const Mat2 S = s * s * Mat2::Identity();
    const Disk d{Vec2(0, 0), 0.3};
    // The distance where the exact probability is 0.05 (bisection), and the
    // bound there; and the distance the bound needs for 0.05.
    double lo = 0, hi = 10;
    for (int i = 0; i < 100; ++i) {
      const double mid = 0.5 * (lo + hi);
      (efeplan::disk_probability(Vec2(mid, 0), S, d) > 0.05 ? lo : hi) = mid;
    }
    const double d_exact = 0.5 * (lo + hi);
    const double bound = efeplan::disk_bound(Vec2(d_exact, 0), S, d).probability;
    const double d_bound = 0.3 - s * efeplan::normal_quantile(0.05);
    EXPECT_GE(bound, 0.05);
    EXPECT_GE(d_bound, d_exact);
    std::cout << "[keep_out] s = " << s << ": exact 0.05 at distance " << d_exact
              << ", bound there " << bound << ", bound 0.05 at distance " << d_bound
              << " (+" << d_bound - d_exact << ")\n";
  }
}

TEST(KeepOut, BoundGradientMatchesFiniteDifferences) {
  TestRng rng(1303);
  for (int k = 0; k < 500; ++k) {
    const Disk d{Vec2(rng.normal(), rng.normal()), 0.02 + std::abs(rng.normal()) * 0.6};
    const Mat2 S = random_spd(rng, 0.02 + 0.4 * std::abs(rng.normal()));
    const Vec2 m = d.center + Vec2(rng.normal(), rng.normal()) * (0.05 + std::abs(rng.normal()));
    const efeplan::DiskBound b = efeplan::disk_bound(m, S, d);
    const double h = 1e-6 * std::max(1.0, m.norm());
    for (int i = 0; i < 2; ++i) {
      Vec2 mp = m, mm = m;
      mp(i) += h;
      mm(i) -= h;
      const double fd = (efeplan::disk_bound(mp, S, d).z - efeplan::disk_bound(mm, S, d).z) / (2 * h);
      EXPECT_NEAR(b.grad_z(i), fd, 1e-6 * std::max(1.0, std::abs(fd))) << k << " " << i;
    }
  }
}

// The paper's robot mid-course: its belief after a few observations (the
// first step's S_0 = 0.5 I puts every position within 1.6 of the start at
// over 5% for a disk of radius 0.3, so at the very first step nearly every
// disk near the start is infeasible; that case is tested separately).
struct Robot {
  efeplan::Scenario sc = efeplan::presets::kouw2024();
  efeplan::Agent agent = efeplan::presets::kouw2024_agent("EFER");
  Robot() { sc.initial_belief.cov = 1e-3 * efeplan::StateMat::Identity(4, 4); }
};

std::vector<double> flat(const Eigen::MatrixXd& c) {
  std::vector<double> u(static_cast<size_t>(c.size()));
  for (Eigen::Index t = 0; t < c.rows(); ++t) {
    for (Eigen::Index j = 0; j < c.cols(); ++j) u[static_cast<size_t>(t * c.cols() + j)] = c(t, j);
  }
  return u;
}

TEST(KeepOut, ConstraintsMatchThePredictionFiniteDifferencesAndMonteCarlo) {
  Robot s;
  const int T = 5;
  KeepOut ko;
  ko.disks = {Disk{Vec2(0, 0), 0.3}, Disk{Vec2(0.3, -0.5), 0.2}};
  ko.max_probability = 0.05;
  KeepOutEvaluator kev(s.sc.model.dynamics, s.sc.initial_belief, ko, T);
  ASSERT_TRUE(kev.status().ok()) << kev.status().message;
  efeplan::EfeEvaluator ev(s.sc.model, s.sc.initial_belief, s.sc.goal, s.agent.objective, T);
  TestRng rng(1304);
  const int m = kev.num_constraints(), n = kev.num_variables();
  for (int trial = 0; trial < 20; ++trial) {
    std::vector<double> u(static_cast<size_t>(n));
    for (double& v : u) v = 0.8 * (2 * (rng.normal() > 0) - 1) * std::abs(rng.normal()) * 0.5;
    std::vector<double> g(static_cast<size_t>(m));
    ASSERT_TRUE(kev.evaluate(u.data(), g.data()).ok());
    // The predicted means and covariances are the EFE evaluator's.
    efeplan::EfeBreakdown bd;
    ASSERT_TRUE(ev.breakdown(u.data(), bd).ok());
    for (int t = 0; t < T; ++t) {
      const auto& st = bd.steps[static_cast<size_t>(t)].state;
      EXPECT_NEAR((kev.position_mean(t) - Vec2(st.mean(0), st.mean(1))).norm(), 0.0, 1e-12);
      EXPECT_NEAR((kev.position_cov(t) - st.cov.topLeftCorner(2, 2)).norm(), 0.0, 1e-12);
    }
    // The Jacobian's rows are the constraints' gradients (unit weights),
    // which are checked against central differences below.
    std::vector<double> jac(static_cast<size_t>(m) * static_cast<size_t>(n), -1.0);
    kev.jacobian(jac.data());
    for (int i = 0; i < m; ++i) {
      std::vector<double> w(static_cast<size_t>(m), 0.0), grad(static_cast<size_t>(n), 0.0);
      w[static_cast<size_t>(i)] = 1.0;
      kev.gradient(w.data(), grad.data());
      for (int j = 0; j < n; ++j) {
        EXPECT_NEAR(jac[static_cast<size_t>(i * n + j)], grad[static_cast<size_t>(j)],
                    1e-13 * std::max(1.0, std::abs(grad[static_cast<size_t>(j)])))
            << trial << " constraint " << i << " control " << j;
      }
    }
    // Each constraint's gradient (unit weights) against central differences.
    for (int i = 0; i < m; ++i) {
      std::vector<double> w(static_cast<size_t>(m), 0.0), grad(static_cast<size_t>(n), 0.0);
      w[static_cast<size_t>(i)] = 1.0;
      ASSERT_TRUE(kev.evaluate(u.data(), g.data()).ok());
      kev.gradient(w.data(), grad.data());
      for (int j = 0; j < n; ++j) {
        std::vector<double> up = u, um = u, gp(static_cast<size_t>(m)), gm(static_cast<size_t>(m));
        const double h = 1e-6;
        up[static_cast<size_t>(j)] += h;
        um[static_cast<size_t>(j)] -= h;
        ASSERT_TRUE(kev.evaluate(up.data(), gp.data()).ok());
        ASSERT_TRUE(kev.evaluate(um.data(), gm.data()).ok());
        const double fd = (gp[static_cast<size_t>(i)] - gm[static_cast<size_t>(i)]) / (2 * h);
        EXPECT_NEAR(grad[static_cast<size_t>(j)], fd, 1e-6 * std::max(1.0, std::abs(fd)))
            << trial << " constraint " << i << " control " << j;
      }
    }
  }
  // Monte Carlo of the predicted Gaussians: draw x_0 from the belief and the
  // process noise, run the dynamics with the controls, count positions in
  // each disk per step. The bound must cover it and the quadrature match it.
  std::vector<double> u = {0.2, 0.6, -0.3, 0.8, 0.1, 0.5, 0.4, -0.2, 0.0, 0.3};
  std::vector<double> g(static_cast<size_t>(m));
  ASSERT_TRUE(kev.evaluate(u.data(), g.data()).ok());
  const auto& dyn = s.sc.model.dynamics;
  const Eigen::MatrixXd L0 = Eigen::LLT<Eigen::MatrixXd>(Eigen::MatrixXd(s.sc.initial_belief.cov)).matrixL();
  const Eigen::MatrixXd Lq = Eigen::LLT<Eigen::MatrixXd>(Eigen::MatrixXd(dyn.Q)).matrixL();
  const int N = 200000;
  std::vector<int> hits(static_cast<size_t>(m), 0);
  for (int r = 0; r < N; ++r) {
    Eigen::VectorXd e0(4), e(4);
    for (int i = 0; i < 4; ++i) e0(i) = rng.normal();
    Eigen::VectorXd x = Eigen::VectorXd(s.sc.initial_belief.mean) + L0 * e0;
    for (int t = 0; t < T; ++t) {
      for (int i = 0; i < 4; ++i) e(i) = rng.normal();
      Eigen::Vector2d ut(u[static_cast<size_t>(2 * t)], u[static_cast<size_t>(2 * t + 1)]);
      x = Eigen::MatrixXd(dyn.A) * x + Eigen::MatrixXd(dyn.B) * ut + Lq * e;
      for (int k = 0; k < 2; ++k) {
        const Disk& d = ko.disks[static_cast<size_t>(k)];
        if ((x.head<2>() - d.center).squaredNorm() <= d.radius * d.radius) ++hits[static_cast<size_t>(t * 2 + k)];
      }
    }
  }
  for (int t = 0; t < T; ++t) {
    for (int k = 0; k < 2; ++k) {
      const auto i = static_cast<size_t>(t * 2 + k);
      const double mc = static_cast<double>(hits[i]) / N;
      const double exact = efeplan::disk_probability(kev.position_mean(t), kev.position_cov(t),
                                                     ko.disks[static_cast<size_t>(k)]);
      const double se = std::sqrt(std::max(exact * (1 - exact), 1e-12) / N);
      EXPECT_NEAR(mc, exact, 4.5 * se + 1e-6) << "step " << t << " disk " << k;
      EXPECT_GE(kev.bound_probability(static_cast<int>(i)) + 4.5 * se, mc) << "step " << t;
    }
  }
}

// ------------------------------------------------------------- planning

PlanOptions options_with(const efeplan::Scenario& sc, KeepOut ko) {
  PlanOptions o = sc.plan;
  o.solver = efeplan::SolverOptions{};  // the default strategy
  o.keep_out = std::move(ko);
  return o;
}

double efe_of(const Robot& s, const PlanOptions& o, const std::vector<double>& u) {
  efeplan::EfeEvaluator ev(s.sc.model, s.sc.initial_belief, s.sc.goal, s.agent.objective, o.horizon);
  double f = 0;
  EXPECT_TRUE(ev.evaluate(u.data(), nullptr, f).ok());
  return f;
}

// The largest bound of a plan, from the library's bound but an independent
// prediction (the dynamics written out here).
double largest_bound(const Robot& s, const KeepOut& ko, const std::vector<double>& u, int T) {
  const auto& dyn = s.sc.model.dynamics;
  Eigen::VectorXd m = Eigen::VectorXd(s.sc.initial_belief.mean);
  Eigen::MatrixXd S = Eigen::MatrixXd(s.sc.initial_belief.cov);
  double worst = 0;
  for (int t = 0; t < T; ++t) {
    Eigen::Vector2d ut(u[static_cast<size_t>(2 * t)], u[static_cast<size_t>(2 * t + 1)]);
    m = Eigen::MatrixXd(dyn.A) * m + Eigen::MatrixXd(dyn.B) * ut;
    S = Eigen::MatrixXd(dyn.A) * S * Eigen::MatrixXd(dyn.A).transpose() + Eigen::MatrixXd(dyn.Q);
    for (const Disk& d : ko.disks) {
      worst = std::max(worst, efeplan::disk_bound(m.head<2>(), S.topLeftCorner<2, 2>(), d).probability);
    }
  }
  return worst;
}

// Local optimality of a feasible plan by sampling: no feasible plan in a
// small box around it has a lower EFE.
void expect_locally_optimal(const Robot& s, const PlanOptions& o, const PlanResult& pr) {
  TestRng rng(77);
  const std::vector<double> u = flat(pr.controls);
  const double f = efe_of(s, o, u);
  int feasible = 0;
  for (int k = 0; k < 3000; ++k) {
    std::vector<double> v = u;
    const double radius = k < 1500 ? 1e-2 : 1e-3;
    for (size_t j = 0; j < v.size(); ++j) {
      v[j] = std::clamp(v[j] + radius * rng.normal(), o.bounds.lower(static_cast<int>(j % 2)),
                        o.bounds.upper(static_cast<int>(j % 2)));
    }
    if (largest_bound(s, o.keep_out, v, o.horizon) > o.keep_out.max_probability) continue;
    ++feasible;
    EXPECT_GE(efe_of(s, o, v), f - 1e-7 * std::max(1.0, std::abs(f))) << "sample " << k;
  }
  EXPECT_GT(feasible, 100);
}

TEST(KeepOutPlan, ADiskOnThePathIsAvoidedAtTheKktPoint) {
  Robot s;
  for (const char* agent : {"EFER", "EFE1", "EFE2"}) {
    s.agent = efeplan::presets::kouw2024_agent(agent);
    // Where the unconstrained plan goes: put the disk on its third step.
    PlanOptions free_o = options_with(s.sc, KeepOut{});
    PlanResult free;
    ASSERT_TRUE(efeplan::plan(s.sc.model, s.sc.initial_belief, s.sc.goal, s.agent.objective, free_o, free).ok());
    const Vec2 on_path(free.efe.steps[2].state.mean(0), free.efe.steps[2].state.mean(1));
    KeepOut ko;
    ko.disks = {Disk{on_path, 0.3}};
    ko.max_probability = 0.05;
    const PlanOptions o = options_with(s.sc, ko);
    PlanResult pr;
    const efeplan::Status st = efeplan::plan(s.sc.model, s.sc.initial_belief, s.sc.goal, s.agent.objective, o, pr);
    ASSERT_TRUE(st.ok()) << st.message;
    EXPECT_EQ(pr.solver_status, SolverStatus::kConverged) << agent << ": " << pr.solver_message;
    ASSERT_TRUE(pr.constrained);
    EXPECT_TRUE(pr.keep_out.satisfied);
    const std::vector<double> u = flat(pr.controls);
    const double worst = largest_bound(s, ko, u, o.horizon);
    EXPECT_LE(worst, 0.05) << agent;
    EXPECT_NEAR(worst, pr.keep_out.largest_bound, 1e-12);
    EXPECT_GT(worst, 0.049) << agent << ": the constraint should be active";
    EXPECT_GE(pr.efe.total, free.efe.total - 1e-9);
    EXPECT_NEAR(pr.efe.total, efe_of(s, o, u), 1e-9 * std::abs(pr.efe.total));
    EXPECT_LE(pr.projected_gradient_norm, pr.gradient_tolerance);
    EXPECT_GT(pr.max_multiplier, 0.0);
    for (size_t t = 0; t < pr.keep_out.exact.size(); ++t) {
      EXPECT_LE(pr.keep_out.exact[t], pr.keep_out.bound[t] * (1 + 1e-9));
    }
    expect_locally_optimal(s, o, pr);
    std::cout << "[keep_out plan] " << agent << ": EFE " << free.efe.total << " -> " << pr.efe.total
              << ", largest bound " << worst << ", largest exact " << pr.keep_out.largest_exact
              << ", " << pr.evaluations << " evaluations, " << pr.outer_iterations
              << " outer iterations, " << pr.time_ms << " ms\n";
  }
}

TEST(KeepOutPlan, InactiveConstraintsLeaveThePlanAsItIs) {
  Robot s;
  KeepOut ko;
  ko.disks = {Disk{Vec2(5, 5), 0.3}};
  PlanResult free, pr;
  ASSERT_TRUE(efeplan::plan(s.sc.model, s.sc.initial_belief, s.sc.goal, s.agent.objective,
                            options_with(s.sc, KeepOut{}), free).ok());
  ASSERT_TRUE(efeplan::plan(s.sc.model, s.sc.initial_belief, s.sc.goal, s.agent.objective,
                            options_with(s.sc, ko), pr).ok());
  EXPECT_EQ(pr.controls, free.controls);
  EXPECT_EQ(pr.solver_status, free.solver_status);
  EXPECT_TRUE(pr.keep_out.satisfied);
  EXPECT_LT(pr.keep_out.largest_bound, 1e-20);
}

// A disk on the start: the first predicted position cannot leave it, so no
// plan is feasible. The answer is `infeasible` with the least-violating
// plan: at horizon 1 its violation is the smallest over a grid of controls.
TEST(KeepOutPlan, ADiskOnTheStartIsInfeasibleWithTheLeastViolatingPlan) {
  Robot s;
  KeepOut ko;
  ko.disks = {Disk{Vec2(0.05, -1.0), 0.5}};
  ko.max_probability = 0.05;
  PlanOptions o = options_with(s.sc, ko);
  o.horizon = 1;
  PlanResult pr;
  ASSERT_TRUE(efeplan::plan(s.sc.model, s.sc.initial_belief, s.sc.goal, s.agent.objective, o, pr).ok());
  EXPECT_EQ(pr.solver_status, SolverStatus::kInfeasible) << pr.solver_message;
  EXPECT_FALSE(pr.keep_out.satisfied);
  EXPECT_FALSE(pr.converged());
  const double got = largest_bound(s, ko, flat(pr.controls), 1);
  double grid_best = 1;
  for (int a = 0; a <= 40; ++a) {
    for (int b = 0; b <= 40; ++b) {
      const std::vector<double> u = {-1 + a * 0.05, -1 + b * 0.05};
      grid_best = std::min(grid_best, largest_bound(s, ko, u, 1));
    }
  }
  EXPECT_GT(grid_best, 0.05);
  EXPECT_LE(got, grid_best + 1e-9);
  // At the full horizon the later steps can leave the disk: only step 1
  // violates, and the plan still answers (usable, not converged).
  o.horizon = 5;
  PlanResult p5;
  ASSERT_TRUE(efeplan::plan(s.sc.model, s.sc.initial_belief, s.sc.goal, s.agent.objective, o, p5).ok());
  EXPECT_EQ(p5.solver_status, SolverStatus::kInfeasible);
  EXPECT_TRUE(efeplan::solver_status_usable(p5.solver_status));
  EXPECT_GT(p5.keep_out.bound[0], 0.05);
  EXPECT_LE(p5.keep_out.bound[4], 0.05);
}

TEST(KeepOutPlan, OverlappingAndSeveralDisks) {
  Robot s;
  for (int variant = 0; variant < 2; ++variant) {
    KeepOut ko;
    if (variant == 0) {
      ko.disks = {Disk{Vec2(0, 0), 0.3}, Disk{Vec2(0.2, 0.1), 0.25}};  // overlapping
    } else {
      ko.disks = {Disk{Vec2(0, 0), 0.2}, Disk{Vec2(-0.6, 0.2), 0.2}, Disk{Vec2(0.6, 0.2), 0.2},
                  Disk{Vec2(0, 0.8), 0.15}};
    }
    ko.max_probability = 0.05;
    const PlanOptions o = options_with(s.sc, ko);
    PlanResult pr;
    ASSERT_TRUE(efeplan::plan(s.sc.model, s.sc.initial_belief, s.sc.goal, s.agent.objective, o, pr).ok());
    EXPECT_TRUE(pr.keep_out.satisfied) << variant << ": " << pr.solver_message;
    EXPECT_LE(largest_bound(s, ko, flat(pr.controls), o.horizon), 0.05);
    if (pr.solver_status == SolverStatus::kConverged) expect_locally_optimal(s, o, pr);
    std::cout << "[keep_out plan] " << ko.disks.size() << " disks: "
              << efeplan::solver_status_name(pr.solver_status) << ", largest bound "
              << pr.keep_out.largest_bound << ", " << pr.evaluations << " evaluations, "
              << pr.time_ms << " ms\n";
  }
}

TEST(KeepOutPlan, ProbabilitiesNearZeroAndOne) {
  Robot s;
  for (double p : {1e-9, 1e-4, 0.5, 0.999}) {
    KeepOut ko;
    ko.disks = {Disk{Vec2(0, 0), 0.3}};
    ko.max_probability = p;
    const PlanOptions o = options_with(s.sc, ko);
    PlanResult pr;
    ASSERT_TRUE(efeplan::plan(s.sc.model, s.sc.initial_belief, s.sc.goal, s.agent.objective, o, pr).ok());
    EXPECT_TRUE(pr.keep_out.satisfied) << p << ": " << efeplan::solver_status_name(pr.solver_status);
    EXPECT_LE(largest_bound(s, ko, flat(pr.controls), o.horizon), p);
    EXPECT_TRUE(pr.solver_status == SolverStatus::kConverged) << p << " " << pr.solver_message;
    std::cout << "[keep_out plan] p = " << p << ": " << efeplan::solver_status_name(pr.solver_status)
              << ", largest bound " << pr.keep_out.largest_bound << ", EFE " << pr.efe.total << "\n";
  }
}

TEST(KeepOutPlan, TheBudgetIsAHardLimitAndTheStatusSaysSo) {
  Robot s;
  KeepOut ko;
  ko.disks = {Disk{Vec2(0, 0), 0.3}};
  bool some_cut = false, some_converged = false;
  for (int budget : {10, 20, 40, 80, 150, 300, 2000}) {
    PlanOptions o = options_with(s.sc, ko);
    o.solver.max_evaluations = budget;
    o.solver.time_limit_ms = 0;
    PlanResult pr;
    ASSERT_TRUE(efeplan::plan(s.sc.model, s.sc.initial_belief, s.sc.goal, s.agent.objective, o, pr).ok());
    EXPECT_LE(pr.evaluations, budget + 2) << budget;
    if (pr.solver_status == SolverStatus::kConverged) {
      // Converged means the KKT test held: the bounds kept, the Lagrangian's
      // projected gradient within its tolerance.
      some_converged = true;
      EXPECT_TRUE(pr.keep_out.satisfied) << budget;
      EXPECT_LE(largest_bound(s, ko, flat(pr.controls), o.horizon), ko.max_probability) << budget;
      EXPECT_LE(pr.projected_gradient_norm, pr.gradient_tolerance) << budget;
    } else {
      // No clock: what stops it short is the evaluation budget, and the
      // status names it.
      some_cut = true;
      EXPECT_EQ(pr.solver_status, SolverStatus::kMaxEvaluations)
          << budget << ": " << efeplan::solver_status_name(pr.solver_status) << " " << pr.solver_message;
    }
    std::cout << "[keep_out plan] budget " << budget << ": " << efeplan::solver_status_name(pr.solver_status)
              << ", " << pr.evaluations << " evaluations\n";
  }
  EXPECT_TRUE(some_cut);
  EXPECT_TRUE(some_converged);
}

// The short keep-out planning-quality benchmark (efeplan-plan-quality
// --keep-out --problems 40): on the first 40 seeded problems every answer
// that is not `infeasible` keeps its bounds, no problem the reference solves
// is answered `infeasible`, and the default plan is within 1e-6 of the
// reference on most of the 23 that both solve. Which side of a disk a local
// solve ends on moves with rounding (builds that differ only in the last
// bits of the EFE gave 20 and 19); the augmented Lagrangian alone managed
// 13, so the bound below still catches the solver it replaced.
TEST(KeepOutPlan, QualityOnSeededProblemsDoesNotRegress) {
  constexpr int kWithin = 18;
  constexpr double kWorstGap = 0.2;
  int compared = 0, within = 0;
  double worst = 0;
  for (int k = 0; k < 40; ++k) {
    const auto p = efeplan::quality::make_keep_out_problem(1, k);
    efeplan::SolverOptions solver;
    solver.time_limit_ms = 0;
    const auto d = efeplan::quality::solve_keep_out(p, solver);
    ASSERT_TRUE(d.ok) << k;
    const auto r = efeplan::quality::keep_out_reference(p);
    const bool infeasible = d.plan.solver_status == SolverStatus::kInfeasible;
    if (!infeasible) {
      KeepOutEvaluator kev(p.base.model.dynamics, p.base.belief, p.keep_out, p.base.horizon);
      const std::vector<double> u = flat(d.plan.controls);
      std::vector<double> g(static_cast<size_t>(kev.num_constraints()));
      ASSERT_TRUE(kev.evaluate(u.data(), g.data()).ok());
      EXPECT_LE(*std::max_element(g.begin(), g.end()), 0.0) << "#" << k << " " << p.label;
    }
    if (!r.ok) continue;
    EXPECT_FALSE(infeasible) << "#" << k << " " << p.label << ": the reference found a feasible plan";
    if (infeasible) continue;
    ++compared;
    const double gap = efeplan::quality::relative_gap(d.efe, r.efe);
    if (gap <= 1e-6) {
      ++within;
    } else {
      std::cout << "[keep_out quality] #" << k << " " << p.label << ": " << d.efe << " vs " << r.efe
                << " (gap " << gap << ")\n";
    }
    worst = std::max(worst, gap);
  }
  std::cout << "[keep_out quality] within 1e-6 of the reference: " << within << " of " << compared
            << ", worst gap " << worst << "\n";
  EXPECT_EQ(compared, 23);
  EXPECT_GE(within, kWithin);
  EXPECT_LE(worst, kWorstGap);
}

TEST(KeepOut, InvalidKeepOutIsRejected) {
  Robot s;
  KeepOut ko;
  ko.disks = {Disk{Vec2(0, 0), -0.1}};
  EXPECT_FALSE(ko.validate(4).ok());
  ko.disks = {Disk{Vec2(0, 0), 0.1}};
  ko.max_probability = 1.0;
  EXPECT_FALSE(ko.validate(4).ok());
  ko.max_probability = 0.05;
  ko.position = {0, 0};
  EXPECT_FALSE(ko.validate(4).ok());
  ko.position = {2, 3};
  EXPECT_TRUE(ko.validate(4).ok());
  ko.position = {0, 1};
  ko.disks.assign(efeplan::kMaxKeepOutDisks + 1, Disk{Vec2(0, 0), 0.1});
  EXPECT_FALSE(ko.validate(4).ok());
  PlanResult pr;
  EXPECT_FALSE(efeplan::plan(s.sc.model, s.sc.initial_belief, s.sc.goal, s.agent.objective,
                             options_with(s.sc, ko), pr).ok());
}

}  // namespace

namespace {

// A run's collision fraction: the repetitions whose true position entered a
// disk, counted here from the trials' states.
TEST(KeepOutRun, CollisionFractionCountsTheRepetitionsThatEnteredADisk) {
  efeplan::Scenario sc = efeplan::presets::kouw2024();
  sc.steps = 12;
  sc.plan.keep_out.disks = {Disk{Vec2(0, 0), 0.3}, Disk{Vec2(0.5, 0.5), 0.2}};
  efeplan::MonteCarloOptions opt;
  opt.repetitions = 6;
  opt.seed = 3;
  efeplan::MonteCarloResult r;
  const std::vector<efeplan::Agent> agents = {efeplan::presets::kouw2024_agent("EFER")};
  ASSERT_TRUE(efeplan::run_monte_carlo(sc, agents, opt, r).ok());
  int hits = 0;
  for (const efeplan::Trial& t : r.trials[0]) {
    bool hit = false;
    for (const efeplan::StateVec& x : t.true_states) {
      hit = hit || std::hypot(x(0), x(1)) <= 0.3 || std::hypot(x(0) - 0.5, x(1) - 0.5) <= 0.2;
    }
    hits += hit ? 1 : 0;
    for (SolverStatus s : t.solver_status) EXPECT_TRUE(efeplan::solver_status_usable(s));
  }
  ASSERT_TRUE(r.summaries[0].has_keep_out);
  EXPECT_DOUBLE_EQ(r.summaries[0].collision_fraction, hits / 6.0);
  // Without disks there is no collision fraction.
  sc.plan.keep_out = KeepOut{};
  efeplan::MonteCarloResult free;
  ASSERT_TRUE(efeplan::run_monte_carlo(sc, agents, opt, free).ok());
  EXPECT_FALSE(free.summaries[0].has_keep_out);
}

}  // namespace
