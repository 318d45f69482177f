// ET2: Eq. (taylor2) of the paper.
#include "common/taylor.hpp"

namespace efeplan {

namespace {

class Et2 final : public ApproximationRule {
 public:
  Status prepare(const Sensor& /*sensor*/, const StateMat& /*S*/, const UtParams& /*p*/,
                 CovarianceContext& /*ctx*/) const override {
    return Status::Ok();
  }
  Status moments(const Sensor& sensor, const ObsMat& R, const UtParams& /*p*/, const ReadVec& z,
                 const CovarianceContext& ctx, bool gradient, ObsMoments& out) const override {
    return approximations::taylor_moments(sensor, R, true, z, ctx.Sss, gradient, out);
  }
  Status joint(const Sensor& sensor, const ObsMat& R, const UtParams& /*p*/, const StateVec& m,
               const StateMat& S, const CovarianceContext& ctx,
               JointGaussian& out) const override {
    return approximations::taylor_joint(sensor, R, true, m, S, ctx, out);
  }
};

}  // namespace

// The registry's entry for this file (see planner/CMakeLists.txt).
const ApproximationType& approximation_type_et2();

const ApproximationType& approximation_type_et2() {
  static const Et2 rule;
  static const ApproximationType type{
      "ET2", "second-order Taylor, with the mean term (1/2) tr(H_i S): C = R + (1/2) [tr(H_i S H_j S)], so ambiguity depends on the state", "", {}, &rule};
  return type;
}

}  // namespace efeplan
