// Seeded random planning problems for the planning-quality benchmark
// (bench/plan_quality/main.cpp) and its short version in the test suite
// (tests/planner/plan_quality_test.cpp), and the reference each default plan
// is measured against.
//
// The problems cover what users send: every approximation (ET1, ET2, UT),
// with and without ambiguity, plain and wrapped bearings, starts far from
// and near the station, narrow and wide goal priors, precise and noisy
// sensors, horizons 3 to 8, and mirror-symmetric set-ups (start, station and
// goal on one line through the station, no velocity across it), whose
// symmetry line holds a stationary point that is not a minimum.
//
// The reference is a dense multi-start of the same local solvers with a
// large budget: 48 starts (the default's own, corners-free pseudo-random
// points of the box from a different seed, and constant-control sequences),
// each polished, with saddle escapes, no time limit. It is an upper bound on
// the best plan, as good as any plan the default can reach when the default
// finds a better one (then the gap is negative and counted as a match).
#pragma once

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "efeplan/efe.hpp"
#include "efeplan/model.hpp"
#include "efeplan/planner.hpp"

namespace efeplan::quality {

struct Problem {
  std::string label;
  Model model;
  Gaussian belief;
  Goal goal;
  Objective objective;
  int horizon = 5;
  ControlBounds bounds;
  bool symmetric = false;
};

// SplitMix64: a tiny deterministic generator, so the problems are the same
// on every machine and standard library.
class Rng {
 public:
  explicit Rng(uint64_t seed) : s_(seed) {}
  uint64_t next() {
    uint64_t z = (s_ += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30U)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27U)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31U);
  }
  double uniform() { return static_cast<double>(next() >> 11U) * 0x1.0p-53; }
  double uniform(double a, double b) { return a + (b - a) * uniform(); }
  int pick(int n) { return static_cast<int>(next() % static_cast<uint64_t>(n)); }
  double log_uniform(double a, double b) {
    return std::exp(uniform(std::log(a), std::log(b)));
  }

 private:
  uint64_t s_;
};

inline Problem make_problem(uint64_t seed, int index) {
  Rng rng(seed * 1000003ULL + static_cast<uint64_t>(index) * 7919ULL + 17ULL);
  Problem p;
  p.model.dynamics = double_integrator_2d(0.5, 0.1, 0.1);
  const Vec2 station(0.0, 0.0);
  p.model.sensor = Sensor::range_bearing(station);
  const double rho2 = rng.log_uniform(1e-6, 1e-2);
  p.model.R = ObsMat::Identity(2, 2) * rho2;

  const int kind = rng.pick(10);  // 0-1 mirror-symmetric, 2-3 near the station, else general
  p.symmetric = kind < 2;
  const bool near = kind == 2 || kind == 3;
  StateVec m = StateVec::Zero(4);
  StateVec goal_state = StateVec::Zero(4);
  if (p.symmetric) {
    // Start, station and goal on the x2 axis (or the x1 axis), on either
    // side of the station or on one side; velocity along the axis only.
    const bool axis_x2 = rng.pick(2) == 0;
    const int along = axis_x2 ? 1 : 0;
    m(along) = rng.uniform(-1.6, -0.4);
    goal_state(along) = rng.uniform(0.3, 1.6) * (rng.pick(4) == 0 ? -1.0 : 1.0);
    if (std::abs(goal_state(along) - m(along)) < 0.2) goal_state(along) = 1.0;
    m(2 + along) = rng.uniform(-0.2, 0.3);
  } else {
    const double r = near ? rng.uniform(0.08, 0.35) : rng.uniform(0.4, 2.0);
    const double a = rng.uniform(-M_PI, M_PI);
    m(0) = r * std::cos(a);
    m(1) = r * std::sin(a);
    if (near) {
      // Moving towards the station.
      const double s = rng.uniform(0.05, 0.3);
      m(2) = -s * std::cos(a);
      m(3) = -s * std::sin(a);
    } else {
      m(2) = rng.uniform(-0.3, 0.3);
      m(3) = rng.uniform(-0.3, 0.3);
    }
    const double rg = rng.uniform(0.5, 2.0), ag = rng.uniform(-M_PI, M_PI);
    goal_state(0) = rg * std::cos(ag);
    goal_state(1) = rg * std::sin(ag);
  }
  p.belief.mean = m;
  p.belief.cov = StateMat::Identity(4, 4) * rng.log_uniform(0.01, 0.6);
  ObsVec g;
  (void)p.model.sensor.value(goal_state, g);
  p.goal.mean = g;
  p.goal.cov = ObsMat::Identity(2, 2) * rng.log_uniform(0.05, 1.0);

  const Approximation approx[3] = {Approximation::kET1, Approximation::kET2, Approximation::kUT};
  p.objective.kind = Objective::Kind::kEfe;
  p.objective.approximation = approx[rng.pick(3)];
  p.objective.ambiguity = rng.pick(3) != 0;
  p.objective.wrap_angles = rng.pick(2) == 0;
  p.objective.control_precision = rng.pick(2) == 0 ? 1e-8 : rng.log_uniform(1e-3, 1.0);
  const int horizons[4] = {3, 5, 5, 8};
  p.horizon = horizons[rng.pick(4)];
  p.bounds = ControlBounds::symmetric(2, 1.0);
  p.label = std::string(approximation_name(p.objective.approximation)) +
            (p.objective.ambiguity ? "+amb" : "") + (p.objective.wrap_angles ? " wrap" : " plain") +
            (p.symmetric ? " mirror" : near ? " near" : "") + " T=" + std::to_string(p.horizon);
  return p;
}

