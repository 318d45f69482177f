// POST /v1/runs: the run request -> a validated RunSpec with its normalised
// config, and the stored forms of a run's results.
//
// Normalisation: a preset is expanded into the canonical wire form of its
// scenario (explicit A, B, Q; goal as {mean, cov}; every option filled), the
// fields given in "scenario" replace the preset's (a "model" object replaces
// the preset model's "dynamics" and/or "sensor" separately), and the result is
// parsed by the same readers as every other request. The config stored is the
// canonical form of what was parsed, so parse_run(config) gives the same
// config again, and its hash identifies the request's numbers.
#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <limits>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "efeplan/api/api.hpp"
#include "efeplan/presets.hpp"
#include "constraints.hpp"
#include "field.hpp"
#include "wire.hpp"

namespace efeplan::api {

using detail::Field;
namespace codes = detail::codes;

namespace {

constexpr std::size_t kMaxAgents = 16;
constexpr int kDefaultRepetitions = 100;

const char* warm_start_name(WarmStart w) { return w == WarmStart::kShift ? "shift" : "zeros"; }

json scenario_json(const Scenario& s) {
  json j = json::object();
  j["model"] = s.model;
  if (s.true_model) j["true_model"] = *s.true_model;
  j["initial_state"] = s.initial_state;
  j["belief"] = s.initial_belief;
  j["goal"] = s.goal;
  j["goal_position"] = s.goal_position;
  j["steps"] = s.steps;
  j["horizon"] = s.plan.horizon;
  j["control_bounds"] = s.plan.bounds;
  j["solver"] = s.plan.solver;
  j["warm_start"] = warm_start_name(s.warm_start);
  if (!s.plan.keep_out.empty()) j["constraints"] = s.plan.keep_out;
  return j;
}

json agent_json(const Agent& a) {
  json j = json::object();
  j["name"] = a.name;
  j["objective"] = a.objective;
  j["filter"] = approximation_name(a.filter);
  detail::write_rule_params(j, a.filter, a.filter_ut, "filter_");
  return j;
}

// Where final distances are measured from: the scenario's goal_position; else
// the position of a goal given as {state, cov}; else the position whose
// observation is the goal mean, for sensors that determine it.
PointVec goal_position(const Field& sc, const detail::GoalWire& goal, const Model& model) {
  const Sensor& sensor = model.sensor;
  const auto pd = static_cast<Eigen::Index>(sensor.position_indices().size());
  if (auto gp = sc.optional("goal_position")) {
    return gp->vector<PointVec>(pd, std::to_string(pd) + " (the sensor's position components)");
  }
  if (goal.state) return sensor.position_of(*goal.state);
  PointVec p;
  if (!sensor.position_from_observation(goal.goal.mean, p).ok()) {
    detail::reject(codes::kMissingField,
                   "a goal given as an observation mean of a " + std::string(sensor.kind_name()) +
                       " sensor does not fix a position: give scenario.goal_position or the "
                       "goal as {state, cov}",
                   "/scenario/goal_position");
  }
  return p;
}

bool is_shorthand(std::string_view n) {
  for (const AgentPreset& a : agent_presets()) {
    if (a.name == n) return true;
  }
  return false;
}

// The agent a shorthand name stands for, under the preset (if any).
Agent shorthand_agent(const std::string& name, const std::string& preset, const Model& model,
                      const detail::GoalWire& goal, const Field& where) {
  Agent a;
  const int dx = model.state_dim();
  if (preset == "mpc_example" && name == "MPC") {
    a = presets::mpc_agent();
  } else if (preset == "kouw2024") {
    a = presets::kouw2024_agent(name);
  } else {
    a.name = name;
    a.objective = *detail::shorthand_objective(name, dx);
    a.filter = Approximation::kET2;
  }
  a.name = name;
  if (a.objective.kind == Objective::Kind::kMpc) {
    if (goal.state) {
      a.objective.goal_state = *goal.state;
    } else if (preset.empty()) {
      where.fail(codes::kMissingField,
                 "agent MPC needs a goal state: give the scenario's goal as {state, cov}, or "
                 "the agent as {\"name\": \"MPC\", \"objective\": {\"agent\": \"MPC\", "
                 "\"goal_state\": [...]}}");
    }
    if (a.objective.cost_matrix.rows() != dx || a.objective.goal_state.size() != dx) {
      const Objective fresh = *detail::shorthand_objective("MPC", dx);
      if (a.objective.cost_matrix.rows() != dx) a.objective.cost_matrix = fresh.cost_matrix;
      if (a.objective.goal_state.size() != dx) {
        where.fail(codes::kWrongDimension,
                   "the preset's MPC goal state does not fit a model with D_x = " +
                       std::to_string(dx) + "; give the scenario's goal as {state, cov}");
      }
    }
  }
  if (const Status st = a.objective.validate(model); !st.ok()) {
    detail::core_failure(st, where.path(), "agent '" + name + "' does not fit the model");
  }
  return a;
}

Agent parse_agent(const Field& f, const std::string& preset, const Model& model,
                  const detail::GoalWire& goal) {
  if (f.value().is_string()) {
    const std::string name = detail::choose(f, detail::agent_names(), "agent");
    return shorthand_agent(name, preset, model, goal, f);
  }
  if (!f.value().is_object()) {
    std::string names;
    for (const std::string& an : detail::agent_names()) names += (names.empty() ? "" : ", ") + an;
    f.fail(codes::kWrongType, "expected an agent: a name (" + names +
                                  ") or {\"name\", \"objective\", \"filter\"}; got " +
                                  detail::type_name(f.value()));
  }
  std::vector<std::string_view> allowed = {"name", "objective", "filter"};
  std::vector<std::string> filter_keys;
  for (const std::string& k : detail::rule_param_keys()) filter_keys.push_back("filter_" + k);
  for (const std::string& k : filter_keys) allowed.emplace_back(k);
  f.allow_only(allowed, "an agent");
  const Field fn = f.required("name");
  const std::string name = fn.string(100);
  if (name.empty()) fn.fail(codes::kOutOfRange, "the agent's name must not be empty");
  Agent a;
  if (auto o = f.optional("objective")) {
    if (preset == "kouw2024" && is_shorthand(name)) a = presets::kouw2024_agent(name);
    a.objective = detail::parse_objective(*o, model, goal.state ? &*goal.state : nullptr);
  } else if (is_shorthand(name)) {
    a = shorthand_agent(name, preset, model, goal, f);
  } else {
    detail::reject(codes::kMissingField,
                   "agent '" + name + "' is not a shorthand (" + [] {
                     std::string n;
                     for (const std::string& an : detail::agent_names()) n += (n.empty() ? "" : ", ") + an;
                     return n;
                   }() + "): give its 'objective'",
                   f.path_to("objective"));
  }
  a.name = name;
  if (auto flt = f.optional("filter")) a.filter = detail::parse_approximation(*flt);
  {
    const UtParams given = detail::read_rule_block(f, a.filter, model, "filter_");
    const ApproximationType* ft = a.filter.type();
    if (ft != nullptr && !ft->params_key.empty() && f.has("filter_" + ft->params_key)) {
      a.filter_ut = given;
    }
  }
  return a;
}

void check_same_dims(const Model& truth, const Model& model, const Field& f) {
  if (truth.state_dim() != model.state_dim() || truth.control_dim() != model.control_dim() ||
      truth.obs_dim() != model.obs_dim()) {
    f.fail(codes::kWrongDimension, "the true model must have the agent model's dimensions (D_x " +
                                       std::to_string(model.state_dim()) + ", D_u " +
                                       std::to_string(model.control_dim()) + ", D_y " +
                                       std::to_string(model.obs_dim()) + ")");
  }
}

// Replace non-finite numbers by null (stored results: e.g. a standard error
// over one repetition); iterative.
void nullify_non_finite(json& root) {
  std::vector<json*> pending{&root};
  while (!pending.empty()) {
    json* j = pending.back();
    pending.pop_back();
    if (j->is_number_float()) {
      if (!std::isfinite(j->get<double>())) *j = nullptr;
    } else if (j->is_array() || j->is_object()) {
      for (auto& e : *j) pending.push_back(&e);
    }
  }
}

}  // namespace

namespace {

unsigned long long saturating_product(std::initializer_list<unsigned long long> factors) {
  unsigned long long out = 1;
  for (const unsigned long long f : factors) {
    if (f != 0 && out > std::numeric_limits<unsigned long long>::max() / f) {
      return std::numeric_limits<unsigned long long>::max();
    }
    out *= f;
  }
  return out;
}

unsigned long long saturating_sum(unsigned long long a, unsigned long long b) {
  return a > std::numeric_limits<unsigned long long>::max() - b
             ? std::numeric_limits<unsigned long long>::max()
             : a + b;
}

std::string cost_text(unsigned long long v) {
  if (v == std::numeric_limits<unsigned long long>::max()) return "more than 1.8e19";
  return std::to_string(v);
}

}  // namespace

RunCost run_cost(const RunSpec& spec) {
  const Scenario& sc = spec.scenario;
  const auto n = [](long long v) { return static_cast<unsigned long long>(std::max(0LL, v)); };
  const unsigned long long trials = saturating_product({n(static_cast<long long>(spec.agents.size())),
                                                        n(spec.repetitions)});
  RunCost c;
  c.evaluations = saturating_product(
      {trials, n(sc.steps), n(sc.plan.horizon), n(sc.plan.solver.max_evaluations)});
  const unsigned long long dx = n(sc.model.state_dim());
  const unsigned long long du = n(sc.model.control_dim());
  const unsigned long long dy = n(sc.model.obs_dim());
  const unsigned long long per_time = saturating_sum(dx + dx, dx * dx);  // true, mean, cov
  const unsigned long long per_step =
      saturating_sum(dy + du + 3, saturating_product({n(sc.plan.horizon), du}));
  const unsigned long long per_trial =
      saturating_sum(saturating_product({n(sc.steps) + 1, per_time}),
                     saturating_product({n(sc.steps), per_step}));
  c.values = saturating_product({trials, per_trial});
  return c;
}

RunSpec parse_run(const json& request, const Limits& limits) {
  const Field r(request, "");
  // Every independent mistake (each top-level field; each scenario field
  // once the scenario's model is valid; the agents once its goal is too).
  detail::Collector c;
  c.check([&] {
    r.allow_only({"name", "preset", "scenario", "agents", "repetitions", "seed", "lost_threshold"},
                 "a run request");
  });
  std::string preset;
  Scenario base;
  bool have_base = false;
  const bool preset_ok = c.check([&] {
    if (auto p = r.optional("preset")) {
      preset = p->choice<std::string>({{"kouw2024", "kouw2024"}, {"mpc_example", "mpc_example"}},
                                      "preset");
      base = preset == "kouw2024" ? presets::kouw2024() : presets::mpc_example();
      have_base = true;
    }
  });

  // The preset's scenario in wire form, with the request's fields over it.
  json merged = have_base ? scenario_json(base) : json::object();
  const bool merged_ok = preset_ok && c.check([&] {
    if (auto s = r.optional("scenario")) {
      s->allow_only({"model", "true_model", "initial_state", "belief", "initial_belief", "goal",
                     "goal_position", "steps", "horizon", "control_bounds", "solver",
                     "warm_start", "constraints"},
                    "scenario");
      // "initial_belief" is the deprecated name of "belief" (v1 keeps it).
      if (s->has("belief") && s->has("initial_belief")) {
        detail::reject(codes::kConflictingFields,
                       "'initial_belief' is the deprecated name of 'belief'; give only 'belief'",
                       s->path_to("initial_belief"));
      }
      // A new goal without a goal position: the position follows the new
      // goal, not the preset's.
      if (s->value().contains("goal") && !s->value().contains("goal_position")) {
        merged.erase("goal_position");
      }
      for (auto it = s->value().begin(); it != s->value().end(); ++it) {
        if (it.key() == "model" && it.value().is_object() && merged.contains("model")) {
          json& m = merged["model"];
          for (auto mt = it.value().begin(); mt != it.value().end(); ++mt) {
            m[mt.key()] = mt.value();
          }
        } else {
          // The request's belief replaces the preset's under either name.
          if (it.key() == "initial_belief") merged.erase("belief");
          if (it.key() == "belief") merged.erase("initial_belief");
          merged[it.key()] = it.value();
        }
      }
    } else if (!have_base) {
      detail::reject(codes::kMissingField,
                     "missing required field 'scenario' (or give a 'preset')", "/scenario");
    }
  });

  const Field sc(merged, "/scenario");
  Scenario scen;
  std::optional<detail::GoalWire> goal;
  // The scenario's fields, each on its own once its model is valid.
  std::optional<Model> model;
  if (merged_ok) model = c.value([&] { return detail::parse_model(sc.required("model")); });
  bool scenario_ok = model.has_value();
  const auto keep = [&](bool ok) { scenario_ok = scenario_ok && ok; };
  if (model) {
    scen.model = *model;
    const int dx = scen.model.state_dim();
    keep(c.check([&] {
      if (auto t = sc.optional("true_model")) {
        scen.true_model = detail::parse_model(*t);
        check_same_dims(*scen.true_model, scen.model, *t);
      }
    }));
    keep(c.check([&] {
      scen.initial_state =
          sc.required("initial_state").vector<StateVec>(dx, "D_x = " + std::to_string(dx));
    }));
    // The belief under its name, or its deprecated one (errors point at the
    // field as given).
    keep(c.check([&] {
      scen.initial_belief = detail::parse_belief(
          sc.has("initial_belief") && !sc.has("belief") ? sc.required("initial_belief")
                                                        : sc.required("belief"),
          scen.model);
    }));
    goal = c.value([&] { return detail::parse_goal(sc.required("goal"), scen.model); });
    keep(goal.has_value());
    if (goal) {
      scen.goal = goal->goal;
      keep(c.check([&] { scen.goal_position = goal_position(sc, *goal, scen.model); }));
    }
    keep(c.check([&] {
      scen.steps = 30;
      if (auto st = sc.optional("steps")) {
        scen.steps = st->limited(1, limits.max_steps, "--max-steps");
      }
    }));
    keep(c.check([&] { scen.plan = detail::parse_plan_options(sc, scen.model, limits); }));
    keep(c.check([&] {
      if (auto k = sc.optional("constraints")) {
        scen.plan.keep_out = detail::parse_constraints(*k, scen.model);
      }
    }));
    keep(c.check([&] {
      scen.warm_start = WarmStart::kZeros;
      if (auto w = sc.optional("warm_start")) {
        scen.warm_start = w->choice<WarmStart>(
            {{"zeros", WarmStart::kZeros}, {"shift", WarmStart::kShift}}, "warm start");
      }
    }));
  }
  keep(c.check([&] {
    scen.lost_threshold = have_base ? base.lost_threshold : 0.5;
    if (auto l = r.optional("lost_threshold")) scen.lost_threshold = l->positive();
  }));
  if (scenario_ok) {
    keep(c.check([&] {
      if (const Status st = scen.validate(); !st.ok()) {
        detail::core_failure(st, "/scenario", "invalid scenario");
      }
    }));
  }

  // The agents need the scenario's model and goal.
  std::vector<Agent> agents;
  if (model && goal) {
    c.check([&] {
      if (auto fa = r.optional("agents")) {
        std::vector<Field> elements = fa->elements(1, kMaxAgents, "agents");
        // Each agent on its own.
        std::vector<std::optional<Agent>> parsed;
        for (const Field& a : elements) {
          parsed.push_back(c.value([&] { return parse_agent(a, preset, scen.model, *goal); }));
        }
        for (auto& a : parsed) {
          if (a) agents.push_back(std::move(*a));
        }
        if (agents.size() != parsed.size()) return;
        std::set<std::string> names;
        for (std::size_t i = 0; i < agents.size(); ++i) {
          if (!names.insert(agents[i].name).second) {
            detail::reject(codes::kDuplicateValue,
                           "agent name '" + agents[i].name + "' appears more than once",
                           "/agents/" + std::to_string(i));
          }
        }
      } else if (preset == "kouw2024") {
        for (const char* n : {"EFE1", "EFE2", "EFER"}) {
          agents.push_back(shorthand_agent(n, preset, scen.model, *goal, r));
        }
      } else if (preset == "mpc_example") {
        agents.push_back(shorthand_agent("MPC", preset, scen.model, *goal, r));
      } else {
        detail::reject(codes::kMissingField, "missing required field 'agents'", "/agents");
      }
    });
  } else {
    // Without a preset the agents are required all the same.
    c.check([&] {
      if (!r.has("preset")) (void)r.required("agents");
    });
  }

  RunSpec spec;
  spec.repetitions = std::min(kDefaultRepetitions, limits.max_repetitions);
  c.check([&] {
    if (auto n = r.optional("repetitions")) {
      spec.repetitions = n->limited(1, limits.max_repetitions, "--max-repetitions");
    }
  });
  spec.seed = 1;
  c.check([&] {
    if (auto s = r.optional("seed")) spec.seed = s->unsigned64();
  });
  spec.name = preset.empty() ? "run" : preset;
  c.check([&] {
    if (auto n = r.optional("name")) spec.name = n->string(200);
  });
  c.finish();
  spec.scenario = std::move(scen);
  spec.agents = std::move(agents);

  const RunCost cost = run_cost(spec);
  const std::string shape =
      std::to_string(spec.agents.size()) + " agents x " + std::to_string(spec.repetitions) +
      " repetitions x " + std::to_string(spec.scenario.steps) + " steps";
  if (limits.max_run_cost > 0 && cost.evaluations > limits.max_run_cost) {
    detail::reject(codes::kLimitExceeded,
                   "the run may cost " + cost_text(cost.evaluations) + " step evaluations (" +
                       shape + " x horizon " + std::to_string(spec.scenario.plan.horizon) +
                       " x max_evaluations " +
                       std::to_string(spec.scenario.plan.solver.max_evaluations) +
                       "), over this server's run cost quota of " +
                       std::to_string(limits.max_run_cost) +
                       " (--max-run-cost); ask for fewer repetitions, steps or evaluations",
                   "");
  }
  if (limits.max_run_values > 0 && cost.values > limits.max_run_values) {
    detail::reject(codes::kLimitExceeded,
                   "the run's trajectories would store " + cost_text(cost.values) + " numbers (" +
                       shape + "), over this server's quota of " +
                       std::to_string(limits.max_run_values) +
                       " (--max-run-values); ask for fewer repetitions or steps",
                   "");
  }

  json config = json::object();
  config["name"] = spec.name;
  if (!preset.empty()) config["preset"] = preset;
  config["scenario"] = scenario_json(spec.scenario);
  json agent_list = json::array();
  for (const Agent& a : spec.agents) agent_list.push_back(agent_json(a));
  config["agents"] = std::move(agent_list);
  config["repetitions"] = spec.repetitions;
  config["seed"] = spec.seed;
  config["lost_threshold"] = spec.scenario.lost_threshold;
  spec.config_hash = sha256_hex(dump(config));
  spec.config = std::move(config);
  return spec;
}

RunSpec run_from_config(const json& config, const Limits& limits) {
  if (!config.is_object()) {
    throw ApiError(400, codes::kNotAnObject, "a stored run config must be a JSON object");
  }
  return parse_run(config, limits);
}

json trial_to_json(const Trial& trial) {
  json j = json::object();
  j["true_states"] = json::array();
  for (const auto& x : trial.true_states) j["true_states"].push_back(json(x));
  j["observations"] = json::array();
  for (const auto& y : trial.observations) j["observations"].push_back(json(y));
  j["controls"] = json::array();
  for (const auto& u : trial.controls) j["controls"].push_back(json(u));
  j["estimates"] = json::array();
  for (const auto& g : trial.estimates) j["estimates"].push_back(json(g));
  j["planned"] = json::array();
  for (const auto& p : trial.planned) j["planned"].push_back(json(p));
  j["solver_status"] = json::array();
  for (const auto s : trial.solver_status) j["solver_status"].push_back(solver_status_name(s));
  j["plan_ms"] = trial.plan_ms;
  j["evaluations"] = trial.evaluations;
  j["plan_errors"] = trial.plan_errors;
  j["completed_steps"] = trial.completed_steps;
  json status = json::object();
  status["ok"] = trial.status.ok();
  status["code"] = code_name(trial.status.code);
  status["message"] = trial.status.message;
  j["status"] = std::move(status);
  nullify_non_finite(j);
  return j;
}

namespace {

// Stored numbers: null stands for a non-finite value (nullify_non_finite).
double stored_number(const json& j) {
  return j.is_number() ? j.get<double>() : std::numeric_limits<double>::quiet_NaN();
}

template <typename Vec>
Vec stored_vector(const json& j) {
  Vec v;
  if (!j.is_array()) return v;
  v.resize(static_cast<Eigen::Index>(j.size()));
  for (std::size_t i = 0; i < j.size(); ++i) v(static_cast<Eigen::Index>(i)) = stored_number(j[i]);
  return v;
}

Eigen::MatrixXd stored_matrix(const json& j) {
  if (!j.is_array() || j.empty() || !j[0].is_array()) return {};
  Eigen::MatrixXd m(static_cast<Eigen::Index>(j.size()), static_cast<Eigen::Index>(j[0].size()));
  for (std::size_t r = 0; r < j.size(); ++r) {
    for (std::size_t c = 0; c < j[0].size(); ++c) {
      m(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) =
          r < j.size() && j[r].is_array() && c < j[r].size() ? stored_number(j[r][c])
                                                              : std::numeric_limits<double>::quiet_NaN();
    }
  }
  return m;
}

}  // namespace

Trial trial_from_json(const json& j) {
  Trial t;
  const auto arr = [&](const char* key) -> const json& {
    static const json empty = json::array();
    const auto it = j.find(key);
    return it != j.end() && it->is_array() ? *it : empty;
  };
  for (const json& x : arr("true_states")) t.true_states.push_back(stored_vector<StateVec>(x));
  for (const json& y : arr("observations")) t.observations.push_back(stored_vector<ObsVec>(y));
  for (const json& u : arr("controls")) t.controls.push_back(stored_vector<ControlVec>(u));
  for (const json& g : arr("estimates")) {
    Gaussian b;
    b.mean = stored_vector<StateVec>(g.value("mean", json::array()));
    const Eigen::MatrixXd cov = stored_matrix(g.value("cov", json::array()));
    b.cov = cov;
    t.estimates.push_back(std::move(b));
  }
  for (const json& p : arr("planned")) t.planned.push_back(stored_matrix(p));
  for (const json& s : arr("solver_status")) {
    const std::string name = s.is_string() ? s.get<std::string>() : std::string();
    SolverStatus found = SolverStatus::kFailure;
    for (int k = 0; k < kNumSolverStatuses; ++k) {
      if (name == solver_status_name(static_cast<SolverStatus>(k))) {
        found = static_cast<SolverStatus>(k);
      }
    }
    t.solver_status.push_back(found);
  }
  for (const json& v : arr("plan_ms")) t.plan_ms.push_back(stored_number(v));
  for (const json& v : arr("evaluations")) t.evaluations.push_back(v.is_number() ? v.get<int>() : 0);
  for (const json& v : arr("plan_errors")) {
    t.plan_errors.push_back(v.is_string() ? v.get<std::string>() : std::string());
  }
  // Trials stored before plan_errors was: no step is known to have failed.
  t.plan_errors.resize(t.plan_ms.size());
  t.completed_steps = j.value("completed_steps", 0);
  const json status = j.value("status", json::object());
  const std::string code = status.is_object() ? status.value("code", std::string("ok")) : "ok";
  t.status.code = Code::kInvalidArgument;
  for (const Code c : {Code::kOk, Code::kInvalidArgument, Code::kNotPositiveDefinite,
                       Code::kSingularSensor, Code::kNonFinite, Code::kCancelled}) {
    if (code == code_name(c)) t.status.code = c;
  }
  t.status.message = status.is_object() ? status.value("message", std::string()) : std::string();
  return t;
}

json summary_to_json(const AgentSummary& s) {
  json j = json::object();
  j["name"] = s.name;
  j["repetitions"] = s.repetitions;
  j["failed_trials"] = s.failed_trials;
  j["final_distance_mean"] = s.final_distance_mean;
  j["final_distance_se"] = s.final_distance_se;
  j["min_station_distance_mean"] = s.min_station_distance_mean;
  j["min_station_distance_se"] = s.min_station_distance_se;
  j["estimation_error_mean"] = s.estimation_error_mean;
  j["estimation_error_se"] = s.estimation_error_se;
  j["lost_fraction"] = s.lost_fraction;
  if (s.has_keep_out) j["collision_fraction"] = s.collision_fraction;
  j["plan_ms_median"] = s.plan_ms_median;
  j["plan_ms_p90"] = s.plan_ms_p90;
  j["plan_ms_max"] = s.plan_ms_max;
  j["evaluations_mean"] = s.evaluations_mean;
  j["unusable_plans"] = s.unusable_plans;
  json traj = json::object();
  traj["true_mean"] = s.true_mean;
  traj["true_se"] = s.true_se;
  traj["estimate_mean"] = s.estimate_mean;
  traj["estimate_se"] = s.estimate_se;
  j["trajectory"] = std::move(traj);
  nullify_non_finite(j);
  return j;
}

}  // namespace efeplan::api

