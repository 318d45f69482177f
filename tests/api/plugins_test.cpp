// The plug-in registries through the wire: GET /v1/capabilities lists every
// entry; every sensor and approximation of the registry plans through
// /v1/plan; the new sensors and presets; read indices and the 1-D
// double-integrator mistake; POST /v1/moments and the error map of
// /v1/landscape against closed forms and their own standard errors.
#include <cmath>

#include "api_test_support.hpp"
#include "efeplan/approximation.hpp"
#include "efeplan/efe.hpp"
#include "efeplan/sensor.hpp"
#include "../planner/plugin_support.hpp"

using namespace efeplan_api_test;
namespace api = efeplan::api;

namespace {

json model_with(const json& sensor, const char* preset = "double_integrator_2d") {
  json m = json::object();
  m["dynamics"] = {{"preset", preset}};
  m["sensor"] = sensor;
  return m;
}

json eye(int n, double v) {
  json m = json::array();
  for (int i = 0; i < n; ++i) {
    json r = json::array();
    for (int k = 0; k < n; ++k) r.push_back(i == k ? v : 0.0);
    m.push_back(r);
  }
  return m;
}

}  // namespace

TEST(Capabilities, ListsEveryRegistryEntry) {
  const json c = api::capabilities();
  ASSERT_EQ(c["sensors"].size(), efeplan::sensor_types().size());
  for (std::size_t i = 0; i < c["sensors"].size(); ++i) {
    EXPECT_EQ(c["sensors"][i]["name"], efeplan::sensor_types()[i]->name);
    EXPECT_FALSE(c["sensors"][i]["description"].get<std::string>().empty());
    EXPECT_TRUE(c["sensors"][i]["reads"].is_array());
  }
  ASSERT_EQ(c["approximations"].size(), efeplan::approximation_types().size());
  ASSERT_EQ(c["agents"].size(), efeplan::agent_presets().size());
  EXPECT_EQ(c["dynamics_presets"].size(), efeplan::dynamics_presets().size());
  // The 3-D preset expanded: A has dt in (x_i, v_i), B dt on the velocities.
  bool found = false;
  for (const json& p : c["dynamics_presets"]) {
    if (p["name"] != "double_integrator_3d") continue;
    found = true;
    EXPECT_EQ(p["state"]["dim"], 6);
    EXPECT_EQ(p["state"]["velocity_indices"], json::array({3, 4, 5}));
    EXPECT_EQ(p["expanded"]["A"][0][3], 0.5);
    EXPECT_EQ(p["expanded"]["B"][5][2], 0.5);
    // Q = sigma^2 [dt^3/3, dt^2/2; dt^2/2, dt] per axis
    EXPECT_NEAR(p["expanded"]["Q"][2][2].get<double>(), 0.01 * 0.125 / 3, 1e-15);
  }
  EXPECT_TRUE(found);
  bool gh = false;
  for (const json& a : c["approximations"]) {
    if (a["name"] != "GH") continue;
    gh = true;
    EXPECT_EQ(a["parameters_key"], "gh");
    EXPECT_EQ(a["parameters"][0]["name"], "order");
    EXPECT_EQ(a["parameters"][0]["schema"]["default"], 5);
  }
  EXPECT_TRUE(gh);
}

// Every sensor with every approximation plans from the API, on the preset
// its read groups need, and answers finite numbers.
TEST(Plugins, EverySensorWithEveryApproximationPlans) {
  for (const efeplan::SensorType* t : efeplan::sensor_types()) {
    const efeplan::Model m = plugin_test::example_model(*t);
    const int dx = m.state_dim(), dy = m.obs_dim();
    json sensor = {{"type", t->name}, {"R", eye(dy, 1e-4)}};
    for (const efeplan::ParamSpec& p : t->params) {
      if (p.example.empty()) continue;
      efeplan::ParamValue v;
      v.values = p.example;
      v.dim = p.dim;
      v.count = static_cast<int>(p.example.size()) / p.dim;
      json pts = json::array();
      for (int i = 0; i < v.count; ++i) {
        pts.push_back(std::vector<double>(v.row(i), v.row(i) + v.dim));
      }
      sensor[p.name] = p.kind == efeplan::ParamSpec::Kind::kPoint ? pts[0] : pts;
    }
    for (const efeplan::ApproximationType* a : efeplan::approximation_types()) {
      json r = plan_request();
      r["model"] = model_with(sensor, dx == 6 ? "double_integrator_3d" : "double_integrator_2d");
      r["horizon"] = 3;
      r["belief"] = {{"mean", std::vector<double>(static_cast<std::size_t>(dx), 0.0)},
                     {"cov", eye(dx, 0.05)}};
      r["belief"]["mean"][0] = 1.0;
      r["belief"]["mean"][1] = -1.0;
      json goal = json::array();
      for (int i = 0; i < dx; ++i) goal.push_back(i == 0 ? -1.0 : i == 1 ? 1.0 : (i == 2 && dx == 6 ? 0.5 : 0.0));
      r["goal"] = {{"state", goal}, {"cov", eye(dy, 0.5)}};
      r["control_bounds"] = {{"lower", std::vector<double>(static_cast<std::size_t>(dx / 2), -1.0)},
                             {"upper", std::vector<double>(static_cast<std::size_t>(dx / 2), 1.0)}};
      r["objective"] = {{"approximation", a->name}};
      const json out = api::plan(r, Limits{});
      EXPECT_TRUE(std::isfinite(out["efe"]["total"].get<double>())) << t->name << " " << a->name;
      ASSERT_EQ(out["controls"].size(), 3U);
      EXPECT_EQ(out["controls"][0].size(), static_cast<std::size_t>(dx / 2));
    }
  }
}

