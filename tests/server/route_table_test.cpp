// The route table (server/src/routes.cpp) against the OpenAPI document and
// against the functions that read it: every route is in the document with
// its method and its security, every operation of the document is a route,
// admission counts exactly the compute routes, and the Allow header of a
// path lists exactly the methods of the routes that fit it.
#include <gtest/gtest.h>

#include <set>
#include <string>
#include <utility>
#include <vector>

#include "efeplan/api/api.hpp"
#include "efeplan/server/front_door.hpp"
#include "efeplan/server/route_table.hpp"

namespace {

using efeplan::api::json;
using efeplan::server::Auth;
using efeplan::server::Route;
using efeplan::server::route_table;

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// A path a route's pattern fits: "{id}" -> "abc123".
std::string example_path(std::string pattern) {
  for (std::size_t open = pattern.find('{'); open != std::string::npos;
       open = pattern.find('{')) {
    pattern.replace(open, pattern.find('}', open) - open + 1, "abc123");
  }
  return pattern;
}

TEST(RouteTable, EveryRouteIsInTheOpenApiDocumentAndViceVersa) {
  const json doc = efeplan::api::openapi_document(efeplan::api::Limits{});
  const bool secured_by_default = doc.contains("security") && !doc["security"].empty();
  std::set<std::pair<std::string, std::string>> in_table;
  for (const Route& r : route_table()) {
    in_table.emplace(lower(r.method), r.pattern);
    ASSERT_TRUE(doc["paths"].contains(r.pattern)) << r.pattern << " is not in the document";
    const json& path = doc["paths"][r.pattern];
    ASSERT_TRUE(path.contains(lower(r.method))) << r.method << " " << r.pattern;
    const json& op = path[lower(r.method)];
    // Open routes say so ("security": []); the others need the key.
    const bool open = op.contains("security") ? op["security"].empty() : !secured_by_default;
    EXPECT_EQ(open, r.auth == Auth::kOpen) << r.method << " " << r.pattern;
    // A compute route documents the refusal of overload.
    if (r.compute) {
      EXPECT_TRUE(op["responses"].contains("503")) << r.method << " " << r.pattern;
    }
  }
  std::size_t operations = 0;
  for (const auto& [pattern, item] : doc["paths"].items()) {
    for (const auto& [method, op] : item.items()) {
      if (method == "parameters") continue;
      ++operations;
      EXPECT_EQ(in_table.count({method, pattern}), 1U)
          << method << " " << pattern << " is documented but no route serves it";
    }
  }
  EXPECT_EQ(operations, route_table().size());
}

// The query parameters a route takes are those the document declares for
// its operation, in the same order; every /v1/ route declares its list
// (an empty one refuses any parameter).
TEST(RouteTable, QueryParametersAreTheDocumentsOwn) {
  const json doc = efeplan::api::openapi_document(efeplan::api::Limits{});
  for (const Route& r : route_table()) {
    const std::string pattern = r.pattern;
    const bool v1 = pattern.rfind("/v1/", 0) == 0;
    EXPECT_EQ(r.query != nullptr, v1) << r.method << " " << pattern;
    if (r.query == nullptr) continue;
    std::vector<std::string> documented;
    for (const char* level : {"", "op"}) {
      const json& item = doc["paths"][pattern];
      const json& holder = std::string(level).empty() ? item : item[lower(r.method)];
      for (const json& p : holder.value("parameters", json::array())) {
        if (p.contains("in") && p["in"] == "query")
          documented.push_back(p["name"].get<std::string>());
      }
    }
    const std::vector<std::string> declared(r.query->begin(), r.query->end());
    EXPECT_EQ(declared, documented) << r.method << " " << pattern;
  }
}

TEST(RouteTable, AdmissionCountsExactlyTheComputeRoutes) {
  int compute = 0;
  for (const Route& r : route_table()) {
    const std::string path = example_path(r.pattern);
    EXPECT_EQ(efeplan::server::is_compute_request(r.method, path), r.compute)
        << r.method << " " << path;
    if (r.compute) ++compute;
    // Another method on the same path is never compute.
    for (const char* other : {"GET", "HEAD", "PUT", "PATCH", "DELETE", "OPTIONS"}) {
      if (std::string(other) == r.method) continue;
      const Route* found = efeplan::server::find_route(other, path);
      EXPECT_EQ(efeplan::server::is_compute_request(other, path),
                found != nullptr && found->compute)
          << other << " " << path;
    }
  }
  // filter, efe, plan, landscape, moments, runs, sweeps, agents, agent steps
  EXPECT_EQ(compute, 9);
  for (const char* path : {"/v1/plan/", "/v1/plan/x", "/v1/runs/x", "/v1/runs/", "/v1/plans",
                           "/v1//plan", "/v1/planx", "/", ""}) {
    EXPECT_FALSE(efeplan::server::is_compute_request("POST", path)) << path;
  }
}

TEST(RouteTable, PatternsMatchWholeSegments) {
  using efeplan::server::route_matches;
  std::vector<std::string> params;
  EXPECT_TRUE(route_matches("/v1/runs/{id}", "/v1/runs/abc", &params));
  EXPECT_EQ(params, std::vector<std::string>{"abc"});
  EXPECT_TRUE(route_matches("/v1/runs/{id}/trajectories", "/v1/runs/x1/trajectories", &params));
  EXPECT_EQ(params, std::vector<std::string>{"x1"});
  for (const char* path : {"/v1/runs/", "/v1/runs", "/v1/runs/a/b", "/v1/runs//trajectories",
                           "/v1/runs/a/trajectories/", "/v1/runs/a/trajectoriesx"}) {
    EXPECT_FALSE(route_matches("/v1/runs/{id}", path) &&
                 route_matches("/v1/runs/{id}/trajectories", path))
        << path;
  }
  EXPECT_FALSE(route_matches("/v1/runs/{id}", "/v1/runs/"));
  EXPECT_FALSE(route_matches("/v1/runs/{id}", "/v1/runs/a/b"));
  EXPECT_FALSE(route_matches("/v1/plan", "/v1/plan/"));
  EXPECT_TRUE(route_matches("/v1/openapi.json", "/v1/openapi.json"));
  EXPECT_FALSE(route_matches("/v1/openapi.json", "/v1/openapiXjson"));
}

TEST(RouteTable, AllowListsTheMethodsOfTheRoutesThatFit) {
  using efeplan::server::allowed_methods;
  EXPECT_EQ(allowed_methods("/v1/runs"), "GET, HEAD, POST");
  EXPECT_EQ(allowed_methods("/v1/runs/abc"), "GET, HEAD, DELETE");
  EXPECT_EQ(allowed_methods("/v1/runs/abc/trajectories"), "GET, HEAD");
  EXPECT_EQ(allowed_methods("/v1/plan"), "POST");
  EXPECT_EQ(allowed_methods("/healthz"), "GET, HEAD");
  EXPECT_EQ(allowed_methods("/v1/nothing"), "");
  // Every route's method is in its path's Allow.
  for (const Route& r : route_table()) {
    const std::string allow = allowed_methods(example_path(r.pattern));
    EXPECT_NE(allow.find(r.method), std::string::npos) << r.pattern << ": " << allow;
  }
}

}  // namespace
