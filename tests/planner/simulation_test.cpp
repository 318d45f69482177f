// Closed-loop simulation and Monte Carlo: bit-for-bit reproducibility for a
// seed whatever the thread count, the wiring of a trial (the true system
// follows the dynamics, the agent filters its observations exactly as the
// filter equations say, plans from its belief), the noise statistics of the
// true system (optionally a different model than the agent's), and the
// per-agent summaries recomputed from the trials.
#include "test_support.hpp"  // first: see the note on -Wnull-dereference

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <iostream>
#include <limits>
#include <mutex>
#include <vector>

#include "efeplan/presets.hpp"
#include "efeplan/rng.hpp"
#include "efeplan/simulation.hpp"

namespace efeplan_test {
namespace {

using efeplan::Agent;
using efeplan::MonteCarloOptions;
using efeplan::MonteCarloResult;
using efeplan::Scenario;
using efeplan::Trial;

void expect_identical(const Trial& a, const Trial& b, const std::string& where) {
  ASSERT_EQ(a.true_states.size(), b.true_states.size()) << where;
  ASSERT_EQ(a.estimates.size(), b.estimates.size()) << where;
  ASSERT_EQ(a.controls.size(), b.controls.size()) << where;
  ASSERT_EQ(a.observations.size(), b.observations.size()) << where;
  ASSERT_EQ(a.planned.size(), b.planned.size()) << where;
  EXPECT_EQ(a.completed_steps, b.completed_steps) << where;
  EXPECT_EQ(a.status.code, b.status.code) << where;
  for (size_t k = 0; k < a.true_states.size(); ++k) {
    EXPECT_TRUE(Vec(a.true_states[k]) == Vec(b.true_states[k])) << where << " true state " << k;
    EXPECT_TRUE(Vec(a.estimates[k].mean) == Vec(b.estimates[k].mean)) << where << " estimate " << k;
    EXPECT_TRUE(Mat(a.estimates[k].cov) == Mat(b.estimates[k].cov)) << where << " covariance " << k;
  }
  for (size_t k = 0; k < a.controls.size(); ++k) {
    EXPECT_TRUE(Vec(a.controls[k]) == Vec(b.controls[k])) << where << " control " << k;
    EXPECT_TRUE(Vec(a.observations[k]) == Vec(b.observations[k])) << where << " observation " << k;
    EXPECT_TRUE(a.planned[k] == b.planned[k]) << where << " planned " << k;
    EXPECT_EQ(a.solver_status[k], b.solver_status[k]) << where;
    EXPECT_EQ(a.evaluations[k], b.evaluations[k]) << where;
  }
}

Scenario short_paper_scenario(int steps) {
  Scenario sc = efeplan::presets::kouw2024();
  sc.steps = steps;
  return sc;
}

TEST(MonteCarlo, SameSeedSameTrajectoriesWithOneOrTwoThreads) {
  const Scenario sc = short_paper_scenario(12);
  const std::vector<Agent> agents = {efeplan::presets::kouw2024_agent("EFE1"),
                                     efeplan::presets::kouw2024_agent("EFE2")};
  MonteCarloOptions o;
  o.repetitions = 4;
  o.seed = 20240917;
  std::mutex mu;
  int callbacks = 0;
  o.on_trial = [&](int, int, const Trial&) {
    std::lock_guard<std::mutex> lock(mu);
    ++callbacks;
    return true;
  };
  MonteCarloResult one, two, again;
  o.threads = 1;
  ASSERT_TRUE(efeplan::run_monte_carlo(sc, agents, o, one).ok());
  EXPECT_EQ(callbacks, 8);
  o.threads = 2;
  ASSERT_TRUE(efeplan::run_monte_carlo(sc, agents, o, two).ok());
  ASSERT_TRUE(efeplan::run_monte_carlo(sc, agents, o, again).ok());
  ASSERT_EQ(one.trials.size(), 2u);
  for (size_t a = 0; a < 2; ++a) {
    ASSERT_EQ(one.trials[a].size(), 4u);
    for (size_t r = 0; r < 4; ++r) {
      const std::string where = agents[a].name + " rep " + std::to_string(r);
      EXPECT_TRUE(one.trials[a][r].status.ok()) << where << ": " << one.trials[a][r].status.message;
      expect_identical(one.trials[a][r], two.trials[a][r], where + " (1 vs 2 threads)");
      expect_identical(two.trials[a][r], again.trials[a][r], where + " (2 threads twice)");
      // Repetition r of every agent runs on derive_seed(seed, r).
      Trial single;
      ASSERT_TRUE(
          efeplan::simulate_trial(sc, agents[a], efeplan::derive_seed(o.seed, r), single).ok());
      expect_identical(one.trials[a][r], single, where + " (simulate_trial)");
    }
    EXPECT_EQ(one.summaries[a].min_station_distance_mean,
              two.summaries[a].min_station_distance_mean);
    EXPECT_EQ(one.summaries[a].final_distance_mean, two.summaries[a].final_distance_mean);
    EXPECT_EQ(one.summaries[a].estimation_error_mean, two.summaries[a].estimation_error_mean);
    EXPECT_TRUE(one.summaries[a].true_mean == two.summaries[a].true_mean);
  }
  // Common random numbers: repetition r of both agents draws the same noise,
  // so the first process and measurement noise are the same for both.
  const Mat A = sc.model.dynamics.A, B = sc.model.dynamics.B;
  const RefSensor ref = RefSensor::from(sc.model.sensor);
  for (size_t r = 0; r < 4; ++r) {
    const Trial& t0 = one.trials[0][r];
    const Trial& t1 = one.trials[1][r];
    const Vec e0 = Vec(t0.true_states[1]) - A * Vec(t0.true_states[0]) - B * Vec(t0.controls[0]);
    const Vec e1 = Vec(t1.true_states[1]) - A * Vec(t1.true_states[0]) - B * Vec(t1.controls[0]);
    EXPECT_LE((e0 - e1).norm(), 1e-12) << "rep " << r;
    const Vec v0 =
        obs_diff(Vec(t0.observations[0]), ref.g(Vec(t0.true_states[1]).head<2>()), ref.angles());
    const Vec v1 =
        obs_diff(Vec(t1.observations[0]), ref.g(Vec(t1.true_states[1]).head<2>()), ref.angles());
    EXPECT_LE((v0 - v1).norm(), 1e-12) << "rep " << r;
  }
  // A different seed gives different noise.
  MonteCarloResult other;
  o.seed = 7;
  ASSERT_TRUE(efeplan::run_monte_carlo(sc, agents, o, other).ok());
  EXPECT_FALSE(Vec(other.trials[0][0].true_states[1]) == Vec(one.trials[0][0].true_states[1]));
}

// Truth without process noise: the true state follows x' = A x + B u exactly.
// The agent's belief follows the filter equations on the recorded data, the
// first planned mean is the prediction with the applied control, and the
// applied control is the first row of the plan from the belief.
TEST(Simulation, TrialFollowsDynamicsFilterAndPlanner) {
  Scenario sc = short_paper_scenario(10);
  efeplan::Model truth = sc.model;
  truth.dynamics.Q = sm(Mat::Zero(4, 4));
  sc.true_model = truth;
  const Agent agent = efeplan::presets::kouw2024_agent("EFE2");
  Trial tr;
  ASSERT_TRUE(efeplan::simulate_trial(sc, agent, 42, tr).ok()) << tr.status.message;
  const int n = sc.steps;
  ASSERT_EQ(static_cast<int>(tr.true_states.size()), n + 1);
  ASSERT_EQ(static_cast<int>(tr.estimates.size()), n + 1);
  ASSERT_EQ(static_cast<int>(tr.controls.size()), n);
  ASSERT_EQ(static_cast<int>(tr.observations.size()), n);
  ASSERT_EQ(static_cast<int>(tr.planned.size()), n);
  ASSERT_EQ(static_cast<int>(tr.solver_status.size()), n);
  EXPECT_EQ(tr.completed_steps, n);
  const Mat A = sc.model.dynamics.A, B = sc.model.dynamics.B, Q = sc.model.dynamics.Q,
            R = sc.model.R;
  const RefSensor ref = RefSensor::from(sc.model.sensor);
  EXPECT_TRUE(Vec(tr.true_states[0]) == Vec(sc.initial_state));
  EXPECT_TRUE(Vec(tr.estimates[0].mean) == Vec(sc.initial_belief.mean));
  double worst_filter = 0;
  for (int k = 0; k < n; ++k) {
    const auto sk = static_cast<size_t>(k);
    const Vec x = tr.true_states[sk], x1 = tr.true_states[sk + 1], u = tr.controls[sk];
    for (int j = 0; j < 2; ++j) {
      EXPECT_GE(u(j), sc.plan.bounds.lower(j));
      EXPECT_LE(u(j), sc.plan.bounds.upper(j));
    }
    EXPECT_LE((x1 - (A * x + B * u)).norm(), 1e-12 * (1 + x1.norm())) << "step " << k;
    // The observation is g(x') plus noise of size rho = 1e-3.
    const Vec y = tr.observations[sk];
    EXPECT_LE(obs_diff(y, ref.g(x1.head<2>()), ref.angles()).norm(), 1e-2);
    EXPECT_GT(y(1), -kPi);
    EXPECT_LE(y(1), kPi);
    // The belief update by hand: predict, then Bayes on the ET2 joint.
    const Vec m = tr.estimates[sk].mean;
    const Mat S = tr.estimates[sk].cov;
    const Vec mb = A * m + B * u;
    const Mat Sb = A * S * A.transpose() + Q;
    const RefPosterior rp = ref_correct(ref_taylor(ref, R, mb, Sb, true), mb, Sb, y, ref.angles());
    const double e = (Vec(tr.estimates[sk + 1].mean) - rp.m).norm() / (1 + rp.m.norm()) +
                     rel_err(Mat(tr.estimates[sk + 1].cov), rp.S);
    worst_filter = std::max(worst_filter, e);
    EXPECT_LE(e, 1e-7) << "step " << k;
    // The first planned mean is the prediction with the applied control.
    ASSERT_EQ(tr.planned[sk].rows(), sc.plan.horizon);
    EXPECT_LE((Vec(tr.planned[sk].row(0).transpose()) - mb).norm(), 1e-12 * (1 + mb.norm()));
    // The applied control is the plan from the belief (deterministic: no time limit).
    if (k < 4) {
      efeplan::PlanResult pr;
      ASSERT_TRUE(
          efeplan::plan(sc.model, tr.estimates[sk], sc.goal, agent.objective, sc.plan, pr).ok());
      EXPECT_TRUE(Vec(pr.controls.row(0).transpose()) == u) << "step " << k;
    }
  }
  std::cout << "[trial] max relative difference to the hand-written ET2 filter: " << worst_filter
            << "\n";
}

// A true system that differs from the agent's model: its process noise (4x
// the agent's Q) and measurement noise show up in the recorded data with the
// right covariance.
TEST(Simulation, TrueSystemNoiseHasTheTrueModelsCovariance) {
  Scenario sc = efeplan::presets::kouw2024();
  sc.steps = 600;
  sc.plan.horizon = 1;
  Mat R(2, 2);
  R << 0.01 * 0.01, 0.0, 0.0, 0.02 * 0.02;
  sc.model.R = om(R);
  efeplan::Model truth = sc.model;
  truth.dynamics.Q = sm(4.0 * Mat(sc.model.dynamics.Q));
  sc.true_model = truth;
  // Drive to a goal well away from the station.
  sc.initial_state << 1.5, -1.0, 0.0, 0.0;
  sc.initial_belief.mean = sc.initial_state;
  Agent agent = efeplan::presets::mpc_agent();
  agent.objective.goal_state << 1.5, 1.0, 0.0, 0.0;
  Trial tr;
  ASSERT_TRUE(efeplan::simulate_trial(sc, agent, 5, tr).ok()) << tr.status.message;
  EXPECT_EQ(&sc.truth(), &*sc.true_model);
  const Mat A = truth.dynamics.A, B = truth.dynamics.B, Qt = truth.dynamics.Q;
  const RefSensor ref = RefSensor::from(truth.sensor);
  const int n = sc.steps;
  Mat E(4, n), V(2, n);
  for (int k = 0; k < n; ++k) {
    const auto sk = static_cast<size_t>(k);
    E.col(k) = Vec(tr.true_states[sk + 1]) - A * Vec(tr.true_states[sk]) - B * Vec(tr.controls[sk]);
    V.col(k) = obs_diff(Vec(tr.observations[sk]), ref.g(Vec(tr.true_states[sk + 1]).head<2>()),
                        ref.angles());
  }
  // Sample second moments (zero-mean noise) against Q_true and R, 5 standard
  // errors per entry: SE(E[e_i e_j]) = sqrt((Q_ii Q_jj + Q_ij^2) / n).
  const Mat Qhat = E * E.transpose() / n, Rhat = V * V.transpose() / n;
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) {
      const double se = std::sqrt((Qt(i, i) * Qt(j, j) + Qt(i, j) * Qt(i, j)) / n);
      EXPECT_LT(std::abs(Qhat(i, j) - Qt(i, j)), 5 * se) << "Q(" << i << "," << j << ")";
    }
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 2; ++j) {
      const double se = std::sqrt((R(i, i) * R(j, j) + R(i, j) * R(i, j)) / n);
      EXPECT_LT(std::abs(Rhat(i, j) - R(i, j)), 5 * se) << "R(" << i << "," << j << ")";
    }
  // The agent's Q (4x smaller) is rejected by the same test.
  const Mat Qa = sc.model.dynamics.Q;
  const double se_v = std::sqrt(2 * Qt(2, 2) * Qt(2, 2) / n);
  EXPECT_GT(std::abs(Qhat(2, 2) - Qa(2, 2)), 5 * se_v);
  std::cout << "[noise] velocity variance: sample " << Qhat(2, 2) << ", true " << Qt(2, 2)
            << ", agent " << Qa(2, 2) << "; range variance sample " << Rhat(0, 0) << ", true "
            << R(0, 0) << "\n";
}

