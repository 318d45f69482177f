// The agents resource's wire (agents.hpp): requests in, normalised config,
// stored state, answers and history records out.
#include "efeplan/api/agents.hpp"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "constraints.hpp"
#include "field.hpp"
#include "wire.hpp"

namespace efeplan::api {

using detail::Field;
namespace codes = detail::codes;

namespace {

constexpr double kMaxBudgetMs = 600000.0;  // the solver's own time_limit_ms bound

std::vector<std::string> filter_param_keys() {
  std::vector<std::string> keys;
  for (const std::string& k : detail::rule_param_keys()) keys.push_back("filter_" + k);
  return keys;
}

json efe_totals(const EfeBreakdown& bd) {
  json t = json::object();
  t["total"] = bd.total;
  t["risk"] = bd.risk;
  t["ambiguity"] = bd.ambiguity;
  t["control"] = bd.control;
  return t;
}

json solver_json(const PlanResult& res, WarmStrategy strategy) {
  json s = json::object();
  s["strategy"] = warm_strategy_name(strategy);
  s["algorithm"] = detail::algorithm_wire_name(res.algorithm);
  s["status"] = solver_status_name(res.solver_status);
  s["converged"] = res.converged();
  s["projected_gradient_norm"] = res.projected_gradient_norm;
  s["gradient_tolerance"] = res.gradient_tolerance;
  s["evaluations"] = res.evaluations;
  s["starts"] = res.starts;
  s["local_solves"] = res.local_solves;
  s["time_ms"] = res.time_ms;
  if (!res.solver_message.empty()) s["message"] = res.solver_message;
  return s;
}

// The plan as answered: controls, EFE totals, per planned step the
// predicted mean and its terms, the solver's report. With `record`, each
// step also carries the covariance of the predicted position (the
// dashboard's ellipses).
json plan_json(const PlanResult& res, WarmStrategy strategy, const PlanOptions& options,
               bool record) {
  json p = json::object();
  p["controls"] = res.controls;
  p["efe"] = efe_totals(res.efe);
  json steps = json::array();
  for (const StepBreakdown& s : res.efe.steps) {
    json st = json::object();
    st["mean"] = s.state.mean;
    if (record && s.state.cov.rows() >= 2) {
      const Eigen::Matrix2d pc = s.state.cov.topLeftCorner(2, 2);
      st["position_cov"] = pc;
    }
    st["risk"] = s.risk;
    st["ambiguity"] = s.ambiguity;
    st["control"] = s.control;
    steps.push_back(std::move(st));
  }
  p["steps"] = std::move(steps);
  p["solver"] = solver_json(res, strategy);
  if (res.constrained) detail::add_keep_out(p, res.keep_out, options.keep_out);
  return p;
}

void check_finite(const json& out, const std::string& path) {
  if (detail::has_non_finite(out)) {
    detail::reject(codes::kNumericalFailure,
                   "the step gives numbers beyond the range of a double", path);
  }
}

AgentSpec parse_spec(const json& request, const Limits& limits, bool stored) {
  const Field r(request, "");
  std::vector<std::string_view> allowed = {
      "name",   "model",       "belief",   "goal",   "objective",        "horizon",
      "control_bounds", "solver", "constraints", "filter", "initial_controls", "goal_position"};
  const std::vector<std::string> fkeys = filter_param_keys();
  for (const std::string& k : fkeys) allowed.emplace_back(k);
  detail::Collector col;  // every independent mistake, in the order of the checks
  col.check([&] { r.allow_only(allowed, stored ? "a stored agent" : "an agent"); });
  AgentSpec spec;
  col.check([&] {
    if (auto n = r.optional("name")) spec.name = n->string(100);
  });
  std::optional<Approximation> filter;
  const auto ff = r.optional("filter");
  if (ff) filter = col.value([&] { return detail::parse_approximation(*ff); });
  // The rest needs the model's dimensions: without a valid model the other
  // required fields are only looked for.
  const auto model = col.value([&] { return detail::parse_model(r.required("model")); });
  if (!model) {
    for (const char* key : {"belief", "goal", "objective", "horizon"}) {
      col.check([&] { (void)r.required(key); });
    }
    col.finish();
  }
  AgentConfig& c = spec.core;
  c.model = *model;
  const auto belief = col.value([&] { return detail::parse_belief(r.required("belief"), c.model); });
  const auto goal = col.value([&] { return detail::parse_goal(r.required("goal"), c.model); });
  // Where the goal is on the plane, for pictures (as a run scenario's
  // goal_position): given; else the goal's state; else the position whose
  // observation is the goal mean, for sensors that determine it; else none.
  std::optional<PointVec> goal_position;
  const Sensor& sensor = c.model.sensor;
  const auto pd = static_cast<Eigen::Index>(sensor.position_indices().size());
  if (auto gp = r.optional("goal_position")) {
    goal_position = col.value([&] {
      return gp->vector<PointVec>(pd, std::to_string(pd) + " (the sensor's position components)");
    });
  } else if (goal && goal->state) {
    goal_position = sensor.position_of(*goal->state);
  } else if (PointVec p; goal && sensor.position_from_observation(goal->goal.mean, p).ok()) {
    goal_position = p;
  }
  std::optional<Objective> objective;
  if (goal) {
    objective = col.value([&] {
      return detail::parse_objective(r.required("objective"), c.model,
                                     goal->state ? &*goal->state : nullptr);
    });
  } else {
    col.check([&] { (void)r.required("objective"); });
  }
  const auto plan = col.value([&] { return detail::parse_plan_options(r, c.model, limits); });
  std::optional<KeepOut> keep_out;
  if (auto fk = r.optional("constraints")) {
    keep_out = col.value([&] { return detail::parse_constraints(*fk, c.model); });
  }
  std::optional<UtParams> filter_ut;
  if (ff && filter) {
    filter_ut = col.value([&] { return detail::read_rule_block(r, *filter, c.model, "filter_"); });
  } else if (!ff) {
    for (const std::string& k : fkeys) {
      if (r.has(k)) {
        col.check([&] {
          detail::reject(codes::kUnknownField,
                         "'" + k + "' needs 'filter' (the approximation it belongs to)",
                         r.path_to(k));
        });
      }
    }
  }
  col.finish();
  spec.initial_belief = *belief;
  c.goal = goal->goal;
  c.objective = *objective;
  c.plan = *plan;
  spec.initial_controls = c.plan.initial_controls;
  c.plan.initial_controls.reset();
  if (keep_out) c.plan.keep_out = *keep_out;
  c.filter = filter ? *filter : c.objective.approximation;
  c.filter_ut = filter_ut ? *filter_ut : c.objective.ut;
  if (const Status st = c.validate(); !st.ok()) detail::core_failure(st, "", "invalid agent");

  // The normalised config, in the canonical forms of the readers above.
  json& j = spec.config;
  j = json::object();
  j["name"] = spec.name;
  j["model"] = c.model;
  j["belief"] = spec.initial_belief;
  j["goal"] = c.goal;
  if (goal_position) j["goal_position"] = *goal_position;
  j["objective"] = c.objective;
  j["horizon"] = c.plan.horizon;
  j["control_bounds"] = c.plan.bounds;
  j["solver"] = c.plan.solver;
  if (!c.plan.keep_out.empty()) j["constraints"] = c.plan.keep_out;
  j["filter"] = approximation_name(c.filter);
  detail::write_rule_params(j, c.filter, c.filter_ut, "filter_");
  return spec;
}

}  // namespace

AgentSpec parse_agent(const json& request, const Limits& limits) {
  return parse_spec(request, limits, false);
}

AgentSpec agent_from_config(const json& config, const Limits& limits) {
  return parse_spec(config, limits, true);
}

AgentStepRequest parse_agent_step(const json& request, const AgentSpec& spec) {
  const Field r(request, "");
  detail::Collector col;  // every independent mistake, in the order of the checks
  col.check([&] {
    r.allow_only({"index", "control", "observation", "true_state", "time_budget_ms", "response"},
                 "an agent step");
  });
  const Model& model = spec.core.model;
  const int du = model.control_dim(), dy = model.obs_dim(), dx = model.state_dim();
  AgentStepRequest out;
  col.check([&] {
    if (auto i = r.optional("index")) out.index = i->integer(1, (1LL << 53));
  });
  col.check([&] {
    if (auto u = r.optional("control")) {
      out.input.control = u->vector<ControlVec>(du, "D_u = " + std::to_string(du));
    }
  });
  col.check([&] {
    if (auto y = r.optional("observation"); y && !y->value().is_null()) {
      out.input.observation = y->vector<ObsVec>(dy, "D_y = " + std::to_string(dy));
    }
  });
  col.check([&] {
    if (auto x = r.optional("true_state")) {
      out.true_state = x->vector<StateVec>(dx, "D_x = " + std::to_string(dx));
    }
  });
  col.check([&] {
    if (auto b = r.optional("time_budget_ms")) {
      const double v = b->number_in(0, kMaxBudgetMs);
      if (!(v > 0)) b->fail(codes::kOutOfRange, "time_budget_ms must be above zero");
      out.input.budget_ms = v;
    }
  });
  col.check([&] {
    if (auto p = r.optional("response")) {
      if (p->value().is_string()) {
        const std::string v = detail::choose(*p, {"compact", "full"}, "response");
        if (v == "full") out.parts = AgentResponseParts{true, true, true};
      } else {
        p->expect_object();
        p->allow_only({"plan", "filter", "time_ms"}, "the response options");
        if (auto f = p->optional("plan")) out.parts.plan = f->boolean();
        if (auto f = p->optional("filter")) out.parts.filter = f->boolean();
        if (auto f = p->optional("time_ms")) out.parts.time_ms = f->boolean();
      }
    }
  });
  col.finish();
  return out;
}

json agent_state_json(const AgentState& s) {
  json j = json::object();
  j["index"] = s.index;
  j["belief"] = s.belief;
  j["control"] = s.control;
  j["plan"] = s.plan;
  return j;
}

namespace {

// A state's numbers from an object with index, belief and control, and the
// plan's controls.
AgentState state_from(const json& j, const json& plan) {
  AgentState s;
  s.index = j.at("index").get<int64_t>();
  s.belief.mean = j.at("belief").at("mean").get<StateVec>();
  s.belief.cov = j.at("belief").at("cov").get<StateMat>();
  s.control = j.at("control").get<ControlVec>();
  s.plan = plan.get<Eigen::MatrixXd>();
  return s;
}

}  // namespace

AgentState agent_state_from_json(const json& j) { return state_from(j, j.at("plan")); }

AgentState agent_state_from_record(const json& record) {
  return state_from(record, record.at("plan").at("controls"));
}

namespace {

// JSON text starts with '{' (every stored value is an object); CBOR's map
// headers are 0xa0-0xbf.
bool stored_as_text(const std::string& stored) { return !stored.empty() && stored[0] == '{'; }

// Writes a CBOR value's JSON text as it is read (nlohmann's SAX events),
// byte for byte what dump() writes for the value: keys in their stored
// (sorted) order, numbers by the same shortest round-trip conversion, strings
// with the same escaping. Three to four times faster than building the
// value and dumping it (a paper step's record: 17 us against 60).
class JsonTextWriter {
 public:
  explicit JsonTextWriter(std::string& out) : out_(out) {}

