// The agent's step (planner/include/efeplan/agent.hpp): its belief against a
// textbook Kalman filter on a linear model with a position sensor (ET2 is
// exact there), predict-only steps against the Kalman prediction, and the
// warm-started plan against a cold one on the paper's set-up.
#include "test_support.hpp"

#include <array>

#include "efeplan/agent.hpp"
#include "efeplan/presets.hpp"
#include "efeplan/rng.hpp"

namespace {

using efeplan_test::Mat;
using efeplan_test::Vec;

efeplan::AgentConfig linear_agent() {
  efeplan::AgentConfig c;
  c.model.dynamics = efeplan::double_integrator_2d(0.5, 0.1, 0.2);
  c.model.sensor = efeplan::Sensor::position();
  c.model.R = efeplan::ObsMat::Identity(2, 2) * 0.04;
  c.model.R(0, 1) = c.model.R(1, 0) = 0.01;
  c.goal.mean = efeplan::ObsVec::Zero(2);
  c.goal.mean(1) = 1.0;
  c.goal.cov = efeplan::ObsMat::Identity(2, 2) * 0.5;
  c.objective = *efeplan::agent_objective("EFE2", 4);
  c.plan.horizon = 5;
  c.plan.solver.time_limit_ms = 0;  // deterministic: the evaluation budget bounds the work
  c.filter = efeplan::Approximation::kET2;
  return c;
}

// A recorded step of a long closed loop: the posterior (mean, covariance by
// rows) and the previous plan (5 x 2, by rows).
struct RecordedStep {
  efeplan::Gaussian belief;
  Eigen::MatrixXd previous;
};
RecordedStep recorded_step(const std::array<double, 4>& mean, const std::array<double, 16>& cov,
                           const std::array<double, 10>& previous) {
  RecordedStep r;
  r.belief.mean = Eigen::Map<const Eigen::Vector4d>(mean.data());
  r.belief.cov = Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(cov.data());
  r.previous = Eigen::Map<const Eigen::Matrix<double, 5, 2, Eigen::RowMajor>>(previous.data());
  return r;
}

// The warm step's plan of a recorded step (plan_warm with config c), its
// strategy in `strategy`.
efeplan::PlanResult warm_plan(const efeplan::AgentConfig& c, const RecordedStep& rec,
                              efeplan::WarmStrategy& strategy) {
  efeplan::PlanResult warm;
  strategy = efeplan::WarmStrategy::kWarm;
  EXPECT_TRUE(efeplan::plan_warm(c.model, rec.belief, c.goal, c.objective, c.plan, rec.previous,
                                 std::nullopt, warm, strategy)
                  .ok());
  return warm;
}

Mat dense(const efeplan::StateMat& m) { return Mat(m); }

// The paper's agent (kouw2024: EFE2, T = 5, its solver; ET2 filter).
efeplan::AgentConfig paper_agent(const efeplan::Scenario& sc) {
  efeplan::AgentConfig c;
  c.model = sc.model;
  c.goal = sc.goal;
  c.objective = efeplan::presets::kouw2024_agent("EFE2").objective;
  c.plan = sc.plan;
  c.filter = efeplan::Approximation::kET2;
  return c;
}

TEST(Agent, BeliefEqualsAnExactKalmanFilterWithDroppedMeasurements) {
  const efeplan::AgentConfig c = linear_agent();
  efeplan::Gaussian b0;
  b0.mean = efeplan::StateVec::Zero(4);
  b0.mean(1) = -1.0;
  b0.cov = efeplan::StateMat::Identity(4, 4) * 0.5;
  efeplan::AgentState state;
  efeplan::PlanResult first;
  ASSERT_TRUE(efeplan::agent_start(c, b0, state, first).ok());
  EXPECT_EQ(state.index, 0);
  ASSERT_EQ(state.plan.rows(), 5);

  const Mat A = dense(c.model.dynamics.A), Q = dense(c.model.dynamics.Q);
  const Mat B = Mat(c.model.dynamics.B);
  Mat H = Mat::Zero(2, 4);
  H(0, 0) = H(1, 1) = 1.0;
  const Mat R = Mat(c.model.R);
  Vec m = Vec(b0.mean);
  Mat S = dense(b0.cov);
  efeplan_test::TestRng rng(7);
  for (int k = 1; k <= 12; ++k) {
    efeplan::AgentStepInput in;
    Vec u;
    if (k % 3 == 0) {
      u = Vec(state.control);  // the default: the agent's own last control
    } else {
      u = rng.uniform_vec(2, -1.5, 1.5);  // an override, outside the bounds too
      in.control = efeplan::ControlVec(u);
    }
    const bool dropped = k % 4 == 2;
    Vec y = rng.normal_vec(2) * 0.3;
    y(1) += -1.0 + 0.1 * k;
    if (!dropped) in.observation = efeplan::ObsVec(y);
    efeplan::AgentStepResult out;
    efeplan::AgentState next;
    ASSERT_TRUE(efeplan::agent_step(c, state, in, out, next).ok()) << "step " << k;
    if (dropped) {
      m = A * m + B * u;
      S = A * S * A.transpose() + Q;
      EXPECT_FALSE(out.corrected);
    } else {
      const auto ref = efeplan_test::ref_kalman(A, B, Q, H, R, m, S, u, y);
      m = ref.m;
      S = ref.S;
      EXPECT_TRUE(out.corrected);
      EXPECT_NEAR(out.correction.neg_log_evidence, ref.neg_log_evidence, 1e-10);
    }
    EXPECT_EQ(next.index, k);
    for (int i = 0; i < 4; ++i) {
      EXPECT_NEAR(next.belief.mean(i), m(i), 1e-10) << "step " << k;
      for (int j = 0; j < 4; ++j) EXPECT_NEAR(next.belief.cov(i, j), S(i, j), 1e-10);
    }
    // The next control is the new plan's first row, inside the bounds.
    EXPECT_EQ(next.control, efeplan::ControlVec(next.plan.row(0).transpose()));
    EXPECT_LE(next.control.cwiseAbs().maxCoeff(), 1.0 + 1e-12);
    state = next;
  }
}

TEST(Agent, PredictOnlyStepIsTheKalmanPrediction) {
  const efeplan::AgentConfig c = linear_agent();
  efeplan::AgentState state;
  state.index = 4;
  state.belief.mean = efeplan::StateVec::Zero(4);
  state.belief.mean << 0.3, -0.2, 0.1, 0.4;
  state.belief.cov = efeplan::StateMat::Identity(4, 4) * 0.2;
  state.belief.cov(0, 2) = state.belief.cov(2, 0) = 0.05;
  state.control = efeplan::ControlVec::Zero(2);
  state.control << 0.5, -0.25;
  efeplan::AgentStepInput in;  // no control, no observation
  efeplan::AgentStepResult out;
  efeplan::AgentState next;
  ASSERT_TRUE(efeplan::agent_step(c, state, in, out, next).ok());
  const Mat A = dense(c.model.dynamics.A);
  const Vec m = A * Vec(state.belief.mean) + Mat(c.model.dynamics.B) * Vec(state.control);
  const Mat S = A * dense(state.belief.cov) * A.transpose() + dense(c.model.dynamics.Q);
  EXPECT_EQ(next.index, 5);
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(next.belief.mean(i), m(i), 1e-14);
    for (int j = 0; j < 4; ++j) EXPECT_NEAR(next.belief.cov(i, j), S(i, j), 1e-14);
  }
  // No previous plan: the first plan is cold.
  EXPECT_EQ(out.strategy, efeplan::WarmStrategy::kCold);
}

