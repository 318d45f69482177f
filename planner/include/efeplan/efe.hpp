// Expected free energy of a control sequence over a horizon T (Eq. Ju and its
// sum over t = k+1 .. k+T), with its exact gradient in every control.
//
// Per step t, with the open-loop prediction m_t = A m_{t-1} + B u_t,
// S_t = A S_{t-1} A^T + Q from the current belief:
//   risk_t      = KL(N(mu_t, Sigma_t) || N(mu*, Sigma*))              Eq. (risk)
//   ambiguity_t = (D_y/2) ln(2 pi e) + (1/2) ln|C_t|                  Lemma 1
//   control_t   = -ln N(u_t | 0, eta^-1 I)
//             = (D_u/2) ln(2 pi / eta) + (eta/2) |u_t|^2
// The MPC baseline (Section 2) replaces risk + ambiguity with the quadratic
// cost (m_t - x*)^T C (m_t - x*) on the predicted mean and the control term
// with eta |u_t|^2.
//
// S_t does not depend on the controls, so everything that depends on it alone
// (its position block, the UT's sigma-point offsets) is computed once per
// evaluator; an evaluation allocates nothing.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "efeplan/approximation.hpp"
#include "efeplan/model.hpp"

namespace efeplan {

// The goal prior p(y | y*) = N(mean, cov) in observation space.
struct Goal {
  ObsVec mean;
  ObsMat cov;
};

struct Objective {
  enum class Kind { kEfe, kMpc };
  Kind kind = Kind::kEfe;
  Approximation approximation = Approximation::kET2;
  bool ambiguity = true;
  double control_precision = 1e-8;  // eta
  // Goal differences on angle outputs wrapped into (-pi, pi] in the risk;
  // false treats them as plain numbers, as the paper does.
  bool wrap_angles = true;
  UtParams ut;
  // MPC only: cost matrix C (D_x x D_x, symmetric PSD) and goal state x*.
  StateMat cost_matrix;
  StateVec goal_state;

  [[nodiscard]] Status validate(const Model& model) const;
};

// The paper's agents and the MPC baseline by name: EFE1 (ET1 + ambiguity),
// EFE2 (ET2 + ambiguity), EFER (ET2, risk only), EFEU (UT + ambiguity), MPC.
// MPC's cost matrix defaults to diag(1, 1, 0, ...) and its goal state to zero
// (set goal_state).
std::optional<Objective> agent_objective(std::string_view name, int state_dim);
// The agents by name, one table (the api, runs and capabilities read it).
struct AgentPreset {
  std::string name;
  std::string description;
  Objective (*make)(int state_dim) = nullptr;
};
const std::vector<AgentPreset>& agent_presets();

struct StepBreakdown {
  Gaussian state;  // predicted N(m_t, S_t)
  ObsVec obs_mean;  // mu_t
  ObsMat obs_cov;   // Sigma_t
  double risk = 0, ambiguity = 0, control = 0;
};

struct EfeBreakdown {
  double total = 0, risk = 0, ambiguity = 0, control = 0;
  std::vector<StepBreakdown> steps;
};

// The per-step part of the objective: risk and ambiguity (or the MPC state
// cost) of a predicted state N(m, S) and their gradient in m. Shared by the
// EFE over a horizon and the landscape.
class StepCost {
 public:
  StepCost() = default;
  StepCost(const Model& model, const Goal& goal, const Objective& objective);
  [[nodiscard]] const Status& status() const { return status_; }
  [[nodiscard]] const Objective& objective() const { return objective_; }
  // The per-step covariance data this objective needs for S.
  Status context(const StateMat& S, CovarianceContext& ctx) const;
  // risk and ambiguity at N(m, S) (S given through ctx); with grad_m
  // non-null also d(risk + ambiguity)/dm. mom receives the moments.
  Status terms(const StateVec& m, const CovarianceContext& ctx, double& risk, double& amb,
               StateVec* grad_m, ObsMoments& mom) const;
  // -ln N(u | 0, eta^-1 I) for EFE objectives, eta |u|^2 for MPC; and its
  // gradient scale (d/du = scale * u).
  [[nodiscard]] double control_cost(double squared_norm) const;
  [[nodiscard]] double control_gradient_scale() const;

 private:
  // The EFE terms from the moments, with D_y x D_y matrices of type OM.
  template <typename OM>
  Status efe_terms(const ObsMoments& mom, double& risk, double& amb, StateVec* grad_m) const;

  Status status_;
  Model model_;
  Objective objective_;
  Goal goal_;
  int dx_ = 0, dy_ = 0, du_ = 0;
  const ApproximationRule* rule_ = nullptr;  // the objective's approximation
  ObsMat goal_prec_;
  double goal_logdet_ = 0;
  double control_const_ = 0;  // (D_u/2) ln(2 pi / eta)
  unsigned risk_angles_ = 0;  // outputs whose goal difference is wrapped
};

class EfeEvaluator {
 public:
  EfeEvaluator(const Model& model, const Gaussian& belief, const Goal& goal,
               const Objective& objective, int horizon);

  // Not ok when the inputs do not fit together (shapes, SPD covariances).
  [[nodiscard]] const Status& status() const { return status_; }
  [[nodiscard]] int horizon() const { return horizon_; }
  [[nodiscard]] int control_dim() const { return du_; }
  [[nodiscard]] int num_variables() const { return horizon_ * du_; }

  // Total EFE of the flat controls u (horizon x D_u, step-major: u[t*D_u + j]).
  // With grad non-null, grad receives d total / d u in the same layout.
  // Allocates nothing. Not thread-safe (it reuses a workspace).
  Status evaluate(const double* u, double* grad, double& total);

  // The per-step breakdown with the predicted state and observation Gaussians.
  Status breakdown(const double* u, EfeBreakdown& out);

  // Predicted state means for the controls (horizon rows of D_x).
  Status predicted_means(const double* u, Eigen::MatrixXd& means);

 private:
  Status status_;
  StepCost cost_;
  LinearDynamics dyn_;
  Sensor sensor_ = Sensor::position();
  ObsMat R_;
  bool efe_ = true;
  int horizon_ = 0, dx_ = 0, du_ = 0;
  Gaussian belief_;
  std::vector<StateMat> S_;   // S_t, t = 1..T
  std::vector<CovarianceContext> ctx_;
  // workspace
  std::vector<StateVec> gm_;  // d(risk_t + ambiguity_t)/d m_t
  ObsMoments mom_;
};

}  // namespace efeplan
