// POST /v1/moments and GET /v1/capabilities.
#include <chrono>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "efeplan/api/api.hpp"
#include "efeplan/moments.hpp"
#include "field.hpp"
#include "plugins.hpp"
#include "wire.hpp"

namespace efeplan::api {

using detail::Field;
namespace codes = detail::codes;

namespace {

constexpr long long kDefaultSamples = 1'000'000;

json joint_json(const JointGaussian& j, double amb) {
  json o = json::object();
  o["mean"] = j.mu;
  o["cov"] = j.Sigma;
  o["cross_cov"] = j.Gamma;
  o["conditional_cov"] = j.C;
  o["ambiguity"] = amb;
  return o;
}

}  // namespace

json capabilities() { return detail::capabilities(); }

json moments(const json& request, const Limits& limits) {
  const auto t0 = std::chrono::steady_clock::now();
  const Field r(request, "");
  detail::Collector c;  // every independent mistake, in the order of the checks
  const auto keys = detail::rule_param_keys();
  c.check([&] {
    std::vector<std::string_view> allowed = {"model", "belief", "approximations", "reference"};
    for (const std::string& k : keys) allowed.emplace_back(k);
    r.allow_only(allowed, "a moments request");
  });
  // The belief and the rules' parameter blocks need the model.
  const auto parsed_model = c.value([&] { return detail::parse_model(r.required("model")); });
  std::optional<Gaussian> parsed_belief;
  if (parsed_model) {
    parsed_belief =
        c.value([&] { return detail::parse_belief(r.required("belief"), *parsed_model); });
  } else {
    c.check([&] { (void)r.required("belief"); });
  }

  std::vector<Approximation> approx;
  const bool approx_ok = c.check([&] {
    if (auto fa = r.optional("approximations")) {
      std::set<std::string> seen;
      for (const Field& e : fa->elements(1, approximation_types().size(), "approximations")) {
        const Approximation a = detail::parse_approximation(e);
        if (!seen.insert(std::string(a.name())).second) {
          e.fail(codes::kDuplicateValue,
                 "approximation '" + std::string(a.name()) + "' is listed twice");
        }
        approx.push_back(a);
      }
    } else {
      for (const ApproximationType* t : approximation_types()) approx.emplace_back(t->name);
    }
  });
  // Each rule's parameters: its block if given, else its defaults.
  std::vector<UtParams> params;
  if (parsed_model && approx_ok) {
    const Model& m = *parsed_model;
    for (const Approximation& a : approx) {
      const ApproximationType& t = *a.type();
      const auto p = c.value([&] {
        if (!t.params_key.empty() && r.has(t.params_key)) {
          return detail::parse_rule_params(r.required(t.params_key), a, m);
        }
        UtParams d;
        if (const Status st = t.rule->validate(d, m.sensor, m.state_dim()); !st.ok()) {
          detail::core_failure(st, "/approximations", t.name + " with its default parameters");
        }
        return d;
      });
      params.push_back(p ? *p : UtParams{});
    }
    for (const std::string& k : keys) {
      bool used = false;
      for (const Approximation& a : approx) used = used || a.type()->params_key == k;
      if (!used && r.has(k)) {
        c.check([&] {
          detail::reject(codes::kUnknownField,
                         "'" + k + "' applies to an approximation that is not listed",
                         r.path_to(k));
        });
      }
    }
  }

  long long samples = std::min(kDefaultSamples, limits.max_moment_samples);
  uint64_t seed = 1;
  c.check([&] {
    if (auto fr = r.optional("reference")) {
      fr->allow_only({"samples", "seed"}, "reference");
      if (auto fs = fr->optional("samples")) {
        if (fs->value().is_number() &&
            fs->value().get<double>() > static_cast<double>(limits.max_moment_samples)) {
          fs->fail(codes::kLimitExceeded, "samples exceed this server's limit of " +
                                              std::to_string(limits.max_moment_samples) +
                                              " (--max-moment-samples)");
        }
        samples = fs->integer(100, limits.max_moment_samples);
      }
      if (auto fs = fr->optional("seed")) seed = fs->unsigned64();
    }
  });
  c.finish();
  const Model& model = *parsed_model;
  const Gaussian& belief = *parsed_belief;

  ReferenceMoments ref;
  if (const Status st = reference_moments(model.sensor, model.R, belief, samples, seed, ref);
      !st.ok()) {
    detail::core_failure(st, st.code == Code::kSingularSensor ? "/belief/mean" : "/belief",
                         "the Monte Carlo reference could not be computed");
  }
  json out = json::object();
  json reference = json::object();
  reference["mean"] = ref.mean;
  reference["cov"] = ref.cov;
  reference["cross_cov"] = ref.cross_cov;
  reference["conditional_cov"] = ref.conditional_cov;
  reference["ambiguity"] = ref.ambiguity;
  reference["exact_conditional_entropy"] = ref.exact_conditional_entropy;
  reference["samples"] = ref.samples;
  reference["skipped"] = ref.skipped;
  reference["seed"] = seed;
  reference["stderr"] = {{"mean", json(ref.mean_se)},
                         {"cov", json(ref.cov_se)},
                         {"cross_cov", json(ref.cross_cov_se)}};
  out["reference"] = std::move(reference);

  json results = json::object();
  for (std::size_t i = 0; i < approx.size(); ++i) {
    const std::string name(approx[i].name());
    JointGaussian j;
    Status st = approximate(model.sensor, model.R, belief.mean, belief.cov, approx[i], params[i], j);
    double amb = 0;
    ApproximationError err;
    if (st.ok()) st = ambiguity(j.C, amb);
    if (st.ok()) st = approximation_error(model.sensor, j, ref, err);
    if (!st.ok()) {
      // This approximation is not defined here (a sigma point at a station,
      // a conditional covariance that lost definiteness): say so, keep the
      // others.
      results[name] = {{"failure", {{"code", code_name(st.code)}, {"message", st.message}}}};
      continue;
    }
    json e = joint_json(j, amb);
    e["error"] = {{"kl", err.kl},
                  {"mean", err.mean},
                  {"cov", err.cov},
                  {"cross_cov", err.cross_cov},
                  {"conditional_cov", err.conditional_cov},
                  {"ambiguity", err.ambiguity}};
    const ApproximationType& t = *approx[i].type();
    if (!t.params_key.empty()) detail::write_rule_params(e, approx[i], params[i]);
    results[name] = std::move(e);
  }
  out["approximations"] = std::move(results);
  out["time_ms"] =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  if (detail::has_non_finite(out)) {
    detail::reject(codes::kNumericalFailure, "the moments are beyond the range of a double",
                   "/belief");
  }
  return out;
}

}  // namespace efeplan::api
