// POST /v1/runs: preset expansion, overrides, agents, the normalised config
// and its hash, and the stored forms of trials and summaries.
#include <string>
#include <vector>

#include "api_test_support.hpp"
#include "efeplan/presets.hpp"
#include "efeplan/simulation.hpp"

namespace {

using namespace efeplan_api_test;
namespace api = efeplan::api;
using efeplan::Approximation;

TEST(Runs, Kouw2024PresetIsTheCorePreset) {
  const api::RunSpec spec = api::parse_run(json::parse(R"({"preset": "kouw2024"})"), Limits{});
  const efeplan::Scenario p = efeplan::presets::kouw2024();
  const efeplan::Scenario& s = spec.scenario;
  EXPECT_EQ(s.model.dynamics.A, p.model.dynamics.A);
  EXPECT_EQ(s.model.dynamics.B, p.model.dynamics.B);
  EXPECT_EQ(s.model.dynamics.Q, p.model.dynamics.Q);
  EXPECT_EQ(s.model.R, p.model.R);
  EXPECT_STREQ(s.model.sensor.kind_name(), p.model.sensor.kind_name());
  EXPECT_EQ(s.model.sensor.station(0), p.model.sensor.station(0));
  EXPECT_EQ(s.initial_state, p.initial_state);
  EXPECT_EQ(s.initial_belief.mean, p.initial_belief.mean);
  EXPECT_EQ(s.initial_belief.cov, p.initial_belief.cov);
  EXPECT_EQ(s.goal.mean, p.goal.mean);
  EXPECT_EQ(s.goal.cov, p.goal.cov);
  EXPECT_EQ(s.steps, p.steps);
  EXPECT_EQ(s.plan.horizon, p.plan.horizon);
  EXPECT_EQ(s.plan.bounds.lower, p.plan.bounds.lower);
  EXPECT_EQ(s.plan.bounds.upper, p.plan.bounds.upper);
  EXPECT_EQ(s.plan.solver.algorithm, p.plan.solver.algorithm);
  EXPECT_EQ(s.plan.solver.max_evaluations, p.plan.solver.max_evaluations);
  EXPECT_EQ(s.plan.solver.relative_tolerance, p.plan.solver.relative_tolerance);
  EXPECT_EQ(s.plan.solver.time_limit_ms, p.plan.solver.time_limit_ms);
  EXPECT_EQ(s.lost_threshold, p.lost_threshold);
  EXPECT_EQ(s.warm_start, p.warm_start);

  const auto agents = efeplan::presets::kouw2024_agents();
  ASSERT_EQ(spec.agents.size(), agents.size());
  for (std::size_t i = 0; i < agents.size(); ++i) {
    EXPECT_EQ(spec.agents[i].name, agents[i].name);
    EXPECT_EQ(spec.agents[i].objective.approximation, agents[i].objective.approximation);
    EXPECT_EQ(spec.agents[i].objective.ambiguity, agents[i].objective.ambiguity);
    EXPECT_EQ(spec.agents[i].objective.wrap_angles, agents[i].objective.wrap_angles);
    EXPECT_EQ(spec.agents[i].objective.control_precision, agents[i].objective.control_precision);
    EXPECT_EQ(spec.agents[i].filter, agents[i].filter);
  }
  EXPECT_EQ(spec.repetitions, 100);
  EXPECT_EQ(spec.seed, 1u);
  EXPECT_EQ(spec.name, "kouw2024");
}

TEST(Runs, ConfigIsNormalisedIdempotentAndHashed) {
  const api::RunSpec spec = api::parse_run(run_request(), Limits{});
  const json& c = spec.config;
  for (const char* k :
       {"name", "preset", "scenario", "agents", "repetitions", "seed", "lost_threshold"}) {
    EXPECT_TRUE(c.contains(k)) << k;
  }
  for (const char* k : {"model", "initial_state", "belief", "goal", "steps", "horizon",
                        "control_bounds", "solver", "warm_start"}) {
    EXPECT_TRUE(c["scenario"].contains(k)) << k;
  }
  for (const char* k : {"algorithm", "max_evaluations", "relative_tolerance", "absolute_tolerance",
                        "x_tolerance", "time_limit_ms"}) {
    EXPECT_TRUE(c["scenario"]["solver"].contains(k)) << k;
  }
  EXPECT_TRUE(c["scenario"]["model"]["dynamics"].contains("A"));
  EXPECT_TRUE(c["scenario"]["goal"].contains("mean"));
  EXPECT_EQ(c["agents"][0]["objective"]["approximation"], "ET1");
  EXPECT_EQ(c["agents"][0]["objective"]["wrap_angles"], false);
  EXPECT_EQ(c["agents"][0]["filter"], "ET2");
  EXPECT_EQ(c["scenario"]["steps"], 3);

  EXPECT_EQ(spec.config_hash, api::sha256_hex(api::dump(c)));
  EXPECT_EQ(spec.config_hash.size(), 64u);
  const api::RunSpec again = api::parse_run(c, Limits{});
  EXPECT_EQ(api::dump(again.config), api::dump(c));
  EXPECT_EQ(again.config_hash, spec.config_hash);
  const api::RunSpec replay = api::run_from_config(c, Limits{});
  EXPECT_EQ(replay.config_hash, spec.config_hash);
  EXPECT_EQ(replay.scenario.model.dynamics.A, spec.scenario.model.dynamics.A);
  EXPECT_EQ(replay.seed, spec.seed);

  // The same request written differently (key order, integral floats) has the
  // same hash; a different number does not.
  const api::RunSpec reordered = api::parse_run(
      json::parse(
          R"({"seed": 1.0, "scenario": {"steps": 3}, "repetitions": 2, "agents": ["EFE1", "EFE2"],
                      "preset": "kouw2024", "name": "t"})"),
      Limits{});
  EXPECT_EQ(reordered.config_hash, spec.config_hash);
  json other = run_request();
  other["seed"] = 2;
  EXPECT_NE(api::parse_run(other, Limits{}).config_hash, spec.config_hash);
}