TEST(Plugins, ReadIndicesAreValidatedWithPointers) {
  // A 1-D double integrator [p, v] with a range sensor: the default read
  // indices [0, 1] would read the velocity as a position.
  json req = filter_request();
  req["model"] = json::parse(R"({"dynamics": {"A": [[1, 0.5], [0, 1]], "B": [[0.125], [0.5]],
      "Q": [[0.001, 0], [0, 0.01]]}, "sensor": {"type": "range", "station": [0, 0], "R": [[0.01]]}})");
  req["belief"] = json::parse(R"({"mean": [1, 0], "cov": [[0.1, 0], [0, 0.1]]})");
  req["control"] = json::array({0.1});
  req["observation"] = json::array({1.0});
  expect_api_error([&] { api::filter(req, Limits{}); }, 422, "invalid_value",
                   "/model/sensor/position_indices");
  // A planar single integrator with a position sensor keeps working.
  json ok = filter_request();
  ok["model"] = json::parse(R"({"dynamics": {"A": [[1, 0], [0, 1]], "B": [[0.5, 0], [0, 0.5]],
      "Q": [[0.01, 0], [0, 0.02]]}, "sensor": {"type": "position", "R": [[0.1, 0], [0, 0.1]]}})");
  ok["belief"] = json::parse(R"({"mean": [1, -2], "cov": [[0.5, 0.1], [0.1, 0.4]]})");
  ok["control"] = json::array({0.2, -0.4});
  ok["observation"] = json::array({1.3, -2.1});
  EXPECT_NO_THROW(api::filter(ok, Limits{}));
  // Out of range, repeated, wrong length.
  json bad = plan_request();
  bad["model"]["sensor"]["position_indices"] = json::array({0, 7});
  expect_api_error([&] { api::plan(bad, Limits{}); }, 422, "out_of_range",
                   "/model/sensor/position_indices/1");
  bad["model"]["sensor"]["position_indices"] = json::array({1, 1});
  expect_api_error([&] { api::plan(bad, Limits{}); }, 422, "duplicate_value",
                   "/model/sensor/position_indices/1");
  bad["model"]["sensor"]["position_indices"] = json::array({1});
  expect_api_error([&] { api::plan(bad, Limits{}); }, 422, "wrong_dimension",
                   "/model/sensor/position_indices");
  // Given explicitly, they are read: swapping x1 and x2 mirrors the bearing.
  json plain = efe_request();
  plain["goal"] = json::parse(R"({"mean": [1.2, 0.4], "cov": [[0.5, 0], [0, 0.5]]})");
  json swapped = plain;
  swapped["model"]["sensor"]["position_indices"] = json::array({1, 0});
  const json a = api::efe(plain, Limits{}), b = api::efe(swapped, Limits{});
  EXPECT_NE(a["efe"]["total"], b["efe"]["total"]);
}

TEST(Plugins, RuleParameterBlocksBelongToTheirRule) {
  json req = efe_request();
  req["objective"] = {{"approximation", "GH"}, {"gh", {{"order", 7}}}};
  EXPECT_NO_THROW(api::efe(req, Limits{}));
  req["objective"]["gh"]["order"] = 1;
  expect_api_error([&] { api::efe(req, Limits{}); }, 422, "out_of_range", "/objective/gh/order");
  req["objective"] = {{"approximation", "ET2"}, {"gh", {{"order", 7}}}};
  expect_api_error([&] { api::efe(req, Limits{}); }, 422, "unknown_field", "/objective/gh");
  req["objective"] = {{"approximation", "CKF"}, {"ckf", {{"sqrt", "cholesky"}}}};
  EXPECT_NO_THROW(api::efe(req, Limits{}));
  req["objective"]["ckf"]["alpha"] = 1;
  expect_api_error([&] { api::efe(req, Limits{}); }, 422, "unknown_field", "/objective/ckf/alpha");
}