  bool null() {
    value();
    out_ += "null";
    return true;
  }
  bool boolean(bool b) {
    value();
    out_ += b ? "true" : "false";
    return true;
  }
  bool number_integer(json::number_integer_t v) { return integer(v); }
  bool number_unsigned(json::number_unsigned_t v) { return integer(v); }
  bool number_float(json::number_float_t v, const std::string& /*text*/) {
    value();
    if (!std::isfinite(v)) {
      out_ += "null";  // as dump() writes it; agent_stored refuses such values
      return true;
    }
    std::array<char, 64> buf{};
    // dump()'s own conversion (grisu2, the shortest text that reads back
    // as the same double, ".0" on integral values).
    const char* end = nlohmann::detail::to_chars(buf.data(), buf.data() + buf.size(), v);
    out_.append(buf.data(), static_cast<std::size_t>(end - buf.data()));
    return true;
  }
  bool string(std::string& s) {
    value();
    text(s);
    return true;
  }
  bool binary(json::binary_t& /*b*/) { return false; }  // never stored
  bool start_object(std::size_t /*n*/) {
    value();
    out_ += '{';
    first_.push_back(true);
    return true;
  }
  bool key(std::string& k) {
    if (!first_.back()) out_ += ',';
    first_.back() = false;
    text(k);
    out_ += ':';
    after_key_ = true;
    return true;
  }
  bool end_object() {
    out_ += '}';
    first_.pop_back();
    return true;
  }
  bool start_array(std::size_t /*n*/) {
    value();
    out_ += '[';
    first_.push_back(true);
    return true;
  }
  bool end_array() {
    out_ += ']';
    first_.pop_back();
    return true;
  }
  bool parse_error(std::size_t /*at*/, const std::string& /*token*/,
                   const nlohmann::detail::exception& /*e*/) {
    return false;
  }

