// fuzz_core: the numerical core fed with inputs that pass every validation
// the api applies, but are extreme: covariances from 1e-12 to 1e12 in scale
// and near-singular ones (one eigenvalue 1e-11 to 1e-15 of the others, or
// zero where semi-definite is allowed), positions exactly at a station, within
// 1e-16..1e-9 of one, on its min_range circle or far out, controls at bounds
// up to 1e12, horizons up to the api's maximum of 50, every approximation
// (ET1, ET2, UT with its parameters) and every agent kind (EFE1, EFE2, EFER,
// EFEU, a custom EFE objective, MPC), on every sensor.
//
// The fuzz bytes are read front to back into the problem (see build()); the
// harness then runs one filter step, the EFE with its gradient and its
// breakdown, and for a quarter of the inputs a plan with a small budget.
//
// Invariant: each call either fails with a Status carrying a defined error
// code and a message, or gives only finite numbers: finite means and
// covariances, posterior covariances positive definite, a finite EFE whose
// breakdown adds up to the evaluated total, a finite gradient, planned
// controls inside their bounds and evaluations within the budget.
//
// Capped inside the harness so an execution stays fast (the EFE of a 12-state
// UT problem over 50 steps costs milliseconds under ASan): most horizons are
// short (1..4; 1/32 of the inputs take any horizon up to 50, 1/32 exactly
// 50), most states small (D_x 2..4; a quarter any up to 12), and the plan
// takes at most the first 4 steps of the EFE's horizon with a budget of at
// most 4 evaluations and 50 ms.
#include <Eigen/Jacobi>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "efeplan/efe.hpp"
#include "efeplan/filter.hpp"
#include "efeplan/linalg.hpp"
#include "efeplan/planner.hpp"
#include "fuzz_support.hpp"

