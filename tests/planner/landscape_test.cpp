// The EFE landscape of Figure 2: values (risk + ambiguity) at grid points
// against an independent computation, the reported minimiser against the
// argmin of the values, and undefined points where the grid hits a station.
#include "test_support.hpp"  // first: see the note on -Wnull-dereference

#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <limits>
#include <vector>

#include "efeplan/landscape.hpp"
#include "efeplan/presets.hpp"

namespace efeplan_test {
namespace {

using efeplan::GridAxis;
using efeplan::Landscape;
using efeplan::Objective;

const char* kFigure2Names[] = {"EFE1", "EFER", "EFE2", "EFEU"};

void check_point(const efeplan::presets::Figure2& f, const Landscape& L, int i, int j) {
  const RefSensor ref = RefSensor::from(f.model.sensor);
  Vec m = f.base_state;
  m(0) = L.x[static_cast<size_t>(i)];
  m(1) = L.y[static_cast<size_t>(j)];
  for (size_t o = 0; o < f.objectives.size(); ++o) {
    RefStep st;
    ref_step_terms(ref, Mat(f.model.R), m, Mat(f.cov), Vec(f.goal.mean), Mat(f.goal.cov),
                   f.objectives[o], st);
    const auto& layer = L.layers[o];
    ASSERT_TRUE(layer.defined(i, j));
    const double tol = 1e-9 * std::max(1.0, std::abs(st.risk + st.ambiguity)) + st.tol;
    EXPECT_NEAR(layer.risk(i, j), st.risk, tol)
        << kFigure2Names[o] << " at " << m.head<2>().transpose();
    EXPECT_NEAR(layer.ambiguity(i, j), st.ambiguity, tol) << kFigure2Names[o];
    EXPECT_NEAR(layer.values(i, j), st.risk + st.ambiguity, tol) << kFigure2Names[o];
  }
}

void check_minimiser(const Landscape& L, const char* what) {
  for (size_t o = 0; o < L.layers.size(); ++o) {
    const auto& layer = L.layers[o];
    double best = std::numeric_limits<double>::infinity();
    int bi = -1, bj = -1;
    for (int i = 0; i < layer.values.rows(); ++i)
      for (int j = 0; j < layer.values.cols(); ++j)
        if (layer.defined(i, j) && layer.values(i, j) < best) {
          best = layer.values(i, j);
          bi = i;
          bj = j;
        }
    ASSERT_GE(bi, 0);
    EXPECT_EQ(layer.min_value, best) << what << " layer " << o;
    EXPECT_EQ(layer.min_x, L.x[static_cast<size_t>(bi)]) << what << " layer " << o;
    EXPECT_EQ(layer.min_y, L.y[static_cast<size_t>(bj)]) << what << " layer " << o;
  }
}

TEST(Landscape, Figure2ValuesMinimisersAndAxes) {
  const efeplan::presets::Figure2 f = efeplan::presets::figure2();
  ASSERT_EQ(f.objectives.size(), 4u);
  Landscape L;
  const efeplan::Status st =
      efeplan::compute_landscape(f.model, f.goal, f.cov, f.base_state, f.x, f.y, f.objectives, L);
  ASSERT_TRUE(st.ok()) << st.message;
  ASSERT_EQ(L.x.size(), 100u);
  ASSERT_EQ(L.y.size(), 100u);
  for (int i = 0; i < 100; ++i) {
    EXPECT_NEAR(L.x[static_cast<size_t>(i)], -1.5 + 3.0 * i / 99.0, 1e-14);
    EXPECT_NEAR(L.y[static_cast<size_t>(i)], -0.8 + 3.0 * i / 99.0, 1e-14);
  }
  ASSERT_EQ(L.layers.size(), 4u);
  for (const auto& layer : L.layers) {
    ASSERT_EQ(layer.values.rows(), 100);
    ASSERT_EQ(layer.values.cols(), 100);
    EXPECT_EQ(layer.undefined_points, 0);  // no grid point is exactly at the station
    EXPECT_TRUE(layer.defined.all());
    EXPECT_TRUE(layer.values.allFinite());
  }
  TestRng rng(601);
  std::vector<std::pair<int, int>> pts = {{0, 0},   {99, 99}, {0, 99}, {99, 0},
                                          {49, 26}, {50, 27}, {49, 60}};
  for (int k = 0; k < 10; ++k)
    pts.emplace_back(static_cast<int>(rng.uniform(0, 99.99)),
                     static_cast<int>(rng.uniform(0, 99.99)));
  for (const auto& [i, j] : pts) check_point(f, L, i, j);
  check_minimiser(L, "figure2");
  // What Figure 2 shows: the minimisers (white markers) and the value next to
  // the station ((0.015, -0.012) is a grid point nearest to it).
  for (size_t o = 0; o < 4; ++o) {
    const auto& layer = L.layers[o];
    std::cout << "[figure 2] " << kFigure2Names[o] << ": minimiser (" << layer.min_x << ", "
              << layer.min_y << ") value " << layer.min_value << "; next to the station "
              << layer.values(50, 26) << "; at the start (0, -1)~ " << layer.values(49, 0) << "\n";
  }
}

TEST(Landscape, GridPointsOnAStationAreUndefined) {
  efeplan::presets::Figure2 f = efeplan::presets::figure2();
  const GridAxis ax{-1.0, 1.0, 5};  // contains 0
  Landscape L;
  ASSERT_TRUE(
      efeplan::compute_landscape(f.model, f.goal, f.cov, f.base_state, ax, ax, f.objectives, L)
          .ok());
  for (const auto& layer : L.layers) {
    EXPECT_EQ(layer.undefined_points, 1);
    EXPECT_FALSE(layer.defined(2, 2));
    for (int i = 0; i < 5; ++i)
      for (int j = 0; j < 5; ++j)
        if (i != 2 || j != 2) {
          EXPECT_TRUE(layer.defined(i, j));
          EXPECT_TRUE(std::isfinite(layer.values(i, j)));
        }
    EXPECT_FALSE(std::isnan(layer.values(2, 2)));
  }
  for (int i = 0; i < 5; ++i)
    for (int j = 0; j < 5; ++j)
      if (i != 2 || j != 2) check_point(f, L, i, j);
  check_minimiser(L, "5x5");
  // Two beacons on the grid: two undefined points per layer.
  efeplan::Model two = f.model;
  two.sensor = efeplan::Sensor::beacons({efeplan::Vec2(0.0, 0.0), efeplan::Vec2(0.5, -0.5)});
  two.R = om(Mat::Identity(4, 4) * 1e-6);
  efeplan::Goal g;
  g.mean = ov(RefSensor::from(two.sensor).g(efeplan::Vec2(0.0, 1.0)));
  g.cov = om(Mat::Identity(4, 4) * 0.5);
  Landscape L2;
  ASSERT_TRUE(
      efeplan::compute_landscape(two, g, f.cov, f.base_state, ax, ax, f.objectives, L2).ok());
  for (const auto& layer : L2.layers) {
    EXPECT_EQ(layer.undefined_points, 2);
    EXPECT_FALSE(layer.defined(2, 2));
    EXPECT_FALSE(layer.defined(3, 1));
  }
  check_minimiser(L2, "beacons");
}

TEST(Landscape, InvalidInputsAreErrors) {
  const efeplan::presets::Figure2 f = efeplan::presets::figure2();
  Landscape L;
  Mat bad = Mat::Identity(4, 4);
  bad(0, 0) = -1;
  EXPECT_FALSE(
      efeplan::compute_landscape(f.model, f.goal, sm(bad), f.base_state, f.x, f.y, f.objectives, L)
          .ok());
  EXPECT_FALSE(efeplan::compute_landscape(f.model, f.goal, f.cov, f.base_state, GridAxis{0, 1, 0},
                                          f.y, f.objectives, L)
                   .ok());
  EXPECT_FALSE(efeplan::compute_landscape(f.model, f.goal, f.cov, f.base_state, GridAxis{1, 0, 3},
                                          f.y, f.objectives, L)
                   .ok());
  EXPECT_FALSE(
      efeplan::compute_landscape(f.model, f.goal, f.cov, f.base_state, f.x, f.y, {}, L).ok());
  // Every point at the station.
  const GridAxis zero{0.0, 0.0, 1};
  EXPECT_FALSE(
      efeplan::compute_landscape(f.model, f.goal, f.cov, f.base_state, zero, zero, f.objectives, L)
          .ok());
  // A single point axis sits at its minimum.
  const GridAxis one{0.7, 2.0, 1};
  ASSERT_TRUE(
      efeplan::compute_landscape(f.model, f.goal, f.cov, f.base_state, one, one, f.objectives, L)
          .ok());
  EXPECT_EQ(L.x[0], 0.7);
  check_point(f, L, 0, 0);
}

}  // namespace
}  // namespace efeplan_test
