// /v1/plan with the server's defaults (no `solver` options): the default
// strategy finds the best plan of problems where one local run does not, and
// its report is true. Each expected value comes from an independent solve of
// the same problem: a dense grid of constant-control starts, each run to a
// tight tolerance by the `single` strategy, and the best kept.
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "api_test_support.hpp"

namespace {

using namespace efeplan_api_test;
namespace api = efeplan::api;

// The best of many single L-BFGS runs from constant-control starts on a grid
// of the box (and from zeros), each with a tight objective tolerance.
double dense_single_best(json request) {
  double best = std::numeric_limits<double>::infinity();
  const int T = request["horizon"].get<int>();
  for (int a = -4; a <= 4; ++a) {
    for (int b = -4; b <= 4; ++b) {
      json r = request;
      json u = json::array();
      for (int t = 0; t < T; ++t) u.push_back(json::array({a / 4.0, b / 4.0}));
      r["initial_controls"] = u;
      r["solver"] = json::parse(
          R"({"strategy": "single", "algorithm": "LD_LBFGS", "relative_tolerance": 1e-14,
              "max_evaluations": 20000, "time_limit_ms": 0})");
      const json out = api::plan(r, Limits{});
      best = std::min(best, out["efe"]["total"].get<double>());
    }
  }
  return best;
}

// The projected gradient of the answer, from its own controls and gradient.
double projected_gradient(const json& out, double lo, double hi) {
  double m = 0;
  for (std::size_t t = 0; t < out["controls"].size(); ++t) {
    for (std::size_t j = 0; j < out["controls"][t].size(); ++j) {
      const double u = out["controls"][t][j].get<double>();
      const double g = out["gradient"][t][j].get<double>();
      const double w = std::max(1.0, hi - lo);
      const bool held = (u <= lo + 1e-9 * w && g > 0) || (u >= hi - 1e-9 * w && g < 0);
      if (!held) m = std::max(m, std::abs(g));
    }
  }
  return m;
}

void expect_true_report(const json& out) {
  const json& s = out["solver"];
  const double pg = projected_gradient(out, -1.0, 1.0);
  EXPECT_DOUBLE_EQ(s["projected_gradient_norm"].get<double>(), pg);
  const double tol = s["gradient_tolerance"].get<double>();
  EXPECT_NEAR(tol, 1e-6 * std::max(1.0, std::abs(out["efe"]["total"].get<double>())), 1e-15);
  EXPECT_EQ(s["converged"].get<bool>(), s["status"] == "converged");
  if (s["status"] == "converged") {
    EXPECT_LE(pg, tol);
  }
}

// A belief moving towards the station, ET2 without ambiguity: one SLSQP run
// from zeros used to stop after one evaluation and call it converged.
json approaching_station() {
  json r = json::object();
  r["model"] = json::parse(R"({
    "dynamics": {"preset": "double_integrator_2d", "dt": 0.5, "sigma": [0.1, 0.1]},
    "sensor": {"type": "range_bearing", "station": [0, 0], "R": [[0.01, 0], [0, 0.01]]}})");
  r["belief"] = json::parse(R"({"mean": [-0.41, 0.38, 0.18, -0.18],
    "cov": [[0.41,0,0,0],[0,0.41,0,0],[0,0,0.41,0],[0,0,0,0.41]]})");
  r["goal"] = json::parse(R"({"state": [-1.155, 1.065, 0, 0], "cov": [[0.8, 0], [0, 0.8]]})");
  r["objective"] = json::parse(R"({"agent": "EFER"})");
  r["horizon"] = 5;
  return r;
}

TEST(PlanStrategy, ApproachingTheStationReachesTheBestPlanAndSaysSoTruly) {
  const json request = approaching_station();
  const json out = api::plan(request, Limits{});
  const double reference = dense_single_best(request);
  RecordProperty("efe", std::to_string(out["efe"]["total"].get<double>()));
  RecordProperty("reference", std::to_string(reference));
  EXPECT_EQ(out["solver"]["status"], "converged");
  EXPECT_EQ(out["solver"]["strategy"], "auto");
  EXPECT_GT(out["solver"]["evaluations"].get<int>(), 1);
  EXPECT_NEAR(out["efe"]["total"].get<double>(), reference, 1e-6 * std::abs(reference));
  // Without the control prior's constant, 5 (D_u / 2) ln(2 pi / eta) with
  // eta = 1e-8: the EFE that one L-BFGS run from zeros reached was 10.94.
  const double constant = 5 * std::log(2 * M_PI / 1e-8);
  EXPECT_LT(out["efe"]["total"].get<double>() - constant, 10.94);
  expect_true_report(out);

  // The old single SLSQP run from zeros, asked for explicitly, is reported
  // for what it is.
  json old = request;
  old["solver"] = json::parse(R"({"strategy": "single", "algorithm": "LD_SLSQP"})");
  const json o = api::plan(old, Limits{});
  expect_true_report(o);
  if (o["efe"]["total"].get<double>() > 1.001 * reference) {
    EXPECT_NE(o["solver"]["status"], "converged");
  }
}

