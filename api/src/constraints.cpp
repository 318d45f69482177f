#include "constraints.hpp"

#include "wire.hpp"

#include <cmath>
#include <string>

namespace efeplan {

void to_json(nlohmann::json& j, const KeepOut& k) {
  j = nlohmann::json::object();
  nlohmann::json disks = nlohmann::json::array();
  for (const Disk& d : k.disks) {
    nlohmann::json o = nlohmann::json::object();
    o["center"] = nlohmann::json::array({d.center.x(), d.center.y()});
    o["radius"] = d.radius;
    disks.push_back(std::move(o));
  }
  j["keep_out"] = std::move(disks);
  j["max_probability"] = k.max_probability;
}

}  // namespace efeplan

namespace efeplan::api::detail {

KeepOut parse_constraints(const Field& f, const Model& model) {
  f.expect_object();
  f.allow_only({"keep_out", "max_probability"}, "constraints");
  KeepOut k;
  if (auto p = f.optional("max_probability")) {
    const double v = p->number();
    if (!(v > 0.0 && v < 1.0)) {
      p->fail(codes::kOutOfRange,
              "max_probability must be strictly between 0 and 1, got " + json(v).dump());
    }
    k.max_probability = v;
  }
  const Field list = f.required("keep_out");
  if (list.value().is_array() && list.value().size() > static_cast<std::size_t>(kMaxKeepOutDisks)) {
    list.fail(codes::kLimitExceeded, std::to_string(list.value().size()) +
                                         " keep-out disks exceed the limit of " +
                                         std::to_string(kMaxKeepOutDisks));
  }
  for (const Field& d : list.elements(0, static_cast<std::size_t>(kMaxKeepOutDisks), "keep_out")) {
    d.expect_object();
    d.allow_only({"center", "radius"}, "a keep-out disk");
    Disk disk;
    const StateVec c = d.required("center").vector<StateVec>(2, "a position (x1, x2)");
    disk.center = Vec2(c(0), c(1));
    const Field r = d.required("radius");
    const double radius = r.number();
    if (!(radius > 0.0)) {
      r.fail(codes::kOutOfRange, "radius must be above zero, got " + json(radius).dump());
    }
    disk.radius = radius;
    k.disks.push_back(disk);
  }
  if (const Status st = k.validate(model.state_dim()); !st.ok()) {
    core_failure(st, f.path(), "invalid constraints");
  }
  return k;
}

void add_keep_out(json& out, const KeepOutReport& report, const KeepOut& keep_out) {
  if (out.contains("steps") && out["steps"].is_array()) {
    json& steps = out["steps"];
    for (std::size_t t = 0; t < steps.size() && t < report.bound.size(); ++t) {
      steps[t]["keep_out_probability"] = report.bound[t];
      if (t < report.exact.size()) steps[t]["keep_out_exact_probability"] = report.exact[t];
    }
  }
  json k = json::object();
  k["max_probability"] = keep_out.max_probability;
  k["satisfied"] = report.satisfied;
  k["largest_probability"] = report.largest_bound;
  k["largest_exact_probability"] = report.largest_exact;
  k["largest_violation"] = report.largest_violation;
  k["probability"] = json::array();
  for (double p : report.bound) k["probability"].push_back(p);
  out["keep_out"] = std::move(k);
}

}  // namespace efeplan::api::detail
