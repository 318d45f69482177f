// Google Benchmark figures for one agent step in-process (api.md, "Agents"):
// the paper's set-up (kouw2024: double integrator, range-bearing station,
// EFE2, T = 5, controls in [-1, 1], LD_LBFGS), a robot moving under the
// answered controls with noise drawn here, and per iteration one step:
// predict + correct (ET2) and the warm-started plan; beside it the cold plan
// of the same belief (one solve from zeros, as the paper) and the default
// multi-start strategy, and the store's write of a step (SQLite, WAL,
// synchronous = NORMAL) on its own.
#include <benchmark/benchmark.h>

#include <unistd.h>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "agents/paper_agent.hpp"
#include "efeplan/agent.hpp"
#include "efeplan/api/agents.hpp"
#include "efeplan/api/api.hpp"
#include "efeplan/planner.hpp"
#include "efeplan/presets.hpp"
#include "efeplan/rng.hpp"
#include "efeplan/server/sqlite_store.hpp"

namespace {

using namespace efeplan;

AgentConfig paper_agent() {
  const Scenario sc = presets::kouw2024();
  AgentConfig c;
  c.model = sc.model;
  c.goal = sc.goal;
  c.objective = presets::kouw2024_agent("EFE2").objective;
  c.plan = sc.plan;
  c.plan.solver.time_limit_ms = 50;  // a step's budget
  c.filter = Approximation::kET2;
  return c;
}

// The robot: 30 steps from the paper's start, then again from the start.
struct Robot {
  explicit Robot(const AgentConfig& c) : config(c), rng(3) { reset(); }
  void reset() {
    const Scenario sc = presets::kouw2024();
    x = sc.initial_state;
    PlanResult first;
    if (!agent_start(config, sc.initial_belief, state, first).ok()) std::abort();
    k = 0;
  }
  // The true system moves under the last control and is measured.
  ObsVec observe() {
    StateVec e(4);
    for (int i = 0; i < 4; ++i) e(i) = 0.1 * rng.normal();
    x = config.model.dynamics.A * x + config.model.dynamics.B * state.control;
    x.segment(2, 2) += e.segment(2, 2) * 0.5;
    ObsVec y;
    if (!config.model.sensor.value(x, y).ok()) std::abort();
    for (int i = 0; i < 2; ++i) y(i) += 1e-3 * rng.normal();
    return y;
  }
  AgentConfig config;
  Rng rng;
  StateVec x;
  AgentState state;
  int k = 0;
};

void BM_AgentStep(benchmark::State& st) {
  Robot robot(paper_agent());
  long evaluations = 0, warm_only = 0, steps = 0;
  for (auto _ : st) {
    st.PauseTiming();
    if (robot.k == 30) robot.reset();
    AgentStepInput in;
    in.observation = robot.observe();
    st.ResumeTiming();
    AgentStepResult out;
    AgentState next;
    if (!agent_step(robot.config, robot.state, in, out, next).ok()) std::abort();
    benchmark::DoNotOptimize(next.control.data());
    st.PauseTiming();
    evaluations += out.plan.evaluations;
    warm_only += out.strategy == WarmStrategy::kWarm;
    ++steps;
    robot.state = next;
    ++robot.k;
    st.ResumeTiming();
  }
  st.counters["evaluations"] = static_cast<double>(evaluations) / static_cast<double>(steps);
  st.counters["warm_only"] = static_cast<double>(warm_only) / static_cast<double>(steps);
}
BENCHMARK(BM_AgentStep)->Unit(benchmark::kMicrosecond)->Repetitions(3)->ReportAggregatesOnly(true);

// A long closed loop (4,000 steps without a reset, the robot of
// bench/agents/load.cpp: it reaches its goal and hovers there, so its plans
// often run past the station, through the unwrapped bearing's jump at +-pi):
// per step the warm step's time and evaluations, and on the same belief two
// references: the single solve from the shifted plan without the warm
// step's cap (the warm step before the cap), and the default multi-start
// strategy (the best plan the planner finds). Counters: quantiles of the
// step's time and evaluations, steps per 1,000 whose EFE is above the
// multi-start's by more than 1 (a different, worse local plan), and the
// same for the uncapped solve.
void BM_AgentLongLoop(benchmark::State& st) {
  const AgentConfig c = paper_agent();
  const int steps = static_cast<int>(st.range(0));
  std::vector<double> ms, evals, uncapped_evals;
  long zeros = 0, worse = 0, uncapped_worse = 0;
  for (auto _ : st) {
    const Scenario sc = presets::kouw2024();
    Rng rng(5);
    AgentState state;
    PlanResult first;
    if (!agent_start(c, sc.initial_belief, state, first).ok()) std::abort();
    StateVec x = sc.initial_state;
    const double dt = 0.5, s = 0.1;
    for (int k = 0; k < steps; ++k) {
      for (int a = 0; a < 2; ++a) {
        x(a) += dt * x(a + 2) + 0.5 * dt * dt * state.control(a);
        x(a + 2) += dt * state.control(a) + s * std::sqrt(dt) * rng.normal();
      }
      ObsVec y;
      if (!c.model.sensor.value(x, y).ok()) std::abort();
      for (int i = 0; i < 2; ++i) y(i) += 1e-3 * rng.normal();
      AgentStepInput in;
      in.observation = y;
      AgentStepResult out;
      AgentState next;
      const auto t0 = std::chrono::steady_clock::now();
      if (!agent_step(c, state, in, out, next).ok()) std::abort();
      ms.push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      evals.push_back(out.plan.evaluations);
      zeros += out.strategy == WarmStrategy::kWarmZeros;
      PlanOptions single = c.plan;
      single.solver.time_limit_ms = 0;
      single.initial_controls = shift_plan(state.plan);
      PlanResult uncapped, best;
      if (!plan(c.model, next.belief, c.goal, c.objective, single, uncapped).ok()) std::abort();
      PlanOptions multi = single;
      multi.solver.strategy = Strategy::kAuto;
      if (!plan(c.model, next.belief, c.goal, c.objective, multi, best).ok()) std::abort();
      uncapped_evals.push_back(uncapped.evaluations);
      worse += out.plan.efe.total > best.efe.total + 1.0;
      uncapped_worse += uncapped.efe.total > best.efe.total + 1.0;
      state = next;
    }
  }
  const auto at = [](std::vector<double> v, double q) {
    std::sort(v.begin(), v.end());
    return v[std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())))];
  };
  const double per = 1000.0 / static_cast<double>(ms.size());
  st.counters["step_p50_ms"] = at(ms, 0.5);
  st.counters["step_p99_ms"] = at(ms, 0.99);
  st.counters["step_max_ms"] = at(ms, 1.0);
  st.counters["evals_p50"] = at(evals, 0.5);
  st.counters["evals_p99"] = at(evals, 0.99);
  st.counters["evals_max"] = at(evals, 1.0);
  st.counters["zeros_per_1000"] = static_cast<double>(zeros) * per;
  st.counters["worse_by_1_per_1000"] = static_cast<double>(worse) * per;
  st.counters["uncapped_evals_p99"] = at(uncapped_evals, 0.99);
  st.counters["uncapped_evals_max"] = at(uncapped_evals, 1.0);
  st.counters["uncapped_worse_by_1_per_1000"] = static_cast<double>(uncapped_worse) * per;
}
BENCHMARK(BM_AgentLongLoop)->Arg(4000)->Iterations(1)->Unit(benchmark::kMillisecond);

