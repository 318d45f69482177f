// Monte Carlo runs through the real server: queued -> running -> done with
// progress, numbers equal to a direct run of the core, trajectories, a
// restart, cancellation by DELETE, a full queue.
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <chrono>
#include <set>

#include "efeplan/simulation.hpp"
#include "harness.hpp"

namespace efeplan::test {
namespace {

using namespace std::chrono_literals;

const api::Limits kLimits{};

json run_request(int repetitions, int steps, const std::vector<std::string>& agents,
                 uint64_t seed = 7) {
  json j = json::object();
  j["name"] = "test run";
  j["preset"] = "kouw2024";
  j["scenario"] = json::object();
  j["scenario"]["steps"] = steps;
  j["agents"] = agents;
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
  const json j = body_json(r);
  EXPECT_EQ(j["status"], "queued");
  EXPECT_EQ(r->get_header_value("Location"), "/v1/runs/" + j.value("id", std::string()));
  return j.value("id", std::string());
}

json get_run(const ServerProcess& s, const std::string& id) {
  auto c = s.client();
  auto r = c.Get(("/v1/runs/" + id).c_str());
  EXPECT_TRUE(r);
  if (!r) return json();
  EXPECT_EQ(r->status, 200) << r->body;
  return body_json(r);
}

json get_json(const ServerProcess& s, const std::string& path) {
  auto c = s.client();
  auto r = c.Get(path.c_str());
  EXPECT_TRUE(r);
  if (!r) return json();
  EXPECT_EQ(r->status, 200) << path << ": " << r->body;
  return body_json(r);
}

// Polls until the run's status is one of `wanted` (bounded).
json wait_for(const ServerProcess& s, const std::string& id, const std::vector<std::string>& wanted,
              std::chrono::milliseconds limit = 120s) {
  json last;
  const bool ok = eventually(
      [&] {
        last = get_run(s, id);
        const std::string status = last.value("status", std::string());
        return std::find(wanted.begin(), wanted.end(), status) != wanted.end();
      },
      limit);
  EXPECT_TRUE(ok) << "run " << id << " never reached the wanted status; last: " << last.dump();
  return last;
}

class Runs : public ::testing::Test {
 protected:
  void SetUp() override {
    db_ = dir_.path() / "db" / "runs.db";
    server_ = std::make_unique<ServerProcess>(
        dir_.path(),
        std::vector<std::string>{"--db", db_.string(), "--web-root", (dir_.path() / "web").string(),
                                 "--workers", "1", "--queue-size", "2"});
    server_->start();
  }
  void TearDown() override {
    if (server_ && server_->running()) {
      EXPECT_EQ(server_->stop(SIGTERM), 0);
    }
  }

