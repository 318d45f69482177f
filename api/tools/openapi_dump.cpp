// efeplan-openapi-dump: writes the OpenAPI document (default limits) as JSON.
//
//   efeplan-openapi-dump [--samples] [-o FILE]
//
// With --samples it writes {"document": ..., "samples": [...]} where every
// sample is a real response of this build's api functions
// ({"method", "path", "status", "body"}): error bodies, and the run resources
// of a small kouw2024 Monte Carlo run. The validator test checks each sample
// against the schema the document gives for its path, method and status.
#include <cstdio>
#include <exception>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include "efeplan/api/agents.hpp"
#include "efeplan/api/api.hpp"
#include "efeplan/simulation.hpp"

namespace {

using efeplan::api::json;

json sample(const char* method, const char* path, int status, json body) {
  json s = json::object();
  s["method"] = method;
  s["path"] = path;
  s["status"] = std::to_string(status);
  s["body"] = std::move(body);
  return s;
}

json error_sample(const char* path, const std::string& body, const efeplan::api::Limits& limits) {
  try {
    efeplan::api::json j = efeplan::api::parse_body(body, limits);
    if (std::string(path) == "/v1/plan") efeplan::api::plan(j, limits);
    if (std::string(path) == "/v1/runs") efeplan::api::parse_run(j, limits);
  } catch (const efeplan::api::ApiError& e) {
    return sample("post", path, e.status(), e.to_json());
  }
  throw std::runtime_error("expected an error for " + body);
}

json samples(const efeplan::api::Limits& limits) {
  using namespace efeplan::api;
  json out = json::array();
  out.push_back(error_sample("/v1/plan", R"({"model": 1)", limits));
  out.push_back(error_sample("/v1/plan", "[1, 2]", limits));
  out.push_back(error_sample("/v1/plan", R"({"horizon": 1e400})", limits));
  out.push_back(error_sample("/v1/plan", R"({"model": {}})", limits));
  out.push_back(error_sample("/v1/runs", R"({"preset": "kouw2024", "repetitions": 3.5})", limits));

  // A small run of the paper's experiment: 2 repetitions of 3 steps.
  RunSpec spec =
      parse_run(parse_body(R"({"name": "sample", "preset": "kouw2024", "scenario": {"steps": 3},
                     "agents": ["EFE1", {"name": "EFE2"}], "repetitions": 2, "seed": 7})",
                           limits),
                limits);
  efeplan::MonteCarloOptions mc;
  mc.repetitions = spec.repetitions;
  mc.seed = spec.seed;
  mc.threads = 1;
  efeplan::MonteCarloResult result;
  const efeplan::Status st = efeplan::run_monte_carlo(spec.scenario, spec.agents, mc, result);
  if (!st.ok()) throw std::runtime_error("the sample run failed: " + st.message);

  RunRecord rec;
  rec.id = "1";
  rec.name = spec.name;
  rec.status = "done";
  rec.created_at = "2024-01-01T00:00:00Z";
  rec.updated_at = "2024-01-01T00:00:01Z";
  rec.total = static_cast<int>(spec.agents.size()) * spec.repetitions;
  rec.completed = rec.total;
  rec.config_hash = spec.config_hash;
  rec.config = spec.config;
  rec.summary = json::object();
  for (const auto& s : result.summaries) rec.summary[s.name] = summary_to_json(s);
  out.push_back(sample("get", "/v1/runs/{id}", 200, run_to_json(rec)));
  RunRecord queued = rec;
  queued.status = "queued";
  queued.completed = 0;
  queued.summary = nullptr;
  out.push_back(sample("get", "/v1/runs", 200, run_list_to_json({rec, queued}, 20, 0, 2)));
  std::vector<json> entries;
  for (std::size_t a = 0; a < result.trials.size(); ++a) {
    for (std::size_t r = 0; r < result.trials[a].size(); ++r) {
      entries.push_back(trajectory_entry(spec.agents[a].name, static_cast<int>(r),
                                         trial_to_json(result.trials[a][r])));
    }
  }
  out.push_back(
      sample("get", "/v1/runs/{id}/trajectories", 200, trajectories_to_json("1", entries, kTrajectoryPageDefault, 0,
                                                     static_cast<long long>(entries.size()))));
  out.push_back(sample("get", "/v1/version", 200, version_info()));

  // An agent of the paper's set-up: its creation, a full and a compact step,
  // a predict-only step, its history and an index conflict.
  const AgentSpec agent = parse_agent(parse_body(R"({"name": "sample",
      "model": {"dynamics": {"preset": "double_integrator_2d", "dt": 0.5, "sigma": [0.1, 0.1]},
                "sensor": {"type": "range_bearing", "station": [0, 0], "R": [[1e-6, 0], [0, 1e-6]]}},
      "belief": {"mean": [0, -1, 0, 0], "cov": [[0.5,0,0,0],[0,0.5,0,0],[0,0,0.5,0],[0,0,0,0.5]]},
      "goal": {"state": [0, 1, 0, 0], "cov": [[0.5, 0], [0, 0.5]]},
      "objective": {"agent": "EFE2", "wrap_angles": false}, "horizon": 5,
      "constraints": {"keep_out": [{"center": [0.5, 0], "radius": 0.2}]},
      "solver": {"strategy": "single", "time_limit_ms": 0}})", limits), limits);
  efeplan::AgentState state;
  efeplan::PlanResult first;
  if (!efeplan::agent_start(agent.core, agent.initial_belief, state, first).ok()) {
    throw std::runtime_error("the sample agent has no first plan");
  }
  json created = agent_created_json(agent, state, first);
  created["id"] = "1";
  created["name"] = agent.name;
  out.push_back(sample("post", "/v1/agents", 201, created));
  json history = json::array();
  history.push_back(agent_created_record(agent, state, first));
  for (const char* body : {R"({"index": 1, "observation": [0.9, -1.45], "response": "full",
                               "true_state": [0.1, -0.9, 0.2, 0.1]})",
                           R"({"index": 2, "response": {"filter": true}})",
                           R"({"index": 3, "observation": [0.8, -1.4], "control": [2, 0]})"}) {
    const AgentStepRequest in = parse_agent_step(parse_body(body, limits), agent);
    efeplan::AgentStepResult stepped;
    efeplan::AgentState next;
    if (!efeplan::agent_step(agent.core, state, in.input, stepped, next).ok()) {
      throw std::runtime_error("the sample agent step failed");
    }
    out.push_back(sample("post", "/v1/agents/{id}/steps", 200,
                         agent_step_json(agent, in, stepped, next)));
    history.push_back(agent_step_record(agent, in, stepped, next));
    state = next;
  }
  json page = {{"id", "1"}, {"index", state.index}, {"limit", 50}, {"offset", 0},
               {"total", history.size()}, {"max_steps", 10000}, {"next_offset", nullptr}};
  page["steps"] = history;
  out.push_back(sample("get", "/v1/agents/{id}/steps", 200, page));
  out.push_back(sample("post", "/v1/agents/{id}/steps", 409,
                       ApiError(409, "index_conflict", "index 5 does not follow; the agent's "
                                "index is 3, so the next step is index 4", "/index")
                           .to_json()));
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  bool with_samples = false;
  std::string out_path;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--samples") {
      with_samples = true;
    } else if (a == "-o" && i + 1 < argc) {
      out_path = argv[++i];
    } else {
      std::cerr << "usage: efeplan-openapi-dump [--samples] [-o FILE]\n";
      return 2;
    }
  }
  try {
    const efeplan::api::Limits limits;
    json doc = efeplan::api::openapi_document(limits);
    json out = doc;
    if (with_samples) {
      out = json::object();
      out["document"] = std::move(doc);
      out["samples"] = samples(limits);
    }
    const std::string text = efeplan::api::dump(out);
    if (out_path.empty()) {
      std::cout << text << '\n';
    } else {
      std::ofstream f(out_path, std::ios::binary);
      f << text << '\n';
      if (!f) {
        std::cerr << "efeplan-openapi-dump: cannot write " << out_path << '\n';
        return 1;
      }
    }
  } catch (const std::exception& e) {
    std::cerr << "efeplan-openapi-dump: " << e.what() << '\n';
    return 1;
  }
  return 0;
}
