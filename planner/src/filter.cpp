#include "efeplan/filter.hpp"

#include <Eigen/Cholesky>
#include <cmath>

#include "efeplan/linalg.hpp"

namespace efeplan {

Status predict(const LinearDynamics& dyn, const Gaussian& belief, const ControlVec& u,
               Gaussian& predicted) {
  const int dx = dyn.state_dim();
  if (belief.mean.size() != dx || belief.cov.rows() != dx || belief.cov.cols() != dx) {
    return Status::Error(Code::kInvalidArgument, "belief does not match the state dimension");
  }
  if (u.size() != dyn.control_dim()) {
    return Status::Error(Code::kInvalidArgument, "control does not match the control dimension");
  }
  if (!u.allFinite()) return Status::Error(Code::kNonFinite, "control is not finite");
  // Eq. (state-params): m_bar = A m + B u, S_bar = A S A^T + Q
  predicted.mean = dyn.mean_step(belief.mean, u.data());
  predicted.cov = dyn.A * belief.cov * dyn.A.transpose() + dyn.Q;
  symmetrize(predicted.cov);
  if (!predicted.mean.allFinite() || !predicted.cov.allFinite()) {
    return Status::Error(Code::kNonFinite, "predicted belief is not finite");
  }
  return Status::Ok();
}

Status correct(const Model& model, const Gaussian& predicted, const ObsVec& y,
               Approximation approx, const UtParams& ut, Correction& out) {
  const int dy = model.obs_dim();
  const int dx = static_cast<int>(predicted.mean.size());
  if (y.size() != dy) {
    return Status::Error(Code::kInvalidArgument, "observation does not match the sensor");
  }
  if (!y.allFinite()) return Status::Error(Code::kNonFinite, "observation is not finite");
  Status st = approximate(model.sensor, model.R, predicted.mean, predicted.cov, approx, ut,
                          out.joint);
  if (!st.ok()) return st;
  const JointGaussian& jg = out.joint;

  out.innovation = y - jg.mu;
  for (int i = 0; i < dy; ++i) {
    if (model.sensor.is_angle(i)) out.innovation(i) = wrap_angle(out.innovation(i));
  }
  Eigen::LLT<ObsMat> lsig(dy);
  if (!checked_llt(jg.Sigma, lsig)) {
    return Status::Error(Code::kNotPositiveDefinite,
                         "predicted observation covariance is not positive definite");
  }
  Eigen::LLT<StateMat> lS(dx);
  if (!checked_llt(predicted.cov, lS)) {
    return Status::Error(Code::kNotPositiveDefinite,
                         "predicted state covariance is not positive definite");
  }
  // K = Gamma Sigma^-1 and the linearisation Je = Gamma^T S_bar^-1.
  const CrossMat K = lsig.solve(jg.Gamma.transpose()).transpose();
  const ObsStateMat Je = lS.solve(jg.Gamma).transpose();
  out.posterior.mean = predicted.mean + K * out.innovation;
  // Joseph form: (I - K Je) S_bar (I - K Je)^T + K C K^T
  const StateMat IKJ = StateMat::Identity(dx, dx) - K * Je;
  out.posterior.cov = IKJ * predicted.cov * IKJ.transpose() + K * jg.C * K.transpose();
  symmetrize(out.posterior.cov);
  Eigen::LLT<StateMat> lpost(dx);
  if (!out.posterior.mean.allFinite() || !checked_llt(out.posterior.cov, lpost)) {
    return Status::Error(Code::kNotPositiveDefinite,
                         "posterior covariance is not positive definite");
  }
  // -ln N(y | mu, Sigma)
  const ObsVec z = lsig.matrixL().solve(out.innovation);
  out.neg_log_evidence =
      0.5 * (z.squaredNorm() + logdet_from_llt(lsig) + static_cast<double>(dy) * kLog2Pi);
  if (!std::isfinite(out.neg_log_evidence)) {
    return Status::Error(Code::kNonFinite, "the observation's evidence is not finite");
  }
  return Status::Ok();
}

Status filter_step(const Model& model, const Gaussian& belief, const ControlVec& u,
                   const ObsVec& y, Approximation approx, const UtParams& ut, FilterStep& out) {
  Status st = predict(model.dynamics, belief, u, out.predicted);
  if (!st.ok()) return st;
  return correct(model, out.predicted, y, approx, ut, out.correction);
}

}  // namespace efeplan