TEST(Runs, ScenarioFieldsOverrideThePreset) {
  json r = json::parse(R"({"preset": "kouw2024", "scenario": {"steps": 5, "horizon": 3,
      "model": {"sensor": {"type": "range_bearing", "station": [1, 0], "R": [[1e-4, 0], [0, 1e-4]]}},
      "warm_start": "shift", "solver": {"algorithm": "LD_SLSQP"}}, "lost_threshold": 0.25})");
  const api::RunSpec spec = api::parse_run(r, Limits{});
  const efeplan::Scenario p = efeplan::presets::kouw2024();
  EXPECT_EQ(spec.scenario.steps, 5);
  EXPECT_EQ(spec.scenario.plan.horizon, 3);
  EXPECT_EQ(spec.scenario.model.sensor.station(0), efeplan::Vec2(1, 0));
  EXPECT_EQ(spec.scenario.model.R(0, 0), 1e-4);
  EXPECT_EQ(spec.scenario.model.dynamics.A, p.model.dynamics.A);  // kept
  EXPECT_EQ(spec.scenario.initial_state, p.initial_state);        // kept
  EXPECT_EQ(spec.scenario.warm_start, efeplan::WarmStart::kShift);
  EXPECT_EQ(spec.scenario.plan.solver.algorithm, efeplan::Algorithm::kSLSQP);
  EXPECT_EQ(spec.scenario.lost_threshold, 0.25);
}

TEST(Runs, SeedTakesAnyUint64) {
  json r = run_request();
  r["seed"] = 18446744073709551615ULL;
  const api::RunSpec spec = api::parse_run(api::parse_body(api::dump(r), Limits{}), Limits{});
  EXPECT_EQ(spec.seed, 18446744073709551615ULL);
  EXPECT_EQ(spec.config["seed"].get<uint64_t>(), 18446744073709551615ULL);
  EXPECT_NE(api::dump(spec.config).find("18446744073709551615"), std::string::npos);
}

