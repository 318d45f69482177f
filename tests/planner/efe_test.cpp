// Expected free energy of a control sequence (Eq. Ju summed over the
// horizon): the total and its per-step breakdown against an independent
// computation from the paper's formulas, and the exact gradient against
// central finite differences for EFE1, EFE2, EFER, EFEU and MPC, with and
// without wrapped angles, for horizons 1 .. 10. At a station the evaluation
// fails with a status, never a NaN.
#include "test_support.hpp"  // first: see the note on -Wnull-dereference

#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <limits>
#include <string>
#include <vector>

#include "efeplan/efe.hpp"
#include "efeplan/linalg.hpp"

namespace efeplan_test {
namespace {

using efeplan::Approximation;
using efeplan::Code;
using efeplan::EfeEvaluator;
using efeplan::Gaussian;
using efeplan::Goal;
using efeplan::Objective;
using efeplan::Sensor;
using efeplan::Vec2;

efeplan::Model paper_model() {
  return make_model(Sensor::range_bearing(Vec2(0.0, 0.0)), Mat::Identity(2, 2) * 1e-6);
}

Goal paper_goal() {
  Goal g;
  Vec mean(2);
  mean << 1.0, kPi / 2;  // g(x*) for x* = (0, 1)
  g.mean = ov(mean);
  g.cov = om(0.5 * Mat::Identity(2, 2));
  return g;
}

Gaussian gaussian(const Vec& m, const Mat& S) {
  Gaussian g;
  g.mean = sv(m);
  g.cov = sm(S);
  return g;
}

struct NamedObjective {
  std::string name;
  Objective obj;
};

// The paper's agents (and variants) with the given angle treatment.
std::vector<NamedObjective> objectives(bool wrap, double eta) {
  std::vector<NamedObjective> out;
  for (const char* n : {"EFE1", "EFE2", "EFER", "EFEU", "MPC"}) {
    auto o = efeplan::agent_objective(n, 4);
    EXPECT_TRUE(o.has_value()) << n;
    o->wrap_angles = wrap;
    o->control_precision = eta;
    if (o->kind == Objective::Kind::kMpc) {
      Vec gs = Vec::Zero(4);
      gs(1) = 1.0;
      o->goal_state = sv(gs);
    }
    out.push_back({n, *o});
  }
  auto u = efeplan::agent_objective("EFEU", 4);
  u->wrap_angles = wrap;
  u->control_precision = eta;
  u->ut.alpha = 0.5;
  u->ut.sqrt = efeplan::UtParams::Sqrt::kCholesky;
  out.push_back({"EFEU a=0.5 chol", *u});
  return out;
}

// The inverse the EFE gradient takes of its observation covariances, from
// their Cholesky factors, against a solve by full-pivoting LU on SPD
// matrices of every size up to the largest (16), some badly conditioned.
TEST(Efe, InverseFromCholeskyMatchesAnLuSolve) {
  TestRng rng(5);
  for (int n = 1; n <= 16; ++n) {
    for (int rep = 0; rep < 20; ++rep) {
      Eigen::MatrixXd A(n, n);
      for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) A(i, j) = rng.normal();
      }
      const double spread = rep < 10 ? 1.0 : 1e-4;  // condition numbers up to ~1e8
      efeplan::ObsMat M = A * A.transpose() + spread * Eigen::MatrixXd::Identity(n, n);
      Eigen::LLT<efeplan::ObsMat> llt(n);
      ASSERT_TRUE(efeplan::checked_llt(M, llt));
      efeplan::ObsMat inv;
      efeplan::inverse_from_llt(llt, inv);
      const Eigen::MatrixXd ref = Eigen::MatrixXd(M).fullPivLu().inverse();
      const double cond = Eigen::MatrixXd(M).norm() * ref.norm();
      EXPECT_LE((Eigen::MatrixXd(inv) - ref).norm(), 1e-13 * cond * ref.norm()) << n << " " << rep;
      EXPECT_EQ(Eigen::MatrixXd(inv), Eigen::MatrixXd(inv).transpose());
      EXPECT_LE((Eigen::MatrixXd(M) * Eigen::MatrixXd(inv) - Eigen::MatrixXd::Identity(n, n)).norm(),
                1e-13 * cond);
    }
  }
}