  TempDir dir_;
  fs::path db_;
  std::unique_ptr<ServerProcess> server_;
};

TEST_F(Runs, LifecycleNumbersTrajectoriesAndRestart) {
  const json request = run_request(40, 30, {"EFE1", "EFE2"});
  const std::string id = submit(*server_, request);
  ASSERT_FALSE(id.empty());

  // queued -> running (with progress) -> done, never backwards.
  std::vector<std::string> seen;
  int last_completed = 0;
  bool saw_partial_progress = false;
  json run;
  ASSERT_TRUE(eventually(
      [&] {
        run = get_run(*server_, id);
        const std::string status = run.value("status", std::string());
        if (seen.empty() || seen.back() != status) seen.push_back(status);
        const int completed = run["progress"]["completed"].get<int>();
        EXPECT_GE(completed, last_completed);
        last_completed = completed;
        EXPECT_EQ(run["progress"]["total"], 80);
        if (status == "running" && completed > 0 && completed < 80) saw_partial_progress = true;
        return status == "done" || status == "failed";
      },
      120s));
  ASSERT_EQ(run["status"], "done") << run.dump();
  const std::vector<std::string> order = {"queued", "running", "done"};
  std::size_t at = 0;
  for (const auto& s : seen) {
    while (at < order.size() && order[at] != s) ++at;
    ASSERT_LT(at, order.size()) << "status went backwards or is unknown: " << s;
  }
  EXPECT_EQ(run["progress"]["completed"], 80);
  EXPECT_NE(std::find(seen.begin(), seen.end(), "running"), seen.end());
  EXPECT_TRUE(saw_partial_progress) << "progress was never seen between 0 and the total";
  EXPECT_TRUE(run["error"].is_null());
  EXPECT_TRUE(run["started_at"].is_string());
  EXPECT_TRUE(run["finished_at"].is_string());

  // The stored config and its hash are those of the api layer, and the
  // numbers are those of a direct run of the core with the same seed.
  const api::RunSpec spec = api::parse_run(request, kLimits);
  EXPECT_EQ(run["config"], spec.config);
  EXPECT_EQ(run["config_hash"], spec.config_hash);
  const api::RunSpec replay = api::run_from_config(run["config"], kLimits);
  EXPECT_EQ(replay.config_hash, spec.config_hash);

  MonteCarloOptions mc;
  mc.repetitions = spec.repetitions;
  mc.seed = spec.seed;
  mc.threads = 1;
  MonteCarloResult direct;
  ASSERT_TRUE(run_monte_carlo(spec.scenario, spec.agents, mc, direct).ok());
  ASSERT_EQ(direct.summaries.size(), 2U);
  for (const AgentSummary& s : direct.summaries) {
    ASSERT_TRUE(run["summary"].contains(s.name)) << run["summary"].dump();
    EXPECT_EQ(without_timing(run["summary"][s.name]), without_timing(api::summary_to_json(s)));
    for (const char* field : {"final_distance_mean", "min_station_distance_mean",
                              "estimation_error_mean", "lost_fraction", "plan_ms_median"}) {
      EXPECT_TRUE(run["summary"][s.name][field].is_number()) << field;
    }
  }

  // Trajectories, all and filtered.
  const json all = get_json(*server_, "/v1/runs/" + id + "/trajectories?limit=200");
  ASSERT_EQ(all["trajectories"].size(), 80U);
  EXPECT_TRUE(all["next_offset"].is_null());
  EXPECT_EQ(all["total"], 80);
  // Without a limit: the default page, and next_offset walks the rest.
  {
    json page = get_json(*server_, "/v1/runs/" + id + "/trajectories");
    EXPECT_EQ(page["trajectories"].size(), static_cast<std::size_t>(api::kTrajectoryPageDefault));
    EXPECT_EQ(page["limit"], api::kTrajectoryPageDefault);
    EXPECT_EQ(page["offset"], 0);
    EXPECT_EQ(page["total"], 80);
    json walked = json::array();
    for (int pages = 0; pages < 10; ++pages) {
      for (const json& t : page["trajectories"]) walked.push_back(t);
      if (page["next_offset"].is_null()) break;
      page = get_json(*server_, "/v1/runs/" + id + "/trajectories?offset=" +
                                    std::to_string(page["next_offset"].get<int>()));
    }
    EXPECT_EQ(walked, all["trajectories"]);
    auto c = server_->client();
    auto too_many = c.Get(("/v1/runs/" + id + "/trajectories?limit=" +
                           std::to_string(api::kTrajectoryPageMax + 1))
                              .c_str());
    ASSERT_TRUE(too_many);
    EXPECT_EQ(too_many->status, 422);
  }
  for (const json& t : all["trajectories"]) {
    EXPECT_EQ(t["true_states"].size(), 31U);
    EXPECT_EQ(t["observations"].size(), 30U);
    EXPECT_EQ(t["controls"].size(), 30U);
    EXPECT_EQ(t["estimates"].size(), 31U);
    EXPECT_EQ(t["planned"].size(), 30U);
  }
  const json one = get_json(*server_, "/v1/runs/" + id + "/trajectories?agent=EFE2&rep=3");
  ASSERT_EQ(one["trajectories"].size(), 1U);
  json entry = one["trajectories"][0];
  EXPECT_EQ(entry["agent"], "EFE2");
  EXPECT_EQ(entry["rep"], 3);
  entry.erase("agent");
  entry.erase("rep");
  EXPECT_EQ(without_timing(entry), without_timing(api::trial_to_json(direct.trials[1][3])));
  EXPECT_EQ(
      get_json(*server_, "/v1/runs/" + id + "/trajectories?agent=EFE1&limit=100")["trajectories"]
          .size(),
      40U);
  EXPECT_EQ(get_json(*server_, "/v1/runs/" + id +
                                   "/trajectories?agent=EFE1&limit=5&offset=38")["trajectories"]
                .size(),
            2U);
  auto c = server_->client();
  auto bad = c.Get(("/v1/runs/" + id + "/trajectories?rep=-1").c_str());
  ASSERT_TRUE(bad);
  EXPECT_EQ(bad->status, 422);

  // The listing shows it, newest first.
  const std::string second = submit(*server_, run_request(1, 3, {"EFE1"}, 9));
  wait_for(*server_, second, {"done"});
  const json list = get_json(*server_, "/v1/runs?limit=10");
  ASSERT_GE(list["runs"].size(), 2U);
  EXPECT_EQ(list["runs"][0]["id"], second);
  EXPECT_EQ(list["runs"][1]["id"], id);
  EXPECT_EQ(list["total"], 2);
  // Each item names its agents and repetitions (from the stored config).
  EXPECT_EQ(list["runs"][0]["agents"], json::array({"EFE1"}));
  EXPECT_EQ(list["runs"][0]["repetitions"], 1);
  EXPECT_EQ(list["runs"][1]["agents"], json::array({"EFE1", "EFE2"}));
  EXPECT_EQ(list["runs"][1]["repetitions"], 40);
  EXPECT_FALSE(list["runs"][1].contains("config"));
  const json page = get_json(*server_, "/v1/runs?limit=1&offset=1");
  ASSERT_EQ(page["runs"].size(), 1U);
  EXPECT_EQ(page["runs"][0]["id"], id);

  // The summary and trajectories survive a restart, byte for byte.
  const std::string summary_before = api::dump(run["summary"]);
  const std::string trajectories_before = api::dump(all);
  ASSERT_EQ(server_->stop(SIGTERM), 0);
  server_->start();
  const json after = get_run(*server_, id);
  EXPECT_EQ(after["status"], "done");
  EXPECT_EQ(api::dump(after["summary"]), summary_before);
  EXPECT_EQ(api::dump(get_json(*server_, "/v1/runs/" + id + "/trajectories?limit=200")),
            trajectories_before);
}

TEST_F(Runs, InvalidRunLeavesNothingBehind) {
  auto c = server_->client();
  json bad = run_request(2, 5, {"EFE1"});
  bad["repetitions"] = 1001;  // over --max-repetitions
  auto r = c.Post("/v1/runs", api::dump(bad), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 422) << r->body;
  bad = run_request(2, 5, {"NOPE"});
  r = c.Post("/v1/runs", api::dump(bad), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 422) << r->body;
  EXPECT_EQ(get_json(*server_, "/v1/runs")["total"], 0);
}

TEST_F(Runs, DeleteCancelsARunningRunPromptly) {
  const std::string id = submit(*server_, run_request(1000, 30, {"EFE1", "EFE2", "EFER"}));
  ASSERT_TRUE(eventually([&] {
    const json r = get_run(*server_, id);
    return r["status"] == "running" && r["progress"]["completed"].get<int>() >= 1;
  }));
  auto c = server_->client();
  const auto t0 = std::chrono::steady_clock::now();
  auto r = c.Delete(("/v1/runs/" + id).c_str());
  const auto elapsed = std::chrono::steady_clock::now() - t0;
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 204) << r->body;
  EXPECT_TRUE(r->body.empty());
  // Within 100 ms of the current planning step, plus the row removal.
  EXPECT_LT(elapsed, 1500ms);
  auto gone = c.Get(("/v1/runs/" + id).c_str());
  ASSERT_TRUE(gone);
  EXPECT_EQ(gone->status, 404);
  gone = c.Get(("/v1/runs/" + id + "/trajectories").c_str());
  ASSERT_TRUE(gone);
  EXPECT_EQ(gone->status, 404);
  r = c.Delete(("/v1/runs/" + id).c_str());
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
  // The worker is free again: a new run completes.
  const std::string next = submit(*server_, run_request(1, 3, {"EFE1"}));
  EXPECT_EQ(wait_for(*server_, next, {"done", "failed"})["status"], "done");
}

TEST_F(Runs, FullQueueAnswers503AndDeleteRemovesAQueuedRun) {
  // One worker, two waiting slots: the third waiting run is refused.
  const std::string busy = submit(*server_, run_request(1000, 30, {"EFE1", "EFE2", "EFER"}));
  ASSERT_EQ(wait_for(*server_, busy, {"running"})["status"], "running");
  const std::string q1 = submit(*server_, run_request(1, 3, {"EFE1"}));
  const std::string q2 = submit(*server_, run_request(1, 3, {"EFE2"}));
  auto c = server_->client();
  auto r = c.Post("/v1/runs", api::dump(run_request(1, 3, {"EFE1"})), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 503) << r->body;
  EXPECT_FALSE(r->get_header_value("Retry-After").empty());
  EXPECT_EQ(body_json(r)["error"]["code"], "queue_full");
  EXPECT_EQ(get_json(*server_, "/v1/runs")["total"], 3);  // the refused run left nothing
  auto metrics = c.Get("/metrics");
  ASSERT_TRUE(metrics);
  EXPECT_NE(metrics->body.find("efeplan_run_queue_depth 2"), std::string::npos);
  EXPECT_NE(metrics->body.find("efeplan_runs{status=\"queued\"} 2"), std::string::npos);

  // A queued run is removed before it ever runs.
  EXPECT_EQ(get_run(*server_, q1)["status"], "queued");
  r = c.Delete(("/v1/runs/" + q1).c_str());
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 204);
  r = c.Delete(("/v1/runs/" + busy).c_str());
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 204);
  EXPECT_EQ(wait_for(*server_, q2, {"done", "failed"})["status"], "done");
  EXPECT_EQ(get_json(*server_, "/v1/runs")["total"], 1);
}

