// The parts of the OpenAPI document that the registries write: nothing in
// api/openapi.json lists a sensor, a preset, an approximation, an agent or an
// algorithm by name.
#include <string>

#include "efeplan/optimizer.hpp"
#include "plugins.hpp"

namespace efeplan::api::detail {

namespace {

std::string schema_name(const std::string& wire) {
  std::string out;
  bool up = true;
  for (char c : wire) {
    if (c == '_') {
      up = true;
      continue;
    }
    out += up ? static_cast<char>(std::toupper(static_cast<unsigned char>(c))) : c;
    up = false;
  }
  return out;
}

json schema_ref(const std::string& name) { return {{"$ref", "#/components/schemas/" + name}}; }

}  // namespace

void add_registries(json& doc) {
  json& s = doc["components"]["schemas"];

  // Sensors: one schema each, discriminated by type.
  json one_of = json::array();
  json mapping = json::object();
  for (const SensorType* t : sensor_types()) {
    const std::string name = schema_name(t->name) + "Sensor";
    json sch = json::object();
    sch["type"] = "object";
    sch["additionalProperties"] = false;
    sch["description"] = t->description + ". Outputs: " + t->outputs + ".";
    json props = json::object();
    props["type"] = {{"type", "string"}, {"enum", json::array({t->name})}};
    props["R"] = {{"allOf", json::array({schema_ref("Matrix")})},
                  {"description", "D_y x D_y measurement noise covariance (SPD)"}};
    json required = json::array({"type", "R"});
    if (t->has_min_range) {
      props["min_range"] = {{"type", "number"},
                            {"minimum", 0},
                            {"exclusiveMinimum", true},
                            {"default", 1e-9},
                            {"description",
                             "Below this distance to a station the sensor's derivatives are "
                             "not defined (422 singular_sensor)"}};
    }
    for (const SensorReadGroup& g : t->reads) {
      props[g.param] = {{"type", "array"},
                        {"items", {{"type", "integer"}, {"minimum", 0}}},
                        {"minItems", g.dim},
                        {"maxItems", g.dim},
                        {"description", g.description +
                                            "; default from the dynamics preset's layout, else "
                                            "consecutive from x1 (position, then velocity)"}};
    }
    for (const ParamSpec& p : t->params) {
      props[p.name] = param_schema(p);
      if (p.required) required.push_back(p.name);
    }
    sch["properties"] = std::move(props);
    sch["required"] = std::move(required);
    s[name] = std::move(sch);
    one_of.push_back(schema_ref(name));
    mapping[t->name] = "#/components/schemas/" + name;
  }
  s["Sensor"] = {{"description",
                  "A sensor of the registry (GET /v1/capabilities lists them with their "
                  "parameters). R is the D_y x D_y measurement noise covariance (SPD)."},
                 {"oneOf", std::move(one_of)},
                 {"discriminator", {{"propertyName", "type"}, {"mapping", std::move(mapping)}}}};

  // Dynamics presets.
  json presets = json::array();
  std::string pdesc;
  int max_axes = 0, min_axes = 1 << 20;
  for (const DynamicsPreset& p : dynamics_presets()) {
    presets.push_back(p.name);
    pdesc += (pdesc.empty() ? "" : "; ") + p.name + ": " + p.description;
    max_axes = std::max(max_axes, p.axes);
    min_axes = std::min(min_axes, p.axes);
  }
  json& dp = s["DynamicsPreset"];
  dp["description"] = pdesc + ". sigma has one entry per axis; Q is built with sigma_i^2.";
  dp["properties"]["preset"]["enum"] = std::move(presets);
  dp["properties"]["sigma"]["minItems"] = min_axes;
  dp["properties"]["sigma"]["maxItems"] = max_axes;
  dp["properties"]["sigma"].erase("default");

  // Approximations and their parameter blocks.
  json names = json::array();
  std::string adesc;
  for (const ApproximationType* t : approximation_types()) {
    names.push_back(t->name);
    adesc += (adesc.empty() ? "" : "; ") + t->name + ": " + t->description;
  }
  s["Approximation"] = {{"type", "string"}, {"enum", names}, {"description", adesc}};
  json blocks = json::object();  // key -> schema name
  for (const ApproximationType* t : approximation_types()) {
    if (t->params_key.empty()) continue;
    const std::string name = schema_name(t->params_key) + "Params";
    json sch = json::object();
    sch["type"] = "object";
    sch["additionalProperties"] = false;
    sch["description"] = "Parameters of " + t->name + " (" + t->description + ")";
    json props = json::object();
    for (const ParamSpec& p : t->params) props[p.name] = param_schema(p);
    sch["properties"] = std::move(props);
    s[name] = std::move(sch);
    blocks[t->params_key] = name;
  }
  auto add_blocks = [&](json& properties, const std::string& prefix) {
    for (const auto& [key, name] : blocks.items()) {
      properties[prefix + key] = schema_ref(name.get<std::string>());
    }
  };
  add_blocks(s["ObjectiveExplicit"]["properties"], "");
  add_blocks(s["ObjectiveAgent"]["properties"], "");
  add_blocks(s["FilterRequest"]["properties"], "");
  add_blocks(s["LandscapeObjective"]["oneOf"][1]["properties"], "");
  add_blocks(s["AgentSpec"]["oneOf"][1]["properties"], "filter_");
  if (s.contains("AgentCreateRequest")) add_blocks(s["AgentCreateRequest"]["properties"], "filter_");
  if (s.contains("MomentsRequest")) add_blocks(s["MomentsRequest"]["properties"], "");

  // Agents.
  json agents = json::array(), efe_agents = json::array();
  std::string gdesc;
  for (const AgentPreset& a : agent_presets()) {
    agents.push_back(a.name);
    if (a.make(4).kind == Objective::Kind::kEfe) efe_agents.push_back(a.name);
    gdesc += (gdesc.empty() ? "" : "; ") + a.name + ": " + a.description;
  }
  s["ObjectiveAgent"]["properties"]["agent"]["enum"] = agents;
  s["ObjectiveAgent"]["description"] =
      "Shorthand for an agent of the table (" + gdesc +
      "). A rule's parameter block applies to its agent only; `cost_matrix` and `goal_state` to "
      "MPC only, whose goal_state defaults to the goal's state when the goal is given as "
      "{state, cov}.";
  s["AgentSpec"]["oneOf"][0]["enum"] = agents;
  s["LandscapeObjective"]["oneOf"][0]["enum"] = efe_agents;
  s["LandscapeObjective"]["oneOf"][1]["properties"]["agent"]["enum"] = efe_agents;

  // Algorithms.
  json algos = json::array();
  for (const AlgorithmInfo& a : algorithms()) algos.push_back(a.wire_name);
  s["SolverOptions"]["properties"]["algorithm"]["enum"] = std::move(algos);
}

}  // namespace efeplan::api::detail