namespace efeplan::api {

json run_to_json(const RunRecord& run) {
  json j = json::object();
  j["id"] = run.id;
  j["name"] = run.name;
  j["status"] = run.status;
  j["created_at"] = run.created_at;
  j["updated_at"] = run.updated_at;
  json progress = json::object();
  progress["completed"] = run.completed;
  progress["total"] = run.total;
  j["progress"] = std::move(progress);
  j["config_hash"] = run.config_hash;
  if (!run.config.is_null()) j["config"] = run.config;
  j["summary"] = run.summary.is_null() ? json(nullptr) : run.summary;
  j["error"] = run.error.empty() ? json(nullptr) : json(run.error);
  return j;
}

json run_list_to_json(const std::vector<RunRecord>& runs, int limit, int offset, int total) {
  json list = json::array();
  for (const RunRecord& r : runs) {
    RunRecord brief = r;
    brief.config = nullptr;
    list.push_back(run_to_json(brief));
  }
  json j = json::object();
  j["runs"] = std::move(list);
  j["limit"] = limit;
  j["offset"] = offset;
  j["total"] = total;
  // Paged as the trajectories are: where the next page starts, or null.
  const long long next = static_cast<long long>(offset) + static_cast<long long>(runs.size());
  j["next_offset"] = !runs.empty() && next < total ? json(next) : json(nullptr);
  return j;
}

json trajectory_entry(const std::string& agent, int rep, json trial) {
  json j = trial.is_object() ? std::move(trial) : json::object();
  j["agent"] = agent;
  j["rep"] = rep;
  return j;
}

std::string trajectories_text(const std::string& run_id, const std::vector<StoredTrial>& trials,
                              int limit, int offset, long long total) {
  std::size_t bytes = 128 + run_id.size();
  for (const StoredTrial& t : trials) bytes += t.data.size() + t.agent.size() + 32;
  std::string out;
  out.reserve(bytes);
  out += "{\"id\":";
  out += json(run_id).dump();
  out += ",\"trajectories\":[";
  for (std::size_t i = 0; i < trials.size(); ++i) {
    const StoredTrial& t = trials[i];
    if (i > 0) out += ',';
    out += "{\"agent\":";
    out += json(t.agent).dump();
    out += ",\"rep\":";
    out += std::to_string(t.rep);
    const std::string_view d = t.data;
    if (d.size() >= 2 && d.front() == '{' && d.back() == '}') {
      const std::string_view inner = d.substr(1, d.size() - 2);
      if (inner.find_first_not_of(" \t\r\n") != std::string_view::npos) {
        out += ',';
        out += inner;
      }
      out += '}';
    } else {
      out += '}';  // not an object (never stored so): the entry has agent and rep only
    }
  }
  const long long next = static_cast<long long>(offset) + static_cast<long long>(trials.size());
  out += "],\"limit\":" + std::to_string(limit) + ",\"offset\":" + std::to_string(offset) +
         ",\"total\":" + std::to_string(total) + ",\"next_offset\":" +
         (next < total && !trials.empty() ? std::to_string(next) : std::string("null")) + "}";
  return out;
}

json trajectories_to_json(const std::string& run_id, std::vector<json> entries, int limit,
                          int offset, long long total) {
  const long long next = static_cast<long long>(offset) + static_cast<long long>(entries.size());
  json j = json::object();
  j["id"] = run_id;
  j["trajectories"] = json(std::move(entries));
  j["limit"] = limit;
  j["offset"] = offset;
  j["total"] = total;
  j["next_offset"] = next < total && !j["trajectories"].empty() ? json(next) : json(nullptr);
  return j;
}

}  // namespace efeplan::api
