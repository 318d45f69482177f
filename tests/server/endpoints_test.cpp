// Every stateless endpoint of the real server, checked against direct calls
// of the api layer and, for the filter, against the Kalman filter in closed
// form; errors, routing, static files, metrics and the access log.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <future>
#include <thread>

#include "harness.hpp"

namespace efeplan::test {
namespace {

class Endpoints : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    const fs::path web = dir_->path() / "webroot";
    write_file(web / "index.html", "<!doctype html><title>efeplan</title>");
    // What the server may send: everything below, whatever it holds.
    write_file(web / "static-files.txt", "*\njs/*\ncss/*\n");
    write_file(web / "js" / "app.js", "console.log('efeplan');");
    write_file(web / "js" / "app.mjs", "export const x = 1;");
    write_file(web / "js" / "app.js.map", "{}");
    write_file(web / "css" / "site.css", "body{}");
    write_file(web / "data.json", "{\"a\":1}");
    write_file(web / "icon.svg", "<svg/>");
    write_file(web / "img.png", std::string("\x89PNG\r\n\x1a\n", 8));
    write_file(web / "favicon.ico", "ico");
    write_file(web / "font.woff2", "wOF2");
    write_file(web / ".hidden", "hidden");
    write_file(dir_->path() / "secret.txt", "top secret");
    write_file(dir_->path() / "webroot-evil" / "secret.txt", "evil secret");
    fs::create_directory_symlink(dir_->path(), web / "link-out");
    server_ =
        new ServerProcess(dir_->path(), {"--db", (dir_->path() / "db" / "efeplan.db").string(),
                                         "--web-root", web.string(), "--max-body", "200000",
                                         // 32 plans at once below: all admitted, none refused
                                         // (tests/server/front_door_test.cpp checks refusals).
                                         "--max-queued", "64"});
    server_->start();
  }
  static void TearDownTestSuite() {
    if (server_ != nullptr) {
      EXPECT_EQ(server_->stop(SIGTERM), 0);
    }
    delete server_;
    delete dir_;
    server_ = nullptr;
    dir_ = nullptr;
  }

  static httplib::Result post(const std::string& path, const json& body) {
    auto c = server_->client();
    return c.Post(path.c_str(), api::dump(body), "application/json");
  }

  static TempDir* dir_;
  static ServerProcess* server_;
};

TempDir* Endpoints::dir_ = nullptr;
ServerProcess* Endpoints::server_ = nullptr;

const api::Limits kLimits = [] {
  api::Limits l;
  l.max_body = 200000;
  return l;
}();

void expect_error(const httplib::Result& r, int status, const std::string& code = "") {
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, status) << r->body;
  EXPECT_EQ(r->get_header_value("Content-Type"), "application/json");
  EXPECT_FALSE(r->has_header("EXCEPTION_WHAT"));
  const json j = body_json(r);
  ASSERT_TRUE(j.contains("error")) << r->body;
  EXPECT_TRUE(j["error"]["code"].is_string());
  EXPECT_TRUE(j["error"]["message"].is_string());
  if (!code.empty()) {
    EXPECT_EQ(j["error"]["code"], code) << r->body;
  }
}

TEST_F(Endpoints, Healthz) {
  auto r = server_->client().Get("/healthz");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(body_json(r), json::parse(R"({"status":"ok"})"));
  EXPECT_FALSE(r->get_header_value("X-Request-Id").empty());
}

TEST_F(Endpoints, VersionAndOpenApi) {
  auto v = server_->client().Get("/v1/version");
  ASSERT_TRUE(v);
  EXPECT_EQ(v->status, 200);
  const json version = body_json(v);
  EXPECT_EQ(version["name"], "efeplan");
  EXPECT_TRUE(version["version"].is_string());

  auto o = server_->client().Get("/v1/openapi.json");
  ASSERT_TRUE(o);
  EXPECT_EQ(o->status, 200);
  EXPECT_EQ(o->get_header_value("Content-Type"), "application/json");
  const json doc = body_json(o);
  // The document's examples are computed (the plan example carries its
  // solver time), so compare without the timing fields.
  EXPECT_EQ(without_timing(doc), without_timing(api::openapi_document(kLimits)));
  EXPECT_EQ(doc["openapi"].get<std::string>().substr(0, 2), "3.");
  for (const char* path : {"/healthz", "/v1/version", "/v1/openapi.json", "/v1/filter", "/v1/efe",
                           "/v1/plan", "/v1/landscape", "/v1/runs"}) {
    EXPECT_TRUE(doc["paths"].contains(path)) << path;
  }
}

