// GET /v1/openapi.json: an OpenAPI 3.0.3 description of every endpoint of
// the v1 contract, with the limits this server was started with. The request
// examples are the paper's first planning step (Section 5) and its Figure 2;
// the response examples are what this build's endpoint functions answer to
// them, computed once per process, so the examples cannot drift from the code.
#include <map>
#include <string>
#include <vector>

#include "efeplan/api/api.hpp"
#include "field.hpp"
#include "plugins.hpp"

namespace efeplan::api {

namespace detail {
std::string_view openapi_json_text();  // api/openapi.json (generated source)
}  // namespace detail

namespace {

// The error table (error_codes()) in the document: the Error schema's code
// enum, an x-error-codes list, the description's paragraph of codes, and
// every status on the operations that can answer it.
void add_error_table(json& doc) {
  json& code = doc["components"]["schemas"]["Error"]["properties"]["error"]["properties"]["code"];
  code["enum"] = json::array();
  json listed = json::array();
  std::map<int, std::vector<std::string>> by_status;
  for (const ErrorCode& e : error_codes()) {
    code["enum"].push_back(std::string(e.code));
    json row = json::object();
    row["code"] = std::string(e.code);
    row["status"] = e.status;
    row["description"] = std::string(e.meaning);
    listed.push_back(std::move(row));
    by_status[e.status].push_back("`" + std::string(e.code) + "`");
  }
  doc["x-error-codes"] = std::move(listed);
  std::string text = "\n\nError codes by status (x-error-codes has each one's meaning):";
  for (const auto& [status, codes] : by_status) {
    text += (status == by_status.begin()->first ? " " : "; ") + std::to_string(status) + " ";
    for (std::size_t i = 0; i < codes.size(); ++i) text += (i > 0 ? ", " : "") + codes[i];
  }
  doc["info"]["description"].get_ref<std::string&>() += text + ".";

  // Statuses any request can get from the front door, before routing, and
  // those of any request with a body; each as a response of its own.
  json& responses = doc["components"]["responses"];
  const auto response = [&](const char* name, const char* description) {
    json r = json::object();
    r["description"] = description;
    r["content"]["application/json"]["schema"]["$ref"] = "#/components/schemas/Error";
    responses[name] = std::move(r);
  };
  response("RequestTimeout", "The request's head or body did not arrive in time");
  response("HeaderTooLarge", "The request's head is too large");
  response("NotImplemented", "A Transfer-Encoding other than chunked");
  response("UnsupportedMediaType",
           "The body is compressed (Content-Encoding) or its Content-Type is not "
           "application/json; send plain JSON");
  response("ForbiddenOrigin",
           "A cross-site request: its Origin is neither the server's own nor in --allowed-origins");
  response("MisdirectedRequest",
           "The Host header names a host the server does not serve (--allowed-hosts)");
  response("UriTooLong", "The request target is too long");
  response("RangeNotSatisfiable", "A Range header that the file cannot satisfy");
  response("MethodNotAllowed",
           "This path with a method it does not have (the Allow header lists its methods)");
  response("InsufficientStorage", "The database's disk is full; nothing was stored (reads work)");
  const auto ref = [](const char* name) {
    json r = json::object();
    r["$ref"] = std::string("#/components/responses/") + name;
    return r;
  };
  for (auto& [path, item] : doc["paths"].items()) {
    for (auto& [method, op] : item.items()) {
      if (method == "parameters") continue;
      json& rs = op["responses"];
      const auto add = [&rs, &ref](const char* status, const char* name) {
        if (!rs.contains(status)) rs[status] = ref(name);
      };
      add("400", "BadRequest");
      add("405", "MethodNotAllowed");
      add("421", "MisdirectedRequest");
      if (method == "post" || method == "delete") add("403", "ForbiddenOrigin");
      add("408", "RequestTimeout");
      add("414", "UriTooLong");
      add("431", "HeaderTooLarge");
      add("501", "NotImplemented");
      add("503", "Unavailable");
      if (method == "post" || method == "delete") {
        add("413", "PayloadTooLarge");
        add("415", "UnsupportedMediaType");
      }
      if (path.rfind("/v1/runs", 0) == 0 && (method == "post" || method == "delete")) {
        add("507", "InsufficientStorage");
      }
      if (path == "/") add("416", "RangeNotSatisfiable");
    }
  }
}

// The document without limits, examples and the error table: api/openapi.json,
// embedded at build time (api/CMakeLists.txt generates openapi_text.cpp).
// Schemas of request bodies reject unknown fields (additionalProperties:
// false), as the server does; response schemas allow additive fields.


// Requests of the paper's first step (Section 5): the double integrator, the
// range-bearing station at the origin with rho = 1e-3, m0 = [0, -1, 0, 0],
// S0 = 0.5 I, goal prior N(g([0, 1, 0, 0]), 0.5 I), eta = 1e-8, horizon 5,
// controls in [-1, 1].
json paper_model() {
  return json::parse(R"({
    "dynamics": {"preset": "double_integrator_2d", "dt": 0.5, "sigma": [0.1, 0.1]},
    "sensor": {"type": "range_bearing", "station": [0, 0], "R": [[1e-6, 0], [0, 1e-6]]}})");
}

json paper_belief() {
  return json::parse(R"({"mean": [0, -1, 0, 0],
    "cov": [[0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 0.5, 0], [0, 0, 0, 0.5]]})");
}

