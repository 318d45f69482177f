// One vocabulary across the requests: the belief is "belief" everywhere (a
// run's scenario too, where "initial_belief" stays a deprecated alias), an
// objective takes the same forms wherever one is taken, a wrong form's error
// names the accepted forms, and a request with several mistakes is answered
// with all of them (error.details), the first being the one a request with
// only that mistake gets.
#include <string>
#include <vector>

#include "api_test_support.hpp"

namespace {

using namespace efeplan_api_test;
namespace api = efeplan::api;

// The mistakes of a call that must fail with 422: (code, path) in order.
std::vector<std::pair<std::string, std::string>> mistakes(const std::function<void()>& f,
                                                          std::string* first_message = nullptr) {
  std::vector<std::pair<std::string, std::string>> out;
  try {
    f();
    ADD_FAILURE() << "expected a 422, but the call succeeded";
  } catch (const ApiError& e) {
    EXPECT_EQ(e.status(), 422) << e.what();
    const json j = e.to_json();
    const json& d = j["error"]["details"];
    EXPECT_TRUE(d.is_array());
    for (const json& one : d) {
      out.emplace_back(one["code"].get<std::string>(), one.value("path", std::string()));
    }
    // The first detail is the error's own code, message and path.
    if (!d.empty()) {
      EXPECT_EQ(d[0]["code"], e.code());
      EXPECT_EQ(d[0]["message"], std::string(e.what()));
      EXPECT_EQ(d[0].value("path", std::string()), e.path());
    }
    if (first_message) *first_message = e.what();
  }
  return out;
}

using Mistakes = std::vector<std::pair<std::string, std::string>>;

TEST(Vocabulary, ARunsBeliefIsBeliefAndInitialBeliefIsItsDeprecatedAlias) {
  json belief = paper_belief();
  belief["cov"][0][0] = 0.25;  // not the preset's
  json by_name = run_request();
  by_name["scenario"]["belief"] = belief;
  json by_alias = run_request();
  by_alias["scenario"]["initial_belief"] = belief;
  const api::RunSpec a = api::parse_run(by_name, Limits{});
  const api::RunSpec b = api::parse_run(by_alias, Limits{});
  // The same run: the normalised config writes the one name.
  EXPECT_EQ(api::dump(a.config), api::dump(b.config));
  EXPECT_EQ(a.config_hash, b.config_hash);
  EXPECT_TRUE(a.config["scenario"].contains("belief"));
  EXPECT_FALSE(a.config["scenario"].contains("initial_belief"));
  EXPECT_EQ(a.scenario.initial_belief.mean, b.scenario.initial_belief.mean);
  EXPECT_EQ(a.scenario.initial_belief.cov(0, 0), 0.25);
  // The preset's belief is replaced under either name.
  EXPECT_NE(api::parse_run(run_request(), Limits{}).config_hash, a.config_hash);

  // Not both.
  json both = by_name;
  both["scenario"]["initial_belief"] = paper_belief();
  expect_api_error([&] { (void)api::parse_run(both, Limits{}); }, 422, "conflicting_fields",
                   "/scenario/initial_belief");
  // A mistake points at the field as given.
  json bad_alias = by_alias;
  bad_alias["scenario"]["initial_belief"]["cov"][0][1] = 0.3;
  expect_api_error([&] { (void)api::parse_run(bad_alias, Limits{}); }, 422, "not_symmetric",
                   "/scenario/initial_belief/cov");
  json bad_name = by_name;
  bad_name["scenario"]["belief"]["mean"] = json::array({0, 1});
  expect_api_error([&] { (void)api::parse_run(bad_name, Limits{}); }, 422, "wrong_dimension",
                   "/scenario/belief/mean");

  // A config stored by an older build (written with initial_belief) reads
  // back as the same run, now written with belief.
  json old = a.config;
  old["scenario"]["initial_belief"] = old["scenario"]["belief"];
  old["scenario"].erase("belief");
  const api::RunSpec replay = api::run_from_config(old, Limits{});
  EXPECT_EQ(replay.config_hash, a.config_hash);

  // Without a preset the belief is required, under its one name.
  json bare = json::object();
  bare["agents"] = json::array({"EFE2"});
  bare["scenario"] = a.config["scenario"];
  bare["scenario"].erase("belief");
  expect_api_error([&] { (void)api::parse_run(bare, Limits{}); }, 422, "missing_field",
                   "/scenario/belief");
}

TEST(Vocabulary, AnAgentsNameIsAnObjectiveWhereverOneIsTaken) {
  json named = plan_request();
  named["objective"] = "EFE2";
  json object = plan_request();
  object["objective"] = json::parse(R"({"agent": "EFE2"})");
  const json p1 = api::plan(named, Limits{});
  const json p2 = api::plan(object, Limits{});
  EXPECT_EQ(p1["controls"], p2["controls"]);
  EXPECT_EQ(p1["efe"]["total"], p2["efe"]["total"]);

  json efe_named = efe_request();
  efe_named["objective"] = "EFER";
  json efe_object = efe_request();
  efe_object["objective"] = json::parse(R"({"agent": "EFER"})");
  EXPECT_EQ(api::efe(efe_named, Limits{})["efe"], api::efe(efe_object, Limits{})["efe"]);

  // An unknown name lists the names; another type names every form.
  json unknown = plan_request();
  unknown["objective"] = "EFE9";
  std::string message;
  EXPECT_EQ(mistakes([&] { (void)api::plan(unknown, Limits{}); }, &message),
            (Mistakes{{"unknown_value", "/objective"}}));
  for (const char* n : {"EFE1", "EFE2", "EFER", "EFEU", "MPC"}) {
    EXPECT_NE(message.find(n), std::string::npos) << message;
  }
  json number = plan_request();
  number["objective"] = 3;
  EXPECT_EQ(mistakes([&] { (void)api::plan(number, Limits{}); }, &message),
            (Mistakes{{"wrong_type", "/objective"}}));
  for (const char* form : {"\"EFE2\"", "{\"agent\"", "{\"approximation\""}) {
    EXPECT_NE(message.find(form), std::string::npos) << message;
  }
}

TEST(Vocabulary, AWrongFormNamesTheAcceptedForms) {
  std::string message;
  json belief = plan_request();
  belief["belief"] = "paper";
  EXPECT_EQ(mistakes([&] { (void)api::plan(belief, Limits{}); }, &message),
            (Mistakes{{"wrong_type", "/belief"}}));
  EXPECT_NE(message.find("mean, cov"), std::string::npos) << message;

  json goal = plan_request();
  goal["goal"] = json::array({0, 1});
  EXPECT_EQ(mistakes([&] { (void)api::plan(goal, Limits{}); }, &message),
            (Mistakes{{"wrong_type", "/goal"}}));
  EXPECT_NE(message.find("{\"mean\", \"cov\"}"), std::string::npos) << message;
  EXPECT_NE(message.find("{\"state\", \"cov\"}"), std::string::npos) << message;

  json dynamics = plan_request();
  dynamics["model"]["dynamics"] = "double_integrator_2d";
  EXPECT_EQ(mistakes([&] { (void)api::plan(dynamics, Limits{}); }, &message).at(0),
            (std::pair<std::string, std::string>{"wrong_type", "/model/dynamics"}));
  EXPECT_NE(message.find("\"preset\""), std::string::npos) << message;
  EXPECT_NE(message.find("\"A\""), std::string::npos) << message;

  json agents = run_request();
  agents["agents"] = json::array({"EFE1", 7});
  EXPECT_EQ(mistakes([&] { (void)api::parse_run(agents, Limits{}); }, &message),
            (Mistakes{{"wrong_type", "/agents/1"}}));
  EXPECT_NE(message.find("EFE2"), std::string::npos) << message;
  EXPECT_NE(message.find("\"objective\""), std::string::npos) << message;

  json objectives = landscape_request();
  objectives["objectives"] = json::array({"EFE1", 2});
  EXPECT_EQ(mistakes([&] { (void)api::landscape(objectives, Limits{}); }, &message),
            (Mistakes{{"wrong_type", "/objectives/1"}}));
  EXPECT_NE(message.find("{\"agent\""), std::string::npos) << message;
}

TEST(Vocabulary, APlanWithSeveralMistakesGetsThemAllInOneAnswer) {
  json r = plan_request();
  r["colour"] = "red";                          // unknown field
  r["belief"]["cov"][1][2] = 0.25;              // not symmetric
  r["horizon"] = 0;                             // out of range
  r["response"] = json::parse(R"({"steps": 1})");  // wrong type
  const Mistakes got = mistakes([&] { (void)api::plan(r, Limits{}); });
  EXPECT_EQ(got, (Mistakes{{"unknown_field", "/colour"},
                           {"not_symmetric", "/belief/cov"},
                           {"wrong_type", "/response/steps"},
                           {"out_of_range", "/horizon"}}));
  // The first is what a request with only that mistake gets.
  json only = plan_request();
  only["colour"] = "red";
  expect_api_error([&] { (void)api::plan(only, Limits{}); }, 422, "unknown_field", "/colour");
}

TEST(Vocabulary, ARunWithSeveralMistakesGetsThemAllInOneAnswer) {
  json r = run_request();
  r["repetitions"] = 0;
  r["seed"] = -1;
  r["scenario"]["steps"] = 0;
  r["scenario"]["belief"] = json::parse(R"({"mean": [0, 0, 0, 0], "cov": 1})");
  r["agents"] = json::array({"EFE1", "EFE7"});
  const Mistakes got = mistakes([&] { (void)api::parse_run(r, Limits{}); });
  EXPECT_EQ(got, (Mistakes{{"wrong_type", "/scenario/belief/cov"},
                           {"out_of_range", "/scenario/steps"},
                           {"unknown_value", "/agents/1"},
                           {"out_of_range", "/repetitions"},
                           {"out_of_range", "/seed"}}));
  // A scenario field the run does not have, and a wrong name: both.
  json two = run_request();
  two["scenario"]["colour"] = 1;
  two["name"] = 5;
  EXPECT_EQ(mistakes([&] { (void)api::parse_run(two, Limits{}); }),
            (Mistakes{{"unknown_field", "/scenario/colour"}, {"wrong_type", "/name"}}));
}

TEST(Vocabulary, MomentsWithSeveralMistakesGetsThemAllInOneAnswer) {
  json r = json::object();
  r["model"] = paper_model();
  r["belief"] = json::parse(R"({"mean": [0, -1, 0], "cov": [[1, 0], [0, 1]]})");
  r["approximations"] = json::array({"ET1", "ET1"});
  r["reference"] = json::parse(R"({"samples": 10})");
  const Mistakes got = mistakes([&] { (void)api::moments(r, Limits{}); });
  EXPECT_EQ(got, (Mistakes{{"wrong_dimension", "/belief/mean"},
                           {"duplicate_value", "/approximations/1"},
                           {"out_of_range", "/reference/samples"}}));
}

TEST(Vocabulary, DetailsAreCappedAtTheDocumentedNumber) {
  json r = plan_request();
  for (std::size_t i = 0; i < api::kMaxErrorDetails + 5; ++i) r["extra" + std::to_string(i)] = i;
  const Mistakes got = mistakes([&] { (void)api::plan(r, Limits{}); });
  EXPECT_EQ(got.size(), api::kMaxErrorDetails);
  // The OpenAPI document states the same cap.
  const json doc = api::openapi_document(Limits{});
  EXPECT_EQ(doc["components"]["schemas"]["Error"]["properties"]["error"]["properties"]["details"]
               ["maxItems"],
            api::kMaxErrorDetails);
}

TEST(Vocabulary, TheDocumentMarksTheDeprecatedAlias) {
  const json doc = api::openapi_document(Limits{});
  const json& scenario = doc["components"]["schemas"]["RunScenario"]["properties"];
  EXPECT_TRUE(scenario.contains("belief"));
  EXPECT_EQ(scenario["initial_belief"].value("deprecated", false), true);
  EXPECT_FALSE(scenario["belief"].value("deprecated", false));
}

}  // namespace
