// ET2: Eq. (taylor2) of the paper.
#include "common/taylor.hpp"

namespace efeplan {

// The registry's entry for this file (see planner/CMakeLists.txt).
const ApproximationType& approximation_type_et2();

const ApproximationType& approximation_type_et2() {
  static const approximations::TaylorRule<true> rule;
  static const ApproximationType type{
      "ET2", "second-order Taylor, with the mean term (1/2) tr(H_i S): C = R + (1/2) [tr(H_i S H_j S)], so ambiguity depends on the state", "", {}, &rule};
  return type;
}

}  // namespace efeplan