json paper_goal() { return json::parse(R"({"state": [0, 1, 0, 0], "cov": [[0.5, 0], [0, 0.5]]})"); }

json example_plan_request() {
  json r = json::object();
  r["model"] = paper_model();
  r["belief"] = paper_belief();
  r["goal"] = paper_goal();
  r["objective"] =
      json::parse(R"({"agent": "EFE2", "control_precision": 1e-8, "wrap_angles": false})");
  r["horizon"] = 5;
  r["control_bounds"] = json::parse(R"({"lower": [-1, -1], "upper": [1, 1]})");
  r["solver"] = json::parse(
      R"({"algorithm": "LD_LBFGS", "max_evaluations": 2000, "relative_tolerance": 1e-8, "time_limit_ms": 1000})");
  return r;
}

json example_efe_request() {
  json r = json::object();
  r["model"] = paper_model();
  r["belief"] = paper_belief();
  r["goal"] = paper_goal();
  r["objective"] =
      json::parse(R"({"approximation": "ET2", "ambiguity": true, "wrap_angles": false})");
  r["controls"] = json::parse("[[0.5, 0.5], [0, 0], [0, 0], [0, 0], [-0.5, -0.5]]");
  return r;
}

json example_filter_request() {
  json r = json::object();
  r["model"] = paper_model();
  r["belief"] = paper_belief();
  r["approximation"] = "ET2";
  r["control"] = json::array({0.5, 0.5});
  r["observation"] = json::array({0.95, -1.45});
  return r;
}

// Figure 2 on a coarse grid: S_t = I, R = 1e-6 I, S* = 0.5 I.
json example_landscape_request() {
  json r = json::object();
  r["model"] = paper_model();
  r["goal"] = paper_goal();
  r["cov"] = json::parse("[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]");
  r["x"] = json::parse(R"({"min": -1.5, "max": 1.5, "n": 4})");
  r["y"] = json::parse(R"({"min": -0.8, "max": 2.2, "n": 3})");
  r["objectives"] = json::array({"EFE1", "EFE2"});
  return r;
}

json example_run_request() {
  return json::parse(R"({"name": "paper experiment", "preset": "kouw2024",
    "agents": ["EFE1", "EFE2", "EFER"], "repetitions": 100, "seed": 1})");
}

struct Examples {
  json filter_request, filter_response, efe_request, efe_response, plan_request, plan_response,
      landscape_request, landscape_response, run_request;
};