TEST_F(Endpoints, PlanMatchesTheApiLayer) {
  const json request = plan_request();
  auto r = post("/v1/plan", request);
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  const json got = body_json(r);
  const json direct = api::plan(api::parse_body(api::dump(request), kLimits), kLimits);
  EXPECT_EQ(without_timing(got), without_timing(direct));
  ASSERT_EQ(got["controls"].size(), 5U);
  EXPECT_TRUE(got["solver"]["time_ms"].is_number());
  // The planner's share is reported for the overhead measurement.
  EXPECT_NE(r->get_header_value("Server-Timing").find("planner;dur="), std::string::npos);
}

TEST_F(Endpoints, EfeMatchesTheApiLayerAndIsByteIdentical) {
  const json request = efe_request();
  auto a = post("/v1/efe", request);
  auto b = post("/v1/efe", request);
  ASSERT_TRUE(a && b);
  ASSERT_EQ(a->status, 200) << a->body;
  EXPECT_EQ(a->body, b->body);  // the same request twice: the same bytes
  const json direct = api::efe(api::parse_body(api::dump(request), kLimits), kLimits);
  EXPECT_EQ(a->body, api::dump(direct));
  const json got = body_json(a);
  EXPECT_EQ(got["gradient"].size(), 5U);
  EXPECT_EQ(got["steps"].size(), 5U);
}

TEST_F(Endpoints, LandscapeMatchesTheApiLayer) {
  const json request = landscape_request();
  auto a = post("/v1/landscape", request);
  auto b = post("/v1/landscape", request);
  ASSERT_TRUE(a && b);
  ASSERT_EQ(a->status, 200) << a->body;
  EXPECT_EQ(a->body, b->body);
  const json direct = api::landscape(api::parse_body(api::dump(request), kLimits), kLimits);
  EXPECT_EQ(a->body, api::dump(direct));
  const json got = body_json(a);
  for (const char* name : {"EFE1", "EFER", "EFE2", "EFEU"}) {
    ASSERT_TRUE(got["minimizers"].contains(name)) << name;
    EXPECT_TRUE(got["minimizers"][name]["value"].is_number());
    EXPECT_EQ(got["values"][name].size(), 31U);
  }
}

TEST_F(Endpoints, FilterMatchesTheApiLayer) {
  const json request = filter_request();
  auto a = post("/v1/filter", request);
  auto b = post("/v1/filter", request);
  ASSERT_TRUE(a && b);
  ASSERT_EQ(a->status, 200) << a->body;
  EXPECT_EQ(a->body, b->body);
  const json direct = api::filter(api::parse_body(api::dump(request), kLimits), kLimits);
  EXPECT_EQ(a->body, api::dump(direct));
  EXPECT_EQ(body_json(a)["steps"].size(), 2U);
}

// With a linear position sensor every approximation is exact: the served
// posterior must be the Kalman filter's, computed here in closed form.
TEST_F(Endpoints, FilterWithALinearSensorIsTheKalmanFilter) {
  const json request = json::parse(R"({
    "model": {"dynamics": {"A": [[1, 0], [0, 1]], "B": [[0.5, 0], [0, 0.5]],
                           "Q": [[0.01, 0], [0, 0.02]]},
              "sensor": {"type": "position", "R": [[0.1, 0.01], [0.01, 0.2]]}},
    "belief": {"mean": [1, -2], "cov": [[0.5, 0.1], [0.1, 0.4]]},
    "approximation": "ET2",
    "control": [0.2, -0.4], "observation": [1.3, -2.1]})");
  auto r = post("/v1/filter", request);
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  const json got = body_json(r);

  Eigen::Matrix2d A = Eigen::Matrix2d::Identity(), B = 0.5 * Eigen::Matrix2d::Identity(), Q, R, S0;
  Q << 0.01, 0, 0, 0.02;
  R << 0.1, 0.01, 0.01, 0.2;
  S0 << 0.5, 0.1, 0.1, 0.4;
  const Eigen::Vector2d m0(1, -2), u(0.2, -0.4), y(1.3, -2.1);
  const Eigen::Vector2d mp = A * m0 + B * u;
  const Eigen::Matrix2d Sp = A * S0 * A.transpose() + Q;
  const Eigen::Matrix2d K = Sp * (Sp + R).inverse();
  const Eigen::Vector2d m = mp + K * (y - mp);
  const Eigen::Matrix2d S = (Eigen::Matrix2d::Identity() - K) * Sp;

  const json& post_belief = got["posterior"];
  for (int i = 0; i < 2; ++i) {
    EXPECT_NEAR(post_belief["mean"][i].get<double>(), m(i), 1e-12);
    EXPECT_NEAR(got["steps"][0]["predicted"]["mean"][i].get<double>(), mp(i), 1e-12);
    for (int j = 0; j < 2; ++j) {
      EXPECT_NEAR(post_belief["cov"][i][j].get<double>(), S(i, j), 1e-12);
      EXPECT_NEAR(got["steps"][0]["predicted"]["cov"][i][j].get<double>(), Sp(i, j), 1e-12);
    }
  }
}

