// Independent reference implementations for the planner tests.
//
// Everything here is written from the paper's equations, not from the
// library: sensor functions and their hand-derived derivatives, a naive
// sigma-point unscented transform with explicit weights and an explicit
// inverse (in long double), the Taylor approximations from hand Hessians, a
// textbook Kalman filter, the Gaussian KL divergence, Lemma 1's ambiguity and
// the expected free energy of a control sequence. The library's own
// arithmetic is never used to produce an expected value.
#pragma once

// GCC's -Wnull-dereference fires inside Eigen on the dynamic-size temporaries
// of these reference computations (it cannot prove the sizes positive). It
// must be switched off before Eigen is first included, so every test file
// includes this header first.
#pragma GCC diagnostic ignored "-Wnull-dereference"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "efeplan/approximation.hpp"
#include "efeplan/efe.hpp"
#include "efeplan/model.hpp"
#include "efeplan/types.hpp"

namespace efeplan_test {

using Vec = Eigen::VectorXd;
using Mat = Eigen::MatrixXd;
using LD = long double;
template <typename T>
using VecT = Eigen::Matrix<T, Eigen::Dynamic, 1>;
template <typename T>
using MatT = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic>;

inline constexpr double kPi = 3.141592653589793238462643383279502884;
inline constexpr LD kPiL = 3.141592653589793238462643383279502884L;

// Angle into (-pi, pi], written without the library's wrap_angle.
template <typename T>
T wrap(T a) {
  const T pi = static_cast<T>(kPiL);
  T r = std::fmod(a + pi, 2 * pi);  // (-2 pi, 2 pi)
  if (r <= 0) r += 2 * pi;          // (0, 2 pi]
  return r - pi;
}

// ---------------------------------------------------------------- random
class TestRng {
 public:
  explicit TestRng(uint64_t seed) : gen_(seed) {}
  double normal() { return normal_(gen_); }
  double uniform(double a, double b) { return std::uniform_real_distribution<double>(a, b)(gen_); }
  Vec normal_vec(int n) {
    Vec v(n);
    for (int i = 0; i < n; ++i) v(i) = normal();
    return v;
  }
  Vec uniform_vec(int n, double a, double b) {
    Vec v(n);
    for (int i = 0; i < n; ++i) v(i) = uniform(a, b);
    return v;
  }
  std::mt19937_64& engine() { return gen_; }

 private:
  std::mt19937_64 gen_;
  std::normal_distribution<double> normal_;
};

inline Mat random_orthogonal(int n, TestRng& rng) {
  Mat G(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) G(i, j) = rng.normal();
  Eigen::HouseholderQR<Mat> qr(G);
  return qr.householderQ() * Mat::Identity(n, n);
}

// Symmetric positive definite with eigenvalues log-uniform in [lo, hi].
inline Mat random_spd(int n, double lo, double hi, TestRng& rng) {
  const Mat V = random_orthogonal(n, rng);
  Vec d(n);
  for (int i = 0; i < n; ++i) d(i) = std::exp(rng.uniform(std::log(lo), std::log(hi)));
  Mat S = V * d.asDiagonal() * V.transpose();
  return 0.5 * (S + S.transpose());
}

inline Eigen::Vector2d on_circle(const Eigen::Vector2d& centre, double r, double angle) {
  return centre + r * Eigen::Vector2d(std::cos(angle), std::sin(angle));
}

// ---------------------------------------------------------------- comparison
// Frobenius relative error with a floor on the reference norm.
inline double rel_err(const Mat& a, const Mat& ref, double floor = 1e-300) {
  return (a - ref).norm() / std::max(ref.norm(), floor);
}

// Difference of two observation vectors, angle outputs wrapped.
inline Vec obs_diff(const Vec& a, const Vec& b, const std::vector<bool>& angle) {
  Vec d = a - b;
  for (int i = 0; i < d.size(); ++i)
    if (angle[static_cast<size_t>(i)]) d(i) = wrap(d(i));
  return d;
}

inline double logdet(const Mat& M) {
  Eigen::LLT<Mat> llt(M);
  if (llt.info() != Eigen::Success) return std::numeric_limits<double>::quiet_NaN();
  double s = 0;
  for (int i = 0; i < M.rows(); ++i) s += std::log(llt.matrixL()(i, i));
  return 2 * s;
}

inline bool spd_by_eigenvalues(const Mat& M) {
  if (!M.allFinite()) return false;
  if ((M - M.transpose()).cwiseAbs().maxCoeff() > 1e-9 * std::max(1.0, M.cwiseAbs().maxCoeff()))
    return false;
  Eigen::SelfAdjointEigenSolver<Mat> es(0.5 * (M + M.transpose()));
  return es.eigenvalues().minCoeff() > 0.0;
}

// 4th-order central difference d/dh f(h) at h = 0 with step h; f returns a
// flat vector.
template <typename F>
Vec central_diff(F&& f, double h) {
  const Vec fm2 = f(-2 * h), fm1 = f(-h), fp1 = f(h), fp2 = f(2 * h);
  return (fm2 - 8 * fm1 + 8 * fp1 - fp2) / (12 * h);
}

inline Vec flatten(const Mat& m) { return Eigen::Map<const Vec>(m.data(), m.size()); }

// ---------------------------------------------------------------- sensors
// The sensor of the paper written out by hand: y = g(p) of the position.
struct RefSensor {
  enum class Kind { kRangeBearing, kRange, kBearing, kBeacons, kPosition };
  Kind kind = Kind::kPosition;
  std::vector<Eigen::Vector2d> stations;

