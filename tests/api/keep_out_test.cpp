// Keep-out constraints on the wire: /v1/plan and /v1/efe answers carry
// per-step probabilities that match an independent evaluation of the bound
// from the answer's own predicted states; infeasible problems are answered
// (200) with status `infeasible`; bad constraints are 422 with a pointer;
// run configs store the disks.
#include <functional>
#include <vector>
#include <cmath>
#include <limits>

#include "api_test_support.hpp"

namespace {

using namespace efeplan_api_test;

// The paper's robot late in a run: at (-0.02, 1.03), coming back towards the
// station at speed 1, its belief sharpened by the observations.
json mid_course_plan() {
  json r = plan_request();
  r["objective"] = json::parse(R"({"agent": "EFER", "wrap_angles": false})");
  r["belief"] = json::parse(R"({"mean": [-0.022, 1.033, 0.227, -0.998],
    "cov": [[1e-6, 0, 0, 0], [0, 1e-6, 0, 0], [0, 0, 1.6e-3, 0], [0, 0, 0, 1.6e-3]]})");
  r["constraints"] = json::parse(R"({"keep_out": [{"center": [0, 0], "radius": 0.3}],
                                     "max_probability": 0.05})");
  return r;
}

// Phi((r - |m - c|) / sqrt(n^T S n)), written out from the step's state.
double bound_from_step(const json& step, double cx, double cy, double r) {
  const double mx = step["state"]["mean"][0].get<double>() - cx;
  const double my = step["state"]["mean"][1].get<double>() - cy;
  const double d = std::hypot(mx, my);
  const double nx = mx / d, ny = my / d;
  const json& S = step["state"]["cov"];
  const double var = nx * nx * S[0][0].get<double>() + 2 * nx * ny * S[0][1].get<double>() +
                     ny * ny * S[1][1].get<double>();
  return 0.5 * std::erfc(-((r - d) / std::sqrt(var)) / std::sqrt(2.0));
}

TEST(KeepOutApi, PlanKeepsEveryStepAtOrBelowTheProbability) {
  const json out = efeplan::api::plan(mid_course_plan(), Limits{});
  const json free = [] {
    json r = mid_course_plan();
    r.erase("constraints");
    return efeplan::api::plan(r, Limits{});
  }();
  EXPECT_FALSE(free.contains("keep_out"));
  EXPECT_FALSE(free["steps"][0].contains("keep_out_probability"));
  EXPECT_EQ(out["solver"]["status"], "converged") << out["solver"]["message"];
  EXPECT_TRUE(out["keep_out"]["satisfied"].get<bool>());
  double worst = 0, worst_free = 0;
  for (std::size_t t = 0; t < out["steps"].size(); ++t) {
    const json& s = out["steps"][t];
    const double p = s["keep_out_probability"].get<double>();
    EXPECT_NEAR(p, bound_from_step(s, 0, 0, 0.3), 1e-12 + 1e-9 * p);
    EXPECT_LE(p, 0.05);
    EXPECT_LE(s["keep_out_exact_probability"].get<double>(), p);
    EXPECT_EQ(out["keep_out"]["probability"][t].get<double>(), p);
    worst = std::max(worst, p);
    worst_free = std::max(worst_free, bound_from_step(free["steps"][t], 0, 0, 0.3));
  }
  EXPECT_GT(worst_free, 0.05) << "the unconstrained plan should violate the constraint";
  EXPECT_GT(worst, 0.0499);
  EXPECT_GE(out["efe"]["total"].get<double>(), free["efe"]["total"].get<double>());
  EXPECT_GT(out["solver"]["max_multiplier"].get<double>(), 0.0);
}

TEST(KeepOutApi, EfeReportsTheProbabilitiesOfTheControls) {
  json r = efe_request();
  r["constraints"] = json::parse(R"({"keep_out": [{"center": [0.1, -0.8], "radius": 0.2},
                                                  {"center": [-1, 0], "radius": 0.5}]})");
  const json out = efeplan::api::efe(r, Limits{});
  ASSERT_TRUE(out.contains("keep_out"));
  EXPECT_EQ(out["keep_out"]["max_probability"].get<double>(), 0.05);  // the default
  for (const json& s : out["steps"]) {
    const double expect =
        std::max(bound_from_step(s, 0.1, -0.8, 0.2), bound_from_step(s, -1, 0, 0.5));
    EXPECT_NEAR(s["keep_out_probability"].get<double>(), expect, 1e-12 + 1e-9 * expect);
  }
  // Without steps the per-step list is still there.
  r["response"] = json::parse(R"({"steps": false})");
  const json slim = efeplan::api::efe(r, Limits{});
  EXPECT_EQ(slim["keep_out"]["probability"], out["keep_out"]["probability"]);
}

