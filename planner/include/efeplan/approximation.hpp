// Gaussian approximations of the joint p(x, y) of Eq. (gauss-approx-joint):
// p(x, y) ~ N([m; mu], [S Gamma; Gamma^T Sigma]) for y = g(x_s) + v.
//
// An approximation is one file in planner/src/approximations/ (with its
// test): its wire name, its parameters (as data, params.hpp) and a rule that
// gives, at a mean m and a covariance S,
//   - the moments mu, Sigma and the conditional covariance
//     C = Sigma - Gamma^T S^-1 Gamma of y given x (Lemma 1), and their
//     derivatives in the read components of m (for the exact EFE gradient);
//   - the full joint with the cross-covariance Gamma (for the filter).
// The build collects the files into the registry (approximation_types()).
//
//  ET1  first-order Taylor, Eq. (taylor1): C = R
//  ET2  second-order Taylor, Eq. (taylor2): C = R + (1/2) [tr(H_i S H_j S)]_ij
//  UT   unscented transform, Eqs. (ut_spoints)-(ut-sigma-gamma), in the
//       closed form of docs/unscented-ambiguity.md
//  CKF  third-degree spherical-radial cubature: 2 D_x points m +- sqrt(D_x) L_k
//  GH   tensor-product Gauss-Hermite of order p over the read components
//
// Every rule works in the read components x_s of the state: y depends on
// them alone, so its moments depend on m_s and S_ss, and the other
// components enter Gamma through S[:, s].
#pragma once

#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "efeplan/model.hpp"
#include "efeplan/params.hpp"
#include "efeplan/types.hpp"

namespace efeplan {

struct ApproximationType;

// Which approximation: a handle by wire name into the registry. The paper's
// three have named constants for C++ callers; any registered one is
// Approximation::named("CKF").
class Approximation {
 public:
  constexpr Approximation() = default;
  constexpr explicit Approximation(std::string_view name) : name_(name) {}
  static const Approximation kET1, kET2, kUT;
  // The registered approximation of that name (its handle), or nullopt.
  static bool find(std::string_view name, Approximation& out);
  [[nodiscard]] constexpr std::string_view name() const { return name_; }
  [[nodiscard]] const ApproximationType* type() const;
  friend constexpr bool operator==(Approximation a, Approximation b) {
    return a.name_ == b.name_;
  }

 private:
  std::string_view name_ = "ET2";
};
inline constexpr Approximation Approximation::kET1{"ET1"};
inline constexpr Approximation Approximation::kET2{"ET2"};
inline constexpr Approximation Approximation::kUT{"UT"};

const char* approximation_name(Approximation a);

// Parameters of the sigma-point and quadrature rules (the block "ut", "ckf"
// or "gh" of a request; each rule declares which fields it takes).
struct UtParams {
  // Square root of S used for the points: the symmetric root
  // (sqrt(S) sqrt(S) = S, as in the paper's Eq. (ut_spoints)) or the lower
  // Cholesky factor. Both satisfy L L^T = S; for a non-linear g they give
  // different points and so slightly different moments.
  enum class Sqrt { kSymmetric, kCholesky };
  double alpha = 1e-3;  // UT
  double beta = 2.0;    // UT
  double kappa = 0.0;   // UT
  Sqrt sqrt = Sqrt::kSymmetric;
  int order = 5;        // GH: points per read component

