// The endpoint functions on valid requests: their numbers against direct
// calls of the core on the same inputs (built independently from the core's
// presets), closed forms where there are any, and byte-identical repeats.
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "api_test_support.hpp"
#include "efeplan/efe.hpp"
#include "efeplan/filter.hpp"
#include "efeplan/landscape.hpp"
#include "efeplan/planner.hpp"
#include "efeplan/presets.hpp"

namespace {

using namespace efeplan_api_test;
namespace api = efeplan::api;
using efeplan::Approximation;
using efeplan::Gaussian;
using efeplan::Model;
using efeplan::ObsMat;
using efeplan::ObsVec;
using efeplan::StateMat;
using efeplan::StateVec;

Model core_model() { return efeplan::presets::kouw2024().model; }

Gaussian core_belief() {
  Gaussian g;
  g.mean = StateVec::Zero(4);
  g.mean(1) = -1.0;
  g.cov = StateMat::Identity(4, 4) * 0.5;
  return g;
}

efeplan::Goal core_goal(const Model& m) {
  StateVec x = StateVec::Zero(4);
  x(1) = 1.0;
  efeplan::Goal g;
  EXPECT_TRUE(m.sensor.value(x, g.mean).ok());
  g.cov = ObsMat::Identity(2, 2) * 0.5;
  return g;
}

template <typename V>
void expect_vector(const json& j, const V& v, const std::string& what) {
  ASSERT_TRUE(j.is_array()) << what;
  ASSERT_EQ(j.size(), static_cast<std::size_t>(v.size())) << what;
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    EXPECT_EQ(j[static_cast<std::size_t>(i)].get<double>(), v(i)) << what << "[" << i << "]";
  }
}

template <typename M>
void expect_matrix(const json& j, const M& m, const std::string& what) {
  ASSERT_TRUE(j.is_array()) << what;
  ASSERT_EQ(j.size(), static_cast<std::size_t>(m.rows())) << what;
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    const json& row = j[static_cast<std::size_t>(i)];
    ASSERT_EQ(row.size(), static_cast<std::size_t>(m.cols())) << what;
    for (Eigen::Index k = 0; k < m.cols(); ++k) {
      EXPECT_EQ(row[static_cast<std::size_t>(k)].get<double>(), m(i, k))
          << what << "[" << i << "][" << k << "]";
    }
  }
}

void expect_gaussian(const json& j, const Gaussian& g, const std::string& what) {
  expect_vector(j["mean"], g.mean, what + ".mean");
  expect_matrix(j["cov"], g.cov, what + ".cov");
}

TEST(Filter, OneStepMatchesTheCore) {
  const json out = api::filter(filter_request(), Limits{});
  const Model m = core_model();
  efeplan::FilterStep fs;
  efeplan::ControlVec u(2);
  u << 0.5, 0.5;
  ObsVec y(2);
  y << 0.95, -1.45;
  ASSERT_TRUE(efeplan::filter_step(m, core_belief(), u, y, Approximation::kET2, {}, fs).ok());
  ASSERT_EQ(out["steps"].size(), 1u);
  const json& s = out["steps"][0];
  expect_gaussian(s["predicted"], fs.predicted, "predicted");
  expect_gaussian(s["posterior"], fs.correction.posterior, "posterior");
  expect_vector(s["innovation"], fs.correction.innovation, "innovation");
  EXPECT_EQ(s["neg_log_evidence"].get<double>(), fs.correction.neg_log_evidence);
  expect_vector(s["observation"]["mean"], fs.correction.joint.mu, "observation.mean");
  expect_gaussian(out["posterior"], fs.correction.posterior, "posterior");
}

