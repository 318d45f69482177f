// A Monte Carlo reference for the approximations: the moments of the exact
// joint p(x, y), x ~ N(m, S), y = g(x_s) + v, v ~ N(0, R), estimated from
// seeded samples (moment matching), with standard errors; and each
// approximation's error against it.
//
// The reference's conditional covariance C = Sigma - Gamma^T S^-1 Gamma is
// that of the moment-matched Gaussian joint of the samples (what every
// approximation approximates; S the samples' covariance, so that C is
// positive semi-definite); its ambiguity is (D_y/2) ln(2 pi e) + (1/2) ln|C|. The
// exact conditional entropy of y given x is (D_y/2) ln(2 pi e) +
// (1/2) ln|R| whatever g is (y | x is Gaussian), which is ET1's ambiguity:
// the state dependence of ET2's, the UT's, CKF's and GH's ambiguity comes
// from the Gaussian approximation of the joint, as it does in the reference.
//
// Memory is bounded: samples are accumulated in batches (standard errors
// from the spread of the batch estimates), never stored.
#pragma once

#include <cstdint>
#include <vector>

#include "efeplan/approximation.hpp"

namespace efeplan {

struct ReferenceMoments {
  ObsVec mean;
  ObsMat cov;
  CrossMat cross_cov;
  ObsMat conditional_cov;
  double ambiguity = 0.0;
  double exact_conditional_entropy = 0.0;  // (D_y/2) ln(2 pi e) + (1/2) ln|R|
  ObsVec mean_se;
  ObsMat cov_se;
  CrossMat cross_cov_se;
  long long samples = 0;
  long long skipped = 0;  // samples at a station (g not defined there)
};

// samples >= 100 (so that the 100 batches of the standard errors are not
// empty); fails when no sample is usable or C is not positive definite.
Status reference_moments(const Sensor& sensor, const ObsMat& R, const Gaussian& belief,
                         long long samples, uint64_t seed, ReferenceMoments& out);

// The same estimate from given standard-normal draws (common random numbers
// across beliefs of one dimension: a landscape of errors is then smooth).
// z holds n rows of D_x + D_y standard normals.
Status reference_moments_from(const Sensor& sensor, const ObsMat& R, const Gaussian& belief,
                              const Eigen::MatrixXd& z, ReferenceMoments& out);

struct ApproximationError {
  double kl = 0.0;               // KL(reference || approximation) on p(y)
  double mean = 0.0;             // max |mu - mu_ref| (angles wrapped)
  double cov = 0.0;              // max |Sigma - Sigma_ref|
  double cross_cov = 0.0;        // max |Gamma - Gamma_ref|
  double conditional_cov = 0.0;  // max |C - C_ref|
  double ambiguity = 0.0;        // ambiguity - reference ambiguity
};
Status approximation_error(const Sensor& sensor, const JointGaussian& approx,
                           const ReferenceMoments& ref, ApproximationError& out);

}  // namespace efeplan