// The paper's first step with wrapped bearings: the problem is symmetric in
// x1 -> -x1, so u1 = 0 on every step is a stationary point (a saddle); the
// best plans leave the symmetry line to either side.
TEST(PlanStrategy, PaperFirstStepWithWrappedBearingsLeavesTheMirrorLine) {
  json request = plan_request();
  request.erase("solver");
  request["objective"] = json::parse(R"({"agent": "EFE2"})");  // wrap_angles: true
  const json out = api::plan(request, Limits{});
  const double ra = out["efe"]["risk"].get<double>() + out["efe"]["ambiguity"].get<double>();
  RecordProperty("risk_plus_ambiguity", std::to_string(ra));
  EXPECT_EQ(out["solver"]["status"], "converged");
  EXPECT_EQ(out["solver"]["curvature"], "minimum");
  double max_u1 = 0;
  for (const auto& row : out["controls"]) max_u1 = std::max(max_u1, std::abs(row[0].get<double>()));
  EXPECT_GT(max_u1, 0.1) << "the plan stays on the mirror line";
  expect_true_report(out);

  // On the line: a single run from zeros keeps u1 = 0 exactly (the gradient
  // in u1 is zero there by symmetry) and ends higher.
  json line = request;
  line["solver"] = json::parse(R"({"strategy": "single", "relative_tolerance": 1e-14})");
  const json l = api::plan(line, Limits{});
  for (const auto& row : l["controls"]) EXPECT_EQ(row[0].get<double>(), 0.0);
  const double ra_line = l["efe"]["risk"].get<double>() + l["efe"]["ambiguity"].get<double>();
  EXPECT_GT(out["efe"]["total"].get<double>(), 0.0);
  EXPECT_LT(out["efe"]["total"].get<double>(), l["efe"]["total"].get<double>() - 1.0);
  EXPECT_LT(ra, ra_line - 1.0);

  // Both sides are equally good: the mirror image of the plan has the same
  // EFE (independently evaluated by /v1/efe).
  json efe = request;
  efe.erase("horizon");
  efe.erase("control_bounds");
  json mirrored = out["controls"];
  for (auto& row : mirrored) row[0] = -row[0].get<double>();
  efe["controls"] = mirrored;
  const json m = api::efe(efe, Limits{});
  EXPECT_NEAR(m["efe"]["total"].get<double>(), out["efe"]["total"].get<double>(),
              1e-9 * std::abs(out["efe"]["total"].get<double>()));

  // And the dense reference agrees with the default plan.
  const double reference = dense_single_best(request);
  EXPECT_NEAR(out["efe"]["total"].get<double>(), reference, 1e-6 * std::abs(reference));
}

TEST(PlanStrategy, SameRequestSamePlanBitForBit) {
  json request = plan_request();
  request.erase("solver");
  json x = api::plan(request, Limits{});
  json y = api::plan(request, Limits{});
  for (json* j : {&x, &y}) (*j)["solver"].erase("time_ms");
  EXPECT_EQ(x, y);
}

TEST(PlanStrategy, SolverOptionsAreValidated) {
  struct Bad {
    const char* solver;
    const char* path;
  };
  for (const Bad& b : {Bad{R"({"strategy": "best"})", "/solver/strategy"},
                       Bad{R"({"gradient_tolerance": 0})", "/solver/gradient_tolerance"},
                       Bad{R"({"gradient_tolerance": 2})", "/solver/gradient_tolerance"},
                       Bad{R"({"starts": -1})", "/solver/starts"},
                       Bad{R"({"starts": 65})", "/solver/starts"},
                       Bad{R"({"max_escapes": 1.5})", "/solver/max_escapes"},
                       Bad{R"({"strategy": "single", "starts": 2})", "/solver/starts"}}) {
    json request = plan_request();
    request["solver"] = json::parse(b.solver);
    try {
      (void)api::plan(request, Limits{});
      ADD_FAILURE() << b.solver << " was accepted";
    } catch (const ApiError& e) {
      EXPECT_EQ(e.status(), 422) << b.solver;
      EXPECT_EQ(e.path(), b.path) << b.solver << ": " << e.what();
    }
  }
}

}  // namespace
