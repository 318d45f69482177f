// fuzz_request: untrusted request bodies through the api layer exactly as the
// server's POST routes run them (api::parse_body, then the endpoint function,
// then api::dump).
//
// Input: the first byte picks the route, the rest is the raw body:
//   'F' /v1/filter   'E' /v1/efe   'P' /v1/plan   'L' /v1/landscape
//   'R' /v1/runs (validation and normalisation only: api::parse_run)
//   'B' the body parser alone; any other byte picks by its value modulo 6.
//
// Invariants checked:
//  - only api::ApiError leaves the api; its status is one the api documents
//    for request errors (400, 413, 415, 422) and fits its code, its message is
//    not empty, its path is an RFC 6901 pointer, and a 422 names the field (a
//    non-empty pointer) unless a body-level rule failed (one number beyond
//    the range of a double, a size bound); its JSON form has the same code,
//    message and path;
//  - every response has only finite numbers (issue item 6: no NaN or Inf
//    leaves the server), api::dump accepts it, and the dumped text parses
//    back to the same document; its shape fits the request (one filter step
//    per step given, one EFE step and gradient row per control, planned
//    controls inside their bounds, a landscape grid of n_x x n_y);
//  - a run's normalised config is finite, hashes to config_hash, and the
//    config stored as text replays (api::run_from_config) to the same hash;
//  - a body that parses dumps to text that parses to the same document.
//
// Capped inside the harness so an execution stays fast: the plan solver's
// budget (at most 20 evaluations and 50 ms, written into the request when it
// asks for more or gives none), the horizon limit of /v1/plan (12 instead of
// 50; /v1/efe keeps 50), the landscape grid (6 points per axis), the filter's
// steps (64) and the body size (6000 bytes, so 413 is reachable).
#include <algorithm>
#include <cstdio>
#include <string>
#include <string_view>

#include "efeplan/api/api.hpp"
#include "fuzz_support.hpp"

