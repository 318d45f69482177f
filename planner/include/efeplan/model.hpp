// Linear Gaussian dynamics x_k = A x_{k-1} + B u_k + e_k, e_k ~ N(0, Q)
// (Section 2 of the paper), and the non-linear sensors y_k = g(x_k) + v_k.
#pragma once

#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "efeplan/sensor.hpp"
#include "efeplan/types.hpp"

namespace efeplan {

struct LinearDynamics {
  StateMat A;
  InputMat B;
  StateMat Q;
  // Where the position and velocity components are, when known (the
  // presets); sensors take their default read indices from it.
  StateLayout layout;

  [[nodiscard]] int state_dim() const { return static_cast<int>(A.rows()); }
  [[nodiscard]] int control_dim() const { return static_cast<int>(B.cols()); }
  // Shapes agree, every entry finite, Q symmetric (relative 1e-9) and
  // positive semi-definite, 2 <= D_x <= kMaxState, 1 <= D_u <= kMaxControl.
  [[nodiscard]] Status validate() const;
};

// The paper's double integrator, Eq. (3): state [x1, x2, v1, v2], control
// [u1, u2] (accelerations); Q is built with sigma_i^2.
LinearDynamics double_integrator_2d(double dt, double sigma1, double sigma2);
// Its 3-D form: state [x1, x2, x3, v1, v2, v3], control [u1, u2, u3].
LinearDynamics double_integrator_3d(double dt, const Eigen::Vector3d& sigma);

// The dynamics presets by wire name, one table: parameters dt (> 0) and
// sigma (one non-negative process noise scale per axis).
struct DynamicsPreset {
  std::string name;
  std::string description;
  int axes = 2;  // length of sigma
  double default_dt = 0.5;
  double default_sigma = 0.1;
  LinearDynamics (*build)(double dt, const std::vector<double>& sigma) = nullptr;
};
const std::vector<DynamicsPreset>& dynamics_presets();
const DynamicsPreset* find_dynamics_preset(std::string_view name);

// The agent's (or the true system's) whole model: dynamics, sensor and the
// measurement noise covariance R (D_y x D_y, symmetric positive definite).
struct Model {
  LinearDynamics dynamics;
  Sensor sensor = Sensor::position();
  ObsMat R;

  [[nodiscard]] int state_dim() const { return dynamics.state_dim(); }
  [[nodiscard]] int control_dim() const { return dynamics.control_dim(); }
  [[nodiscard]] int obs_dim() const { return sensor.dim(); }
  [[nodiscard]] Status validate() const;
};

}  // namespace efeplan