TEST(Runs, AgentsAsObjectsAndWithoutPreset) {
  json r = json::object();
  r["scenario"] = json::object();
  r["scenario"]["model"] = paper_model();
  r["scenario"]["initial_state"] = json::array({0, -1, 0, 0});
  r["scenario"]["initial_belief"] = paper_belief();
  r["scenario"]["goal"] = paper_goal();
  r["scenario"]["horizon"] = 4;
  r["agents"] = json::parse(R"(["EFE2", "MPC",
      {"name": "mine", "objective": {"approximation": "UT", "ambiguity": false, "ut": {"alpha": 0.3}},
       "filter": "UT", "filter_ut": {"alpha": 0.2, "sqrt": "cholesky"}},
      {"name": "EFE1", "filter": "ET1"}])");
  const api::RunSpec spec = api::parse_run(r, Limits{});
  ASSERT_EQ(spec.agents.size(), 4u);
  EXPECT_EQ(spec.name, "run");
  EXPECT_EQ(spec.scenario.steps, 30);
  EXPECT_TRUE(spec.agents[0].objective.wrap_angles);  // no preset: the API default
  EXPECT_EQ(spec.agents[1].objective.kind, efeplan::Objective::Kind::kMpc);
  EXPECT_EQ(spec.agents[1].objective.goal_state(1), 1.0);  // from the goal's state
  EXPECT_EQ(spec.agents[2].objective.approximation, Approximation::kUT);
  EXPECT_FALSE(spec.agents[2].objective.ambiguity);
  EXPECT_EQ(spec.agents[2].objective.ut.alpha, 0.3);
  EXPECT_EQ(spec.agents[2].filter, Approximation::kUT);
  EXPECT_EQ(spec.agents[2].filter_ut.alpha, 0.2);
  EXPECT_EQ(spec.agents[2].filter_ut.sqrt, efeplan::UtParams::Sqrt::kCholesky);
  EXPECT_EQ(spec.agents[3].objective.approximation, Approximation::kET1);
  EXPECT_EQ(spec.agents[3].filter, Approximation::kET1);
  // The normalised config replays to the same agents.
  const api::RunSpec again = api::parse_run(spec.config, Limits{});
  EXPECT_EQ(again.config_hash, spec.config_hash);
  EXPECT_EQ(again.agents[1].objective.goal_state, spec.agents[1].objective.goal_state);
}

TEST(Runs, MpcExamplePreset) {
  const api::RunSpec spec = api::parse_run(json::parse(R"({"preset": "mpc_example"})"), Limits{});
  const efeplan::Scenario p = efeplan::presets::mpc_example();
  EXPECT_EQ(spec.scenario.steps, p.steps);
  ASSERT_EQ(spec.agents.size(), 1u);
  EXPECT_EQ(spec.agents[0].name, "MPC");
  EXPECT_EQ(spec.agents[0].filter, Approximation::kET1);
  EXPECT_EQ(spec.agents[0].objective.goal_state,
            efeplan::presets::mpc_agent().objective.goal_state);
  EXPECT_EQ(spec.agents[0].objective.cost_matrix,
            efeplan::presets::mpc_agent().objective.cost_matrix);
}

efeplan::MonteCarloResult simulate(const api::RunSpec& spec) {
  efeplan::MonteCarloOptions mc;
  mc.repetitions = spec.repetitions;
  mc.seed = spec.seed;
  mc.threads = 1;
  efeplan::MonteCarloResult res;
  EXPECT_TRUE(efeplan::run_monte_carlo(spec.scenario, spec.agents, mc, res).ok());
  return res;
}

