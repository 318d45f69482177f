// Shared requests and helpers for the api tests: valid base requests of every
// endpoint (the paper's set-up, Section 5) and a check that a call fails with
// a given status, code and JSON pointer.
#pragma once

#include <gtest/gtest.h>

#include <functional>
#include <string>

#include "efeplan/api/api.hpp"

namespace efeplan_api_test {

using efeplan::api::ApiError;
using efeplan::api::json;
using efeplan::api::Limits;

inline json paper_model() {
  return json::parse(R"({
    "dynamics": {"preset": "double_integrator_2d", "dt": 0.5, "sigma": [0.1, 0.1]},
    "sensor": {"type": "range_bearing", "station": [0, 0], "R": [[1e-6, 0], [0, 1e-6]]}})");
}

// The same model with explicit matrices.
inline json explicit_model() {
  return json::parse(R"({
    "dynamics": {"A": [[1, 0, 0.5, 0], [0, 1, 0, 0.5], [0, 0, 1, 0], [0, 0, 0, 1]],
                 "B": [[0.125, 0], [0, 0.125], [0.5, 0], [0, 0.5]],
                 "Q": [[0.01, 0, 0, 0], [0, 0.01, 0, 0], [0, 0, 0.01, 0], [0, 0, 0, 0.01]]},
    "sensor": {"type": "range_bearing", "station": [0, 0], "R": [[1e-6, 0], [0, 1e-6]]}})");
}

inline json paper_belief() {
  return json::parse(R"({"mean": [0, -1, 0, 0],
    "cov": [[0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 0.5, 0], [0, 0, 0, 0.5]]})");
}

inline json paper_goal() {
  return json::parse(R"({"state": [0, 1, 0, 0], "cov": [[0.5, 0], [0, 0.5]]})");
}

inline json filter_request() {
  json r = json::object();
  r["model"] = paper_model();
  r["belief"] = paper_belief();
  r["approximation"] = "ET2";
  r["control"] = json::array({0.5, 0.5});
  r["observation"] = json::array({0.95, -1.45});
  return r;
}

inline json efe_request() {
  json r = json::object();
  r["model"] = paper_model();
  r["belief"] = paper_belief();
  r["goal"] = paper_goal();
  r["objective"] = json::parse(R"({"approximation": "ET2"})");
  r["controls"] = json::parse("[[0.5, 0.5], [0.2, -0.1], [0, 0]]");
  return r;
}

inline json plan_request() {
  json r = json::object();
  r["model"] = paper_model();
  r["belief"] = paper_belief();
  r["goal"] = paper_goal();
  r["objective"] = json::parse(R"({"agent": "EFE2", "wrap_angles": false})");
  r["horizon"] = 5;
  r["control_bounds"] = json::parse(R"({"lower": [-1, -1], "upper": [1, 1]})");
  r["solver"] = json::parse(R"({"algorithm": "LD_LBFGS", "max_evaluations": 2000})");
  return r;
}

inline json landscape_request() {
  json r = json::object();
  r["model"] = paper_model();
  r["goal"] = paper_goal();
  r["cov"] = json::parse("[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]");
  r["x"] = json::parse(R"({"min": -1.5, "max": 1.5, "n": 7})");
  r["y"] = json::parse(R"({"min": -0.8, "max": 2.2, "n": 5})");
  r["objectives"] = json::array({"EFE1", "EFER", "EFE2", "EFEU"});
  return r;
}

inline json run_request() {
  return json::parse(R"({"name": "t", "preset": "kouw2024", "agents": ["EFE1", "EFE2"],
                         "repetitions": 2, "seed": 1, "scenario": {"steps": 3}})");
}

// Runs f and checks that it throws ApiError with this status, code and path.
inline void expect_api_error(const std::function<void()>& f, int status, const std::string& code,
                             const std::string& path) {
  try {
    f();
    ADD_FAILURE() << "expected ApiError " << status << " " << code << " at '" << path
                  << "', but the call succeeded";
  } catch (const ApiError& e) {
    EXPECT_EQ(e.status(), status) << e.code() << ": " << e.what();
    EXPECT_EQ(e.code(), code) << e.what() << " (path '" << e.path() << "')";
    EXPECT_EQ(e.path(), path) << e.code() << ": " << e.what();
  }
}

}  // namespace efeplan_api_test
