// GH: tensor-product Gauss-Hermite quadrature of order p over the state
// components the sensor reads, x_s = m_s + L_s z (L_s L_s^T = S_ss), with the
// probabilists' Hermite nodes and weights of N(0, 1) in every coordinate
// (Golub-Welsch: the eigenvalues of the Jacobi matrix with off-diagonal
// sqrt(k), weights the squared first components of its eigenvectors). The
// rule integrates polynomials of degree 2p - 1 in each coordinate exactly.
// The other state components enter by Gaussian conditioning:
// Gamma = S[:, s] S_ss^-1 Gamma_s.
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <cmath>
#include <string>

#include "common/quadrature.hpp"
#include "common/sqrt_param.hpp"

namespace efeplan {

namespace {

constexpr int kMaxOrder = 20;
constexpr int kMaxPoints = 4096;

class GaussHermite final : public approximations::QuadratureRule {
 public:
  Status validate(const UtParams& p, const Sensor& sensor, int /*dx*/) const override {
    if (p.order < 2 || p.order > kMaxOrder) {
      return Status::Error(Code::kInvalidArgument,
                           "GH order must be 2 to " + std::to_string(kMaxOrder), "order");
    }
    double points = 1.0;
    for (int k = 0; k < sensor.num_reads(); ++k) points *= p.order;
    if (points > kMaxPoints) {
      return Status::Error(Code::kInvalidArgument,
                           "GH of order " + std::to_string(p.order) + " over " +
                               std::to_string(sensor.num_reads()) + " read components needs " +
                               std::to_string(static_cast<long long>(points)) +
                               " points, more than " + std::to_string(kMaxPoints),
                           "order");
    }
    return Status::Ok();
  }

  Status prepare(const Sensor& sensor, const StateMat& S, const UtParams& p,
                 CovarianceContext& ctx) const override {
    const int ns = sensor.num_reads(), q = p.order;
    ReadMat Ls;
    Status st = matrix_sqrt(ctx.Sss, p.sqrt, Ls);
    if (!st.ok()) return st;
    // 1-D nodes and weights of N(0, 1).
    Eigen::MatrixXd Jm = Eigen::MatrixXd::Zero(q, q);
    for (int k = 1; k < q; ++k) Jm(k, k - 1) = Jm(k - 1, k) = std::sqrt(static_cast<double>(k));
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(Jm);
    if (es.info() != Eigen::Success) {
      return Status::Error(Code::kNonFinite, "Gauss-Hermite nodes failed");
    }
    const Eigen::VectorXd nodes = es.eigenvalues();
    const Eigen::VectorXd w1 = es.eigenvectors().row(0).transpose().cwiseAbs2();
    size_t total = 1;
    for (int k = 0; k < ns; ++k) total *= static_cast<size_t>(q);
    ctx.point_offset.assign(total, ReadVec::Zero(ns));
    ctx.zeta.assign(total, StateVec::Zero(ns));
    ctx.weight.assign(total, 1.0);
    for (size_t i = 0; i < total; ++i) {
      size_t rest = i;
      for (int k = 0; k < ns; ++k) {
        const auto j = static_cast<Eigen::Index>(rest % static_cast<size_t>(q));
        rest /= static_cast<size_t>(q);
        ctx.zeta[i](k) = nodes(j);
        ctx.weight[i] *= w1(j);
      }
      ctx.point_offset[i] = Ls * ctx.zeta[i].head(ns);
    }
    // K = S[:, s] L_s^-T
    const int dx = ctx.dx;
    Eigen::MatrixXd Sxs(dx, ns);
    for (int k = 0; k < ns; ++k) Sxs.col(k) = S.col(sensor.read_index(k));
    const Eigen::MatrixXd Lsd = Ls;
    ctx.K = Lsd.partialPivLu().solve(Sxs.transpose()).transpose();
    if (!ctx.K.allFinite()) {
      return Status::Error(Code::kNotPositiveDefinite, "state covariance is not positive definite");
    }
    return Status::Ok();
  }
};

}  // namespace

// The registry's entry for this file (see planner/CMakeLists.txt).
const ApproximationType& approximation_type_gh();

const ApproximationType& approximation_type_gh() {
  static const GaussHermite rule;
  ParamSpec order;
  order.name = "order";
  order.kind = ParamSpec::Kind::kInteger;
  order.min = 2;
  order.max = kMaxOrder;
  order.default_value = {5};
  order.description = "points per read component (order^n_s points in all, at most 4096)";
  static const ApproximationType type{
      "GH",
      "tensor-product Gauss-Hermite quadrature of order p over the state components the sensor "
      "reads",
      "gh",
      {order, approximations::sqrt_param()},
      &rule};
  return type;
}

}  // namespace efeplan