// When no plan is possible (every predicted mean of the first step sits on
// the station, whatever the controls, since B moves only velocities), the
// trial records the failure, applies zero control, and its "planned means"
// are still the agent's own open-loop prediction, even when the simulated
// system's dynamics differ. The filter then fails on the station and the
// trial stops with a status, not a NaN.
TEST(Simulation, NoUsablePlanRecordsTheAgentsPredictionAndAStatus) {
  Scenario sc = short_paper_scenario(3);
  sc.initial_belief.mean << 0.0, -0.5, 0.0, 1.0;  // m_1 = (0, 0): on the station
  sc.initial_state = sc.initial_belief.mean;
  sc.initial_state(0) = 0.3;
  efeplan::Model truth = sc.model;
  truth.dynamics = efeplan::double_integrator_2d(0.4, 0.1, 0.1);  // a different dt
  sc.true_model = truth;
  const Agent agent = efeplan::presets::kouw2024_agent("EFE2");
  Trial tr;
  const efeplan::Status st = efeplan::simulate_trial(sc, agent, 3, tr);
  EXPECT_FALSE(st.ok());
  EXPECT_EQ(st.code, tr.status.code);
  ASSERT_GE(tr.planned.size(), 1u);
  ASSERT_GE(tr.solver_status.size(), 1u);
  EXPECT_NE(tr.solver_status[0], efeplan::SolverStatus::kConverged);
  ASSERT_GE(tr.controls.size(), 1u);
  EXPECT_EQ(Vec(tr.controls[0]).norm(), 0.0);
  const Mat A = sc.model.dynamics.A;
  Vec m = sc.initial_belief.mean;
  for (int t = 0; t < sc.plan.horizon; ++t) {
    m = A * m;
    EXPECT_LE((Vec(tr.planned[0].row(t).transpose()) - m).norm(), 1e-12) << "planned step " << t;
  }
  for (const auto& e : tr.estimates) EXPECT_TRUE(Vec(e.mean).allFinite());
}