TEST(Filter, StepsChainPosteriorsAndWrapBearings) {
  json r = filter_request();
  r.erase("control");
  r.erase("observation");
  r["approximation"] = "UT";
  r["ut"] = json::parse(R"({"alpha": 0.5, "beta": 2, "kappa": 1, "sqrt": "cholesky"})");
  // The last observation's bearing is near +pi while the prediction is near
  // -pi: the innovation must come out wrapped, small.
  r["steps"] = json::parse(R"([
    {"control": [0.5, 0.5], "observation": [0.95, -1.45]},
    {"control": [-1, 0], "observation": [0.9, -1.7]},
    {"control": [-1, -1], "observation": [1.2, 3.1]}])");
  r["belief"]["mean"] = json::array({-0.3, -0.9, -0.5, 0.3});
  const json out = api::filter(r, Limits{});

  const Model m = core_model();
  efeplan::UtParams ut;
  ut.alpha = 0.5;
  ut.beta = 2;
  ut.kappa = 1;
  ut.sqrt = efeplan::UtParams::Sqrt::kCholesky;
  Gaussian b = core_belief();
  b.mean << -0.3, -0.9, -0.5, 0.3;
  const double us[3][2] = {{0.5, 0.5}, {-1, 0}, {-1, -1}};
  const double ys[3][2] = {{0.95, -1.45}, {0.9, -1.7}, {1.2, 3.1}};
  for (int i = 0; i < 3; ++i) {
    efeplan::ControlVec u(2);
    u << us[i][0], us[i][1];
    ObsVec y(2);
    y << ys[i][0], ys[i][1];
    efeplan::FilterStep fs;
    ASSERT_TRUE(efeplan::filter_step(m, b, u, y, Approximation::kUT, ut, fs).ok());
    const json& s = out["steps"][static_cast<std::size_t>(i)];
    expect_gaussian(s["posterior"], fs.correction.posterior, "posterior " + std::to_string(i));
    expect_vector(s["innovation"], fs.correction.innovation, "innovation " + std::to_string(i));
    const double nu = s["innovation"][1].get<double>();
    EXPECT_GT(nu, -M_PI);
    EXPECT_LE(nu, M_PI);
    b = fs.correction.posterior;
  }
  EXPECT_LT(std::fabs(out["steps"][2]["innovation"][1].get<double>()), 1.0);
  expect_gaussian(out["posterior"], b, "final posterior");
}

TEST(Efe, MatchesTheCoreEvaluator) {
  const json out = api::efe(efe_request(), Limits{});
  const Model m = core_model();
  efeplan::Objective o = *efeplan::agent_objective("EFE2", 4);
  efeplan::EfeEvaluator ev(m, core_belief(), core_goal(m), o, 3);
  ASSERT_TRUE(ev.status().ok()) << ev.status().message;
  const std::vector<double> u = {0.5, 0.5, 0.2, -0.1, 0, 0};
  efeplan::EfeBreakdown bd;
  ASSERT_TRUE(ev.breakdown(u.data(), bd).ok());
  std::vector<double> g(6);
  double total = 0;
  ASSERT_TRUE(ev.evaluate(u.data(), g.data(), total).ok());

  EXPECT_EQ(out["efe"]["total"].get<double>(), bd.total);
  EXPECT_EQ(out["efe"]["risk"].get<double>(), bd.risk);
  EXPECT_EQ(out["efe"]["ambiguity"].get<double>(), bd.ambiguity);
  EXPECT_EQ(out["efe"]["control"].get<double>(), bd.control);
  EXPECT_NEAR(out["efe"]["total"].get<double>(), total, 1e-9 * std::fabs(total));
  ASSERT_EQ(out["gradient"].size(), 3u);
  for (int t = 0; t < 3; ++t) {
    for (int j = 0; j < 2; ++j) {
      EXPECT_EQ(
          out["gradient"][static_cast<std::size_t>(t)][static_cast<std::size_t>(j)].get<double>(),
          g[static_cast<std::size_t>(t * 2 + j)]);
    }
  }
  ASSERT_EQ(out["steps"].size(), 3u);
  for (std::size_t t = 0; t < 3; ++t) {
    const json& s = out["steps"][t];
    expect_gaussian(s["state"], bd.steps[t].state, "state");
    expect_vector(s["observation"]["mean"], bd.steps[t].obs_mean, "obs mean");
    expect_matrix(s["observation"]["cov"], bd.steps[t].obs_cov, "obs cov");
    EXPECT_EQ(s["risk"].get<double>(), bd.steps[t].risk);
    EXPECT_EQ(s["ambiguity"].get<double>(), bd.steps[t].ambiguity);
    EXPECT_EQ(s["control"].get<double>(), bd.steps[t].control);
  }
}

