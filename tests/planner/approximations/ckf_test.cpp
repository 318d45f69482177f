// CKF: 2 D_x points m +- sqrt(D_x) L_k with weights 1 / (2 D_x). Checked
// against the cubature sums written out here, against the UT with alpha = 1,
// beta = 0, kappa = 0 (the same rule: its central weight is zero), and for
// exactness on polynomials of degree 3.
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <random>

#include "../plugin_support.hpp"

using namespace efeplan;

namespace {
Approximation ckf() {
  Approximation a;
  EXPECT_TRUE(Approximation::find("CKF", a));
  return a;
}
}  // namespace

TEST(Cubature, IsTheCubatureSumAndTheUtWithAlphaOneBetaZero) {
  std::mt19937_64 g(3);
  std::uniform_real_distribution<double> u(-2, 2);
  for (const auto* t : sensor_types()) {
    const Model m = plugin_test::example_model(*t, 1e-3);
    const int n = m.state_dim();
    for (int trial = 0; trial < 5; ++trial) {
      StateVec x(n);
      for (int i = 0; i < n; ++i) x(i) = u(g);
      if (plugin_test::station_distance(m.sensor, x) < 0.8) continue;
      Eigen::MatrixXd A = Eigen::MatrixXd::Random(n, n);
      const StateMat S = StateMat(0.02 * A * A.transpose() + 0.01 * Eigen::MatrixXd::Identity(n, n));
      UtParams p;
      p.sqrt = UtParams::Sqrt::kCholesky;
      JointGaussian jc;
      const Status st = approximate(m.sensor, m.R, x, S, ckf(), p, jc);
      if (st.code == Code::kSingularSensor) continue;
      ASSERT_TRUE(st.ok()) << st.message;
      // The sums, directly (no angle output wraps this far from the station
      // for these covariances unless the sensor has bearings behind it: the
      // deviations are wrapped as the rule does).
      const Eigen::MatrixXd L = Eigen::MatrixXd(S).llt().matrixL();
      const int dy = m.obs_dim();
      ObsVec y0;
      ASSERT_TRUE(m.sensor.value(x, y0).ok());
      std::vector<Eigen::VectorXd> ys, xs;
      for (int k = 0; k < n; ++k) {
        for (double sg : {1.0, -1.0}) {
          const StateVec xi = x + sg * std::sqrt(double(n)) * StateVec(L.col(k));
          ObsVec yi;
          ASSERT_TRUE(m.sensor.value(xi, yi).ok());
          ObsVec dv = yi - y0;
          wrap_angle_outputs(m.sensor, dv);
          ys.push_back(dv);
          xs.push_back(xi - x);
        }
      }
      Eigen::VectorXd mu = Eigen::VectorXd::Zero(dy);
      for (const auto& y : ys) mu += y / (2.0 * n);
      Eigen::MatrixXd Sig = Eigen::MatrixXd(m.R), Gam = Eigen::MatrixXd::Zero(n, dy);
      for (size_t i = 0; i < ys.size(); ++i) {
        Sig += (ys[i] - mu) * (ys[i] - mu).transpose() / (2.0 * n);
        Gam += xs[i] * (ys[i] - mu).transpose() / (2.0 * n);
      }
      ObsVec mean = y0 + ObsVec(mu);
      wrap_angle_outputs(m.sensor, mean);
      ObsVec dm = jc.mu - mean;
      wrap_angle_outputs(m.sensor, dm);
      EXPECT_LT(dm.cwiseAbs().maxCoeff(), 1e-12 * (1 + mean.norm())) << t->name;
      EXPECT_LT((Eigen::MatrixXd(jc.Sigma) - Sig).cwiseAbs().maxCoeff(), 1e-12 * (1 + Sig.norm())) << t->name;
      EXPECT_LT((Eigen::MatrixXd(jc.Gamma) - Gam).cwiseAbs().maxCoeff(), 1e-12 * (1 + Gam.norm())) << t->name;
      // The UT with alpha = 1, beta = 0, kappa = 0.
      UtParams ut;
      ut.alpha = 1.0;
      ut.beta = 0.0;
      ut.kappa = 0.0;
      ut.sqrt = UtParams::Sqrt::kCholesky;
      JointGaussian ju;
      ASSERT_TRUE(unscented(m.sensor, m.R, x, S, ut, ju).ok());
      EXPECT_LT((Eigen::MatrixXd(jc.Sigma) - Eigen::MatrixXd(ju.Sigma)).cwiseAbs().maxCoeff(), 1e-11 * (1 + Sig.norm()));
      EXPECT_LT((Eigen::MatrixXd(jc.C) - Eigen::MatrixXd(ju.C)).cwiseAbs().maxCoeff(), 1e-11 * (1 + Sig.norm()));
      EXPECT_LT((Eigen::MatrixXd(jc.Gamma) - Eigen::MatrixXd(ju.Gamma)).cwiseAbs().maxCoeff(), 1e-11 * (1 + Gam.norm()));
    }
  }
}

// Degree 3 is integrated exactly: on squared_range (degree 2) the mean is
// exact, |d|^2 + tr S_pp, and so is Cov[x, y] (degree 3); Var[y] needs
// degree 4 and is not.
TEST(Cubature, ExactToDegreeThree) {
  const Model m = plugin_test::example_model(*find_sensor_type("squared_range"), 1e-3);
  StateVec x = StateVec::Zero(4);
  x(0) = 1.2;
  x(1) = -0.7;
  StateMat S = StateMat::Identity(4, 4) * 0.1;
  S(0, 1) = S(1, 0) = 0.03;
  JointGaussian j, e2;
  ASSERT_TRUE(approximate(m.sensor, m.R, x, S, ckf(), UtParams{}, j).ok());
  ASSERT_TRUE(et2(m.sensor, m.R, x, S, e2).ok());  // exact on this sensor
  EXPECT_NEAR(j.mu(0), e2.mu(0), 1e-13);
  EXPECT_LT((Eigen::MatrixXd(j.Gamma) - Eigen::MatrixXd(e2.Gamma)).norm(), 1e-13);
  EXPECT_GT(std::abs(j.Sigma(0, 0) - e2.Sigma(0, 0)), 1e-4);
}