TEST(KeepOutApi, ADiskOnTheStartIsAnsweredInfeasible) {
  json r = plan_request();
  r["constraints"] = json::parse(R"({"keep_out": [{"center": [0, -1], "radius": 0.5}]})");
  const json out = efeplan::api::plan(r, Limits{});
  EXPECT_EQ(out["solver"]["status"], "infeasible");
  EXPECT_FALSE(out["solver"]["converged"].get<bool>());
  EXPECT_FALSE(out["keep_out"]["satisfied"].get<bool>());
  EXPECT_GT(out["keep_out"]["largest_violation"].get<double>(), 0.0);
  EXPECT_NO_THROW((void)efeplan::api::dump(out));
}

TEST(KeepOutApi, BadConstraintsAre422WithAPointer) {
  const auto plan_with = [](const json& c) {
    return [c] {
      json r = plan_request();
      r["constraints"] = c;
      (void)efeplan::api::plan(r, Limits{});
    };
  };
  const auto efe_with = [](const json& c) {
    return [c] {
      json r = efe_request();
      r["constraints"] = c;
      (void)efeplan::api::efe(r, Limits{});
    };
  };
  const json disk = json::parse(R"({"center": [0, 0], "radius": 0.3})");
  using Call = std::function<std::function<void()>(const json&)>;
  for (const Call& with : std::vector<Call>{plan_with, efe_with}) {
    expect_api_error(with(json::parse(R"({"keep_out": [{"center": [0, 0], "radius": -0.3}]})")),
                     422, "out_of_range", "/constraints/keep_out/0/radius");
    expect_api_error(with(json::parse(R"({"keep_out": [{"center": [0, 0], "radius": 0}]})")),
                     422, "out_of_range", "/constraints/keep_out/0/radius");
    for (double p : {0.0, 1.0, -0.1, 1.5}) {
      json c = json::object();
      c["keep_out"] = json::array({disk});
      c["max_probability"] = p;
      expect_api_error(with(c), 422, "out_of_range", "/constraints/max_probability");
    }
    json nan_radius = json::object();
    nan_radius["keep_out"] = json::array({disk});
    nan_radius["keep_out"][0]["radius"] = std::numeric_limits<double>::quiet_NaN();
    expect_api_error(with(nan_radius), 422, "not_finite", "/constraints/keep_out/0/radius");
    json inf_center = json::object();
    inf_center["keep_out"] = json::array({disk});
    inf_center["keep_out"][0]["center"][1] = std::numeric_limits<double>::infinity();
    expect_api_error(with(inf_center), 422, "not_finite", "/constraints/keep_out/0/center/1");
    json too_many = json::object();
    too_many["keep_out"] = json::array();
    for (int i = 0; i < 17; ++i) too_many["keep_out"].push_back(disk);
    expect_api_error(with(too_many), 422, "limit_exceeded", "/constraints/keep_out");
    expect_api_error(with(json::parse(R"({"keep_out": [{"center": [0, 0, 1], "radius": 0.3}]})")),
                     422, "wrong_dimension", "/constraints/keep_out/0/center");
    expect_api_error(with(json::parse(R"({"keep_out": [{"center": [0, 0], "radius": 0.3, "r": 1}]})")),
                     422, "unknown_field", "/constraints/keep_out/0/r");
    expect_api_error(with(json::parse(R"({"max_probability": 0.1})")), 422, "missing_field",
                     "/constraints/keep_out");
    expect_api_error(with(json::parse(R"({"keep_out": {"center": [0, 0]}})")), 422, "wrong_type",
                     "/constraints/keep_out");
    expect_api_error(with(json::parse(R"([1])")), 422, "wrong_type", "/constraints");
  }
}

TEST(KeepOutApi, RunConfigsStoreTheDisks) {
  json req = run_request();
  req["scenario"]["constraints"] =
      json::parse(R"({"keep_out": [{"center": [0, 0], "radius": 0.3}], "max_probability": 0.05})");
  const efeplan::api::RunSpec spec = efeplan::api::parse_run(req, Limits{});
  ASSERT_EQ(spec.scenario.plan.keep_out.disks.size(), 1U);
  EXPECT_EQ(spec.config["scenario"]["constraints"]["keep_out"][0]["radius"].get<double>(), 0.3);
  const efeplan::api::RunSpec plain = efeplan::api::parse_run(run_request(), Limits{});
  EXPECT_FALSE(plain.config["scenario"].contains("constraints"));
  EXPECT_NE(spec.config_hash, plain.config_hash);
  const efeplan::api::RunSpec again = efeplan::api::run_from_config(spec.config, Limits{});
  EXPECT_EQ(again.config_hash, spec.config_hash);
  json bad = req;
  bad["scenario"]["constraints"]["max_probability"] = 2;
  expect_api_error([&] { (void)efeplan::api::parse_run(bad, Limits{}); }, 422, "out_of_range",
                   "/scenario/constraints/max_probability");
}

}  // namespace