TEST(Efe, GradientAgreesWithCentralDifferencesThroughTheApi) {
  json r = efe_request();
  // alpha = 1: well-spread sigma points (with the default alpha = 1e-3 the
  // UT's value carries roundoff of relative size ~1e-9, too much for h = 1e-5).
  r["objective"] =
      json::parse(R"({"approximation": "UT", "control_precision": 0.1, "ut": {"alpha": 1}})");
  const json out = api::efe(r, Limits{});
  const double h = 1e-5;
  for (std::size_t t = 0; t < 3; ++t) {
    for (std::size_t j = 0; j < 2; ++j) {
      json plus = r, minus = r;
      plus["controls"][t][j] = r["controls"][t][j].get<double>() + h;
      minus["controls"][t][j] = r["controls"][t][j].get<double>() - h;
      const double fd = (api::efe(plus, Limits{})["efe"]["total"].get<double>() -
                         api::efe(minus, Limits{})["efe"]["total"].get<double>()) /
                        (2 * h);
      const double g = out["gradient"][t][j].get<double>();
      EXPECT_NEAR(g, fd, 1e-6 * std::max(1.0, std::fabs(fd))) << "t=" << t << " j=" << j;
    }
  }
}

TEST(Efe, Et1AmbiguityIsTheConstantOfTheorem1AndUtsIsReportedPerStep) {
  json r = efe_request();
  r["controls"] = json::parse("[[1, 1], [1, 1], [-1, 0], [0, -1]]");
  r["objective"] = json::parse(R"({"agent": "EFE1"})");
  const json et1 = api::efe(r, Limits{});
  // (D_y / 2) ln(2 pi e) + (1/2) ln|R|, R = 1e-6 I.
  const double expected = std::log(2 * M_PI * std::exp(1.0)) + 0.5 * std::log(1e-12);
  for (const json& s : et1["steps"]) EXPECT_NEAR(s["ambiguity"].get<double>(), expected, 1e-9);

  r["objective"] = json::parse(R"({"agent": "EFEU", "ut": {"alpha": 1, "beta": 0, "kappa": 1}})");
  const json ut = api::efe(r, Limits{});
  double lo = 1e300, hi = -1e300;
  for (const json& s : ut["steps"]) {
    lo = std::min(lo, s["ambiguity"].get<double>());
    hi = std::max(hi, s["ambiguity"].get<double>());
  }
  // The UT's ambiguity, computed from its definition, moves with the state.
  EXPECT_GT(hi - lo, 1e-3) << "UT ambiguity per step did not vary: " << lo << " .. " << hi;
}

TEST(Plan, MatchesTheCorePlanner) {
  const json out = api::plan(plan_request(), Limits{});
  const Model m = core_model();
  efeplan::Objective o = *efeplan::agent_objective("EFE2", 4);
  o.wrap_angles = false;
  efeplan::PlanOptions opt;
  opt.horizon = 5;
  opt.bounds = efeplan::ControlBounds::symmetric(2, 1.0);
  opt.solver.algorithm = efeplan::Algorithm::kLBFGS;
  opt.solver.max_evaluations = 2000;
  efeplan::PlanResult res;
  ASSERT_TRUE(efeplan::plan(m, core_belief(), core_goal(m), o, opt, res).ok());
  expect_matrix(out["controls"], res.controls, "controls");
  expect_matrix(out["gradient"], res.gradient, "gradient");
  EXPECT_EQ(out["efe"]["total"].get<double>(), res.efe.total);
  EXPECT_EQ(out["solver"]["evaluations"].get<int>(), res.evaluations);
  EXPECT_EQ(out["solver"]["status"].get<std::string>(),
            efeplan::solver_status_name(res.solver_status));
  EXPECT_EQ(out["solver"]["converged"].get<bool>(), res.converged());
  EXPECT_EQ(out["solver"]["algorithm"].get<std::string>(), "LD_LBFGS");
  EXPECT_GE(out["solver"]["time_ms"].get<double>(), 0.0);
  for (const json& row : out["controls"]) {
    for (const json& v : row) {
      EXPECT_GE(v.get<double>(), -1.0);
      EXPECT_LE(v.get<double>(), 1.0);
    }
  }
  ASSERT_EQ(out["steps"].size(), 5u);
}

TEST(Plan, ThePlanIsAMinimumOfItsOwnEfe) {
  json r = plan_request();
  r["solver"] = json::parse(R"({"algorithm": "LD_SLSQP", "relative_tolerance": 1e-12})");
  const json out = api::plan(r, Limits{});
  json e = efe_request();
  e["objective"] = r["objective"];
  e["controls"] = out["controls"];
  const json at = api::efe(e, Limits{});
  EXPECT_EQ(at["efe"]["total"].get<double>(), out["efe"]["total"].get<double>());
  // Zero controls are worse.
  e["controls"] = json::parse("[[0, 0], [0, 0], [0, 0], [0, 0], [0, 0]]");
  EXPECT_GT(api::efe(e, Limits{})["efe"]["total"].get<double>(), out["efe"]["total"].get<double>());
}

