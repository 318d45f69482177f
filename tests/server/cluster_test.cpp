// Several real efeplan-server processes on one real PostgreSQL 15 database
// (tests/common/pg_cluster.hpp; skipped, with the reason, where PostgreSQL
// cannot start): two and three servers sharing a run, a kill -9 of one of
// them mid-run, a restart of PostgreSQL mid-run, cancelling on every server,
// and the same summary as SQLite's and as a direct run of the core, bit for
// bit (the timing fields aside: they are wall-clock measurements).
// Agents (GET/POST /v1/agents) do not exist yet, so their part of the
// issue's tests (an agent created on one server and stepped on another) is
// not here.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "../common/pg_cluster.hpp"
#include "efeplan/rng.hpp"
#include "efeplan/simulation.hpp"
#include "harness.hpp"

namespace efeplan::test {
namespace {

using namespace std::chrono_literals;

const api::Limits kLimits{};

json run_request(int repetitions, int steps, uint64_t seed = 11) {
  json j = json::object();
  j["name"] = "cluster run";
  j["preset"] = "kouw2024";
  j["scenario"] = json::object();
  j["scenario"]["steps"] = steps;
  j["agents"] = {"EFE1", "EFE2"};
  j["repetitions"] = repetitions;
  j["seed"] = seed;
  return j;
}

std::string submit(const ServerProcess& s, const json& request) {
  auto c = s.client();
  auto r = c.Post("/v1/runs", api::dump(request), "application/json");
  EXPECT_TRUE(r);
  if (!r) return "";
  EXPECT_EQ(r->status, 202) << r->body;
  return body_json(r).value("id", std::string());
}

// GET on any server; null while it cannot answer (PostgreSQL restarting).
json get_or_null(const ServerProcess& s, const std::string& path) {
  auto c = s.client();
  c.set_read_timeout(std::chrono::seconds(20));
  auto r = c.Get(path.c_str());
  if (!r || r->status != 200) return nullptr;
  return json::parse(r->body, nullptr, false);
}

json wait_finished(const ServerProcess& s, const std::string& id,
                   std::chrono::milliseconds limit = 180s) {
  json last;
  const bool ok = eventually(
      [&] {
        const json r = get_or_null(s, "/v1/runs/" + id);
        if (r.is_object()) last = r;
        const std::string st = last.is_object() ? last.value("status", std::string()) : "";
        return st == "done" || st == "failed" || st == "cancelled";
      },
      limit);
  EXPECT_TRUE(ok) << "run " << id << " did not finish; last: " << last.dump();
  return last;
}

// One gauge of the server's /metrics (-1 when absent).
double gauge(const ServerProcess& s, const std::string& name) {
  auto c = s.client();
  auto r = c.Get("/metrics");
  if (!r || r->status != 200) return -1;
  const std::string key = "\n" + name + " ";
  const auto at = r->body.find(key);
  if (at == std::string::npos) return -1;
  return std::stod(r->body.substr(at + key.size()));
}

// The summary of a direct run of the core, as the server stores it.
json direct_summary(const json& request) {
  const api::RunSpec spec = api::parse_run(request, kLimits);
  MonteCarloOptions mc;
  mc.repetitions = spec.repetitions;
  mc.seed = spec.seed;
  mc.threads = 2;
  MonteCarloResult out;
  EXPECT_TRUE(run_monte_carlo(spec.scenario, spec.agents, mc, out).ok());
  json s = json::object();
  for (const AgentSummary& a : out.summaries) s[a.name] = api::summary_to_json(a);
  return s;
}

class Cluster : public ::testing::Test {
 protected:
  void SetUp() override {
    pg_ = std::make_unique<PgCluster>();
    if (!pg_->ok()) GTEST_SKIP() << "PostgreSQL cannot start here: " << pg_->why();
    uri_ = pg_->create_database("cluster");
  }
  void TearDown() override {
    for (auto& s : servers_) {
      if (s && s->running()) s->kill9();
    }
  }
  ServerProcess& add_server(int lease_ms = 1000) {
    const fs::path dir = dir_.path() / ("server" + std::to_string(servers_.size()));
    fs::create_directories(dir);
    servers_.push_back(std::make_unique<ServerProcess>(
        dir, std::vector<std::string>{"--db", uri_, "--lease-ms", std::to_string(lease_ms),
                                      "--workers", "1", "--web-root", (dir / "web").string()}));
    servers_.back()->start();
    return *servers_.back();
  }

