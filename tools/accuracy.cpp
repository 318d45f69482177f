// efeplan-accuracy: where ET1, ET2, UT, CKF and GH disagree with a Monte
// Carlo reference on the paper's set-up (docs/accuracy.md).
//   efeplan-accuracy DIR [SAMPLES_PER_POINT]
// prints the moments and errors at three beliefs of the experiment and
// writes DIR/error-S{1,0.05}-NAME.csv: KL(reference || approximation) on p(y)
// over x1 in [-1.5, 1.5], x2 in [-0.8, 2.2] (Figure 2's window), and
// DIR/ambiguity-S0.05.csv: each approximation's ambiguity and the
// reference's along the x2 axis.
#include <cstdio>
#include <cstdlib>
#include <string>

#include "efeplan/landscape.hpp"
#include "efeplan/moments.hpp"
#include "efeplan/presets.hpp"

using namespace efeplan;

namespace {

std::vector<Objective> every_approximation() {
  std::vector<Objective> out;
  for (const ApproximationType* t : approximation_types()) {
    Objective o;
    (void)Approximation::find(t->name, o.approximation);
    out.push_back(o);
  }
  return out;
}

void table(const Model& m, const char* label, const Gaussian& b) {
  ReferenceMoments ref;
  const Status st = reference_moments(m.sensor, m.R, b, 1000000, 1, ref);
  if (!st.ok()) {
    std::printf("%s: reference failed: %s\n", label, st.message.c_str());
    return;
  }
  std::printf("\n%s: reference (10^6 samples) mean [%.5f, %.5f] (se %.1e), var [%.3e, %.3e], "
              "ambiguity %.3f (exact H(y|x) %.3f)\n",
              label, ref.mean(0), ref.mean(1), ref.mean_se.maxCoeff(), ref.cov(0, 0),
              ref.cov(1, 1), ref.ambiguity, ref.exact_conditional_entropy);
  std::printf("  %-4s %10s %10s %10s %10s %10s\n", "", "KL", "mean err", "cov err", "C err",
              "ambiguity");
  for (const Objective& o : every_approximation()) {
    JointGaussian j;
    ApproximationError e;
    double amb = 0;
    Status s = approximate(m.sensor, m.R, b.mean, b.cov, o.approximation, o.ut, j);
    if (s.ok()) s = approximation_error(m.sensor, j, ref, e);
    if (s.ok()) s = ambiguity(j.C, amb);
    if (!s.ok()) {
      std::printf("  %-4s failed: %s\n", approximation_name(o.approximation), s.message.c_str());
      continue;
    }
    std::printf("  %-4s %10.3e %10.3e %10.3e %10.3e %10.3f\n", approximation_name(o.approximation),
                e.kl, e.mean, e.cov, e.conditional_cov, amb);
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: efeplan-accuracy DIR [SAMPLES_PER_POINT]\n");
    return 2;
  }
  const std::string dir = argv[1];
  const long long per_point = argc > 2 ? std::atoll(argv[2]) : 2000;
  const Scenario sc = presets::kouw2024();
  const Model& m = sc.model;

  table(m, "start m0 = [0, -1, 0, 0], S0 = 0.5 I", sc.initial_belief);
  Gaussian mid;
  mid.mean = StateVec::Zero(4);
  mid.mean(1) = -0.4;
  mid.cov = StateMat::Identity(4, 4) * 0.01;
  table(m, "mid-course m = [0, -0.4, 0, 0], S = 0.01 I", mid);
  Gaussian near = mid;
  near.mean(0) = 0.1;
  near.mean(1) = -0.1;
  table(m, "near the station m = [0.1, -0.1, 0, 0], S = 0.01 I", near);

  for (double s : {1.0, 0.05}) {
    Landscape ls;
    GridAxis x{-1.5, 1.5, 61}, y{-0.8, 2.2, 61};
    const Status st = compute_error_landscape(m, StateMat::Identity(4, 4) * s, StateVec::Zero(4),
                                              x, y, every_approximation(), per_point, 1, ls);
    if (!st.ok()) {
      std::fprintf(stderr, "error map failed: %s\n", st.message.c_str());
      return 1;
    }
    const auto types = approximation_types();
    for (size_t k = 0; k < ls.layers.size(); ++k) {
      const std::string path = dir + "/error-S" + (s == 1.0 ? "1" : "0.05") + "-" +
                               types[k]->name + ".csv";
      FILE* f = std::fopen(path.c_str(), "w");
      if (f == nullptr) return 1;
      double worst = 0, sum = 0;
      int n = 0;
      for (int i = 0; i < x.n; ++i) {
        for (int j = 0; j < y.n; ++j) {
          const double v = ls.layers[k].defined(i, j) ? ls.layers[k].values(i, j) : -1;
          std::fprintf(f, "%.6f %.6f %.6e\n", ls.x[static_cast<size_t>(i)],
                       ls.y[static_cast<size_t>(j)], v);
          if (v >= 0) {
            worst = std::max(worst, v);
            sum += v;
            ++n;
          }
        }
        std::fprintf(f, "\n");
      }
      std::fclose(f);
      std::printf("error map S = %.2f I, %s: mean KL %.3e, max %.3e over %d points\n", s,
                  types[k]->name.c_str(), n ? sum / n : 0.0, worst, n);
    }
  }
  // Ambiguity along the x2 axis at S = 0.05 I.
  const std::string path = dir + "/ambiguity-S0.05.csv";
  FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) return 1;
  std::fprintf(f, "# x2 reference");
  for (const ApproximationType* t : approximation_types()) std::fprintf(f, " %s", t->name.c_str());
  std::fprintf(f, "\n");
  for (int i = 0; i <= 60; ++i) {
    Gaussian b;
    b.mean = StateVec::Zero(4);
    b.mean(0) = 0.05;
    b.mean(1) = -1.5 + 3.0 * i / 60.0;
    b.cov = StateMat::Identity(4, 4) * 0.05;
    ReferenceMoments ref;
    if (!reference_moments(m.sensor, m.R, b, 200000, 1, ref).ok()) continue;
    std::fprintf(f, "%.4f %.5f", b.mean(1), ref.ambiguity);
    for (const Objective& o : every_approximation()) {
      JointGaussian j;
      double amb = 0;
      if (approximate(m.sensor, m.R, b.mean, b.cov, o.approximation, o.ut, j).ok() &&
          ambiguity(j.C, amb).ok()) {
        std::fprintf(f, " %.5f", amb);
      } else {
        std::fprintf(f, " nan");
      }
    }
    std::fprintf(f, "\n");
  }
  std::fclose(f);
  return 0;
}