TEST(Plan, EveryAlgorithmRunsAndIsReportedByItsApiName) {
  for (const char* a : {"LD_SLSQP", "LD_LBFGS", "LD_MMA", "LD_CCSAQ", "LD_TNEWTON", "LD_VAR2"}) {
    json r = plan_request();
    r["solver"]["algorithm"] = a;
    const json out = api::plan(r, Limits{});
    EXPECT_EQ(out["solver"]["algorithm"].get<std::string>(), a);
    EXPECT_GT(out["solver"]["evaluations"].get<int>(), 0) << a;
    EXPECT_TRUE(out["solver"]["message"].is_string()) << a;
    EXPECT_NO_THROW(api::dump(out)) << a;
  }
}

TEST(Plan, MpcShorthandTakesTheGoalState) {
  json r = plan_request();
  r["objective"] = json::parse(R"({"agent": "MPC"})");
  const json out = api::plan(r, Limits{});
  const Model m = core_model();
  efeplan::Objective o = *efeplan::agent_objective("MPC", 4);
  o.goal_state = StateVec::Zero(4);
  o.goal_state(1) = 1.0;
  efeplan::PlanOptions opt;
  opt.horizon = 5;
  opt.bounds = efeplan::ControlBounds::symmetric(2, 1.0);
  opt.solver.algorithm = efeplan::Algorithm::kLBFGS;
  efeplan::PlanResult res;
  ASSERT_TRUE(efeplan::plan(m, core_belief(), core_goal(m), o, opt, res).ok());
  expect_matrix(out["controls"], res.controls, "controls");
}

TEST(Plan, InitialControlsAndBoundsAreUsed) {
  json r = plan_request();
  r["control_bounds"] = json::parse(R"({"lower": [-0.2, 0], "upper": [0.2, 0.3]})");
  r["initial_controls"] =
      json::parse("[[0.1, 0.1], [0.1, 0.1], [0.1, 0.1], [0.1, 0.1], [0.1, 0.1]]");
  const json out = api::plan(r, Limits{});
  for (const json& row : out["controls"]) {
    EXPECT_GE(row[0].get<double>(), -0.2);
    EXPECT_LE(row[0].get<double>(), 0.2);
    EXPECT_GE(row[1].get<double>(), 0.0);
    EXPECT_LE(row[1].get<double>(), 0.3);
  }
}

TEST(Landscape, MatchesTheCoreAndItsMinimisers) {
  const json out = api::landscape(landscape_request(), Limits{});
  const auto fig = efeplan::presets::figure2();
  std::vector<efeplan::Objective> objs;
  for (const char* n : {"EFE1", "EFER", "EFE2", "EFEU"})
    objs.push_back(*efeplan::agent_objective(n, 4));
  efeplan::Landscape ls;
  const efeplan::GridAxis gx{-1.5, 1.5, 7}, gy{-0.8, 2.2, 5};
  ASSERT_TRUE(
      efeplan::compute_landscape(fig.model, fig.goal, fig.cov, fig.base_state, gx, gy, objs, ls)
          .ok());
  ASSERT_EQ(out["x"].size(), 7u);
  ASSERT_EQ(out["y"].size(), 5u);
  for (std::size_t i = 0; i < 7; ++i) EXPECT_EQ(out["x"][i].get<double>(), ls.x[i]);
  const char* names[] = {"EFE1", "EFER", "EFE2", "EFEU"};
  for (std::size_t k = 0; k < 4; ++k) {
    const json& v = out["values"][names[k]];
    const auto& layer = ls.layers[k];
    ASSERT_EQ(v.size(), 7u) << names[k];
    for (Eigen::Index i = 0; i < 7; ++i) {
      ASSERT_EQ(v[static_cast<std::size_t>(i)].size(), 5u);
      for (Eigen::Index j = 0; j < 5; ++j) {
        EXPECT_EQ(v[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)].get<double>(),
                  layer.values(i, j));
      }
    }
    const json& mz = out["minimizers"][names[k]];
    EXPECT_EQ(mz["x"].get<double>(), layer.min_x);
    EXPECT_EQ(mz["y"].get<double>(), layer.min_y);
    EXPECT_EQ(mz["value"].get<double>(), layer.min_value);
    EXPECT_EQ(out["undefined_points"][names[k]].get<int>(), 0);
    // The minimiser is the least value on the grid.
    double least = 1e300;
    for (const json& row : v)
      for (const json& x : row) least = std::min(least, x.get<double>());
    EXPECT_EQ(least, mz["value"].get<double>());
  }
}

