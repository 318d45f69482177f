#include "efeplan/simulation.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <string>
#include <thread>

#include "efeplan/filter.hpp"
#include "efeplan/linalg.hpp"
#include "efeplan/rng.hpp"

namespace efeplan {

Status Scenario::validate() const {
  Status st = model.validate();
  if (!st.ok()) return st;
  const Model& tm = truth();
  if (true_model) {
    st = tm.validate();
    if (!st.ok()) return Status::Error(st.code, "true model: " + st.message);
    if (tm.state_dim() != model.state_dim() || tm.control_dim() != model.control_dim() ||
        tm.obs_dim() != model.obs_dim()) {
      return Status::Error(Code::kInvalidArgument,
                           "the true model's dimensions differ from the agent's");
    }
  }
  const int dx = model.state_dim();
  if (initial_state.size() != dx || !initial_state.allFinite()) {
    return Status::Error(Code::kInvalidArgument, "initial_state must be finite, of length " +
                                                     std::to_string(dx));
  }
  if (initial_belief.mean.size() != dx || initial_belief.cov.rows() != dx ||
      !initial_belief.mean.allFinite() || !is_spd(initial_belief.cov)) {
    return Status::Error(Code::kNotPositiveDefinite,
                         "initial_belief must match the state and have an SPD covariance");
  }
  if (steps < 1) return Status::Error(Code::kInvalidArgument, "steps must be at least 1");
  if (plan.horizon < 1) return Status::Error(Code::kInvalidArgument, "horizon must be at least 1");
  st = plan.bounds.validate(model.control_dim());
  if (!st.ok()) return st;
  st = plan.solver.validate();
  if (!st.ok()) return st;
  if (!goal_position.allFinite()) {
    return Status::Error(Code::kInvalidArgument, "goal_position must be finite");
  }
  if (!(lost_threshold > 0.0) || !std::isfinite(lost_threshold)) {
    return Status::Error(Code::kInvalidArgument, "lost_threshold must be positive");
  }
  return Status::Ok();
}

namespace {

// A factor L with L L^T = M for a symmetric PSD M (eigen-decomposition, so a
// singular Q is fine).
StateMat psd_factor(const StateMat& M) {
  Eigen::SelfAdjointEigenSolver<StateMat> es(M);
  const StateVec ev = es.eigenvalues().cwiseMax(0.0).cwiseSqrt();
  return es.eigenvectors() * ev.asDiagonal();
}

}  // namespace

Status simulate_trial(const Scenario& scenario, const Agent& agent, uint64_t seed, Trial& out,
                      const std::atomic<bool>* cancel) {
  out = Trial{};
  Status st = scenario.validate();
  if (!st.ok()) return out.status = st;
  const Model& truth = scenario.truth();
  const int dx = truth.state_dim(), dy = truth.obs_dim();
  Rng rng(seed);
  const StateMat Lq = psd_factor(truth.dynamics.Q);
  Eigen::LLT<ObsMat> lr(truth.R);
  const ObsMat Lr = lr.matrixL();

  const auto n = static_cast<size_t>(scenario.steps);
  out.true_states.reserve(n + 1);
  out.estimates.reserve(n + 1);
  out.observations.reserve(n);
  out.controls.reserve(n);
  out.planned.reserve(n);
  out.solver_status.reserve(n);
  out.plan_errors.reserve(n);
  out.plan_ms.reserve(n);
  out.evaluations.reserve(n);

  StateVec x = scenario.initial_state;
  Gaussian belief = scenario.initial_belief;
  out.true_states.push_back(x);
  out.estimates.push_back(belief);
  PlanOptions popt = scenario.plan;
  Eigen::MatrixXd previous;
  StateVec e(dx);
  ObsVec v(dy);
  for (int k = 0; k < scenario.steps; ++k) {
    if (cancel != nullptr && cancel->load(std::memory_order_relaxed)) {
      return out.status = Status::Error(Code::kCancelled, "cancelled");
    }
    if (scenario.warm_start == WarmStart::kShift && previous.size() > 0) {
      popt.initial_controls = shift_plan(previous);
    }
    PlanResult pr;
    const auto t0 = std::chrono::steady_clock::now();
    st = plan(scenario.model, belief, scenario.goal, agent.objective, popt, pr, cancel);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    if (st.code == Code::kCancelled) return out.status = st;
    ControlVec u = ControlVec::Zero(truth.control_dim());
    Eigen::MatrixXd planned(popt.horizon, dx);
    if (st.ok()) {
      u = pr.controls.row(0).transpose();
      previous = pr.controls;
      for (int t = 0; t < popt.horizon; ++t) {
        planned.row(t) = pr.efe.steps[static_cast<size_t>(t)].state.mean.transpose();
      }
      out.solver_status.push_back(pr.solver_status);
      out.plan_errors.emplace_back();
    } else {
      // No usable plan (e.g. the belief sits on a station): the robot applies
      // zero control this step and the failure is recorded.
      previous.resize(0, 0);
      StateVec m = belief.mean;
      for (int t = 0; t < popt.horizon; ++t) {
        m = scenario.model.dynamics.A * m;  // the agent's own prediction
        planned.row(t) = m.transpose();
      }
      out.solver_status.push_back(pr.solver_status == SolverStatus::kConverged
                                      ? SolverStatus::kFailure
                                      : pr.solver_status);
      out.plan_errors.push_back(st.message);
    }
    out.plan_ms.push_back(ms);
    out.evaluations.push_back(pr.evaluations);
    out.planned.push_back(std::move(planned));

    // The true system moves and is measured; noise is always drawn D_x + D_y
    // numbers a step so repetitions share noise across agents.
    for (int i = 0; i < dx; ++i) e(i) = rng.normal();
    for (int i = 0; i < dy; ++i) v(i) = rng.normal();
    x = truth.dynamics.A * x + truth.dynamics.B * u + Lq * e;
    ObsVec y;
    st = truth.sensor.value(x, y);
    if (!st.ok()) return out.status = Status::Error(st.code, "true system: " + st.message);
    y += Lr * v;
    for (int i = 0; i < dy; ++i) {
      if (truth.sensor.is_angle(i)) y(i) = wrap_angle(y(i));
    }
    FilterStep fs;
    st = filter_step(scenario.model, belief, u, y, agent.filter, agent.filter_ut, fs);
    out.controls.push_back(u);
    out.observations.push_back(y);
    out.true_states.push_back(x);
    if (!st.ok()) {
      out.estimates.push_back(belief);
      out.completed_steps = k + 1;
      return out.status = Status::Error(st.code, "filter failed at step " + std::to_string(k + 1) +
                                                     ": " + st.message);
    }
    belief = fs.correction.posterior;
    out.estimates.push_back(belief);
    out.completed_steps = k + 1;
  }
  return out.status = Status::Ok();
}

namespace {

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<size_t>(std::floor(pos));
  const auto hi = std::min(lo + 1, v.size() - 1);
  const double w = pos - static_cast<double>(lo);
  return v[lo] * (1.0 - w) + v[hi] * w;
}

void mean_se(const std::vector<double>& v, double& mean, double& se) {
  mean = se = 0.0;
  if (v.empty()) return;
  for (double x : v) mean += x;
  mean /= static_cast<double>(v.size());
  if (v.size() < 2) return;
  double ss = 0.0;
  for (double x : v) ss += (x - mean) * (x - mean);
  se = std::sqrt(ss / static_cast<double>(v.size() - 1) / static_cast<double>(v.size()));
}

}  // namespace