 private:
  // The separator before a value: none after a key or first in its
  // container, else a comma.
  void value() {
    if (after_key_) {
      after_key_ = false;
      return;
    }
    if (!first_.empty()) {
      if (!first_.back()) out_ += ',';
      first_.back() = false;
    }
  }
  template <class Int>
  bool integer(Int v) {
    value();
    std::array<char, 24> buf{};
    const auto r = std::to_chars(buf.data(), buf.data() + buf.size(), v);
    out_.append(buf.data(), static_cast<std::size_t>(r.ptr - buf.data()));
    return true;
  }
  // Printable ASCII without '"' and '\' as it is; anything else through
  // dump() itself (its escapes, invalid UTF-8 replaced as dump() does).
  void text(const std::string& s) {
    const bool plain = std::all_of(s.begin(), s.end(), [](char c) {
      const auto u = static_cast<unsigned char>(c);
      return u >= 0x20 && u < 0x7f && u != '"' && u != '\\';
    });
    if (plain) {
      out_ += '"';
      out_ += s;
      out_ += '"';
      return;
    }
    out_ += json(s).dump(-1, ' ', false, json::error_handler_t::replace);
  }

  std::string& out_;
  std::vector<bool> first_;
  bool after_key_ = false;
};

}  // namespace

std::string agent_stored(const json& value) {
  if (detail::has_non_finite(value)) {
    throw std::logic_error("non-finite number in a stored agent value");
  }
  std::string out;
  json::to_cbor(value, out);
  return out;
}

json agent_stored_json(const std::string& stored) {
  return stored_as_text(stored) ? json::parse(stored) : json::from_cbor(stored);
}

std::string agent_stored_text(const std::string& stored) {
  if (stored_as_text(stored)) return stored;
  std::string out;
  out.reserve(stored.size() * 2);
  JsonTextWriter writer(out);
  if (!json::sax_parse(stored, &writer, json::input_format_t::cbor)) {
    throw std::runtime_error("a stored agent value is neither JSON text nor CBOR");
  }
  return out;
}

json agent_created_json(const AgentSpec& spec, const AgentState& state, const PlanResult& plan) {
  json out = json::object();
  out["index"] = state.index;
  out["belief"] = state.belief;
  out["control"] = state.control;
  out["plan"] = plan_json(plan, WarmStrategy::kCold, spec.core.plan, false);
  check_finite(out, "/belief");
  return out;
}

json agent_created_record(const AgentSpec& spec, const AgentState& state, const PlanResult& plan) {
  json rec = json::object();
  rec["index"] = state.index;
  rec["belief"] = state.belief;
  rec["control"] = state.control;
  rec["plan"] = plan_json(plan, WarmStrategy::kCold, spec.core.plan, true);
  return rec;
}

json agent_step_json(const AgentSpec& spec, const AgentStepRequest& request,
                     const AgentStepResult& result, const AgentState& next) {
  json out = json::object();
  out["index"] = next.index;
  out["control"] = next.control;
  out["belief"] = next.belief;
  if (request.parts.plan) {
    out["plan"] = plan_json(result.plan, result.strategy, spec.core.plan, false);
  }
  if (request.parts.filter) {
    out["predicted"] = result.predicted;
    if (result.corrected) {
      out["innovation"] = result.correction.innovation;
      out["neg_log_evidence"] = result.correction.neg_log_evidence;
    } else {
      out["innovation"] = nullptr;
      out["neg_log_evidence"] = nullptr;
    }
  }
  if (request.parts.time_ms) {
    json t = json::object();
    t["filter"] = result.filter_ms;
    t["plan"] = result.plan_ms;
    t["total"] = result.total_ms;
    out["time_ms"] = std::move(t);
  }
  check_finite(out, result.corrected ? "/observation" : "/control");
  return out;
}

json agent_step_record(const AgentSpec& spec, const AgentStepRequest& request,
                       const AgentStepResult& result, const AgentState& next) {
  json rec = json::object();
  rec["index"] = next.index;
  rec["applied_control"] = result.applied;
  if (request.input.observation) {
    rec["observation"] = *request.input.observation;
  } else {
    rec["observation"] = nullptr;
  }
  if (request.true_state) rec["true_state"] = *request.true_state;
  rec["predicted"] = result.predicted;
  rec["belief"] = next.belief;
  rec["control"] = next.control;
  if (result.corrected) {
    rec["innovation"] = result.correction.innovation;
    rec["neg_log_evidence"] = result.correction.neg_log_evidence;
  }
  rec["plan"] = plan_json(result.plan, result.strategy, spec.core.plan, true);
  json t = json::object();
  t["filter"] = result.filter_ms;
  t["plan"] = result.plan_ms;
  t["total"] = result.total_ms;
  rec["time_ms"] = std::move(t);
  return rec;
}

void agent_step_failure(const Status& st, const PlanResult& plan,
                        const AgentStepRequest& request) {
  if (st.field == "observation" || st.field == "control") {
    detail::core_failure(st, "/" + st.field, "the filter step failed");
  }
  if (st.code == Code::kCancelled) detail::core_failure(st, "", "no plan");
  detail::reject(codes::kPlanFailed,
                 std::string("no usable plan from the new belief (solver status ") +
                     solver_status_name(plan.solver_status) + "): " + st.message,
                 request.input.observation ? "/observation" : "/control");
}

}  // namespace efeplan::api