TEST(Runs, TrialAndSummaryJsonCarryTheResults) {
  const api::RunSpec spec = api::parse_run(run_request(), Limits{});
  const efeplan::MonteCarloResult res = simulate(spec);
  ASSERT_EQ(res.trials.size(), 2u);
  const efeplan::Trial& t = res.trials[1][0];
  const json j = api::trial_to_json(t);
  ASSERT_EQ(j["true_states"].size(), 4u);
  ASSERT_EQ(j["observations"].size(), 3u);
  ASSERT_EQ(j["controls"].size(), 3u);
  ASSERT_EQ(j["estimates"].size(), 4u);
  ASSERT_EQ(j["planned"].size(), 3u);
  ASSERT_EQ(j["solver_status"].size(), 3u);
  ASSERT_EQ(j["plan_ms"].size(), 3u);
  ASSERT_EQ(j["evaluations"].size(), 3u);
  EXPECT_EQ(j["completed_steps"].get<int>(), 3);
  EXPECT_TRUE(j["status"]["ok"].get<bool>());
  for (std::size_t k = 0; k < 4; ++k) {
    for (Eigen::Index i = 0; i < 4; ++i) {
      EXPECT_EQ(j["true_states"][k][static_cast<std::size_t>(i)].get<double>(),
                t.true_states[k](i));
      EXPECT_EQ(j["estimates"][k]["mean"][static_cast<std::size_t>(i)].get<double>(),
                t.estimates[k].mean(i));
    }
  }
  EXPECT_EQ(j["planned"][0].size(), 5u);     // horizon rows
  EXPECT_EQ(j["planned"][0][0].size(), 4u);  // of D_x
  EXPECT_EQ(j["controls"][2][1].get<double>(), t.controls[2](1));
  EXPECT_EQ(j["solver_status"][0].get<std::string>(),
            efeplan::solver_status_name(t.solver_status[0]));
  EXPECT_EQ(j["evaluations"][1].get<int>(), t.evaluations[1]);
  EXPECT_NO_THROW(api::dump(j));

  const efeplan::AgentSummary& s = res.summaries[1];
  const json sj = api::summary_to_json(s);
  EXPECT_EQ(sj["name"], "EFE2");
  EXPECT_EQ(sj["final_distance_mean"].get<double>(), s.final_distance_mean);
  EXPECT_EQ(sj["min_station_distance_mean"].get<double>(), s.min_station_distance_mean);
  EXPECT_EQ(sj["estimation_error_mean"].get<double>(), s.estimation_error_mean);
  EXPECT_EQ(sj["lost_fraction"].get<double>(), s.lost_fraction);
  EXPECT_EQ(sj["plan_ms_median"].get<double>(), s.plan_ms_median);
  EXPECT_EQ(sj["repetitions"].get<int>(), 2);
  EXPECT_EQ(sj["trajectory"]["true_mean"].size(), 4u);
  EXPECT_EQ(sj["trajectory"]["estimate_se"].size(), 4u);
  EXPECT_EQ(sj["trajectory"]["true_mean"][3][0].get<double>(), s.true_mean(3, 0));
  EXPECT_NO_THROW(api::dump(sj));
}

TEST(Runs, AStoredTrialReadsBackToTheSameSummaryBitForBit) {
  // The server summarises the trials it stored (their JSON text, parsed
  // back): that summary must be the one of the trials in memory, every
  // field, timing included (the same numbers, stored and read back).
  const api::RunSpec spec = api::parse_run(run_request(), Limits{});
  const efeplan::MonteCarloResult res = simulate(spec);
  for (std::size_t a = 0; a < res.trials.size(); ++a) {
    std::vector<efeplan::Trial> back;
    for (const efeplan::Trial& t : res.trials[a]) {
      const std::string text = api::dump(api::trial_to_json(t));
      back.push_back(api::trial_from_json(json::parse(text)));
      // Every field the JSON holds comes back as it was.
      EXPECT_EQ(api::dump(api::trial_to_json(back.back())), text);
      EXPECT_EQ(back.back().plan_errors, t.plan_errors);
    }
    const std::string& name = spec.agents[a].name;
    EXPECT_EQ(api::dump(api::summary_to_json(efeplan::summarize(spec.scenario, name, back))),
              api::dump(api::summary_to_json(res.summaries[a])));
  }
  // A step without a usable plan and a failed trial survive the trip.
  efeplan::Trial t = res.trials[0][0];
  t.plan_errors[1] = "the belief sits on a station";
  t.status = efeplan::Status::Error(efeplan::Code::kSingularSensor, "at the station");
  const efeplan::Trial u = api::trial_from_json(json::parse(api::dump(api::trial_to_json(t))));
  EXPECT_EQ(u.plan_errors, t.plan_errors);
  EXPECT_EQ(u.status.code, efeplan::Code::kSingularSensor);
  EXPECT_EQ(u.status.message, "at the station");
}