struct Recomputed {
  double min_mean = 0, min_se = 0, final_mean = 0, final_se = 0, err_mean = 0, lost = 0;
  Eigen::MatrixXd true_mean, true_se;
};

Recomputed recompute(const Scenario& sc, const std::vector<Trial>& trials) {
  const RefSensor ref = RefSensor::from(sc.truth().sensor);
  std::vector<double> mins, finals, errs;
  int lost = 0;
  const int rows = sc.steps + 1;
  Recomputed out;
  out.true_mean = Eigen::MatrixXd::Zero(rows, 2);
  out.true_se = Eigen::MatrixXd::Zero(rows, 2);
  for (const Trial& tr : trials) {
    double mn = std::numeric_limits<double>::infinity(), err = 0;
    bool is_lost = false;
    for (int k = 0; k < rows; ++k) {
      const Eigen::Vector2d p = Vec(tr.true_states[static_cast<size_t>(k)]).head<2>();
      mn = std::min(mn, ref.nearest(p));
      if (k > 0) {
        const double e = (p - Vec(tr.estimates[static_cast<size_t>(k)].mean).head<2>()).norm();
        err += e / sc.steps;
        is_lost = is_lost || e > sc.lost_threshold;
      }
      out.true_mean.row(k) += p.transpose() / static_cast<double>(trials.size());
    }
    mins.push_back(mn);
    finals.push_back((Vec(tr.true_states.back()).head<2>() - sc.goal_position).norm());
    errs.push_back(err);
    lost += is_lost ? 1 : 0;
  }
  auto mean_se = [](const std::vector<double>& v, double& m, double& se) {
    m = 0;
    for (double x : v) m += x / static_cast<double>(v.size());
    double ss = 0;
    for (double x : v) ss += (x - m) * (x - m);
    se = std::sqrt(ss / static_cast<double>(v.size() - 1) / static_cast<double>(v.size()));
  };
  double dummy = 0;
  mean_se(mins, out.min_mean, out.min_se);
  mean_se(finals, out.final_mean, out.final_se);
  mean_se(errs, out.err_mean, dummy);
  out.lost = static_cast<double>(lost) / static_cast<double>(trials.size());
  const double n = static_cast<double>(trials.size());
  for (int k = 0; k < rows; ++k) {
    for (int j = 0; j < 2; ++j) {
      double ss = 0;
      for (const Trial& tr : trials) {
        const double d = tr.true_states[static_cast<size_t>(k)](j) - out.true_mean(k, j);
        ss += d * d;
      }
      out.true_se(k, j) = std::sqrt(ss / (n - 1) / n);
    }
  }
  return out;
}

