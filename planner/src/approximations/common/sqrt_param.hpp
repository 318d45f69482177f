// The `sqrt` parameter every point rule takes (UT, CKF, GH).
#pragma once

#include "efeplan/params.hpp"

namespace efeplan::approximations {

inline ParamSpec sqrt_param() {
  ParamSpec p;
  p.name = "sqrt";
  p.kind = ParamSpec::Kind::kChoice;
  p.choices = {"symmetric", "cholesky"};
  p.default_value = {0};
  p.description = "square root L of the covariance for the points: symmetric (default) or lower Cholesky";
  return p;
}

}  // namespace efeplan::approximations