TEST(Efe, AgentObjectivesByName) {
  auto e1 = efeplan::agent_objective("EFE1", 4);
  ASSERT_TRUE(e1.has_value());
  EXPECT_EQ(e1->kind, Objective::Kind::kEfe);
  EXPECT_EQ(e1->approximation, Approximation::kET1);
  EXPECT_TRUE(e1->ambiguity);
  auto e2 = efeplan::agent_objective("EFE2", 4);
  EXPECT_EQ(e2->approximation, Approximation::kET2);
  EXPECT_TRUE(e2->ambiguity);
  auto er = efeplan::agent_objective("EFER", 4);
  EXPECT_EQ(er->approximation, Approximation::kET2);
  EXPECT_FALSE(er->ambiguity);
  auto eu = efeplan::agent_objective("EFEU", 4);
  EXPECT_EQ(eu->approximation, Approximation::kUT);
  EXPECT_TRUE(eu->ambiguity);
  auto mpc = efeplan::agent_objective("MPC", 4);
  EXPECT_EQ(mpc->kind, Objective::Kind::kMpc);
  Mat C = Mat::Zero(4, 4);
  C(0, 0) = C(1, 1) = 1.0;
  EXPECT_EQ((Mat(mpc->cost_matrix) - C).norm(), 0.0);
  EXPECT_FALSE(efeplan::agent_objective("EFE3", 4).has_value());
  EXPECT_FALSE(efeplan::agent_objective("", 4).has_value());
}

// Controls whose open-loop prediction keeps every step's mean at least
// `rmin` from the station and away from the discontinuities of the risk
// (the atan2 cut for plain angles, goal +- pi for wrapped ones), with the
// UT's sigma points well inside their own neighbourhood.
bool well_conditioned(const efeplan::Model& model, const Gaussian& belief, const Goal& goal,
                      const Objective& obj, int T, const std::vector<double>& u, double rmin) {
  const RefEfe r =
      ref_efe(model, Vec(belief.mean), Mat(belief.cov), Vec(goal.mean), Mat(goal.cov), obj, T, u);
  const RefSensor ref = RefSensor::from(model.sensor);
  for (const RefStep& st : r.steps) {
    if (ref.nearest(st.m.head<2>()) < rmin) return false;
    if (obj.kind == Objective::Kind::kMpc) continue;
    const double mu_b = st.mu(1);
    if (obj.wrap_angles) {
      if (std::abs(wrap(mu_b - goal.mean(1))) > kPi - 0.05) return false;
    } else if (std::abs(wrap(mu_b - kPi)) < 0.05) {
      return false;
    }
    // With plain angles the risk jumps where atan2 does; wrapped risks are
    // continuous across the cut and are tested there too.
    const double theta = std::atan2(st.m(1), st.m(0));
    if (!obj.wrap_angles && std::abs(wrap(theta - kPi)) < 0.05) return false;
    if (obj.approximation == Approximation::kUT &&
        ut_offset_ratio(ref, st.m, st.S, obj.ut.alpha, obj.ut.kappa) > 0.25)
      return false;
  }
  return true;
}

std::vector<double> random_controls(int n, double scale, TestRng& rng) {
  std::vector<double> u(static_cast<size_t>(n));
  for (auto& v : u) v = scale * rng.uniform(-1.0, 1.0);
  return u;
}

