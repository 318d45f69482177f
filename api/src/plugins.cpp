#include "plugins.hpp"

#include <algorithm>
#include <cmath>
#include <set>
#include <string>

#include "efeplan/optimizer.hpp"
#include "wire.hpp"

namespace efeplan::api::detail {

namespace {

std::string num(double v) { return json(v).dump(); }

const char* kind_name(ParamSpec::Kind k) {
  switch (k) {
    case ParamSpec::Kind::kNumber: return "number";
    case ParamSpec::Kind::kInteger: return "integer";
    case ParamSpec::Kind::kBool: return "boolean";
    case ParamSpec::Kind::kChoice: return "choice";
    case ParamSpec::Kind::kPoint: return "point";
    case ParamSpec::Kind::kPoints: return "points";
    case ParamSpec::Kind::kIndices: return "indices";
  }
  return "number";
}

double bounded_number(const Field& f, const ParamSpec& spec) {
  const double v = f.number();
  const bool below = spec.min_exclusive ? !(v > spec.min) : v < spec.min;
  if (below || v > spec.max) {
    std::string range;
    if (std::isfinite(spec.min)) range += std::string(spec.min_exclusive ? "> " : ">= ") + num(spec.min);
    if (std::isfinite(spec.max)) range += (range.empty() ? "<= " : " and <= ") + num(spec.max);
    f.fail(codes::kOutOfRange, spec.name + " must be " + range + ", got " + num(v));
  }
  return v;
}

ParamValue point(const Field& f, int dim) {
  ParamValue v;
  v.dim = dim;
  const std::vector<Field> xs = f.elements(static_cast<std::size_t>(dim),
                                           static_cast<std::size_t>(dim),
                                           std::to_string(dim) + " coordinates");
  for (const Field& x : xs) v.values.push_back(x.number());
  return v;
}

// The read groups' indices given in the request (empty: the default).
std::vector<std::vector<int>> parse_reads(const Field& f, const SensorType& type, int dx) {
  std::vector<std::vector<int>> out;
  for (const SensorReadGroup& g : type.reads) {
    std::vector<int> idx;
    if (auto fi = f.optional(g.param)) {
      const std::vector<Field> es =
          fi->elements(static_cast<std::size_t>(g.dim), static_cast<std::size_t>(g.dim),
                       std::to_string(g.dim) + " state indices");
      std::set<int> seen;
      for (std::size_t k = 0; k < es.size(); ++k) {
        const int i = static_cast<int>(es[k].integer(0, dx - 1));
        if (!seen.insert(i).second) {
          es[k].fail(codes::kDuplicateValue, "state index " + std::to_string(i) + " is given twice");
        }
        idx.push_back(i);
      }
    }
    out.push_back(std::move(idx));
  }
  return out;
}

// A sensor type's outputs as data, for clients that lay out R and the goal
// from capabilities: the names of y's components (the type's "outputs" text
// without its "(angle)" marks) and which are angles, from the type built with
// its defaults and examples. A type whose stations are a list gives the
// outputs of one station ("per_station": y repeats them per station).
json sensor_output_json(const SensorType& t) {
  ParamMap p;
  bool per_station = false;
  for (const ParamSpec& s : t.params) {
    const std::vector<double>& v = s.default_value.empty() ? s.example : s.default_value;
    if (v.empty()) continue;
    ParamValue pv;
    pv.values = v;
    if (s.kind == ParamSpec::Kind::kPoints && s.dim > 0) {
      per_station = true;
      pv.dim = s.dim;
      pv.count = static_cast<int>(v.size()) / s.dim;
    } else if (s.kind == ParamSpec::Kind::kPoint || s.kind == ParamSpec::Kind::kIndices) {
      pv.dim = static_cast<int>(v.size());
    }
    p[s.name] = pv;
  }
  std::shared_ptr<const SensorModel> m;
  if (t.create == nullptr || !t.create(p, m).ok() || !m) return nullptr;
  const int stations = per_station ? std::max(1, m->num_stations()) : 1;
  const int per = m->dim() / stations;
  std::vector<std::string> words;
  std::size_t at = 0;
  while (at <= t.outputs.size()) {
    const std::size_t comma = t.outputs.find(", ", at);
    std::string w = t.outputs.substr(at, comma == std::string::npos ? std::string::npos : comma - at);
    if (const std::size_t a = w.find(" (angle)"); a != std::string::npos) w.erase(a);
    if (per_station && w.size() > 2 && w.compare(w.size() - 2, 2, "_1") == 0) w.erase(w.size() - 2);
    words.push_back(w);
    if (comma == std::string::npos) break;
    at = comma + 2;
  }
  json names = json::array();
  json angles = json::array();
  for (int i = 0; i < per; ++i) {
    const bool named = static_cast<int>(words.size()) >= per && words[static_cast<std::size_t>(i)] != "...";
    names.push_back(named ? words[static_cast<std::size_t>(i)] : "y" + std::to_string(i + 1));
    angles.push_back(((m->angle_mask() >> i) & 1U) != 0U);
  }
  return {{"names", std::move(names)}, {"angles", std::move(angles)}, {"per_station", per_station}};
}

}  // namespace

std::string choose(const Field& f, const std::vector<std::string>& names, std::string_view what) {
  const std::string s = f.string();
  std::string allowed;
  for (const std::string& n : names) {
    if (s == n) return s;
    allowed += (allowed.empty() ? "" : ", ") + n;
  }
  f.fail(codes::kUnknownValue,
         "unknown " + std::string(what) + " '" + s + "'; expected one of " + allowed);
}

ParamValue parse_param(const Field& f, const ParamSpec& spec) {
  ParamValue v;
  switch (spec.kind) {
    case ParamSpec::Kind::kNumber:
      v.values = {bounded_number(f, spec)};
      break;
    case ParamSpec::Kind::kInteger: {
      const auto lo = std::isfinite(spec.min) ? static_cast<long long>(spec.min) : -(1LL << 53);
      const auto hi = std::isfinite(spec.max) ? static_cast<long long>(spec.max) : (1LL << 53);
      v.values = {static_cast<double>(f.integer(lo, hi))};
      break;
    }
    case ParamSpec::Kind::kBool:
      v.values = {f.boolean() ? 1.0 : 0.0};
      break;
    case ParamSpec::Kind::kChoice: {
      const std::string s = choose(f, spec.choices, spec.name);
      for (std::size_t i = 0; i < spec.choices.size(); ++i) {
        if (spec.choices[i] == s) v.values = {static_cast<double>(i)};
      }
      break;
    }
    case ParamSpec::Kind::kPoint:
      v = point(f, spec.dim);
      break;
    case ParamSpec::Kind::kPoints: {
      v.dim = spec.dim;
      const std::vector<Field> ps = f.elements(static_cast<std::size_t>(spec.min_count),
                                               static_cast<std::size_t>(spec.max_count),
                                               spec.name);
      v.count = static_cast<int>(ps.size());
      for (const Field& p : ps) {
        const ParamValue one = point(p, spec.dim);
        v.values.insert(v.values.end(), one.values.begin(), one.values.end());
      }
      break;
    }
    case ParamSpec::Kind::kIndices: {
      const std::vector<Field> es = f.elements(static_cast<std::size_t>(spec.dim),
                                               static_cast<std::size_t>(spec.dim), spec.name);
      for (const Field& e : es) v.values.push_back(static_cast<double>(e.integer(0, kMaxState - 1)));
      v.dim = spec.dim;
      break;
    }
  }
  return v;
}

json param_json(const ParamSpec& spec, const ParamValue& v) {
  switch (spec.kind) {
    case ParamSpec::Kind::kNumber:
      return v.number();
    case ParamSpec::Kind::kInteger:
      return static_cast<long long>(v.number());
    case ParamSpec::Kind::kBool:
      return v.number() != 0.0;
    case ParamSpec::Kind::kChoice: {
      const auto i = static_cast<std::size_t>(v.number());
      return i < spec.choices.size() ? json(spec.choices[i]) : json(nullptr);
    }
    case ParamSpec::Kind::kPoint:
    case ParamSpec::Kind::kIndices: {
      json a = json::array();
      for (double x : v.values) {
        if (spec.kind == ParamSpec::Kind::kIndices) {
          a.push_back(static_cast<int>(x));
        } else {
          a.push_back(x);
        }
      }
      return a;
    }
    case ParamSpec::Kind::kPoints: {
      json a = json::array();
      for (int i = 0; i < v.count; ++i) {
        json p = json::array();
        for (int k = 0; k < v.dim; ++k) p.push_back(v.row(i)[k]);
        a.push_back(std::move(p));
      }
      return a;
    }
  }
  return nullptr;
}

json param_schema(const ParamSpec& spec) {
  json s = json::object();
  s["description"] = spec.description;
  auto bounds = [&](json& t) {
    if (std::isfinite(spec.min)) {
      t["minimum"] = spec.min;
      if (spec.min_exclusive) t["exclusiveMinimum"] = true;  // OpenAPI 3.0's boolean form
    }
    if (std::isfinite(spec.max)) t["maximum"] = spec.max;
  };
  switch (spec.kind) {
    case ParamSpec::Kind::kNumber:
      s["type"] = "number";
      bounds(s);
      break;
    case ParamSpec::Kind::kInteger:
      s["type"] = "integer";
      bounds(s);
      break;
    case ParamSpec::Kind::kBool:
      s["type"] = "boolean";
      break;
    case ParamSpec::Kind::kChoice:
      s["type"] = "string";
      s["enum"] = spec.choices;
      break;
    case ParamSpec::Kind::kPoint:
      s["type"] = "array";
      s["items"] = {{"type", "number"}};
      s["minItems"] = s["maxItems"] = spec.dim;
      break;
    case ParamSpec::Kind::kIndices:
      s["type"] = "array";
      s["items"] = {{"type", "integer"}, {"minimum", 0}};
      s["minItems"] = s["maxItems"] = spec.dim;
      break;
    case ParamSpec::Kind::kPoints:
      s["type"] = "array";
      s["items"] = {{"type", "array"},
                    {"items", {{"type", "number"}}},
                    {"minItems", spec.dim},
                    {"maxItems", spec.dim}};
      s["minItems"] = spec.min_count;
      s["maxItems"] = spec.max_count;
      break;
  }
  if (!spec.default_value.empty()) {
    ParamValue d;
    d.values = spec.default_value;
    d.dim = static_cast<int>(spec.default_value.size());
    s["default"] = param_json(spec, d);
  }
  return s;
}

// ------------------------------------------------------------------ sensors

void parse_sensor(const Field& f, Model& model) {
  f.expect_object();
  std::vector<std::string> names;
  for (const SensorType* t : sensor_types()) names.push_back(t->name);
  const Field ft = f.required("type");
  const std::string name = choose(ft, names, "sensor type");
  const SensorType& type = *find_sensor_type(name);
  std::vector<std::string_view> allowed = {"type", "R"};
  if (type.has_min_range) allowed.emplace_back("min_range");
  for (const SensorReadGroup& g : type.reads) allowed.emplace_back(g.param);
  for (const ParamSpec& p : type.params) allowed.emplace_back(p.name);
  f.allow_only(allowed, "this sensor");
  ParamMap params;
  for (const ParamSpec& p : type.params) {
    if (auto fp = f.optional(p.name)) {
      params[p.name] = parse_param(*fp, p);
    } else if (p.required) {
      reject(codes::kMissingField, "missing required field '" + p.name + "' (" + p.description + ")",
             f.path_to(p.name));
    }
  }
  if (auto r = f.optional("min_range")) params["min_range"] = ParamValue{{r->positive()}, 1, 1};
  const int dx = model.dynamics.state_dim();
  const auto reads = parse_reads(f, type, dx);
  const Status st =
      Sensor::make(name, params, reads, model.dynamics.layout, dx, &model.dynamics.A, model.sensor);
  if (!st.ok()) {
    core_failure(st, st.field.empty() ? f.path() : f.path_to(st.field), "invalid sensor");
  }
  const int dy = model.sensor.dim();
  model.R = obs_covariance(f.required("R"), dy,
                           "D_y = " + std::to_string(dy) + " for a " + name + " sensor");
}

json sensor_json(const Model& model) {
  const Sensor& s = model.sensor;
  const SensorType& type = s.type();
  json j = json::object();
  j["type"] = type.name;
  for (const ParamSpec& p : type.params) {
    if (const ParamValue* v = find_param(s.params(), p.name)) j[p.name] = param_json(p, *v);
  }
  // Read indices only where they differ from the defaults, so the canonical
  // form of a model that did not give them stays as it was.
  Sensor defaults;
  const bool have_defaults =
      Sensor::make(type.name, s.params(), {}, model.dynamics.layout, model.dynamics.state_dim(),
                   nullptr, defaults)
          .ok();
  for (std::size_t g = 0; g < type.reads.size(); ++g) {
    if (!have_defaults || defaults.read_groups()[g] != s.read_groups()[g]) {
      j[type.reads[g].param] = s.read_groups()[g];
    }
  }
  j["R"] = model.R;
  if (type.has_min_range) j["min_range"] = s.min_range();
  return j;
}

// ------------------------------------------------------------ approximations

Approximation parse_approximation(const Field& f) {
  std::vector<std::string> names;
  for (const ApproximationType* t : approximation_types()) names.push_back(t->name);
  Approximation a;
  (void)Approximation::find(choose(f, names, "approximation"), a);
  return a;
}

std::vector<std::string> rule_param_keys() {
  std::vector<std::string> keys;
  for (const ApproximationType* t : approximation_types()) {
    if (!t->params_key.empty()) keys.push_back(t->params_key);
  }
  return keys;
}

UtParams parse_rule_params(const Field& f, Approximation a, const Model& model) {
  const ApproximationType& t = *a.type();
  std::vector<std::string_view> allowed;
  for (const ParamSpec& p : t.params) allowed.emplace_back(p.name);
  f.allow_only(allowed, t.params_key);
  UtParams out;
  for (const ParamSpec& p : t.params) {
    if (auto fp = f.optional(p.name)) (void)set_rule_param(out, p.name, parse_param(*fp, p).number());
  }
  const Status st = t.rule->validate(out, model.sensor, model.state_dim());
  if (!st.ok()) {
    // A parameter the rule refuses for this model (the UT's kappa against
    // D_x, GH's point count against the read components) is out of range.
    if (!st.field.empty() && st.code == Code::kInvalidArgument) {
      reject(codes::kOutOfRange, st.message, f.path_to(st.field));
    }
    core_failure(st, st.field.empty() ? f.path() : f.path_to(st.field),
                 "invalid " + t.params_key);
  }
  return out;
}

UtParams read_rule_block(const Field& owner, Approximation a, const Model& model,
                         std::string_view prefix) {
  const ApproximationType& t = *a.type();
  for (const ApproximationType* other : approximation_types()) {
    if (other == &t || other->params_key.empty()) continue;
    const std::string key = std::string(prefix) + other->params_key;
    if (owner.has(key)) {
      reject(codes::kUnknownField,
             "'" + key + "' applies to " + std::string(prefix.empty() ? "approximation " : "filter ") +
                 other->name + " only",
             owner.path_to(key));
    }
  }
  UtParams p;
  if (t.params_key.empty()) return p;
  if (auto fb = owner.optional(std::string(prefix) + t.params_key)) {
    return parse_rule_params(*fb, a, model);
  }
  // Defaults, still checked against this model (GH's point count).
  const Status st = t.rule->validate(p, model.sensor, model.state_dim());
  if (!st.ok()) core_failure(st, owner.path(), "invalid " + t.name + " defaults");
  return p;
}

void write_rule_params(json& j, Approximation a, const UtParams& p, std::string_view prefix) {
  const ApproximationType* t = a.type();
  if (t == nullptr || t->params_key.empty()) return;
  json block = json::object();
  for (const ParamSpec& s : t->params) {
    double v = 0;
    if (!get_rule_param(p, s.name, v)) continue;
    ParamValue pv;
    pv.values = {v};
    block[s.name] = param_json(s, pv);
  }
  j[std::string(prefix) + t->params_key] = std::move(block);
}

// -------------------------------------------------------------- capabilities

json capabilities() {
  json out = json::object();
  json sensors = json::array();
  for (const SensorType* t : sensor_types()) {
    json s = json::object();
    s["name"] = t->name;
    s["description"] = t->description;
    s["outputs"] = t->outputs;
    json reads = json::array();
    for (const SensorReadGroup& g : t->reads) {
      reads.push_back({{"name", g.name},
                       {"parameter", g.param},
                       {"dim", g.dim},
                       {"description", g.description}});
    }
    s["reads"] = std::move(reads);
    json params = json::array();
    for (const ParamSpec& p : t->params) {
      params.push_back({{"name", p.name},
                        {"kind", kind_name(p.kind)},
                        {"required", p.required},
                        {"schema", param_schema(p)},
                        {"description", p.description}});
    }
    s["parameters"] = std::move(params);
    s["min_range"] = t->has_min_range;
    // The output dimension and angle outputs of the type with its default or
    // example parameters (beacons: per station).
    s["output"] = sensor_output_json(*t);
    sensors.push_back(std::move(s));
  }
  out["sensors"] = std::move(sensors);

  json presets = json::array();
  for (const DynamicsPreset& p : dynamics_presets()) {
    const LinearDynamics d = p.build(p.default_dt, std::vector<double>(static_cast<std::size_t>(p.axes), p.default_sigma));
    json e = json::object();
    e["name"] = p.name;
    e["description"] = p.description;
    e["parameters"] = json::array(
        {{{"name", "dt"},
          {"kind", "number"},
          {"schema",
           {{"type", "number"}, {"minimum", 0}, {"exclusiveMinimum", true}, {"default", p.default_dt}}},
          {"description", "time step"}},
         {{"name", "sigma"},
          {"kind", "point"},
          {"schema",
           {{"type", "array"},
            {"items", {{"type", "number"}, {"minimum", 0}}},
            {"minItems", p.axes},
            {"maxItems", p.axes},
            {"default", std::vector<double>(static_cast<std::size_t>(p.axes), p.default_sigma)}}},
          {"description", "process noise scale per axis"}}});
    e["state"] = {{"dim", d.state_dim()},
                  {"position_indices", d.layout.position},
                  {"velocity_indices", d.layout.velocity}};
    e["control_dim"] = d.control_dim();
    e["expanded"] = d;  // A, B, Q at the default dt and sigma
    presets.push_back(std::move(e));
  }
  out["dynamics_presets"] = std::move(presets);

  json approx = json::array();
  for (const ApproximationType* t : approximation_types()) {
    json a = json::object();
    a["name"] = t->name;
    a["description"] = t->description;
    a["parameters_key"] = t->params_key.empty() ? json(nullptr) : json(t->params_key);
    json params = json::array();
    for (const ParamSpec& p : t->params) {
      params.push_back({{"name", p.name},
                        {"kind", kind_name(p.kind)},
                        {"schema", param_schema(p)},
                        {"description", p.description}});
    }
    a["parameters"] = std::move(params);
    approx.push_back(std::move(a));
  }
  out["approximations"] = std::move(approx);

  json agents = json::array();
  for (const AgentPreset& a : agent_presets()) {
    agents.push_back({{"name", a.name}, {"description", a.description}, {"objective", a.make(4)}});
  }
  out["agents"] = std::move(agents);

  json algos = json::array();
  for (const AlgorithmInfo& a : algorithms()) {
    algos.push_back({{"name", a.wire_name}, {"description", a.description}});
  }
  out["algorithms"] = std::move(algos);
  out["strategies"] = json::array(
      {{{"name", "auto"},
        {"description", "several starts, screening, full local solves of the best, second-order "
                        "check with escapes (the default)"}},
       {{"name", "single"}, {"description", "one local solve from the initial controls"}}});
  out["constraint_kinds"] = json::array();
  return out;
}

}  // namespace efeplan::api::detail
