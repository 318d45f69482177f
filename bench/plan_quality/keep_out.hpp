// Seeded random keep-out planning problems and a reference for them, for the
// planning-quality benchmark (efeplan-plan-quality --keep-out) and its short
// version in the test suite (tests/planner/keep_out_test.cpp).
//
// A problem is one of problems.hpp's with a disk where its unconstrained
// default plan goes: centred near the predicted position of a random planned
// step (up to half a radius off the path), radius 0.1 to 0.5, and
// max_probability 0.01, 0.05 or 0.2. Some of them cannot be satisfied (a
// disk over a wide belief's first steps); those are counted apart.
//
// The reference does not use the keep-out planner: it calls NLopt directly,
// SLSQP and AUGLAG (with L-BFGS inside) on the EFE under the constraints
// g_i(u) <= 0 of KeepOutEvaluator, from 36 starts (zeros, the unconstrained
// default plan, a 5 x 5 grid of constant controls and pseudo-random points
// of the box), each with a large budget and no time limit, and keeps the
// lowest EFE among the end points whose every bound is at most
// max_probability. It is an upper bound on the best feasible plan.
#pragma once

#include <nlopt.hpp>

#include <algorithm>
#include <limits>
#include <vector>

#include "efeplan/keep_out.hpp"
#include "problems.hpp"