struct Outcome {
  bool ok = false;
  double efe = 0;
  PlanResult plan;
  double ms = 0;
};

inline Outcome solve(const Problem& p, const SolverOptions& solver,
                     const std::optional<Eigen::MatrixXd>& start = std::nullopt,
                     const KeepOut& keep_out = KeepOut{}) {
  PlanOptions o;
  o.horizon = p.horizon;
  o.bounds = p.bounds;
  o.solver = solver;
  o.initial_controls = start;
  o.keep_out = keep_out;
  Outcome out;
  const auto t0 = std::chrono::steady_clock::now();
  const Status st = plan(p.model, p.belief, p.goal, p.objective, o, out.plan);
  out.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  out.ok = st.ok();
  out.efe = out.ok ? out.plan.efe.total : 0.0;
  return out;
}

// The reference: the best of many polished local solves, no time limit.
inline Outcome reference(const Problem& p) {
  SolverOptions s;
  s.strategy = Strategy::kAuto;
  s.starts = 24;
  s.max_evaluations = 100000;
  s.time_limit_ms = 0;
  s.max_escapes = 8;
  Outcome best = solve(p, s);
  // Constant-control sequences over a 5 x 5 grid of the box, and each
  // algorithm from zeros, as further starts.
  const int du = p.model.control_dim();
  for (int a = 0; a < 5; ++a) {
    for (int b = 0; b < 5; ++b) {
      Eigen::MatrixXd u0(p.horizon, du);
      for (int t = 0; t < p.horizon; ++t) {
        u0(t, 0) = -1.0 + 0.5 * a;
        u0(t, 1) = -1.0 + 0.5 * b;
      }
      SolverOptions one = s;
      one.starts = 0;
      const Outcome o = solve(p, one, u0);
      if (o.ok && (!best.ok || o.efe < best.efe)) best = o;
    }
  }
  for (Algorithm alg : {Algorithm::kSLSQP, Algorithm::kMMA, Algorithm::kTNewton}) {
    SolverOptions one = s;
    one.algorithm = alg;
    one.starts = 8;
    const Outcome o = solve(p, one);
    if (o.ok && (!best.ok || o.efe < best.efe)) best = o;
  }
  return best;
}

// Relative gap of a plan's EFE above the reference's: (f - f_ref) / max(1, |f_ref|).
inline double relative_gap(double f, double f_ref) {
  return (f - f_ref) / std::max(1.0, std::abs(f_ref));
}

}  // namespace efeplan::quality
