// EFE over a grid of positions at a fixed state covariance (Figure 2): the
// value at a point is risk (+ ambiguity where the objective has it) of the
// Gaussian approximation at mean = base state with its position replaced by
// the point, covariance = cov.
#pragma once

#include <cstdint>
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

// Where each approximation is wrong: at every grid point the KL divergence
// KL(reference || approximation) on p(y) of the objectives' approximations,
// against a Monte Carlo reference of `samples` draws (moments.hpp). The
// same seeded standard-normal draws serve every point (common random
// numbers), so the map's noise does not vary from point to point. Points
// where the sensor is singular (at a station) are undefined.
Status compute_error_landscape(const Model& model, const StateMat& cov, const StateVec& base_state,
                               const GridAxis& x, const GridAxis& y,
                               const std::vector<Objective>& objectives, long long samples,
                               uint64_t seed, Landscape& out);

}  // namespace efeplan