  static RefSensor from(const efeplan::Sensor& s) {
    RefSensor r;
    const std::string_view name = s.kind_name();
    if (name == "range_bearing") {
      r.kind = Kind::kRangeBearing;
    } else if (name == "range") {
      r.kind = Kind::kRange;
    } else if (name == "bearing") {
      r.kind = Kind::kBearing;
    } else if (name == "beacons") {
      r.kind = Kind::kBeacons;
    } else {
      r.kind = Kind::kPosition;
    }
    for (int i = 0; i < s.num_stations(); ++i) {
      const efeplan::PointVec p = s.station(i);
      r.stations.emplace_back(p(0), p(1));
    }
    return r;
  }

  [[nodiscard]] int dim() const {
    switch (kind) {
      case Kind::kRangeBearing:
        return 2;
      case Kind::kRange:
        return 1;
      case Kind::kBearing:
        return 1;
      case Kind::kBeacons:
        return 2 * static_cast<int>(stations.size());
      case Kind::kPosition:
        return 2;
    }
    return 0;
  }
  // Beacons: [range_1, bearing_1, range_2, bearing_2, ...].
  [[nodiscard]] std::vector<bool> angles() const {
    std::vector<bool> a(static_cast<size_t>(dim()), false);
    switch (kind) {
      case Kind::kRangeBearing:
        a[1] = true;
        break;
      case Kind::kBearing:
        a[0] = true;
        break;
      case Kind::kBeacons:
        for (size_t i = 0; i < stations.size(); ++i) a[2 * i + 1] = true;
        break;
      default:
        break;
    }
    return a;
  }
  [[nodiscard]] unsigned angle_mask() const {
    unsigned m = 0;
    const auto a = angles();
    for (size_t i = 0; i < a.size(); ++i)
      if (a[i]) m |= 1U << i;
    return m;
  }

  template <typename T>
  VecT<T> g(T p1, T p2) const {
    VecT<T> y(dim());
    auto rng = [&](size_t s) {
      const T d1 = p1 - static_cast<T>(stations[s](0)), d2 = p2 - static_cast<T>(stations[s](1));
      return std::sqrt(d1 * d1 + d2 * d2);
    };
    auto brg = [&](size_t s) {
      const T d1 = p1 - static_cast<T>(stations[s](0)), d2 = p2 - static_cast<T>(stations[s](1));
      return std::atan2(d2, d1);
    };
    switch (kind) {
      case Kind::kRangeBearing:
        y << rng(0), brg(0);
        break;
      case Kind::kRange:
        y << rng(0);
        break;
      case Kind::kBearing:
        y << brg(0);
        break;
      case Kind::kBeacons:
        for (size_t s = 0; s < stations.size(); ++s) {
          y(static_cast<Eigen::Index>(2 * s)) = rng(s);
          y(static_cast<Eigen::Index>(2 * s + 1)) = brg(s);
        }
        break;
      case Kind::kPosition:
        y << p1, p2;
        break;
    }
    return y;
  }
  [[nodiscard]] Vec g(const Eigen::Vector2d& p) const { return g<double>(p(0), p(1)); }

