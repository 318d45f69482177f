// The agents resource against the real server binary (api.md, "Agents: a
// robot in the loop"): create, step, predict-only steps and the belief
// against an exact Kalman filter computed here, index conflicts, retries
// answered byte for byte from the store, two clients racing, 404 after
// DELETE, the limits, bad input, kill -9 and a restart that goes on with the
// identical belief, and two servers on one PostgreSQL database racing.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <atomic>
#include <cmath>
#include <csignal>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "../common/pg_cluster.hpp"
#include "harness.hpp"

namespace efeplan::test {
namespace {

using namespace std::chrono_literals;

// The paper's robot with a linear position sensor: the filter (ET2) is exact
// there, so its belief is the Kalman filter's.
json linear_agent_request() {
  json m = paper_model();
  m["sensor"] = {{"type", "position"}, {"R", {{0.04, 0.01}, {0.01, 0.09}}}};
  json r = json::object();
  r["name"] = "linear robot";
  r["model"] = m;
  r["belief"] = paper_belief();
  r["goal"] = {{"mean", {0.0, 1.0}}, {"cov", {{0.5, 0.0}, {0.0, 0.5}}}};
  r["objective"] = {{"agent", "EFE2"}};
  r["horizon"] = 5;
  r["control_bounds"] = {{"lower", {-1, -1}}, {"upper", {1, 1}}};
  r["solver"] = {{"strategy", "single"}, {"algorithm", "LD_LBFGS"}, {"time_limit_ms", 0}};
  return r;
}

json paper_agent_request() {
  json r = linear_agent_request();
  r["name"] = "paper robot";
  r["model"] = paper_model();
  r["goal"] = paper_goal();
  r["objective"] = {{"agent", "EFE2"}, {"wrap_angles", false}};
  return r;
}

struct Reply {
  int status = 0;
  std::string body;
  json j;
};

Reply post(httplib::Client& c, const std::string& path, const json& body) {
  auto r = c.Post(path.c_str(), api::dump(body), "application/json");
  Reply out;
  if (!r) return out;
  out.status = r->status;
  out.body = r->body;
  if (!r->body.empty()) out.j = json::parse(r->body, nullptr, false);
  return out;
}

Reply get(httplib::Client& c, const std::string& path) {
  auto r = c.Get(path.c_str());
  Reply out;
  if (!r) return out;
  out.status = r->status;
  out.body = r->body;
  if (!r->body.empty()) out.j = json::parse(r->body, nullptr, false);
  return out;
}

Eigen::MatrixXd mat(const json& j) {
  Eigen::MatrixXd m(static_cast<Eigen::Index>(j.size()), static_cast<Eigen::Index>(j.at(0).size()));
  for (std::size_t i = 0; i < j.size(); ++i) {
    for (std::size_t k = 0; k < j[i].size(); ++k) {
      m(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(k)) = j[i][k].get<double>();
    }
  }
  return m;
}

Eigen::VectorXd vec(const json& j) {
  Eigen::VectorXd v(static_cast<Eigen::Index>(j.size()));
  for (std::size_t i = 0; i < j.size(); ++i) v(static_cast<Eigen::Index>(i)) = j[i].get<double>();
  return v;
}

class Agents : public ::testing::Test {
 protected:
  void start(std::vector<std::string> extra = {}) {
    db_ = dir_.path() / "db" / "agents.db";
    std::vector<std::string> args = {"--db", db_.string(), "--web-root",
                                     (dir_.path() / "web").string()};
    args.insert(args.end(), extra.begin(), extra.end());
    server_ = std::make_unique<ServerProcess>(dir_.path(), args);
    server_->start();
  }
  void TearDown() override {
    if (server_ && server_->running()) {
      EXPECT_EQ(server_->stop(SIGTERM), 0);
    }
  }
  std::string create(httplib::Client& c, const json& request) {
    Reply r = post(c, "/v1/agents", request);
    EXPECT_EQ(r.status, 201) << r.body;
    return r.status == 201 ? r.j["id"].get<std::string>() : std::string();
  }