  TempDir dir_;
  std::unique_ptr<PgCluster> pg_;
  std::string uri_;
  std::vector<std::unique_ptr<ServerProcess>> servers_;
};

TEST_F(Cluster, TheSameSummaryOnSqliteAndOnOneTwoOrThreeServers) {
  const json request = run_request(12, 15);
  // SQLite, one server: the reference of the stores.
  json reference;
  {
    TempDir sqlite_dir;
    ServerProcess sqlite(sqlite_dir.path(), {"--db", (sqlite_dir.path() / "runs.db").string(),
                                             "--web-root", (sqlite_dir.path() / "web").string()});
    sqlite.start();
    const std::string id = submit(sqlite, request);
    const json run = wait_finished(sqlite, id);
    ASSERT_EQ(run["status"], "done") << run.dump();
    reference = run["summary"];
    EXPECT_EQ(sqlite.stop(SIGTERM), 0);
  }
  // ... equal to the core's own, run directly.
  EXPECT_EQ(without_timing(reference), without_timing(direct_summary(request)));

  for (int n = 1; n <= 3; ++n) {
    while (static_cast<int>(servers_.size()) < n) add_server();
    std::vector<double> before;
    for (auto& s : servers_) before.push_back(gauge(*s, "efeplan_cluster_trials_recorded"));
    // Submitted to the newest server; every server works on it.
    const std::string id = submit(*servers_.back(), request);
    const json run = wait_finished(*servers_.front(), id);
    ASSERT_EQ(run["status"], "done") << run.dump();
    EXPECT_EQ(run["progress"]["completed"], 24);
    EXPECT_EQ(without_timing(run["summary"]), without_timing(reference))
        << "with " << n << " server(s)";
    double sum = 0;
    int working = 0;
    for (std::size_t i = 0; i < servers_.size(); ++i) {
      const double d = gauge(*servers_[i], "efeplan_cluster_trials_recorded") - before[i];
      sum += d;
      if (d > 0) ++working;
      std::printf("[cluster] %d server(s): server %zu stored %.0f of the 24 trials\n", n, i, d);
      std::fflush(stdout);  // before the next fork copies the buffer
    }
    EXPECT_EQ(sum, 24);  // each trial stored once
    if (n > 1) {
      EXPECT_GE(working, 2) << "the run was not shared among the " << n << " servers";
    }
    // Every server reads the same run.
    for (auto& s : servers_) {
      const json seen = get_or_null(*s, "/v1/runs/" + id);
      EXPECT_EQ(seen["summary"], run["summary"]);
    }
  }
  // The trajectories are those of the core, trial for trial.
  const std::string last_id =
      get_or_null(*servers_[0], "/v1/runs?limit=1")["runs"][0]["id"].get<std::string>();
  const json one = get_or_null(*servers_[1], "/v1/runs/" + last_id + "/trajectories?agent=EFE2&rep=5");
  ASSERT_TRUE(one.is_object());
  ASSERT_EQ(one["trajectories"].size(), 1U);
  const api::RunSpec spec = api::parse_run(request, kLimits);
  Trial direct;
  ASSERT_TRUE(simulate_trial(spec.scenario, spec.agents[1], derive_seed(spec.seed, 5), direct).ok());
  json entry = one["trajectories"][0];
  entry.erase("agent");
  entry.erase("rep");
  EXPECT_EQ(without_timing(entry), without_timing(api::trial_to_json(direct)));
}

// The name a server claims trials under (its start-up line).
std::string owner_of(const ServerProcess& s) {
  const std::string err = s.stderr_text();
  const std::string key = "claiming trials as ";
  const auto at = err.rfind(key);
  if (at == std::string::npos) return "";
  const auto end = err.find(' ', at + key.size());
  return err.substr(at + key.size(), end - at - key.size());
}

TEST_F(Cluster, AServerKilledMidRunHasItsTrialsTakenOver) {
  const json request = run_request(20, 30);
  ServerProcess& a = add_server();
  add_server();
  add_server();
  const std::string id = submit(a, request);
  // Killed while the database says it holds a claim (tried again with a
  // restarted server when the kill falls between two of its trials).
  int held = 0;
  std::string owner;
  for (int attempt = 0; attempt < 5 && held == 0; ++attempt) {
    owner = owner_of(a);
    ASSERT_FALSE(owner.empty()) << a.stderr_text();
    const std::string count = "SELECT COUNT(*) FROM claims WHERE owner = '" + owner + "'";
    ASSERT_TRUE(eventually([&] { return pg_->exec("cluster", count) != "0"; }, 60s))
        << "server A never held a claim";
    a.kill9();
    held = std::stoi(pg_->exec("cluster", count));
    if (held == 0) a.start();
  }
  ASSERT_GE(held, 1) << "no kill hit a held trial";
  const auto killed = std::chrono::steady_clock::now();
  const json run = wait_finished(*servers_[1], id);
  const double took =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - killed).count();
  ASSERT_EQ(run["status"], "done") << run.dump();
  // Its claim was taken over only once its lease (1 s, renewed every 250 ms:
  // 0.75 s or more after the kill, unless a renewal was late) had passed.
  EXPECT_GT(took, 0.5);
  EXPECT_EQ(run["progress"]["completed"], 40);
  const json traj = get_or_null(*servers_[2], "/v1/runs/" + id + "/trajectories?limit=1");
  EXPECT_EQ(traj["total"], 40);
  EXPECT_EQ(pg_->exec("cluster", "SELECT COUNT(*) FROM claims WHERE owner = '" + owner + "'"),
            "0");
  std::printf("[cluster] killed a server holding %d claim(s); the run finished %.2f s later "
              "(lease 1 s)\n",
              held, took);
  std::fflush(stdout);
  EXPECT_EQ(without_timing(run["summary"]), without_timing(direct_summary(request)));
}

TEST_F(Cluster, ARestartOfPostgresqlMidRunLosesNothing) {
  const json request = run_request(20, 30, 5);
  ServerProcess& a = add_server();
  add_server();
  const std::string id = submit(a, request);
  int completed_before = 0;
  ASSERT_TRUE(eventually(
      [&] {
        const json r = get_or_null(a, "/v1/runs/" + id);
        if (r.is_object()) completed_before = r["progress"]["completed"].get<int>();
        return completed_before >= 4;
      },
      120s));
  ASSERT_TRUE(pg_->restart()) << "PostgreSQL did not come back";
  std::printf("[cluster] PostgreSQL restarted with %d of the 40 trials stored\n", completed_before);
  std::fflush(stdout);
  EXPECT_LT(completed_before, 40) << "the run was over before the restart";
  const json run = wait_finished(a, id);
  ASSERT_EQ(run["status"], "done") << run.dump();
  EXPECT_EQ(run["progress"]["completed"], 40);
  EXPECT_EQ(get_or_null(*servers_[1], "/v1/runs/" + id + "/trajectories?limit=1")["total"], 40);
  EXPECT_EQ(without_timing(run["summary"]), without_timing(direct_summary(request)));
  // Both servers still serve and still work.
  for (auto& s : servers_) {
    auto c = s->client();
    auto h = c.Get("/healthz");
    ASSERT_TRUE(h);
    EXPECT_EQ(h->status, 200);
  }
  const json again = wait_finished(*servers_[1], submit(*servers_[1], run_request(2, 5)));
  EXPECT_EQ(again["status"], "done");
}

TEST_F(Cluster, ACrashOfPostgresqlMidRunLosesNothing) {
  // pg_ctl stop -m immediate: no checkpoint, and the claims and records
  // committed without waiting for the WAL flush may be lost; a lost record
  // brings its claim back, which its server gives back (or its lease
  // passes) and the trial is run again.
  const json request = run_request(20, 30, 9);
  ServerProcess& a = add_server();
  add_server();
  const std::string id = submit(a, request);
  int completed_before = 0;
  ASSERT_TRUE(eventually(
      [&] {
        const json r = get_or_null(a, "/v1/runs/" + id);
        if (r.is_object()) completed_before = r["progress"]["completed"].get<int>();
        return completed_before >= 4;
      },
      120s));
  ASSERT_TRUE(pg_->crash_and_restart()) << "PostgreSQL did not recover";
  EXPECT_LT(completed_before, 40) << "the run was over before the crash";
  const json run = wait_finished(a, id);
  ASSERT_EQ(run["status"], "done") << run.dump();
  EXPECT_EQ(run["progress"]["completed"], 40);
  EXPECT_EQ(get_or_null(*servers_[1], "/v1/runs/" + id + "/trajectories?limit=1")["total"], 40);
  EXPECT_EQ(without_timing(run["summary"]), without_timing(direct_summary(request)));
  EXPECT_EQ(pg_->exec("cluster", "SELECT COUNT(*) FROM claims"), "0");
}

// Cancel on one server: every server stops; the finished trials and their
// summary stay, the list's headline shows it.
void check_cancel(const std::vector<ServerProcess*>& servers, bool clustered) {
  const json request = run_request(40, 30, 3);
  ServerProcess& first = *servers.front();
  const std::string id = submit(first, request);
  ASSERT_TRUE(eventually(
      [&] {
        const json r = get_or_null(first, "/v1/runs/" + id);
        return r.is_object() && r["progress"]["completed"].get<int>() >= 4;
      },
      120s));
  ServerProcess& canceller = *servers.back();
  auto c = canceller.client();
  auto r = c.Post(("/v1/runs/" + id + "/cancel").c_str(), "", "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  const json cancelled = json::parse(r->body);
  EXPECT_EQ(cancelled["status"], "cancelled");
  ASSERT_TRUE(cancelled["summary"].is_object()) << r->body;
  if (clustered) {
    // Every server's trials of the run stop (the others' at their next
    // lease renewal, a quarter of the 1 s lease).
    for (ServerProcess* s : servers) {
      EXPECT_TRUE(eventually([&] { return gauge(*s, "efeplan_cluster_trials_in_flight") == 0; },
                             20s));
    }
  }
  const json after = get_or_null(first, "/v1/runs/" + id);
  const int completed = after["progress"]["completed"].get<int>();
  EXPECT_LT(completed, 80);
  EXPECT_EQ(after["status"], "cancelled");
  EXPECT_EQ(get_or_null(first, "/v1/runs/" + id + "/trajectories?limit=1")["total"], completed);
  int summarised = 0;
  for (const char* agent : {"EFE1", "EFE2"}) {
    summarised += after["summary"][agent]["repetitions"].get<int>();
  }
  EXPECT_EQ(summarised, completed);
  EXPECT_EQ(after["summary"], cancelled["summary"]);
  // A second cancel: 409; the list carries the headline.
  auto again = c.Post(("/v1/runs/" + id + "/cancel").c_str(), "", "application/json");
  ASSERT_TRUE(again);
  EXPECT_EQ(again->status, 409);
  EXPECT_EQ(json::parse(again->body)["error"]["code"], "run_finished");
  const json list = get_or_null(first, "/v1/runs?limit=5");
  ASSERT_TRUE(list.is_object());
  const json& item = list["runs"][0];
  EXPECT_EQ(item["id"], id);
  for (const char* agent : {"EFE1", "EFE2"}) {
    EXPECT_EQ(item["headline"][agent]["final_distance_mean"],
              after["summary"][agent]["final_distance_mean"]);
    EXPECT_EQ(item["headline"][agent]["min_station_distance_se"],
              after["summary"][agent]["min_station_distance_se"]);
  }
  // A cancel of an unknown run: 404.
  auto none = c.Post("/v1/runs/nope/cancel", "", "application/json");
  ASSERT_TRUE(none);
  EXPECT_EQ(none->status, 404);
}

TEST_F(Cluster, CancellingOnOneServerStopsTheRunOnEveryServer) {
  add_server();
  add_server();
  add_server();
  check_cancel({servers_[0].get(), servers_[1].get(), servers_[2].get()}, true);
}

TEST(SqliteCancel, CancelKeepsTheFinishedTrialsAndTheirSummary) {
  TempDir dir;
  ServerProcess s(dir.path(), {"--db", (dir.path() / "runs.db").string(), "--web-root",
                               (dir.path() / "web").string()});
  s.start();
  check_cancel({&s}, false);
  EXPECT_EQ(s.stop(SIGTERM), 0);
}

// --- sweeps, on both stores (PostgreSQL: two servers sharing the points) ---

class Sweeps : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    const api::RunSpec base = api::parse_run(base_request(), kLimits);
    // The quota lets one point of the base through but not ten together.
    quota_ = api::run_cost(base).evaluations * 5;
    std::vector<std::string> common = {"--max-run-cost", std::to_string(quota_), "--queue-size",
                                       "16", "--max-sweep-points", "40"};
    if (GetParam() == "postgresql") {
      pg_ = std::make_unique<PgCluster>();
      if (!pg_->ok()) GTEST_SKIP() << "PostgreSQL cannot start here: " << pg_->why();
      const std::string uri = pg_->create_database("sweeps");
      for (int i = 0; i < 2; ++i) {
        std::vector<std::string> args = {"--db", uri, "--lease-ms", "1000"};
        args.insert(args.end(), common.begin(), common.end());
        const fs::path d = dir_.path() / ("s" + std::to_string(i));
        fs::create_directories(d);
        servers_.push_back(std::make_unique<ServerProcess>(d, args));
      }
    } else {
      std::vector<std::string> args = {"--db", (dir_.path() / "runs.db").string()};
      args.insert(args.end(), common.begin(), common.end());
      servers_.push_back(std::make_unique<ServerProcess>(dir_.path(), args));
    }
    for (auto& s : servers_) s->start();
  }
  void TearDown() override {
    for (auto& s : servers_) {
      if (s->running()) s->kill9();
    }
  }
  static json base_request() {
    json b = run_request(3, 5);
    b["agents"] = {"EFE1"};
    return b;
  }
  httplib::Result post(const json& body) {
    auto c = servers_.back()->client();
    return c.Post("/v1/sweeps", api::dump(body), "application/json");
  }
  void expect_422(const json& body, const std::string& code, const std::string& path) {
    auto r = post(body);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 422) << r->body;
    const json e = json::parse(r->body, nullptr, false);
    EXPECT_EQ(e["error"]["code"], code) << r->body;
    EXPECT_EQ(e["error"]["path"], path) << r->body;
  }

  TempDir dir_;
  std::unique_ptr<PgCluster> pg_;
  std::vector<std::unique_ptr<ServerProcess>> servers_;
  unsigned long long quota_ = 0;
};

