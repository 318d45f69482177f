// efeplan-figures OUTDIR: the data behind the documentation's figures, as
// CSV: the kouw2024 experiment (100 repetitions of EFE1, EFE2, EFER) with the
// paper's plain bearing and with wrapped bearings (mean true trajectory with
// its standard error, and every repetition), and the Figure 2 landscape.
#include <cstdio>
#include <string>

#include "efeplan/presets.hpp"

namespace {

using namespace efeplan;

// The planning strategy of the experiments: the preset's (the paper's single
// L-BFGS run) unless --strategy auto is given.
Strategy g_strategy = Strategy::kSingle;

bool experiment(const std::string& dir, bool wrap) {
  Scenario sc = presets::kouw2024();
  sc.plan.solver.strategy = g_strategy;
  std::vector<Agent> agents = presets::kouw2024_agents();
  for (Agent& a : agents) a.objective.wrap_angles = wrap;
  MonteCarloOptions opt;
  opt.repetitions = 100;
  opt.seed = 1;
  MonteCarloResult r;
  const Status st = run_monte_carlo(sc, agents, opt, r);
  if (!st.ok()) {
    std::fprintf(stderr, "%s\n", st.message.c_str());
    return false;
  }
  const std::string tag = wrap ? "wrapped" : "plain";
  for (size_t a = 0; a < agents.size(); ++a) {
    const AgentSummary& s = r.summaries[a];
    std::FILE* f = std::fopen((dir + "/experiment-" + tag + "-" + s.name + "-mean.csv").c_str(), "w");
    if (f == nullptr) return false;
    for (int k = 0; k < s.true_mean.rows(); ++k) {
      std::fprintf(f, "%d %.6f %.6f %.6f %.6f %.6f %.6f\n", k, s.true_mean(k, 0), s.true_mean(k, 1),
                   s.true_se(k, 0), s.true_se(k, 1), s.estimate_mean(k, 0), s.estimate_mean(k, 1));
    }
    std::fclose(f);
    f = std::fopen((dir + "/experiment-" + tag + "-" + s.name + "-trials.csv").c_str(), "w");
    if (f == nullptr) return false;
    for (const Trial& t : r.trials[a]) {
      for (const StateVec& x : t.true_states) std::fprintf(f, "%.6f %.6f\n", x(0), x(1));
      std::fprintf(f, "\n");
    }
    std::fclose(f);
    int right = 0;
    for (const Trial& t : r.trials[a]) {
      double far = 0;
      for (const StateVec& x : t.true_states) {
        if (std::abs(x(0)) > std::abs(far)) far = x(0);
      }
      right += far > 0 ? 1 : 0;
    }
    std::printf("%s %s: final %.3f +- %.3f, min station %.3f +- %.3f, estimation error %.4f +- %.4f, "
                "lost %.2f, right side %d/100\n",
                tag.c_str(), s.name.c_str(), s.final_distance_mean, s.final_distance_se,
                s.min_station_distance_mean, s.min_station_distance_se, s.estimation_error_mean,
                s.estimation_error_se, s.lost_fraction, right);
  }
  return true;
}

bool landscape(const std::string& dir, bool wrap) {
  presets::Figure2 f = presets::figure2();
  for (Objective& o : f.objectives) o.wrap_angles = wrap;
  const std::string tag = wrap ? "wrapped" : "plain";
  Landscape out;
  const Status st = compute_landscape(f.model, f.goal, f.cov, f.base_state, f.x, f.y, f.objectives, out);
  if (!st.ok()) return false;
  const char* names[] = {"EFE1", "EFER", "EFE2", "EFEU"};
  for (size_t o = 0; o < out.layers.size(); ++o) {
    const LandscapeLayer& L = out.layers[o];
    std::FILE* fp = std::fopen((dir + "/landscape-" + tag + "-" + names[o] + ".csv").c_str(), "w");
    if (fp == nullptr) return false;
    for (size_t i = 0; i < out.x.size(); ++i) {
      for (size_t j = 0; j < out.y.size(); ++j) {
        std::fprintf(fp, "%.5f %.5f %.6f\n", out.x[i], out.y[j],
                     L.values(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)));
      }
      std::fprintf(fp, "\n");
    }
    std::fclose(fp);
    fp = std::fopen((dir + "/landscape-" + tag + "-" + names[o] + "-min.csv").c_str(), "w");
    if (fp == nullptr) return false;
    std::fprintf(fp, "%.5f %.5f\n", L.min_x, L.min_y);
    std::fclose(fp);
    std::printf("landscape (%s bearing) %s: minimiser (%.3f, %.3f) value %.4f\n", tag.c_str(),
                names[o], L.min_x, L.min_y, L.min_value);
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  // efeplan-figures [DIR] [--strategy auto|single]
  std::string dir = ".";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--strategy" && i + 1 < argc) {
      g_strategy = std::string(argv[++i]) == "auto" ? Strategy::kAuto : Strategy::kSingle;
    } else {
      dir = a;
    }
  }
  if (!experiment(dir, false) || !experiment(dir, true) || !landscape(dir, false) ||
      !landscape(dir, true)) {
    return 1;
  }
  return 0;
}