  TempDir dir_;
  fs::path db_;
  std::unique_ptr<ServerProcess> server_;
};

TEST_F(Agents, BeliefIsAnExactKalmanFilterWithPredictOnlySteps) {
  start();
  auto c = server_->client();
  const Reply created = post(c, "/v1/agents", linear_agent_request());
  ASSERT_EQ(created.status, 201) << created.body;
  const std::string id = created.j["id"].get<std::string>();
  EXPECT_EQ(created.j["index"], 0);
  EXPECT_EQ(created.j["control"], created.j["plan"]["controls"][0]);
  EXPECT_EQ(created.j["plan"]["solver"]["strategy"], "cold");

  const Reply agent = get(c, "/v1/agents/" + id);
  ASSERT_EQ(agent.status, 200) << agent.body;
  const json& dyn = agent.j["config"]["model"]["dynamics"];
  const Eigen::MatrixXd A = mat(dyn["A"]), B = mat(dyn["B"]), Q = mat(dyn["Q"]);
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(2, 4);
  H(0, 0) = H(1, 1) = 1.0;
  Eigen::MatrixXd R(2, 2);
  R << 0.04, 0.01, 0.01, 0.09;
  Eigen::VectorXd m = vec(paper_belief()["mean"]);
  Eigen::MatrixXd S = mat(paper_belief()["cov"]);
  json last_control = created.j["control"];
  for (int k = 1; k <= 8; ++k) {
    json step = {{"index", k}};
    Eigen::VectorXd u = vec(last_control);
    if (k % 3 == 1) {  // an override, outside the bounds
      u = Eigen::Vector2d(1.5, -2.0 + 0.1 * k);
      step["control"] = {u(0), u(1)};
    }
    const bool dropped = k % 4 == 2;
    const Eigen::Vector2d y(0.05 * k, -1.0 + 0.2 * k);
    if (dropped) {
      if (k == 2) step["observation"] = nullptr;  // null and absent alike
    } else {
      step["observation"] = {y(0), y(1)};
    }
    const Reply r = post(c, "/v1/agents/" + id + "/steps", step);
    ASSERT_EQ(r.status, 200) << r.body;
    const Eigen::VectorXd mb = A * m + B * u;
    const Eigen::MatrixXd Sb = A * S * A.transpose() + Q;
    if (dropped) {
      m = mb;
      S = Sb;
    } else {
      const Eigen::MatrixXd K = Sb * H.transpose() * (H * Sb * H.transpose() + R).inverse();
      m = mb + K * (y - H * mb);
      S = (Eigen::MatrixXd::Identity(4, 4) - K * H) * Sb;
    }
    EXPECT_EQ(r.j["index"], k);
    const Eigen::VectorXd got_m = vec(r.j["belief"]["mean"]);
    const Eigen::MatrixXd got_S = mat(r.j["belief"]["cov"]);
    EXPECT_LT((got_m - m).cwiseAbs().maxCoeff(), 1e-10) << "step " << k;
    EXPECT_LT((got_S - S).cwiseAbs().maxCoeff(), 1e-10) << "step " << k;
    // Compact by default: the control, the index and the belief.
    EXPECT_FALSE(r.j.contains("plan"));
    EXPECT_EQ(r.j.size(), 3u) << r.body;
    last_control = r.j["control"];
  }
  // The full answer on request.
  const Reply full = post(c, "/v1/agents/" + id + "/steps",
                          {{"observation", {0.4, 0.6}}, {"response", "full"}});
  ASSERT_EQ(full.status, 200) << full.body;
  EXPECT_EQ(full.j["index"], 9);
  EXPECT_EQ(full.j["plan"]["controls"][0], full.j["control"]);
  EXPECT_NE(full.j["plan"]["solver"]["strategy"], "cold");
  EXPECT_TRUE(full.j.contains("innovation"));
  EXPECT_TRUE(full.j["time_ms"].contains("total"));
  const Reply predict_only = post(c, "/v1/agents/" + id + "/steps",
                                  {{"response", {{"filter", true}}}});
  ASSERT_EQ(predict_only.status, 200);
  EXPECT_TRUE(predict_only.j["innovation"].is_null());
  EXPECT_EQ(predict_only.j["predicted"], predict_only.j["belief"]);

  // The history: every step, oldest first, paged.
  const Reply h = get(c, "/v1/agents/" + id + "/steps?limit=4&offset=8");
  ASSERT_EQ(h.status, 200) << h.body;
  EXPECT_EQ(h.j["total"], 11);
  EXPECT_EQ(h.j["steps"].size(), 3u);
  EXPECT_EQ(h.j["steps"][0]["index"], 8);
  EXPECT_TRUE(h.j["next_offset"].is_null());
  EXPECT_EQ(h.j["steps"][1]["belief"], full.j["belief"]);
  const Reply list = get(c, "/v1/agents");
  ASSERT_EQ(list.status, 200);
  EXPECT_EQ(list.j["total"], 1);
  EXPECT_EQ(list.j["agents"][0]["index"], 10);
}

TEST_F(Agents, IndexConflictsAndRetriesAnsweredFromTheStore) {
  start();
  auto c = server_->client();
  const std::string id = create(c, paper_agent_request());
  const json step1 = {{"index", 1}, {"observation", {0.9, -1.45}}};
  const Reply first = post(c, "/v1/agents/" + id + "/steps", step1);
  ASSERT_EQ(first.status, 200) << first.body;
  // The same step again: the stored answer, byte for byte; nothing changes.
  const Reply again = post(c, "/v1/agents/" + id + "/steps", step1);
  ASSERT_EQ(again.status, 200);
  EXPECT_EQ(again.body, first.body);
  EXPECT_EQ(get(c, "/v1/agents/" + id).j["index"], 1);
  EXPECT_EQ(get(c, "/v1/agents/" + id + "/steps").j["total"], 2);
  // Another body with the same index: 409, the current index in the message.
  const Reply other = post(c, "/v1/agents/" + id + "/steps",
                           {{"index", 1}, {"observation", {0.8, -1.45}}});
  EXPECT_EQ(other.status, 409) << other.body;
  EXPECT_EQ(other.j["error"]["code"], "index_conflict");
  EXPECT_NE(other.j["error"]["message"].get<std::string>().find("index is 1"), std::string::npos);
  const Reply ahead = post(c, "/v1/agents/" + id + "/steps",
                           {{"index", 3}, {"observation", {0.8, -1.45}}});
  EXPECT_EQ(ahead.status, 409);
  EXPECT_EQ(ahead.j["error"]["code"], "index_conflict");
  EXPECT_EQ(get(c, "/v1/agents/" + id).j["index"], 1);
  EXPECT_EQ(get(c, "/v1/agents/" + id + "/steps").j["total"], 2);
}

TEST_F(Agents, TwoClientsRacingOneWinsNothingLostOrDoubled) {
  start();
  auto c = server_->client();
  const std::string id = create(c, paper_agent_request());
  constexpr int kRounds = 8;
  std::vector<std::string> winners;
  for (int k = 1; k <= kRounds; ++k) {
    std::array<Reply, 2> replies;
    std::atomic<int> ready{0};
    std::vector<std::thread> threads;
    for (int t = 0; t < 2; ++t) {
      threads.emplace_back([&, t] {
        auto cl = server_->client();
        ++ready;
        while (ready.load() < 2) std::this_thread::yield();
        replies[static_cast<std::size_t>(t)] =
            post(cl, "/v1/agents/" + id + "/steps",
                 {{"index", k}, {"observation", {0.9 + 0.01 * t, -1.4 + 0.05 * k}}});
      });
    }
    for (auto& th : threads) th.join();
    int ok = 0, conflict = 0;
    for (const Reply& r : replies) {
      if (r.status == 200) {
        ++ok;
        winners.push_back(r.body);
      }
      if (r.status == 409 && r.j["error"]["code"] == "index_conflict") ++conflict;
    }
    EXPECT_EQ(ok, 1) << "round " << k;
    EXPECT_EQ(conflict, 1) << "round " << k;
  }
  const Reply h = get(c, "/v1/agents/" + id + "/steps?limit=100");
  ASSERT_EQ(h.j["total"], kRounds + 1);
  EXPECT_EQ(get(c, "/v1/agents/" + id).j["index"], kRounds);
  // The stored beliefs are the winners' answers, in order.
  for (int k = 1; k <= kRounds; ++k) {
    EXPECT_EQ(h.j["steps"][static_cast<std::size_t>(k)]["belief"],
              json::parse(winners[static_cast<std::size_t>(k - 1)])["belief"]);
  }
}

TEST_F(Agents, DeletedAgentIs404AndBadInputStoresNothing) {
  start();
  auto c = server_->client();
  const std::string id = create(c, paper_agent_request());
  const std::string steps = "/v1/agents/" + id + "/steps";
  struct Bad {
    json body;
    const char* code;
    const char* path;
  };
  const std::vector<Bad> bad = {
      {{{"observation", {1.0, 2.0, 3.0}}}, "wrong_dimension", "/observation"},
      {{{"observation", {1.0, "x"}}}, "wrong_type", "/observation/1"},
      {{{"control", {1.0}}}, "wrong_dimension", "/control"},
      {{{"index", 0}}, "out_of_range", "/index"},
      {{{"time_budget_ms", -1}}, "out_of_range", "/time_budget_ms"},
      {{{"observation", {1.0, 2.0}}, {"extra", 1}}, "unknown_field", "/extra"},
      {{{"true_state", {1.0}}}, "wrong_dimension", "/true_state"},
  };
  for (const Bad& b : bad) {
    const Reply r = post(c, steps, b.body);
    EXPECT_EQ(r.status, 422) << b.body.dump() << " " << r.body;
    EXPECT_EQ(r.j["error"]["code"], b.code) << r.body;
    EXPECT_EQ(r.j["error"]["path"], b.path) << r.body;
  }
  // A number beyond a double (the only non-finite a JSON text can carry).
  auto raw = c.Post(steps.c_str(), R"({"observation": [1e400, 0]})", "application/json");
  ASSERT_TRUE(raw);
  EXPECT_EQ(raw->status, 422) << raw->body;
  EXPECT_EQ(get(c, "/v1/agents/" + id).j["index"], 0);
  EXPECT_EQ(get(c, steps).j["total"], 1);
  // An applied control outside the bounds is allowed.
  EXPECT_EQ(post(c, steps, {{"control", {5.0, -5.0}}, {"observation", {0.9, -1.4}}}).status, 200);
  // A time budget too short for the solver still answers a control (the
  // shifted plan as it stands), and says so.
  const Reply hurried = post(c, steps, {{"observation", {0.9, -1.4}}, {"time_budget_ms", 1e-6},
                                        {"response", {{"plan", true}}}});
  ASSERT_EQ(hurried.status, 200) << hurried.body;
  EXPECT_EQ(hurried.j["plan"]["solver"]["status"], "time_limit");
  EXPECT_EQ(hurried.j["control"], hurried.j["plan"]["controls"][0]);
  // A bad creation.
  json no_goal = paper_agent_request();
  no_goal.erase("goal");
  const Reply nc = post(c, "/v1/agents", no_goal);
  EXPECT_EQ(nc.status, 422);
  EXPECT_EQ(nc.j["error"]["path"], "/goal");

  ASSERT_EQ(c.Delete(("/v1/agents/" + id).c_str())->status, 204);
  EXPECT_EQ(post(c, steps, {{"observation", {0.9, -1.4}}}).status, 404);
  EXPECT_EQ(get(c, "/v1/agents/" + id).status, 404);
  EXPECT_EQ(get(c, steps).status, 404);
  EXPECT_EQ(c.Delete(("/v1/agents/" + id).c_str())->status, 404);
  EXPECT_EQ(get(c, "/v1/agents").j["total"], 0);
}

TEST_F(Agents, LimitsOnAgentsAndOnTheirHistory) {
  start({"--max-agents", "2", "--max-agent-steps", "3"});
  auto c = server_->client();
  const std::string a = create(c, paper_agent_request());
  create(c, paper_agent_request());
  const Reply third = post(c, "/v1/agents", paper_agent_request());
  EXPECT_EQ(third.status, 409) << third.body;
  EXPECT_EQ(third.j["error"]["code"], "too_many_agents");
  EXPECT_NE(third.j["error"]["message"].get<std::string>().find("--max-agents"),
            std::string::npos);
  // Past 3 stored steps the oldest go, and the agent goes on.
  for (int k = 1; k <= 6; ++k) {
    ASSERT_EQ(post(c, "/v1/agents/" + a + "/steps",
                   {{"index", k}, {"observation", {0.9, -1.4 + 0.1 * k}}})
                  .status,
              200);
  }
  const Reply h = get(c, "/v1/agents/" + a + "/steps");
  EXPECT_EQ(h.j["total"], 3);
  EXPECT_EQ(h.j["max_steps"], 3);
  ASSERT_EQ(h.j["steps"].size(), 3u);
  EXPECT_EQ(h.j["steps"][0]["index"], 4);
  EXPECT_EQ(h.j["steps"][2]["index"], 6);
  // Deleting one makes room.
  ASSERT_EQ(c.Delete(("/v1/agents/" + a).c_str())->status, 204);
  EXPECT_EQ(post(c, "/v1/agents", paper_agent_request()).status, 201);
}

TEST_F(Agents, KillNineAndRestartGoOnFromTheLastAcknowledgedStep) {
  start();
  std::string id, last_body;
  json last_request;
  {
    auto c = server_->client();
    id = create(c, paper_agent_request());
    for (int k = 1; k <= 5; ++k) {
      last_request = {{"index", k}, {"observation", {0.9 - 0.1 * k, -1.4 + 0.2 * k}}};
      const Reply r = post(c, "/v1/agents/" + id + "/steps", last_request);
      ASSERT_EQ(r.status, 200) << r.body;
      last_body = r.body;
    }
  }
  server_->kill9();
  server_->start();
  auto c = server_->client();
  const Reply agent = get(c, "/v1/agents/" + id);
  ASSERT_EQ(agent.status, 200) << agent.body;
  EXPECT_EQ(agent.j["index"], 5);
  // The identical belief: every number as answered before the crash.
  EXPECT_EQ(agent.j["belief"], json::parse(last_body)["belief"]);
  // The retry of the last step answers the stored text.
  const Reply retry = post(c, "/v1/agents/" + id + "/steps", last_request);
  EXPECT_EQ(retry.status, 200);
  EXPECT_EQ(retry.body, last_body);
  // And it goes on from there, as if there had been no crash: a second
  // server that never crashed gives the same step 6.
  const json step6 = {{"index", 6}, {"observation", {0.2, 0.0}}};
  const Reply next = post(c, "/v1/agents/" + id + "/steps", step6);
  ASSERT_EQ(next.status, 200) << next.body;
  EXPECT_EQ(next.j["index"], 6);

  TempDir other;
  ServerProcess reference(other.path(), {"--db", (other.path() / "r.db").string(), "--web-root",
                                         (other.path() / "web").string()});
  reference.start();
  auto rc = reference.client();
  const std::string rid = create(rc, paper_agent_request());
  for (int k = 1; k <= 5; ++k) {
    ASSERT_EQ(post(rc, "/v1/agents/" + rid + "/steps",
                   {{"index", k}, {"observation", {0.9 - 0.1 * k, -1.4 + 0.2 * k}}})
                  .status,
              200);
  }
  const Reply ref6 = post(rc, "/v1/agents/" + rid + "/steps", step6);
  EXPECT_EQ(ref6.j["belief"], next.j["belief"]);
  EXPECT_EQ(ref6.j["control"], next.j["control"]);
  EXPECT_EQ(reference.stop(SIGTERM), 0);
}

// Past several checkpoints (the store's checkpoint thread: 5,000 steps of
// about 3 -wal pages each, the thread woken at 4,000 pages) the -wal stays
// bounded, and kill -9 right after the last answer still gives the
// identical belief and the stored answer for a retry.
TEST_F(Agents, CheckpointsKeepTheWalBoundedAndKillNineLosesNothing) {
  start({"--keep-alive-max", "100000", "--no-access-log"});
  fs::path wal = db_;
  wal += "-wal";
  std::string id, last_body;
  json last_request;
  std::uintmax_t largest = 0;
  {
    auto c = server_->client();
    id = create(c, paper_agent_request());
    for (int k = 1; k <= 5000; ++k) {
      last_request = {{"index", k},
                      {"observation", {1.0 + 0.001 * (k % 50), -1.2 + 0.002 * (k % 30)}}};
      const Reply r = post(c, "/v1/agents/" + id + "/steps", last_request);
      ASSERT_EQ(r.status, 200) << k << ": " << r.body;
      last_body = r.body;
      std::error_code ec;
      largest = std::max(largest, fs::file_size(wal, ec));
    }
  }
  std::printf("[agents] largest -wal over 5,000 steps: %ju bytes\n", largest);
  // The mark (4,000 pages) and what arrives while the thread copies; far
  // below the 5,000 x 3 pages without checkpoints.
  EXPECT_LE(largest, 7000u * (4096u + 24u));
  server_->kill9();
  server_->start();
  auto c = server_->client();
  const Reply agent = get(c, "/v1/agents/" + id);
  ASSERT_EQ(agent.status, 200) << agent.body;
  EXPECT_EQ(agent.j["index"], 5000);
  EXPECT_EQ(agent.j["belief"], json::parse(last_body)["belief"]);
  EXPECT_EQ(agent.j["steps_stored"], 5001);
  const Reply retry = post(c, "/v1/agents/" + id + "/steps", last_request);
  EXPECT_EQ(retry.status, 200);
  EXPECT_EQ(retry.body, last_body);
}

// Two servers on one PostgreSQL database: an agent made on one is stepped on
// both; racing steps with an index, one wins and the other gets 409 (the
// conditional write, whichever server's copy is stale).
// An agent with a keep-out disk at the station: EFE1 heads for the station
// without one (the paper's experiment). Every answered plan either keeps the
// reported bound at or below max_probability at each planned step or says
// `infeasible`; the bound is checked against a Monte Carlo estimate of
// P(position in disk) from the stored plan's predicted position Gaussians
// (the bound may not under-state it).
TEST_F(Agents, KeepOutConstraintsHoldAtEveryStepOfTheLoop) {
  start();
  auto c = server_->client();
  json req = paper_agent_request();
  req["name"] = "keep-out robot";
  req["objective"] = {{"agent", "EFE1"}, {"wrap_angles", false}};
  constexpr double kP = 0.05, kRadius = 0.3;
  req["constraints"] = {{"keep_out", {{{"center", {0.0, 0.0}}, {"radius", kRadius}}}},
                        {"max_probability", kP}};
  req["solver"] = {{"strategy", "single"}, {"algorithm", "LD_LBFGS"}, {"time_limit_ms", 0}};
  const Reply created = post(c, "/v1/agents", req);
  ASSERT_EQ(created.status, 201) << created.body;
  const std::string id = created.j["id"].get<std::string>();
  // A noise-free robot driven by the answered controls.
  Eigen::Vector4d x(0.0, -1.0, 0.0, 0.0);
  json u = created.j["control"];
  int feasible_plans = 0;
  for (int k = 1; k <= 12; ++k) {
    for (int a = 0; a < 2; ++a) {
      x(a) += 0.5 * x(a + 2) + 0.125 * u[static_cast<std::size_t>(a)].get<double>();
      x(a + 2) += 0.5 * u[static_cast<std::size_t>(a)].get<double>();
    }
    const json y = {std::hypot(x(0), x(1)), std::atan2(x(1), x(0))};
    const Reply r = post(c, "/v1/agents/" + id + "/steps",
                         {{"index", k}, {"observation", y}, {"response", "full"}});
    ASSERT_EQ(r.status, 200) << r.body;
    const json& plan = r.j["plan"];
    ASSERT_TRUE(plan.contains("keep_out")) << r.body;
    if (plan["solver"]["status"] != "infeasible") {
      ++feasible_plans;
      EXPECT_TRUE(plan["keep_out"]["satisfied"].get<bool>()) << "step " << k;
      for (const json& st : plan["steps"]) {
        EXPECT_LE(st["keep_out_probability"].get<double>(), kP + 1e-9) << "step " << k;
        EXPECT_LE(st["keep_out_exact_probability"].get<double>(),
                  st["keep_out_probability"].get<double>() + 1e-12);
      }
    }
    u = r.j["control"];
  }
  EXPECT_GE(feasible_plans, 6);  // the first steps may be infeasible (S_0 = 0.5 I)

  // The stored plans' predicted positions: Monte Carlo of P(in disk).
  const Reply hist = get(c, "/v1/agents/" + id + "/steps?limit=100");
  ASSERT_EQ(hist.status, 200) << hist.body;
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n01;
  int checked = 0;
  for (const json& rec : hist.j["steps"]) {
    const json& steps = rec["plan"]["steps"];
    ASSERT_EQ(steps.size(), 5u);
    for (const json& st : steps) {
      const Eigen::Vector2d mean(st["mean"][0].get<double>(), st["mean"][1].get<double>());
      const Eigen::Matrix2d cov = mat(st["position_cov"]);
      const Eigen::Matrix2d L = Eigen::LLT<Eigen::Matrix2d>(cov).matrixL();
      constexpr int kSamples = 40000;
      int inside = 0;
      for (int i = 0; i < kSamples; ++i) {
        const Eigen::Vector2d z = mean + L * Eigen::Vector2d(n01(rng), n01(rng));
        if (z.norm() < kRadius) ++inside;
      }
      const double p_mc = static_cast<double>(inside) / kSamples;
      const double se = std::sqrt(std::max(p_mc * (1 - p_mc), 1e-6) / kSamples);
      EXPECT_LE(p_mc, st["keep_out_probability"].get<double>() + 4 * se + 1e-4);
      EXPECT_NEAR(p_mc, st["keep_out_exact_probability"].get<double>(), 4 * se + 1e-4);
      ++checked;
    }
  }
  EXPECT_EQ(checked, 13 * 5);
}

// Where the goal is on the plane is stored with the agent (its pictures
// draw it): the goal's state; the position whose range and bearing are the
// goal mean (r = 2, bearing pi/3 from the station at the origin); or given.
TEST_F(Agents, TheGoalsPositionIsStoredInTheConfig) {
  start();
  auto c = server_->client();
  const std::string from_state = create(c, paper_agent_request());
  const json g1 = get(c, "/v1/agents/" + from_state).j["config"]["goal_position"];
  ASSERT_EQ(g1.size(), 2u);
  EXPECT_NEAR(g1[0].get<double>(), 0.0, 1e-12);
  EXPECT_NEAR(g1[1].get<double>(), 1.0, 1e-12);
  json req = paper_agent_request();
  const double pi = std::acos(-1.0);
  req["goal"] = {{"mean", {2.0, pi / 3}}, {"cov", {{0.5, 0.0}, {0.0, 0.5}}}};
  const std::string from_mean = create(c, req);
  const json g2 = get(c, "/v1/agents/" + from_mean).j["config"]["goal_position"];
  ASSERT_EQ(g2.size(), 2u);
  EXPECT_NEAR(g2[0].get<double>(), 2.0 * std::cos(pi / 3), 1e-12);
  EXPECT_NEAR(g2[1].get<double>(), 2.0 * std::sin(pi / 3), 1e-12);
  req["goal_position"] = {0.25, -0.5};
  const std::string given = create(c, req);
  EXPECT_EQ(get(c, "/v1/agents/" + given).j["config"]["goal_position"], json({0.25, -0.5}));
  req["goal_position"] = {0.25};
  const Reply bad = post(c, "/v1/agents", req);
  EXPECT_EQ(bad.status, 422) << bad.body;
  EXPECT_EQ(bad.j["error"]["path"], "/goal_position");
}

// A request with several independent mistakes gets them all in one answer
// (error.details, the first also as error.code/message/path), as every
// other request does; nothing is stored.
TEST_F(Agents, EveryIndependentMistakeInOneAnswer) {
  start();
  auto c = server_->client();
  json req = paper_agent_request();
  req["belief"]["mean"] = {0.0, -1.0};  // D_x = 4
  req["horizon"] = 0;
  req["colour"] = "red";
  const Reply bad = post(c, "/v1/agents", req);
  ASSERT_EQ(bad.status, 422) << bad.body;
  std::vector<std::string> paths;
  for (const json& d : bad.j["error"]["details"]) paths.push_back(d["path"].get<std::string>());
  EXPECT_EQ(paths, (std::vector<std::string>{"/colour", "/belief/mean", "/horizon"})) << bad.body;
  EXPECT_EQ(bad.j["error"]["path"], "/colour");
  EXPECT_EQ(get(c, "/v1/agents").j["total"], 0);

  const std::string id = create(c, paper_agent_request());
  const Reply bad_step = post(c, "/v1/agents/" + id + "/steps",
                              {{"index", 1}, {"observation", {1.0}}, {"control", {0.0, "x"}}});
  ASSERT_EQ(bad_step.status, 422) << bad_step.body;
  paths.clear();
  for (const json& d : bad_step.j["error"]["details"]) paths.push_back(d["path"].get<std::string>());
  EXPECT_EQ(paths, (std::vector<std::string>{"/control/1", "/observation"})) << bad_step.body;
  EXPECT_EQ(get(c, "/v1/agents/" + id).j["index"], 0);
}

TEST(AgentsOnPostgres, TwoServersRacingOnOneAgent) {
  PgCluster pg;
  if (!pg.ok()) GTEST_SKIP() << "PostgreSQL cannot start here: " << pg.why();
  const std::string uri = pg.create_database("agents");
  TempDir dir;
  std::vector<std::unique_ptr<ServerProcess>> servers;
  for (int i = 0; i < 2; ++i) {
    const fs::path d = dir.path() / ("s" + std::to_string(i));
    fs::create_directories(d);
    servers.push_back(std::make_unique<ServerProcess>(
        d, std::vector<std::string>{"--db", uri, "--web-root", (d / "web").string()}));
    servers.back()->start();
  }
  auto c0 = servers[0]->client();
  const Reply created = post(c0, "/v1/agents", paper_agent_request());
  ASSERT_EQ(created.status, 201) << created.body;
  const std::string id = created.j["id"].get<std::string>();
  constexpr int kRounds = 6;
  for (int k = 1; k <= kRounds; ++k) {
    std::array<Reply, 2> replies;
    std::vector<std::thread> threads;
    for (int t = 0; t < 2; ++t) {
      threads.emplace_back([&, t] {
        auto cl = servers[static_cast<std::size_t>(t)]->client();
        replies[static_cast<std::size_t>(t)] =
            post(cl, "/v1/agents/" + id + "/steps",
                 {{"index", k}, {"observation", {0.9 + 0.01 * t, -1.4 + 0.05 * k}}});
      });
    }
    for (auto& th : threads) th.join();
    int ok = 0, conflict = 0;
    for (const Reply& r : replies) {
      ok += r.status == 200;
      conflict += r.status == 409;
    }
    EXPECT_EQ(ok, 1) << "round " << k << ": " << replies[0].body << " / " << replies[1].body;
    EXPECT_EQ(conflict, 1) << "round " << k;
  }
  auto c1 = servers[1]->client();
  EXPECT_EQ(get(c1, "/v1/agents/" + id).j["index"], kRounds);
  EXPECT_EQ(get(c0, "/v1/agents/" + id + "/steps?limit=100").j["total"], kRounds + 1);
  // Either server steps it on from there.
  EXPECT_EQ(post(c1, "/v1/agents/" + id + "/steps", {{"index", kRounds + 1}}).status, 200);
  EXPECT_EQ(post(c0, "/v1/agents/" + id + "/steps", {{"index", kRounds + 2}}).status, 200);
  for (auto& s : servers) {
    EXPECT_EQ(s->stop(SIGTERM), 0);
  }
}

}  // namespace
}  // namespace efeplan::test
