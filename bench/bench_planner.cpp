// Google Benchmark figures for the numerical core: one EFE evaluation with
// gradient (and how many heap allocations it makes), one planning step of
// the paper's experiment, the whole experiment, and the Figure 2 landscape;
// with their growth in horizon and state dimension.
#include <benchmark/benchmark.h>

#include <atomic>
#include <cstdlib>
#include <vector>

#include "efeplan/moments.hpp"
#include "efeplan/planner.hpp"
#include "efeplan/presets.hpp"

// Every heap allocation in the process goes through malloc (operator new,
// Eigen's aligned_malloc, std::vector); counting it around the measured calls
// shows that an EFE evaluation allocates nothing.
extern "C" void* __libc_malloc(size_t size);
static std::atomic<bool> g_counting{false};
static std::atomic<long> g_allocations{0};
extern "C" void* malloc(size_t size) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_malloc(size);
}

namespace {

using namespace efeplan;

// A chain of k integrators in the plane: state [p, v, a, ...] (D_x = 2k),
// the control drives the last derivative; k = 2 is the paper's double
// integrator.
Model chain_model(int k) {
  Model m = presets::kouw2024().model;
  if (k == 2) return m;
  const int dx = 2 * k;
  const double dt = 0.5;
  m.dynamics.A = StateMat::Identity(dx, dx);
  for (int i = 0; i + 2 < dx; ++i) m.dynamics.A(i, i + 2) = dt;
  m.dynamics.B = InputMat::Zero(dx, 2);
  m.dynamics.B(dx - 2, 0) = m.dynamics.B(dx - 1, 1) = dt;
  m.dynamics.Q = StateMat::Identity(dx, dx) * 1e-3;
  return m;
}

Gaussian belief_for(int dx) {
  Gaussian b;
  b.mean = StateVec::Zero(dx);
  b.mean(1) = -1.0;
  b.cov = StateMat::Identity(dx, dx) * 0.5;
  return b;
}

// The measured loop of the EFE benchmarks: evaluations with gradient at fixed
// controls, counting heap allocations into the allocs_per_eval counter.
void measure_evaluations(benchmark::State& state, EfeEvaluator& ev, int T) {
  std::vector<double> u(static_cast<size_t>(T * 2)), g(u.size());
  for (size_t i = 0; i < u.size(); ++i) u[i] = 0.3 * std::sin(1.0 + static_cast<double>(i));
  double total = 0;
  g_allocations = 0;
  g_counting = true;
  long evals = 0;
  for (auto _ : state) {
    const Status st = ev.evaluate(u.data(), g.data(), total);
    benchmark::DoNotOptimize(st);
    benchmark::DoNotOptimize(total);
    ++evals;
  }
  g_counting = false;
  state.counters["allocs_per_eval"] =
      static_cast<double>(g_allocations.load()) / static_cast<double>(evals);
}

const char* kAgents[] = {"EFE1", "EFE2", "EFER", "EFEU", "MPC"};

// args: agent index, horizon, D_x / 2
void BM_EfeGradient(benchmark::State& state) {
  const std::string name = kAgents[state.range(0)];
  const int T = static_cast<int>(state.range(1));
  const Model model = chain_model(static_cast<int>(state.range(2)));
  const Scenario sc = presets::kouw2024();
  Agent agent = presets::kouw2024_agent(name);
  if (name == "MPC") {
    agent.objective.cost_matrix = StateMat::Zero(model.state_dim(), model.state_dim());
    agent.objective.cost_matrix(0, 0) = agent.objective.cost_matrix(1, 1) = 1.0;
    agent.objective.goal_state = StateVec::Zero(model.state_dim());
    agent.objective.goal_state(1) = 1.0;
  }
  EfeEvaluator ev(model, belief_for(model.state_dim()), sc.goal, agent.objective, T);
  if (!ev.status().ok()) {
    state.SkipWithError(ev.status().message.c_str());
    return;
  }
  measure_evaluations(state, ev, T);
  state.SetLabel(name + " T=" + std::to_string(T) + " Dx=" + std::to_string(model.state_dim()));
}
BENCHMARK(BM_EfeGradient)
    ->ArgsProduct({{0, 1, 2, 3, 4}, {5}, {2}})
    ->ArgsProduct({{1}, {1, 10, 20, 50}, {2}})
    ->ArgsProduct({{1, 3}, {5}, {3, 4, 6}});

// Every registered approximation: one EFE evaluation with gradient on the
// paper's sensor, T = 5. args: approximation index (registry order), D_x / 2,
// GH order (GH only).
void BM_EfeGradientByApproximation(benchmark::State& state) {
  const auto& types = approximation_types();
  const auto idx = static_cast<size_t>(state.range(0));
  if (idx >= types.size()) {
    state.SkipWithError("no such approximation");
    return;
  }
  const Model model = chain_model(static_cast<int>(state.range(1)));
  const Scenario sc = presets::kouw2024();
  Objective o;
  (void)Approximation::find(types[idx]->name, o.approximation);
  o.ut.order = static_cast<int>(state.range(2));
  const int T = 5;
  EfeEvaluator ev(model, belief_for(model.state_dim()), sc.goal, o, T);
  if (!ev.status().ok()) {
    state.SkipWithError(ev.status().message.c_str());
    return;
  }
  measure_evaluations(state, ev, T);
  state.SetLabel(types[idx]->name +
                 (types[idx]->name == "GH" ? " p=" + std::to_string(o.ut.order) : "") +
                 " Dx=" + std::to_string(model.state_dim()));
}
// Registry order is file-name order: CKF, ET1, ET2, GH, UT.
BENCHMARK(BM_EfeGradientByApproximation)
    ->ArgsProduct({{0, 1, 2, 3, 4}, {2, 3, 6}, {5}})
    ->ArgsProduct({{3}, {2}, {3, 7, 11, 15}})
    ->Unit(benchmark::kMicrosecond);

// The Monte Carlo reference of POST /v1/moments at the paper's first belief.
// arg: samples.
void BM_ReferenceMoments(benchmark::State& state) {
  const Scenario sc = presets::kouw2024();
  for (auto _ : state) {
    ReferenceMoments ref;
    const Status st = reference_moments(sc.model.sensor, sc.model.R, sc.initial_belief,
                                        state.range(0), 1, ref);
    benchmark::DoNotOptimize(st);
    benchmark::DoNotOptimize(ref.mean);
  }
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_ReferenceMoments)->Arg(100000)->Arg(1000000)->Unit(benchmark::kMillisecond);


// One planning step of the paper's experiment: args agent, which belief
// (0: the first step; 1: mid-course, the belief after 10 steps of an EFE2
// trial), and the solver (0: the preset's single L-BFGS run from zeros, the
// paper's; 1: the default strategy).
void BM_PlanStep(benchmark::State& state) {
  const std::string name = kAgents[state.range(0)];
  Scenario sc = presets::kouw2024();
  const bool strategy_auto = state.range(2) == 1;
  if (strategy_auto) sc.plan.solver.strategy = Strategy::kAuto;
  const Agent agent = presets::kouw2024_agent(name);
  Gaussian belief = sc.initial_belief;
  if (state.range(1) == 1) {
    Scenario s10 = presets::kouw2024();
    s10.steps = 10;
    Trial tr;
    simulate_trial(s10, presets::kouw2024_agent("EFE2"), 7, tr);
    belief = tr.estimates.back();
  }
  double evals = 0;
  long n = 0;
  std::string status;
  for (auto _ : state) {
    PlanResult r;
    const Status st = plan(sc.model, belief, sc.goal, agent.objective, sc.plan, r);
    if (!st.ok()) {
      state.SkipWithError(st.message.c_str());
      return;
    }
    evals += r.evaluations;
    status = solver_status_name(r.solver_status);
    ++n;
  }
  state.counters["evaluations"] = evals / static_cast<double>(n);
  state.SetLabel(name + (state.range(1) == 1 ? " mid-course " : " first step ") +
                 (strategy_auto ? "auto " : "single ") + status);
}
BENCHMARK(BM_PlanStep)->ArgsProduct({{0, 1, 2, 3}, {0, 1}, {0, 1}})->Unit(benchmark::kMicrosecond);

// One planning step of the paper's set-up with a keep-out disk of radius 0.3
// at the station, P <= 0.05. args: agent (0 EFE1, 1 EFER, 2 EFE2), belief
// (0: the first step, S_0 = 0.5 I, where every plan violates the constraint
// at its first steps and the least-violating plan is the answer; 1:
// mid-course, the belief after 9 steps of an unconstrained EFE1 robot, at
// (-0.02, 1.03) and coming back towards the station at speed 1; its
// predicted position sd grows from 0.03 to 0.25 over the horizon), solver (0: the preset's single LD_LBFGS run
// inside the augmented Lagrangian, 1: the default strategy).
void BM_PlanStepKeepOut(benchmark::State& state) {
  static const char* kKeepOutAgents[] = {"EFE1", "EFER", "EFE2"};
  const std::string name = kKeepOutAgents[state.range(0)];
  Scenario sc = presets::kouw2024();
  const bool strategy_auto = state.range(2) == 1;
  if (strategy_auto) sc.plan.solver.strategy = Strategy::kAuto;
  const Agent agent = presets::kouw2024_agent(name);
  Gaussian belief = sc.initial_belief;
  if (state.range(1) == 1) {
    Scenario s9 = presets::kouw2024();
    s9.steps = 9;
    Trial tr;
    simulate_trial(s9, presets::kouw2024_agent("EFE1"), 7, tr);
    belief = tr.estimates.back();
  }
  PlanOptions options = sc.plan;
  options.keep_out.disks = {Disk{Vec2(0, 0), 0.3}};
  options.keep_out.max_probability = 0.05;
  double evals = 0, largest = 0, outer = 0;
  long n = 0;
  std::string status;
  for (auto _ : state) {
    PlanResult r;
    const Status st = plan(sc.model, belief, sc.goal, agent.objective, options, r);
    if (!st.ok()) {
      state.SkipWithError(st.message.c_str());
      return;
    }
    evals += r.evaluations;
    outer += r.outer_iterations;
    largest = r.keep_out.largest_bound;
    status = solver_status_name(r.solver_status);
    ++n;
  }
  state.counters["evaluations"] = evals / static_cast<double>(n);
  state.counters["outer"] = outer / static_cast<double>(n);
  state.counters["largest_bound"] = largest;
  state.SetLabel(name + (state.range(1) == 1 ? " mid-course " : " first step ") +
                 (strategy_auto ? "auto " : "single ") + status);
}
BENCHMARK(BM_PlanStepKeepOut)->ArgsProduct({{0, 1, 2}, {0, 1}, {0, 1}})->Unit(benchmark::kMicrosecond);

// The exact disk probability by quadrature (reported per step with the
// plan) and the bound with its gradient (every constraint evaluation).
void BM_DiskProbability(benchmark::State& state) {
  const Disk d{Vec2(0, 0), 0.3};
  Mat2 S;
  S << 0.02, 0.005, 0.005, 0.03;
  const Vec2 m(0.4, -0.35);
  for (auto _ : state) {
    if (state.range(0) == 0) {
      benchmark::DoNotOptimize(disk_probability(m, S, d));
    } else {
      benchmark::DoNotOptimize(disk_bound(m, S, d));
    }
  }
  state.SetLabel(state.range(0) == 0 ? "exact (quadrature)" : "bound + gradient");
}
BENCHMARK(BM_DiskProbability)->Arg(0)->Arg(1);

// The paper's experiment: repetitions x (EFE1, EFE2, EFER) x 30 steps on
// every core. args: repetitions, and the solver (0: the preset's, 1: the
// default strategy).
void BM_Experiment(benchmark::State& state) {
  Scenario sc = presets::kouw2024();
  if (state.range(1) == 1) sc.plan.solver.strategy = Strategy::kAuto;
  const auto agents = presets::kouw2024_agents();
  MonteCarloOptions opt;
  opt.repetitions = static_cast<int>(state.range(0));
  opt.seed = 1;
  for (auto _ : state) {
    MonteCarloResult r;
    const Status st = run_monte_carlo(sc, agents, opt, r);
    if (!st.ok()) {
      state.SkipWithError(st.message.c_str());
      return;
    }
    benchmark::DoNotOptimize(r.summaries);
  }
  state.counters["planning_steps"] = static_cast<double>(opt.repetitions * 3 * sc.steps);
}
BENCHMARK(BM_Experiment)
    ->ArgsProduct({{10, 100}, {0, 1}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(1);

// Figure 2: 100 x 100 grid x 4 objectives (arg: points per axis).
void BM_Landscape(benchmark::State& state) {
  presets::Figure2 f = presets::figure2();
  f.x.n = f.y.n = static_cast<int>(state.range(0));
  for (auto _ : state) {
    Landscape out;
    const Status st = compute_landscape(f.model, f.goal, f.cov, f.base_state, f.x, f.y,
                                        f.objectives, out);
    if (!st.ok()) {
      state.SkipWithError(st.message.c_str());
      return;
    }
    benchmark::DoNotOptimize(out.layers);
  }
}
BENCHMARK(BM_Landscape)->Arg(50)->Arg(100)->Arg(200)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