  // lambda = alpha^2 (D_x + kappa) - D_x; c = D_x + lambda = alpha^2 (D_x + kappa).
  [[nodiscard]] double c(int dx) const { return alpha * alpha * (dx + kappa); }
  // alpha > 0, c > 0, all finite.
  [[nodiscard]] Status validate(int dx) const;
};
using RuleParams = UtParams;

// A square root L of an SPD matrix, L L^T = S.
Status matrix_sqrt(const StateMat& S, UtParams::Sqrt kind, StateMat& L);
Status matrix_sqrt(const ReadMat& S, UtParams::Sqrt kind, ReadMat& L);

// The joint Gaussian's observation parameters.
struct JointGaussian {
  ObsVec mu;      // E[y]
  ObsMat Sigma;   // Cov[y]
  CrossMat Gamma; // Cov[x, y], D_x x D_y
  ObsMat C;       // Sigma - Gamma^T S^-1 Gamma, in the rule's closed form
};

// Moments of y and their derivatives in the read components z = m_s, the
// part of the approximation that the expected free energy needs.
struct ObsMoments {
  ObsVec mu;
  ObsMat Sigma;
  ObsMat C;
  std::array<ObsVec, kMaxRead> dmu;
  std::array<ObsMat, kMaxRead> dSigma;
  std::array<ObsMat, kMaxRead> dC;
};

// Per-covariance data reused across evaluations at different means: S at the
// read components and, for the point rules, the points' offsets from the
// mean in the read components with their weights.
struct CovarianceContext {
  int dx = 0;
  ReadMat Sss;   // S_ss
  StateMat L;    // UT, CKF: L L^T = S
  double c = 0.0;
  // UT: sqrt(c) L[s, :] (n_s x D_x).
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxRead, kMaxState> offsets;
  // CKF, GH: point i is z + offset[i] with weight w[i] and standardised
  // coordinate zeta[i] (chi_i - m = K zeta_i); Gamma = K G, G = sum_i w_i
  // zeta_i (y_i - mu)^T.
  std::vector<ReadVec> point_offset;
  std::vector<StateVec> zeta;
  std::vector<double> weight;
  StateMat K;
};

// The rule an approximation file implements.
class ApproximationRule {
 public:
  virtual ~ApproximationRule() = default;
  // Parameters valid for this state and sensor (the field named on failure).
  [[nodiscard]] virtual Status validate(const UtParams& p, const Sensor& sensor, int dx) const;
  virtual Status prepare(const Sensor& sensor, const StateMat& S, const UtParams& p,
                         CovarianceContext& ctx) const = 0;
  // mu, Sigma, C at a mean whose read components are z; with `gradient`
  // also their derivatives in z. Allocates nothing.
  virtual Status moments(const Sensor& sensor, const ObsMat& R, const UtParams& p,
                         const ReadVec& z, const CovarianceContext& ctx, bool gradient,
                         ObsMoments& out) const = 0;
  // The joint at N(m, S) (ctx prepared for S), Gamma included.
  virtual Status joint(const Sensor& sensor, const ObsMat& R, const UtParams& p,
                       const StateVec& m, const StateMat& S, const CovarianceContext& ctx,
                       JointGaussian& out) const = 0;
};

// A registry entry: one per file in planner/src/approximations/.
struct ApproximationType {
  std::string name;         // wire name, "ET2"
  std::string description;  // one line
  std::string params_key;   // the request block of its parameters ("ut"), or ""
  std::vector<ParamSpec> params;  // fields of that block (names of UtParams fields)
  const ApproximationRule* rule = nullptr;
};

const std::vector<const ApproximationType*>& approximation_types();
const ApproximationType* find_approximation_type(std::string_view name);

// Set or read a UtParams field by its wire name ("alpha", "sqrt", "order");
// false for an unknown name.
bool set_rule_param(UtParams& p, std::string_view name, double value);
bool get_rule_param(const UtParams& p, std::string_view name, double& value);

// The per-covariance data for S under `approx`.
Status make_covariance_context(const Sensor& sensor, const StateMat& S, Approximation approx,
                               const UtParams& ut, CovarianceContext& ctx);

// mu, Sigma, C (and with `gradient`, their derivatives in z) at a mean whose
// read components are z, for the covariance in ctx.
Status observation_moments(const Sensor& sensor, const ObsMat& R, Approximation approx,
                           const UtParams& ut, const ReadVec& z, const CovarianceContext& ctx,
                           bool gradient, ObsMoments& out);
// The same with the approximation's rule already looked up (a plan
// evaluates one approximation thousands of times).
Status observation_moments(const Sensor& sensor, const ObsMat& R, const ApproximationRule& rule,
                           const UtParams& ut, const ReadVec& z, const CovarianceContext& ctx,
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

// Angle outputs of v wrapped into (-pi, pi].
void wrap_angle_outputs(const Sensor& sensor, ObsVec& v);

}  // namespace efeplan