AgentSummary summarize(const Scenario& scenario, const std::string& name,
                       const std::vector<Trial>& trials) {
  AgentSummary s;
  s.name = name;
  s.repetitions = static_cast<int>(trials.size());
  const Sensor& sensor = scenario.truth().sensor;
  s.has_stations = sensor.num_stations() > 0;
  std::vector<double> finals, mins, errs, plan_ms;
  double evals = 0;
  int lost = 0, nplans = 0;
  const int rows = scenario.steps + 1;
  // Positions are the sensor's position components (2-D or 3-D).
  const int pd = static_cast<int>(sensor.position_indices().size());
  Eigen::MatrixXd sum_t = Eigen::MatrixXd::Zero(rows, pd), sq_t = sum_t, sum_e = sum_t, sq_e = sum_t;
  int complete = 0;
  const KeepOut& ko = scenario.plan.keep_out;
  s.has_keep_out = !ko.empty();
  int collisions = 0;
  for (const Trial& tr : trials) {
    if (s.has_keep_out) {
      // Did the true position ever enter a disk (every stored state)?
      bool hit = false;
      for (const StateVec& x : tr.true_states) {
        const Vec2 p(x(ko.position[0]), x(ko.position[1]));
        for (const Disk& d : ko.disks) hit = hit || (p - d.center).norm() <= d.radius;
        if (hit) break;
      }
      if (hit) ++collisions;
    }
    for (size_t k = 0; k < tr.plan_ms.size(); ++k) {
      plan_ms.push_back(tr.plan_ms[k]);
      evals += tr.evaluations[k];
      ++nplans;
      if (!tr.plan_errors[k].empty()) ++s.unusable_plans;
      ++s.solver_status_counts[static_cast<size_t>(tr.solver_status[k])];
    }
    const bool ok = tr.status.ok() && static_cast<int>(tr.true_states.size()) == rows;
    if (!ok) {
      ++s.failed_trials;
      ++lost;
      continue;
    }
    ++complete;
    double mind = std::numeric_limits<double>::infinity();
    double err_sum = 0.0;
    bool is_lost = false;
    for (int k = 0; k < rows; ++k) {
      const PointVec p = sensor.position_of(tr.true_states[static_cast<size_t>(k)]);
      const PointVec q = sensor.position_of(tr.estimates[static_cast<size_t>(k)].mean);
      if (s.has_stations) mind = std::min(mind, sensor.nearest_station_distance(p));
      if (k > 0) {
        const double err = (p - q).norm();
        err_sum += err;
        if (err > scenario.lost_threshold) is_lost = true;
      }
      sum_t.row(k) += p.transpose();
      sq_t.row(k) += p.cwiseAbs2().transpose();
      sum_e.row(k) += q.transpose();
      sq_e.row(k) += q.cwiseAbs2().transpose();
    }
    if (is_lost) ++lost;
    const PointVec pf = sensor.position_of(tr.true_states.back());
    const Eigen::Index gd = std::min(pf.size(), scenario.goal_position.size());
    finals.push_back((pf.head(gd) - scenario.goal_position.head(gd)).norm());
    mins.push_back(s.has_stations ? mind : 0.0);
    errs.push_back(err_sum / scenario.steps);
  }
  mean_se(finals, s.final_distance_mean, s.final_distance_se);
  mean_se(mins, s.min_station_distance_mean, s.min_station_distance_se);
  mean_se(errs, s.estimation_error_mean, s.estimation_error_se);
  s.lost_fraction = trials.empty() ? 0.0 : static_cast<double>(lost) / static_cast<double>(trials.size());
  s.collision_fraction =
      trials.empty() ? 0.0 : static_cast<double>(collisions) / static_cast<double>(trials.size());
  s.plan_ms_median = quantile(plan_ms, 0.5);
  s.plan_ms_p90 = quantile(plan_ms, 0.9);
  s.plan_ms_max = plan_ms.empty() ? 0.0 : *std::max_element(plan_ms.begin(), plan_ms.end());
  s.evaluations_mean = nplans > 0 ? evals / nplans : 0.0;
  s.true_mean = s.true_se = s.estimate_mean = s.estimate_se = Eigen::MatrixXd::Zero(rows, pd);
  if (complete > 0) {
    const double n = complete;
    s.true_mean = sum_t / n;
    s.estimate_mean = sum_e / n;
    if (complete > 1) {
      auto se = [&](const Eigen::MatrixXd& sum, const Eigen::MatrixXd& sq) {
        Eigen::MatrixXd var = (sq - sum.cwiseAbs2() / n) / (n - 1.0);
        return Eigen::MatrixXd((var.cwiseMax(0.0) / n).cwiseSqrt());
      };
      s.true_se = se(sum_t, sq_t);
      s.estimate_se = se(sum_e, sq_e);
    }
  }
  return s;
}