TEST(Runs, SameConfigAndSeedGiveTheSameNumbers) {
  const api::RunSpec a = api::parse_run(run_request(), Limits{});
  const api::RunSpec b = api::run_from_config(a.config, Limits{});
  const auto ra = simulate(a), rb = simulate(b);
  for (std::size_t k = 0; k < ra.trials.size(); ++k) {
    for (std::size_t r = 0; r < ra.trials[k].size(); ++r) {
      json ja = api::trial_to_json(ra.trials[k][r]), jb = api::trial_to_json(rb.trials[k][r]);
      ja.erase("plan_ms");
      jb.erase("plan_ms");
      EXPECT_EQ(api::dump(ja), api::dump(jb));
    }
  }
}

TEST(Runs, ResourceHelpers) {
  api::RunRecord rec;
  rec.id = "7";
  rec.name = "x";
  rec.status = "running";
  rec.created_at = "2024-01-01T00:00:00Z";
  rec.updated_at = "2024-01-01T00:00:00Z";
  rec.completed = 3;
  rec.total = 10;
  rec.config_hash = "abc";
  rec.config = json::parse(R"({"k": 1})");
  const json j = api::run_to_json(rec);
  EXPECT_EQ(j["progress"]["completed"], 3);
  EXPECT_EQ(j["progress"]["total"], 10);
  EXPECT_TRUE(j["summary"].is_null());
  EXPECT_TRUE(j["error"].is_null());
  EXPECT_EQ(j["config"]["k"], 1);
  const json list = api::run_list_to_json({rec}, 20, 0, 1);
  EXPECT_FALSE(list["runs"][0].contains("config"));
  EXPECT_EQ(list["total"], 1);
  const json t = api::trajectories_to_json(
      "7", {api::trajectory_entry("EFE1", 2, json::parse(R"({"controls": []})"))}, 1, 4, 6);
  EXPECT_EQ(t["next_offset"], 5);
  EXPECT_EQ(t["total"], 6);
  EXPECT_EQ(t["limit"], 1);
  EXPECT_EQ(t["offset"], 4);
  EXPECT_TRUE(api::trajectories_to_json("7", {api::trajectory_entry("EFE1", 5, json::object())},
                                        1, 5, 6)["next_offset"]
                  .is_null());
  EXPECT_EQ(t["trajectories"][0]["agent"], "EFE1");
  EXPECT_EQ(t["trajectories"][0]["rep"], 2);
  EXPECT_TRUE(t["trajectories"][0].contains("controls"));
}

}  // namespace

namespace {

TEST(RunWire, TrajectoriesTextIsTheJsonAnswerSplicedFromTheStoredText) {
  efeplan::api::RunSpec spec = api::parse_run(run_request(), Limits{});
  efeplan::MonteCarloOptions mc;
  mc.repetitions = spec.repetitions;
  mc.seed = spec.seed;
  efeplan::MonteCarloResult result;
  ASSERT_TRUE(efeplan::run_monte_carlo(spec.scenario, spec.agents, mc, result).ok());
  std::vector<json> entries;
  std::vector<api::StoredTrial> stored;
  for (std::size_t a = 0; a < result.trials.size(); ++a) {
    for (std::size_t r = 0; r < result.trials[a].size(); ++r) {
      const std::string text = api::dump(api::trial_to_json(result.trials[a][r]));
      entries.push_back(api::trajectory_entry(spec.agents[a].name, static_cast<int>(r),
                                              json::parse(text)));
      stored.push_back({spec.agents[a].name, static_cast<int>(r), text});
    }
  }
  stored.push_back({"EFE\"quoted", 9, "{}"});
  entries.push_back(api::trajectory_entry("EFE\"quoted", 9, json::object()));
  const long long total = static_cast<long long>(entries.size()) + 3;
  const std::string text = api::trajectories_text("run\"7", stored, 20, 2, total);
  const json parsed = json::parse(text);
  EXPECT_EQ(parsed, api::trajectories_to_json("run\"7", entries, 20, 2, total));
  EXPECT_EQ(parsed["next_offset"], 2 + static_cast<long long>(entries.size()));
  EXPECT_TRUE(json::parse(api::trajectories_text("x", {}, 20, 0, 0))["next_offset"].is_null());
}

}  // namespace
