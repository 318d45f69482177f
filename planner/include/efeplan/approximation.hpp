// Gaussian approximations of the joint p(x, y) of Eq. (gauss-approx-joint):
// p(x, y) ~ N([m; mu], [S Gamma; Gamma^T Sigma]) for y = g(x) + v.
//
//  ET1  first-order Taylor, Eq. (taylor1)
//  ET2  second-order Taylor, Eq. (taylor2), with the mean term (1/2) tr(H_i S)
//  UT   unscented transform, Eqs. (ut_spoints)-(ut-sigma-gamma)
//
// Besides (mu, Sigma, Gamma) each approximation also gives the conditional
// covariance C = Sigma - Gamma^T S^-1 Gamma of y given x (Eq. likelihood), in
// the closed form that follows from its own algebra:
//  ET1: C = R
//  ET2: C = R + (1/2) [tr(H_i S H_j S)]_ij
//  UT:  C = R + (beta - alpha^2) s s^T + (1/c) sum_k a_k a_k^T
// with c = D_x + lambda, a_k = (delta_k+ + delta_k-)/2 the half sums of the
// sigma-point deviations delta_k+- = g(m +- sqrt(c) L_k) - g(m) and
// s = (1/c) sum_k a_k = mu - g(m). The UT form is derived in
// docs/unscented-ambiguity.md; it shows that the UT's ambiguity depends on the
// state unless beta = alpha^2 and alpha -> 0, contrary to Theorem 3.
// `conditional_from_definition` computes C directly from (Sigma, Gamma, S) so
// that the closed forms can be checked against the definition.
#pragma once

#include <array>

#include "efeplan/model.hpp"
#include "efeplan/types.hpp"

namespace efeplan {

enum class Approximation { kET1, kET2, kUT };
const char* approximation_name(Approximation a);

struct UtParams {
  // Square root of S used for the sigma points: the symmetric root
  // (sqrt(S) sqrt(S) = S, as in the paper's Eq. (ut_spoints)) or the lower
  // Cholesky factor. Both satisfy L L^T = S; for a non-linear g they give
  // different sigma points and so slightly different moments.
  enum class Sqrt { kSymmetric, kCholesky };
  double alpha = 1e-3;
  double beta = 2.0;
  double kappa = 0.0;
  Sqrt sqrt = Sqrt::kSymmetric;

  // lambda = alpha^2 (D_x + kappa) - D_x; c = D_x + lambda = alpha^2 (D_x + kappa).
  [[nodiscard]] double c(int dx) const { return alpha * alpha * (dx + kappa); }
  // alpha > 0, c > 0, all finite.
  [[nodiscard]] Status validate(int dx) const;
};

// A square root L of an SPD matrix, L L^T = S.
Status matrix_sqrt(const StateMat& S, UtParams::Sqrt kind, StateMat& L);

// The joint Gaussian's observation parameters.
struct JointGaussian {
  ObsVec mu;      // E[y]
  ObsMat Sigma;   // Cov[y]
  CrossMat Gamma; // Cov[x, y], D_x x D_y
  ObsMat C;       // Sigma - Gamma^T S^-1 Gamma, in closed form (see above)
};

// Moments of y and their derivatives with respect to the position p, the
// part of the approximation that the expected free energy needs.
struct ObsMoments {
  ObsVec mu;
  ObsMat Sigma;
  ObsMat C;
  std::array<ObsVec, 2> dmu;
  std::array<ObsMat, 2> dSigma;
  std::array<ObsMat, 2> dC;
  ObsStateMat ut_diff;  // UT only: columns d_k = delta_k+ - delta_k-
};

// Per-covariance data reused across evaluations at different means: the
// position block of S and, for the UT, the scaled position rows of its root.
struct CovarianceContext {
  int dx = 0;
  Mat2 Spp;                          // S[0:2, 0:2]
  StateMat L;                        // UT: L L^T = S
  Eigen::Matrix<double, 2, Eigen::Dynamic, 0, 2, kMaxState> offsets;  // UT: sqrt(c) L[0:2, :]
  double c = 0.0;
};
Status make_covariance_context(const StateMat& S, Approximation approx, const UtParams& ut,
                               CovarianceContext& ctx);

// mu, Sigma, C (and with `gradient`, their derivatives in p) at mean m whose
// position is p, for the covariance in ctx.
Status observation_moments(const Sensor& sensor, const ObsMat& R, Approximation approx,
                           const UtParams& ut, const Vec2& p, const CovarianceContext& ctx,
                           bool gradient, ObsMoments& out);

// The full joint (mu, Sigma, Gamma, C) at N(m, S).
Status approximate(const Sensor& sensor, const ObsMat& R, const StateVec& m, const StateMat& S,
                   Approximation approx, const UtParams& ut, JointGaussian& out);
inline Status et1(const Sensor& s, const ObsMat& R, const StateVec& m, const StateMat& S,
                  JointGaussian& out) {
  return approximate(s, R, m, S, Approximation::kET1, UtParams{}, out);
}
inline Status et2(const Sensor& s, const ObsMat& R, const StateVec& m, const StateMat& S,
                  JointGaussian& out) {
  return approximate(s, R, m, S, Approximation::kET2, UtParams{}, out);
}
inline Status unscented(const Sensor& s, const ObsMat& R, const StateVec& m, const StateMat& S,
                        const UtParams& ut, JointGaussian& out) {
  return approximate(s, R, m, S, Approximation::kUT, ut, out);
}

// Sigma - Gamma^T S^-1 Gamma computed from its definition (Lemma 1).
Status conditional_from_definition(const JointGaussian& joint, const StateMat& S, ObsMat& C);

// Ambiguity of Lemma 1 from the conditional covariance:
// (D_y/2) ln(2 pi e) + (1/2) ln|C|. Fails if C is not positive definite.
Status ambiguity(const ObsMat& C, double& value);

// KL(N(mu1, S1) || N(mu2, S2)), Eq. (risk); `angles` marks outputs whose
// mean difference is wrapped into (-pi, pi] (bit i for output i).
Status gaussian_kl(const ObsVec& mu1, const ObsMat& S1, const ObsVec& mu2, const ObsMat& S2,
                   unsigned angles, double& value);

}  // namespace efeplan