// One step of the paper's robot from its first belief, as the server has
// it: the spec, the request body, the step's result and next state.
struct PaperStep {
  api::AgentSpec spec;
  std::string body;
  AgentStepResult result;
  AgentState next;
};

PaperStep paper_step() {
  PaperStep p{
      api::parse_agent(api::json::parse(bench::kPaperAgentRequest), api::Limits{}), {}, {}, {}};
  Robot robot(p.spec.core);
  AgentStepInput in;
  in.observation = robot.observe();
  if (!agent_step(p.spec.core, robot.state, in, p.result, p.next).ok()) std::abort();
  p.body = R"({"index":1,"observation":[)" + std::to_string((*in.observation)(0)) + "," +
           std::to_string((*in.observation)(1)) + "]}";
  return p;
}

// The row the server stores for that step (server/src/agents.cpp).
server::AgentStepRecord paper_step_row() {
  const PaperStep p = paper_step();
  const api::json j = api::json::parse(p.body);
  const api::AgentStepRequest req = api::parse_agent_step(j, p.spec);
  server::AgentStepRecord row;
  row.request_hash = api::sha256_hex(api::dump(j));
  row.response = api::agent_stored(api::agent_step_json(p.spec, req, p.result, p.next));
  row.record = api::agent_stored(api::agent_step_record(p.spec, req, p.result, p.next));
  return row;
}

// The JSON of a step in the server (server/src/agents.cpp), on a step of
// the paper's robot: the request parsed and read, its canonical text
// hashed (retries), the answer built and written as text and, with the
// history record, encoded for the store (api::agent_stored): what a step
// costs besides the filter, the plan and the store.
void BM_StepJson(benchmark::State& st) {
  const PaperStep p = paper_step();
  std::size_t text_bytes = 0, stored_bytes = 0;
  for (auto _ : st) {
    const api::json j = api::json::parse(p.body);
    const api::AgentStepRequest req = api::parse_agent_step(j, p.spec);
    const std::string hash = api::sha256_hex(api::dump(j));
    const api::json answer = api::agent_step_json(p.spec, req, p.result, p.next);
    const std::string text = api::dump(answer);
    const std::string response = api::agent_stored(answer);
    const std::string record =
        api::agent_stored(api::agent_step_record(p.spec, req, p.result, p.next));
    text_bytes = text.size();
    stored_bytes = hash.size() + response.size() + record.size();
    benchmark::DoNotOptimize(hash.data());
  }
  st.counters["answer_bytes"] = static_cast<double>(text_bytes);
  st.counters["stored_bytes"] = static_cast<double>(stored_bytes);
}
BENCHMARK(BM_StepJson)->Unit(benchmark::kMicrosecond);

