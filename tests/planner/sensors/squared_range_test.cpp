// squared_range: y = |p - s|^2 is a polynomial of degree 2, so ET2 is exact:
// for p ~ N(m, S) (d = m - s), E[y] = |d|^2 + tr S and
// Var[y] = 4 d^T S d + 2 tr(S^2) (+ R), Cov[x, y] = 2 S[:, p] d.
// Checked against those closed forms, against Monte Carlo, and ET1's error.
#include <gtest/gtest.h>

#include <random>

#include "../plugin_support.hpp"
#include "efeplan/moments.hpp"

using namespace efeplan;

namespace {
Model squared_range_model(const Vec2& s, double r2) {
  ParamMap p;
  p["station"] = ParamValue{{s.x(), s.y()}, 1, 2};
  Model m;
  m.dynamics = double_integrator_2d(0.5, 0.1, 0.1);
  EXPECT_TRUE(Sensor::make("squared_range", p, {}, m.dynamics.layout, 4, &m.dynamics.A, m.sensor).ok());
  m.R = ObsMat::Identity(1, 1) * r2;
  return m;
}
}  // namespace

TEST(SquaredRange, Et2IsExactAndEt1IsNot) {
  const Vec2 s(0.3, -0.2);
  const Model m = squared_range_model(s, 1e-3);
  std::mt19937_64 g(7);
  std::uniform_real_distribution<double> u(-2, 2);
  for (int trial = 0; trial < 20; ++trial) {
    StateVec x(4);
    for (int i = 0; i < 4; ++i) x(i) = u(g);
    Eigen::Matrix4d A = Eigen::Matrix4d::Random();
    const StateMat S = StateMat(0.1 * A * A.transpose() + 0.01 * Eigen::Matrix4d::Identity());
    const Eigen::Vector2d d = x.head<2>() - s;
    const Eigen::Matrix2d Spp = S.topLeftCorner<2, 2>();
    const double mean = d.squaredNorm() + Spp.trace();
    const double var = 4 * d.dot(Spp * d) + 2 * (Spp * Spp).trace() + 1e-3;
    const Eigen::Vector4d cross = 2 * S.leftCols<2>() * d;
    JointGaussian j2, j1;
    ASSERT_TRUE(et2(m.sensor, m.R, x, S, j2).ok());
    ASSERT_TRUE(et1(m.sensor, m.R, x, S, j1).ok());
    EXPECT_NEAR(j2.mu(0), mean, 1e-12 * (1 + mean));
    EXPECT_NEAR(j2.Sigma(0, 0), var, 1e-12 * (1 + var));
    EXPECT_LT((Eigen::Vector4d(j2.Gamma.col(0)) - cross).norm(), 1e-12 * (1 + cross.norm()));
    EXPECT_NEAR(j1.mu(0), d.squaredNorm(), 1e-12 * (1 + mean));  // misses tr S
    EXPECT_GT(std::abs(j1.Sigma(0, 0) - var), 0.1 * 2 * (Spp * Spp).trace());
  }
}

TEST(SquaredRange, MonteCarloReferenceAgreesWithTheClosedForm) {
  const Vec2 s(0.0, 0.0);
  const Model m = squared_range_model(s, 1e-3);
  Gaussian b;
  b.mean = StateVec::Zero(4);
  b.mean(0) = 1.0;
  b.mean(1) = -0.5;
  b.cov = StateMat::Identity(4, 4) * 0.05;
  ReferenceMoments ref;
  ASSERT_TRUE(reference_moments(m.sensor, m.R, b, 400000, 3, ref).ok());
  JointGaussian j2;
  ASSERT_TRUE(et2(m.sensor, m.R, b.mean, b.cov, j2).ok());
  EXPECT_NEAR(ref.mean(0), j2.mu(0), 5 * ref.mean_se(0));
  EXPECT_NEAR(ref.cov(0, 0), j2.Sigma(0, 0), 5 * ref.cov_se(0, 0));
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(ref.cross_cov(i, 0), j2.Gamma(i, 0), 5 * ref.cross_cov_se(i, 0) + 1e-12);
  ApproximationError e;
  ASSERT_TRUE(approximation_error(m.sensor, j2, ref, e).ok());
  EXPECT_LT(e.kl, 1e-4);
}