namespace {

namespace api = efeplan::api;
using api::json;
using efeplan_fuzz::expect;
using efeplan_fuzz::violated;

enum class Route { kFilter, kEfe, kPlan, kLandscape, kRuns, kBody };

Route route_of(uint8_t b) {
  switch (b) {
    case 'F': return Route::kFilter;
    case 'E': return Route::kEfe;
    case 'P': return Route::kPlan;
    case 'L': return Route::kLandscape;
    case 'R': return Route::kRuns;
    case 'B': return Route::kBody;
    default: return static_cast<Route>(b % 6);
  }
}

const char* route_name(Route r) {
  switch (r) {
    case Route::kFilter: return "/v1/filter";
    case Route::kEfe: return "/v1/efe";
    case Route::kPlan: return "/v1/plan";
    case Route::kLandscape: return "/v1/landscape";
    case Route::kRuns: return "/v1/runs";
    case Route::kBody: return "body";
  }
  return "?";
}

api::Limits limits_for(Route r) {
  api::Limits l;
  l.max_body = 6000;
  l.max_steps = 64;
  l.max_grid = 6;
  if (r == Route::kPlan) l.max_horizon = 12;
  return l;
}

// The documented request-error codes and the status each comes with.
int status_of_code(const std::string& c) {
  for (const char* k : {"invalid_json", "not_an_object", "nesting_too_deep"}) {
    if (c == k) return 400;
  }
  if (c == "body_too_large") return 413;
  for (const char* k :
       {"missing_field", "unknown_field", "duplicate_field", "conflicting_fields", "wrong_type",
        "not_finite", "number_out_of_range", "not_an_integer", "out_of_range", "wrong_dimension",
        "not_symmetric", "not_positive_definite", "not_positive_semidefinite", "unknown_value",
        "duplicate_value", "limit_exceeded", "invalid_bounds", "invalid_value", "singular_sensor",
        "numerical_failure", "plan_failed"}) {
    if (c == k) return 422;
  }
  return 0;
}

void check_error(const api::ApiError& e, Route r) {
  const std::string where = std::string(route_name(r)) + ": error " + std::to_string(e.status()) +
                            " " + e.code() + " at '" + e.path() + "': " + e.what();
  const int s = e.status();
  expect(s == 400 || s == 413 || s == 415 || s == 422, "undocumented status; " + where);
  expect(status_of_code(e.code()) == s, "code does not fit the status; " + where);
  expect(!std::string(e.what()).empty(), "empty message; " + where);
  expect(efeplan_fuzz::is_json_pointer(e.path()), "path is not a JSON pointer; " + where);
  if (s == 422 && e.path().empty()) {
    // Only a body-level rule may leave out the pointer (the root document is
    // the offending value): one number beyond a double, a size bound.
    expect(e.code() == "number_out_of_range" || e.code() == "limit_exceeded",
           "a 422 without the field's pointer; " + where);
  }
  if (s != 422) expect(e.path().empty(), "a pointer on a body-level error; " + where);

  const json j = e.to_json();
  expect(j.is_object() && j.size() == 1 && j.contains("error"), "error JSON shape; " + where);
  const json& err = j.at("error");
  expect(err.contains("code") && err.at("code").is_string() &&
             err.at("code").get_ref<const std::string&>() == e.code(),
         "error JSON code; " + where);
  expect(err.contains("message") && err.at("message").is_string() &&
             !err.at("message").get_ref<const std::string&>().empty(),
         "error JSON message; " + where);
  expect(err.contains("path") == !e.path().empty(), "error JSON path presence; " + where);
  if (!e.path().empty()) expect(err.at("path") == e.path(), "error JSON path; " + where);
  // The text the server sends is valid JSON (messages may quote invalid
  // UTF-8 from the body; dump replaces it).
  const std::string text = api::dump(j);
  expect(json::accept(text), "error text is not valid JSON; " + where);
}

// The response text as the server sends it, checked to be finite and to parse
// back to the same document.
void check_response(const json& response, Route r) {
  std::string at;
  if (!efeplan_fuzz::all_numbers_finite(response, at)) {
    violated(std::string(route_name(r)) + ": non-finite number in the response at '" + at + "'");
  }
  const std::string text = api::dump(response);
  expect(json::parse(text) == response,
         std::string(route_name(r)) + ": the response does not survive its own text");
}

// Lower the plan solver's budget to the harness's cap, only where the request
// gives an in-range value (so what validation sees of a wrong value is the
// request's own), and add the cap when the request gives no solver.
void cap_plan_budget(json& request) {
  constexpr int kMaxEvaluations = 20;
  constexpr double kTimeLimitMs = 50.0;
  auto it = request.find("solver");
  if (it == request.end()) {
    request["solver"] = {{"max_evaluations", kMaxEvaluations}, {"time_limit_ms", kTimeLimitMs}};
    return;
  }
  if (!it->is_object()) return;
  json& solver = *it;
  auto me = solver.find("max_evaluations");
  if (me == solver.end()) {
    solver["max_evaluations"] = kMaxEvaluations;
  } else if (me->is_number()) {
    const double v = me->get<double>();
    if (v >= 1 && v <= 100000 && v == static_cast<double>(static_cast<long long>(v)) &&
        v > kMaxEvaluations) {
      *me = kMaxEvaluations;
    }
  }
  auto tl = solver.find("time_limit_ms");
  if (tl == solver.end()) {
    solver["time_limit_ms"] = kTimeLimitMs;
  } else if (tl->is_number()) {
    const double v = tl->get<double>();
    if (v >= 0 && v <= 60000 && (v == 0 || v > kTimeLimitMs)) *tl = kTimeLimitMs;
  }
}

size_t rows_of(const json& j) { return j.is_array() ? j.size() : 0; }

void check_filter(const json& request, const json& response) {
  const size_t steps = request.contains("steps") ? request.at("steps").size() : 1;
  expect(rows_of(response.at("steps")) == steps, "/v1/filter: one response step per step");
  expect(response.at("posterior").at("mean").size() ==
             request.at("belief").at("mean").size(),
         "/v1/filter: posterior has the belief's dimension");
}

void check_efe(const json& request, const json& response) {
  const size_t horizon = request.at("controls").size();
  expect(rows_of(response.at("steps")) == horizon, "/v1/efe: one step per control");
  expect(rows_of(response.at("gradient")) == horizon, "/v1/efe: one gradient row per control");
}

void check_plan(const json& request, const json& response) {
  const json& controls = response.at("controls");
  const auto horizon = request.at("horizon").get<double>();
  expect(static_cast<double>(rows_of(controls)) == horizon, "/v1/plan: horizon rows of controls");
  const json* bounds = request.contains("control_bounds") ? &request.at("control_bounds") : nullptr;
  for (const json& row : controls) {
    for (size_t j = 0; j < row.size(); ++j) {
      const double u = row.at(j).get<double>();
      const double lo = bounds != nullptr ? bounds->at("lower").at(j).get<double>() : -1.0;
      const double hi = bounds != nullptr ? bounds->at("upper").at(j).get<double>() : 1.0;
      expect(u >= lo && u <= hi, "/v1/plan: a planned control outside its bounds");
    }
  }
  const int evaluations = response.at("solver").at("evaluations").get<int>();
  expect(evaluations >= 0 && evaluations <= 20, "/v1/plan: evaluations beyond the budget");
}

void check_landscape(const json& request, const json& response) {
  const auto nx = request.at("x").at("n").get<double>();
  const auto ny = request.at("y").at("n").get<double>();
  expect(static_cast<double>(rows_of(response.at("x"))) == nx &&
             static_cast<double>(rows_of(response.at("y"))) == ny,
         "/v1/landscape: axes of n points");
  for (const auto& [name, grid] : response.at("values").items()) {
    expect(static_cast<double>(rows_of(grid)) == nx, "/v1/landscape: n_x rows of " + name);
    for (const json& row : grid) {
      expect(static_cast<double>(rows_of(row)) == ny, "/v1/landscape: n_y columns of " + name);
    }
  }
}

void check_run(const api::RunSpec& spec, const api::Limits& limits) {
  std::string at;
  if (!efeplan_fuzz::all_numbers_finite(spec.config, at)) {
    violated("/v1/runs: non-finite number in the normalised config at '" + at + "'");
  }
  const std::string text = api::dump(spec.config);
  expect(spec.config_hash == api::sha256_hex(text), "/v1/runs: config_hash is not its hash");
  // The server stores the config as text and rebuilds the run from it.
  api::RunSpec again;
  try {
    again = api::run_from_config(json::parse(text), limits);
  } catch (const api::ApiError& e) {
    violated("/v1/runs: the stored config does not replay: " + e.code() + " at '" + e.path() +
             "': " + e.what());
  }
  expect(again.config_hash == spec.config_hash, "/v1/runs: the stored config replays differently");
  expect(again.agents.size() == spec.agents.size() && again.repetitions == spec.repetitions &&
             again.seed == spec.seed,
         "/v1/runs: the replayed run differs");
}

void check_body(const json& doc) {
  expect(doc.is_object(), "body: parse_body returned a non-object");
  const std::string text = api::dump(doc);
  api::Limits roomy = limits_for(Route::kBody);
  roomy.max_body = std::max(roomy.max_body, text.size());
  expect(api::parse_body(text, roomy) == doc, "body: the dumped body parses differently");
}

void run(Route r, std::string_view body) {
  const api::Limits limits = limits_for(r);
  const json request = api::parse_body(body, limits);
  switch (r) {
    case Route::kFilter: {
      const json out = api::filter(request, limits);
      check_response(out, r);
      check_filter(request, out);
      break;
    }
    case Route::kEfe: {
      const json out = api::efe(request, limits);
      check_response(out, r);
      check_efe(request, out);
      break;
    }
    case Route::kPlan: {
      json capped = request;
      cap_plan_budget(capped);
      const json out = api::plan(capped, limits);
      check_response(out, r);
      check_plan(capped, out);
      break;
    }
    case Route::kLandscape: {
      const json out = api::landscape(request, limits);
      check_response(out, r);
      check_landscape(request, out);
      break;
    }
    case Route::kRuns:
      check_run(api::parse_run(request, limits), limits);
      break;
    case Route::kBody:
      check_body(request);
      break;
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const Route r = route_of(data[0]);
  const std::string_view body(reinterpret_cast<const char*>(data) + 1, size - 1);
  try {
    run(r, body);
    if (efeplan_fuzz::verbose()) std::fprintf(stderr, "  %s: ok\n", route_name(r));
  } catch (const api::ApiError& e) {
    check_error(e, r);
    if (efeplan_fuzz::verbose()) {
      std::fprintf(stderr, "  %s: %d %s at '%s'\n", route_name(r), e.status(), e.code().c_str(),
                   e.path().c_str());
    }
  } catch (const std::exception& e) {
    // The server would answer 500 internal_error: a bug.
    violated(std::string(route_name(r)) + ": unexpected exception (a 500): " + e.what());
  }
  return 0;
}