// The list's headline carries collision_fraction for a run with keep-out
// disks (equal to its summary's), and no such key for a run without. A disk
// around the true start is entered by every repetition at step 0: 1.
TEST_F(Runs, ListHeadlineCarriesTheCollisionFractionOfAKeepOutRun) {
  json guarded = run_request(3, 2, {"EFE1", "EFE2"});
  guarded["scenario"]["constraints"] =
      json{{"keep_out", json::array({json{{"center", {0.0, -1.0}}, {"radius", 0.5}}})},
           {"max_probability", 0.2}};
  const std::string with = submit(*server_, guarded);
  const std::string without = submit(*server_, run_request(3, 2, {"EFE1"}));
  const json a = wait_for(*server_, with, {"done", "failed"});
  ASSERT_EQ(a["status"], "done") << a.dump();
  ASSERT_EQ(wait_for(*server_, without, {"done", "failed"})["status"], "done");
  const json list = get_json(*server_, "/v1/runs");
  int seen = 0;
  for (const json& item : list["runs"]) {
    if (item["id"] == with) {
      ++seen;
      for (const char* agent : {"EFE1", "EFE2"}) {
        ASSERT_TRUE(item["headline"][agent].contains("collision_fraction")) << item.dump();
        EXPECT_EQ(item["headline"][agent]["collision_fraction"], a["summary"][agent]["collision_fraction"]);
        EXPECT_EQ(item["headline"][agent]["collision_fraction"], 1.0);
      }
    } else if (item["id"] == without) {
      ++seen;
      EXPECT_FALSE(item["headline"]["EFE1"].contains("collision_fraction")) << item.dump();
    }
  }
  EXPECT_EQ(seen, 2);
}

}  // namespace
}  // namespace efeplan::test

