// The OpenAPI document's structure (the npm validator test checks it against
// the OpenAPI 3.0 schema and its examples against their schemas).
#include <string>
#include <vector>

#include "api_test_support.hpp"

namespace {

using namespace efeplan_api_test;
namespace api = efeplan::api;

TEST(OpenApi, DocumentsEveryEndpointOfTheContract) {
  const json doc = api::openapi_document(Limits{});
  EXPECT_EQ(doc["openapi"], "3.0.3");
  const std::vector<std::pair<std::string, std::string>> ops = {
      {"/healthz", "get"},         {"/v1/version", "get"},
      {"/v1/openapi.json", "get"}, {"/v1/filter", "post"},
      {"/v1/efe", "post"},         {"/v1/plan", "post"},
      {"/v1/landscape", "post"},   {"/v1/runs", "post"},
      {"/v1/runs", "get"},         {"/v1/runs/{id}", "get"},
      {"/v1/runs/{id}", "delete"}, {"/v1/runs/{id}/trajectories", "get"},
      {"/metrics", "get"},         {"/", "get"}};
  for (const auto& [path, method] : ops) {
    ASSERT_TRUE(doc["paths"].contains(path)) << path;
    EXPECT_TRUE(doc["paths"][path].contains(method)) << method << " " << path;
  }
  EXPECT_EQ(doc["components"]["securitySchemes"]["bearerAuth"]["scheme"], "bearer");
  EXPECT_TRUE(doc["components"]["schemas"].contains("Error"));
}

TEST(OpenApi, EveryReferenceResolves) {
  const json doc = api::openapi_document(Limits{});
  std::vector<const json*> pending{&doc};
  int refs = 0;
  while (!pending.empty()) {
    const json* j = pending.back();
    pending.pop_back();
    if (j->is_object()) {
      if (auto it = j->find("$ref"); it != j->end()) {
        const std::string ref = it->get<std::string>();
        ASSERT_EQ(ref.rfind("#/", 0), 0u) << ref;
        EXPECT_TRUE(doc.contains(json::json_pointer(ref.substr(1)))) << ref;
        ++refs;
      }
    }
    if (j->is_object() || j->is_array()) {
      for (const auto& e : *j) pending.push_back(&e);
    }
  }
  EXPECT_GT(refs, 50);
}

TEST(OpenApi, CarriesTheConfiguredLimits) {
  Limits l;
  l.max_horizon = 7;
  l.max_grid = 33;
  l.max_repetitions = 12;
  l.max_steps = 44;
  const json doc = api::openapi_document(l);
  const json& s = doc["components"]["schemas"];
  EXPECT_EQ(s["PlanRequest"]["properties"]["horizon"]["maximum"], 7);
  EXPECT_EQ(s["EfeRequest"]["properties"]["controls"]["maxItems"], 7);
  EXPECT_EQ(s["GridAxis"]["properties"]["n"]["maximum"], 33);
  EXPECT_EQ(s["RunRequest"]["properties"]["repetitions"]["maximum"], 12);
  EXPECT_EQ(s["RunScenario"]["properties"]["steps"]["maximum"], 44);
}

TEST(OpenApi, ExamplesAreTheEndpointsOwnAnswers) {
  const json doc = api::openapi_document(Limits{});
  const json& plan = doc["paths"]["/v1/plan"]["post"];
  const json& req = plan["requestBody"]["content"]["application/json"]["example"];
  const json& res = plan["responses"]["200"]["content"]["application/json"]["example"];
  ASSERT_TRUE(req.is_object());
  const json again = api::plan(req, Limits{});
  EXPECT_EQ(again["controls"], res["controls"]);
  EXPECT_EQ(req["belief"]["mean"], json::parse("[0, -1, 0, 0]"));  // the paper's m0
  for (const char* p : {"/v1/filter", "/v1/efe", "/v1/landscape", "/v1/runs"}) {
    EXPECT_TRUE(
        doc["paths"][p]["post"]["requestBody"]["content"]["application/json"].contains("example"))
        << p;
  }
  EXPECT_NO_THROW(api::parse_run(
      doc["paths"]["/v1/runs"]["post"]["requestBody"]["content"]["application/json"]["example"],
      Limits{}));
  EXPECT_NO_THROW(api::dump(doc));
}

}  // namespace