TEST(Agent, WrongDimensionsAndNonFiniteInputsFailWithTheirField) {
  const efeplan::AgentConfig c = linear_agent();
  efeplan::AgentState state;
  state.belief.mean = efeplan::StateVec::Zero(4);
  state.belief.cov = efeplan::StateMat::Identity(4, 4);
  state.control = efeplan::ControlVec::Zero(2);
  efeplan::AgentStepResult out;
  efeplan::AgentState next;
  efeplan::AgentStepInput in;
  in.control = efeplan::ControlVec::Zero(3);
  efeplan::Status st = efeplan::agent_step(c, state, in, out, next);
  EXPECT_FALSE(st.ok());
  EXPECT_EQ(st.field, "control");
  in.control.reset();
  in.observation = efeplan::ObsVec::Constant(2, std::numeric_limits<double>::quiet_NaN());
  st = efeplan::agent_step(c, state, in, out, next);
  EXPECT_FALSE(st.ok());
  EXPECT_EQ(st.field, "observation");
}

// A budget too short for any evaluation still answers a control: the
// previous plan shifted by one step, as it stands, with its EFE, and the
// status says time_limit.
TEST(Agent, ATimeBudgetTooShortAnswersTheShiftedPlan) {
  const efeplan::AgentConfig c = linear_agent();
  efeplan::Gaussian b0;
  b0.mean = efeplan::StateVec::Zero(4);
  b0.mean(1) = -1.0;
  b0.cov = efeplan::StateMat::Identity(4, 4) * 0.5;
  efeplan::AgentState state;
  efeplan::PlanResult first;
  ASSERT_TRUE(efeplan::agent_start(c, b0, state, first).ok());
  efeplan::AgentStepInput in;
  in.observation = efeplan::ObsVec::Zero(2);
  in.budget_ms = 1e-9;
  efeplan::AgentStepResult out;
  efeplan::AgentState next;
  ASSERT_TRUE(efeplan::agent_step(c, state, in, out, next).ok());
  EXPECT_EQ(out.plan.solver_status, efeplan::SolverStatus::kTimeLimit);
  const Eigen::MatrixXd shifted = efeplan::shift_plan(state.plan);
  EXPECT_EQ(Mat(next.plan), shifted);
  EXPECT_EQ(next.control, efeplan::ControlVec(shifted.row(0).transpose()));
  // Its EFE is that of the shifted plan from the new belief.
  efeplan::EfeEvaluator ev(c.model, next.belief, c.goal, c.objective, c.plan.horizon);
  std::vector<double> u;
  for (int t = 0; t < shifted.rows(); ++t) {
    for (int j = 0; j < shifted.cols(); ++j) u.push_back(shifted(t, j));
  }
  double total = 0;
  ASSERT_TRUE(ev.evaluate(u.data(), nullptr, total).ok());
  EXPECT_DOUBLE_EQ(out.plan.efe.total, total);
}