TEST(MonteCarlo, SummariesAgreeWithTheTrials) {
  const Scenario sc = short_paper_scenario(15);
  const std::vector<Agent> agents = {efeplan::presets::kouw2024_agent("EFER"),
                                     efeplan::presets::kouw2024_agent("EFE1")};
  MonteCarloOptions o;
  o.repetitions = 6;
  o.seed = 99;
  o.threads = 2;
  MonteCarloResult res;
  ASSERT_TRUE(efeplan::run_monte_carlo(sc, agents, o, res).ok());
  ASSERT_EQ(res.summaries.size(), agents.size());
  for (size_t a = 0; a < agents.size(); ++a) {
    const auto& s = res.summaries[a];
    EXPECT_EQ(s.name, agents[a].name);
    EXPECT_EQ(s.repetitions, 6);
    EXPECT_EQ(s.failed_trials, 0);
    const Recomputed r = recompute(sc, res.trials[a]);
    EXPECT_NEAR(s.min_station_distance_mean, r.min_mean, 1e-12);
    EXPECT_NEAR(s.min_station_distance_se, r.min_se, 1e-12);
    EXPECT_NEAR(s.final_distance_mean, r.final_mean, 1e-12);
    EXPECT_NEAR(s.final_distance_se, r.final_se, 1e-12);
    EXPECT_NEAR(s.estimation_error_mean, r.err_mean, 1e-12);
    EXPECT_NEAR(s.lost_fraction, r.lost, 1e-12);
    ASSERT_EQ(s.true_mean.rows(), sc.steps + 1);
    EXPECT_LE((s.true_mean - r.true_mean).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LE((s.true_se - r.true_se).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_GE(s.plan_ms_p90, s.plan_ms_median);
    EXPECT_GE(s.plan_ms_max, s.plan_ms_p90);
    EXPECT_GT(s.evaluations_mean, 0.0);
  }
}

TEST(MonteCarlo, InvalidRequestsAndCancellation) {
  const Scenario sc = short_paper_scenario(5);
  const std::vector<Agent> agents = {efeplan::presets::kouw2024_agent("EFE2")};
  MonteCarloResult res;
  MonteCarloOptions o;
  o.repetitions = 0;
  EXPECT_FALSE(efeplan::run_monte_carlo(sc, agents, o, res).ok());
  o.repetitions = 2;
  EXPECT_FALSE(efeplan::run_monte_carlo(sc, {}, o, res).ok());
  Scenario bad = sc;
  bad.steps = 0;
  EXPECT_FALSE(efeplan::run_monte_carlo(bad, agents, o, res).ok());
  bad = sc;
  efeplan::Model other = sc.model;
  other.sensor = efeplan::Sensor::range(efeplan::Vec2::Zero());
  other.R = om(Mat::Identity(1, 1));
  bad.true_model = other;
  EXPECT_FALSE(efeplan::run_monte_carlo(bad, agents, o, res).ok());
  std::atomic<bool> cancel{true};
  o.cancel = &cancel;
  const efeplan::Status st = efeplan::run_monte_carlo(sc, agents, o, res);
  EXPECT_EQ(st.code, efeplan::Code::kCancelled);
  // on_trial returning false cancels the run.
  std::atomic<bool> cancel2{false};
  o.cancel = &cancel2;
  o.repetitions = 6;
  o.threads = 1;
  o.on_trial = [](int, int, const Trial&) { return false; };
  EXPECT_EQ(efeplan::run_monte_carlo(sc, agents, o, res).code, efeplan::Code::kCancelled);
}

}  // namespace
}  // namespace efeplan_test
