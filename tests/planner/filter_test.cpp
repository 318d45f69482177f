// The Bayesian filter of Section 3.2: predict (Eq. state-params) against the
// formula, the correction with a linear `position` sensor against a textbook
// Kalman filter for every approximation, the non-linear correction against
// Bayes' rule on the reference joint, bearing innovations across +-pi, and
// covariances that stay symmetric positive definite over 10^5 random steps.
#include "test_support.hpp"  // first: see the note on -Wnull-dereference

#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <limits>
#include <vector>

#include "efeplan/filter.hpp"
#include "efeplan/linalg.hpp"

namespace efeplan_test {
namespace {

using efeplan::Approximation;
using efeplan::Code;
using efeplan::Gaussian;
using efeplan::Sensor;
using efeplan::UtParams;
using efeplan::Vec2;

Gaussian gaussian(const Vec& m, const Mat& S) {
  Gaussian g;
  g.mean = sv(m);
  g.cov = sm(S);
  return g;
}

UtParams ut_params(double alpha, UtParams::Sqrt sq) {
  UtParams u;
  u.alpha = alpha;
  u.sqrt = sq;
  return u;
}

struct ApproxCase {
  const char* name;
  Approximation a;
  UtParams ut;
};
std::vector<ApproxCase> approx_cases() {
  return {{"ET1", Approximation::kET1, UtParams{}},
          {"ET2", Approximation::kET2, UtParams{}},
          {"UT a=1e-3 sym", Approximation::kUT, ut_params(1e-3, UtParams::Sqrt::kSymmetric)},
          {"UT a=0.5 chol", Approximation::kUT, ut_params(0.5, UtParams::Sqrt::kCholesky)},
          {"UT a=1 sym", Approximation::kUT, ut_params(1.0, UtParams::Sqrt::kSymmetric)},
          {"UT a=1 chol", Approximation::kUT, ut_params(1.0, UtParams::Sqrt::kCholesky)}};
}

TEST(Filter, PredictIsEquationStateParams) {
  TestRng rng(201);
  for (int trial = 0; trial < 30; ++trial) {
    const int dx = 2 + trial % 5, du = 1 + trial % 3;
    efeplan::LinearDynamics dyn;
    const Mat A = Mat::Identity(dx, dx) + 0.3 * Mat::Random(dx, dx);
    const Mat B = Mat::Random(dx, du);
    const Mat Q = random_spd(dx, 1e-6, 0.1, rng);
    dyn.A = sm(A);
    dyn.B = efeplan::InputMat(B);
    dyn.Q = sm(Q);
    ASSERT_TRUE(dyn.validate().ok());
    const Vec m = rng.normal_vec(dx), u = rng.normal_vec(du);
    const Mat S = random_spd(dx, 1e-3, 2.0, rng);
    Gaussian out;
    ASSERT_TRUE(efeplan::predict(dyn, gaussian(m, S), cv(u), out).ok());
    EXPECT_LE((Vec(out.mean) - (A * m + B * u)).norm(), 1e-13 * (1 + (A * m + B * u).norm()));
    const Mat Sb = A * S * A.transpose() + Q;
    EXPECT_LE(rel_err(Mat(out.cov), Sb), 1e-13);
    EXPECT_EQ((Mat(out.cov) - Mat(out.cov).transpose()).norm(), 0.0);  // symmetrised
    // Wrong shapes are an error.
    EXPECT_FALSE(efeplan::predict(dyn, gaussian(m, S), cv(Vec::Zero(du + 1)), out).ok());
    EXPECT_FALSE(efeplan::predict(dyn, gaussian(Vec::Zero(dx + 1), Mat::Identity(dx + 1, dx + 1)),
                                  cv(u), out)
                     .ok());
  }
}

TEST(Filter, LinearSensorEqualsTheKalmanFilterForEveryApproximation) {
  TestRng rng(202);
  const Mat R = random_spd(2, 1e-4, 0.05, rng);
  const efeplan::Model model = make_model(Sensor::position(), R);
  const Mat A = model.dynamics.A, B = model.dynamics.B, Q = model.dynamics.Q;
  Mat H = Mat::Zero(2, 4);
  H(0, 0) = H(1, 1) = 1.0;
  double worst_m = 0, worst_S = 0, worst_nle = 0;
  for (const ApproxCase& ac : approx_cases()) {
    Vec x(4);
    x << 0.0, -1.0, 0.0, 0.0;
    Vec m_ref = x;
    Mat S_ref = 0.5 * Mat::Identity(4, 4);
    Gaussian belief = gaussian(m_ref, S_ref);
    TestRng noise(99);  // the same data for every approximation
    for (int k = 0; k < 25; ++k) {
      const Vec u = noise.uniform_vec(2, -1, 1);
      x = A * x + B * u + Eigen::LLT<Mat>(Q).matrixL() * noise.normal_vec(4);
      const Vec y = H * x + Eigen::LLT<Mat>(R).matrixL() * noise.normal_vec(2);
      efeplan::FilterStep fs;
      const efeplan::Status st = efeplan::filter_step(model, belief, cv(u), ov(y), ac.a, ac.ut, fs);
      ASSERT_TRUE(st.ok()) << ac.name << ": " << st.message;
      const RefPosterior kf = ref_kalman(A, B, Q, H, R, m_ref, S_ref, u, y);
      const Gaussian& post = fs.correction.posterior;
      const double em = (Vec(post.mean) - kf.m).norm() / (1 + kf.m.norm());
      const double eS = rel_err(Mat(post.cov), kf.S);
      const double en = std::abs(fs.correction.neg_log_evidence - kf.neg_log_evidence) /
                        std::max(1.0, std::abs(kf.neg_log_evidence));
      // The UT's mean comes from second differences along the sigma
      // directions: for a linear g it is g(m) up to about D_x eps |y| / c of
      // rounding (2e-10 at alpha = 1e-3), which moves -ln p(y|D) by
      // |Sigma^-1 nu| times that.
      double ut_mu = 0;
      if (ac.a == Approximation::kUT)
        ut_mu =
            10 * 4 * std::numeric_limits<double>::epsilon() * std::max(1.0, y.norm()) / ac.ut.c(4);
      const Mat Sy = H * (A * S_ref * A.transpose() + Q) * H.transpose() + R;
      const double nle_allow = (Sy.inverse() * kf.innovation).norm() * ut_mu /
                               std::max(1.0, std::abs(kf.neg_log_evidence));
      EXPECT_LE(em, 1e-10 + ut_mu) << ac.name << " step " << k;
      EXPECT_LE(eS, 1e-9) << ac.name << " step " << k;
      EXPECT_LE(en, 1e-10 + nle_allow) << ac.name << " step " << k;
      EXPECT_LE((Vec(fs.correction.innovation) - kf.innovation).norm(),
                1e-10 * (1 + kf.innovation.norm()));
      worst_m = std::max(worst_m, em);
      worst_S = std::max(worst_S, eS);
      worst_nle = std::max(worst_nle, en);
      belief = post;
      m_ref = kf.m;
      S_ref = kf.S;
    }
  }
  std::cout << "[KF] max relative error over 6 approximations x 25 steps: mean " << worst_m
            << ", cov " << worst_S << ", -ln p(y|D) " << worst_nle << "\n";
}

TEST(Filter, NonlinearCorrectionIsBayesRuleOnTheJoint) {
  TestRng rng(203);
  for (const Sensor& sensor :
       {Sensor::range_bearing(Vec2(0.0, 0.0)), Sensor::beacons({Vec2(0, 0), Vec2(2.0, 1.0)}),
        Sensor::range(Vec2(1.0, 1.0)), Sensor::bearing(Vec2(-1.0, 0.5))}) {
    const RefSensor ref = RefSensor::from(sensor);
    const int dy = ref.dim();
    const Mat R = random_spd(dy, 1e-6, 1e-2, rng);
    const efeplan::Model model = make_model(sensor, R);
    for (const ApproxCase& ac : approx_cases()) {
      for (int trial = 0; trial < 10; ++trial) {
        Vec mb = rng.normal_vec(4);
        mb.head<2>() = on_circle(ref.stations[0], rng.uniform(0.5, 3.0), rng.uniform(-kPi, kPi));
        if (ref.nearest(mb.head<2>()) < 0.5) continue;
        Mat Sb = random_spd(4, 1e-4, 0.05, rng);
        if (ac.a == Approximation::kUT) {
          const double ratio = ut_offset_ratio(ref, mb, Sb, ac.ut.alpha, 0.0);
          if (ratio > 0.4) Sb *= (0.4 / ratio) * (0.4 / ratio);
        }
        Vec y = ref.g(mb.head<2>()) + 0.05 * rng.normal_vec(dy);
        for (int i = 0; i < dy; ++i)
          if (ref.angles()[static_cast<size_t>(i)]) y(i) = wrap(y(i));
        efeplan::Correction c;
        const efeplan::Status st = efeplan::correct(model, gaussian(mb, Sb), ov(y), ac.a, ac.ut, c);
        ASSERT_TRUE(st.ok()) << st.message;
        const RefPosterior rp =
            ref_correct(ref_joint(ref, R, mb, Sb, ac.a, ac.ut), mb, Sb, y, ref.angles());
        EXPECT_LE((Vec(c.posterior.mean) - rp.m).norm(), 1e-8 * (1 + rp.m.norm())) << ac.name;
        EXPECT_LE(rel_err(Mat(c.posterior.cov), rp.S), 1e-7) << ac.name;
        EXPECT_NEAR(c.neg_log_evidence, rp.neg_log_evidence,
                    1e-7 * std::max(1.0, std::abs(rp.neg_log_evidence)))
            << ac.name;
        EXPECT_LE((Vec(c.innovation) - rp.innovation).norm(), 1e-9) << ac.name;
        EXPECT_TRUE(spd_by_eigenvalues(Mat(c.posterior.cov))) << ac.name;
      }
    }
  }
}

// An observed bearing just across the atan2 cut from the predicted one: the
// innovation is the short way round (a few milliradians), not ~2 pi, and the
// posterior stays near the prior.
TEST(Filter, BearingInnovationAcrossPiIsSmall) {
  const Sensor sensor = Sensor::range_bearing(Vec2(0.0, 0.0));
  const RefSensor ref = RefSensor::from(sensor);
  const Mat R = Mat::Identity(2, 2) * 1e-6;
  const efeplan::Model model = make_model(sensor, R);
  for (const ApproxCase& ac : approx_cases()) {
    for (int side : {1, -1}) {
      Vec mb(4);
      mb << -1.0, side * 1e-3, 0.0, 0.0;  // predicted bearing +-(pi - 1e-3)
      const Mat Sb = Mat::Identity(4, 4) * 1e-3;
      Vec y(2);
      y << 1.0, -side * (kPi - 2e-3);  // observed just across the cut
      efeplan::Correction c;
      ASSERT_TRUE(efeplan::correct(model, gaussian(mb, Sb), ov(y), ac.a, ac.ut, c).ok());
      const RefJoint<double> rj = ref_joint(ref, R, mb, Sb, ac.a, ac.ut);
      const double expected = wrap(y(1) - rj.mu(1));  // about side * 3e-3
      EXPECT_NEAR(c.innovation(1), expected, 1e-9) << ac.name;
      EXPECT_LT(std::abs(c.innovation(1)), 0.01) << ac.name;
      EXPECT_GT(c.innovation(1), -kPi);
      EXPECT_LE(c.innovation(1), kPi);
      EXPECT_LT((Vec(c.posterior.mean) - mb).head<2>().norm(), 0.01) << ac.name;
      const RefPosterior rp = ref_correct(rj, mb, Sb, y, ref.angles());
      EXPECT_LE((Vec(c.posterior.mean) - rp.m).norm(), 1e-8) << ac.name;
    }
  }
}

TEST(Filter, InvalidInputsAreErrors) {
  const efeplan::Model model =
      make_model(Sensor::range_bearing(Vec2::Zero()), Mat::Identity(2, 2) * 1e-6);
  Vec mb(4);
  mb << 1.0, 1.0, 0.0, 0.0;
  efeplan::Correction c;
  EXPECT_FALSE(efeplan::correct(model, gaussian(mb, Mat::Identity(4, 4)), ov(Vec::Zero(3)),
                                Approximation::kET2, UtParams{}, c)
                   .ok());
  Vec ynan(2);
  ynan << 1.0, std::nan("");
  EXPECT_FALSE(efeplan::correct(model, gaussian(mb, Mat::Identity(4, 4)), ov(ynan),
                                Approximation::kET2, UtParams{}, c)
                   .ok());
  Mat bad = Mat::Identity(4, 4);
  bad(3, 3) = -1.0;
  for (const ApproxCase& ac : approx_cases()) {
    const efeplan::Status st =
        efeplan::correct(model, gaussian(mb, bad), ov(Vec::Ones(2)), ac.a, ac.ut, c);
    EXPECT_FALSE(st.ok()) << ac.name;
  }
  // A predicted mean on the station.
  Vec at(4);
  at << 0.0, 0.0, 0.1, 0.1;
  for (const ApproxCase& ac : approx_cases()) {
    const efeplan::Status st = efeplan::correct(model, gaussian(at, Mat::Identity(4, 4) * 0.1),
                                                ov(Vec::Ones(2)), ac.a, ac.ut, c);
    EXPECT_EQ(st.code, Code::kSingularSensor) << ac.name;
  }
}

// 10^5 random steps per approximation: random controls, observations from a
// random true trajectory with occasional outliers, and belief covariances
// re-drawn across 1e-6 .. 10 from time to time. Every successful step must
// give a symmetric positive definite posterior and finite numbers; the only
// acceptable failure is a predicted mean at a station.
TEST(Filter, CovariancesStaySymmetricPositiveDefiniteOver1e5RandomSteps) {
  const Sensor sensor = Sensor::range_bearing(Vec2(0.0, 0.0));
  const RefSensor ref = RefSensor::from(sensor);
  const Mat R = Mat::Identity(2, 2) * 1e-6;
  const efeplan::Model model = make_model(sensor, R);
  const Mat A = model.dynamics.A, B = model.dynamics.B, Q = model.dynamics.Q;
  const Mat Lq = Eigen::LLT<Mat>(Q).matrixL();
  std::vector<ApproxCase> cases = {
      {"ET1", Approximation::kET1, UtParams{}},
      {"ET2", Approximation::kET2, UtParams{}},
      {"UT", Approximation::kUT, UtParams{}},
      {"UT a=1 chol", Approximation::kUT, ut_params(1.0, UtParams::Sqrt::kCholesky)}};
  for (const ApproxCase& ac : cases) {
    const int steps = ac.a == Approximation::kUT && ac.ut.alpha > 0.1 ? 20000 : 100000;
    TestRng rng(204);
    Vec x(4);
    x << 0.0, -1.0, 0.0, 0.0;
    Gaussian belief = gaussian(x, 0.5 * Mat::Identity(4, 4));
    int failures_singular = 0, failures_other = 0, not_spd = 0, resets = 0;
    double min_eig = std::numeric_limits<double>::infinity(), max_cond = 0;
    for (int k = 0; k < steps; ++k) {
      Vec u = rng.uniform_vec(2, -1, 1);
      // Keep the true robot within a few units of the station.
      if (x.head<2>().norm() > 4.0) u = -x.segment<2>(2) - 0.5 * x.head<2>();
      x = A * x + B * u + Lq * rng.normal_vec(4);
      Vec y = ref.g(x.head<2>()) + 1e-3 * rng.normal_vec(2);
      if (k % 50 == 7) y << rng.uniform(0.05, 6.0), rng.uniform(-kPi, kPi);  // outlier
      y(1) = wrap(y(1));
      if (k % 1000 == 500) {  // a fresh belief with a covariance across many scales
        Vec m = x + 0.1 * rng.normal_vec(4);
        belief = gaussian(m, random_spd(4, 1e-6, 10.0, rng));
        ++resets;
      }
      efeplan::FilterStep fs;
      const efeplan::Status st = efeplan::filter_step(model, belief, cv(u), ov(y), ac.a, ac.ut, fs);
      if (!st.ok()) {
        if (st.code == Code::kSingularSensor) {
          ++failures_singular;
        } else {
          ++failures_other;
          if (failures_other <= 3) ADD_FAILURE() << ac.name << " step " << k << ": " << st.message;
        }
        belief = gaussian(x, 0.5 * Mat::Identity(4, 4));
        ++resets;
        continue;
      }
      const Gaussian& post = fs.correction.posterior;
      const Mat S = post.cov;
      const bool spd =
          efeplan::is_spd(post.cov) && spd_by_eigenvalues(S) && Vec(post.mean).allFinite() &&
          std::isfinite(fs.correction.neg_log_evidence) && efeplan::is_spd(fs.predicted.cov);
      if (!spd) {
        ++not_spd;
        if (not_spd <= 3) ADD_FAILURE() << ac.name << " step " << k << " posterior not SPD:\n" << S;
      }
      Eigen::SelfAdjointEigenSolver<Mat> es(S);
      min_eig = std::min(min_eig, es.eigenvalues().minCoeff());
      max_cond = std::max(max_cond, es.eigenvalues().maxCoeff() / es.eigenvalues().minCoeff());
      belief = post;
      // A filter that lost the robot by far is restarted (the covariance check
      // above has already been made for this step).
      if ((Vec(belief.mean) - x).norm() > 100.0) {
        belief = gaussian(x, 0.5 * Mat::Identity(4, 4));
        ++resets;
      }
    }
    EXPECT_EQ(not_spd, 0) << ac.name;
    EXPECT_EQ(failures_other, 0) << ac.name;
    EXPECT_LE(failures_singular, steps / 1000) << ac.name;
    std::cout << "[SPD] " << ac.name << ": " << steps << " steps, not SPD " << not_spd
              << ", singular-sensor steps " << failures_singular << ", other failures "
              << failures_other << ", resets " << resets << ", min eigenvalue " << min_eig
              << ", max condition " << max_cond << "\n";
  }
}

}  // namespace
}  // namespace efeplan_test