TEST(Moments, LinearSensorIsExactAndTheReferenceAgrees) {
  json req = {{"model", json::parse(R"({"dynamics": {"preset": "double_integrator_2d"},
                "sensor": {"type": "position", "R": [[0.01, 0], [0, 0.02]]}})")},
              {"belief", json::parse(R"({"mean": [1, -2, 0, 0], "cov": [[0.3, 0.1, 0, 0], [0.1, 0.2, 0, 0], [0, 0, 0.1, 0], [0, 0, 0, 0.1]]})")},
              {"reference", {{"samples", 100000}, {"seed", 4}}}};
  const json out = api::moments(req, Limits{});
  const json& ref = out["reference"];
  EXPECT_EQ(ref["samples"], 100000);
  for (const auto& [name, a] : out["approximations"].items()) {
    ASSERT_FALSE(a.contains("failure")) << name;
    EXPECT_NEAR(a["mean"][0].get<double>(), 1.0, 1e-9) << name;
    EXPECT_NEAR(a["cov"][0][0].get<double>(), 0.31, 1e-9) << name;
    EXPECT_NEAR(a["conditional_cov"][1][1].get<double>(), 0.02, 1e-9) << name;
    // The error is the reference's sampling error: a few standard errors.
    EXPECT_LT(a["error"]["mean"].get<double>(),
              5 * std::max(ref["stderr"]["mean"][0].get<double>(), ref["stderr"]["mean"][1].get<double>()))
        << name;
  }
  EXPECT_EQ(out["approximations"].size(), efeplan::approximation_types().size());
}

TEST(Moments, LimitsAndMistakes) {
  json req = {{"model", paper_model()}, {"belief", paper_belief()}};
  Limits small;
  small.max_moment_samples = 1000;
  req["reference"] = {{"samples", 5000}};
  expect_api_error([&] { api::moments(req, small); }, 422, "limit_exceeded", "/reference/samples");
  req["reference"] = {{"samples", 10}};
  expect_api_error([&] { api::moments(req, Limits{}); }, 422, "out_of_range", "/reference/samples");
  req["reference"] = {{"samples", 1000}};
  req["approximations"] = json::array({"ET2", "ET2"});
  expect_api_error([&] { api::moments(req, Limits{}); }, 422, "duplicate_value", "/approximations/1");
  req["approximations"] = json::array({"ET3"});
  expect_api_error([&] { api::moments(req, Limits{}); }, 422, "unknown_value", "/approximations/0");
  req["approximations"] = json::array({"ET2"});
  req["ut"] = {{"alpha", 0.5}};
  expect_api_error([&] { api::moments(req, Limits{}); }, 422, "unknown_field", "/ut");
  req.erase("ut");
  req["belief"]["mean"] = json::array({0, 0, 0, 0});  // at the station
  expect_api_error([&] { api::moments(req, Limits{}); }, 422, "singular_sensor", "/belief/mean");
}

TEST(Moments, ErrorMapOfTheLandscape) {
  json req = landscape_request();
  req["values"] = "kl_to_reference";
  req.erase("goal");
  req["reference"] = {{"samples", 500}, {"seed", 2}};
  req["x"] = {{"min", 0.5}, {"max", 1.5}, {"n", 3}};
  req["y"] = {{"min", 0.5}, {"max", 1.5}, {"n", 2}};
  req["cov"] = eye(4, 0.05);
  req["objectives"] = json::array({"EFE1", "EFE2"});
  const json out = api::landscape(req, Limits{});
  EXPECT_EQ(out["values_kind"], "kl_to_reference");
  for (const char* n : {"EFE1", "EFE2"}) {
    ASSERT_EQ(out["values"][n].size(), 3U);
    for (const json& row : out["values"][n]) {
      for (const json& v : row) EXPECT_GE(v.get<double>(), 0.0);
    }
  }
  // Nearer the station (x = 0.5, y = 0.5) ET1 is further from the reference
  // than far out (1.5, 1.5).
  EXPECT_GT(out["values"]["EFE1"][0][0].get<double>(), out["values"]["EFE1"][2][1].get<double>());
  Limits small;
  small.max_moment_samples = 100;
  expect_api_error([&] { api::landscape(req, small); }, 422, "limit_exceeded", "/reference/samples");
}
