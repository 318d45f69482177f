// The server under stress of its environment: kill -9 during a run, SIGTERM
// with work in flight, the API key, configuration by environment, a web root
// without a dashboard, --help.
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <chrono>
#include <cstdio>

#include "harness.hpp"

namespace efeplan::test {
namespace {

using namespace std::chrono_literals;

json long_run() {
  return json::parse(R"({"name": "long", "preset": "kouw2024",
    "agents": ["EFE1", "EFE2", "EFER"], "repetitions": 1000, "seed": 3})");
}

json short_run() {
  return json::parse(R"({"name": "short", "preset": "kouw2024", "scenario": {"steps": 4},
    "agents": ["EFE1"], "repetitions": 2, "seed": 5})");
}

std::string submit(const ServerProcess& s, const json& request) {
  auto c = s.client();
  auto r = c.Post("/v1/runs", api::dump(request), "application/json");
  EXPECT_TRUE(r && r->status == 202) << (r ? r->body : "no response");
  return r ? body_json(r).value("id", std::string()) : "";
}

json get_run(const ServerProcess& s, const std::string& id) {
  auto c = s.client();
  auto r = c.Get(("/v1/runs/" + id).c_str());
  EXPECT_TRUE(r && r->status == 200) << (r ? r->body : "no response");
  return r ? body_json(r) : json();
}

// Runs a query on its own connection, as another process would.
std::vector<std::string> sql_column(const fs::path& db, const std::string& sql,
                                    const std::string& param = "") {
  sqlite3* h = nullptr;
  std::vector<std::string> out;
  if (sqlite3_open_v2(db.c_str(), &h, SQLITE_OPEN_READWRITE, nullptr) != SQLITE_OK) {
    ADD_FAILURE() << "cannot open " << db;
    sqlite3_close(h);
    return out;
  }
  sqlite3_busy_timeout(h, 5000);
  sqlite3_stmt* s = nullptr;
  if (sqlite3_prepare_v2(h, sql.c_str(), -1, &s, nullptr) != SQLITE_OK) {
    ADD_FAILURE() << sqlite3_errmsg(h);
  } else {
    if (!param.empty()) sqlite3_bind_text(s, 1, param.c_str(), -1, SQLITE_TRANSIENT);
    while (sqlite3_step(s) == SQLITE_ROW) {
      const auto* t = sqlite3_column_text(s, 0);
      out.emplace_back(t != nullptr ? reinterpret_cast<const char*>(t) : "");
    }
  }
  sqlite3_finalize(s);
  sqlite3_close(h);
  return out;
}

std::vector<std::string> args_for(const TempDir& dir, const fs::path& db) {
  return {"--db", db.string(), "--web-root", (dir.path() / "web").string(), "--workers", "1"};
}

TEST(Robustness, KillNineDuringARunKeepsCompletedTrials) {
  TempDir dir;
  const fs::path db = dir.path() / "db" / "runs.db";
  ServerProcess server(dir.path(), args_for(dir, db));
  server.start();
  const std::string id = submit(server, long_run());
  ASSERT_TRUE(eventually([&] { return get_run(server, id)["progress"]["completed"] >= 3; }));
  server.kill9();

  // The file is sound and every stored trial is whole.
  EXPECT_EQ(sql_column(db, "PRAGMA integrity_check"), std::vector<std::string>{"ok"});
  const auto stored = sql_column(
      db, "SELECT COUNT(*) FROM trials t JOIN runs r ON r.seq = t.run_seq WHERE r.id = ?1", id);
  ASSERT_EQ(stored.size(), 1U);
  const int n = std::stoi(stored[0]);
  EXPECT_GE(n, 3);
  EXPECT_EQ(sql_column(db, "SELECT completed FROM runs WHERE id = ?1", id),
            std::vector<std::string>{std::to_string(n)});
  EXPECT_EQ(sql_column(db, "SELECT status FROM runs WHERE id = ?1", id),
            std::vector<std::string>{"running"});

  server.start();
  const json run = get_run(server, id);
  EXPECT_EQ(run["status"], "failed");
  EXPECT_EQ(run["error"], "interrupted");
  EXPECT_EQ(run["progress"]["completed"], n);
  EXPECT_LT(n, run["progress"]["total"].get<int>());
  auto c = server.client();
  auto t = c.Get(("/v1/runs/" + id + "/trajectories?limit=200").c_str());
  ASSERT_TRUE(t);
  ASSERT_EQ(t->status, 200);
  const json traj = body_json(t);
  ASSERT_EQ(traj["trajectories"].size(), static_cast<size_t>(n));
  for (const json& e : traj["trajectories"]) {
    EXPECT_EQ(e["true_states"].size(), 31U);
    EXPECT_EQ(e["controls"].size(), 30U);
    EXPECT_EQ(e["completed_steps"], 30);
  }
  EXPECT_EQ(sql_column(db, "PRAGMA integrity_check"), std::vector<std::string>{"ok"});
}