// The paper's set-up (kouw2024: EFE2, T = 5, range-bearing station, the
// solver from zeros each step as published): along a closed loop, the warm
// plan of every step is no worse than the cold plan (the same single local
// solve from zeros) on the same belief, to the solvers' tolerance (both stop
// on ftol_rel 1e-8 short of the first-order test at some steps), and it
// needs fewer evaluations in total.
TEST(Agent, WarmPlanIsNoWorseThanColdOnThePaperSetUp) {
  const efeplan::Scenario sc = efeplan::presets::kouw2024();
  const efeplan::AgentConfig c = paper_agent(sc);
  efeplan::AgentState state;
  efeplan::PlanResult first;
  ASSERT_TRUE(efeplan::agent_start(c, sc.initial_belief, state, first).ok());
  efeplan::Rng rng(11);
  efeplan::StateVec x = sc.initial_state;
  const Eigen::LLT<efeplan::StateMat> lq(sc.model.dynamics.Q);
  long warm_evals = 0, cold_evals = 0;
  int strictly_better = 0;
  for (int k = 1; k <= sc.steps; ++k) {
    efeplan::StateVec e(4);
    for (int i = 0; i < 4; ++i) e(i) = rng.normal();
    x = sc.model.dynamics.A * x + sc.model.dynamics.B * state.control + efeplan::StateVec(lq.matrixL() * e);
    efeplan::ObsVec y;
    ASSERT_TRUE(sc.model.sensor.value(x, y).ok());
    for (int i = 0; i < 2; ++i) y(i) += 1e-3 * rng.normal();
    efeplan::AgentStepInput in;
    in.observation = y;
    efeplan::AgentStepResult out;
    efeplan::AgentState next;
    ASSERT_TRUE(efeplan::agent_step(c, state, in, out, next).ok()) << "step " << k;
    EXPECT_EQ(out.strategy == efeplan::WarmStrategy::kCold, false);
    efeplan::PlanResult cold;
    ASSERT_TRUE(efeplan::plan(c.model, next.belief, c.goal, c.objective, c.plan, cold).ok());
    const double tol = 1e-6 * std::max(1.0, std::abs(cold.efe.total));
    EXPECT_LE(out.plan.efe.total, cold.efe.total + tol) << "step " << k;
    if (out.plan.efe.total < cold.efe.total - tol) ++strictly_better;
    warm_evals += out.plan.evaluations;
    cold_evals += cold.evaluations;
    state = next;
  }
  EXPECT_LT(warm_evals, cold_evals);
  std::printf("warm evaluations %ld, cold %ld, warm strictly better at %d of %d steps\n",
              warm_evals, cold_evals, strictly_better, sc.steps);
}