// Computed with default limits (the examples fit any sensible ones).
const Examples& examples() {
  static const Examples ex = [] {
    const Limits limits;
    Examples e;
    e.filter_request = example_filter_request();
    e.filter_response = filter(e.filter_request, limits);
    e.efe_request = example_efe_request();
    e.efe_response = efe(e.efe_request, limits);
    e.plan_request = example_plan_request();
    e.plan_response = plan(e.plan_request, limits);
    e.landscape_request = example_landscape_request();
    e.landscape_response = landscape(e.landscape_request, limits);
    e.run_request = example_run_request();
    return e;
  }();
  return ex;
}

void set_example(json& doc, const std::string& path, const std::string& status, const json& request,
                 const json* response) {
  json& op = doc["paths"][path]["post"];
  op["requestBody"]["content"]["application/json"]["example"] = request;
  if (response != nullptr) {
    op["responses"][status]["content"]["application/json"]["example"] = *response;
  }
}

}  // namespace

json openapi_document(const Limits& limits) {
  json doc = json::parse(detail::openapi_json_text());
  add_error_table(doc);
  detail::add_registries(doc);
  json& s = doc["components"]["schemas"];
  s["PlanRequest"]["properties"]["horizon"]["maximum"] = limits.max_horizon;
  s["EfeRequest"]["properties"]["controls"]["maxItems"] = limits.max_horizon;
  s["PlanRequest"]["properties"]["initial_controls"]["maxItems"] = limits.max_horizon;
  s["RunScenario"]["properties"]["horizon"]["maximum"] = limits.max_horizon;
  s["RunScenario"]["properties"]["steps"]["maximum"] = limits.max_steps;
  s["FilterRequest"]["properties"]["steps"]["maxItems"] = limits.max_steps;
  s["GridAxis"]["properties"]["n"]["maximum"] = limits.max_grid;
  s["RunRequest"]["properties"]["repetitions"]["maximum"] = limits.max_repetitions;
  if (limits.max_repetitions < 100) {
    s["RunRequest"]["properties"]["repetitions"]["default"] = limits.max_repetitions;
  }
  for (json& param : doc["paths"]["/v1/runs/{id}/trajectories"]["get"]["parameters"]) {
    if (param["name"] == "limit") {
      param["schema"]["maximum"] = kTrajectoryPageMax;
      param["schema"]["default"] = kTrajectoryPageDefault;
    }
  }
  auto& desc = doc["info"]["description"].get_ref<std::string&>();
  const detail::BodyBounds bounds = detail::body_bounds(limits);
  desc += "\n\nThis server's limits: horizon <= " + std::to_string(limits.max_horizon) +
          " (--max-horizon), repetitions <= " + std::to_string(limits.max_repetitions) +
          " (--max-repetitions), grid <= " + std::to_string(limits.max_grid) + " x " +
          std::to_string(limits.max_grid) +
          " (--max-grid), steps <= " + std::to_string(limits.max_steps) +
          " (--max-steps), body <= " + std::to_string(limits.max_body) +
          " bytes (--max-body, 413 beyond), nesting <= " + std::to_string(limits.max_depth) +
          " levels (400 beyond), arrays and objects <= " + std::to_string(bounds.entries) +
          " entries, values in a body <= " + std::to_string(bounds.values) +
          ", strings <= " + std::to_string(bounds.string_bytes) +
          " bytes. Going past a limit is 422 "
          "`limit_exceeded`.";

  const Examples& ex = examples();
  set_example(doc, "/v1/filter", "200", ex.filter_request, &ex.filter_response);
  set_example(doc, "/v1/efe", "200", ex.efe_request, &ex.efe_response);
  set_example(doc, "/v1/plan", "200", ex.plan_request, &ex.plan_response);
  set_example(doc, "/v1/landscape", "200", ex.landscape_request, &ex.landscape_response);
  set_example(doc, "/v1/runs", "202", ex.run_request, nullptr);
  doc["paths"]["/v1/runs"]["post"]["responses"]["202"]["content"]["application/json"]["example"] =
      json::parse(R"({"id": "1", "status": "queued"})");
  doc["paths"]["/v1/version"]["get"]["responses"]["200"]["content"]["application/json"]["example"] =
      version_info();
  return doc;
}

}  // namespace efeplan::api
