// Support for the rules that integrate g against the Gaussian with points
// and positive weights (CKF, GH): chi_i = m + K zeta_i, sum_i w_i = 1,
// sum_i w_i zeta_i = 0, sum_i w_i zeta_i zeta_i^T = I, so that
//   mu    = sum_i w_i y_i,                 y_i = g(chi_i)
//   Sigma = R + sum_i w_i (y_i - mu)(y_i - mu)^T
//   G     = sum_i w_i zeta_i (y_i - mu)^T,  Gamma = K G
//   C     = Sigma - Gamma^T S^-1 Gamma = Sigma - G^T G  (K K^T restricted as below)
// (for CKF K = L with L L^T = S; for GH over the read components
// K = S[:, s] L_s^-T with L_s L_s^T = S_ss, so Gamma^T S_ss^-1 Gamma_s = G^T G).
// Angle outputs: y_i - y_ref is wrapped, y_ref = g(m_s).
#pragma once

#include "efeplan/approximation.hpp"

namespace efeplan::approximations {

Status quadrature_moments(const Sensor& sensor, const ObsMat& R, const ReadVec& z,
                          const CovarianceContext& ctx, bool gradient, ObsMoments& out);

Status quadrature_joint(const Sensor& sensor, const ObsMat& R, const StateVec& m,
                        const CovarianceContext& ctx, JointGaussian& out);

// A rule of points and weights: its file writes `prepare` (the points) and,
// if it has parameters to check, `validate`; the moments are these.
class QuadratureRule : public ApproximationRule {
 public:
  Status moments(const Sensor& sensor, const ObsMat& R, const UtParams& /*p*/, const ReadVec& z,
                 const CovarianceContext& ctx, bool gradient, ObsMoments& out) const override {
    return quadrature_moments(sensor, R, z, ctx, gradient, out);
  }
  Status joint(const Sensor& sensor, const ObsMat& R, const UtParams& /*p*/, const StateVec& m,
               const StateMat& /*S*/, const CovarianceContext& ctx,
               JointGaussian& out) const override {
    return quadrature_joint(sensor, R, m, ctx, out);
  }
};

}  // namespace efeplan::approximations