// A step of a long closed loop on the paper's set-up (step 1,495 of 4,000
// from bench/agents/load.cpp's robot, hovering near its goal): the plan
// shifted from the previous step runs through the unwrapped bearing's jump
// at +-pi (the negative x axis), where L-BFGS's line search creeps along the
// jump. Uncapped, that single solve spends hundreds of evaluations and ends
// stalled far above the best plan; the warm step cuts it at its cap, solves
// again from zeros and keeps that plan, which the default multi-start
// strategy (an independent search) confirms is the best one found.
TEST(Agent, AWarmSolveTrappedAgainstTheBearingJumpIsCutAndTheSolveFromZerosWins) {
  efeplan::AgentConfig c = paper_agent(efeplan::presets::kouw2024());
  c.plan.solver.time_limit_ms = 0;
  ASSERT_EQ(c.plan.solver.strategy, efeplan::Strategy::kSingle);
  ASSERT_FALSE(c.objective.wrap_angles);
  const RecordedStep rec = recorded_step(
      {0.3513756840607233, 1.464208205111129, -0.4962007185235654, -0.8013605956971261},
      {3.4323168218388723e-06, -7.943760631041896e-07, 8.62072533026628e-06,
       -1.9999737639983826e-06, -7.943760631041896e-07, 1.357527868089489e-06,
       -1.9939674647529733e-06, 3.4229722394694577e-06, 8.62072533026628e-06,
       -1.9939674647529733e-06, 0.001486146836816809, -6.279991591500567e-06,
       -1.9999737639983826e-06, 3.4229722394694577e-06, -6.279991591500567e-06,
       0.0014658970212136592},
      {-1.0, -1.0, -1.0, -0.8555483238107557, -0.8534721295347522, 1.0, 1.0, -0.12740185698958204,
       0.0, 0.0});
  const efeplan::Gaussian& b = rec.belief;
  const Eigen::MatrixXd& previous = rec.previous;
  const int cap = efeplan::warm_run_cap(10);
  ASSERT_EQ(cap, 60);

  // The uncapped single solve from the shifted plan.
  efeplan::PlanOptions single = c.plan;
  single.initial_controls = efeplan::shift_plan(previous);
  efeplan::PlanResult trapped;
  ASSERT_TRUE(efeplan::plan(c.model, b, c.goal, c.objective, single, trapped).ok());
  EXPECT_GT(trapped.evaluations, 5 * cap);
  EXPECT_FALSE(trapped.converged());

  efeplan::WarmStrategy strategy{};
  const efeplan::PlanResult warm = warm_plan(c, rec, strategy);
  ASSERT_FALSE(::testing::Test::HasFailure());
  EXPECT_EQ(strategy, efeplan::WarmStrategy::kWarmZeros);
  EXPECT_LE(warm.evaluations, 2 * cap);
  EXPECT_EQ(warm.starts, 2);
  EXPECT_LT(warm.efe.total, trapped.efe.total - 30.0);
  // The plan is the solve from zeros with the cap.
  efeplan::PlanOptions zeros = c.plan;
  zeros.solver.max_evaluations = cap;
  efeplan::PlanResult from_zeros;
  ASSERT_TRUE(efeplan::plan(c.model, b, c.goal, c.objective, zeros, from_zeros).ok());
  EXPECT_EQ(Mat(warm.controls), Mat(from_zeros.controls));
  // The multi-start strategy from the shifted plan finds nothing lower.
  efeplan::PlanOptions multi = single;
  multi.solver.strategy = efeplan::Strategy::kAuto;
  efeplan::PlanResult best;
  ASSERT_TRUE(efeplan::plan(c.model, b, c.goal, c.objective, multi, best).ok());
  EXPECT_LE(warm.efe.total, best.efe.total + 1e-6 * std::abs(best.efe.total));
  std::printf("uncapped warm solve: %d evaluations, EFE %.6f; warm step: %d evaluations, EFE "
              "%.6f (%s); multi-start: %d evaluations, EFE %.6f\n",
              trapped.evaluations, trapped.efe.total, warm.evaluations, warm.efe.total,
              efeplan::solver_status_name(warm.solver_status), best.evaluations, best.efe.total);
}