TEST(Efe, TotalAndBreakdownMatchAnIndependentComputation) {
  TestRng rng(301);
  const efeplan::Model model = paper_model();
  const Goal goal = paper_goal();
  Vec m_a(4), m_b(4);
  m_a << 0.3, -1.2, 0.1, 0.05;
  m_b << -1.0, -0.3, 0.0, 0.2;  // wrapped and plain risks differ here
  int compared = 0;
  double worst = 0;
  for (const Vec& m0 : {m_a, m_b}) {
    const Gaussian belief = gaussian(m0, random_spd(4, 1e-3, 0.05, rng));
    for (bool wrap_angles : {true, false}) {
      for (double eta : {1e-8, 0.5}) {
        for (const NamedObjective& no : objectives(wrap_angles, eta)) {
          for (int T = 1; T <= 10; ++T) {
            EfeEvaluator ev(model, belief, goal, no.obj, T);
            ASSERT_TRUE(ev.status().ok()) << no.name << ": " << ev.status().message;
            EXPECT_EQ(ev.horizon(), T);
            EXPECT_EQ(ev.control_dim(), 2);
            EXPECT_EQ(ev.num_variables(), 2 * T);
            for (int trial = 0; trial < 3; ++trial) {
              std::vector<double> u = trial == 0
                                          ? std::vector<double>(static_cast<size_t>(2 * T), 0.0)
                                          : random_controls(2 * T, 0.5, rng);
              if (!well_conditioned(model, belief, goal, no.obj, T, u, 0.2)) continue;
              const RefEfe r =
                  ref_efe(model, m0, Mat(belief.cov), Vec(goal.mean), Mat(goal.cov), no.obj, T, u);
              double total = 0;
              const efeplan::Status st = ev.evaluate(u.data(), nullptr, total);
              ASSERT_TRUE(st.ok()) << no.name << ": " << st.message;
              const double tol = 1e-9 * std::max(1.0, std::abs(r.total)) + r.tol;
              EXPECT_NEAR(total, r.total, tol) << no.name << " T " << T << " wrap " << wrap_angles;
              worst = std::max(worst, std::abs(total - r.total) / std::max(1.0, std::abs(r.total)));
              efeplan::EfeBreakdown bd;
              ASSERT_TRUE(ev.breakdown(u.data(), bd).ok());
              EXPECT_NEAR(bd.total, total, 1e-9 * std::max(1.0, std::abs(total)));
              EXPECT_NEAR(bd.risk, r.risk, 1e-9 * std::max(1.0, std::abs(r.risk))) << no.name;
              EXPECT_NEAR(bd.ambiguity, r.ambiguity,
                          1e-9 * std::max(1.0, std::abs(r.ambiguity)) + r.tol)
                  << no.name;
              EXPECT_NEAR(bd.control, r.control, 1e-9 * std::max(1.0, std::abs(r.control)))
                  << no.name;
              ASSERT_EQ(static_cast<int>(bd.steps.size()), T);
              Eigen::MatrixXd means;
              ASSERT_TRUE(ev.predicted_means(u.data(), means).ok());
              ASSERT_EQ(means.rows(), T);
              for (int t = 0; t < T; ++t) {
                const auto& sb = bd.steps[static_cast<size_t>(t)];
                const RefStep& rs = r.steps[static_cast<size_t>(t)];
                EXPECT_LE((Vec(sb.state.mean) - rs.m).norm(), 1e-12 * (1 + rs.m.norm()));
                EXPECT_LE(rel_err(Mat(sb.state.cov), rs.S), 1e-12);
                EXPECT_LE((Vec(means.row(t).transpose()) - rs.m).norm(), 1e-12 * (1 + rs.m.norm()));
                EXPECT_NEAR(sb.risk, rs.risk, 1e-9 * std::max(1.0, std::abs(rs.risk)))
                    << no.name << " t " << t;
                EXPECT_NEAR(sb.ambiguity, rs.ambiguity,
                            1e-9 * std::max(1.0, std::abs(rs.ambiguity)) + rs.tol);
                EXPECT_NEAR(sb.control, rs.control, 1e-12 * std::max(1.0, std::abs(rs.control)));
                if (no.obj.kind == Objective::Kind::kEfe) {
                  UtRounding lr;
                  if (no.obj.approximation == Approximation::kUT) {
                    const Vec g0 = RefSensor::from(model.sensor).g(Vec2(rs.m.head<2>()));
                    lr = ut_rounding(no.obj.ut, 4, g0.norm(),
                                     obs_diff(rs.mu, g0, {false, true}).norm());
                  }
                  EXPECT_LE(obs_diff(Vec(sb.obs_mean), rs.mu, {false, true}).norm(), 1e-10 + lr.mu);
                  EXPECT_LE((Mat(sb.obs_cov) - rs.Sigma).norm(), 1e-9 * rs.Sigma.norm() + lr.cov);
                }
              }
              ++compared;
            }
          }
        }
      }
    }
  }
  std::cout << "[EFE total] " << compared << " evaluations, max relative error " << worst << "\n";
}

