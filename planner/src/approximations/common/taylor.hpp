// Support for the Taylor approximations (ET1, ET2): moments from the
// sensor's derivatives at the mean, shared by their files.
#pragma once

#include "efeplan/approximation.hpp"

namespace efeplan::approximations {

// Eq. (taylor1) (second = false) or Eq. (taylor2) (second = true) at the
// mean with read components z, and with `gradient` their derivatives in z.
Status taylor_moments(const Sensor& sensor, const ObsMat& R, bool second, const ReadVec& z,
                      const ReadMat& Sss, bool gradient, ObsMoments& out);

// The joint: the moments above and Gamma = S[:, s] J^T, Eq. (taylor1).
Status taylor_joint(const Sensor& sensor, const ObsMat& R, bool second, const StateVec& m,
                    const StateMat& S, const CovarianceContext& ctx, JointGaussian& out);

// ET1 (second = false) and ET2 (second = true): no per-covariance data
// beyond S_ss, which make_covariance_context gathers.
template <bool Second>
class TaylorRule final : public ApproximationRule {
 public:
  Status prepare(const Sensor& /*sensor*/, const StateMat& /*S*/, const UtParams& /*p*/,
                 CovarianceContext& /*ctx*/) const override {
    return Status::Ok();
  }
  Status moments(const Sensor& sensor, const ObsMat& R, const UtParams& /*p*/, const ReadVec& z,
                 const CovarianceContext& ctx, bool gradient, ObsMoments& out) const override {
    return taylor_moments(sensor, R, Second, z, ctx.Sss, gradient, out);
  }
  Status joint(const Sensor& sensor, const ObsMat& R, const UtParams& /*p*/, const StateVec& m,
               const StateMat& S, const CovarianceContext& ctx,
               JointGaussian& out) const override {
    return taylor_joint(sensor, R, Second, m, S, ctx, out);
  }
};

}  // namespace efeplan::approximations
