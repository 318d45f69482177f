// Every validation rule, table-driven through the endpoint functions: a valid
// base request, a few edits that break one rule, and the status, code and
// JSON pointer the failure must carry.
#include <cmath>
#include <limits>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "api_test_support.hpp"

namespace {

using namespace efeplan_api_test;
namespace api = efeplan::api;

enum class Endpoint { kFilter, kEfe, kPlan, kLandscape, kRun };

struct Edit {
  std::string pointer;
  std::optional<json> value;  // nullopt: remove the field
};
Edit set(std::string p, json v) { return {std::move(p), std::move(v)}; }
Edit del(std::string p) { return {std::move(p), std::nullopt}; }

struct Case {
  std::string name;
  Endpoint endpoint;
  std::vector<Edit> edits;
  std::string code;
  std::string path;
  int status = 422;
};

json base_request(Endpoint e) {
  switch (e) {
    case Endpoint::kFilter:
      return filter_request();
    case Endpoint::kEfe:
      return efe_request();
    case Endpoint::kPlan:
      return plan_request();
    case Endpoint::kLandscape:
      return landscape_request();
    case Endpoint::kRun:
      return run_request();
  }
  return json::object();
}

void apply(json& j, const Edit& e) {
  const json::json_pointer p(e.pointer);
  if (e.value) {
    j[p] = *e.value;
  } else {
    j[p.parent_pointer()].erase(p.back());
  }
}

// The endpoint's response (a run's normalised config).
json call(Endpoint e, const json& request) {
  const Limits limits;
  switch (e) {
    case Endpoint::kFilter:
      return api::filter(request, limits);
    case Endpoint::kEfe:
      return api::efe(request, limits);
    case Endpoint::kPlan:
      return api::plan(request, limits);
    case Endpoint::kLandscape:
      return api::landscape(request, limits);
    case Endpoint::kRun:
      return api::parse_run(request, limits).config;
  }
  return json();
}

json mat(int n, double diag) {
  json m = json::array();
  for (int i = 0; i < n; ++i) {
    json row = json::array();
    for (int k = 0; k < n; ++k) row.push_back(i == k ? diag : 0.0);
    m.push_back(row);
  }
  return m;
}

json rows(int n, json row) {
  json m = json::array();
  for (int i = 0; i < n; ++i) m.push_back(row);
  return m;
}

const double kNaN = std::numeric_limits<double>::quiet_NaN();
const double kInf = std::numeric_limits<double>::infinity();

json explicit_dyn() { return explicit_model()["dynamics"]; }

json full_scenario() {
  json s = json::object();
  s["model"] = explicit_model();
  s["initial_state"] = json::array({0, -1, 0, 0});
  s["initial_belief"] = paper_belief();
  s["goal"] = paper_goal();
  s["horizon"] = 3;
  s["steps"] = 3;
  return s;
}

std::vector<Case> cases_0() {
  using E = Endpoint;
  const json one = json::parse("[[1]]");
  (void)one;
  return {
      // --- missing_field ---
      {"efe_no_model", E::kEfe, {del("/model")}, "missing_field", "/model"},
      {"efe_no_dynamics", E::kEfe, {del("/model/dynamics")}, "missing_field", "/model/dynamics"},
      {"efe_no_sensor", E::kEfe, {del("/model/sensor")}, "missing_field", "/model/sensor"},
      {"efe_no_sensor_type",
       E::kEfe,
       {del("/model/sensor/type")},
       "missing_field",
       "/model/sensor/type"},
      {"efe_no_R", E::kEfe, {del("/model/sensor/R")}, "missing_field", "/model/sensor/R"},
      {"efe_no_station",
       E::kEfe,
       {del("/model/sensor/station")},
       "missing_field",
       "/model/sensor/station"},
      {"efe_no_stations",
       E::kEfe,
       {set("/model/sensor", json::parse(R"({"type": "beacons", "R": [[1]]})"))},
       "missing_field",
       "/model/sensor/stations"},
      {"efe_no_B",
       E::kEfe,
       {set("/model/dynamics", explicit_dyn()), del("/model/dynamics/B")},
       "missing_field",
       "/model/dynamics/B"},
      {"efe_no_belief", E::kEfe, {del("/belief")}, "missing_field", "/belief"},
      {"efe_no_belief_mean", E::kEfe, {del("/belief/mean")}, "missing_field", "/belief/mean"},
      {"efe_no_belief_cov", E::kEfe, {del("/belief/cov")}, "missing_field", "/belief/cov"},
      {"efe_goal_neither", E::kEfe, {del("/goal/state")}, "missing_field", "/goal/mean"},
      {"efe_no_goal_cov", E::kEfe, {del("/goal/cov")}, "missing_field", "/goal/cov"},
      {"efe_objective_empty",
       E::kEfe,
       {set("/objective", json::object())},
       "missing_field",
       "/objective/approximation"},
      {"efe_no_objective", E::kEfe, {del("/objective")}, "missing_field", "/objective"},
      {"efe_no_controls", E::kEfe, {del("/controls")}, "missing_field", "/controls"},
      {"plan_no_horizon", E::kPlan, {del("/horizon")}, "missing_field", "/horizon"},
      {"plan_mpc_no_goal_state",
       E::kPlan,
       {set("/goal", json::parse(R"({"mean": [1, 1.57], "cov": [[0.5, 0], [0, 0.5]]})")),
        set("/objective", json::parse(R"({"agent": "MPC"})"))},
       "missing_field",
       "/objective/goal_state"},
      {"plan_bounds_no_upper",
       E::kPlan,
       {del("/control_bounds/upper")},
       "missing_field",
       "/control_bounds/upper"},
      {"filter_no_approximation",
       E::kFilter,
       {del("/approximation")},
       "missing_field",
       "/approximation"},
      {"filter_no_control", E::kFilter, {del("/control")}, "missing_field", "/control"},
      {"filter_no_observation", E::kFilter, {del("/observation")}, "missing_field", "/observation"},
      {"filter_step_no_observation",
       E::kFilter,
       {del("/control"), del("/observation"),
        set("/steps", json::parse(R"([{"control": [0, 0]}])"))},
       "missing_field",
       "/steps/0/observation"},
      {"landscape_no_x", E::kLandscape, {del("/x")}, "missing_field", "/x"},
      {"landscape_no_n", E::kLandscape, {del("/y/n")}, "missing_field", "/y/n"},
      {"landscape_no_cov", E::kLandscape, {del("/cov")}, "missing_field", "/cov"},
      {"landscape_object_no_name",
       E::kLandscape,
       {set("/objectives", json::parse(R"([{"approximation": "ET2"}])"))},
       "missing_field",
       "/objectives/0/name"},
      {"run_no_preset_no_scenario",
       E::kRun,
       {del("/preset"), del("/scenario")},
       "missing_field",
       "/scenario"},
      {"run_no_preset_partial_scenario",
       E::kRun,
       {del("/preset")},
       "missing_field",
       "/scenario/model"},
      {"run_no_preset_no_horizon",
       E::kRun,
       {del("/preset"), set("/scenario", full_scenario()), del("/scenario/horizon")},
       "missing_field",
       "/scenario/horizon"},
      {"run_no_preset_no_agents",
       E::kRun,
       {del("/preset"), set("/scenario", full_scenario()), del("/agents")},
       "missing_field",
       "/agents"},
      {"run_mpc_without_goal_state",
       E::kRun,
       {del("/preset"), set("/scenario", full_scenario()),
        set("/scenario/goal", json::parse(R"({"mean": [1, 1.57], "cov": [[0.5, 0], [0, 0.5]]})")),
        set("/agents", json::array({"MPC"}))},
       "missing_field",
       "/agents/0"},
      {"run_agent_no_objective",
       E::kRun,
       {set("/agents/0", json::parse(R"({"name": "mine"})"))},
       "missing_field",
       "/agents/0/objective"},
      {"run_agent_no_name",
       E::kRun,
       {set("/agents/0", json::parse(R"({"objective": {"agent": "EFE1"}})"))},
       "missing_field",
       "/agents/0/name"},
  };
}

std::vector<Case> cases_1() {
  using E = Endpoint;
  const json one = json::parse("[[1]]");
  (void)one;
  return {
      // --- unknown_field ---
      {"efe_top_unknown", E::kEfe, {set("/extra", 1)}, "unknown_field", "/extra"},
      {"plan_top_unknown",
       E::kPlan,
       {set("/controls", json::array())},
       "unknown_field",
       "/controls"},
      {"efe_stations_on_station_sensor",
       E::kEfe,
       {set("/model/sensor/stations", json::parse("[[0, 0]]"))},
       "unknown_field",
       "/model/sensor/stations"},
      {"efe_station_on_position",
       E::kEfe,
       {set("/model/sensor",
            json::parse(R"({"type": "position", "R": [[1, 0], [0, 1]], "station": [0, 0]})"))},
       "unknown_field",
       "/model/sensor/station"},
      {"efe_preset_with_A",
       E::kEfe,
       {set("/model/dynamics/A", one)},
       "unknown_field",
       "/model/dynamics/A"},
      {"efe_matrices_with_dt",
       E::kEfe,
       {set("/model/dynamics", explicit_dyn()), set("/model/dynamics/dt", 0.5)},
       "unknown_field",
       "/model/dynamics/dt"},
      {"efe_model_extra", E::kEfe, {set("/model/noise", 1)}, "unknown_field", "/model/noise"},
      {"efe_ut_on_et2",
       E::kEfe,
       {set("/objective/ut", json::object())},
       "unknown_field",
       "/objective/ut"},
      {"efe_ut_on_efe2_agent",
       E::kEfe,
       {set("/objective", json::parse(R"({"agent": "EFE2", "ut": {}})"))},
       "unknown_field",
       "/objective/ut"},
      {"efe_mpc_wrap_angles",
       E::kEfe,
       {set("/objective", json::parse(R"({"agent": "MPC", "wrap_angles": false})"))},
       "unknown_field",
       "/objective/wrap_angles"},
      {"efe_agent_with_ambiguity",
       E::kEfe,
       {set("/objective", json::parse(R"({"agent": "EFE2", "ambiguity": false})"))},
       "unknown_field",
       "/objective/ambiguity"},
      {"efe_ut_unknown_param",
       E::kEfe,
       {set("/objective", json::parse(R"({"approximation": "UT", "ut": {"lambda": 1}})"))},
       "unknown_field",
       "/objective/ut/lambda"},
      {"efe_belief_extra", E::kEfe, {set("/belief/weight", 1)}, "unknown_field", "/belief/weight"},
      {"efe_goal_extra", E::kEfe, {set("/goal/weight", 1)}, "unknown_field", "/goal/weight"},
      {"filter_ut_on_et2", E::kFilter, {set("/ut", json::object())}, "unknown_field", "/ut"},
      {"filter_step_extra",
       E::kFilter,
       {del("/control"), del("/observation"),
        set("/steps", json::parse(R"([{"control": [0, 0], "observation": [1, 0], "t": 1}])"))},
       "unknown_field",
       "/steps/0/t"},
      {"plan_solver_extra",
       E::kPlan,
       {set("/solver/tolerance", 1)},
       "unknown_field",
       "/solver/tolerance"},
      {"plan_bounds_extra",
       E::kPlan,
       {set("/control_bounds/mid", 0)},
       "unknown_field",
       "/control_bounds/mid"},
      {"landscape_axis_extra", E::kLandscape, {set("/x/step", 0.1)}, "unknown_field", "/x/step"},
      {"run_top_extra", E::kRun, {set("/threads", 2)}, "unknown_field", "/threads"},
      {"run_scenario_extra",
       E::kRun,
       {set("/scenario/bogus", 1)},
       "unknown_field",
       "/scenario/bogus"},
      {"run_scenario_initial_controls",
       E::kRun,
       {set("/scenario/initial_controls", json::array())},
       "unknown_field",
       "/scenario/initial_controls"},
      {"run_scenario_model_extra",
       E::kRun,
       {set("/scenario/model", json::parse(R"({"x": 1})"))},
       "unknown_field",
       "/scenario/model/x"},
      {"run_agent_extra",
       E::kRun,
       {set("/agents/0", json::parse(R"({"name": "EFE1", "colour": "red"})"))},
       "unknown_field",
       "/agents/0/colour"},
      {"run_filter_ut_on_et2",
       E::kRun,
       {set("/agents/0", json::parse(R"({"name": "EFE1", "filter_ut": {}})"))},
       "unknown_field",
       "/agents/0/filter_ut"},
  };
}

std::vector<Case> cases_2() {
  using E = Endpoint;
  const json one = json::parse("[[1]]");
  (void)one;
  return {
      // --- conflicting_fields ---
      {"goal_mean_and_state",
       E::kEfe,
       {set("/goal/mean", json::array({1, 1}))},
       "conflicting_fields",
       "/goal/state"},
      {"objective_approximation_and_agent",
       E::kEfe,
       {set("/objective", json::parse(R"({"approximation": "ET2", "agent": "EFE2"})"))},
       "conflicting_fields",
       "/objective/agent"},
      {"filter_steps_and_control",
       E::kFilter,
       {set("/steps", json::parse(R"([{"control": [0, 0], "observation": [1, 0]}])"))},
       "conflicting_fields",
       "/control"},
  };
}

std::vector<Case> cases_3() {
  using E = Endpoint;
  const json one = json::parse("[[1]]");
  (void)one;
  return {
      // --- wrong_type (including null: never defaulted) ---
      {"model_array", E::kEfe, {set("/model", json::array())}, "wrong_type", "/model"},
      {"dynamics_string", E::kEfe, {set("/model/dynamics", "di")}, "wrong_type", "/model/dynamics"},
      {"sensor_null", E::kEfe, {set("/model/sensor", nullptr)}, "wrong_type", "/model/sensor"},
      {"R_string", E::kEfe, {set("/model/sensor/R", "x")}, "wrong_type", "/model/sensor/R"},
      {"mean_object", E::kEfe, {set("/belief/mean", json::object())}, "wrong_type", "/belief/mean"},
      {"mean_entry_string", E::kEfe, {set("/belief/mean/1", "1")}, "wrong_type", "/belief/mean/1"},
      {"mean_entry_null",
       E::kEfe,
       {set("/belief/mean/3", nullptr)},
       "wrong_type",
       "/belief/mean/3"},
      {"cov_row_number", E::kEfe, {set("/belief/cov/2", 5)}, "wrong_type", "/belief/cov/2"},
      {"cov_entry_bool", E::kEfe, {set("/belief/cov/0/0", true)}, "wrong_type", "/belief/cov/0/0"},
      {"ambiguity_number",
       E::kEfe,
       {set("/objective/ambiguity", 1)},
       "wrong_type",
       "/objective/ambiguity"},
      {"control_precision_bool",
       E::kEfe,
       {set("/objective/control_precision", true)},
       "wrong_type",
       "/objective/control_precision"},
      {"wrap_angles_null",
       E::kEfe,
       {set("/objective/wrap_angles", nullptr)},
       "wrong_type",
       "/objective/wrap_angles"},
      {"approximation_number",
       E::kFilter,
       {set("/approximation", 2)},
       "wrong_type",
       "/approximation"},
      {"sensor_type_number",
       E::kEfe,
       {set("/model/sensor/type", 1)},
       "wrong_type",
       "/model/sensor/type"},
      {"station_string",
       E::kEfe,
       {set("/model/sensor/station", "origin")},
       "wrong_type",
       "/model/sensor/station"},
      {"horizon_string", E::kPlan, {set("/horizon", "5")}, "wrong_type", "/horizon"},
      {"horizon_null", E::kPlan, {set("/horizon", nullptr)}, "wrong_type", "/horizon"},
      {"solver_array", E::kPlan, {set("/solver", json::array())}, "wrong_type", "/solver"},
      {"algorithm_number",
       E::kPlan,
       {set("/solver/algorithm", 11)},
       "wrong_type",
       "/solver/algorithm"},
      {"objectives_string",
       E::kLandscape,
       {set("/objectives", "EFE1")},
       "wrong_type",
       "/objectives"},
      {"objective_entry_number",
       E::kLandscape,
       {set("/objectives/1", 3)},
       "wrong_type",
       "/objectives/1"},
      {"components_string",
       E::kLandscape,
       {set("/components", "yes")},
       "wrong_type",
       "/components"},
      {"run_name_number", E::kRun, {set("/name", 5)}, "wrong_type", "/name"},
      {"run_seed_string", E::kRun, {set("/seed", "1")}, "wrong_type", "/seed"},
      {"run_agents_string", E::kRun, {set("/agents", "EFE1")}, "wrong_type", "/agents"},
      {"run_agent_number", E::kRun, {set("/agents/1", 2)}, "wrong_type", "/agents/1"},
      {"run_scenario_array", E::kRun, {set("/scenario", json::array())}, "wrong_type", "/scenario"},
  };
}

std::vector<Case> cases_4() {
  using E = Endpoint;
  const json one = json::parse("[[1]]");
  (void)one;
  return {
      // --- not_finite (requests built in code; a body cannot hold NaN) ---
      {"mean_nan", E::kEfe, {set("/belief/mean/0", kNaN)}, "not_finite", "/belief/mean/0"},
      {"R_inf", E::kEfe, {set("/model/sensor/R/0/0", kInf)}, "not_finite", "/model/sensor/R/0/0"},
      {"dt_nan", E::kEfe, {set("/model/dynamics/dt", kNaN)}, "not_finite", "/model/dynamics/dt"},
      {"control_inf", E::kFilter, {set("/control/1", -kInf)}, "not_finite", "/control/1"},
      {"grid_min_nan", E::kLandscape, {set("/x/min", kNaN)}, "not_finite", "/x/min"},
  };
}

std::vector<Case> cases_5() {
  using E = Endpoint;
  const json one = json::parse("[[1]]");
  (void)one;
  return {
      // --- not_an_integer ---
      {"horizon_3_7", E::kPlan, {set("/horizon", 3.7)}, "not_an_integer", "/horizon"},
      {"grid_n_2_5", E::kLandscape, {set("/x/n", 2.5)}, "not_an_integer", "/x/n"},
      {"max_evaluations_10_2",
       E::kPlan,
       {set("/solver/max_evaluations", 10.2)},
       "not_an_integer",
       "/solver/max_evaluations"},
      {"repetitions_3_5", E::kRun, {set("/repetitions", 3.5)}, "not_an_integer", "/repetitions"},
      {"seed_1_5", E::kRun, {set("/seed", 1.5)}, "not_an_integer", "/seed"},
      {"steps_2_5", E::kRun, {set("/scenario/steps", 2.5)}, "not_an_integer", "/scenario/steps"},
  };
}

std::vector<Case> cases_6() {
  using E = Endpoint;
  const json one = json::parse("[[1]]");
  (void)one;
  return {
      // --- out_of_range ---
      {"horizon_0", E::kPlan, {set("/horizon", 0)}, "out_of_range", "/horizon"},
      {"horizon_minus_1", E::kPlan, {set("/horizon", -1)}, "out_of_range", "/horizon"},
      {"seed_minus_1", E::kRun, {set("/seed", -1)}, "out_of_range", "/seed"},
      {"repetitions_0", E::kRun, {set("/repetitions", 0)}, "out_of_range", "/repetitions"},
      {"grid_n_0", E::kLandscape, {set("/x/n", 0)}, "out_of_range", "/x/n"},
      {"dt_0", E::kEfe, {set("/model/dynamics/dt", 0)}, "out_of_range", "/model/dynamics/dt"},
      {"sigma_negative",
       E::kEfe,
       {set("/model/dynamics/sigma/1", -0.1)},
       "out_of_range",
       "/model/dynamics/sigma/1"},
      {"control_precision_0",
       E::kEfe,
       {set("/objective/control_precision", 0)},
       "out_of_range",
       "/objective/control_precision"},
      {"ut_alpha_0",
       E::kEfe,
       {set("/objective", json::parse(R"({"approximation": "UT", "ut": {"alpha": 0}})"))},
       "out_of_range",
       "/objective/ut/alpha"},
      {"ut_kappa_minus_4",
       E::kEfe,
       {set("/objective", json::parse(R"({"agent": "EFEU", "ut": {"kappa": -4}})"))},
       "out_of_range",
       "/objective/ut/kappa"},
      {"time_limit_huge",
       E::kPlan,
       {set("/solver/time_limit_ms", 1e6)},
       "out_of_range",
       "/solver/time_limit_ms"},
      {"relative_tolerance_negative",
       E::kPlan,
       {set("/solver/relative_tolerance", -1e-8)},
       "out_of_range",
       "/solver/relative_tolerance"},
      {"max_evaluations_0",
       E::kPlan,
       {set("/solver/max_evaluations", 0)},
       "out_of_range",
       "/solver/max_evaluations"},
      {"max_evaluations_huge",
       E::kPlan,
       {set("/solver/max_evaluations", 1000000000)},
       "out_of_range",
       "/solver/max_evaluations"},
      {"min_range_0",
       E::kEfe,
       {set("/model/sensor/min_range", 0)},
       "out_of_range",
       "/model/sensor/min_range"},
      {"lost_threshold_0", E::kRun, {set("/lost_threshold", 0)}, "out_of_range", "/lost_threshold"},
      {"run_name_too_long",
       E::kRun,
       {set("/name", std::string(201, 'x'))},
       "out_of_range",
       "/name"},
      {"agent_name_empty",
       E::kRun,
       {set("/agents/0", json::parse(R"({"name": ""})"))},
       "out_of_range",
       "/agents/0/name"},
  };
}

std::vector<Case> cases_7() {
  using E = Endpoint;
  const json one = json::parse("[[1]]");
  (void)one;
  return {
      // --- wrong_dimension ---
      {"mean_3",
       E::kEfe,
       {set("/belief/mean", json::array({0, -1, 0}))},
       "wrong_dimension",
       "/belief/mean"},
      {"cov_3x3", E::kEfe, {set("/belief/cov", mat(3, 0.5))}, "wrong_dimension", "/belief/cov"},
      {"cov_ragged",
       E::kEfe,
       {set("/belief/cov/1", json::array({0, 0.5, 0}))},
       "wrong_dimension",
       "/belief/cov/1"},
      {"cov_wide",
       E::kEfe,
       {set("/belief/cov", rows(4, json::array({0.5, 0, 0, 0, 0})))},
       "wrong_dimension",
       "/belief/cov/0"},
      {"B_rows",
       E::kEfe,
       {set("/model/dynamics", explicit_dyn()), set("/model/dynamics/B", mat(2, 1))},
       "wrong_dimension",
       "/model/dynamics/B"},
      {"B_empty_rows",
       E::kEfe,
       {set("/model/dynamics", explicit_dyn()), set("/model/dynamics/B", rows(4, json::array()))},
       "wrong_dimension",
       "/model/dynamics/B/0"},
      {"B_7_columns",
       E::kEfe,
       {set("/model/dynamics", explicit_dyn()),
        set("/model/dynamics/B", rows(4, json::array({0, 0, 0, 0, 0, 0, 0})))},
       "wrong_dimension",
       "/model/dynamics/B/0"},
      {"Q_3x3",
       E::kEfe,
       {set("/model/dynamics", explicit_dyn()), set("/model/dynamics/Q", mat(3, 0.01))},
       "wrong_dimension",
       "/model/dynamics/Q"},
      {"A_not_square",
       E::kEfe,
       {set("/model/dynamics", explicit_dyn()),
        set("/model/dynamics/A", rows(4, json::array({1, 0, 0})))},
       "wrong_dimension",
       "/model/dynamics/A"},
      {"A_13x13",
       E::kEfe,
       {set("/model/dynamics", explicit_dyn()), set("/model/dynamics/A", mat(13, 1))},
       "wrong_dimension",
       "/model/dynamics/A"},
      {"A_1x1",
       E::kEfe,
       {set("/model/dynamics", explicit_dyn()), set("/model/dynamics/A", one)},
       "wrong_dimension",
       "/model/dynamics/A"},
      {"A_empty",
       E::kEfe,
       {set("/model/dynamics", explicit_dyn()), set("/model/dynamics/A", json::array())},
       "wrong_dimension",
       "/model/dynamics/A"},
      {"sigma_3",
       E::kEfe,
       {set("/model/dynamics/sigma", json::array({0.1, 0.1, 0.1}))},
       "wrong_dimension",
       "/model/dynamics/sigma"},
      {"R_3x3",
       E::kEfe,
       {set("/model/sensor/R", mat(3, 1e-6))},
       "wrong_dimension",
       "/model/sensor/R"},
      {"range_sensor_R_2x2",
       E::kEfe,
       {set("/model/sensor/type", "range")},
       "wrong_dimension",
       "/model/sensor/R"},
      {"station_3",
       E::kEfe,
       {set("/model/sensor/station", json::array({0, 0, 0}))},
       "wrong_dimension",
       "/model/sensor/station"},
      {"beacons_9",
       E::kEfe,
       {set("/model/sensor", json::object({{"type", "beacons"},
                                           {"stations", rows(9, json::array({1, 1}))},
                                           {"R", mat(18, 1e-6)}}))},
       "wrong_dimension",
       "/model/sensor/stations"},
      {"beacons_empty",
       E::kEfe,
       {set("/model/sensor", json::parse(R"({"type": "beacons", "stations": [], "R": [[1]]})"))},
       "wrong_dimension",
       "/model/sensor/stations"},
      {"beacon_1_coordinate",
       E::kEfe,
       {set("/model/sensor", json::parse(R"({"type": "beacons", "stations": [[1, 1], [2]],
                                             "R": [[1, 0], [0, 1]]})"))},
       "wrong_dimension",
       "/model/sensor/stations/1"},
      {"beacons_R_too_small",
       E::kEfe,
       {set("/model/sensor", json::parse(R"({"type": "beacons", "stations": [[1, 1], [2, 2]],
                                             "R": [[1, 0], [0, 1]]})"))},
       "wrong_dimension",
       "/model/sensor/R"},
      {"goal_mean_3",
       E::kEfe,
       {del("/goal/state"), set("/goal/mean", json::array({1, 1, 1}))},
       "wrong_dimension",
       "/goal/mean"},
      {"goal_state_3",
       E::kEfe,
       {set("/goal/state", json::array({0, 1, 0}))},
       "wrong_dimension",
       "/goal/state"},
      {"goal_cov_4x4", E::kEfe, {set("/goal/cov", mat(4, 0.5))}, "wrong_dimension", "/goal/cov"},
      {"controls_3_columns",
       E::kEfe,
       {set("/controls", rows(2, json::array({0, 0, 0})))},
       "wrong_dimension",
       "/controls/0"},
      {"controls_empty",
       E::kEfe,
       {set("/controls", json::array())},
       "wrong_dimension",
       "/controls"},
      {"bounds_lower_3",
       E::kPlan,
       {set("/control_bounds/lower", json::array({-1, -1, -1}))},
       "wrong_dimension",
       "/control_bounds/lower"},
      {"initial_controls_rows",
       E::kPlan,
       {set("/initial_controls", rows(4, json::array({0, 0})))},
       "wrong_dimension",
       "/initial_controls"},
      {"filter_observation_3",
       E::kFilter,
       {set("/observation", json::array({1, 0, 0}))},
       "wrong_dimension",
       "/observation"},
      {"filter_control_1",
       E::kFilter,
       {set("/control", json::array({0}))},
       "wrong_dimension",
       "/control"},
      {"filter_steps_empty",
       E::kFilter,
       {del("/control"), del("/observation"), set("/steps", json::array())},
       "wrong_dimension",
       "/steps"},
      {"objectives_empty",
       E::kLandscape,
       {set("/objectives", json::array())},
       "wrong_dimension",
       "/objectives"},
      {"base_state_3",
       E::kLandscape,
       {set("/base_state", json::array({0, 0, 0}))},
       "wrong_dimension",
       "/base_state"},
      {"landscape_cov_2x2", E::kLandscape, {set("/cov", mat(2, 1))}, "wrong_dimension", "/cov"},
      {"cost_matrix_3x3",
       E::kEfe,
       {set("/objective", json::object({{"agent", "MPC"}, {"cost_matrix", mat(3, 1)}}))},
       "wrong_dimension",
       "/objective/cost_matrix"},
      {"mpc_goal_state_3",
       E::kEfe,
       {set("/objective", json::parse(R"({"agent": "MPC", "goal_state": [0, 1, 0]})"))},
       "wrong_dimension",
       "/objective/goal_state"},
      {"run_agents_empty", E::kRun, {set("/agents", json::array())}, "wrong_dimension", "/agents"},
      {"run_initial_state_3",
       E::kRun,
       {set("/scenario/initial_state", json::array({0, 0, 0}))},
       "wrong_dimension",
       "/scenario/initial_state"},
      {"run_true_model_dims",
       E::kRun,
       {set("/scenario/true_model", json::parse(R"({"dynamics": {"preset": "double_integrator_2d"},
                            "sensor": {"type": "range", "station": [0, 0], "R": [[1e-6]]}})"))},
       "wrong_dimension",
       "/scenario/true_model"},
      {"run_sensor_override_R",
       E::kRun,
       {set("/scenario/model",
            json::parse(
                R"({"sensor": {"type": "range", "station": [0, 0], "R": [[1, 0], [0, 1]]}})"))},
       "wrong_dimension",
       "/scenario/model/sensor/R"},
  };
}

std::vector<Case> cases_8() {
  using E = Endpoint;
  const json one = json::parse("[[1]]");
  (void)one;
  return {
      // --- not_symmetric ---
      {"belief_cov_asymmetric",
       E::kEfe,
       {set("/belief/cov/0/1", 0.1)},
       "not_symmetric",
       "/belief/cov"},
      {"R_asymmetric",
       E::kEfe,
       {set("/model/sensor/R/1/0", 1e-7)},
       "not_symmetric",
       "/model/sensor/R"},
      {"Q_asymmetric",
       E::kEfe,
       {set("/model/dynamics", explicit_dyn()), set("/model/dynamics/Q/3/2", 0.001)},
       "not_symmetric",
       "/model/dynamics/Q"},
      {"goal_cov_asymmetric", E::kEfe, {set("/goal/cov/0/1", 0.2)}, "not_symmetric", "/goal/cov"},
      {"landscape_cov_asymmetric", E::kLandscape, {set("/cov/2/0", 0.5)}, "not_symmetric", "/cov"},
      {"cost_matrix_asymmetric",
       E::kEfe,
       {set("/objective",
            json::object(
                {{"agent", "MPC"},
                 {"goal_state", json::array({0, 1, 0, 0})},
                 {"cost_matrix", json::parse("[[1,1,0,0],[0,1,0,0],[0,0,0,0],[0,0,0,0]]")}}))},
       "not_symmetric",
       "/objective/cost_matrix"},
  };
}

std::vector<Case> cases_9() {
  using E = Endpoint;
  const json one = json::parse("[[1]]");
  (void)one;
  return {
      // --- not_positive_definite ---
      {"belief_cov_negative",
       E::kEfe,
       {set("/belief/cov/2/2", -0.5)},
       "not_positive_definite",
       "/belief/cov"},
      {"belief_cov_singular",
       E::kEfe,
       {set("/belief/cov", rows(4, json::array({1, 1, 1, 1})))},
       "not_positive_definite",
       "/belief/cov"},
      {"R_zero",
       E::kEfe,
       {set("/model/sensor/R", mat(2, 0))},
       "not_positive_definite",
       "/model/sensor/R"},
      {"goal_cov_negative",
       E::kEfe,
       {set("/goal/cov/1/1", -1)},
       "not_positive_definite",
       "/goal/cov"},
      {"landscape_cov_zero",
       E::kLandscape,
       {set("/cov", mat(4, 0))},
       "not_positive_definite",
       "/cov"},
      {"filter_belief_cov_negative",
       E::kFilter,
       {set("/belief/cov/0/0", -1)},
       "not_positive_definite",
       "/belief/cov"},
      {"run_initial_belief_cov",
       E::kRun,
       {set("/scenario/initial_belief",
            json::object({{"mean", json::array({0, -1, 0, 0})}, {"cov", mat(4, -1)}}))},
       "not_positive_definite",
       "/scenario/initial_belief/cov"},
  };
}

std::vector<Case> cases_10() {
  using E = Endpoint;
  const json one = json::parse("[[1]]");
  (void)one;
  return {
      // --- not_positive_semidefinite ---
      {"Q_negative",
       E::kEfe,
       {set("/model/dynamics", explicit_dyn()), set("/model/dynamics/Q/0/0", -0.01)},
       "not_positive_semidefinite",
       "/model/dynamics/Q"},
      {"cost_matrix_negative",
       E::kEfe,
       {set("/objective", json::object({{"agent", "MPC"},
                                        {"goal_state", json::array({0, 1, 0, 0})},
                                        {"cost_matrix", mat(4, -1)}}))},
       "not_positive_semidefinite",
       "/objective/cost_matrix"},
  };
}

std::vector<Case> cases_11() {
  using E = Endpoint;
  const json one = json::parse("[[1]]");
  (void)one;
  return {
      // --- unknown_value ---
      {"approximation_ET3",
       E::kFilter,
       {set("/approximation", "ET3")},
       "unknown_value",
       "/approximation"},
      {"objective_approximation_lower",
       E::kEfe,
       {set("/objective/approximation", "et2")},
       "unknown_value",
       "/objective/approximation"},
      {"agent_EFE9",
       E::kEfe,
       {set("/objective", json::parse(R"({"agent": "EFE9"})"))},
       "unknown_value",
       "/objective/agent"},
      {"sensor_lidar",
       E::kEfe,
       {set("/model/sensor/type", "lidar")},
       "unknown_value",
       "/model/sensor/type"},
      {"dynamics_preset_unicycle",
       E::kEfe,
       {set("/model/dynamics/preset", "unicycle")},
       "unknown_value",
       "/model/dynamics/preset"},
      {"algorithm_cobyla",
       E::kPlan,
       {set("/solver/algorithm", "LN_COBYLA")},
       "unknown_value",
       "/solver/algorithm"},
      {"algorithm_nlopt_long_name",
       E::kPlan,
       {set("/solver/algorithm", "LD_TNEWTON_PRECOND_RESTART")},
       "unknown_value",
       "/solver/algorithm"},
      {"ut_sqrt_svd",
       E::kEfe,
       {set("/objective", json::parse(R"({"approximation": "UT", "ut": {"sqrt": "svd"}})"))},
       "unknown_value",
       "/objective/ut/sqrt"},
      {"run_preset_unknown", E::kRun, {set("/preset", "kouw2025")}, "unknown_value", "/preset"},
      {"run_agent_unknown", E::kRun, {set("/agents/1", "EFE9")}, "unknown_value", "/agents/1"},
      {"run_agent_filter_unknown",
       E::kRun,
       {set("/agents/0", json::parse(R"({"name": "EFE1", "filter": "EKF"})"))},
       "unknown_value",
       "/agents/0/filter"},
      {"run_warm_start_unknown",
       E::kRun,
       {set("/scenario/warm_start", "random")},
       "unknown_value",
       "/scenario/warm_start"},
      {"landscape_objective_unknown",
       E::kLandscape,
       {set("/objectives/0", "EFE9")},
       "unknown_value",
       "/objectives/0"},
  };
}

std::vector<Case> cases_12() {
  using E = Endpoint;
  const json one = json::parse("[[1]]");
  (void)one;
  return {
      // --- duplicate_value ---
      {"landscape_duplicate_objective",
       E::kLandscape,
       {set("/objectives", json::array({"EFE1", "EFE2", "EFE1"}))},
       "duplicate_value",
       "/objectives/2"},
      {"landscape_duplicate_named_object",
       E::kLandscape,
       {set("/objectives/1", json::parse(R"({"name": "EFE1", "approximation": "UT"})"))},
       "duplicate_value",
       "/objectives/1"},
      {"run_duplicate_agent",
       E::kRun,
       {set("/agents", json::array({"EFE2", "EFE2"}))},
       "duplicate_value",
       "/agents/1"},
  };
}

std::vector<Case> cases_13() {
  using E = Endpoint;
  const json one = json::parse("[[1]]");
  (void)one;
  return {
      // --- limit_exceeded (default Limits) ---
      {"plan_horizon_51", E::kPlan, {set("/horizon", 51)}, "limit_exceeded", "/horizon"},
      {"efe_controls_51",
       E::kEfe,
       {set("/controls", rows(51, json::array({0, 0})))},
       "limit_exceeded",
       "/controls"},
      {"grid_x_251", E::kLandscape, {set("/x/n", 251)}, "limit_exceeded", "/x/n"},
      {"grid_y_251", E::kLandscape, {set("/y/n", 251)}, "limit_exceeded", "/y/n"},
      {"filter_steps_501",
       E::kFilter,
       {del("/control"), del("/observation"),
        set("/steps", rows(501, json::parse(R"({"control": [0, 0], "observation": [1, 0]})")))},
       "limit_exceeded",
       "/steps"},
      {"run_repetitions_1001",
       E::kRun,
       {set("/repetitions", 1001)},
       "limit_exceeded",
       "/repetitions"},
      {"run_steps_501",
       E::kRun,
       {set("/scenario/steps", 501)},
       "limit_exceeded",
       "/scenario/steps"},
      {"run_horizon_51",
       E::kRun,
       {set("/scenario/horizon", 51)},
       "limit_exceeded",
       "/scenario/horizon"},
  };
}

std::vector<Case> cases_14() {
  using E = Endpoint;
  const json one = json::parse("[[1]]");
  (void)one;
  return {
      // --- invalid_bounds ---
      {"bounds_upper_below_lower",
       E::kPlan,
       {set("/control_bounds/upper/1", -2)},
       "invalid_bounds",
       "/control_bounds/upper/1"},
      {"grid_max_below_min", E::kLandscape, {set("/y/max", -1)}, "invalid_bounds", "/y/max"},
      {"run_bounds_upper_below_lower",
       E::kRun,
       {set("/scenario/control_bounds", json::parse(R"({"lower": [0, 0], "upper": [1, -1]})"))},
       "invalid_bounds",
       "/scenario/control_bounds/upper/1"},
  };
}

std::vector<Case> cases_15() {
  using E = Endpoint;
  const json one = json::parse("[[1]]");
  (void)one;
  return {
      // --- invalid_value ---
      {"landscape_mpc",
       E::kLandscape,
       {set("/objectives/0", "MPC")},
       "invalid_value",
       "/objectives/0"},
  };
}

std::vector<Case> cases_16() {
  using E = Endpoint;
  const json one = json::parse("[[1]]");
  (void)one;
  return {
      // --- singular_sensor: failures the core reports for the data ---
      {"filter_belief_at_station",
       E::kFilter,
       {set("/belief/mean", json::array({0, 0, 0, 0})), set("/control", json::array({0, 0}))},
       "singular_sensor",
       "/belief/mean"},
      {"filter_velocity_into_station",
       E::kFilter,
       {set("/belief/mean", json::array({0, -0.5, 0, 1})), set("/control", json::array({1, 1}))},
       "singular_sensor",
       "/belief/mean"},
      {"filter_control_into_station",
       E::kFilter,
       {set("/model", explicit_model()), set("/belief/mean", json::array({0, -0.125, 0, 0})),
        set("/control", json::array({0, 1}))},
       "singular_sensor",
       "/control"},
      {"filter_step_into_station",
       E::kFilter,
       {set("/model", explicit_model()), del("/control"), del("/observation"),
        set("/belief/mean", json::array({0, -0.125, 0, 0})),
        set("/steps", json::parse(R"([{"control": [0, 1], "observation": [1, 0]}])"))},
       "singular_sensor",
       "/steps/0/control"},
      {"plan_belief_at_station",
       E::kPlan,
       {set("/belief/mean", json::array({0, 0, 0, 0}))},
       "singular_sensor",
       "/belief/mean"},
      {"filter_observation_overflows",
       E::kFilter,
       {set("/observation/0", 1e300)},
       "numerical_failure",
       "/observation"},
      {"goal_state_too_far",
       E::kEfe,
       {set("/goal/state/0", 1e300)},
       "numerical_failure",
       "/goal/state"},
      {"goal_state_at_station",
       E::kEfe,
       {set("/goal/state", json::array({0, 0, 0, 0}))},
       "singular_sensor",
       "/goal/state"},
      {"efe_path_through_station",
       E::kEfe,
       {set("/belief/mean", json::array({0, 0, 0, 0})),
        set("/controls", rows(2, json::array({0, 0})))},
       "singular_sensor",
       "/controls"},
  };
}

std::vector<Case> cases() {
  std::vector<Case> all;
  for (auto* part :
       {&cases_0, &cases_1, &cases_2, &cases_3, &cases_4, &cases_5, &cases_6, &cases_7, &cases_8,
        &cases_9, &cases_10, &cases_11, &cases_12, &cases_13, &cases_14, &cases_15, &cases_16}) {
    for (Case& c : part()) all.push_back(std::move(c));
  }
  return all;
}

class Rule : public ::testing::TestWithParam<Case> {};

TEST_P(Rule, FailsWithStatusCodeAndPointer) {
  const Case& c = GetParam();
  json request = base_request(c.endpoint);
  for (const Edit& e : c.edits) apply(request, e);
  expect_api_error([&] { call(c.endpoint, request); }, c.status, c.code, c.path);
}

INSTANTIATE_TEST_SUITE_P(Table, Rule, ::testing::ValuesIn(cases()),
                         [](const auto& test_info) { return test_info.param.name; });

TEST(Rule, BaseRequestsAreValid) {
  for (const Endpoint e :
       {Endpoint::kFilter, Endpoint::kEfe, Endpoint::kPlan, Endpoint::kLandscape, Endpoint::kRun}) {
    EXPECT_NO_THROW(call(e, base_request(e)));
  }
}

TEST(Rule, ConfiguredLimitsApply) {
  Limits l;
  l.max_horizon = 3;
  l.max_grid = 10;
  l.max_repetitions = 5;
  l.max_steps = 2;
  json p = plan_request();
  p["horizon"] = 4;
  expect_api_error([&] { api::plan(p, l); }, 422, "limit_exceeded", "/horizon");
  json ls = landscape_request();
  ls["x"]["n"] = 11;
  expect_api_error([&] { api::landscape(ls, l); }, 422, "limit_exceeded", "/x/n");
  json r = run_request();
  r["scenario"]["horizon"] = 3;
  r["scenario"]["steps"] = 2;
  r["repetitions"] = 6;
  expect_api_error([&] { api::parse_run(r, l); }, 422, "limit_exceeded", "/repetitions");
  r["repetitions"] = 5;
  EXPECT_NO_THROW(api::parse_run(r, l));
  r["scenario"]["steps"] = 3;
  expect_api_error([&] { api::parse_run(r, l); }, 422, "limit_exceeded", "/scenario/steps");
}

TEST(Rule, IntegralFloatsAreIntegers) {
  json p = plan_request();
  p["horizon"] = 3.0;
  const json out = api::plan(p, Limits{});
  EXPECT_EQ(out["controls"].size(), 3u);
}

TEST(Rule, MessagesNameTheProblem) {
  json e = efe_request();
  e["belief"]["mean"] = json::array({0, 1});
  try {
    api::efe(e, Limits{});
    FAIL();
  } catch (const ApiError& err) {
    EXPECT_NE(std::string(err.what()).find("expected 4 numbers (D_x = 4)"), std::string::npos)
        << err.what();
  }
}

// A range open at one end is written as such, not with the integer type's
// largest value.
TEST(Rule, OpenRangesAreWrittenAsBounds) {
  json p = plan_request();
  p["horizon"] = 0;
  try {
    api::plan(p, Limits{});
    FAIL();
  } catch (const ApiError& err) {
    EXPECT_EQ(std::string(err.what()), "must be an integer >= 1") << err.what();
  }
}

// Every node of a valid request replaced by values of every wrong kind: the
// call either succeeds or fails with ApiError 422 and a pointer; nothing else
// ever escapes.
void collect_pointers(const json& j, const std::string& at, std::vector<std::string>& out) {
  out.push_back(at);
  if (j.is_object()) {
    for (auto it = j.begin(); it != j.end(); ++it)
      collect_pointers(it.value(), at + "/" + it.key(), out);
  } else if (j.is_array()) {
    for (std::size_t i = 0; i < j.size(); ++i)
      collect_pointers(j[i], at + "/" + std::to_string(i), out);
  }
}

TEST(Rule, EveryNodeReplacedFailsCleanly) {
  const std::vector<json> bad = {nullptr,
                                 true,
                                 "x",
                                 3.7,
                                 -1,
                                 0,
                                 1e300,
                                 -1e300,
                                 1e-300,
                                 json::array(),
                                 json::object(),
                                 json::array({json::array({1})})};
  for (const Endpoint e :
       {Endpoint::kFilter, Endpoint::kEfe, Endpoint::kPlan, Endpoint::kLandscape, Endpoint::kRun}) {
    json base = base_request(e);
    if (e == Endpoint::kPlan) base["solver"]["max_evaluations"] = 30;
    std::vector<std::string> pointers;
    collect_pointers(base, "", pointers);
    for (const std::string& p : pointers) {
      if (p.empty()) continue;
      for (const json& v : bad) {
        json r = base;
        r[json::json_pointer(p)] = v;
        try {
          const json out = call(e, r);
          // A success never carries a NaN or infinity out.
          EXPECT_NO_THROW(api::dump(out)) << p << " = " << v.dump();
        } catch (const ApiError& err) {
          EXPECT_EQ(err.status(), 422) << p << " = " << v.dump() << ": " << err.what();
          EXPECT_FALSE(err.path().empty()) << p << " = " << v.dump() << ": " << err.what();
        } catch (const std::exception& ex) {
          ADD_FAILURE() << p << " = " << v.dump() << " escaped as " << ex.what();
        }
      }
    }
  }
}

}  // namespace

namespace {

// Numbers scaled at random (a fixed seed): zeros, signs, tiny and huge
// magnitudes in several fields at once. Every outcome is a response that
// dumps (no NaN) or an ApiError 422 with a pointer.
void scale_numbers(json& j, std::mt19937_64& rng) {
  static const double factors[] = {0.0, -1.0, 1e-8, 1e8, 1e150, 1e-150, 1e300};
  std::uniform_real_distribution<double> coin(0.0, 1.0);
  std::uniform_int_distribution<int> pick(0, 6);
  std::vector<json*> pending{&j};
  while (!pending.empty()) {
    json* x = pending.back();
    pending.pop_back();
    if (x->is_number() && coin(rng) < 0.08) {
      *x = x->get<double>() * factors[pick(rng)] +
           (x->get<double>() == 0 && coin(rng) < 0.5 ? 1e-3 : 0.0);
    } else if (x->is_array() || x->is_object()) {
      for (auto& e : *x) pending.push_back(&e);
    }
  }
}

TEST(Rule, RandomlyScaledNumbersFailCleanly) {
  std::mt19937_64 rng(20240611);
  for (const Endpoint e :
       {Endpoint::kFilter, Endpoint::kEfe, Endpoint::kPlan, Endpoint::kLandscape, Endpoint::kRun}) {
    json base = base_request(e);
    if (e == Endpoint::kPlan) base["solver"]["max_evaluations"] = 30;
    int succeeded = 0;
    for (int it = 0; it < 150; ++it) {
      json r = base;
      scale_numbers(r, rng);
      try {
        const json out = call(e, r);
        EXPECT_NO_THROW(api::dump(out)) << r.dump();
        ++succeeded;
      } catch (const ApiError& err) {
        EXPECT_EQ(err.status(), 422) << r.dump() << ": " << err.what();
        EXPECT_FALSE(err.path().empty()) << r.dump() << ": " << err.what();
      } catch (const std::exception& ex) {
        ADD_FAILURE() << r.dump() << " escaped as " << ex.what();
      }
    }
    // Enough of the draws reach the core for this to test it.
    EXPECT_GT(succeeded, 5) << static_cast<int>(e);
  }
}

}  // namespace
