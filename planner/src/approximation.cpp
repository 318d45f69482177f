#include "efeplan/approximation.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>

#include "efeplan/linalg.hpp"

namespace efeplan {

bool Approximation::find(std::string_view name, Approximation& out) {
  const ApproximationType* t = find_approximation_type(name);
  if (t == nullptr) return false;
  out = Approximation(t->name);  // the registry's own storage
  return true;
}

const ApproximationType* Approximation::type() const { return find_approximation_type(name_); }

const char* approximation_name(Approximation a) {
  const ApproximationType* t = a.type();
  return t != nullptr ? t->name.c_str() : "unknown";
}

const ApproximationType* find_approximation_type(std::string_view name) {
  for (const ApproximationType* t : approximation_types()) {
    if (t->name == name) return t;
  }
  return nullptr;
}

Status ApproximationRule::validate(const UtParams& /*p*/, const Sensor& /*sensor*/,
                                   int /*dx*/) const {
  return Status::Ok();
}

Status UtParams::validate(int dx) const {
  if (!std::isfinite(alpha) || !std::isfinite(beta) || !std::isfinite(kappa)) {
    return Status::Error(Code::kInvalidArgument, "UT parameters must be finite");
  }
  if (!(alpha > 0.0)) return Status::Error(Code::kInvalidArgument, "UT alpha must be positive", "alpha");
  if (!(c(dx) > 0.0)) {
    return Status::Error(Code::kInvalidArgument,
                         "UT needs alpha^2 (D_x + kappa) > 0 (kappa > -D_x)", "kappa");
  }
  return Status::Ok();
}

bool set_rule_param(UtParams& p, std::string_view name, double value) {
  if (name == "alpha") {
    p.alpha = value;
  } else if (name == "beta") {
    p.beta = value;
  } else if (name == "kappa") {
    p.kappa = value;
  } else if (name == "sqrt") {
    p.sqrt = value == 1.0 ? UtParams::Sqrt::kCholesky : UtParams::Sqrt::kSymmetric;
  } else if (name == "order") {
    p.order = static_cast<int>(value);
  } else {
    return false;
  }
  return true;
}

bool get_rule_param(const UtParams& p, std::string_view name, double& value) {
  if (name == "alpha") {
    value = p.alpha;
  } else if (name == "beta") {
    value = p.beta;
  } else if (name == "kappa") {
    value = p.kappa;
  } else if (name == "sqrt") {
    value = p.sqrt == UtParams::Sqrt::kCholesky ? 1.0 : 0.0;
  } else if (name == "order") {
    value = p.order;
  } else {
    return false;
  }
  return true;
}

namespace {

template <typename M>
Status sqrt_impl(const M& S, UtParams::Sqrt kind, M& L) {
  if (kind == UtParams::Sqrt::kCholesky) {
    Eigen::LLT<M> llt(S.rows());
    if (!checked_llt(S, llt)) {
      return Status::Error(Code::kNotPositiveDefinite,
                           "state covariance is not positive definite");
    }
    L = llt.matrixL();
    return Status::Ok();
  }
  if (!S.allFinite()) return Status::Error(Code::kNonFinite, "state covariance is not finite");
  Eigen::SelfAdjointEigenSolver<M> es(S);
  if (es.info() != Eigen::Success || !(es.eigenvalues().minCoeff() > 0.0)) {
    return Status::Error(Code::kNotPositiveDefinite, "state covariance is not positive definite");
  }
  L = es.eigenvectors() * es.eigenvalues().cwiseSqrt().asDiagonal() *
      es.eigenvectors().transpose();
  return Status::Ok();
}

const ApproximationRule* rule_of(Approximation a, Status& st) {
  const ApproximationType* t = a.type();
  if (t == nullptr || t->rule == nullptr) {
    st = Status::Error(Code::kInvalidArgument,
                       "unknown approximation '" + std::string(a.name()) + "'");
    return nullptr;
  }
  return t->rule;
}

}  // namespace

Status matrix_sqrt(const StateMat& S, UtParams::Sqrt kind, StateMat& L) {
  return sqrt_impl(S, kind, L);
}
Status matrix_sqrt(const ReadMat& S, UtParams::Sqrt kind, ReadMat& L) {
  return sqrt_impl(S, kind, L);
}

void wrap_angle_outputs(const Sensor& sensor, ObsVec& v) {
  if (!sensor.has_angles()) return;
  for (int i = 0; i < sensor.dim(); ++i) {
    if (sensor.is_angle(i)) v(i) = wrap_angle(v(i));
  }
}

Status make_covariance_context(const Sensor& sensor, const StateMat& S, Approximation approx,
                               const UtParams& ut, CovarianceContext& ctx) {
  ctx.dx = static_cast<int>(S.rows());
  if (ctx.dx < 1 || S.cols() != S.rows() || sensor.max_read_index() >= ctx.dx) {
    return Status::Error(Code::kInvalidArgument,
                         "state covariance must be square and cover the components the sensor "
                         "reads");
  }
  if (!S.allFinite()) return Status::Error(Code::kNonFinite, "state covariance is not finite");
  Status st;
  const ApproximationRule* rule = rule_of(approx, st);
  if (rule == nullptr) return st;
  sensor.gather(S, ctx.Sss);
  st = rule->validate(ut, sensor, ctx.dx);
  if (!st.ok()) return st;
  return rule->prepare(sensor, S, ut, ctx);
}

Status observation_moments(const Sensor& sensor, const ObsMat& R, Approximation approx,
                           const UtParams& ut, const ReadVec& z, const CovarianceContext& ctx,
                           bool gradient, ObsMoments& out) {
  Status st;
  const ApproximationRule* rule = rule_of(approx, st);
  if (rule == nullptr) return st;
  return observation_moments(sensor, R, *rule, ut, z, ctx, gradient, out);
}

Status observation_moments(const Sensor& sensor, const ObsMat& R, const ApproximationRule& rule,
                           const UtParams& ut, const ReadVec& z, const CovarianceContext& ctx,
                           bool gradient, ObsMoments& out) {
  Status st = rule.moments(sensor, R, ut, z, ctx, gradient, out);
  if (!st.ok()) return st;
  if (!out.mu.allFinite() || !out.Sigma.allFinite() || !out.C.allFinite()) {
    return Status::Error(Code::kNonFinite, "observation moments are not finite");
  }
  return Status::Ok();
}

Status approximate(const Sensor& sensor, const ObsMat& R, const StateVec& m, const StateMat& S,
                   Approximation approx, const UtParams& ut, JointGaussian& out) {
  if (m.size() != S.rows() || sensor.max_read_index() >= m.size()) {
    return Status::Error(Code::kInvalidArgument,
                         "mean and covariance sizes differ or miss the components the sensor "
                         "reads");
  }
  if (R.rows() != sensor.dim() || R.cols() != sensor.dim()) {
    return Status::Error(Code::kInvalidArgument, "R does not match the sensor's dimension");
  }
  CovarianceContext ctx;
  Status st = make_covariance_context(sensor, S, approx, ut, ctx);
  if (!st.ok()) return st;
  const ApproximationRule* rule = rule_of(approx, st);
  if (rule == nullptr) return st;
  st = rule->joint(sensor, R, ut, m, S, ctx, out);
  if (!st.ok()) return st;
  if (!out.mu.allFinite() || !out.Sigma.allFinite() || !out.C.allFinite() ||
      !out.Gamma.allFinite()) {
    return Status::Error(Code::kNonFinite, "observation moments are not finite");
  }
  return Status::Ok();
}

Status conditional_from_definition(const JointGaussian& joint, const StateMat& S, ObsMat& C) {
  Eigen::LLT<StateMat> llt(S.rows());
  if (!checked_llt(S, llt)) {
    return Status::Error(Code::kNotPositiveDefinite, "state covariance is not positive definite");
  }
  const CrossMat X = llt.solve(joint.Gamma);
  C = joint.Sigma - joint.Gamma.transpose() * X;
  return Status::Ok();
}

Status ambiguity(const ObsMat& C, double& value) {
  Eigen::LLT<ObsMat> llt(C.rows());
  if (!checked_llt(C, llt)) {
    return Status::Error(Code::kNotPositiveDefinite,
                         "conditional covariance of y given x is not positive definite");
  }
  // Lemma 1: (D_y/2) ln(2 pi e) + (1/2) ln|C|
  value = 0.5 * static_cast<double>(C.rows()) * (kLog2Pi + 1.0) + 0.5 * logdet_from_llt(llt);
  return Status::Ok();
}

Status gaussian_kl(const ObsVec& mu1, const ObsMat& S1, const ObsVec& mu2, const ObsMat& S2,
                   unsigned angles, double& value) {
  const auto n = mu1.size();
  if (mu2.size() != n || S1.rows() != n || S2.rows() != n) {
    return Status::Error(Code::kInvalidArgument, "Gaussians of different dimensions");
  }
  Eigen::LLT<ObsMat> l1(n), l2(n);
  if (!checked_llt(S1, l1) || !checked_llt(S2, l2)) {
    return Status::Error(Code::kNotPositiveDefinite, "covariance is not positive definite");
  }
  ObsVec e = mu2 - mu1;
  for (Eigen::Index i = 0; i < n; ++i) {
    if ((angles >> i) & 1U) e(i) = wrap_angle(e(i));
  }
  const ObsMat X = l2.solve(S1);
  const ObsVec z = l2.solve(e);
  // Eq. (risk): (1/2)(ln|S2|/|S1| - D + tr(S2^-1 S1) + e^T S2^-1 e)
  value = 0.5 * (logdet_from_llt(l2) - logdet_from_llt(l1) - static_cast<double>(n) + X.trace() +
                 e.dot(z));
  return Status::Ok();
}

}  // namespace efeplan
