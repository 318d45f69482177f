// The Bayesian filter of Section 3.2: predict with the linear dynamics
// (Eq. state-params), correct with a Gaussian approximation of the sensor.
#pragma once

#include "efeplan/approximation.hpp"
#include "efeplan/model.hpp"

namespace efeplan {

// m_bar = A m + B u, S_bar = A S A^T + Q (symmetrised).
Status predict(const LinearDynamics& dyn, const Gaussian& belief, const ControlVec& u,
               Gaussian& predicted);

struct Correction {
  Gaussian posterior;
  ObsVec innovation;        // y - mu, angle outputs wrapped into (-pi, pi]
  double neg_log_evidence;  // -ln N(y | mu, Sigma) = -ln p(y | D)
  JointGaussian joint;
};

// m = m_bar + K nu, K = Gamma Sigma^-1, and the covariance in Joseph form
// S = (I - K J) S_bar (I - K J)^T + K C K^T with J = Gamma^T S_bar^-1 the
// (statistical) linearisation and C the approximation's conditional
// covariance; algebraically S_bar - Gamma Sigma^-1 Gamma^T, but positive
// semi-definite by construction. The result is symmetrised and its Cholesky
// factor checked.
Status correct(const Model& model, const Gaussian& predicted, const ObsVec& y,
               Approximation approx, const UtParams& ut, Correction& out);

struct FilterStep {
  Gaussian predicted;
  Correction correction;
};

// One predict + correct step.
Status filter_step(const Model& model, const Gaussian& belief, const ControlVec& u,
                   const ObsVec& y, Approximation approx, const UtParams& ut, FilterStep& out);

}  // namespace efeplan