  // Hand-derived first and second derivatives, with d = p - station, r = |d|:
  //   range:   J = d^T / r,  H = [d2^2, -d1 d2; -d1 d2, d1^2] / r^3
  //   bearing: J = [-d2, d1] / r^2,
  //            H = [2 d1 d2, d2^2 - d1^2; d2^2 - d1^2, -2 d1 d2] / r^4
  [[nodiscard]] Mat jacobian(const Eigen::Vector2d& p) const {
    Mat J = Mat::Zero(dim(), 2);
    auto put = [&](int row, size_t s, bool bearing) {
      const Eigen::Vector2d d = p - stations[s];
      const double r2 = d.squaredNorm(), r = std::sqrt(r2);
      if (bearing) {
        J(row, 0) = -d(1) / r2;
        J(row, 1) = d(0) / r2;
      } else {
        J(row, 0) = d(0) / r;
        J(row, 1) = d(1) / r;
      }
    };
    switch (kind) {
      case Kind::kRangeBearing:
        put(0, 0, false);
        put(1, 0, true);
        break;
      case Kind::kRange:
        put(0, 0, false);
        break;
      case Kind::kBearing:
        put(0, 0, true);
        break;
      case Kind::kBeacons:
        for (size_t s = 0; s < stations.size(); ++s) {
          put(static_cast<int>(2 * s), s, false);
          put(static_cast<int>(2 * s + 1), s, true);
        }
        break;
      case Kind::kPosition:
        J.setIdentity();
        break;
    }
    return J;
  }
  [[nodiscard]] std::vector<Eigen::Matrix2d> hessians(const Eigen::Vector2d& p) const {
    std::vector<Eigen::Matrix2d> H(static_cast<size_t>(dim()), Eigen::Matrix2d::Zero());
    auto put = [&](size_t row, size_t s, bool bearing) {
      const Eigen::Vector2d d = p - stations[s];
      const double r2 = d.squaredNorm(), r = std::sqrt(r2);
      Eigen::Matrix2d h;
      if (bearing) {
        h << 2 * d(0) * d(1), d(1) * d(1) - d(0) * d(0), d(1) * d(1) - d(0) * d(0),
            -2 * d(0) * d(1);
        h /= r2 * r2;
      } else {
        h << d(1) * d(1), -d(0) * d(1), -d(0) * d(1), d(0) * d(0);
        h /= r2 * r;
      }
      H[row] = h;
    };
    switch (kind) {
      case Kind::kRangeBearing:
        put(0, 0, false);
        put(1, 0, true);
        break;
      case Kind::kRange:
        put(0, 0, false);
        break;
      case Kind::kBearing:
        put(0, 0, true);
        break;
      case Kind::kBeacons:
        for (size_t s = 0; s < stations.size(); ++s) {
          put(2 * s, s, false);
          put(2 * s + 1, s, true);
        }
        break;
      case Kind::kPosition:
        break;
    }
    return H;
  }
  [[nodiscard]] double nearest(const Eigen::Vector2d& p) const {
    double best = std::numeric_limits<double>::infinity();
    for (const auto& s : stations) best = std::min(best, (p - s).norm());
    return best;
  }
};

// ---------------------------------------------------------------- approximations
template <typename T>
struct RefJoint {
  VecT<T> mu;
  MatT<T> Sigma, Gamma, C;
  // UT only: sum_i |W_i^c| |g(chi_i) - mu|^2 times the unit roundoff of T, a
  // bound on the rounding error of the naive weighted sums (the weights are
  // of size 1/alpha^2).
  double rounding = 0;
};

// Eq. (taylor1) / Eq. (taylor2) from the hand derivatives, in the full state
// (D_x >= 2, the sensor reads the first two components). C from its
// definition Sigma - Gamma^T S^-1 Gamma with an explicit inverse.
inline RefJoint<double> ref_taylor(const RefSensor& sen, const Mat& R, const Vec& m, const Mat& S,
                                   bool second_order) {
  const int dx = static_cast<int>(m.size()), dy = sen.dim();
  const Eigen::Vector2d p = m.head<2>();
  Mat G = Mat::Zero(dy, dx);
  G.leftCols(2) = sen.jacobian(p);
  RefJoint<double> out;
  out.mu = sen.g(p);
  out.Sigma = G * S * G.transpose() + R;
  out.Gamma = S * G.transpose();
  if (second_order) {
    const auto H2 = sen.hessians(p);
    std::vector<Mat> H(static_cast<size_t>(dy));
    for (int i = 0; i < dy; ++i) {
      H[static_cast<size_t>(i)] = Mat::Zero(dx, dx);
      H[static_cast<size_t>(i)].topLeftCorner(2, 2) = H2[static_cast<size_t>(i)];
    }
    for (int i = 0; i < dy; ++i) {
      out.mu(i) += 0.5 * (H[static_cast<size_t>(i)] * S).trace();
      for (int j = 0; j < dy; ++j)
        out.Sigma(i, j) +=
            0.5 * (H[static_cast<size_t>(i)] * S * H[static_cast<size_t>(j)] * S).trace();
    }
  }
  const auto ang = sen.angles();
  for (int i = 0; i < dy; ++i)
    if (ang[static_cast<size_t>(i)]) out.mu(i) = wrap(out.mu(i));
  out.C = out.Sigma - out.Gamma.transpose() * S.inverse() * out.Gamma;
  return out;
}

// The (2 D_x + 1)-point unscented transform of Eqs. (ut_spoints)-(ut-sigma-gamma)
// with the usual weights: W0m = lambda / (D_x + lambda),
// W0c = W0m + 1 - alpha^2 + beta, Wi = 1 / (2 (D_x + lambda)). Angle outputs
// of the sigma points are unwrapped around g(m) before averaging.
template <typename T>
RefJoint<T> ref_unscented(const RefSensor& sen, const MatT<T>& R, const VecT<T>& m,
                          const MatT<T>& S, T alpha, T beta, T kappa, bool symmetric_sqrt) {
  const int dx = static_cast<int>(m.size()), dy = sen.dim();
  const T lambda = alpha * alpha * (dx + kappa) - dx;
  const T c = dx + lambda;
  MatT<T> L;
  if (symmetric_sqrt) {
    Eigen::SelfAdjointEigenSolver<MatT<T>> es(S);
    L = es.eigenvectors() * es.eigenvalues().cwiseSqrt().asDiagonal() *
        es.eigenvectors().transpose();
  } else {
    Eigen::LLT<MatT<T>> llt(S);
    L = llt.matrixL();
  }
  const int n = 2 * dx + 1;
  MatT<T> X(dx, n);
  X.col(0) = m;
  for (int k = 0; k < dx; ++k) {
    X.col(1 + k) = m + std::sqrt(c) * L.col(k);
    X.col(1 + dx + k) = m - std::sqrt(c) * L.col(k);
  }
  VecT<T> wm(n), wc(n);
  wm(0) = lambda / c;
  wc(0) = lambda / c + 1 - alpha * alpha + beta;
  for (int i = 1; i < n; ++i) wm(i) = wc(i) = 1 / (2 * c);
  MatT<T> Y(dy, n);
  for (int i = 0; i < n; ++i) Y.col(i) = sen.g<T>(X(0, i), X(1, i));
  const auto ang = sen.angles();
  for (int r = 0; r < dy; ++r)
    if (ang[static_cast<size_t>(r)])
      for (int i = 1; i < n; ++i) Y(r, i) = Y(r, 0) + wrap<T>(Y(r, i) - Y(r, 0));
  RefJoint<T> out;
  out.mu = Y * wm;
  out.Sigma = R;
  out.Gamma = MatT<T>::Zero(dx, dy);
  T mag = 0;
  for (int i = 0; i < n; ++i) {
    const VecT<T> dyv = Y.col(i) - out.mu;
    out.Sigma += wc(i) * dyv * dyv.transpose();
    out.Gamma += wc(i) * (X.col(i) - m) * dyv.transpose();
    mag += std::abs(wc(i)) * dyv.squaredNorm();
  }
  out.rounding = static_cast<double>(mag * std::numeric_limits<T>::epsilon());
  out.C = out.Sigma - out.Gamma.transpose() * S.inverse() * out.Gamma;
  for (int r = 0; r < dy; ++r)
    if (ang[static_cast<size_t>(r)]) out.mu(r) = wrap<T>(out.mu(r));
  return out;
}

// Largest distance of a sigma point's position offset, relative to the
// distance of the mean to the nearest station: used to keep the UT away from
// stations (and away from the opposite ray where a bearing deviation wraps).
inline double ut_offset_ratio(const RefSensor& sen, const Vec& m, const Mat& S, double alpha,
                              double kappa) {
  const int dx = static_cast<int>(m.size());
  const double c = alpha * alpha * (dx + kappa);
  Eigen::SelfAdjointEigenSolver<Mat> es(S.topLeftCorner(2, 2));
  const double spread = std::sqrt(c * es.eigenvalues().maxCoeff());
  return spread / sen.nearest(m.head<2>());
}

inline RefJoint<double> to_double(const RefJoint<LD>& j) {
  return {j.mu.cast<double>(), j.Sigma.cast<double>(), j.Gamma.cast<double>(), j.C.cast<double>(),
          j.rounding};
}

// Tolerance on Lemma 1's ambiguity when the reference C carries an absolute
// rounding error of about `rounding` (first order: (1/2) |C^-1|_F |dC|_F),
// with a safety factor, plus a floor.
inline double ambiguity_tolerance(const Mat& C, double rounding, double floor = 1e-7) {
  return floor + 10.0 * 0.5 * C.inverse().norm() * rounding * static_cast<double>(C.rows());
}

inline RefJoint<double> ref_unscented_d(const RefSensor& sen, const Mat& R, const Vec& m,
                                        const Mat& S, double alpha, double beta, double kappa,
                                        bool symmetric_sqrt) {
  return to_double(ref_unscented<LD>(sen, R.cast<LD>(), m.cast<LD>(), S.cast<LD>(), alpha, beta,
                                     kappa, symmetric_sqrt));
}

inline RefJoint<double> ref_joint(const RefSensor& sen, const Mat& R, const Vec& m, const Mat& S,
                                  efeplan::Approximation a, const efeplan::UtParams& ut) {
  if (a == efeplan::Approximation::kET1) return ref_taylor(sen, R, m, S, false);
  if (a == efeplan::Approximation::kET2) return ref_taylor(sen, R, m, S, true);
  if (a == efeplan::Approximation::kUT) {
    return ref_unscented_d(sen, R, m, S, ut.alpha, ut.beta, ut.kappa,
                           ut.sqrt == efeplan::UtParams::Sqrt::kSymmetric);
  }
  return {};
}

// Lemma 1: (D_y/2) ln(2 pi e) + (1/2) ln|C|.
inline double ref_ambiguity(const Mat& C) {
  const double dy = static_cast<double>(C.rows());
  return 0.5 * dy * std::log(2 * kPi * std::exp(1.0)) + 0.5 * std::log(C.determinant());
}

// KL(N(mu1, S1) || N(mu2, S2)) with angle outputs' mean difference wrapped.
inline double ref_kl(const Vec& mu1, const Mat& S1, const Vec& mu2, const Mat& S2,
                     const std::vector<bool>& angle) {
  const Mat P2 = S2.inverse();
  const Vec d = obs_diff(mu2, mu1, angle);
  return 0.5 * (std::log(S2.determinant() / S1.determinant()) - static_cast<double>(mu1.size()) +
                (P2 * S1).trace() + d.dot(P2 * d));
}

// The library evaluates the UT from second differences of g along the sigma
// directions, g(m +- sqrt(c) L_k) - g(m), in double precision: s = mu - g(m)
// then carries an absolute rounding error of about D_x eps |g| / c (2e-10 at
// alpha = 1e-3), and C and Sigma about 2 |beta - alpha^2| |s| times that.
// These are the library's own accuracy limits, used as allowances below.
struct UtRounding {
  double mu = 0, cov = 0;
};
inline UtRounding ut_rounding(const efeplan::UtParams& ut, int dx, double gnorm, double snorm) {
  const double e = dx * std::numeric_limits<double>::epsilon() * std::max(1.0, gnorm) / ut.c(dx);
  return {10 * e, 20 * std::abs(ut.beta - ut.alpha * ut.alpha) * snorm * e + 10 * e * e};
}

// ---------------------------------------------------------------- filter
struct RefPosterior {
  Vec m;
  Mat S;
  Vec innovation;
  double neg_log_evidence = 0;
};

// Bayes correction with a Gaussian joint (Section 3.2):
// m = m_bar + Gamma Sigma^-1 (y - mu), S = S_bar - Gamma Sigma^-1 Gamma^T.
inline RefPosterior ref_correct(const RefJoint<double>& j, const Vec& m_bar, const Mat& S_bar,
                                const Vec& y, const std::vector<bool>& angle) {
  RefPosterior out;
  const Mat Si = j.Sigma.inverse();
  out.innovation = obs_diff(y, j.mu, angle);
  out.m = m_bar + j.Gamma * Si * out.innovation;
  out.S = S_bar - j.Gamma * Si * j.Gamma.transpose();
  const double dy = static_cast<double>(y.size());
  out.neg_log_evidence = 0.5 * (dy * std::log(2 * kPi) + std::log(j.Sigma.determinant()) +
                                out.innovation.dot(Si * out.innovation));
  return out;
}

// Textbook Kalman filter step for y = H x + v.
inline RefPosterior ref_kalman(const Mat& A, const Mat& B, const Mat& Q, const Mat& H, const Mat& R,
                               const Vec& m, const Mat& S, const Vec& u, const Vec& y) {
  const Vec mb = A * m + B * u;
  const Mat Sb = A * S * A.transpose() + Q;
  const Mat Sy = H * Sb * H.transpose() + R;
  const Mat K = Sb * H.transpose() * Sy.inverse();
  RefPosterior out;
  out.innovation = y - H * mb;
  out.m = mb + K * out.innovation;
  out.S = (Mat::Identity(m.size(), m.size()) - K * H) * Sb;
  const double dy = static_cast<double>(y.size());
  out.neg_log_evidence = 0.5 * (dy * std::log(2 * kPi) + std::log(Sy.determinant()) +
                                out.innovation.dot(Sy.inverse() * out.innovation));
  return out;
}

// ---------------------------------------------------------------- expected free energy
struct RefStep {
  Vec m;
  Mat S;
  Vec mu;
  Mat Sigma;
  double risk = 0, ambiguity = 0, control = 0;
  double tol = 0;  // rounding of the naive UT reference in the ambiguity
};
struct RefEfe {
  double total = 0, risk = 0, ambiguity = 0, control = 0, tol = 0;
  std::vector<RefStep> steps;
};

// Risk (Eq. risk) and ambiguity (Lemma 1) of one predicted state N(m, S).
inline void ref_step_terms(const RefSensor& sen, const Mat& R, const Vec& m, const Mat& S,
                           const Vec& goal_mean, const Mat& goal_cov, const efeplan::Objective& obj,
                           RefStep& st) {
  const RefJoint<double> j = ref_joint(sen, R, m, S, obj.approximation, obj.ut);
  st.mu = j.mu;
  st.Sigma = j.Sigma;
  std::vector<bool> ang = sen.angles();
  if (!obj.wrap_angles) ang.assign(ang.size(), false);
  st.risk = ref_kl(j.mu, j.Sigma, goal_mean, goal_cov, ang);
  st.ambiguity = obj.ambiguity ? ref_ambiguity(j.C) : 0.0;
  if (obj.ambiguity && obj.approximation == efeplan::Approximation::kUT) {
    const Vec g0 = sen.g(Eigen::Vector2d(m.head<2>()));
    const UtRounding lr = ut_rounding(obj.ut, static_cast<int>(m.size()), g0.norm(),
                                      obs_diff(j.mu, g0, sen.angles()).norm());
    st.tol = ambiguity_tolerance(j.C, j.rounding + lr.cov, 0.0);
  }
}

// The expected free energy (or MPC cost) of flat step-major controls u over
// horizon T from belief N(m0, S0): open-loop prediction m_t = A m_{t-1} + B u_t,
// S_t = A S_{t-1} A^T + Q.
inline RefEfe ref_efe(const efeplan::Model& model, const Vec& m0, const Mat& S0,
                      const Vec& goal_mean, const Mat& goal_cov, const efeplan::Objective& obj,
                      int T, const std::vector<double>& u) {
  const Mat A = model.dynamics.A, B = model.dynamics.B, Q = model.dynamics.Q, R = model.R;
  const int du = static_cast<int>(B.cols());
  const RefSensor sen = RefSensor::from(model.sensor);
  RefEfe out;
  Vec m = m0;
  Mat S = S0;
  const double eta = obj.control_precision;
  for (int t = 0; t < T; ++t) {
    Vec ut(du);
    for (int j = 0; j < du; ++j) ut(j) = u[static_cast<size_t>(t * du + j)];
    m = A * m + B * ut;
    S = A * S * A.transpose() + Q;
    RefStep st;
    st.m = m;
    st.S = S;
    if (obj.kind == efeplan::Objective::Kind::kMpc) {
      const Mat C = obj.cost_matrix;
      const Vec e = m - Vec(obj.goal_state);
      st.risk = e.dot(C * e);
      st.control = eta * ut.squaredNorm();
    } else {
      ref_step_terms(sen, R, m, S, goal_mean, goal_cov, obj, st);
      st.control = 0.5 * du * std::log(2 * kPi / eta) + 0.5 * eta * ut.squaredNorm();
    }
    out.risk += st.risk;
    out.ambiguity += st.ambiguity;
    out.control += st.control;
    out.tol += st.tol;
    out.steps.push_back(st);
  }
  out.total = out.risk + out.ambiguity + out.control;
  return out;
}

// ---------------------------------------------------------------- conversions
inline efeplan::StateVec sv(const Vec& v) { return efeplan::StateVec(v); }
inline efeplan::StateMat sm(const Mat& m) { return efeplan::StateMat(m); }
inline efeplan::ObsVec ov(const Vec& v) { return efeplan::ObsVec(v); }
inline efeplan::ObsMat om(const Mat& m) { return efeplan::ObsMat(m); }
inline efeplan::ControlVec cv(const Vec& v) { return efeplan::ControlVec(v); }

// The paper's double integrator written out from Eq. (3).
inline void ref_double_integrator(double dt, double s1, double s2, Mat& A, Mat& B, Mat& Q) {
  A = Mat::Identity(4, 4);
  A(0, 2) = dt;
  A(1, 3) = dt;
  B = Mat::Zero(4, 2);
  B(2, 0) = dt;
  B(3, 1) = dt;
  Q = Mat::Zero(4, 4);
  const double s[2] = {s1 * s1, s2 * s2};
  for (int i = 0; i < 2; ++i) {
    Q(i, i) = s[i] * dt * dt * dt / 3;
    Q(i, i + 2) = Q(i + 2, i) = s[i] * dt * dt / 2;
    Q(i + 2, i + 2) = s[i] * dt;
  }
}

inline efeplan::Model make_model(const efeplan::Sensor& sensor, const Mat& R, double dt = 0.5,
                                 double sigma = 0.1) {
  Mat A, B, Q;
  ref_double_integrator(dt, sigma, sigma, A, B, Q);
  efeplan::Model model;
  model.dynamics.A = sm(A);
  model.dynamics.B = efeplan::InputMat(B);
  model.dynamics.Q = sm(Q);
  model.sensor = sensor;
  model.R = om(R);
  return model;
}

inline std::string fmt(double v, int prec = 6) {
  std::ostringstream os;
  os.precision(prec);
  os << v;
  return os.str();
}

}  // namespace efeplan_test