struct GradStats {
  double worst = 0, worst_noisy = 0;
  std::string where_noisy;
  std::string where;
  int cases = 0;
};

void check_gradient(const efeplan::Model& model, const Gaussian& belief, const Goal& goal,
                    const NamedObjective& no, int T, const std::vector<double>& u,
                    const char* point, GradStats& stats) {
  EfeEvaluator ev(model, belief, goal, no.obj, T);
  ASSERT_TRUE(ev.status().ok());
  const int n = 2 * T;
  std::vector<double> g(static_cast<size_t>(n), std::numeric_limits<double>::quiet_NaN());
  double f = 0;
  ASSERT_TRUE(ev.evaluate(u.data(), g.data(), f).ok());
  double f_nograd = 0;
  ASSERT_TRUE(ev.evaluate(u.data(), nullptr, f_nograd).ok());
  EXPECT_EQ(f, f_nograd);
  // The library's EFE carries rounding of its own: eps |f| from the sums
  // (the control prior's constant makes |f| ~ 20 per step) and, for the UT
  // at small alpha, the rounding of its second differences amplified by
  // C^-1 in the ambiguity: differences of the EFEU value at alpha = 1e-3
  // converge to the analytic gradient only for h >~ 1e-2, which puts that
  // rounding at ~2e-9 (1e-8 is used). Those cases use h = 2e-2; the others
  // 1e-4. The comparison is with the Richardson combination of the 4th-order
  // differences at h and h/2, whose difference bounds the truncation error.
  const bool small_alpha_ut = no.obj.approximation == Approximation::kUT && no.obj.ut.alpha < 1e-2;
  const double noise = 15 * std::numeric_limits<double>::epsilon() * std::max(1.0, std::abs(f)) +
                       (small_alpha_ut ? 1e-8 * T : 0.0);
  const double h = small_alpha_ut ? 2e-2 : 1e-4;
  Vec fd(n), fd2(n);
  for (int i = 0; i < n; ++i) {
    auto at = [&](double t) {
      std::vector<double> v = u;
      v[static_cast<size_t>(i)] += t;
      double val = 0;
      EXPECT_TRUE(ev.evaluate(v.data(), nullptr, val).ok());
      Vec out(1);
      out(0) = val;
      return out;
    };
    fd(i) = central_diff(at, h)(0);
    fd2(i) = central_diff(at, h / 2)(0);
  }
  const Vec fdr = fd2 + (fd2 - fd) / 15.0;
  const Vec gl = Eigen::Map<const Vec>(g.data(), n);
  const double sq = std::sqrt(static_cast<double>(n));
  const double slack = 1.5 * noise * sq * 2 / h + 3 * (fd - fd2).norm() / 15.0;
  const double allowed = 1e-6 * fdr.norm() + slack;
  const double err = (gl - fdr).norm() / std::max(fdr.norm(), 1e-300);
  const std::string where = no.name + " wrap " + std::to_string(no.obj.wrap_angles) + " T " +
                            std::to_string(T) + " at " + point;
  EXPECT_LE((gl - fdr).norm(), allowed)
      << where << "\nlib " << gl.transpose() << "\nfd  " << fdr.transpose() << "\nfd(h) "
      << fd.transpose() << "\nfd(h/2) " << fd2.transpose();
  ++stats.cases;
  // The reported maximum is over well-conditioned cases (noise < 1e-7 |grad|).
  if (slack <= 1e-7 * fdr.norm()) {
    if (err > stats.worst) {
      stats.worst = err;
      stats.where = where;
    }
  } else if (fdr.norm() > 1e-3 && err > stats.worst_noisy) {
    stats.worst_noisy = err;
    stats.where_noisy = where;
  }
}

