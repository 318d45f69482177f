// EFE over a grid of positions at a fixed state covariance (Figure 2): the
// value at a point is risk (+ ambiguity where the objective has it) of the
// Gaussian approximation at mean = base state with its position replaced by
// the point, covariance = cov.
#pragma once

#include <vector>

#include "efeplan/efe.hpp"

namespace efeplan {

struct GridAxis {
  double min = 0, max = 1;
  int n = 2;
  [[nodiscard]] double at(int i) const {
    return n == 1 ? min : min + (max - min) * static_cast<double>(i) / (n - 1);
  }
};

struct LandscapeLayer {
  // values(i, j) at (x_i, y_j); defined(i, j) false where the point is at a
  // station (the sensor is singular there) and the value is not defined.
  Eigen::MatrixXd values, risk, ambiguity;
  Eigen::Matrix<bool, Eigen::Dynamic, Eigen::Dynamic> defined;
  double min_x = 0, min_y = 0, min_value = 0;  // the grid minimiser
  int undefined_points = 0;
};

struct Landscape {
  std::vector<double> x, y;
  std::vector<LandscapeLayer> layers;  // one per objective, in order
};

Status compute_landscape(const Model& model, const Goal& goal, const StateMat& cov,
                         const StateVec& base_state, const GridAxis& x, const GridAxis& y,
                         const std::vector<Objective>& objectives, Landscape& out);

}  // namespace efeplan
