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

  // The mean's step A m + B u (u: D_u numbers) and the adjoint's products
  // A^T x and B^T x, for the filter's prediction and the planners' forward
  // and adjoint passes (defined below, with the order of their sums).
  [[nodiscard]] StateVec mean_step(const StateVec& m, const double* u) const;
  [[nodiscard]] StateVec a_transpose_times(const StateVec& x) const;
  [[nodiscard]] ControlVec b_transpose_times(const StateVec& x) const;
};

namespace detail {

// The dynamics' matrix-vector products (D_x, D_u <= 12) as plain loops:
// Eigen's general kernels cost several times the arithmetic at these sizes.
// Each adds in the order of the Eigen kernel it replaces (SSE2, two lanes
// for a transposed product), so every filter and plan is the same bit for
// bit.

// Row i of A x: sum_j A(i, j) x(j), added in the order of j.
template <typename Mat>
inline double row_times(const Mat& A, Eigen::Index i, const double* x) {
  double s = 0.0;
  for (Eigen::Index j = 0; j < A.cols(); ++j) s += A(i, j) * x[j];
  return s;
}

// Entry j of A^T x, A(:, j)^T x: one running sum over the even k and one
// over the odd, added, then the last k when the length is odd.
template <typename Mat>
inline double col_dot(const Mat& A, Eigen::Index j, const StateVec& x) {
  const Eigen::Index n = A.rows();
  double s0 = 0.0, s1 = 0.0;
  Eigen::Index k = 0;
  for (; k + 2 <= n; k += 2) {
    s0 += A(k, j) * x(k);
    s1 += A(k + 1, j) * x(k + 1);
  }
  double s = s0 + s1;
  for (; k < n; ++k) s += A(k, j) * x(k);
  return s;
}

}  // namespace detail

inline StateVec LinearDynamics::mean_step(const StateVec& m, const double* u) const {
  StateVec next(A.rows());
  for (Eigen::Index i = 0; i < A.rows(); ++i) {
    next(i) = detail::row_times(A, i, m.data()) + detail::row_times(B, i, u);
  }
  return next;
}

inline StateVec LinearDynamics::a_transpose_times(const StateVec& x) const {
  StateVec out(A.cols());
  for (Eigen::Index j = 0; j < A.cols(); ++j) out(j) = detail::col_dot(A, j, x);
  return out;
}

inline ControlVec LinearDynamics::b_transpose_times(const StateVec& x) const {
  ControlVec out(B.cols());
  for (Eigen::Index j = 0; j < B.cols(); ++j) out(j) = detail::col_dot(B, j, x);
  return out;
}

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
