#include "efeplan/types.hpp"

namespace efeplan {

const char* code_name(Code c) {
  switch (c) {
    case Code::kOk: return "ok";
    case Code::kInvalidArgument: return "invalid_argument";
    case Code::kNotPositiveDefinite: return "not_positive_definite";
    case Code::kSingularSensor: return "singular_sensor";
    case Code::kNonFinite: return "non_finite";
    case Code::kCancelled: return "cancelled";
  }
  return "unknown";
}

}  // namespace efeplan
