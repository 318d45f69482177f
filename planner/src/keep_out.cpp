#include "efeplan/keep_out.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>

namespace efeplan {

namespace {

constexpr double kSqrt2 = std::numbers::sqrt2;

// Phi(a) - Phi(b) for a >= b, without cancellation in either tail.
double cdf_difference(double a, double b) {
  if (b > 0) return 0.5 * (std::erfc(b / kSqrt2) - std::erfc(a / kSqrt2));
  if (a < 0) return 0.5 * (std::erfc(-a / kSqrt2) - std::erfc(-b / kSqrt2));
  return 1.0 - 0.5 * std::erfc(a / kSqrt2) - 0.5 * std::erfc(-b / kSqrt2);
}

}  // namespace

double normal_cdf(double z) { return 0.5 * std::erfc(-z / kSqrt2); }

double normal_quantile(double p) {
  if (!(p > 0.0 && p < 1.0)) return std::numeric_limits<double>::quiet_NaN();
  // Solve in the tail that keeps precision: Phi(z) = p for p <= 1/2, else
  // Phi(-z) = 1 - p. Bisection on [-40, 0] (where Phi is monotone and
  // representable), then Newton steps to the last bit.
  const bool upper = p > 0.5;
  const double q = upper ? 1.0 - p : p;  // find z <= 0 with Phi(z) = q
  double lo = -40.0, hi = 0.0;
  for (int i = 0; i < 200 && hi - lo > 1e-15 * std::max(1.0, -lo); ++i) {
    const double mid = 0.5 * (lo + hi);
    if (normal_cdf(mid) < q) {
      lo = mid;
    } else {
      hi = mid;
    }
  }
  double z = 0.5 * (lo + hi);
  for (int i = 0; i < 3; ++i) {
    const double dens = std::exp(-0.5 * z * z) / std::sqrt(2.0 * std::numbers::pi);
    if (!(dens > 0)) break;
    const double step = (normal_cdf(z) - q) / dens;
    if (!std::isfinite(step)) break;
    z -= step;
  }
  return upper ? -z : z;
}

Status KeepOut::validate(int state_dim) const {
  if (disks.empty()) return Status::Ok();
  if (static_cast<int>(disks.size()) > kMaxKeepOutDisks) {
    return Status::Error(Code::kInvalidArgument,
                         "at most " + std::to_string(kMaxKeepOutDisks) + " keep-out disks");
  }
  if (!(max_probability > 0.0 && max_probability < 1.0)) {
    return Status::Error(Code::kInvalidArgument, "max_probability must be in (0, 1)");
  }
  for (const Disk& d : disks) {
    if (!d.center.allFinite() || !std::isfinite(d.radius) || !(d.radius > 0.0)) {
      return Status::Error(Code::kInvalidArgument,
                           "keep-out disks need finite centres and radii above zero");
    }
  }
  if (position[0] == position[1] || position[0] < 0 || position[1] < 0 ||
      position[0] >= state_dim || position[1] >= state_dim) {
    return Status::Error(Code::kInvalidArgument,
                         "the keep-out position indices must be two distinct state components");
  }
  return Status::Ok();
}

DiskBound disk_bound(const Vec2& m, const Mat2& S, const Disk& disk) {
  DiskBound b;
  const Vec2 delta = m - disk.center;
  const double d = delta.norm();
  const double r = disk.radius;
  const double scale = std::sqrt(std::max(S.trace(), 0.0));
  if (!(d > 1e-12 * (r + scale))) {
    // At the centre: the half-plane along the largest eigenvector is the
    // tightest one; the gradient is the one-sided derivative along it.
    Eigen::SelfAdjointEigenSolver<Mat2> eig(S);
    Vec2 n = eig.eigenvectors().col(1);
    if (n(0) < 0 || (n(0) == 0 && n(1) < 0)) n = -n;
    const double sigma = std::sqrt(std::max(n.dot(S * n), std::numeric_limits<double>::min()));
    b.z = (r - n.dot(delta)) / sigma;
    b.grad_z = -n / sigma;
  } else {
    const Vec2 n = delta / d;
    const Vec2 Sn = S * n;
    const double var = std::max(n.dot(Sn), std::numeric_limits<double>::min());
    const double sigma = std::sqrt(var);
    b.z = (r - d) / sigma;
    // d sigma / d m = (I - n n^T) S n / (d sigma)
    const Vec2 tangential = Sn - n * n.dot(Sn);
    b.grad_z = -n / sigma - (r - d) / (var * sigma * d) * tangential;
  }
  b.probability = normal_cdf(b.z);
  return b;
}

namespace {

// The integrand over phi in [-pi/2, pi/2], with x1 = c1 + r sin(phi): the
// density of x1 times the conditional probability of the chord in x2.
struct ChordIntegrand {
  double c1, c2, r, m1, m2, s11, slope, s_cond;
  double operator()(double phi) const {
    const double h = r * std::cos(phi);
    if (!(h > 0)) return 0.0;
    const double x1 = c1 + r * std::sin(phi);
    const double e = x1 - m1;
    const double dens = std::exp(-0.5 * e * e / s11) / std::sqrt(2.0 * std::numbers::pi * s11);
    if (dens == 0.0) return 0.0;
    const double mu = m2 + slope * e;
    return h * dens * cdf_difference((c2 + h - mu) / s_cond, (c2 - h - mu) / s_cond);
  }
};

double simpson(const ChordIntegrand& f, double a, double b, double fa, double fm, double fb,
               double whole, double tol, int depth) {
  const double m = 0.5 * (a + b);
  const double lm = 0.5 * (a + m), rm = 0.5 * (m + b);
  const double flm = f(lm), frm = f(rm);
  const double left = (m - a) / 6.0 * (fa + 4.0 * flm + fm);
  const double right = (b - m) / 6.0 * (fm + 4.0 * frm + fb);
  const double diff = left + right - whole;
  // Converged, or down to the roundoff of the panel's value.
  if (depth <= 0 || std::abs(diff) <= 15.0 * tol ||
      std::abs(diff) <= 1e-10 * std::abs(left + right)) {
    return left + right + diff / 15.0;
  }
  return simpson(f, a, m, fa, flm, fm, left, 0.5 * tol, depth - 1) +
         simpson(f, m, b, fm, frm, fb, right, 0.5 * tol, depth - 1);
}

}  // namespace

double disk_probability(const Vec2& m, const Mat2& S, const Disk& disk, double tolerance) {
  ChordIntegrand f{};
  f.c1 = disk.center(0);
  f.c2 = disk.center(1);
  f.r = disk.radius;
  f.m1 = m(0);
  f.m2 = m(1);
  f.s11 = S(0, 0);
  f.slope = S(0, 1) / S(0, 0);
  f.s_cond = std::sqrt(std::max(S(1, 1) - S(0, 1) * S(0, 1) / S(0, 0),
                                std::numeric_limits<double>::min()));
  // Panels: 8 uniform ones in phi, split further where x1 = m1 + k sd1
  // (k = 0, +-1, +-3, +-6) crosses the disk, so that a narrow Gaussian is
  // never missed between the first samples.
  constexpr int kPanels = 8;
  const double lo = -0.5 * std::numbers::pi, hi = 0.5 * std::numbers::pi;
  std::array<double, kPanels + 1 + 7> cuts{};
  size_t nc = 0;
  for (int i = 0; i <= kPanels; ++i) cuts[nc++] = lo + (hi - lo) * i / kPanels;
  const double sd1 = std::sqrt(f.s11);
  for (double k : {-6.0, -3.0, -1.0, 0.0, 1.0, 3.0, 6.0}) {
    const double sx = (f.m1 + k * sd1 - f.c1) / f.r;
    if (sx > -1.0 && sx < 1.0) cuts[nc++] = std::asin(sx);
  }
  std::sort(cuts.begin(), cuts.begin() + static_cast<std::ptrdiff_t>(nc));
  // A first estimate (Simpson on every panel) sets the absolute tolerance
  // relative to the value.
  struct Panel {
    double a, b, fa, fm, fb, whole;
  };
  std::array<Panel, kPanels + 7> panels{};
  size_t np = 0;
  double estimate = 0;
  for (size_t i = 0; i + 1 < nc; ++i) {
    const double a = cuts[i], b = cuts[i + 1];
    if (!(b > a)) continue;
    Panel p{a, b, f(a), f(0.5 * (a + b)), f(b), 0};
    p.whole = (b - a) / 6.0 * (p.fa + 4.0 * p.fm + p.fb);
    estimate += p.whole;
    panels[np++] = p;
  }
  const double tol = std::max(tolerance * std::max(estimate, 0.0), 1e-300) / static_cast<double>(np);
  double total = 0;
  for (size_t i = 0; i < np; ++i) {
    const Panel& p = panels[i];
    total += simpson(f, p.a, p.b, p.fa, p.fm, p.fb, p.whole, tol, 18);
  }
  return std::clamp(total, 0.0, 1.0);
}

KeepOutEvaluator::KeepOutEvaluator(const LinearDynamics& dynamics, const Gaussian& belief,
                                   const KeepOut& keep_out, int horizon)
    : dyn_(dynamics), m0_(belief.mean), ko_(keep_out), horizon_(horizon) {
  status_ = dyn_.validate();
  if (!status_.ok()) return;
  dx_ = dyn_.state_dim();
  du_ = dyn_.control_dim();
  if (horizon < 1) {
    status_ = Status::Error(Code::kInvalidArgument, "horizon must be at least 1");
    return;
  }
  if (belief.mean.size() != dx_ || belief.cov.rows() != dx_ || belief.cov.cols() != dx_ ||
      !belief.mean.allFinite() || !belief.cov.allFinite()) {
    status_ = Status::Error(Code::kInvalidArgument, "the belief does not fit the dynamics");
    return;
  }
  status_ = ko_.validate(dx_);
  if (!status_.ok()) return;
  z_limit_ = ko_.empty() ? 0.0 : normal_quantile(ko_.max_probability);
  const int i0 = ko_.position[0], i1 = ko_.position[1];
  StateMat S = belief.cov;
  Spp_.resize(static_cast<size_t>(horizon));
  for (int t = 0; t < horizon; ++t) {
    S = dyn_.A * S * dyn_.A.transpose() + dyn_.Q;
    S = 0.5 * (S + S.transpose()).eval();
    Mat2 P;
    P << S(i0, i0), S(i0, i1), S(i1, i0), S(i1, i1);
    if (!P.allFinite() || !(P(0, 0) > 0) || !(P.determinant() > 0)) {
      status_ = Status::Error(Code::kNotPositiveDefinite,
                              "the predicted position covariance at step " + std::to_string(t + 1) +
                                  " is not positive definite");
      return;
    }
    Spp_[static_cast<size_t>(t)] = P;
  }
  pos_.assign(static_cast<size_t>(horizon), Vec2::Zero());
  grad_z_.assign(static_cast<size_t>(num_constraints()), Vec2::Zero());
  prob_.assign(static_cast<size_t>(num_constraints()), 0.0);
}

Status KeepOutEvaluator::evaluate(const double* u, double* g) {
  if (!status_.ok()) return status_;
  StateVec m = m0_;
  ControlVec ut(du_);
  const int K = num_disks();
  for (int t = 0; t < horizon_; ++t) {
    for (int j = 0; j < du_; ++j) ut(j) = u[t * du_ + j];
    m = dyn_.mean_step(m, ut.data());
    const Vec2 p(m(ko_.position[0]), m(ko_.position[1]));
    if (!p.allFinite()) return Status::Error(Code::kNonFinite, "predicted position not finite");
    pos_[static_cast<size_t>(t)] = p;
    for (int k = 0; k < K; ++k) {
      const auto i = static_cast<size_t>(t * K + k);
      const DiskBound b = disk_bound(p, Spp_[static_cast<size_t>(t)], ko_.disks[static_cast<size_t>(k)]);
      if (!std::isfinite(b.z) || !b.grad_z.allFinite()) {
        return Status::Error(Code::kNonFinite, "keep-out bound not finite");
      }
      g[i] = b.z - z_limit_;
      grad_z_[i] = b.grad_z;
      prob_[i] = b.probability;
    }
  }
  return Status::Ok();
}

void KeepOutEvaluator::gradient(const double* w, double* grad_u) const {
  // lambda_t = E^T w_t + A^T lambda_{t+1}, d/du_t = B^T lambda_t.
  const int K = num_disks();
  StateVec lam = StateVec::Zero(dx_);
  for (int t = horizon_ - 1; t >= 0; --t) {
    lam = dyn_.a_transpose_times(lam);
    for (int k = 0; k < K; ++k) {
      const auto i = static_cast<size_t>(t * K + k);
      if (w[i] == 0.0) continue;
      lam(ko_.position[0]) += w[i] * grad_z_[i](0);
      lam(ko_.position[1]) += w[i] * grad_z_[i](1);
    }
    for (int j = 0; j < du_; ++j) grad_u[t * du_ + j] += dyn_.B.col(j).dot(lam);
  }
}

void KeepOutEvaluator::jacobian(double* jac) const {
  // Row (t, k): lambda_t = E^T dz/dm_t, lambda_s = A^T lambda_{s+1}, and
  // d/du_s = B^T lambda_s for s <= t.
  const int K = num_disks(), n = num_variables();
  std::fill(jac, jac + static_cast<size_t>(num_constraints()) * static_cast<size_t>(n), 0.0);
  for (int t = 0; t < horizon_; ++t) {
    for (int k = 0; k < K; ++k) {
      const auto i = static_cast<size_t>(t * K + k);
      double* row = jac + i * static_cast<size_t>(n);
      StateVec lam = StateVec::Zero(dx_);
      lam(ko_.position[0]) = grad_z_[i](0);
      lam(ko_.position[1]) = grad_z_[i](1);
      for (int s = t; s >= 0; --s) {
        if (s < t) lam = dyn_.a_transpose_times(lam);
        for (int j = 0; j < du_; ++j) row[s * du_ + j] = dyn_.B.col(j).dot(lam);
      }
    }
  }
}

Status keep_out_report(KeepOutEvaluator& ev, const double* u, KeepOutReport& out, bool exact) {
  const int T = ev.horizon(), K = ev.num_disks();
  std::vector<double> g(static_cast<size_t>(ev.num_constraints()));
  if (Status st = ev.evaluate(u, g.data()); !st.ok()) return st;
  out = KeepOutReport{};
  out.bound.assign(static_cast<size_t>(T), 0.0);
  if (exact) out.exact.assign(static_cast<size_t>(T), 0.0);
  out.largest_violation = -std::numeric_limits<double>::infinity();
  const double pmax = ev.keep_out().max_probability;
  for (int t = 0; t < T; ++t) {
    for (int k = 0; k < K; ++k) {
      const auto i = static_cast<size_t>(t * K + k);
      const double pb = ev.bound_probability(static_cast<int>(i));
      out.bound[static_cast<size_t>(t)] = std::max(out.bound[static_cast<size_t>(t)], pb);
      if (exact) {
        const double pe = disk_probability(ev.position_mean(t), ev.position_cov(t),
                                           ev.keep_out().disks[static_cast<size_t>(k)]);
        out.exact[static_cast<size_t>(t)] = std::max(out.exact[static_cast<size_t>(t)], pe);
      }
      out.largest_violation = std::max(out.largest_violation, g[i]);
      // The probability itself decides (z <= z* up to z*'s last bit).
      if (pb > pmax) out.satisfied = false;
    }
    out.largest_bound = std::max(out.largest_bound, out.bound[static_cast<size_t>(t)]);
    if (exact) out.largest_exact = std::max(out.largest_exact, out.exact[static_cast<size_t>(t)]);
  }
  if (K == 0) out.largest_violation = 0;
  return Status::Ok();
}

}  // namespace efeplan