TEST(Efe, GradientMatchesCentralDifferencesForEveryAgentAndHorizon) {
  TestRng rng(302);
  const efeplan::Model model = paper_model();
  const Goal goal = paper_goal();
  Vec m_a(4), m_b(4);
  m_a << 0.3, -1.2, 0.1, 0.05;
  m_b << -1.0, -0.3, 0.0, 0.2;
  GradStats stats;
  int skipped = 0;
  for (const Vec& m0 : {m_a, m_b}) {
    const Gaussian belief = gaussian(m0, random_spd(4, 1e-3, 0.05, rng));
    for (bool wrap_angles : {true, false}) {
      for (double eta : {1e-8, 0.3}) {
        for (const NamedObjective& no : objectives(wrap_angles, eta)) {
          for (int T = 1; T <= 10; ++T) {
            // identity-like (zeros), small and random controls
            for (int kind = 0; kind < 3; ++kind) {
              std::vector<double> u;
              int tries = 0;
              do {
                u = kind == 0 ? std::vector<double>(static_cast<size_t>(2 * T), 0.0)
                              : random_controls(2 * T, kind == 1 ? 1e-3 : 1.0, rng);
              } while (!well_conditioned(model, belief, goal, no.obj, T, u, 0.3) && ++tries < 20 &&
                       kind > 0);
              if (!well_conditioned(model, belief, goal, no.obj, T, u, 0.3)) {
                ++skipped;
                continue;
              }
              check_gradient(model, belief, goal, no, T, u,
                             kind == 0   ? "zeros"
                             : kind == 1 ? "small"
                                         : "random",
                             stats);
            }
          }
        }
      }
    }
  }
  std::cout << "[EFE gradient] " << stats.cases << " cases (" << skipped
            << " ill-conditioned points skipped), max relative error " << stats.worst << " ("
            << stats.where
            << "); where the value's own rounding limits the differences (UT at alpha 1e-3) "
               "the max relative difference (|grad| > 1e-3) is "
            << stats.worst_noisy << " (" << stats.where_noisy << ")\n";
  RecordProperty("efe_grad_max_rel_err", fmt(stats.worst));
  EXPECT_GT(stats.cases, 500);
}

TEST(Efe, EvaluationAtTheStationIsAStatusNeverNaN) {
  const efeplan::Model model = paper_model();
  const Goal goal = paper_goal();
  // Sitting on the station with zero velocity: every predicted mean is there.
  Vec m0 = Vec::Zero(4);
  // Crossing it: m_1 = (0, -0.5) + 0.5 * (0, 1) = (0, 0).
  Vec m1(4);
  m1 << 0.0, -0.5, 0.0, 1.0;
  for (const Vec& m : {m0, m1}) {
    const Gaussian belief = gaussian(m, Mat::Identity(4, 4) * 0.1);
    for (bool wrap_angles : {true, false}) {
      for (const NamedObjective& no : objectives(wrap_angles, 1e-8)) {
        for (int T : {1, 3}) {
          EfeEvaluator ev(model, belief, goal, no.obj, T);
          ASSERT_TRUE(ev.status().ok());
          const std::vector<double> u(static_cast<size_t>(2 * T), 0.0);
          std::vector<double> g(static_cast<size_t>(2 * T), 0.0);
          double total = 0;
          const efeplan::Status st = ev.evaluate(u.data(), g.data(), total);
          EXPECT_FALSE(std::isnan(total)) << no.name;
          for (double gi : g) EXPECT_FALSE(std::isnan(gi)) << no.name;
          efeplan::EfeBreakdown bd;
          const efeplan::Status sb = ev.breakdown(u.data(), bd);
          if (no.obj.kind == Objective::Kind::kMpc) {
            // The MPC cost does not look at the sensor.
            EXPECT_TRUE(st.ok()) << st.message;
            EXPECT_TRUE(std::isfinite(total));
            EXPECT_TRUE(sb.ok());
          } else {
            EXPECT_EQ(st.code, Code::kSingularSensor) << no.name << ": " << st.message;
            EXPECT_FALSE(st.message.empty());
            EXPECT_FALSE(sb.ok()) << no.name;
            double total2 = 0;
            EXPECT_FALSE(ev.evaluate(u.data(), nullptr, total2).ok());
            EXPECT_FALSE(std::isnan(total2));
          }
        }
      }
    }
  }
}

