// The api side of the plug-in registries: requests' sensor and
// approximation fields parsed, validated and written back from the
// declarations in the sensor and approximation files (params.hpp), the
// OpenAPI schemas built from them, and GET /v1/capabilities.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "efeplan/approximation.hpp"
#include "efeplan/efe.hpp"
#include "field.hpp"

namespace efeplan::api::detail {

// One declared parameter from a request field (422 with its pointer).
ParamValue parse_param(const Field& f, const ParamSpec& spec);
// Its canonical JSON.
json param_json(const ParamSpec& spec, const ParamValue& v);
// Its JSON Schema (for the OpenAPI document and capabilities).
json param_schema(const ParamSpec& spec);

// One of `names` (422 unknown_value listing them).
std::string choose(const Field& f, const std::vector<std::string>& names, std::string_view what);

// model.sensor: type, its parameters, R, min_range and the read indices.
void parse_sensor(const Field& f, Model& model);
json sensor_json(const Model& model);

// An approximation by name, and the parameter block of its rule ("ut",
// "ckf", "gh") read into UtParams.
Approximation parse_approximation(const Field& f);
UtParams parse_rule_params(const Field& f, Approximation a, const Model& model);
// Writes the rule's parameter block into j under its key (if it has one).
void write_rule_params(json& j, Approximation a, const UtParams& p, std::string_view prefix = "");
// The request keys of every rule's parameter block ("ut", "ckf", "gh").
std::vector<std::string> rule_param_keys();
// Reads `prefix + key` of the chosen rule from `owner` (and rejects another
// rule's block with a message naming the rule it belongs to).
UtParams read_rule_block(const Field& owner, Approximation a, const Model& model,
                         std::string_view prefix = "");

// GET /v1/capabilities.
json capabilities();

// The OpenAPI document's schemas that come from the registries: one Sensor
// schema per sensor type, the dynamics presets, the approximation, agent and
// algorithm enums, and every rule's parameter block wherever requests take
// one.
void add_registries(json& doc);

}  // namespace efeplan::api::detail
