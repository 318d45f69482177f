// The Monte Carlo reference (moments.hpp): exact on a linear sensor up to its
// standard errors, the standard errors themselves against the spread of
// independent seeds, reproducible by seed, and its exact conditional entropy
// closed form.
#include <gtest/gtest.h>

#include <cmath>

#include "efeplan/linalg.hpp"
#include "efeplan/moments.hpp"
#include "plugin_support.hpp"

using namespace efeplan;

TEST(Reference, LinearSensorMomentsWithinStandardErrors) {
  const Model m = plugin_test::example_model(*find_sensor_type("position"), 0.02);
  Gaussian b;
  b.mean = StateVec::Zero(4);
  b.mean << 1.0, -2.0, 0.3, 0.1;
  b.cov = StateMat::Identity(4, 4) * 0.3;
  b.cov(0, 1) = b.cov(1, 0) = 0.1;
  b.cov(0, 2) = b.cov(2, 0) = 0.05;
  ReferenceMoments ref;
  ASSERT_TRUE(reference_moments(m.sensor, m.R, b, 200000, 1, ref).ok());
  EXPECT_EQ(ref.samples, 200000);
  for (int i = 0; i < 2; ++i) {
    EXPECT_NEAR(ref.mean(i), b.mean(i), 5 * ref.mean_se(i));
    for (int k = 0; k < 2; ++k) {
      EXPECT_NEAR(ref.cov(i, k), b.cov(i, k) + m.R(i, k), 5 * ref.cov_se(i, k));
    }
    for (int k = 0; k < 4; ++k) EXPECT_NEAR(ref.cross_cov(k, i), b.cov(k, i), 5 * ref.cross_cov_se(k, i));
  }
  // se of a mean: sqrt(var / n).
  EXPECT_NEAR(ref.mean_se(0), std::sqrt((0.3 + 0.02) / 200000.0), 0.2 * std::sqrt(0.32 / 200000.0));
  // H(y | x) = (D_y/2) ln(2 pi e) + (1/2) ln|R|.
  EXPECT_NEAR(ref.exact_conditional_entropy, 0.5 * 2 * (kLog2Pi + 1) + 0.5 * std::log(0.02 * 0.02), 1e-12);
  // The moment-matched conditional covariance of a linear model is R.
  EXPECT_NEAR(ref.conditional_cov(0, 0), 0.02, 0.002);
}

TEST(Reference, StandardErrorsDescribeTheSpreadOverSeeds) {
  const Model m = plugin_test::example_model(*find_sensor_type("range_bearing"), 1e-4);
  Gaussian b;
  b.mean = StateVec::Zero(4);
  b.mean(0) = 0.4;
  b.mean(1) = -1.0;
  b.cov = StateMat::Identity(4, 4) * 0.05;
  std::vector<double> means;
  double se = 0;
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    ReferenceMoments ref;
    ASSERT_TRUE(reference_moments(m.sensor, m.R, b, 20000, seed, ref).ok());
    means.push_back(ref.mean(0));
    se += ref.mean_se(0) / 20;
  }
  double mu = 0, var = 0;
  for (double v : means) mu += v / 20;
  for (double v : means) var += (v - mu) * (v - mu) / 19;
  // The spread of 20 estimates has a relative standard error of ~16 %.
  EXPECT_NEAR(std::sqrt(var), se, 0.5 * se);
  ReferenceMoments a, c;
  ASSERT_TRUE(reference_moments(m.sensor, m.R, b, 5000, 7, a).ok());
  ASSERT_TRUE(reference_moments(m.sensor, m.R, b, 5000, 7, c).ok());
  EXPECT_EQ(a.mean, c.mean);
  EXPECT_EQ(a.cov, c.cov);
}