namespace {

using namespace efeplan;  // NOLINT(google-build-using-namespace): the harness is all core calls
using efeplan_fuzz::expect;
using efeplan_fuzz::Reader;
using efeplan_fuzz::violated;

constexpr int kApiMaxHorizon = 50;  // api::Limits::max_horizon
constexpr int kShortHorizon = 4;
constexpr int kPlanHorizonCap = 4;
constexpr int kPlanEvaluationCap = 4;

// A symmetric V diag(lambda) V^T: overall scale 10^[-12, 12], eigenvalues
// spread over 4 decades below it, in some inputs one of them a relative
// 1e-11..1e-15 (near-singular) or, with `semidefinite`, exactly zero; V a
// product of Givens rotations.
template <typename M>
M covariance(Reader& r, int n, bool semidefinite) {
  const double scale = r.decade(-12, 12);
  Eigen::Matrix<double, Eigen::Dynamic, 1, 0, M::MaxRowsAtCompileTime, 1> lambda(n);
  for (int i = 0; i < n; ++i) lambda(i) = scale * r.decade(-4, 0);
  switch (r.pick(4)) {
    case 1:
      lambda(r.pick(n)) = scale * r.decade(-15, -11);
      break;
    case 2:
      if (semidefinite) lambda(r.pick(n)) = 0.0;
      break;
    default:
      break;
  }
  M v = M::Identity(n, n);
  const int rotations = r.pick(2 * n + 1);
  for (int k = 0; k < rotations; ++k) {
    const int i = r.pick(n), j = r.pick(n);
    if (i == j) continue;
    const double a = kPi * r.signed_unit();
    const Eigen::JacobiRotation<double> g(std::cos(a), std::sin(a));
    v.applyOnTheRight(i, j, g);
  }
  M m = v * lambda.asDiagonal() * v.transpose();
  symmetrize(m);
  return m;
}

Vec2 direction(Reader& r) {
  const double a = kPi * r.signed_unit();
  return {std::cos(a), std::sin(a)};
}

struct Problem {
  Model model;
  Gaussian belief;
  Goal goal;
  Objective objective;
  int horizon = 1;
  ControlBounds bounds;
  std::vector<double> controls;  // horizon x D_u, step-major
  ObsVec observation;
  Approximation filter_approx = Approximation::kET2;
  UtParams filter_ut;
  bool plan = false;
  SolverOptions solver;
};

LinearDynamics dynamics(Reader& r) {
  if (r.pick(3) == 0) {
    const double s1 = r.flag() ? 0.0 : r.decade(-6, 3), s2 = r.flag() ? 0.0 : r.decade(-6, 3);
    return double_integrator_2d(r.decade(-3, 1), s1, s2);
  }
  LinearDynamics d;
  // Mostly small states (2..4), in a quarter of the inputs any up to D_x = 12.
  const int dx = r.pick(4) == 0 ? 2 + r.pick(kMaxState - 1) : 2 + r.pick(3);
  const int du = 1 + r.pick(kMaxControl);
  const double coupling = r.decade(-6, 0);
  d.A = StateMat::Zero(dx, dx);
  for (int i = 0; i < dx; ++i) {
    for (int j = 0; j < dx; ++j) d.A(i, j) = coupling * r.signed_unit();
    d.A(i, i) += 1.0 + 0.2 * r.signed_unit();
  }
  const double gain = r.decade(-3, 3);
  d.B = InputMat::Zero(dx, du);
  for (int i = 0; i < dx; ++i) {
    for (int j = 0; j < du; ++j) d.B(i, j) = gain * r.signed_unit();
  }
  d.Q = covariance<StateMat>(r, dx, /*semidefinite=*/true);
  return d;
}

Sensor sensor(Reader& r) {
  const auto station = [&r] {
    return r.flag() ? Vec2::Zero().eval() : (r.decade(-3, 3) * direction(r)).eval();
  };
  Sensor s = Sensor::position();
  switch (r.pick(5)) {
    case 0: s = Sensor::range_bearing(station()); break;
    case 1: s = Sensor::range(station()); break;
    case 2: s = Sensor::bearing(station()); break;
    case 3: {
      std::vector<Vec2> stations(static_cast<size_t>(1 + r.pick(kMaxStations)));
      for (Vec2& p : stations) p = station();
      s = Sensor::beacons(stations);
      break;
    }
    default: break;
  }
  if (r.flag()) s.set_min_range(r.decade(-12, 0));
  return s;
}

// A position exactly at a station, within 1e-16..1e-9 of one, on its
// min_range circle, far out, or ordinary.
Vec2 position(Reader& r, const Sensor& s) {
  const Vec2 station = s.num_stations() > 0 ? s.station(r.pick(s.num_stations())) : Vec2::Zero();
  switch (r.pick(5)) {
    case 0: return station;
    case 1: return station + r.decade(-16, -9) * direction(r);
    case 2: return station + s.min_range() * direction(r);
    case 3: return station + r.decade(3, 12) * direction(r);
    default: return station + r.decade(-3, 3) * direction(r);
  }
}

StateVec state(Reader& r, const Sensor& s, int dx) {
  StateVec x(dx);
  x.head<2>() = position(r, s);
  for (int i = 2; i < dx; ++i) x(i) = r.decade(-3, 6) * r.signed_unit();
  return x;
}

UtParams ut_params(Reader& r, int dx) {
  UtParams ut;
  if (r.flag()) ut.alpha = r.decade(-4, 0);
  if (r.flag()) ut.beta = 2.0 + 2.0 * r.signed_unit();
  if (r.flag()) ut.kappa = -dx + r.decade(-6, 1);
  ut.sqrt = r.flag() ? UtParams::Sqrt::kCholesky : UtParams::Sqrt::kSymmetric;
  return ut;
}

Objective objective(Reader& r, const Model& model) {
  const int dx = model.state_dim();
  static const char* const kAgents[] = {"EFE1", "EFE2", "EFER", "EFEU", "MPC"};
  const int kind = r.pick(6);
  Objective o;
  if (kind < 5) {
    o = *agent_objective(kAgents[kind], dx);
  } else {
    o.approximation = Approximation(approximation_types()[static_cast<size_t>(r.pick(static_cast<int>(approximation_types().size())))]->name);
    o.ambiguity = r.flag();
    o.wrap_angles = r.flag();
  }
  if (o.kind == Objective::Kind::kMpc) {
    if (r.flag()) o.cost_matrix = covariance<StateMat>(r, dx, /*semidefinite=*/true);
    o.goal_state = state(r, model.sensor, dx);
  } else if (o.approximation == Approximation::kUT && r.flag()) {
    o.ut = ut_params(r, dx);
  }
  if (r.flag()) o.control_precision = r.decade(-12, 6);
  return o;
}

// Builds a problem that passes the api's validation; false when the bytes
// give one it would reject (the harness then stops, as the server answers 422).
bool build(Reader& r, Problem& p) {
  p.model.dynamics = dynamics(r);
  p.model.sensor = sensor(r);
  const int dx = p.model.state_dim(), du = p.model.control_dim(), dy = p.model.obs_dim();
  p.model.R = covariance<ObsMat>(r, dy, false);
  if (!p.model.validate().ok()) return false;

  p.belief.mean = state(r, p.model.sensor, dx);
  p.belief.cov = covariance<StateMat>(r, dx, false);
  if (!is_spd(p.belief.cov)) return false;

  if (r.flag()) {
    if (!p.model.sensor.value(state(r, p.model.sensor, dx), p.goal.mean).ok()) return false;
  } else {
    p.goal.mean.resize(dy);
    for (int i = 0; i < dy; ++i) p.goal.mean(i) = r.decade(-3, 6) * r.signed_unit();
  }
  p.goal.cov = covariance<ObsMat>(r, dy, false);
  if (!p.goal.mean.allFinite() || !is_spd(p.goal.cov)) return false;

  p.objective = objective(r, p.model);
  if (!p.objective.validate(p.model).ok()) return false;

  // Mostly short horizons (an execution stays fast), in 1/32 of the inputs
  // any up to the api's maximum, in 1/32 exactly the maximum.
  switch (r.pick(32)) {
    case 0: p.horizon = kApiMaxHorizon; break;
    case 1: p.horizon = 1 + r.pick(kApiMaxHorizon); break;
    default: p.horizon = 1 + r.pick(kShortHorizon); break;
  }
  const double limit = r.decade(-3, 12);
  p.bounds.lower.resize(du);
  p.bounds.upper.resize(du);
  for (int j = 0; j < du; ++j) {
    p.bounds.lower(j) = r.flag() ? -limit : -limit * r.unit();
    p.bounds.upper(j) = r.flag() ? limit : limit * r.unit();
  }
  if (!p.bounds.validate(du).ok()) return false;
  p.controls.resize(static_cast<size_t>(p.horizon * du));
  for (int t = 0; t < p.horizon; ++t) {
    for (int j = 0; j < du; ++j) {
      const double lo = p.bounds.lower(j), hi = p.bounds.upper(j);
      double u = 0.0;
      switch (r.pick(4)) {
        case 0: u = lo; break;
        case 1: u = hi; break;
        case 2: u = std::clamp(0.0, lo, hi); break;
        default: u = lo + (hi - lo) * r.unit(); break;
      }
      p.controls[static_cast<size_t>(t * du + j)] = std::clamp(u, lo, hi);
    }
  }

  // An observation: the sensor's value at the predicted mean, that plus
  // noise of any size, or anything.
  const int mode = r.pick(3);
  p.observation = ObsVec::Zero(dy);
  if (mode < 2) {
    const Eigen::Map<const Eigen::VectorXd> u0(p.controls.data(), du);
    const StateVec m = p.model.dynamics.A * p.belief.mean + p.model.dynamics.B * u0;
    ObsVec y;
    if (m.allFinite() && p.model.sensor.value(m, y).ok()) p.observation = y;
  }
  if (mode >= 1) {
    const double size = r.decade(-6, 6);
    for (int i = 0; i < dy; ++i) p.observation(i) += size * r.signed_unit();
  }
  if (!p.observation.allFinite()) return false;
  p.filter_approx = Approximation(approximation_types()[static_cast<size_t>(r.pick(static_cast<int>(approximation_types().size())))]->name);
  if (p.filter_approx == Approximation::kUT && r.flag()) p.filter_ut = ut_params(r, dx);
  if (!p.filter_ut.validate(dx).ok()) return false;

  p.plan = r.pick(4) == 0;
  p.solver.algorithm = static_cast<Algorithm>(r.pick(6));
  p.solver.max_evaluations = 1 + r.pick(kPlanEvaluationCap);
  p.solver.time_limit_ms = 50.0;
  return true;
}

void check_status(const Status& st, const char* what) {
  expect(st.code != Code::kOk, std::string(what) + ": a failed status with code ok");
  expect(!st.message.empty(), std::string(what) + ": a failed status without a message");
  expect(st.code == Code::kInvalidArgument || st.code == Code::kNotPositiveDefinite ||
             st.code == Code::kSingularSensor || st.code == Code::kNonFinite,
         std::string(what) + ": an unexpected code " + code_name(st.code) + ": " + st.message);
}

template <typename Derived>
void finite(const Eigen::MatrixBase<Derived>& m, const std::string& what) {
  if (!m.allFinite()) violated(what + " is not finite");
}

void finite(double v, const std::string& what) {
  if (!std::isfinite(v)) violated(what + " is not finite");
}

void check_filter(const Problem& p) {
  FilterStep fs;
  const ControlVec u0 =
      Eigen::Map<const Eigen::VectorXd>(p.controls.data(), p.model.control_dim());
  const Status st =
      filter_step(p.model, p.belief, u0, p.observation, p.filter_approx, p.filter_ut, fs);
  if (efeplan_fuzz::verbose()) std::fprintf(stderr, "  filter_step: %s\n", code_name(st.code));
  if (!st.ok()) {
    check_status(st, "filter_step");
    return;
  }
  finite(fs.predicted.mean, "filter: predicted mean");
  finite(fs.predicted.cov, "filter: predicted covariance");
  finite(fs.correction.posterior.mean, "filter: posterior mean");
  finite(fs.correction.posterior.cov, "filter: posterior covariance");
  finite(fs.correction.innovation, "filter: innovation");
  finite(fs.correction.neg_log_evidence, "filter: negative log evidence");
  finite(fs.correction.joint.mu, "filter: observation mean");
  finite(fs.correction.joint.Sigma, "filter: observation covariance");
  finite(fs.correction.joint.Gamma, "filter: state-observation covariance");
  finite(fs.correction.joint.C, "filter: conditional observation covariance");
  expect(is_spd(fs.correction.posterior.cov), "filter: posterior covariance not SPD");
}

void check_breakdown(const EfeBreakdown& bd, int horizon, const char* what) {
  const std::string w(what);
  finite(bd.total, w + ": EFE total");
  finite(bd.risk, w + ": risk");
  finite(bd.ambiguity, w + ": ambiguity");
  finite(bd.control, w + ": control cost");
  expect(static_cast<int>(bd.steps.size()) == horizon, w + ": one breakdown step per control");
  for (const StepBreakdown& s : bd.steps) {
    finite(s.state.mean, w + ": predicted state mean");
    finite(s.state.cov, w + ": predicted state covariance");
    finite(s.obs_mean, w + ": predicted observation mean");
    finite(s.obs_cov, w + ": predicted observation covariance");
    finite(s.risk, w + ": step risk");
    finite(s.ambiguity, w + ": step ambiguity");
    finite(s.control, w + ": step control cost");
  }
}

void check_efe(const Problem& p) {
  EfeEvaluator ev(p.model, p.belief, p.goal, p.objective, p.horizon);
  if (efeplan_fuzz::verbose()) {
    std::fprintf(stderr, "  EFE (horizon %d): %s\n", p.horizon, code_name(ev.status().code));
  }
  if (!ev.status().ok()) {
    check_status(ev.status(), "EfeEvaluator");
    return;
  }
  std::vector<double> grad(p.controls.size(), 0.0);
  double total = 0.0;
  const Status se = ev.evaluate(p.controls.data(), grad.data(), total);
  if (!se.ok()) {
    check_status(se, "EFE evaluate");
  } else {
    finite(total, "EFE");
    for (const double g : grad) finite(g, "EFE gradient");
  }
  EfeBreakdown bd;
  const Status sb = ev.breakdown(p.controls.data(), bd);
  if (efeplan_fuzz::verbose()) {
    std::fprintf(stderr, "  EFE evaluate: %s, breakdown: %s\n", code_name(se.code),
                 code_name(sb.code));
  }
  if (!sb.ok()) {
    check_status(sb, "EFE breakdown");
    return;
  }
  check_breakdown(bd, p.horizon, "EFE breakdown");
  if (se.ok()) {
    // The same sum in a different order: equal up to rounding of its terms.
    const double size = std::abs(bd.risk) + std::abs(bd.ambiguity) + std::abs(bd.control);
    expect(std::abs(bd.total - total) <= 1e-9 * size + 1e-300,
           "the breakdown's total differs from the evaluated EFE");
  }
}

void check_plan(const Problem& p) {
  PlanOptions options;
  options.horizon = std::min(p.horizon, kPlanHorizonCap);
  options.bounds = p.bounds;
  options.solver = p.solver;
  const int du = p.model.control_dim();
  Eigen::MatrixXd u0(options.horizon, du);
  for (int t = 0; t < options.horizon; ++t) {
    for (int j = 0; j < du; ++j) u0(t, j) = p.controls[static_cast<size_t>(t * du + j)];
  }
  options.initial_controls = u0;
  PlanResult res;
  const Status st = plan(p.model, p.belief, p.goal, p.objective, options, res);
  if (efeplan_fuzz::verbose()) {
    std::fprintf(stderr, "  plan: %s (%s, %d evaluations)\n", code_name(st.code),
                 solver_status_name(res.solver_status), res.evaluations);
  }
  expect(res.evaluations >= 0 && res.evaluations <= options.solver.max_evaluations,
         "plan: evaluations beyond the budget");
  if (!st.ok()) {
    check_status(st, "plan");
    return;
  }
  expect(res.controls.rows() == options.horizon && res.controls.cols() == du,
         "plan: controls of the wrong shape");
  finite(res.controls, "plan: controls");
  finite(res.gradient, "plan: gradient");
  for (int t = 0; t < options.horizon; ++t) {
    for (int j = 0; j < du; ++j) {
      expect(res.controls(t, j) >= p.bounds.lower(j) && res.controls(t, j) <= p.bounds.upper(j),
             "plan: a control outside its bounds");
    }
  }
  check_breakdown(res.efe, options.horizon, "plan");
  finite(res.time_ms, "plan: time");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  Reader r(data, size);
  Problem p;
  if (!build(r, p)) {
    if (efeplan_fuzz::verbose()) std::fprintf(stderr, "  not a valid problem\n");
    return 0;
  }
  check_filter(p);
  check_efe(p);
  if (p.plan) check_plan(p);
  return 0;
}
