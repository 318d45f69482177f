#include "efeplan/model.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>
#include <string>

#include "efeplan/linalg.hpp"

namespace efeplan {

namespace {

std::string dims(Eigen::Index r, Eigen::Index c) {
  return std::to_string(r) + "x" + std::to_string(c);
}

}  // namespace

Status LinearDynamics::validate() const {
  const auto n = A.rows();
  if (n < 2 || n > kMaxState || A.cols() != n) {
    return Status::Error(Code::kInvalidArgument,
                         "A must be square with 2 to " + std::to_string(kMaxState) +
                             " rows, got " + dims(A.rows(), A.cols()));
  }
  if (B.rows() != n || B.cols() < 1 || B.cols() > kMaxControl) {
    return Status::Error(Code::kInvalidArgument, "B must be " + std::to_string(n) + "x(1.." +
                                                     std::to_string(kMaxControl) + "), got " +
                                                     dims(B.rows(), B.cols()));
  }
  if (Q.rows() != n || Q.cols() != n) {
    return Status::Error(Code::kInvalidArgument,
                         "Q must be " + dims(n, n) + ", got " + dims(Q.rows(), Q.cols()));
  }
  if (!A.allFinite() || !B.allFinite() || !Q.allFinite()) {
    return Status::Error(Code::kInvalidArgument, "A, B and Q must be finite");
  }
  if (!is_symmetric(Q)) return Status::Error(Code::kInvalidArgument, "Q must be symmetric");
  Eigen::SelfAdjointEigenSolver<StateMat> es(Q, Eigen::EigenvaluesOnly);
  const double scale = std::max(1.0, Q.cwiseAbs().maxCoeff());
  if (es.info() != Eigen::Success || es.eigenvalues().minCoeff() < -1e-12 * scale) {
    return Status::Error(Code::kNotPositiveDefinite, "Q must be positive semi-definite");
  }
  return Status::Ok();
}

namespace {

// Eq. (3) with `n` axes: state [x_1..x_n, v_1..v_n], control [u_1..u_n].
LinearDynamics double_integrator(double dt, const double* sigma, int n) {
  LinearDynamics d;
  d.A = StateMat::Identity(2 * n, 2 * n);
  d.B = InputMat::Zero(2 * n, n);
  d.Q = StateMat::Zero(2 * n, 2 * n);
  for (int i = 0; i < n; ++i) {
    d.A(i, i + n) = dt;
    d.B(i + n, i) = dt;
    const double s = sigma[i] * sigma[i];
    d.Q(i, i) = s * dt * dt * dt / 3.0;
    d.Q(i, i + n) = d.Q(i + n, i) = s * dt * dt / 2.0;
    d.Q(i + n, i + n) = s * dt;
    d.layout.position.push_back(i);
    d.layout.velocity.push_back(i + n);
  }
  return d;
}

}  // namespace

LinearDynamics double_integrator_2d(double dt, double sigma1, double sigma2) {
  const double s[2] = {sigma1, sigma2};
  return double_integrator(dt, s, 2);
}

LinearDynamics double_integrator_3d(double dt, const Eigen::Vector3d& sigma) {
  return double_integrator(dt, sigma.data(), 3);
}

const std::vector<DynamicsPreset>& dynamics_presets() {
  static const std::vector<DynamicsPreset> presets = {
      {"double_integrator_2d",
       "planar double integrator, Eq. (3): state [x1, x2, v1, v2], control [u1, u2] "
       "(accelerations)",
       2, 0.5, 0.1,
       [](double dt, const std::vector<double>& s) { return double_integrator(dt, s.data(), 2); }},
      {"double_integrator_3d",
       "3-D double integrator: state [x1, x2, x3, v1, v2, v3], control [u1, u2, u3]", 3, 0.5, 0.1,
       [](double dt, const std::vector<double>& s) { return double_integrator(dt, s.data(), 3); }},
  };
  return presets;
}

const DynamicsPreset* find_dynamics_preset(std::string_view name) {
  for (const DynamicsPreset& p : dynamics_presets()) {
    if (p.name == name) return &p;
  }
  return nullptr;
}

Status Model::validate() const {
  Status st = dynamics.validate();
  if (!st.ok()) return st;
  st = sensor.validate(dynamics.state_dim());
  if (!st.ok()) return st;
  const int dy = sensor.dim();
  if (R.rows() != dy || R.cols() != dy) {
    return Status::Error(Code::kInvalidArgument, "R must be " + dims(dy, dy) + " for a " +
                                                     sensor.kind_name() + " sensor, got " +
                                                     dims(R.rows(), R.cols()));
  }
  if (!R.allFinite()) return Status::Error(Code::kInvalidArgument, "R must be finite");
  if (!is_spd(R)) {
    return Status::Error(Code::kNotPositiveDefinite,
                         "R must be symmetric positive definite");
  }
  return Status::Ok();
}

}  // namespace efeplan