TEST(Landscape, PointsAtTheStationAreNullAndCounted) {
  json r = landscape_request();
  r["x"] = json::parse(R"({"min": -1, "max": 1, "n": 3})");
  r["y"] = json::parse(R"({"min": -1, "max": 1, "n": 3})");
  r["components"] = true;
  const json out = api::landscape(r, Limits{});
  const std::string text = api::dump(out);  // no NaN can leave
  EXPECT_EQ(text.find("NaN"), std::string::npos);
  for (const char* n : {"EFE1", "EFER", "EFE2", "EFEU"}) {
    EXPECT_TRUE(out["values"][n][1][1].is_null()) << n;
    EXPECT_TRUE(out["risk"][n][1][1].is_null()) << n;
    EXPECT_EQ(out["undefined_points"][n].get<int>(), 1) << n;
    EXPECT_FALSE(out["minimizers"][n].is_null()) << n;
    EXPECT_FALSE(out["minimizers"][n]["x"].get<double>() == 0 &&
                 out["minimizers"][n]["y"].get<double>() == 0);
    for (std::size_t i = 0; i < 3; ++i) {
      for (std::size_t j = 0; j < 3; ++j) {
        if (i == 1 && j == 1) continue;
        const double v = out["values"][n][i][j].get<double>();
        const double parts =
            out["risk"][n][i][j].get<double>() + out["ambiguity"][n][i][j].get<double>();
        if (std::string(n) == "EFER") {
          EXPECT_EQ(v, out["risk"][n][i][j].get<double>());
        } else {
          EXPECT_NEAR(v, parts, 1e-12 * std::max(1.0, std::fabs(v)));
        }
      }
    }
  }
}

TEST(Landscape, NamedObjectObjectives) {
  json r = landscape_request();
  r["objectives"] = json::parse(R"([{"name": "plain", "approximation": "ET2", "wrap_angles": false},
                                    {"agent": "EFEU", "ut": {"alpha": 0.5}}])");
  const json out = api::landscape(r, Limits{});
  EXPECT_TRUE(out["values"].contains("plain"));
  EXPECT_TRUE(out["values"].contains("EFEU"));
  EXPECT_EQ(out["values"].size(), 2u);
}

TEST(Determinism, SameRequestTwiceGivesByteIdenticalDumps) {
  const Limits l;
  EXPECT_EQ(api::dump(api::filter(filter_request(), l)),
            api::dump(api::filter(filter_request(), l)));
  EXPECT_EQ(api::dump(api::efe(efe_request(), l)), api::dump(api::efe(efe_request(), l)));
  EXPECT_EQ(api::dump(api::landscape(landscape_request(), l)),
            api::dump(api::landscape(landscape_request(), l)));
  // The plan's numbers; its wall-clock time_ms is the one field that may differ.
  json a = api::plan(plan_request(), l), b = api::plan(plan_request(), l);
  a["solver"].erase("time_ms");
  b["solver"].erase("time_ms");
  EXPECT_EQ(api::dump(a), api::dump(b));
}

TEST(Determinism, BodyTextToResponseTextRoundTrip) {
  const Limits l;
  const std::string body = api::dump(plan_request());
  const json out1 = api::plan(api::parse_body(body, l), l);
  const json out2 = api::plan(plan_request(), l);
  EXPECT_EQ(out1["controls"], out2["controls"]);
  // Numbers survive dump -> parse exactly.
  const json back = api::parse_body(api::dump(out1), l);
  EXPECT_EQ(back["controls"], out1["controls"]);
  EXPECT_EQ(back["steps"], out1["steps"]);
}