// The plan of the same beliefs without the warm start: kSingle from zeros
// (the paper) and the default multi-start strategy (kAuto).
void plan_cold(benchmark::State& st, Strategy strategy) {
  Robot robot(paper_agent());
  PlanOptions options = robot.config.plan;
  options.solver.strategy = strategy;
  for (auto _ : st) {
    st.PauseTiming();
    if (robot.k == 30) robot.reset();
    AgentStepInput in;
    in.observation = robot.observe();
    AgentStepResult out;
    AgentState next;
    if (!agent_step(robot.config, robot.state, in, out, next).ok()) std::abort();
    st.ResumeTiming();
    PlanResult pr;
    if (!plan(robot.config.model, next.belief, robot.config.goal, robot.config.objective, options,
              pr)
             .ok()) {
      std::abort();
    }
    benchmark::DoNotOptimize(pr.controls.data());
    st.PauseTiming();
    robot.state = next;
    ++robot.k;
    st.ResumeTiming();
  }
}
void BM_ColdPlanSingle(benchmark::State& st) { plan_cold(st, Strategy::kSingle); }
void BM_ColdPlanAuto(benchmark::State& st) { plan_cold(st, Strategy::kAuto); }
BENCHMARK(BM_ColdPlanSingle)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_ColdPlanAuto)->Unit(benchmark::kMicrosecond);

// The store's part of a step: one transaction with the step row (a paper
// step's hash, answer and record as the server stores them).
void BM_StoreAgentStep(benchmark::State& st) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("efeplan-bench-agents-" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  {
    server::SqliteStore store(dir / "bench.db");
    server::AgentRecord a;
    a.id = "a";
    a.name = "bench";
    a.config = "{}";
    const server::AgentStepRecord s0 = paper_step_row();
    if (!store.create_agent(a, s0, 0)) std::abort();
    int64_t index = 0;
    for (auto _ : st) {
      server::AgentStepRecord s = s0;
      s.index = index + 1;
      if (store.record_agent_step("a", index, s, 10000) != server::AgentWrite::kStored) {
        std::abort();
      }
      ++index;
    }
  }
  std::filesystem::remove_all(dir);
}
BENCHMARK(BM_StoreAgentStep)->Unit(benchmark::kMicrosecond);

// The store's write of a step when steps come as a robot sends them (here
// every 250 us, about the rest of a step's time in the server), 4,000 steps
// per iteration: the commits' p50 / p99 / p99.9 / max and how many took
// over 2 ms, by the checkpoint thread's mark (Arg; 0: no thread, SQLite's
// checkpoint inside the commit at 1,000 pages).
void BM_StoreAgentStepPaced(benchmark::State& st) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() /
                                    ("efeplan-bench-agents-paced-" + std::to_string(getpid()));
  std::vector<double> ms;
  for (auto _ : st) {
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    server::SqliteStore::Options options;
    options.checkpoint_pages = static_cast<int>(st.range(0));
    server::SqliteStore store(dir / "bench.db", options);
    server::AgentRecord a;
    a.id = "a";
    a.name = "bench";
    a.config = "{}";
    const server::AgentStepRecord s0 = paper_step_row();
    if (!store.create_agent(a, s0, 0)) std::abort();
    for (int64_t index = 0; index < 4000; ++index) {
      server::AgentStepRecord s = s0;
      s.index = index + 1;
      const auto t0 = std::chrono::steady_clock::now();
      if (store.record_agent_step("a", index, s, 0) != server::AgentWrite::kStored) {
        std::abort();
      }
      ms.push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      std::this_thread::sleep_for(std::chrono::microseconds(250));
    }
  }
  std::filesystem::remove_all(dir);
  std::vector<double> sorted = ms;
  std::sort(sorted.begin(), sorted.end());
  const auto at = [&](double q) {
    return sorted[std::min(sorted.size() - 1, static_cast<std::size_t>(q * sorted.size()))];
  };
  st.counters["p50_ms"] = at(0.5);
  st.counters["p99_ms"] = at(0.99);
  st.counters["p999_ms"] = at(0.999);
  st.counters["max_ms"] = sorted.back();
  st.counters["over_2ms_per_1000"] =
      1000.0 *
      static_cast<double>(std::count_if(ms.begin(), ms.end(), [](double v) { return v > 2.0; })) /
      static_cast<double>(ms.size());
}
BENCHMARK(BM_StoreAgentStepPaced)
    ->Arg(4000)
    ->Arg(1000)
    ->Arg(0)
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