namespace efeplan::test {
namespace {

// The lists filter and page alike (limit, offset, next_offset), query
// parameters are validated like body fields, and a sweep's mistakes come in
// one answer, its base run's paths under /base.
TEST(RunLists, FilterAndPageAlikeAndSweepsReportEveryMistake) {
  TempDir dir;
  auto server = std::make_unique<ServerProcess>(
      dir.path(), std::vector<std::string>{"--db", (dir.path() / "runs.db").string(), "--web-root",
                                           (dir.path() / "web").string(), "--workers", "1",
                                           "--queue-size", "16"});
  server->start();
  auto c = server->client();
  const auto unprocessable = [&](const std::string& path) {
    auto r = c.Get(path.c_str());
    EXPECT_TRUE(r);
    if (!r) return json();
    EXPECT_EQ(r->status, 422) << path << ": " << r->body;
    return body_json(r)["error"];
  };
  // Every mistake of a query, each at its parameter.
  json e = unprocessable("/v1/runs?status=finished&limit=0&colour=red");
  ASSERT_EQ(e["details"].size(), 3U) << e.dump();
  EXPECT_EQ(e["path"], "?colour");  // the first one found: the undeclared parameter
  std::set<std::string> paths;
  for (const json& d : e["details"]) paths.insert(d["path"].get<std::string>());
  EXPECT_EQ(paths, (std::set<std::string>{"?colour", "?status", "?limit"}));
  EXPECT_EQ(unprocessable("/v1/sweeps?offset=-1")["path"], "?offset");
  EXPECT_EQ(unprocessable("/v1/sweeps?status=done")["code"], "unknown_field");
  EXPECT_EQ(unprocessable("/v1/version?x=1")["path"], "?x");

  // A sweep with mistakes at the top level and in its base run: all of them.
  json bad = json::object();
  bad["name"] = std::string(201, 'n');
  bad["colour"] = 1;
  bad["base"] = run_request(0, 1, {"EFE1", "EFE9"});
  auto r = c.Post("/v1/sweeps", api::dump(bad), "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 422) << r->body;
  e = body_json(r)["error"];
  std::vector<std::string> got;
  for (const json& d : e["details"]) got.push_back(d["path"].get<std::string>());
  EXPECT_EQ(got, (std::vector<std::string>{"/colour", "/name", "/base/agents/1",
                                           "/base/repetitions", "/grid"}))
      << e.dump();
  EXPECT_EQ(e["path"], "/colour");
  EXPECT_NE(e["message"].get<std::string>().find("allowed: name, base, grid"), std::string::npos);

  // Two sweeps over the deprecated and the current name of the belief's
  // path: the same field of the same config.
  json sweep = json::object();
  sweep["base"] = run_request(1, 1, {"EFE1"});
  sweep["grid"] = json::parse(
      R"([{"path": "/scenario/initial_belief/cov/0/0", "values": [0.25, 0.5]}])");
  r = c.Post("/v1/sweeps", api::dump(sweep), "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 202) << r->body;
  const std::string first = body_json(r)["id"].get<std::string>();
  sweep["grid"][0]["path"] = "/scenario/belief/cov/0/0";
  sweep["grid"][0]["values"] = json::array({0.75});
  r = c.Post("/v1/sweeps", api::dump(sweep), "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 202) << r->body;
  const json one = get_json(*server, "/v1/sweeps/" + first);
  ASSERT_EQ(one["points"].size(), 2U) << one.dump();
  const json run0 = get_run(*server, one["points"][0]["run"].get<std::string>());
  EXPECT_EQ(run0["config"]["scenario"]["belief"]["cov"][0][0], 0.25) << run0.dump();
  EXPECT_FALSE(run0["config"]["scenario"].contains("initial_belief"));
  // Both sweeps swept the same path twice in one grid: refused.
  sweep["grid"] = json::parse(R"([{"path": "/scenario/initial_belief/cov/0/0", "values": [1]},
                                  {"path": "/scenario/belief/cov/0/0", "values": [2]}])");
  r = c.Post("/v1/sweeps", api::dump(sweep), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 422) << r->body;
  EXPECT_EQ(body_json(r)["error"]["path"], "/grid/1/path");

  // Paged as the runs: two sweeps, one a page.
  json page = get_json(*server, "/v1/sweeps?limit=1");
  EXPECT_EQ(page["total"], 2);
  EXPECT_EQ(page["next_offset"], 1);
  page = get_json(*server, "/v1/sweeps?limit=1&offset=1");
  EXPECT_TRUE(page["next_offset"].is_null());
  ASSERT_EQ(page["sweeps"].size(), 1U);
  EXPECT_EQ(page["sweeps"][0]["id"], first);  // newest first

  // The runs by name: the sweep's three runs are named after their points.
  const json all = get_json(*server, "/v1/runs?limit=100");
  EXPECT_EQ(all["total"], 3);
  const std::string name = all["runs"][0]["name"].get<std::string>();
  httplib::Params q{{"name", name}, {"limit", "1"}};
  r = c.Get("/v1/runs", q, httplib::Headers{});
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  page = body_json(r);
  EXPECT_EQ(page["total"], 1) << page.dump();
  EXPECT_EQ(page["runs"][0]["name"], name);
  EXPECT_TRUE(page["next_offset"].is_null());
  EXPECT_EQ(server->stop(SIGTERM), 0);
}

}  // namespace
}  // namespace efeplan::test