namespace efeplan::quality {

struct KeepOutProblem {
  Problem base;
  KeepOut keep_out;
  std::string label;
};

inline KeepOutProblem make_keep_out_problem(uint64_t seed, int index) {
  KeepOutProblem kp;
  kp.base = make_problem(seed, index);
  const Problem& p = kp.base;
  Rng rng(seed * 7777777ULL + static_cast<uint64_t>(index) * 104729ULL + 3ULL);
  const Outcome free = solve(p, SolverOptions{});
  const double radius = rng.log_uniform(0.1, 0.5);
  Vec2 centre(0, 0);
  int step = 0;
  if (free.ok && !free.plan.efe.steps.empty()) {
    step = rng.pick(static_cast<int>(free.plan.efe.steps.size()));
    const StateVec& m = free.plan.efe.steps[static_cast<size_t>(step)].state.mean;
    const double a = rng.uniform(-M_PI, M_PI), off = rng.uniform(0.0, 0.5) * radius;
    centre = Vec2(m(0) + off * std::cos(a), m(1) + off * std::sin(a));
  }
  const double ps[3] = {0.01, 0.05, 0.2};
  kp.keep_out.disks = {Disk{centre, radius}};
  kp.keep_out.max_probability = ps[rng.pick(3)];
  char buf[96];
  std::snprintf(buf, sizeof buf, " disk r=%.2f on step %d p=%.2f", radius, step + 1,
                kp.keep_out.max_probability);
  kp.label = p.label + buf;
  return kp;
}

inline Outcome solve_keep_out(const KeepOutProblem& kp, const SolverOptions& solver) {
  return solve(kp.base, solver, std::nullopt, kp.keep_out);
}

namespace detail {

struct RefContext {
  EfeEvaluator* ev;
  KeepOutEvaluator* kev;
  std::vector<double> g;
};

inline double ref_objective(unsigned /*n*/, const double* x, double* grad, void* data) {
  auto* c = static_cast<RefContext*>(data);
  double f = 0;
  if (!c->ev->evaluate(x, grad, f).ok() || !std::isfinite(f)) return 1e10;
  return f;
}

inline void ref_constraints(unsigned m, double* result, unsigned n, const double* x, double* grad,
                            void* data) {
  auto* c = static_cast<RefContext*>(data);
  c->g.resize(m);
  if (!c->kev->evaluate(x, c->g.data()).ok()) {
    std::fill(result, result + m, 1.0);
    if (grad != nullptr) std::fill(grad, grad + static_cast<size_t>(m) * n, 0.0);
    return;
  }
  std::copy(c->g.begin(), c->g.end(), result);
  if (grad != nullptr) c->kev->jacobian(grad);
}

}  // namespace detail

// The reference of a keep-out problem; ok is false when no start ends at a
// plan that satisfies the constraints.
inline Outcome keep_out_reference(const KeepOutProblem& kp) {
  const Problem& p = kp.base;
  const int T = p.horizon, du = p.model.control_dim();
  const auto n = static_cast<unsigned>(T * du);
  EfeEvaluator ev(p.model, p.belief, p.goal, p.objective, T);
  KeepOutEvaluator kev(p.model.dynamics, p.belief, kp.keep_out, T);
  Outcome best;
  if (!ev.status().ok() || !kev.status().ok()) return best;
  const auto m = static_cast<unsigned>(kev.num_constraints());
  std::vector<double> lo(n), hi(n);
  for (unsigned i = 0; i < n; ++i) {
    lo[i] = p.bounds.lower(static_cast<int>(i) % du);
    hi[i] = p.bounds.upper(static_cast<int>(i) % du);
  }
  std::vector<std::vector<double>> starts;
  starts.emplace_back(n, 0.0);
  const Outcome free = solve(p, SolverOptions{});
  if (free.ok) {
    std::vector<double> u(n);
    for (int t = 0; t < T; ++t) {
      for (int j = 0; j < du; ++j) u[static_cast<size_t>(t * du + j)] = free.plan.controls(t, j);
    }
    starts.push_back(u);
  }
  for (int a = 0; a < 5; ++a) {
    for (int b = 0; b < 5; ++b) {
      std::vector<double> u(n);
      for (int t = 0; t < T; ++t) {
        u[static_cast<size_t>(t * du)] = -1.0 + 0.5 * a;
        u[static_cast<size_t>(t * du + 1)] = -1.0 + 0.5 * b;
      }
      starts.push_back(u);
    }
  }
  Rng rng(0xC0FFEEULL + n);
  while (starts.size() < 36) {
    std::vector<double> u(n);
    for (unsigned i = 0; i < n; ++i) u[i] = rng.uniform(lo[i], hi[i]);
    starts.push_back(u);
  }
  detail::RefContext ctx{&ev, &kev, {}};
  double best_f = std::numeric_limits<double>::infinity();
  std::vector<double> best_x;
  std::vector<double> g(m);
  for (const auto& s : starts) {
    for (int method = 0; method < 2; ++method) {
      std::vector<double> x = s;
      try {
        nlopt::opt opt(method == 0 ? nlopt::LD_SLSQP : nlopt::AUGLAG, n);
        if (method == 1) {
          nlopt::opt local(nlopt::LD_LBFGS, n);
          local.set_ftol_rel(1e-14);
          local.set_maxeval(3000);
          opt.set_local_optimizer(local);
        }
        opt.set_lower_bounds(lo);
        opt.set_upper_bounds(hi);
        opt.set_min_objective(detail::ref_objective, &ctx);
        opt.add_inequality_mconstraint(detail::ref_constraints, &ctx, std::vector<double>(m, 0.0));
        opt.set_ftol_rel(1e-14);
        opt.set_xtol_rel(1e-13);
        opt.set_maxeval(method == 0 ? 3000 : 20000);
        double f = 0;
        opt.optimize(x, f);
      } catch (const std::exception&) {
        // roundoff or a failed line search: the point reached is still tested
      }
      double f = 0;
      if (!ev.evaluate(x.data(), nullptr, f).ok() || !kev.evaluate(x.data(), g.data()).ok()) continue;
      if (*std::max_element(g.begin(), g.end()) > 0) continue;
      if (f < best_f) {
        best_f = f;
        best_x = x;
      }
    }
  }
  if (best_x.empty()) return best;
  best.ok = true;
  best.efe = best_f;
  return best;
}

}  // namespace efeplan::quality
