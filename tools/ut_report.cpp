// efeplan-ut-report: what the unscented transform's ambiguity does across
// states. Prints, for the Figure 2 sensor (range and bearing, R = 1e-6 I) at
// S = I, the ambiguity minus Theorem 1's constant (D_y/2) ln(2 pi e) +
// (1/2) ln|R| for ET1, ET2 and the UT at several alpha and beta, with the UT
// value computed twice: from its closed form and from the definition
// Sigma - Gamma^T S^-1 Gamma (in brackets).
#include <Eigen/LU>
#include <cmath>
#include <cstdio>

#include "efeplan/approximation.hpp"
#include "efeplan/linalg.hpp"
#include "efeplan/presets.hpp"

int main() {
  using namespace efeplan;
  const Model m = presets::figure2().model;
  // A state covariance with correlated position components and a
  // position-velocity coupling, so that the symmetric and Cholesky roots
  // give different sigma points.
  StateMat S = StateMat::Identity(4, 4);
  S(0, 1) = S(1, 0) = 0.4;
  S(1, 1) = 0.6;
  S(0, 2) = S(2, 0) = 0.3;
  const double base = std::log(2.0 * kPi * std::exp(1.0)) + 0.5 * std::log(m.R.determinant());
  const double alphas[] = {1e-3, 0.5, 1.0};
  const double betas[] = {0.0, 2.0};
  for (auto sq : {UtParams::Sqrt::kSymmetric, UtParams::Sqrt::kCholesky}) {
    std::printf("UT square root: %s\n", sq == UtParams::Sqrt::kSymmetric ? "symmetric" : "cholesky");
    std::printf("| range | ET1 | ET2 |");
    for (double a : alphas) {
      for (double b : betas) std::printf(" UT a=%g b=%g |", a, b);
    }
    std::printf("\n|---|---|---|");
    for (int i = 0; i < 6; ++i) std::printf("---|");
    std::printf("\n");
    for (double r : {0.25, 0.5, 1.0, 2.0, 4.0}) {
      StateVec x = StateVec::Zero(4);
      x(0) = r * std::cos(0.7);
      x(1) = r * std::sin(0.7);
      std::printf("| %.2f |", r);
      JointGaussian j;
      double v = 0;
      for (auto ap : {Approximation::kET1, Approximation::kET2}) {
        if (!approximate(m.sensor, m.R, x, S, ap, UtParams{}, j).ok() || !ambiguity(j.C, v).ok()) return 1;
        std::printf(" %.3f |", v - base);
      }
      for (double a : alphas) {
        for (double b : betas) {
          UtParams u;
          u.alpha = a;
          u.beta = b;
          u.sqrt = sq;
          ObsMat C;
          double v2 = 0;
          if (!approximate(m.sensor, m.R, x, S, Approximation::kUT, u, j).ok() ||
              !ambiguity(j.C, v).ok() || !conditional_from_definition(j, S, C).ok() ||
              !ambiguity(C, v2).ok()) {
            return 1;
          }
          std::printf(" %.3f (%.3f) |", v - base, v2 - base);
        }
      }
      std::printf("\n");
    }
    std::printf("\n");
  }
  return 0;
}
