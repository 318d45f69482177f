// The wire form of keep-out chance constraints (api.md, "Keep-out
// constraints"):
//   "constraints": {"keep_out": [{"center": [x1, x2], "radius": r}, ...],
//                   "max_probability": p}
// in /v1/plan, /v1/efe and run scenarios. At most kMaxKeepOutDisks (16)
// disks; radius > 0; 0 < p < 1 (default 0.05); every number finite. Bad
// input is ApiError(422) at the field's pointer.
#pragma once

#include "efeplan/keep_out.hpp"
#include "efeplan/model.hpp"
#include "field.hpp"

namespace efeplan {
// The canonical form (stored in run configs).
void to_json(nlohmann::json& j, const KeepOut& k);
}  // namespace efeplan

namespace efeplan::api::detail {

KeepOut parse_constraints(const Field& f, const Model& model);

// Per step of a plan or EFE answer: "keep_out_probability" (the bound, the
// largest over the disks) and "keep_out_exact_probability" (quadrature) in
// each of `steps`; and the answer's "keep_out" summary object.
void add_keep_out(json& out, const KeepOutReport& report, const KeepOut& keep_out);

}  // namespace efeplan::api::detail