TEST(Efe, EvaluatorRejectsInputsThatDoNotFit) {
  const efeplan::Model model = paper_model();
  const Goal goal = paper_goal();
  Vec m(4);
  m << 0.3, -1.2, 0.0, 0.0;
  const Gaussian good = gaussian(m, Mat::Identity(4, 4) * 0.1);
  auto obj = efeplan::agent_objective("EFE2", 4);
  EXPECT_TRUE(EfeEvaluator(model, good, goal, *obj, 5).status().ok());
  EXPECT_FALSE(EfeEvaluator(model, good, goal, *obj, 0).status().ok());
  Mat bad = Mat::Identity(4, 4);
  bad(2, 2) = -1;
  EXPECT_FALSE(EfeEvaluator(model, gaussian(m, bad), goal, *obj, 5).status().ok());
  EXPECT_FALSE(EfeEvaluator(model, gaussian(Vec::Zero(3), Mat::Identity(3, 3)), goal, *obj, 5)
                   .status()
                   .ok());
  Goal g2 = goal;
  g2.cov = om(-Mat::Identity(2, 2));
  EXPECT_FALSE(EfeEvaluator(model, good, g2, *obj, 5).status().ok());
  Goal g3 = goal;
  g3.mean = ov(Vec::Zero(3));
  g3.cov = om(Mat::Identity(3, 3));
  EXPECT_FALSE(EfeEvaluator(model, good, g3, *obj, 5).status().ok());
  Objective o = *obj;
  o.control_precision = 0.0;
  EXPECT_FALSE(EfeEvaluator(model, good, goal, o, 5).status().ok());
  Objective u = *efeplan::agent_objective("EFEU", 4);
  u.ut.alpha = 0.0;
  EXPECT_FALSE(EfeEvaluator(model, good, goal, u, 5).status().ok());
  Objective mpc = *efeplan::agent_objective("MPC", 4);
  mpc.cost_matrix = sm(Mat::Identity(3, 3));
  EXPECT_FALSE(EfeEvaluator(model, good, goal, mpc, 5).status().ok());
  // A failed evaluator answers every call with its status.
  EfeEvaluator ev(model, good, goal, *obj, 0);
  double total = 0;
  std::vector<double> uu(2, 0.0);
  EXPECT_FALSE(ev.evaluate(uu.data(), nullptr, total).ok());
}

// Theorem 1 through the evaluator: EFE1's ambiguity is the same at every
// step and every control; EFE2's is not.
TEST(Efe, Efe1AmbiguityIsConstantAlongAnyPlanEfe2IsNot) {
  const efeplan::Model model = paper_model();
  const Goal goal = paper_goal();
  TestRng rng(303);
  Vec m(4);
  m << 0.3, -1.2, 0.1, 0.05;
  const Gaussian belief = gaussian(m, Mat::Identity(4, 4) * 0.05);
  const double constant = std::log(2 * kPi) + 1.0 + 0.5 * std::log(1e-12);  // D_y = 2, |R| = 1e-12
  Objective e1 = *efeplan::agent_objective("EFE1", 4), e2 = *efeplan::agent_objective("EFE2", 4);
  EfeEvaluator ev1(model, belief, goal, e1, 6), ev2(model, belief, goal, e2, 6);
  double lo = 1e300, hi = -1e300;
  for (int trial = 0; trial < 10; ++trial) {
    const std::vector<double> u = random_controls(12, 1.0, rng);
    efeplan::EfeBreakdown b1, b2;
    ASSERT_TRUE(ev1.breakdown(u.data(), b1).ok());
    if (!ev2.breakdown(u.data(), b2).ok()) continue;
    for (int t = 0; t < 6; ++t) {
      EXPECT_NEAR(b1.steps[static_cast<size_t>(t)].ambiguity, constant, 1e-9);
      lo = std::min(lo, b2.steps[static_cast<size_t>(t)].ambiguity);
      hi = std::max(hi, b2.steps[static_cast<size_t>(t)].ambiguity);
    }
  }
  EXPECT_GT(hi - lo, 1.0) << "EFE2's ambiguity should vary with the state";
  std::cout << "[EFE ambiguity] EFE1 constant " << constant << "; EFE2 over random plans: " << lo
            << " .. " << hi << "\n";
}

}  // namespace
}  // namespace efeplan_test
