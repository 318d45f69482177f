// ET1: Eq. (taylor1) of the paper.
#include "common/taylor.hpp"

namespace efeplan {

namespace {

class Et1 final : public ApproximationRule {
 public:
  Status prepare(const Sensor& /*sensor*/, const StateMat& /*S*/, const UtParams& /*p*/,
                 CovarianceContext& /*ctx*/) const override {
    return Status::Ok();
  }
  Status moments(const Sensor& sensor, const ObsMat& R, const UtParams& /*p*/, const ReadVec& z,
                 const CovarianceContext& ctx, bool gradient, ObsMoments& out) const override {
    return approximations::taylor_moments(sensor, R, false, z, ctx.Sss, gradient, out);
  }
  Status joint(const Sensor& sensor, const ObsMat& R, const UtParams& /*p*/, const StateVec& m,
               const StateMat& S, const CovarianceContext& ctx,
               JointGaussian& out) const override {
    return approximations::taylor_joint(sensor, R, false, m, S, ctx, out);
  }
};

}  // namespace

// The registry's entry for this file (see planner/CMakeLists.txt).
const ApproximationType& approximation_type_et1();

const ApproximationType& approximation_type_et1() {
  static const Et1 rule;
  static const ApproximationType type{
      "ET1", "first-order Taylor (the extended Kalman filter's linearisation): C = R, so ambiguity does not depend on the state (Theorem 3)", "", {}, &rule};
  return type;
}

}  // namespace efeplan
