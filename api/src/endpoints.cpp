// POST /v1/filter, /v1/efe, /v1/plan and /v1/landscape: validate, call the
// core, map the result. Failures the core reports for the data it was given
// (a position at a station, a covariance that lost definiteness) become 422
// with the pointer of the field that led there; nothing here returns 500 for
// bad data.
#include <cmath>
#include <set>
#include <string>
#include <vector>

#include "efeplan/api/api.hpp"
#include "efeplan/efe.hpp"
#include "efeplan/filter.hpp"
#include "efeplan/landscape.hpp"
#include "efeplan/planner.hpp"
#include "constraints.hpp"
#include "field.hpp"
#include "wire.hpp"

namespace efeplan::api {

using detail::Field;
namespace codes = detail::codes;

namespace {

bool at_station(const Model& model, const StateVec& x) {
  if (model.sensor.num_stations() == 0 || model.sensor.max_read_index() >= x.size()) return false;
  return model.sensor.nearest_station_distance(model.sensor.position_of(x)) <
         model.sensor.min_range();
}

json observation_json(const ObsVec& mean, const ObsMat& cov) {
  json j = json::object();
  j["mean"] = mean;
  j["cov"] = cov;
  return j;
}

// What a client asked to be left out of an /v1/efe or /v1/plan answer:
// `"response": {"steps": false, "gradient": false}`. The per-step
// breakdown (every step's predicted state, observation and covariances) is
// most of a ~15 KB answer; the totals, controls and solver report are
// always sent.
struct ResponseParts {
  bool steps = true;
  bool gradient = true;
};

ResponseParts parse_response_parts(const Field& r) {
  ResponseParts parts;
  if (auto f = r.optional("response")) {
    f->expect_object();
    f->allow_only({"steps", "gradient"}, "the response options");
    if (auto s = f->optional("steps")) parts.steps = s->boolean();
    if (auto g = f->optional("gradient")) parts.gradient = g->boolean();
  }
  return parts;
}

// The /v1/efe response body for a breakdown and its gradient.
json efe_response(const EfeBreakdown& bd, const Eigen::MatrixXd& gradient,
                  const ResponseParts& parts) {
  json out = json::object();
  json totals = json::object();
  totals["total"] = bd.total;
  totals["risk"] = bd.risk;
  totals["ambiguity"] = bd.ambiguity;
  totals["control"] = bd.control;
  out["efe"] = std::move(totals);
  if (parts.gradient) out["gradient"] = gradient;
  if (!parts.steps) return out;
  json steps = json::array();
  for (const StepBreakdown& s : bd.steps) {
    json step = json::object();
    step["state"] = s.state;
    step["observation"] = observation_json(s.obs_mean, s.obs_cov);
    step["risk"] = s.risk;
    step["ambiguity"] = s.ambiguity;
    step["control"] = s.control;
    steps.push_back(std::move(step));
  }
  out["steps"] = std::move(steps);
  return out;
}

// Flat step-major controls u[t * D_u + j] = controls(t, j).
std::vector<double> flatten(const Eigen::MatrixXd& controls) {
  std::vector<double> u(static_cast<std::size_t>(controls.size()));
  for (Eigen::Index t = 0; t < controls.rows(); ++t) {
    for (Eigen::Index j = 0; j < controls.cols(); ++j) {
      u[static_cast<std::size_t>(t * controls.cols() + j)] = controls(t, j);
    }
  }
  return u;
}

Eigen::MatrixXd unflatten(const std::vector<double>& u, Eigen::Index rows, Eigen::Index cols) {
  Eigen::MatrixXd m(rows, cols);
  for (Eigen::Index t = 0; t < rows; ++t) {
    for (Eigen::Index j = 0; j < cols; ++j) m(t, j) = u[static_cast<std::size_t>(t * cols + j)];
  }
  return m;
}

// The objective of an EFE or plan request; a goal given as {state, cov}
// supplies the MPC shorthand's default goal state.
struct Problem {
  Model model;
  Gaussian belief;
  detail::GoalWire goal;
  Objective objective;
};

// Each part checked on its own (every mistake kept in `c`): the belief, the
// goal and the objective need the model's dimensions (the objective the
// goal's state too), so without a valid model they are only looked for.
// `model` is the model when it is valid (for the fields that need only it).
std::optional<Problem> parse_problem(const Field& r, detail::Collector& c,
                                     std::optional<Model>& model) {
  const auto present = [&](const char* key) { c.check([&] { (void)r.required(key); }); };
  model = c.value([&] { return detail::parse_model(r.required("model")); });
  if (!model) {
    for (const char* key : {"belief", "goal", "objective"}) present(key);
    return std::nullopt;
  }
  const auto belief = c.value([&] { return detail::parse_belief(r.required("belief"), *model); });
  const auto goal = c.value([&] { return detail::parse_goal(r.required("goal"), *model); });
  std::optional<Objective> objective;
  if (goal) {
    objective = c.value([&] {
      return detail::parse_objective(r.required("objective"), *model,
                                     goal->state ? &*goal->state : nullptr);
    });
  } else {
    present("objective");
  }
  if (!belief || !goal || !objective) return std::nullopt;
  return Problem{*model, *belief, *goal, *objective};
}

}  // namespace

json filter(const json& request, const Limits& limits) {
  const Field r(request, "");
  detail::Collector c;  // every independent mistake, in the order of the checks
  c.check([&] {
    std::vector<std::string_view> allowed = {"model",   "belief",      "approximation",
                                             "control", "observation", "steps"};
    const auto keys = detail::rule_param_keys();
    for (const std::string& k : keys) allowed.emplace_back(k);
    r.allow_only(allowed, "a filter request");
  });
  // The belief, the rule's parameter block and the steps need the model's
  // dimensions: without a valid model only the belief is looked for.
  const auto parsed_model = c.value([&] { return detail::parse_model(r.required("model")); });
  std::optional<Gaussian> parsed_belief;
  if (parsed_model) {
    parsed_belief =
        c.value([&] { return detail::parse_belief(r.required("belief"), *parsed_model); });
  } else {
    c.check([&] { (void)r.required("belief"); });
  }
  const auto parsed_approx =
      c.value([&] { return detail::parse_approximation(r.required("approximation")); });
  std::optional<UtParams> parsed_ut = UtParams{};
  if (parsed_model && parsed_approx) {
    parsed_ut = c.value([&] { return detail::read_rule_block(r, *parsed_approx, *parsed_model); });
  }

  struct StepIn {
    ControlVec u;
    ObsVec y;
    std::string path;      // of the step's control
    std::string obs_path;  // of its observation
  };
  std::optional<std::vector<StepIn>> parsed_steps;
  if (parsed_model)
    parsed_steps = c.value([&] {
      const int du = parsed_model->control_dim(), dy = parsed_model->obs_dim();
      const std::string du_name = "D_u = " + std::to_string(du),
                        dy_name = "D_y = " + std::to_string(dy);
      std::vector<StepIn> steps;
      if (auto fs = r.optional("steps")) {
        for (const char* key : {"control", "observation"}) {
          if (r.has(key)) {
            detail::reject(codes::kConflictingFields,
                           "give either 'steps' or one 'control' and 'observation', not both",
                           r.path_to(key));
          }
        }
        if (fs->value().is_array() &&
            fs->value().size() > static_cast<std::size_t>(limits.max_steps)) {
          fs->fail(codes::kLimitExceeded, std::to_string(fs->value().size()) +
                                              " steps exceed this server's limit of " +
                                              std::to_string(limits.max_steps) + " (--max-steps)");
        }
        for (const Field& s :
             fs->elements(1, static_cast<std::size_t>(limits.max_steps), "steps")) {
          s.allow_only({"control", "observation"}, "a filter step");
          StepIn in;
          in.u = s.required("control").vector<ControlVec>(du, du_name);
          in.y = s.required("observation").vector<ObsVec>(dy, dy_name);
          in.path = s.path_to("control");
          in.obs_path = s.path_to("observation");
          steps.push_back(std::move(in));
        }
      } else {
        StepIn in;
        in.u = r.required("control").vector<ControlVec>(du, du_name);
        in.y = r.required("observation").vector<ObsVec>(dy, dy_name);
        in.path = "/control";
        in.obs_path = "/observation";
        steps.push_back(std::move(in));
      }
      return steps;
    });
  c.finish();
  const Model& model = *parsed_model;
  Gaussian belief = *parsed_belief;
  const Approximation approx = *parsed_approx;
  const UtParams& ut = *parsed_ut;
  const std::vector<StepIn>& steps = *parsed_steps;

  json out_steps = json::array();
  for (std::size_t i = 0; i < steps.size(); ++i) {
    FilterStep fs;
    const Status st = filter_step(model, belief, steps[i].u, steps[i].y, approx, ut, fs);
    if (!st.ok()) {
      // Numbers that overflow in the correction come from the observation.
      // A predicted position at a station: blame the belief when it gets
      // there without any control (A m), else the control of the step.
      const StateVec drift = model.dynamics.A * belief.mean;
      const bool belief_there = i == 0 && at_station(model, drift);
      const std::string& path = st.code == Code::kNonFinite && fs.predicted.mean.allFinite()
                                    ? steps[i].obs_path
                                    : (belief_there ? "/belief/mean" : steps[i].path);
      detail::core_failure(st, path, "filter step " + std::to_string(i) + " failed");
    }
    json step = json::object();
    step["predicted"] = fs.predicted;
    step["posterior"] = fs.correction.posterior;
    step["innovation"] = fs.correction.innovation;
    step["neg_log_evidence"] = fs.correction.neg_log_evidence;
    step["observation"] = observation_json(fs.correction.joint.mu, fs.correction.joint.Sigma);
    if (detail::has_non_finite(step)) {
      detail::reject(codes::kNumericalFailure,
                     "filter step " + std::to_string(i) +
                         " gives numbers beyond the range of a double (is the observation far "
                         "from the prediction?)",
                     steps[i].obs_path);
    }
    out_steps.push_back(std::move(step));
    belief = fs.correction.posterior;
  }
  json out = json::object();
  out["steps"] = std::move(out_steps);
  out["posterior"] = belief;
  return out;
}

json efe(const json& request, const Limits& limits) {
  const Field r(request, "");
  detail::Collector c;  // every independent mistake, in the order of the checks
  c.check([&] {
    r.allow_only({"model", "belief", "goal", "objective", "controls", "constraints", "response"},
                 "an EFE request");
  });
  std::optional<Model> model;
  const std::optional<Problem> problem = parse_problem(r, c, model);
  const auto response_parts = c.value([&] { return parse_response_parts(r); });
  const auto parsed_controls = c.value([&] {
    const Field fc = r.required("controls");
    if (fc.value().is_array() && fc.value().size() > static_cast<std::size_t>(limits.max_horizon)) {
      fc.fail(codes::kLimitExceeded, std::to_string(fc.value().size()) +
                                         " control steps exceed this server's horizon limit of " +
                                         std::to_string(limits.max_horizon) + " (--max-horizon)");
    }
    // The shape needs D_u: without a valid model only the field is looked for.
    if (!model) return Eigen::MatrixXd();
    const int du = model->control_dim();
    return fc.matrix<Eigen::MatrixXd>(-1, du, "D_u = " + std::to_string(du));
  });
  // The keep-out regions need the model's dimensions too.
  std::optional<KeepOut> keep_out;
  if (auto fk = r.optional("constraints"); fk && model) {
    keep_out = c.value([&] { return detail::parse_constraints(*fk, *model); });
  }
  c.finish();
  Problem p = *problem;
  const ResponseParts parts = *response_parts;
  const int du = p.model.control_dim();
  const Eigen::MatrixXd& controls = *parsed_controls;
  const int horizon = static_cast<int>(controls.rows());

  EfeEvaluator ev(p.model, p.belief, p.goal.goal, p.objective, horizon);
  if (!ev.status().ok()) {
    detail::core_failure(
        ev.status(), ev.status().code == Code::kNotPositiveDefinite ? "/belief/cov" : "/objective",
        "invalid EFE problem");
  }
  const std::vector<double> u = flatten(controls);
  EfeBreakdown bd;
  if (const Status st = ev.breakdown(u.data(), bd); !st.ok()) {
    detail::core_failure(st, "/controls", "the expected free energy is not defined");
  }
  std::vector<double> grad(u.size(), 0.0);
  double total = 0;
  if (const Status st = ev.evaluate(u.data(), grad.data(), total); !st.ok()) {
    detail::core_failure(st, "/controls", "the expected free energy is not defined");
  }
  json out = efe_response(bd, unflatten(grad, horizon, du), parts);
  if (keep_out) {
    // The keep-out probabilities of these controls (keep_out.hpp).
    const KeepOut& ko = *keep_out;
    KeepOutEvaluator kev(p.model.dynamics, p.belief, ko, horizon);
    if (!kev.status().ok()) detail::core_failure(kev.status(), "/constraints", "invalid constraints");
    KeepOutReport rep;
    if (const Status st = keep_out_report(kev, u.data(), rep); !st.ok()) {
      detail::core_failure(st, "/controls", "the keep-out probabilities are not defined");
    }
    detail::add_keep_out(out, rep, ko);
  }
  if (detail::has_non_finite(out)) {
    detail::reject(codes::kNumericalFailure,
                   "the expected free energy of these controls is beyond the range of a double",
                   "/controls");
  }
  return out;
}

json plan(const json& request, const Limits& limits) {
  const Field r(request, "");
  detail::Collector c;  // every independent mistake, in the order of the checks
  c.check([&] {
    r.allow_only({"model", "belief", "goal", "objective", "horizon", "control_bounds", "solver",
                  "initial_controls", "constraints", "response"},
                 "a plan request");
  });
  std::optional<Model> model;
  const std::optional<Problem> problem = parse_problem(r, c, model);
  const auto response_parts = c.value([&] { return parse_response_parts(r); });
  std::optional<PlanOptions> plan_options;
  std::optional<KeepOut> keep_out = KeepOut{};
  if (model) {
    plan_options = c.value([&] { return detail::parse_plan_options(r, *model, limits); });
    if (auto fk = r.optional("constraints")) {
      keep_out = c.value([&] { return detail::parse_constraints(*fk, *model); });
    }
  } else {
    c.check([&] { (void)r.required("horizon"); });
  }
  c.finish();
  Problem p = *problem;
  const ResponseParts parts = *response_parts;
  PlanOptions options = *plan_options;
  if (r.has("constraints")) options.keep_out = *keep_out;
  PlanResult res;
  const Status st = efeplan::plan(p.model, p.belief, p.goal.goal, p.objective, options, res);
  if (!st.ok()) {
    if (st.code == Code::kSingularSensor) {
      detail::core_failure(st, "/belief/mean", "no plan: the sensor is singular on the way");
    }
    if (st.code == Code::kInvalidArgument || st.code == Code::kCancelled) {
      detail::core_failure(st, "/objective", "no plan");
    }
    detail::reject(codes::kPlanFailed,
                   std::string("no usable plan (solver status ") +
                       solver_status_name(res.solver_status) + "): " + st.message,
                   "/belief");
  }
  json out = efe_response(res.efe, res.gradient, parts);
  out["controls"] = res.controls;
  json solver = json::object();
  solver["strategy"] = strategy_name(options.solver.strategy);
  solver["algorithm"] = detail::algorithm_wire_name(res.algorithm);
  solver["status"] = solver_status_name(res.solver_status);
  solver["converged"] = res.converged();
  solver["projected_gradient_norm"] = res.projected_gradient_norm;
  solver["gradient_tolerance"] = res.gradient_tolerance;
  solver["curvature"] = curvature_name(res.curvature);
  if (res.curvature != Curvature::kNotChecked) solver["min_curvature"] = res.min_curvature;
  solver["evaluations"] = res.evaluations;
  solver["starts"] = res.starts;
  solver["local_solves"] = res.local_solves;
  solver["escapes"] = res.escapes;
  solver["time_ms"] = res.time_ms;
  solver["message"] = res.solver_message;
  if (res.constrained) {
    solver["outer_iterations"] = res.outer_iterations;
    solver["max_multiplier"] = res.max_multiplier;
  }
  out["solver"] = std::move(solver);
  if (res.constrained) detail::add_keep_out(out, res.keep_out, options.keep_out);
  if (detail::has_non_finite(out)) {
    detail::reject(codes::kNumericalFailure,
                   "the plan's expected free energy is beyond the range of a double", "/belief");
  }
  return out;
}

namespace {

GridAxis parse_axis(const Field& f, const Limits& limits) {
  f.allow_only({"min", "max", "n"}, "a grid axis");
  GridAxis a;
  a.min = f.required("min").number();
  const Field fmax = f.required("max");
  a.max = fmax.number();
  a.n = f.required("n").limited(1, limits.max_grid, "--max-grid");
  if (a.max < a.min) fmax.fail(codes::kInvalidBounds, "max must not be below min");
  return a;
}

// Grid values as rows over x of columns over y; undefined points as null.
json grid_json(const Eigen::MatrixXd& v,
               const Eigen::Matrix<bool, Eigen::Dynamic, Eigen::Dynamic>& defined) {
  json rows = json::array();
  for (Eigen::Index i = 0; i < v.rows(); ++i) {
    json row = json::array();
    auto& r = row.get_ref<json::array_t&>();
    r.reserve(static_cast<std::size_t>(v.cols()));
    for (Eigen::Index j = 0; j < v.cols(); ++j) {
      if (defined(i, j) && std::isfinite(v(i, j))) {
        r.emplace_back(v(i, j));
      } else {
        r.emplace_back(nullptr);
      }
    }
    rows.push_back(std::move(row));
  }
  return rows;
}

}  // namespace

json landscape(const json& request, const Limits& limits) {
  const Field r(request, "");
  detail::Collector c;  // every independent mistake, in the order of the checks
  c.check([&] {
    r.allow_only({"model", "goal", "cov", "base_state", "x", "y", "objectives", "components",
                  "values", "reference"},
                 "a landscape request");
  });
  const auto parsed_model = c.value([&] { return detail::parse_model(r.required("model")); });
  // The objective map, or the error map against a Monte Carlo reference
  // ({"values": "kl_to_reference"}, with its "reference" block).
  const auto parsed_kl_map = c.value([&] {
    if (auto v = r.optional("values")) {
      return detail::choose(*v, {"objective", "kl_to_reference"}, "values") == "kl_to_reference";
    }
    return false;
  });
  long long samples = 2000;
  uint64_t seed = 1;
  if (parsed_kl_map) {
    c.check([&] {
      if (!*parsed_kl_map && r.has("reference")) {
        detail::reject(codes::kUnknownField,
                       "'reference' applies to \"values\": \"kl_to_reference\"", "/reference");
      }
      if (auto fr = r.optional("reference")) {
        fr->allow_only({"samples", "seed"}, "reference");
        if (auto fs = fr->optional("samples")) samples = fs->integer(100, 1LL << 40);
        if (auto fs = fr->optional("seed")) seed = fs->unsigned64();
      }
    });
  }
  // The goal, the covariance, the base state and the objectives need the
  // model's dimensions: without a valid model the goal and the covariance
  // are only looked for. The error map needs no goal; the objective map does.
  const bool needs_goal = !parsed_kl_map || !*parsed_kl_map || r.has("goal");
  std::optional<detail::GoalWire> parsed_goal;
  std::optional<StateMat> parsed_cov;
  std::optional<StateVec> parsed_base;
  if (parsed_model) {
    const int mdx = parsed_model->state_dim();
    const std::string mdx_name = "D_x = " + std::to_string(mdx);
    if (needs_goal) {
      parsed_goal = c.value([&] { return detail::parse_goal(r.required("goal"), *parsed_model); });
    } else {
      detail::GoalWire none;
      none.goal.mean = ObsVec::Zero(parsed_model->obs_dim());
      none.goal.cov = ObsMat::Identity(parsed_model->obs_dim(), parsed_model->obs_dim());
      parsed_goal = none;
    }
    parsed_cov =
        c.value([&] { return detail::state_covariance(r.required("cov"), mdx, mdx_name); });
    parsed_base = c.value([&] {
      if (auto b = r.optional("base_state")) return b->vector<StateVec>(mdx, mdx_name);
      return StateVec(StateVec::Zero(mdx));
    });
  } else {
    if (needs_goal) c.check([&] { (void)r.required("goal"); });
    c.check([&] { (void)r.required("cov"); });
  }
  const auto gx_parsed = c.value([&] { return parse_axis(r.required("x"), limits); });
  const auto gy_parsed = c.value([&] { return parse_axis(r.required("y"), limits); });
  const auto parsed_components = c.value([&] {
    if (auto f = r.optional("components")) return f->boolean();
    return false;
  });
  if (parsed_kl_map && *parsed_kl_map && gx_parsed && gy_parsed) {
    c.check([&] {
      const long long points = static_cast<long long>(gx_parsed->n) * gy_parsed->n;
      if (points * samples > 10 * limits.max_moment_samples) {
        detail::reject(codes::kLimitExceeded,
                       std::to_string(points) + " grid points x " + std::to_string(samples) +
                           " samples exceed this server's limit of " +
                           std::to_string(10 * limits.max_moment_samples) +
                           " draws for an error map (10 x --max-moment-samples)",
                       r.has("reference") ? "/reference/samples" : "/x/n");
      }
    });
  }
  if (!parsed_model || !parsed_goal) c.finish();  // the objectives need both

  const Model& model = *parsed_model;
  const detail::GoalWire& goal = *parsed_goal;
  const int dx = model.state_dim();
  std::vector<std::string> names;
  std::vector<Objective> objectives;
  c.check([&] {
    const json default_objectives = json::array({"EFE1", "EFER", "EFE2", "EFEU"});
    const auto fo = r.optional("objectives");
    const Field objs = fo ? *fo : Field(default_objectives, "/objectives");
    std::set<std::string> seen;
    for (const Field& o : objs.elements(1, 16, "objectives")) {
      std::string name;
      Objective obj;
      if (o.value().is_string()) {
        name = o.string();
        const auto sh = detail::shorthand_objective(name, dx);
        if (!sh) {
          o.fail(codes::kUnknownValue, "unknown objective '" + name +
                                           "'; expected one of EFE1, EFE2, EFER, EFEU, or an "
                                           "objective object with a 'name'");
        }
        obj = *sh;
      } else {
        if (!o.value().is_object()) {
          o.fail(codes::kWrongType,
                 "expected an objective: an agent's name (\"EFE2\"), {\"agent\": \"EFE2\", ...} "
                 "or {\"name\", \"approximation\": \"ET2\", ...}; got " +
                     detail::type_name(o.value()));
        }
        // {"name", ...objective fields}: the objective without its name.
        json rest = o.value();
        if (auto n = o.optional("name")) {
          name = n->string(100);
          rest.erase("name");
        } else if (auto a = o.optional("agent"); a && a->value().is_string()) {
          name = a->string(100);
        } else {
          detail::reject(codes::kMissingField, "an objective object needs a 'name'",
                         o.path_to("name"));
        }
        obj = detail::parse_objective(Field(rest, o.path()), model,
                                      goal.state ? &*goal.state : nullptr);
      }
      if (obj.kind == Objective::Kind::kMpc) {
        o.fail(codes::kInvalidValue,
               "MPC has no risk or ambiguity to map; the landscape takes EFE objectives");
      }
      if (!seen.insert(name).second) {
        o.fail(codes::kDuplicateValue, "objective name '" + name + "' appears more than once");
      }
      names.push_back(name);
      objectives.push_back(obj);
    }
  });
  c.finish();
  const StateMat& cov = *parsed_cov;
  const StateVec& base = *parsed_base;
  const GridAxis& gx = *gx_parsed;
  const GridAxis& gy = *gy_parsed;
  const bool components = *parsed_components;
  const bool kl_map = *parsed_kl_map;

  Landscape ls;
  if (kl_map) {
    if (const Status st =
            compute_error_landscape(model, cov, base, gx, gy, objectives, samples, seed, ls);
        !st.ok()) {
      detail::core_failure(st, st.code == Code::kNotPositiveDefinite ? "/cov" : "/x",
                           "the error map could not be computed");
    }
  } else if (const Status st =
                 compute_landscape(model, goal.goal, cov, base, gx, gy, objectives, ls);
             !st.ok()) {
    // Whole-grid failures: a covariance that is not usable, or numbers too
    // large for the sensor's moments somewhere on the grid.
    detail::core_failure(st, st.code == Code::kNotPositiveDefinite ? "/cov" : "/x",
                         "the landscape could not be computed");
  }

  json out = json::object();
  out["x"] = ls.x;
  out["y"] = ls.y;
  json values = json::object(), minimizers = json::object(), undefined = json::object();
  json risk = json::object(), amb = json::object();
  for (std::size_t k = 0; k < names.size() && k < ls.layers.size(); ++k) {
    const LandscapeLayer& layer = ls.layers[k];
    values[names[k]] = grid_json(layer.values, layer.defined);
    int count = 0;
    bool any = false;
    for (Eigen::Index i = 0; i < layer.values.rows(); ++i) {
      for (Eigen::Index j = 0; j < layer.values.cols(); ++j) {
        if (layer.defined(i, j) && std::isfinite(layer.values(i, j))) {
          any = true;
        } else {
          ++count;
        }
      }
    }
    undefined[names[k]] = count;
    if (any && std::isfinite(layer.min_value)) {
      json m = json::object();
      m["x"] = layer.min_x;
      m["y"] = layer.min_y;
      m["value"] = layer.min_value;
      minimizers[names[k]] = std::move(m);
    } else {
      minimizers[names[k]] = nullptr;
    }
    if (components) {
      risk[names[k]] = grid_json(layer.risk, layer.defined);
      amb[names[k]] = grid_json(layer.ambiguity, layer.defined);
    }
  }
  out["values"] = std::move(values);
  out["minimizers"] = std::move(minimizers);
  out["undefined_points"] = std::move(undefined);
  if (components && !kl_map) {
    out["risk"] = std::move(risk);
    out["ambiguity"] = std::move(amb);
  } else if (components) {
    // The error map's component: each approximation's ambiguity minus the
    // reference's.
    out["ambiguity_error"] = std::move(amb);
  }
  if (kl_map) out["values_kind"] = "kl_to_reference";
  if (detail::has_non_finite(out)) {
    detail::reject(codes::kNumericalFailure, "the grid is beyond the range of a double", "/x");
  }
  return out;
}

}  // namespace efeplan::api