TEST_F(Endpoints, ConcurrentPlansMatchSequentialOnes) {
  constexpr int kDistinct = 4, kConcurrent = 32;
  std::vector<std::string> bodies;
  std::vector<json> sequential;
  for (int i = 0; i < kDistinct; ++i) {
    bodies.push_back(api::dump(plan_request(-1.0 - 0.1 * i)));
    auto c = server_->client();
    auto r = c.Post("/v1/plan", bodies.back(), "application/json");
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << r->body;
    sequential.push_back(without_timing(body_json(r)));
  }
  std::vector<std::future<std::pair<int, std::string>>> futures;
  for (int i = 0; i < kConcurrent; ++i) {
    futures.push_back(std::async(std::launch::async, [&, i] {
      auto c = server_->client();
      auto r = c.Post("/v1/plan", bodies[static_cast<size_t>(i % kDistinct)], "application/json");
      if (!r) return std::pair<int, std::string>{-1, httplib::to_string(r.error())};
      return std::pair<int, std::string>{r->status, r->body};
    }));
  }
  for (int i = 0; i < kConcurrent; ++i) {
    const auto [status, body] = futures[static_cast<size_t>(i)].get();
    ASSERT_EQ(status, 200) << body;
    EXPECT_EQ(without_timing(json::parse(body)), sequential[static_cast<size_t>(i % kDistinct)])
        << "request " << i;
  }
}

TEST_F(Endpoints, BadBodies) {
  auto c = server_->client();
  expect_error(c.Post("/v1/plan", "{not json", "application/json"), 400, "invalid_json");
  expect_error(c.Post("/v1/plan", "[1, 2]", "application/json"), 400, "not_an_object");
  expect_error(
      c.Post("/v1/plan", std::string(100, '[') + std::string(100, ']'), "application/json"), 400);
  expect_error(c.Post("/v1/plan", "", "application/json"), 400);
  // A contract violation names the offending field.
  json bad = plan_request();
  bad["belief"]["cov"][0][1] = 0.3;  // not symmetric
  auto r = post("/v1/plan", bad);
  expect_error(r, 422);
  EXPECT_EQ(body_json(r)["error"]["path"].get<std::string>().rfind("/belief/cov", 0), 0U)
      << r->body;
  bad = plan_request();
  bad["horizon"] = 51;  // over --max-horizon
  expect_error(post("/v1/plan", bad), 422);
  // Over --max-body (200000 here): 413, both with a declared length and chunked.
  const std::string huge = "{\"pad\": \"" + std::string(300000, 'x') + "\"}";
  expect_error(c.Post("/v1/plan", huge, "application/json"), 413, "body_too_large");
  const auto chunked =
      raw_request(server_->port(),
                  "POST /v1/plan HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n"
                  "Content-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n"
                  "30d41\r\n" +
                      std::string(200001, ' ') + "\r\n0\r\n\r\n");
  EXPECT_EQ(chunked.status, 413) << chunked.head;
}

TEST_F(Endpoints, RoutingErrorsAreJson) {
  auto c = server_->client();
  expect_error(c.Get("/v1/nope"), 404, "not_found");
  expect_error(c.Post("/v1/nope", "{}", "application/json"), 404, "not_found");
  auto r = c.Get("/v1/plan");
  expect_error(r, 405, "method_not_allowed");
  EXPECT_EQ(r->get_header_value("Allow"), "POST");
  r = c.Delete("/v1/runs");
  expect_error(r, 405);
  EXPECT_EQ(r->get_header_value("Allow"), "GET, HEAD, POST");
  expect_error(c.Put("/v1/filter", "{}", "application/json"), 405);
  expect_error(c.Post("/healthz", "{}", "application/json"), 405);
  expect_error(c.Post("/index.html", "{}", "application/json"), 405);
  expect_error(c.Get("/v1/runs/does-not-exist"), 404, "not_found");
  expect_error(c.Get("/v1/runs/does-not-exist/trajectories"), 404, "not_found");
  expect_error(c.Delete("/v1/runs/does-not-exist"), 404, "not_found");
  const auto malformed = raw_request(server_->port(), "GARBAGE\r\n\r\n");
  EXPECT_EQ(malformed.status, 400);
}

