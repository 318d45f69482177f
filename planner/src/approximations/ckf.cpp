// CKF: the third-degree spherical-radial cubature rule. 2 D_x points
// m +- sqrt(D_x) L_k (L L^T = S, L_k its columns) with equal weights 1/(2 D_x);
// it integrates every polynomial of degree 3 exactly against N(m, S).
// (It is the UT with alpha = 1, beta = 0, kappa = 0, whose central weight is
// zero; the tests check the two against each other.)
#include <cmath>

#include "common/quadrature.hpp"
#include "common/sqrt_param.hpp"

namespace efeplan {

namespace {

class Cubature final : public approximations::QuadratureRule {
 public:
  Status prepare(const Sensor& sensor, const StateMat& S, const UtParams& p,
                 CovarianceContext& ctx) const override {
    Status st = matrix_sqrt(S, p.sqrt, ctx.L);
    if (!st.ok()) return st;
    const int n = ctx.dx, ns = sensor.num_reads();
    const double r = std::sqrt(static_cast<double>(n));
    ctx.point_offset.assign(static_cast<size_t>(2 * n), ReadVec::Zero(ns));
    ctx.zeta.assign(static_cast<size_t>(2 * n), StateVec::Zero(n));
    ctx.weight.assign(static_cast<size_t>(2 * n), 1.0 / (2.0 * n));
    for (int k = 0; k < n; ++k) {
      for (int sign = 0; sign < 2; ++sign) {
        const double sg = sign == 0 ? 1.0 : -1.0;
        const auto i = static_cast<size_t>(2 * k + sign);
        for (int a = 0; a < ns; ++a) ctx.point_offset[i](a) = sg * r * ctx.L(sensor.read_index(a), k);
        ctx.zeta[i](k) = sg * r;
      }
    }
    ctx.K = ctx.L;
    return Status::Ok();
  }
};

}  // namespace

// The registry's entry for this file (see planner/CMakeLists.txt).
const ApproximationType& approximation_type_ckf();

const ApproximationType& approximation_type_ckf() {
  static const Cubature rule;
  static const ApproximationType type{
      "CKF",
      "third-degree spherical-radial cubature: 2 D_x points m +- sqrt(D_x) L_k, equal weights",
      "ckf",
      {approximations::sqrt_param()},
      &rule};
  return type;
}

}  // namespace efeplan
