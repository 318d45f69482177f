#include "wire.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <string>
#include <vector>

#include "efeplan/linalg.hpp"
#include "plugins.hpp"

namespace efeplan {

using nlohmann::json;

void to_json(json& j, const Gaussian& g) {
  j = json::object();
  j["mean"] = g.mean;
  j["cov"] = g.cov;
}

void to_json(json& j, const LinearDynamics& d) {
  j = json::object();
  j["A"] = d.A;
  j["B"] = d.B;
  j["Q"] = d.Q;
}

void to_json(json& j, const Model& m) {
  j = json::object();
  j["dynamics"] = m.dynamics;
  j["sensor"] = api::detail::sensor_json(m);
}

void to_json(json& j, const Goal& g) {
  j = json::object();
  j["mean"] = g.mean;
  j["cov"] = g.cov;
}

void to_json(json& j, const UtParams& ut) {
  j = json::object();
  j["alpha"] = ut.alpha;
  j["beta"] = ut.beta;
  j["kappa"] = ut.kappa;
  j["sqrt"] = api::detail::sqrt_name(ut.sqrt);
}

void to_json(json& j, const Objective& o) {
  j = json::object();
  if (o.kind == Objective::Kind::kMpc) {
    j["agent"] = "MPC";
    j["control_precision"] = o.control_precision;
    j["cost_matrix"] = o.cost_matrix;
    j["goal_state"] = o.goal_state;
    return;
  }
  j["approximation"] = approximation_name(o.approximation);
  j["ambiguity"] = o.ambiguity;
  j["control_precision"] = o.control_precision;
  j["wrap_angles"] = o.wrap_angles;
  api::detail::write_rule_params(j, o.approximation, o.ut);
}

void to_json(json& j, const ControlBounds& b) {
  j = json::object();
  j["lower"] = b.lower;
  j["upper"] = b.upper;
}

void to_json(json& j, const SolverOptions& s) {
  j = json::object();
  j["strategy"] = strategy_name(s.strategy);
  j["algorithm"] = api::detail::algorithm_wire_name(s.algorithm);
  j["max_evaluations"] = s.max_evaluations;
  j["relative_tolerance"] = s.relative_tolerance;
  j["absolute_tolerance"] = s.absolute_tolerance;
  j["x_tolerance"] = s.x_tolerance;
  j["gradient_tolerance"] = s.gradient_tolerance;
  j["time_limit_ms"] = s.time_limit_ms;
  if (s.strategy == Strategy::kAuto) {
    j["starts"] = s.starts;
    j["max_escapes"] = s.max_escapes;
  }
}

}  // namespace efeplan

