// range_rate: y = d^T v / |d| (d = p - s). Its jets against the hand-derived
// gradient d y / d p = (v - (n^T v) n) / |d|, d y / d v = n (n = d / |d|),
// against the time derivative of the range along the dynamics, and its
// read indices on both presets.
#include <gtest/gtest.h>

#include <random>

#include "../plugin_support.hpp"

using namespace efeplan;

namespace {
Sensor make(const Vec2& s, const LinearDynamics& dyn, std::vector<std::vector<int>> reads = {}) {
  ParamMap p;
  p["station"] = ParamValue{{s.x(), s.y()}, 1, 2};
  Sensor out;
  const Status st = Sensor::make("range_rate", p, reads, dyn.layout, dyn.state_dim(), &dyn.A, out);
  EXPECT_TRUE(st.ok()) << st.message;
  return out;
}
}  // namespace

TEST(RangeRate, GradientIsTheHandDerivedOne) {
  const LinearDynamics dyn = double_integrator_2d(0.5, 0.1, 0.1);
  const Vec2 s(0.5, -1.0);
  const Sensor sen = make(s, dyn);
  ASSERT_EQ(sen.num_reads(), 4);
  EXPECT_EQ(sen.read_groups()[1], (std::vector<int>{2, 3}));
  std::mt19937_64 g(11);
  std::uniform_real_distribution<double> u(-3, 3);
  for (int t = 0; t < 50; ++t) {
    StateVec x(4);
    for (int i = 0; i < 4; ++i) x(i) = u(g);
    const Vec2 d = x.head<2>() - s, v = x.tail<2>();
    if (d.norm() < 0.2) continue;
    const Vec2 n = d / d.norm();
    ObsStateMat J;
    ASSERT_TRUE(sen.jacobian(x, J).ok());
    const Vec2 gp = (v - n.dot(v) * n) / d.norm();
    EXPECT_NEAR(J(0, 0), gp(0), 1e-13 * (1 + gp.norm()));
    EXPECT_NEAR(J(0, 1), gp(1), 1e-13 * (1 + gp.norm()));
    EXPECT_NEAR(J(0, 2), n(0), 1e-14);
    EXPECT_NEAR(J(0, 3), n(1), 1e-14);
    // y is d|d|/dt along p' = v.
    ObsVec y;
    ASSERT_TRUE(sen.value(x, y).ok());
    const double h = 1e-6;
    const double rate = ((d + h * v).norm() - (d - h * v).norm()) / (2 * h);
    EXPECT_NEAR(y(0), rate, 1e-8 * (1 + std::abs(rate)));
  }
}

TEST(RangeRate, ReadsThePresetsVelocityAndTheIndicesGiven) {
  const LinearDynamics d3 = double_integrator_3d(0.5, Eigen::Vector3d(0.1, 0.1, 0.1));
  const Sensor on3 = make(Vec2::Zero(), d3);
  EXPECT_EQ(on3.read_groups()[0], (std::vector<int>{0, 1}));
  EXPECT_EQ(on3.read_groups()[1], (std::vector<int>{3, 4}));
  const Sensor given = make(Vec2::Zero(), d3, {{1, 2}, {4, 5}});
  EXPECT_EQ(given.read_groups()[1], (std::vector<int>{4, 5}));
  // Reading a component twice is refused, naming the parameter.
  ParamMap p;
  p["station"] = ParamValue{{0.0, 0.0}, 1, 2};
  Sensor out;
  const Status st = Sensor::make("range_rate", p, {{0, 1}, {1, 3}}, d3.layout, 6, &d3.A, out);
  EXPECT_FALSE(st.ok());
  EXPECT_EQ(st.field, "velocity_indices");
}