Status run_monte_carlo(const Scenario& scenario, const std::vector<Agent>& agents,
                       const MonteCarloOptions& options, MonteCarloResult& out) {
  out = MonteCarloResult{};
  Status st = scenario.validate();
  if (!st.ok()) return st;
  if (agents.empty()) return Status::Error(Code::kInvalidArgument, "no agents");
  if (options.repetitions < 1) {
    return Status::Error(Code::kInvalidArgument, "repetitions must be at least 1");
  }
  for (const Agent& a : agents) {
    st = a.objective.validate(scenario.model);
    if (!st.ok()) return Status::Error(st.code, "agent " + a.name + ": " + st.message);
    const ApproximationType* ft = a.filter.type();
    if (ft == nullptr || ft->rule == nullptr) {
      return Status::Error(Code::kInvalidArgument, "agent " + a.name + ": unknown filter");
    }
    st = ft->rule->validate(a.filter_ut, scenario.model.sensor, scenario.model.state_dim());
    if (!st.ok()) return Status::Error(st.code, "agent " + a.name + ": " + st.message);
  }
  const int A = static_cast<int>(agents.size());
  const int R = options.repetitions;
  out.trials.assign(static_cast<size_t>(A), std::vector<Trial>(static_cast<size_t>(R)));
  std::atomic<bool> own_cancel{false};
  std::atomic<bool>* cancel = options.cancel != nullptr ? options.cancel : &own_cancel;
  std::atomic<int> next{0};
  const int items = A * R;
  int threads = options.threads > 0 ? options.threads
                                    : static_cast<int>(std::max(1U, std::thread::hardware_concurrency()));
  threads = std::min(threads, items);
  auto worker = [&]() {
    for (;;) {
      if (cancel->load(std::memory_order_relaxed)) return;
      const int i = next.fetch_add(1);
      if (i >= items) return;
      // Repetition-major order: every agent's first repetitions finish first.
      const int rep = i / A, a = i % A;
      Trial& tr = out.trials[static_cast<size_t>(a)][static_cast<size_t>(rep)];
      try {
        simulate_trial(scenario, agents[static_cast<size_t>(a)],
                       derive_seed(options.seed, static_cast<uint64_t>(rep)), tr, cancel);
      } catch (const std::exception& e) {
        tr.status = Status::Error(Code::kInvalidArgument, std::string("trial failed: ") + e.what());
      }
      if (tr.status.code == Code::kCancelled) return;
      if (options.on_trial && !options.on_trial(a, rep, tr)) {
        cancel->store(true);
        return;
      }
    }
  };
  std::vector<std::thread> pool;
  pool.reserve(static_cast<size_t>(threads));
  for (int t = 0; t < threads; ++t) pool.emplace_back(worker);
  for (auto& th : pool) th.join();
  if (cancel->load()) return Status::Error(Code::kCancelled, "Monte Carlo run cancelled");
  out.summaries.reserve(static_cast<size_t>(A));
  for (int a = 0; a < A; ++a) {
    out.summaries.push_back(
        summarize(scenario, agents[static_cast<size_t>(a)].name, out.trials[static_cast<size_t>(a)]));
  }
  return Status::Ok();
}

}  // namespace efeplan
