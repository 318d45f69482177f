// ET1: Eq. (taylor1) of the paper.
#include "common/taylor.hpp"

namespace efeplan {

// The registry's entry for this file (see planner/CMakeLists.txt).
const ApproximationType& approximation_type_et1();

const ApproximationType& approximation_type_et1() {
  static const approximations::TaylorRule<false> rule;
  static const ApproximationType type{
      "ET1", "first-order Taylor (the extended Kalman filter's linearisation): C = R, so ambiguity does not depend on the state (Theorem 1)", "", {}, &rule};
  return type;
}

}  // namespace efeplan