INSTANTIATE_TEST_SUITE_P(BothStores, Sweeps, ::testing::Values("sqlite", "postgresql"),
                         [](const ::testing::TestParamInfo<std::string>& p) { return p.param; });

TEST_P(Sweeps, AGridMakesOneRunPerPointWithItsValues) {
  json req = json::object();
  req["name"] = "steps and seeds";
  req["base"] = base_request();
  req["grid"] = json::array({json{{"path", "/scenario/steps"}, {"values", {4, 6}}},
                             json{{"path", "/seed"}, {"values", {1, 2}}}});
  auto r = post(req);
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 202) << r->body;
  const json made = json::parse(r->body);
  ASSERT_EQ(made["runs"].size(), 4U);
  EXPECT_EQ(made["points"], 4);
  const std::string id = made["id"].get<std::string>();
  EXPECT_EQ(r->get_header_value("Location"), "/v1/sweeps/" + id);

  json sweep;
  ASSERT_TRUE(eventually(
      [&] {
        sweep = get_or_null(*servers_.front(), "/v1/sweeps/" + id);
        return sweep.is_object() && sweep["status_counts"].value("done", 0) == 4;
      },
      120s))
      << sweep.dump();
  const json expected_values = json::array({{4, 1}, {4, 2}, {6, 1}, {6, 2}});
  ASSERT_EQ(sweep["points"].size(), 4U);
  for (std::size_t p = 0; p < 4; ++p) {
    const json& point = sweep["points"][p];
    EXPECT_EQ(point["values"], expected_values[p]);
    EXPECT_EQ(point["run"], made["runs"][p]);
    EXPECT_EQ(point["status"], "done");
    // The point's run: the base with the point's values, and the numbers of
    // a direct run of that request.
    const json run = get_or_null(*servers_.front(), "/v1/runs/" + point["run"].get<std::string>());
    EXPECT_EQ(run["config"]["scenario"]["steps"], expected_values[p][0]);
    EXPECT_EQ(run["config"]["seed"], expected_values[p][1]);
    json direct_req = base_request();
    direct_req["scenario"]["steps"] = expected_values[p][0];
    direct_req["seed"] = expected_values[p][1];
    json direct = direct_summary(direct_req);
    for (auto& [agent, v] : direct.items()) {
      (void)agent;
      v.erase("trajectory");
    }
    EXPECT_EQ(without_timing(point["summary"]), without_timing(direct)) << "point " << p;
  }
  const json list = get_or_null(*servers_.front(), "/v1/sweeps");
  EXPECT_EQ(list["total"], 1);
  EXPECT_EQ(list["sweeps"][0]["id"], id);
  EXPECT_EQ(list["sweeps"][0]["points"], 4);

  // Bad sweeps: 422 with the pointer, and no run left behind.
  json bad = req;
  bad["grid"][0]["path"] = "/scenario/no_such_field";
  expect_422(bad, "invalid_value", "/grid/0/path");
  bad = req;
  bad["grid"][1]["values"] = {1, -1};  // a seed must be unsigned
  expect_422(bad, "out_of_range", "/grid/1/values/1");
  bad = req;
  bad["grid"][0]["values"] = json::array();
  expect_422(bad, "wrong_type", "/grid/0/values");
  bad = req;
  bad["grid"] = json::array({json{{"path", "/seed"}, {"values", json::array()}}});
  for (int i = 0; i < 41; ++i) bad["grid"][0]["values"].push_back(i);
  expect_422(bad, "limit_exceeded", "/grid");  // 41 points > --max-sweep-points 40
  bad = req;
  bad["grid"] = json::array({json{{"path", "/seed"}, {"values", {1, 2, 3, 4, 5, 6}}}});
  expect_422(bad, "limit_exceeded", "/grid");  // 6 x the base's cost > the quota of 5
  bad = req;
  bad["extra"] = 1;
  expect_422(bad, "unknown_field", "/extra");
  bad = req;
  bad["base"]["repetitions"] = 0;
  expect_422(bad, "out_of_range", "/base/repetitions");
  EXPECT_EQ(get_or_null(*servers_.front(), "/v1/runs")["total"], 4);

  // DELETE removes the sweep and its runs.
  auto c = servers_.front()->client();
  auto d = c.Delete(("/v1/sweeps/" + id).c_str());
  ASSERT_TRUE(d);
  EXPECT_EQ(d->status, 204);
  auto gone = c.Get(("/v1/sweeps/" + id).c_str());
  ASSERT_TRUE(gone);
  EXPECT_EQ(gone->status, 404);
  EXPECT_EQ(get_or_null(*servers_.front(), "/v1/runs")["total"], 0);
  auto again = c.Delete(("/v1/sweeps/" + id).c_str());
  ASSERT_TRUE(again);
  EXPECT_EQ(again->status, 404);
}

}  // namespace
}  // namespace efeplan::test