TEST(Robustness, SigtermInterruptsRunningAndKeepsQueuedRuns) {
  TempDir dir;
  const fs::path db = dir.path() / "db" / "runs.db";
  ServerProcess server(dir.path(), args_for(dir, db));
  server.start();
  const std::string running = submit(server, long_run());
  ASSERT_TRUE(eventually([&] { return get_run(server, running)["status"] == "running"; }));
  const std::string queued = submit(server, short_run());
  EXPECT_EQ(get_run(server, queued)["status"], "queued");

  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(server.stop(SIGTERM), 0);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 5s);
  EXPECT_NE(server.stderr_text().find("stopped"), std::string::npos);
  // Closed cleanly: the WAL was checkpointed into the database.
  EXPECT_FALSE(fs::exists(db.string() + "-wal") && fs::file_size(db.string() + "-wal") > 0);
  EXPECT_EQ(sql_column(db, "PRAGMA integrity_check"), std::vector<std::string>{"ok"});
  EXPECT_EQ(sql_column(db, "SELECT status || '/' || reason FROM runs WHERE id = ?1", running),
            std::vector<std::string>{"failed/interrupted"});
  EXPECT_EQ(sql_column(db, "SELECT status FROM runs WHERE id = ?1", queued),
            std::vector<std::string>{"queued"});

  // The queued run resumes at the next start.
  server.start();
  json run;
  ASSERT_TRUE(eventually([&] {
    run = get_run(server, queued);
    return run["status"] == "done" || run["status"] == "failed";
  }));
  EXPECT_EQ(run["status"], "done") << run.dump();
  EXPECT_EQ(get_run(server, running)["error"], "interrupted");
  EXPECT_EQ(server.stop(SIGINT), 0);
}

TEST(Robustness, ApiKeyIsEnforcedOnV1Only) {
  TempDir dir;
  write_file(dir.path() / "web" / "index.html", "<html></html>");
  write_file(dir.path() / "web" / "static-files.txt", "index.html\n");
  const std::string key = "s3cr3t-key-for-test";
  // Given through the environment, as a deployment would.
  ServerProcess server(
      dir.path(),
      {"--db", (dir.path() / "runs.db").string(), "--web-root", (dir.path() / "web").string()},
      {{"EFEPLAN_API_KEY", key}});
  server.start();
  auto anon = server.client();
  auto r = anon.Get("/v1/version");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);
  EXPECT_EQ(body_json(r)["error"]["code"], "unauthorized");
  EXPECT_NE(r->get_header_value("WWW-Authenticate").find("Bearer"), std::string::npos);
  r = anon.Post("/v1/plan", api::dump(plan_request()), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);
  r = anon.Get("/v1/no-such-route");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);  // routes are not revealed without the key
  auto wrong = server.client("not-the-key");
  r = wrong.Get("/v1/runs");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);
  auto prefix = server.client(key.substr(0, key.size() - 1));
  r = prefix.Get("/v1/runs");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);

  auto good = server.client(key);
  r = good.Get("/v1/version");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  r = good.Post("/v1/plan", api::dump(plan_request()), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;

  // Health and the dashboard's files stay open.
  r = anon.Get("/healthz");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  r = anon.Get("/");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);

  // The key is never printed or logged.
  EXPECT_EQ(server.stdout_text().find(key), std::string::npos);
  EXPECT_EQ(server.stderr_text().find(key), std::string::npos);
  EXPECT_EQ(server.stop(SIGTERM), 0);
  EXPECT_EQ(server.stderr_text().find(key), std::string::npos);
}

TEST(Robustness, WebRootWithoutDashboardAnswers404Json) {
  TempDir dir;
  fs::create_directories(dir.path() / "empty-web");
  ServerProcess server(dir.path(), {"--db", (dir.path() / "runs.db").string(), "--web-root",
                                    (dir.path() / "empty-web").string()});
  server.start();
  auto c = server.client();
  auto r = c.Get("/");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
  EXPECT_EQ(r->get_header_value("Content-Type"), "application/json");
  EXPECT_EQ(body_json(r)["error"]["code"], "not_found");
  EXPECT_EQ(server.stop(SIGTERM), 0);
}

TEST(Robustness, HelpListsEveryFlagAndBadFlagsFail) {
  std::string out;
  {
    FILE* p = popen((std::string(EFEPLAN_SERVER_BINARY) + " --help").c_str(), "r");
    ASSERT_NE(p, nullptr);
    char buf[4096];
    size_t n = 0;
    while ((n = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
    EXPECT_EQ(pclose(p), 0);
  }
  for (const char* flag : {"--host", "--port", "--db", "--web-root", "--api-key", "--threads",
                           "--workers", "--queue-size", "--max-horizon", "--max-repetitions",
                           "--max-grid", "--max-steps", "--max-body", "EFEPLAN_HOST",
                           "EFEPLAN_PORT", "EFEPLAN_DB", "EFEPLAN_WEB_ROOT", "EFEPLAN_API_KEY"}) {
    EXPECT_NE(out.find(flag), std::string::npos) << flag;
  }
  const int status =
      std::system((std::string(EFEPLAN_SERVER_BINARY) + " --port 99999 2>/dev/null").c_str());
  EXPECT_NE(status, 0);
}

}  // namespace
}  // namespace efeplan::test