// Another recorded step of that loop (631): the warm solve is cut at its cap
// while still creeping, the solve from zeros settles, higher. The warm plan
// is kept, and the report says why it is not a first-order point.
TEST(Agent, ACappedWarmPlanThatStaysLowerIsKeptAndTheReportSaysWhy) {
  efeplan::AgentConfig c = paper_agent(efeplan::presets::kouw2024());
  c.plan.solver.time_limit_ms = 0;
  const RecordedStep rec = recorded_step(
      {0.2522641570373744, 1.0270851040293438, -0.9540763102098421, -1.0286368367704275},
      {2.4697753478601836e-06, -3.586300166706195e-07, 6.215988310322031e-06,
       -8.996879585703659e-07, -3.586300166706195e-07, 1.231244058725539e-06,
       -9.006091708506423e-07, 3.102479149520446e-06, 6.215988310322031e-06, -9.006091708506423e-07,
       0.0014762610495803775, -4.15507697922306e-06, -8.996879585703659e-07, 3.102479149520446e-06,
       -4.15507697922306e-06, 0.0014670076958337728},
      {-1.0, -1.0, 0.8142786958895625, 0.2214646491421349, 0.3813216330070211, -0.32238829564913485,
       -0.001238209375544207, -0.049177417642701116, 0.0, 0.0});
  const efeplan::Gaussian& b = rec.belief;
  const Eigen::MatrixXd& previous = rec.previous;
  const int cap = efeplan::warm_run_cap(10);
  // The two solves on their own: from the shifted plan, cut at the cap; from
  // zeros, settled above it.
  efeplan::PlanOptions shifted = c.plan;
  shifted.initial_controls = efeplan::shift_plan(previous);
  shifted.solver.max_evaluations = cap;
  efeplan::PlanResult cut;
  ASSERT_TRUE(efeplan::plan(c.model, b, c.goal, c.objective, shifted, cut).ok());
  ASSERT_EQ(cut.solver_status, efeplan::SolverStatus::kMaxEvaluations);
  efeplan::PlanOptions zeros = c.plan;
  zeros.solver.max_evaluations = cap;
  efeplan::PlanResult from_zeros;
  ASSERT_TRUE(efeplan::plan(c.model, b, c.goal, c.objective, zeros, from_zeros).ok());
  ASSERT_LT(from_zeros.evaluations, cap);
  ASSERT_GT(from_zeros.efe.total, cut.efe.total);

  efeplan::WarmStrategy strategy{};
  const efeplan::PlanResult warm = warm_plan(c, rec, strategy);
  ASSERT_FALSE(::testing::Test::HasFailure());
  EXPECT_EQ(strategy, efeplan::WarmStrategy::kWarmZeros);
  EXPECT_EQ(Mat(warm.controls), Mat(cut.controls));
  EXPECT_EQ(warm.efe.total, cut.efe.total);
  EXPECT_EQ(warm.evaluations, cut.evaluations + from_zeros.evaluations);
  EXPECT_EQ(warm.solver_status, efeplan::SolverStatus::kStalled);
  EXPECT_FALSE(warm.converged());
  EXPECT_NE(warm.solver_message.find("cut at its cap of 60 evaluations"), std::string::npos)
      << warm.solver_message;
  EXPECT_NE(warm.solver_message.find("settled at a higher EFE"), std::string::npos);
  std::printf("capped warm plan EFE %.6f (%d evaluations), from zeros %.6f (%d)\n",
              cut.efe.total, cut.evaluations, from_zeros.efe.total, from_zeros.evaluations);
}

// The caller's evaluation budget below the cap is the caller's: a warm solve
// that spends it answers max_evaluations, with no second solve.
TEST(Agent, AWarmStepWithinTheCallersEvaluationBudgetSaysMaxEvaluations) {
  efeplan::AgentConfig c = linear_agent();
  c.plan.solver.strategy = efeplan::Strategy::kSingle;
  c.plan.solver.max_evaluations = 3;
  efeplan::Gaussian b0;
  b0.mean = efeplan::StateVec::Zero(4);
  b0.mean(1) = -1.0;
  b0.cov = efeplan::StateMat::Identity(4, 4) * 0.5;
  Eigen::MatrixXd previous = Eigen::MatrixXd::Constant(5, 2, 0.3);
  efeplan::PlanResult out;
  efeplan::WarmStrategy strategy = efeplan::WarmStrategy::kCold;
  ASSERT_TRUE(efeplan::plan_warm(c.model, b0, c.goal, c.objective, c.plan, previous,
                                 std::nullopt, out, strategy)
                  .ok());
  EXPECT_EQ(strategy, efeplan::WarmStrategy::kWarm);
  EXPECT_EQ(out.solver_status, efeplan::SolverStatus::kMaxEvaluations);
  EXPECT_EQ(out.evaluations, 3);
  EXPECT_EQ(out.starts, 1);
}

}  // namespace
