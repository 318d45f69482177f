// Static file resolution, configuration and metrics rendering.
#include <gtest/gtest.h>
#include <sched.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <map>

#include "efeplan/server/config.hpp"
#include "efeplan/server/metrics.hpp"
#include "efeplan/server/static_files.hpp"

namespace fs = std::filesystem;
using efeplan::server::Config;
using efeplan::server::Metrics;
using efeplan::server::parse_config;
using efeplan::server::StaticFiles;

namespace {

class TempDir {
 public:
  TempDir() {
    std::string tmpl = (fs::temp_directory_path() / "efeplan-core-XXXXXX").string();
    if (mkdtemp(tmpl.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
    path_ = tmpl;
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  [[nodiscard]] const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

void write(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream(p) << text;
}

}  // namespace

TEST(StaticFiles, ServesOnlyFilesUnderTheRoot) {
  TempDir dir;
  const fs::path root = dir.path() / "webroot";
  write(root / "index.html", "<html></html>");
  write(root / "js" / "app.js", "x");
  write(root / ".secret", "s");
  write(dir.path() / "webroot-evil" / "x.txt", "evil");
  write(dir.path() / "outside.txt", "outside");
  fs::create_directory_symlink(dir.path(), root / "escape");
  fs::create_symlink(root / "js" / "app.js", root / "alias.js");

  StaticFiles files(root);
  ASSERT_TRUE(files.available());
  EXPECT_EQ(files.resolve("/").value(), fs::canonical(root / "index.html"));
  EXPECT_EQ(files.resolve("/index.html").value(), fs::canonical(root / "index.html"));
  EXPECT_EQ(files.resolve("/js/app.js").value(), fs::canonical(root / "js" / "app.js"));
  // A symlink that stays inside is fine.
  EXPECT_TRUE(files.resolve("/alias.js"));

  for (const std::string& bad : std::vector<std::string>{
           "/js/", "/js", "/../outside.txt", "/js/../../outside.txt", "/./index.html",
           "/../webroot-evil/x.txt", "/escape/outside.txt", "/.secret", "//etc/passwd",
           "/js\\..\\..\\outside.txt", "/nope.html", "index.html", "",
           std::string("/index.html\0.png", 16), "/js/app.js/", "/c:/windows"}) {
    EXPECT_FALSE(files.resolve(bad)) << bad;
  }
}

TEST(StaticFiles, MissingRootServesNothing) {
  StaticFiles files("/nonexistent/efeplan/web");
  EXPECT_FALSE(files.available());
  EXPECT_FALSE(files.resolve("/"));
}

TEST(StaticFiles, ContentTypes) {
  const std::map<std::string, std::string> expected = {
      {"a.html", "text/html; charset=utf-8"},
      {"a.js", "text/javascript; charset=utf-8"},
      {"a.mjs", "text/javascript; charset=utf-8"},
      {"a.css", "text/css; charset=utf-8"},
      {"a.json", "application/json"},
      {"a.svg", "image/svg+xml"},
      {"a.png", "image/png"},
      {"favicon.ico", "image/x-icon"},
      {"a.js.map", "application/json"},
      {"f.woff2", "font/woff2"},
      {"A.HTML", "text/html; charset=utf-8"},
      {"noext", "application/octet-stream"},
  };
  for (const auto& [name, type] : expected) {
    EXPECT_EQ(StaticFiles::content_type(name), type) << name;
  }
}

TEST(Config, DefaultsEnvironmentAndFlags) {
  auto no_env = [](const char*) -> std::optional<std::string> { return std::nullopt; };
  auto r = parse_config({}, no_env);
  ASSERT_TRUE(r.config);
  EXPECT_EQ(r.config->host, "127.0.0.1");
  EXPECT_EQ(r.config->port, 8080);
  EXPECT_EQ(r.config->db, "./data/efeplan.db");
  EXPECT_EQ(r.config->max_horizon, 50);
  EXPECT_EQ(r.config->max_repetitions, 1000);
  EXPECT_EQ(r.config->max_grid, 250);
  EXPECT_EQ(r.config->max_steps, 500);
  EXPECT_EQ(r.config->max_body, 1U << 20);
  EXPECT_FALSE(r.config->web_root.empty());

  std::map<std::string, std::string> env = {
      {"EFEPLAN_PORT", "9000"}, {"EFEPLAN_DB", "/tmp/x.db"}, {"EFEPLAN_API_KEY", "k"}};
  auto from_env = [&](const char* name) -> std::optional<std::string> {
    auto it = env.find(name);
    if (it == env.end()) return std::nullopt;
    return it->second;
  };
  r = parse_config({"--port", "0", "--max-horizon=7", "--no-access-log"}, from_env);
  ASSERT_TRUE(r.config);
  EXPECT_EQ(r.config->port, 0);  // the flag wins
  EXPECT_EQ(r.config->db, "/tmp/x.db");
  EXPECT_EQ(r.config->api_key, "k");
  EXPECT_EQ(r.config->max_horizon, 7);
  EXPECT_FALSE(r.config->access_log);
  // The key is never printed.
  EXPECT_EQ(efeplan::server::describe(*r.config).find("k\n"), std::string::npos);
}

// The default --max-inflight is the CPUs the affinity mask allows, so a
// server started under taskset or in a cpuset container admits one compute
// request per CPU it may really use.
TEST(Config, MaxInflightFollowsTheAffinityMask) {
  auto no_env = [](const char*) -> std::optional<std::string> { return std::nullopt; };
  cpu_set_t before;
  ASSERT_EQ(sched_getaffinity(0, sizeof(before), &before), 0);
  const int allowed = CPU_COUNT(&before);
  auto r = parse_config({}, no_env);
  ASSERT_TRUE(r.config);
  EXPECT_EQ(r.config->max_inflight, allowed);
  EXPECT_EQ(r.config->max_queued, -1);  // no count limit: admission by queueing delay

  int first = 0;
  while (!CPU_ISSET(first, &before)) ++first;
  cpu_set_t one;
  CPU_ZERO(&one);
  CPU_SET(first, &one);
  ASSERT_EQ(sched_setaffinity(0, sizeof(one), &one), 0);
  r = parse_config({}, no_env);
  ASSERT_EQ(sched_setaffinity(0, sizeof(before), &before), 0);
  ASSERT_TRUE(r.config);
  EXPECT_EQ(r.config->max_inflight, 1);
  EXPECT_EQ(efeplan::server::usable_cpus(), allowed);
}

TEST(Config, AdmissionAndHostFlags) {
  auto no_env = [](const char*) -> std::optional<std::string> { return std::nullopt; };
  auto r = parse_config({}, no_env);
  ASSERT_TRUE(r.config);
  EXPECT_EQ(r.config->queue_target_ms, 200);
  EXPECT_EQ(r.config->queue_interval_ms, 500);
  r = parse_config({"--queue-target-ms", "7", "--queue-interval-ms", "250", "--max-queued", "3",
                    "--allowed-hosts", " Efeplan.Example ,b.example,,", "--allowed-origins",
                    "http://dash.example:8080"},
                   no_env);
  ASSERT_TRUE(r.config);
  EXPECT_EQ(r.config->queue_target_ms, 7);
  EXPECT_EQ(r.config->queue_interval_ms, 250);
  EXPECT_EQ(r.config->max_queued, 3);
  EXPECT_EQ(efeplan::server::split_list(r.config->allowed_hosts),
            (std::vector<std::string>{"efeplan.example", "b.example"}));
  EXPECT_EQ(efeplan::server::split_list(r.config->allowed_origins),
            (std::vector<std::string>{"http://dash.example:8080"}));
  EXPECT_FALSE(parse_config({"--queue-target-ms", "0"}, no_env).config);
}

TEST(Config, RejectsBadValues) {
  auto no_env = [](const char*) -> std::optional<std::string> { return std::nullopt; };
  for (const auto& args : std::vector<std::vector<std::string>>{{"--port", "70000"},
                                                                {"--port", "12x"},
                                                                {"--threads", "0"},
                                                                {"--bogus"},
                                                                {"--port"},
                                                                {"stray"},
                                                                {"--max-body", "-1"}}) {
    auto r = parse_config(args, no_env);
    EXPECT_FALSE(r.config) << args[0];
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_FALSE(r.output.empty());
  }
  auto env = [](const char* name) -> std::optional<std::string> {
    if (std::string(name) == "EFEPLAN_PORT") return "eighty";
    return std::nullopt;
  };
  EXPECT_FALSE(parse_config({}, env).config);
}

TEST(Config, HelpListsEveryFlag) {
  auto no_env = [](const char*) -> std::optional<std::string> { return std::nullopt; };
  auto r = parse_config({"--help"}, no_env);
  EXPECT_FALSE(r.config);
  EXPECT_EQ(r.exit_code, 0);
  for (const char* flag :
       {"--host", "--port", "--db", "--web-root", "--api-key", "--threads", "--workers",
        "--max-horizon", "--max-repetitions", "--max-grid", "--max-steps", "--max-body",
        "--queue-size", "EFEPLAN_PORT", "EFEPLAN_API_KEY"}) {
    EXPECT_NE(r.output.find(flag), std::string::npos) << flag;
  }
}

TEST(Metrics, RendersPrometheusText) {
  Metrics m;
  m.observe_request("/v1/plan", "POST", 200, 0.0007);
  m.observe_request("/v1/plan", "POST", 200, 0.003);
  m.observe_request("/v1/plan", "POST", 422, 0.0001);
  m.observe_planner("/v1/plan", 0.0005);
  const std::string text = m.render({{"efeplan_runs", "Runs by status.", "status=\"done\"", 3},
                                     {"efeplan_runs", "Runs by status.", "status=\"queued\"", 1},
                                     {"efeplan_run_queue_depth", "Waiting runs.", "", 0}});
  EXPECT_NE(text.find("efeplan_http_requests_total{route=\"/v1/plan\",method=\"POST\","
                      "status=\"200\"} 2"),
            std::string::npos);
  EXPECT_NE(text.find("status=\"422\"} 1"), std::string::npos);
  EXPECT_NE(text.find("efeplan_http_request_duration_seconds_bucket{route=\"/v1/plan\","
                      "le=\"0.00025\"} 1"),
            std::string::npos);
  EXPECT_NE(text.find("le=\"0.001\"} 2"), std::string::npos);
  EXPECT_NE(text.find("le=\"+Inf\"} 3"), std::string::npos);
  EXPECT_NE(text.find("efeplan_http_request_duration_seconds_count{route=\"/v1/plan\"} 3"),
            std::string::npos);
  EXPECT_NE(text.find("efeplan_planner_seconds_count{route=\"/v1/plan\"} 1"), std::string::npos);
  EXPECT_NE(text.find("efeplan_runs{status=\"done\"} 3"), std::string::npos);
  EXPECT_NE(text.find("efeplan_run_queue_depth 0"), std::string::npos);
  // One HELP/TYPE block per metric name.
  size_t n = 0;
  for (size_t p = text.find("# TYPE efeplan_runs gauge"); p != std::string::npos;
       p = text.find("# TYPE efeplan_runs gauge", p + 1)) {
    ++n;
  }
  EXPECT_EQ(n, 1U);
  EXPECT_EQ(m.requests("/v1/plan", 200), 2U);
}
