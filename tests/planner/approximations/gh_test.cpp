// GH: tensor-product Gauss-Hermite over the read components. Its 1-D rule
// against the moments of N(0, 1); exactness on squared_range from order 3
// (Var[y] is degree 4 in x); and convergence with the order towards a
// 10^6-sample Monte Carlo reference on the paper's range-bearing sensor.
#include <gtest/gtest.h>

#include <cmath>

#include "../plugin_support.hpp"
#include "efeplan/moments.hpp"

using namespace efeplan;

namespace {
Approximation gh() {
  Approximation a;
  EXPECT_TRUE(Approximation::find("GH", a));
  return a;
}
}  // namespace

TEST(GaussHermite, WeightsAndNodesIntegrateTheNormalMoments) {
  // Through the context: one read component... use squared_range's 2 reads
  // and check sum w = 1, sum w z = 0, sum w z z^T = I, sum w z^4 = 3.
  const Model m = plugin_test::example_model(*find_sensor_type("squared_range"));
  for (int order : {2, 3, 5, 8}) {
    UtParams p;
    p.order = order;
    CovarianceContext ctx;
    ASSERT_TRUE(make_covariance_context(m.sensor, StateMat::Identity(4, 4), gh(), p, ctx).ok());
    ASSERT_EQ(ctx.weight.size(), static_cast<size_t>(order * order));
    double w = 0, z1 = 0, z11 = 0, z12 = 0, z1111 = 0;
    for (size_t i = 0; i < ctx.weight.size(); ++i) {
      const double a = ctx.zeta[i](0), b = ctx.zeta[i](1), wi = ctx.weight[i];
      w += wi;
      z1 += wi * a;
      z11 += wi * a * a;
      z12 += wi * a * b;
      z1111 += wi * a * a * a * a;
    }
    EXPECT_NEAR(w, 1.0, 1e-14);
    EXPECT_NEAR(z1, 0.0, 1e-14);
    EXPECT_NEAR(z11, 1.0, 1e-13);
    EXPECT_NEAR(z12, 0.0, 1e-14);
    if (order >= 3) {
      EXPECT_NEAR(z1111, 3.0, 1e-12);
    }
  }
}

TEST(GaussHermite, ExactOnSquaredRangeFromOrderThree) {
  const Model m = plugin_test::example_model(*find_sensor_type("squared_range"), 1e-3);
  StateVec x = StateVec::Zero(4);
  x(0) = 0.8;
  x(1) = 1.1;
  StateMat S = StateMat::Identity(4, 4) * 0.2;
  S(0, 1) = S(1, 0) = -0.05;
  S(0, 2) = S(2, 0) = 0.04;
  JointGaussian e2;
  ASSERT_TRUE(et2(m.sensor, m.R, x, S, e2).ok());
  for (int order : {3, 4, 6}) {
    UtParams p;
    p.order = order;
    JointGaussian j;
    ASSERT_TRUE(approximate(m.sensor, m.R, x, S, gh(), p, j).ok());
    EXPECT_NEAR(j.mu(0), e2.mu(0), 1e-12);
    EXPECT_NEAR(j.Sigma(0, 0), e2.Sigma(0, 0), 1e-12);
    // The velocity rows of Gamma come from Gaussian conditioning.
    EXPECT_LT((Eigen::MatrixXd(j.Gamma) - Eigen::MatrixXd(e2.Gamma)).norm(), 1e-12);
    EXPECT_NEAR(j.C(0, 0), e2.C(0, 0), 1e-12);
  }
  UtParams p2;
  p2.order = 2;
  JointGaussian j2;
  ASSERT_TRUE(approximate(m.sensor, m.R, x, S, gh(), p2, j2).ok());
  EXPECT_GT(std::abs(j2.Sigma(0, 0) - e2.Sigma(0, 0)), 1e-3);  // degree 4 needs order 3
}

TEST(GaussHermite, ConvergesToTheMonteCarloReference) {
  const Model m = plugin_test::example_model(*find_sensor_type("range_bearing"), 1e-6);
  Gaussian b;
  b.mean = StateVec::Zero(4);
  b.mean(0) = 0.3;
  b.mean(1) = -0.9;
  b.cov = StateMat::Identity(4, 4) * 0.05;
  ReferenceMoments ref;
  ASSERT_TRUE(reference_moments(m.sensor, m.R, b, 1000000, 9, ref).ok());
  double kl_prev = 1e300;
  for (int order : {3, 7, 15}) {
    UtParams p;
    p.order = order;
    JointGaussian j;
    ASSERT_TRUE(approximate(m.sensor, m.R, b.mean, b.cov, gh(), p, j).ok());
    ApproximationError e;
    ASSERT_TRUE(approximation_error(m.sensor, j, ref, e).ok());
    std::cout << "[GH order " << order << "] KL to the reference " << e.kl << ", mean error "
              << e.mean << " (se " << ref.mean_se.maxCoeff() << ")\n";
    EXPECT_LT(e.kl, kl_prev * 1.05);
    kl_prev = e.kl;
  }
  // At order 15 the error is within a few standard errors of the reference.
  UtParams p;
  p.order = 15;
  JointGaussian j;
  ASSERT_TRUE(approximate(m.sensor, m.R, b.mean, b.cov, gh(), p, j).ok());
  for (int i = 0; i < 2; ++i) EXPECT_NEAR(j.mu(i), ref.mean(i), 5 * ref.mean_se(i));
  for (int i = 0; i < 2; ++i) {
    for (int k = 0; k < 2; ++k) EXPECT_NEAR(j.Sigma(i, k), ref.cov(i, k), 5 * ref.cov_se(i, k));
  }
}
