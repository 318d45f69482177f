#include "efeplan/efe.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <string>

#include "efeplan/linalg.hpp"

namespace efeplan {

Status Objective::validate(const Model& model) const {
  if (!std::isfinite(control_precision) || !(control_precision > 0.0)) {
    return Status::Error(Code::kInvalidArgument, "control_precision must be positive and finite");
  }
  const int dx = model.state_dim();
  if (kind == Kind::kMpc) {
    if (cost_matrix.rows() != dx || cost_matrix.cols() != dx) {
      return Status::Error(Code::kInvalidArgument,
                           "cost_matrix must be " + std::to_string(dx) + "x" + std::to_string(dx));
    }
    if (!cost_matrix.allFinite() || !is_symmetric(cost_matrix)) {
      return Status::Error(Code::kInvalidArgument, "cost_matrix must be finite and symmetric");
    }
    Eigen::SelfAdjointEigenSolver<StateMat> es(cost_matrix, Eigen::EigenvaluesOnly);
    if (es.eigenvalues().minCoeff() < -1e-12 * std::max(1.0, cost_matrix.cwiseAbs().maxCoeff())) {
      return Status::Error(Code::kInvalidArgument, "cost_matrix must be positive semi-definite");
    }
    if (goal_state.size() != dx || !goal_state.allFinite()) {
      return Status::Error(Code::kInvalidArgument,
                           "goal_state must be a finite vector of length " + std::to_string(dx));
    }
    return Status::Ok();
  }
  const ApproximationType* type = approximation.type();
  if (type == nullptr || type->rule == nullptr) {
    return Status::Error(Code::kInvalidArgument,
                         "unknown approximation '" + std::string(approximation.name()) + "'",
                         "approximation");
  }
  return type->rule->validate(ut, model.sensor, dx);
}

const std::vector<AgentPreset>& agent_presets() {
  static const std::vector<AgentPreset> agents = {
      {"EFE1", "EFE with the first-order Taylor approximation (ET1) and ambiguity",
       [](int) {
         Objective o;
         o.approximation = Approximation::kET1;
         return o;
       }},
      {"EFE2", "EFE with the second-order Taylor approximation (ET2) and ambiguity",
       [](int) {
         Objective o;
         o.approximation = Approximation::kET2;
         return o;
       }},
      {"EFER", "EFE with ET2, risk only (no ambiguity term)",
       [](int) {
         Objective o;
         o.approximation = Approximation::kET2;
         o.ambiguity = false;
         return o;
       }},
      {"EFEU", "EFE with the unscented transform (UT) and ambiguity",
       [](int) {
         Objective o;
         o.approximation = Approximation::kUT;
         return o;
       }},
      {"MPC", "the quadratic-cost MPC baseline of Section 2 (cost diag(1, 1, 0, ...) on the mean)",
       [](int dx) {
         Objective o;
         o.kind = Objective::Kind::kMpc;
         o.ambiguity = false;
         o.cost_matrix = StateMat::Zero(dx, dx);
         o.cost_matrix(0, 0) = o.cost_matrix(1, 1) = 1.0;
         o.goal_state = StateVec::Zero(dx);
         return o;
       }},
  };
  return agents;
}

std::optional<Objective> agent_objective(std::string_view name, int state_dim) {
  for (const AgentPreset& a : agent_presets()) {
    if (a.name == name) return a.make(state_dim);
  }
  return std::nullopt;
}

StepCost::StepCost(const Model& model, const Goal& goal, const Objective& objective)
    : model_(model), objective_(objective), goal_(goal) {
  status_ = model_.validate();
  if (!status_.ok()) return;
  dx_ = model_.state_dim();
  du_ = model_.control_dim();
  dy_ = model_.obs_dim();
  status_ = objective_.validate(model_);
  if (!status_.ok()) return;
  if (objective_.kind == Objective::Kind::kMpc) return;
  rule_ = objective_.approximation.type()->rule;  // validate() checked both
  if (goal.mean.size() != dy_ || goal.cov.rows() != dy_ || goal.cov.cols() != dy_) {
    status_ = Status::Error(Code::kInvalidArgument,
                            "goal prior does not match the observation dimension");
    return;
  }
  Eigen::LLT<ObsMat> lg(dy_);
  if (!goal.mean.allFinite() || !is_symmetric(goal.cov) || !checked_llt(goal.cov, lg)) {
    status_ = Status::Error(Code::kNotPositiveDefinite,
                            "goal covariance must be symmetric positive definite");
    return;
  }
  goal_prec_ = lg.solve(ObsMat::Identity(dy_, dy_));
  symmetrize(goal_prec_);
  goal_logdet_ = logdet_from_llt(lg);
  control_const_ = 0.5 * du_ * (kLog2Pi - std::log(objective_.control_precision));
  if (objective_.wrap_angles) {
    for (int i = 0; i < dy_; ++i) {
      if (model_.sensor.is_angle(i)) risk_angles_ |= 1U << i;
    }
  }
}

Status StepCost::context(const StateMat& S, CovarianceContext& ctx) const {
  if (objective_.kind == Objective::Kind::kMpc) return Status::Ok();
  return make_covariance_context(model_.sensor, S, objective_.approximation, objective_.ut, ctx);
}

double StepCost::control_cost(double squared_norm) const {
  const double eta = objective_.control_precision;
  if (objective_.kind == Objective::Kind::kMpc) return eta * squared_norm;
  return control_const_ + 0.5 * eta * squared_norm;
}

double StepCost::control_gradient_scale() const {
  const double eta = objective_.control_precision;
  return objective_.kind == Objective::Kind::kMpc ? 2.0 * eta : eta;
}

Status StepCost::terms(const StateVec& m, const CovarianceContext& ctx, double& risk,
                       double& amb, StateVec* grad_m, ObsMoments& mom) const {
  if (!status_.ok()) return status_;
  const bool gradient = grad_m != nullptr;
  if (objective_.kind == Objective::Kind::kMpc) {
    // Section 2: (m_t - x*)^T C (m_t - x*)
    const StateVec d = m - objective_.goal_state;
    const StateVec Cd = objective_.cost_matrix * d;
    risk = d.dot(Cd);
    amb = 0.0;
    if (gradient) *grad_m = 2.0 * Cd;
    return Status::Ok();
  }
  ReadVec z;
  model_.sensor.gather(m, z);
  Status st =
      observation_moments(model_.sensor, model_.R, *rule_, objective_.ut, z, ctx, gradient, mom);
  if (!st.ok()) return st;
  // Two outputs (one range and bearing station, the common case) take
  // fixed 2 x 2 matrices, which Eigen unrolls; the arithmetic is the same.
  if (dy_ == 2) return efe_terms<Mat2>(mom, risk, amb, grad_m);
  return efe_terms<ObsMat>(mom, risk, amb, grad_m);
}

template <typename OM>
Status StepCost::efe_terms(const ObsMoments& mom, double& risk, double& amb,
                           StateVec* grad_m) const {
  using OV = Eigen::Matrix<double, OM::RowsAtCompileTime, 1, 0, OM::MaxRowsAtCompileTime, 1>;
  const OM Sigma = mom.Sigma;
  const OM P = goal_prec_;
  Eigen::LLT<OM> lsig(dy_);
  if (!checked_llt(Sigma, lsig)) {
    return Status::Error(Code::kNotPositiveDefinite,
                         "predicted observation covariance is not positive definite");
  }
  OV e = mom.mu - goal_.mean;
  if (risk_angles_ != 0U) {
    for (int i = 0; i < dy_; ++i) {
      if ((risk_angles_ >> i) & 1U) e(i) = wrap_angle(e(i));
    }
  }
  OV ge = P * e;
  // Eq. (risk): (1/2)(ln|S*|/|Sigma| - D_y + tr(S*^-1 Sigma) + e^T S*^-1 e)
  risk =
      0.5 * (goal_logdet_ - logdet_from_llt(lsig) - dy_ + P.cwiseProduct(Sigma).sum() + e.dot(ge));
  amb = 0.0;
  Eigen::LLT<OM> lc(dy_);
  if (objective_.ambiguity) {
    const OM C = mom.C;
    if (!checked_llt(C, lc)) {
      return Status::Error(Code::kNotPositiveDefinite,
                           "conditional observation covariance is not positive definite");
    }
    // Lemma 1: (D_y/2) ln(2 pi e) + (1/2) ln|Sigma - Gamma^T S^-1 Gamma|
    amb = 0.5 * dy_ * (kLog2Pi + 1.0) + 0.5 * logdet_from_llt(lc);
  }
  if (grad_m == nullptr) return Status::Ok();
  // A wrapped difference of exactly pi is a tie: the risk has a kink there
  // and both directions around the station are equally good. The gradient
  // then takes the symmetric (minimum-norm) subgradient, the average of the
  // one-sided ones, which is S*^-1 e with that component of e set to 0, so
  // the branch-cut convention of (-pi, pi] does not pick a side.
  if (risk_angles_ != 0U) {
    OV et = e;
    bool tie = false;
    for (int i = 0; i < dy_; ++i) {
      if (((risk_angles_ >> i) & 1U) && std::abs(e(i)) == kPi) {
        et(i) = 0.0;
        tie = true;
      }
    }
    if (tie) ge = P * et;
  }
  // d risk = tr(W dSigma) + (S*^-1 e)^T dmu,  W = (S*^-1 - Sigma^-1) / 2
  // d ambiguity = (1/2) tr(C^-1 dC)
  OM Sinv;
  inverse_from_llt(lsig, Sinv);
  const OM W = 0.5 * (P - Sinv);
  OM Cinv;
  if (objective_.ambiguity) inverse_from_llt(lc, Cinv);
  grad_m->setZero(dx_);
  for (int k = 0; k < model_.sensor.num_reads(); ++k) {
    const auto sk = static_cast<size_t>(k);
    double g = W.cwiseProduct(OM(mom.dSigma[sk])).sum() + ge.dot(OV(mom.dmu[sk]));
    if (objective_.ambiguity) g += 0.5 * Cinv.cwiseProduct(OM(mom.dC[sk])).sum();
    (*grad_m)(model_.sensor.read_index(k)) += g;
  }
  return Status::Ok();
}

EfeEvaluator::EfeEvaluator(const Model& model, const Gaussian& belief, const Goal& goal,
                           const Objective& objective, int horizon)
    : cost_(model, goal, objective),
      dyn_(model.dynamics),
      sensor_(model.sensor),
      R_(model.R),
      efe_(objective.kind == Objective::Kind::kEfe),
      horizon_(horizon),
      belief_(belief) {
  status_ = cost_.status();
  if (!status_.ok()) return;
  dx_ = model.state_dim();
  du_ = model.control_dim();
  if (horizon < 1) {
    status_ = Status::Error(Code::kInvalidArgument, "horizon must be at least 1");
    return;
  }
  if (belief.mean.size() != dx_ || belief.cov.rows() != dx_ || belief.cov.cols() != dx_) {
    status_ = Status::Error(Code::kInvalidArgument, "belief does not match the state dimension");
    return;
  }
  if (!belief.mean.allFinite() || !is_spd(belief.cov)) {
    status_ = Status::Error(Code::kNotPositiveDefinite,
                            "belief covariance must be symmetric positive definite");
    return;
  }
  // S_t is the open-loop prediction from the belief: it does not depend on u.
  S_.resize(static_cast<size_t>(horizon));
  ctx_.resize(static_cast<size_t>(horizon));
  StateMat S = belief.cov;
  for (int t = 0; t < horizon; ++t) {
    S = dyn_.A * S * dyn_.A.transpose() + dyn_.Q;
    symmetrize(S);
    S_[static_cast<size_t>(t)] = S;
    status_ = cost_.context(S, ctx_[static_cast<size_t>(t)]);
    if (!status_.ok()) {
      status_.message += " (predicted step " + std::to_string(t + 1) + ")";
      return;
    }
  }
  gm_.assign(static_cast<size_t>(horizon), StateVec::Zero(dx_));
}

Status EfeEvaluator::evaluate(const double* u, double* grad, double& total) {
  if (!status_.ok()) return status_;
  total = 0.0;
  StateVec m = belief_.mean;
  for (int t = 0; t < horizon_; ++t) {
    const auto st_ = static_cast<size_t>(t);
    const Eigen::Map<const Eigen::VectorXd> ut(u + static_cast<ptrdiff_t>(t) * du_, du_);
    m = dyn_.mean_step(m, ut.data());
    double risk = 0, amb = 0;
    Status st = cost_.terms(m, ctx_[st_], risk, amb, grad != nullptr ? &gm_[st_] : nullptr, mom_);
    if (!st.ok()) {
      st.message += " at planned step " + std::to_string(t + 1);
      return st;
    }
    total += risk + amb + cost_.control_cost(ut.squaredNorm());
  }
  if (!std::isfinite(total)) return Status::Error(Code::kNonFinite, "EFE is not finite");
  if (grad != nullptr) {
    // Adjoint: lambda_t = dJ_t/dm_t + A^T lambda_{t+1}, dEFE/du_t = B^T lambda_t + d control/du_t
    StateVec lambda = StateVec::Zero(dx_);
    const double cscale = cost_.control_gradient_scale();
    for (int t = horizon_ - 1; t >= 0; --t) {
      lambda = gm_[static_cast<size_t>(t)] + dyn_.a_transpose_times(lambda);
      Eigen::Map<Eigen::VectorXd> gt(grad + static_cast<ptrdiff_t>(t) * du_, du_);
      const Eigen::Map<const Eigen::VectorXd> ut(u + static_cast<ptrdiff_t>(t) * du_, du_);
      gt = dyn_.b_transpose_times(lambda) + cscale * ut;
      if (!gt.allFinite()) return Status::Error(Code::kNonFinite, "EFE gradient is not finite");
    }
  }
  return Status::Ok();
}

Status EfeEvaluator::breakdown(const double* u, EfeBreakdown& out) {
  if (!status_.ok()) return status_;
  out = EfeBreakdown{};
  out.steps.resize(static_cast<size_t>(horizon_));
  StateVec m = belief_.mean;
  for (int t = 0; t < horizon_; ++t) {
    const Eigen::Map<const Eigen::VectorXd> ut(u + static_cast<ptrdiff_t>(t) * du_, du_);
    m = dyn_.mean_step(m, ut.data());
    StepBreakdown& sb = out.steps[static_cast<size_t>(t)];
    Status st = cost_.terms(m, ctx_[static_cast<size_t>(t)], sb.risk, sb.ambiguity, nullptr, mom_);
    if (!st.ok()) {
      st.message += " at planned step " + std::to_string(t + 1);
      return st;
    }
    sb.control = cost_.control_cost(ut.squaredNorm());
    sb.state.mean = m;
    sb.state.cov = S_[static_cast<size_t>(t)];
    if (efe_) {
      sb.obs_mean = mom_.mu;
      sb.obs_cov = mom_.Sigma;
    } else {
      // MPC has no observation model in its cost; report the ET1 prediction.
      // The cost does not use it, so a point where the sensor is singular
      // leaves the observation prediction empty instead of failing.
      ObsMoments mom;
      CovarianceContext ctx;
      st = make_covariance_context(sensor_, sb.state.cov, Approximation::kET1, UtParams{}, ctx);
      ReadVec z;
      sensor_.gather(m, z);
      if (st.ok()) {
        st = observation_moments(sensor_, R_, Approximation::kET1, UtParams{}, z, ctx, false, mom);
      }
      if (st.ok()) {
        sb.obs_mean = mom.mu;
        sb.obs_cov = mom.Sigma;
      } else {
        sb.obs_mean.resize(0);
        sb.obs_cov.resize(0, 0);
      }
    }
    out.risk += sb.risk;
    out.ambiguity += sb.ambiguity;
    out.control += sb.control;
  }
  out.total = out.risk + out.ambiguity + out.control;
  if (!std::isfinite(out.total)) return Status::Error(Code::kNonFinite, "EFE is not finite");
  return Status::Ok();
}

Status EfeEvaluator::predicted_means(const double* u, Eigen::MatrixXd& means) {
  if (!status_.ok()) return status_;
  means.resize(horizon_, dx_);
  StateVec m = belief_.mean;
  for (int t = 0; t < horizon_; ++t) {
    const Eigen::Map<const Eigen::VectorXd> ut(u + static_cast<ptrdiff_t>(t) * du_, du_);
    m = dyn_.mean_step(m, ut.data());
    means.row(t) = m.transpose();
  }
  return Status::Ok();
}

}  // namespace efeplan