namespace efeplan::api::detail {

namespace {

constexpr int kMaxSolverEvaluations = 100000;
constexpr double kMinGradientTolerance = 1e-14;
constexpr int kMaxStarts = 64;
constexpr int kMaxEscapes = 16;
constexpr double kMaxTimeLimitMs = 60000.0;

std::string num(double v) { return json(v).dump(); }

template <typename M>
M covariance(const Field& f, int n, std::string_view what, bool semidefinite) {
  M m = f.matrix<M>(n, n, what);
  if (!is_symmetric(m, 1e-9)) {
    Eigen::Index bi = 0, bj = 0;
    (m - m.transpose()).cwiseAbs().maxCoeff(&bi, &bj);
    if (bi > bj) std::swap(bi, bj);
    f.fail(codes::kNotSymmetric, "the matrix must be symmetric (to a relative 1e-9): entry [" +
                                     std::to_string(bi) + "][" + std::to_string(bj) + "] is " +
                                     num(m(bi, bj)) + " but [" + std::to_string(bj) + "][" +
                                     std::to_string(bi) + "] is " + num(m(bj, bi)));
  }
  symmetrize(m);
  if (!semidefinite) {
    Eigen::LLT<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, M::MaxRowsAtCompileTime,
                             M::MaxColsAtCompileTime>>
        llt(m.rows());
    if (!checked_llt(m, llt)) {
      f.fail(codes::kNotPositiveDefinite,
             "the covariance must be positive definite (its Cholesky factorisation fails)");
    }
  } else {
    Eigen::SelfAdjointEigenSolver<M> eig(m, Eigen::EigenvaluesOnly);
    const double lo = eig.eigenvalues().minCoeff();
    const double scale = std::max(1.0, eig.eigenvalues().cwiseAbs().maxCoeff());
    if (eig.info() != Eigen::Success || lo < -1e-12 * scale) {
      f.fail(codes::kNotPositiveSemidefinite,
             "the matrix must be positive semi-definite; its smallest eigenvalue is " + num(lo));
    }
  }
  return m;
}

std::string dims(const char* name, int n) { return std::string(name) + " = " + std::to_string(n); }

}  // namespace

StateMat state_covariance(const Field& f, int n, std::string_view what, bool semidefinite) {
  return covariance<StateMat>(f, n, what, semidefinite);
}

ObsMat obs_covariance(const Field& f, int n, std::string_view what) {
  return covariance<ObsMat>(f, n, what, false);
}

const char* algorithm_wire_name(Algorithm a) {
  for (const AlgorithmInfo& i : algorithms()) {
    if (i.id == a) return i.wire_name;
  }
  return "LD_LBFGS";
}

const char* sqrt_name(UtParams::Sqrt s) {
  return s == UtParams::Sqrt::kCholesky ? "cholesky" : "symmetric";
}

void core_failure(const Status& s, const std::string& path, std::string_view what) {
  std::string message(what);
  if (!s.message.empty()) message += ": " + s.message;
  switch (s.code) {
    case Code::kCancelled:
      throw ApiError(503, "cancelled", message, path);
    case Code::kSingularSensor:
      reject(codes::kSingularSensor, message, path);
    case Code::kNotPositiveDefinite:
      reject(codes::kNotPositiveDefinite, message, path);
    case Code::kNonFinite:
      reject(codes::kNumericalFailure, message, path);
    case Code::kInvalidArgument:
    case Code::kOk:
      break;
  }
  reject(codes::kInvalidValue, message, path);
}

LinearDynamics parse_dynamics(const Field& f) {
  if (!f.value().is_object()) {
    f.fail(codes::kWrongType,
           "expected dynamics: {\"A\", \"B\", \"Q\"} or a preset {\"preset\", \"dt\", "
           "\"sigma\"}; got " + type_name(f.value()));
  }
  LinearDynamics d;
  if (f.has("preset")) {
    f.allow_only({"preset", "dt", "sigma"}, "a dynamics preset");
    std::vector<std::string> names;
    for (const DynamicsPreset& p : dynamics_presets()) names.push_back(p.name);
    const DynamicsPreset& preset =
        *find_dynamics_preset(choose(f.required("preset"), names, "dynamics preset"));
    double dt = preset.default_dt;
    std::vector<double> sigma(static_cast<std::size_t>(preset.axes), preset.default_sigma);
    if (auto t = f.optional("dt")) dt = t->positive();
    if (auto s = f.optional("sigma")) {
      const auto es = s->elements(sigma.size(), sigma.size(),
                                  std::to_string(preset.axes) + " noise scales (one per axis)");
      for (std::size_t i = 0; i < es.size(); ++i) {
        sigma[i] = es[i].number();
        if (sigma[i] < 0) reject(codes::kOutOfRange, "sigma must not be negative", s->path_to(i));
      }
    }
    d = preset.build(dt, sigma);
  } else {
    f.allow_only({"A", "B", "Q"}, "dynamics (or give 'preset')");
    const Field fa = f.required("A");
    d.A = fa.matrix<StateMat>(-1, -1, "");
    if (d.A.rows() != d.A.cols()) {
      fa.fail(codes::kWrongDimension, "A must be square, got " + std::to_string(d.A.rows()) +
                                          " rows of " + std::to_string(d.A.cols()));
    }
    const int dx = static_cast<int>(d.A.rows());
    if (dx < 2) {
      fa.fail(codes::kWrongDimension,
              "the state needs at least 2 components (the sensors read the position x1, x2)");
    }
    d.B = f.required("B").matrix<InputMat>(dx, -1, dims("D_x", dx));
    d.Q = state_covariance(f.required("Q"), dx, dims("D_x", dx), /*semidefinite=*/true);
  }
  if (const Status st = d.validate(); !st.ok()) core_failure(st, f.path(), "invalid dynamics");
  return d;
}

Model parse_model(const Field& f) {
  f.allow_only({"dynamics", "sensor"}, "model");
  Model m;
  m.dynamics = parse_dynamics(f.required("dynamics"));
  parse_sensor(f.required("sensor"), m);
  if (const Status st = m.validate(); !st.ok()) core_failure(st, f.path(), "invalid model");
  return m;
}

Gaussian parse_belief(const Field& f, const Model& model) {
  f.allow_only({"mean", "cov"}, "a Gaussian");
  const int dx = model.state_dim();
  Gaussian g;
  g.mean = f.required("mean").vector<StateVec>(dx, dims("D_x", dx));
  g.cov = state_covariance(f.required("cov"), dx, dims("D_x", dx));
  return g;
}

GoalWire parse_goal(const Field& f, const Model& model) {
  if (!f.value().is_object()) {
    f.fail(codes::kWrongType,
           "expected a goal: {\"mean\", \"cov\"} (over the observation) or {\"state\", "
           "\"cov\"} (the observation of a state); got " + type_name(f.value()));
  }
  f.allow_only({"mean", "state", "cov"}, "goal");
  const int dx = model.state_dim(), dy = model.obs_dim();
  GoalWire out;
  if (f.one_of("mean", "state")) {
    out.goal.mean = f.required("mean").vector<ObsVec>(dy, dims("D_y", dy));
  } else {
    const Field fs = f.required("state");
    const auto x = fs.vector<StateVec>(dx, dims("D_x", dx));
    if (const Status st = model.sensor.value(x, out.goal.mean); !st.ok()) {
      core_failure(st, fs.path(), "the goal state's observation g(state) is not defined");
    }
    if (!out.goal.mean.allFinite()) {
      fs.fail(codes::kNumericalFailure,
              "the goal state's observation g(state) is not finite (the state or the stations are "
              "too far out)");
    }
    out.state = x;
  }
  out.goal.cov = obs_covariance(f.required("cov"), dy, dims("D_y", dy));
  return out;
}

std::optional<Objective> shorthand_objective(std::string_view name, int dx) {
  return agent_objective(name, dx);
}

std::vector<std::string> agent_names() {
  std::vector<std::string> names;
  for (const AgentPreset& a : agent_presets()) names.push_back(a.name);
  return names;
}

Objective parse_objective(const Field& f, const Model& model, const StateVec* goal_state) {
  // One vocabulary: an agent's name stands for {"agent": name} wherever an
  // objective is taken (plan, efe, a run's agents, the landscape).
  if (f.value().is_string()) {
    (void)f.choice<std::string>(
        {{"EFE1", ""}, {"EFE2", ""}, {"EFER", ""}, {"EFEU", ""}, {"MPC", ""}}, "agent");
    const json as_object = {{"agent", f.value()}};
    return parse_objective(Field(as_object, f.path()), model, goal_state);
  }
  if (!f.value().is_object()) {
    f.fail(codes::kWrongType,
           "expected an objective: an agent's name (\"EFE2\"), {\"agent\": \"EFE2\", ...} or "
           "{\"approximation\": \"ET2\", ...}; got " +
               type_name(f.value()));
  }
  const int dx = model.state_dim();
  Objective o;
  if (!f.one_of("approximation", "agent")) {
    const Field fa = f.required("agent");
    const std::string name = choose(fa, agent_names(), "agent");
    const auto base = shorthand_objective(name, dx);
    if (!base) fa.fail(codes::kUnknownValue, "unknown agent '" + name + "'");
    o = *base;
    if (o.kind == Objective::Kind::kMpc) {
      f.allow_only({"agent", "control_precision", "cost_matrix", "goal_state"}, "an MPC objective");
      if (auto c = f.optional("cost_matrix")) {
        o.cost_matrix = state_covariance(*c, dx, dims("D_x", dx), /*semidefinite=*/true);
      }
      if (auto g = f.optional("goal_state")) {
        o.goal_state = g->vector<StateVec>(dx, dims("D_x", dx));
      } else if (goal_state != nullptr) {
        o.goal_state = *goal_state;
      } else {
        reject(codes::kMissingField,
               "the MPC objective needs 'goal_state' (or a goal given as {state, cov})",
               f.path_to("goal_state"));
      }
    } else {
      std::vector<std::string_view> allowed = {"agent", "control_precision", "wrap_angles"};
      const auto keys = rule_param_keys();
      for (const std::string& k : keys) allowed.emplace_back(k);
      f.allow_only(allowed, "this objective");
      o.ut = read_rule_block(f, o.approximation, model);
    }
  } else {
    o.kind = Objective::Kind::kEfe;
    o.approximation = parse_approximation(f.required("approximation"));
    std::vector<std::string_view> allowed = {"approximation", "ambiguity", "control_precision",
                                             "wrap_angles"};
    const auto keys = rule_param_keys();
    for (const std::string& k : keys) allowed.emplace_back(k);
    f.allow_only(allowed, "objective");
    o.ambiguity = true;
    o.control_precision = 1e-8;
    o.wrap_angles = true;
    o.ut = read_rule_block(f, o.approximation, model);
    if (auto a = f.optional("ambiguity")) o.ambiguity = a->boolean();
  }
  if (auto c = f.optional("control_precision")) o.control_precision = c->positive();
  if (auto w = f.optional("wrap_angles")) o.wrap_angles = w->boolean();
  if (const Status st = o.validate(model); !st.ok()) {
    core_failure(st, f.path(), "invalid objective");
  }
  return o;
}

ControlBounds parse_bounds(const Field& f, int du) {
  f.allow_only({"lower", "upper"}, "control_bounds");
  ControlBounds b;
  b.lower = f.required("lower").vector<ControlVec>(du, dims("D_u", du));
  const Field fu = f.required("upper");
  b.upper = fu.vector<ControlVec>(du, dims("D_u", du));
  for (int i = 0; i < du; ++i) {
    if (b.lower(i) > b.upper(i)) {
      reject(codes::kInvalidBounds,
             "upper bound " + num(b.upper(i)) + " is below the lower bound " + num(b.lower(i)),
             fu.path_to(static_cast<std::size_t>(i)));
    }
  }
  if (const Status st = b.validate(du); !st.ok()) {
    core_failure(st, f.path(), "invalid control bounds");
  }
  return b;
}

SolverOptions parse_solver(const Field& f) {
  f.allow_only({"strategy", "algorithm", "max_evaluations", "relative_tolerance",
                "absolute_tolerance", "x_tolerance", "gradient_tolerance", "time_limit_ms",
                "starts", "max_escapes"},
               "solver");
  SolverOptions s;
  if (auto a = f.optional("strategy")) {
    s.strategy =
        a->choice<Strategy>({{"auto", Strategy::kAuto}, {"single", Strategy::kSingle}}, "strategy");
  }
  if (auto a = f.optional("algorithm")) {
    std::vector<std::string> names;
    for (const AlgorithmInfo& i : algorithms()) names.emplace_back(i.wire_name);
    const std::string name = choose(*a, names, "algorithm");
    for (const AlgorithmInfo& i : algorithms()) {
      if (name == i.wire_name) s.algorithm = i.id;
    }
  }
  if (auto m = f.optional("max_evaluations")) {
    s.max_evaluations = static_cast<int>(m->integer(1, kMaxSolverEvaluations));
  }
  if (auto t = f.optional("relative_tolerance")) s.relative_tolerance = t->non_negative();
  if (auto t = f.optional("absolute_tolerance")) s.absolute_tolerance = t->non_negative();
  if (auto t = f.optional("x_tolerance")) s.x_tolerance = t->non_negative();
  if (auto t = f.optional("time_limit_ms")) s.time_limit_ms = t->number_in(0, kMaxTimeLimitMs);
  if (auto t = f.optional("gradient_tolerance")) {
    s.gradient_tolerance = t->number_in(kMinGradientTolerance, 1.0);
  }
  if (auto t = f.optional("starts")) s.starts = static_cast<int>(t->integer(0, kMaxStarts));
  if (auto t = f.optional("max_escapes")) {
    s.max_escapes = static_cast<int>(t->integer(0, kMaxEscapes));
  }
  if (s.strategy == Strategy::kSingle && (f.optional("starts") || f.optional("max_escapes"))) {
    reject(codes::kInvalidValue, "starts and max_escapes apply to the 'auto' strategy only",
           f.optional("starts") ? f.path_to("starts") : f.path_to("max_escapes"));
  }
  if (const Status st = s.validate(); !st.ok()) core_failure(st, f.path(), "invalid solver");
  return s;
}

PlanOptions parse_plan_options(const Field& request, const Model& model, const Limits& limits) {
  const int du = model.control_dim();
  PlanOptions p;
  p.horizon = request.required("horizon").limited(1, limits.max_horizon, "--max-horizon");
  p.bounds = ControlBounds::symmetric(du, 1.0);
  if (auto b = request.optional("control_bounds")) p.bounds = parse_bounds(*b, du);
  p.solver = SolverOptions{};
  if (auto s = request.optional("solver")) p.solver = parse_solver(*s);
  if (auto u = request.optional("initial_controls")) {
    p.initial_controls = u->matrix<Eigen::MatrixXd>(
        p.horizon, du, "horizon x D_u = " + std::to_string(p.horizon) + " x " + std::to_string(du));
  }
  return p;
}

}  // namespace efeplan::api::detail
