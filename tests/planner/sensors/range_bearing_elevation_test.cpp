// range_bearing_elevation: range, azimuth, elevation to a 3-D station, on
// the 3-D double integrator. Its values against the spherical coordinates
// written out, the inverse used to place a goal, and singular points.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "../plugin_support.hpp"

using namespace efeplan;

TEST(RangeBearingElevation, SphericalCoordinatesAndTheirInverse) {
  const LinearDynamics dyn = double_integrator_3d(0.5, Eigen::Vector3d(0.1, 0.1, 0.1));
  ParamMap p;
  p["station"] = ParamValue{{0.2, -0.1, 0.5}, 1, 3};
  Sensor s;
  ASSERT_TRUE(Sensor::make("range_bearing_elevation", p, {}, dyn.layout, 6, &dyn.A, s).ok());
  EXPECT_EQ(s.dim(), 3);
  EXPECT_FALSE(s.is_angle(0));
  EXPECT_TRUE(s.is_angle(1));
  EXPECT_TRUE(s.is_angle(2));
  EXPECT_EQ(s.read_groups()[0], (std::vector<int>{0, 1, 2}));
  std::mt19937_64 g(5);
  std::uniform_real_distribution<double> u(-3, 3);
  for (int t = 0; t < 50; ++t) {
    StateVec x(6);
    for (int i = 0; i < 6; ++i) x(i) = u(g);
    const Eigen::Vector3d d = x.head<3>() - Eigen::Vector3d(0.2, -0.1, 0.5);
    if (d.head<2>().norm() < 0.1) continue;
    ObsVec y;
    ASSERT_TRUE(s.value(x, y).ok());
    EXPECT_NEAR(y(0), d.norm(), 1e-13 * d.norm());
    EXPECT_NEAR(y(1), std::atan2(d(1), d(0)), 1e-14);
    EXPECT_NEAR(y(2), std::asin(d(2) / d.norm()), 1e-12);
    PointVec back;
    ASSERT_TRUE(s.position_from_observation(y, back).ok());
    EXPECT_LT((Eigen::Vector3d(back) - x.head<3>()).norm(), 1e-12 * (1 + x.head<3>().norm()));
  }
  // On the vertical through the station azimuth is not defined.
  StateVec above = StateVec::Zero(6);
  above.head<3>() = Eigen::Vector3d(0.2, -0.1, 2.0);
  ObsVec y;
  EXPECT_EQ(s.value(above, y).code, Code::kSingularSensor);
}

TEST(RangeBearingElevation, RefusesAPlanarState) {
  const LinearDynamics dyn = double_integrator_2d(0.5, 0.1, 0.1);
  ParamMap p;
  p["station"] = ParamValue{{0, 0, 0}, 1, 3};
  Sensor s;
  const Status st = Sensor::make("range_bearing_elevation", p, {}, dyn.layout, 4, &dyn.A, s);
  EXPECT_FALSE(st.ok());
  EXPECT_EQ(st.field, "position_indices");
}