TEST_F(Endpoints, RunQueriesAreValidated) {
  auto c = server_->client();
  for (const char* q : {"/v1/runs?limit=0", "/v1/runs?limit=abc", "/v1/runs?offset=-1",
                        "/v1/runs?limit=3.7", "/v1/runs?limit=101", "/v1/runs?limit=1&limit=2"}) {
    expect_error(c.Get(q), 422);
  }
  auto r = c.Get("/v1/runs?limit=5&offset=0");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  const json j = body_json(r);
  EXPECT_TRUE(j["runs"].is_array());
  EXPECT_EQ(j["limit"], 5);
}

TEST_F(Endpoints, StaticFilesWithContentTypes) {
  auto c = server_->client();
  const std::vector<std::pair<std::string, std::string>> files = {
      {"/", "text/html; charset=utf-8"},
      {"/index.html", "text/html; charset=utf-8"},
      {"/js/app.js", "text/javascript; charset=utf-8"},
      {"/js/app.mjs", "text/javascript; charset=utf-8"},
      {"/js/app.js.map", "application/json"},
      {"/css/site.css", "text/css; charset=utf-8"},
      {"/data.json", "application/json"},
      {"/icon.svg", "image/svg+xml"},
      {"/img.png", "image/png"},
      {"/favicon.ico", "image/x-icon"},
      {"/font.woff2", "font/woff2"},
  };
  for (const auto& [path, type] : files) {
    auto r = c.Get(path.c_str());
    ASSERT_TRUE(r) << path;
    EXPECT_EQ(r->status, 200) << path;
    EXPECT_EQ(r->get_header_value("Content-Type"), type) << path;
  }
  auto r = c.Get("/img.png");
  EXPECT_EQ(r->body, std::string("\x89PNG\r\n\x1a\n", 8));
  auto head = c.Head("/");
  ASSERT_TRUE(head);
  EXPECT_EQ(head->status, 200);
  EXPECT_TRUE(head->body.empty());
}

TEST_F(Endpoints, StaticTraversalIsRefused) {
  for (const std::string target :
       {"/../secret.txt", "/%2e%2e/secret.txt", "/%2E%2E/secret.txt", "/..%2fsecret.txt",
        "/%2e%2e%2fsecret.txt", "/js/../../secret.txt", "/js/%2e%2e/%2e%2e/secret.txt",
        "/..%5csecret.txt", "/%00", "/index.html%00.png", "/../webroot-evil/secret.txt",
        "/%2e%2e/webroot-evil/secret.txt", "/.hidden", "/link-out/secret.txt", "//secret.txt",
        "/nothing-here.js", "/%252e%252e/secret.txt", "/js/app.js/"}) {
    const auto r = raw_request(
        server_->port(), "GET " + target + " HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n");
    EXPECT_EQ(r.status, 404) << target << "\n" << r.head;
    EXPECT_EQ(r.body.find("secret"), std::string::npos) << target;
  }
}

TEST_F(Endpoints, MetricsAndAccessLog) {
  auto c = server_->client();
  auto plan = post("/v1/plan", plan_request());
  ASSERT_TRUE(plan);
  const std::string id = plan->get_header_value("X-Request-Id");
  ASSERT_FALSE(id.empty());
  // A request is counted once its response is written, so the scrape right
  // after it may not show it yet: poll (bounded).
  std::string text;
  EXPECT_TRUE(eventually([&] {
    auto m = c.Get("/metrics");
    if (!m || m->status != 200) return false;
    EXPECT_EQ(m->get_header_value("Content-Type").rfind("text/plain", 0), 0U);
    text = m->body;
    return text.find(
               "efeplan_http_requests_total{route=\"/v1/plan\",method=\"POST\","
               "status=\"200\"}") != std::string::npos;
  }));
  for (const char* needle :
       {"efeplan_http_requests_total{route=\"/v1/plan\",method=\"POST\",status=\"200\"}",
        "# TYPE efeplan_http_request_duration_seconds histogram",
        "efeplan_http_request_duration_seconds_bucket{route=\"/v1/plan\",le=\"+Inf\"}",
        "efeplan_planner_seconds_count{route=\"/v1/plan\"}", "efeplan_runs{status=\"done\"}",
        "efeplan_run_queue_depth ", "efeplan_process_resident_memory_bytes "}) {
    EXPECT_NE(text.find(needle), std::string::npos) << needle;
  }
  // One access line per request, with its id.
  EXPECT_TRUE(eventually([&] {
    return server_->stderr_text().find(
               "access id=" + id + " method=POST path=/v1/plan status=200") != std::string::npos;
  }));
}

}  // namespace
}  // namespace efeplan::test