TEST(Models, ExplicitMatricesBeaconsAndPosition) {
  json r = efe_request();
  r["model"] = explicit_model();
  EXPECT_NO_THROW(api::efe(r, Limits{}));
  r["model"]["sensor"] = json::parse(
      R"({"type": "beacons", "stations": [[0, 0], [2, 0]], "R": [[1e-4,0,0,0],[0,1e-4,0,0],[0,0,1e-4,0],[0,0,0,1e-4]]})");
  r["goal"]["cov"] = json::parse("[[0.5,0,0,0],[0,0.5,0,0],[0,0,0.5,0],[0,0,0,0.5]]");
  const json b = api::efe(r, Limits{});
  EXPECT_EQ(b["steps"][0]["observation"]["mean"].size(), 4u);
  r["model"]["sensor"] = json::parse(R"({"type": "position", "R": [[0.01, 0], [0, 0.01]]})");
  r["goal"] = json::parse(R"({"mean": [0, 1], "cov": [[0.5, 0], [0, 0.5]]})");
  const json p = api::efe(r, Limits{});
  // A linear sensor: ET1 and ET2 agree exactly on the observation moments.
  r["objective"] = json::parse(R"({"approximation": "ET1"})");
  const json p1 = api::efe(r, Limits{});
  EXPECT_EQ(p["steps"][1]["observation"], p1["steps"][1]["observation"]);
  r["model"]["sensor"] =
      json::parse(R"({"type": "range", "station": [1, 1], "R": [[0.01]], "min_range": 0.001})");
  r["goal"] = json::parse(R"({"state": [0, 1, 0, 0], "cov": [[0.5]]})");
  EXPECT_EQ(api::efe(r, Limits{})["steps"][0]["observation"]["mean"].size(), 1u);
}

TEST(Version, NamesTheBuildAndLibraries) {
  const json v = api::version_info();
  EXPECT_EQ(v["name"].get<std::string>(), "efeplan");
  EXPECT_FALSE(v["version"].get<std::string>().empty());
  EXPECT_FALSE(v["build_type"].get<std::string>().empty());
  EXPECT_EQ(v["libraries"]["eigen"].get<std::string>(), "3.4.0");
  EXPECT_TRUE(v["libraries"]["nlohmann_json"].is_string());
  EXPECT_TRUE(v["libraries"].contains("nlopt"));
  EXPECT_TRUE(v["libraries"].contains("sqlite"));
  EXPECT_TRUE(v["libraries"].contains("cpp_httplib"));
}

}  // namespace

namespace {

// The answer with `"response": {...}` against the full one: the same totals
// and controls, bit for bit, and only the parts that were asked for.
void expect_compact_matches(json request, json (*endpoint)(const json&, const Limits&)) {
  const json full = endpoint(request, Limits{});
  ASSERT_TRUE(full.contains("steps"));
  ASSERT_TRUE(full.contains("gradient"));
  for (const bool steps : {false, true}) {
    for (const bool gradient : {false, true}) {
      request["response"] = json::object();
      request["response"]["steps"] = steps;
      request["response"]["gradient"] = gradient;
      const json out = endpoint(request, Limits{});
      EXPECT_EQ(out.contains("steps"), steps);
      EXPECT_EQ(out.contains("gradient"), gradient);
      EXPECT_EQ(out["efe"], full["efe"]);
      for (const char* key : {"steps", "gradient", "controls"}) {
        if (out.contains(key)) {
          EXPECT_EQ(out[key], full[key]) << key;
        }
      }
      if (full.contains("solver")) {
        EXPECT_EQ(out["solver"]["evaluations"], full["solver"]["evaluations"]);
        EXPECT_EQ(out["solver"]["status"], full["solver"]["status"]);
      }
      if (!steps && !gradient) {
        const std::size_t small = api::dump(out).size();
        const std::size_t large = api::dump(full).size();
        std::printf("[compact] %zu bytes in place of %zu\n", small, large);
        EXPECT_LT(small * 5, large);
      }
    }
  }
}

}  // namespace

TEST(Compact, EfeWithoutStepsAndGradientHasTheSameTotals) {
  expect_compact_matches(efe_request(), &api::efe);
}

TEST(Compact, PlanWithoutStepsAndGradientHasTheSameControlsAndEfe) {
  expect_compact_matches(plan_request(), &api::plan);
}

TEST(Compact, ResponseOptionsAreValidated) {
  for (json (*endpoint)(const json&, const Limits&) : {&api::efe, &api::plan}) {
    json r = endpoint == &api::efe ? efe_request() : plan_request();
    r["response"] = json::parse(R"({"steps": "no"})");
    expect_api_error([&] { (void)endpoint(r, Limits{}); }, 422, "wrong_type", "/response/steps");
    r["response"] = json::parse(R"({"gradient": null})");
    expect_api_error([&] { (void)endpoint(r, Limits{}); }, 422, "wrong_type",
                     "/response/gradient");
    r["response"] = json::parse(R"({"covariances": false})");
    expect_api_error([&] { (void)endpoint(r, Limits{}); }, 422, "unknown_field",
                     "/response/covariances");
    r["response"] = json::array();
    expect_api_error([&] { (void)endpoint(r, Limits{}); }, 422, "wrong_type", "/response");
  }
}
