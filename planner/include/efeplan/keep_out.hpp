// Keep-out zones: chance constraints on the predicted positions of a plan.
//
// A keep-out zone is a disk D = {p : |p - c| <= r} in the plane of the
// position components of the state (by default x1, x2). A plan keeps, at
// every planned step t and for every disk, P(position_t in D) <= p_max under
// the predicted state Gaussian N(m_t, S_t) of the open-loop prediction
// m_t = A m_{t-1} + B u_t, S_t = A S_{t-1} A^T + Q from the belief.
//
// How the probability is bounded (the tangent half-space bound). For a unit
// vector n, the half-plane H_n = {p : n^T (p - c) <= r} contains D, so
// P(D) <= P(H_n) = Phi((r - n^T (m - c)) / sqrt(n^T S n)) for any n, with m
// and S the position block of the Gaussian. efeplan takes n = (m - c)/|m - c|
// (the half-plane whose edge touches D at the point nearest to... beyond the
// mean), which gives
//     P(D) <= Phi(z),   z = (r - d) / sigma_n,   d = |m - c|,
//     sigma_n^2 = n^T S n.
// The bound never under-states the probability; it is smooth in m away from
// the centre (m = c), with the exact gradient
//     dz/dm = -n / sigma_n - (r - d) / (sigma_n^3 d) (I - n n^T) S n.
// At the centre (d < 1e-12 (r + sigma)) n is taken along S's largest
// eigenvector (the tightest half-plane there) and the gradient is the
// one-sided derivative -n / sigma_n along it.
//
// How conservative it is: for an isotropic S = s^2 I and a disk far from the
// mean (d - r >> s) both P(D) and the bound fall as exp(-(d - r)^2 / 2 s^2)
// but the bound lacks the disk's curvature: the bound over the exact value
// is about sqrt(2 pi d / r) (s / (d - r))^... (for r comparable to s, the
// bound is 1.5 to 3 times the exact probability at the paper's 0.05 level;
// tests/planner/keep_out_test.cpp tabulates it against the exact value by
// quadrature and Monte Carlo). For a small disk (r << s) the half-plane
// is much larger than the disk, and so is the bound.
//
// The constraint is imposed in the well-scaled form z <= z* = Phi^-1(p_max)
// (a distance in standard deviations), never as a probability, so the solver
// sees O(1 / sigma) slopes however small the probabilities are.
//
// disk_probability() is the exact P(D) by adaptive quadrature (one
// dimension: the chord of D at each x1, integrated in closed form over x2),
// used to report and to test the bound.
#pragma once

#include <array>
#include <vector>

#include "efeplan/model.hpp"
#include "efeplan/types.hpp"

namespace efeplan {

// The largest number of keep-out disks of one request (the API's limit).
inline constexpr int kMaxKeepOutDisks = 16;

struct Disk {
  Vec2 center = Vec2::Zero();
  double radius = 0;
};

struct KeepOut {
  std::vector<Disk> disks;
  double max_probability = 0.05;
  // The state components that are the position (x1, x2 by default).
  std::array<int, 2> position{0, 1};

  [[nodiscard]] bool empty() const { return disks.empty(); }
  // Finite centres, radius > 0, 0 < max_probability < 1, at most
  // kMaxKeepOutDisks disks, position indices distinct and in [0, D_x).
  [[nodiscard]] Status validate(int state_dim) const;
};

// Phi(z), the standard normal distribution function.
double normal_cdf(double z);
// Phi^-1(p) for 0 < p < 1, to machine precision.
double normal_quantile(double p);

// The tangent half-space bound of P(position in disk) for N(m, S) (position
// block): z, Phi(z) and dz/dm.
struct DiskBound {
  double z = 0;
  double probability = 0;
  Vec2 grad_z = Vec2::Zero();
};
DiskBound disk_bound(const Vec2& m, const Mat2& S, const Disk& disk);

// The exact P(position in disk) for N(m, S), S symmetric positive definite,
// by adaptive Simpson quadrature to a relative error of about `tolerance`.
double disk_probability(const Vec2& m, const Mat2& S, const Disk& disk,
                        double tolerance = 1e-7);

// The keep-out constraints of a control sequence over a horizon:
//   g_{t,k}(u) = z_{t,k}(m_t(u)) - z*   (feasible when <= 0),
// index i = t * (number of disks) + k. S_t does not depend on the controls
// and is computed once here from the belief covariance with A and Q.
class KeepOutEvaluator {
 public:
  KeepOutEvaluator(const LinearDynamics& dynamics, const Gaussian& belief, const KeepOut& keep_out,
                   int horizon);

  [[nodiscard]] const Status& status() const { return status_; }
  [[nodiscard]] int horizon() const { return horizon_; }
  [[nodiscard]] int num_disks() const { return static_cast<int>(ko_.disks.size()); }
  [[nodiscard]] int num_constraints() const { return horizon_ * num_disks(); }
  [[nodiscard]] int num_variables() const { return horizon_ * du_; }
  [[nodiscard]] double z_limit() const { return z_limit_; }
  [[nodiscard]] const KeepOut& keep_out() const { return ko_; }
  // The position block of S_t (t = 0 .. horizon - 1 for the steps 1 .. T).
  [[nodiscard]] const Mat2& position_cov(int t) const { return Spp_[static_cast<size_t>(t)]; }

  // g (num_constraints values) at the flat step-major controls u; keeps the
  // dz/dm of every constraint for gradient().
  Status evaluate(const double* u, double* g);
  // grad_u += sum_i w_i dg_i/du at the point of the last evaluate() (an
  // adjoint pass over the horizon: O(T D_x^2)).
  void gradient(const double* w, double* grad_u) const;
  // The constraints' Jacobian dg_i/du at the point of the last evaluate():
  // num_constraints rows of num_variables, row-major (row i is gradient()
  // with w = e_i; a constraint of step t has zeros after t).
  void jacobian(double* jac) const;
  // Per step: the predicted position means of the last evaluate().
  [[nodiscard]] const Vec2& position_mean(int t) const { return pos_[static_cast<size_t>(t)]; }
  [[nodiscard]] double bound_probability(int i) const { return prob_[static_cast<size_t>(i)]; }

 private:
  Status status_;
  LinearDynamics dyn_;
  StateVec m0_;
  KeepOut ko_;
  int horizon_ = 0, dx_ = 0, du_ = 0;
  double z_limit_ = 0;
  std::vector<Mat2> Spp_;
  // workspace of the last evaluation
  std::vector<Vec2> pos_;
  std::vector<Vec2> grad_z_;
  std::vector<double> prob_;
};

// Per step of a plan: the largest bound over the disks, and (with `exact`)
// the largest exact probability by quadrature (else left empty).
struct KeepOutReport {
  std::vector<double> bound;   // horizon values
  std::vector<double> exact;   // horizon values, or none
  double largest_bound = 0;
  double largest_exact = 0;
  double largest_violation = 0;  // max_i g_i, in standard deviations (<= 0: satisfied)
  bool satisfied = true;         // every bound <= max_probability
};
Status keep_out_report(KeepOutEvaluator& ev, const double* u, KeepOutReport& out,
                       bool exact = true);

}  // namespace efeplan
