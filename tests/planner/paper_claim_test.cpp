// The qualitative claim of Section 5 on the paper's experiment
// (presets::kouw2024, agents EFE1, EFE2, EFER, 30 steps): the EFE2 agent keeps
// a larger minimum distance to the sensor station than EFE1 and EFER.
//
// Repetitions share their noise across agents (common random numbers), so
// the test is on paired differences: mean(d) > 2 SE(d) for
// d_r = min-distance(EFE2, r) - min-distance(other, r). The number of
// repetitions can be raised with EFEPLAN_CLAIM_REPS.
#include "test_support.hpp"  // first: see the note on -Wnull-dereference

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <iomanip>
#include <iostream>
#include <limits>
#include <vector>

#include "efeplan/presets.hpp"
#include "efeplan/simulation.hpp"

namespace efeplan_test {
namespace {

using efeplan::Trial;

int repetitions() {
  if (const char* s = std::getenv("EFEPLAN_CLAIM_REPS")) {
    const int n = std::atoi(s);
    if (n >= 10) return n;
  }
  return 100;
}

double min_station_distance(const Trial& t) {
  double d = std::numeric_limits<double>::infinity();
  for (const auto& x : t.true_states)
    d = std::min(d, Vec(x).head<2>().norm());  // station at the origin
  return d;
}

double mean_position_error(const Trial& t) {
  double e = 0;
  for (size_t k = 1; k < t.true_states.size(); ++k)
    e += (Vec(t.true_states[k]).head<2>() - Vec(t.estimates[k].mean).head<2>()).norm();
  return e / static_cast<double>(t.true_states.size() - 1);
}

struct Paired {
  double mean = 0, se = 0;
  int n = 0;
};

Paired paired(const std::vector<double>& a, const std::vector<double>& b,
              const std::vector<bool>& ok) {
  Paired p;
  std::vector<double> d;
  for (size_t r = 0; r < a.size(); ++r)
    if (ok[r]) d.push_back(a[r] - b[r]);
  p.n = static_cast<int>(d.size());
  for (double v : d) p.mean += v / p.n;
  double ss = 0;
  for (double v : d) ss += (v - p.mean) * (v - p.mean);
  p.se = p.n > 1 ? std::sqrt(ss / (p.n - 1) / p.n) : std::numeric_limits<double>::infinity();
  return p;
}

TEST(PaperClaim, Efe2KeepsFurtherFromTheStationThanEfe1AndEfer) {
  const efeplan::Scenario sc = efeplan::presets::kouw2024();
  const std::vector<efeplan::Agent> agents = efeplan::presets::kouw2024_agents();
  ASSERT_EQ(agents.size(), 3u);
  ASSERT_EQ(agents[0].name, "EFE1");
  ASSERT_EQ(agents[1].name, "EFE2");
  ASSERT_EQ(agents[2].name, "EFER");
  efeplan::MonteCarloOptions o;
  o.repetitions = repetitions();
  o.seed = 2024;
  o.threads = 2;
  efeplan::MonteCarloResult res;
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(efeplan::run_monte_carlo(sc, agents, o, res).ok());
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const size_t R = static_cast<size_t>(o.repetitions);
  std::vector<std::vector<double>> mind(3, std::vector<double>(R)), err(3, std::vector<double>(R));
  std::vector<bool> ok(R, true);
  std::vector<int> failed(3, 0);
  for (size_t a = 0; a < 3; ++a) {
    for (size_t r = 0; r < R; ++r) {
      const Trial& t = res.trials[a][r];
      if (!t.status.ok() || static_cast<int>(t.true_states.size()) != sc.steps + 1) {
        ok[r] = false;
        ++failed[a];
        continue;
      }
      mind[a][r] = min_station_distance(t);
      err[a][r] = mean_position_error(t);
    }
  }
  const Paired d21 = paired(mind[1], mind[0], ok), d2r = paired(mind[1], mind[2], ok);
  const Paired e21 = paired(err[1], err[0], ok), e2r = paired(err[1], err[2], ok);
  std::ostringstream os;
  os << std::setprecision(4);
  os << "[paper claim] kouw2024, " << R << " repetitions x 3 agents x " << sc.steps << " steps, "
     << secs << " s wall on 2 threads\n";
  for (size_t a = 0; a < 3; ++a) {
    const auto& s = res.summaries[a];
    os << "  " << s.name << ": min distance to station " << s.min_station_distance_mean << " +- "
       << s.min_station_distance_se << ", final distance to goal " << s.final_distance_mean
       << " +- " << s.final_distance_se << ", estimation error " << s.estimation_error_mean
       << " +- " << s.estimation_error_se << ", lost " << s.lost_fraction << ", failed trials "
       << failed[a] << ", plan ms median " << s.plan_ms_median << " max " << s.plan_ms_max
       << ", max |x1| of mean path " << s.true_mean.col(0).cwiseAbs().maxCoeff() << "\n";
  }
  os << "  paired min-distance difference EFE2 - EFE1: " << d21.mean << " +- " << d21.se << " (n "
     << d21.n << ", z " << d21.mean / d21.se << ")\n";
  os << "  paired min-distance difference EFE2 - EFER: " << d2r.mean << " +- " << d2r.se << " (n "
     << d2r.n << ", z " << d2r.mean / d2r.se << ")\n";
  os << "  paired estimation-error difference EFE2 - EFE1: " << e21.mean << " +- " << e21.se
     << "; EFE2 - EFER: " << e2r.mean << " +- " << e2r.se << " (reported, not asserted)\n";
  std::cout << os.str();
  RecordProperty("d_EFE2_EFE1_mean", fmt(d21.mean));
  RecordProperty("d_EFE2_EFE1_se", fmt(d21.se));
  RecordProperty("d_EFE2_EFER_mean", fmt(d2r.mean));
  RecordProperty("d_EFE2_EFER_se", fmt(d2r.se));
  ASSERT_GE(d21.n, static_cast<int>(R) * 9 / 10) << "too many failed trials";
  EXPECT_GT(d21.mean, 2 * d21.se)
      << "EFE2 does not keep significantly further from the station than EFE1";
  EXPECT_GT(d2r.mean, 2 * d2r.se)
      << "EFE2 does not keep significantly further from the station than EFER";
}

}  // namespace
}  // namespace efeplan_test
