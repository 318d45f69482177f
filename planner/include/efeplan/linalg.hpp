// Careful small linear algebra: checked Cholesky factors, log-determinants
// from them, symmetry checks, angle wrapping.
#pragma once

#include <Eigen/Cholesky>
#include <cmath>
#include <numbers>

#include "efeplan/types.hpp"

namespace efeplan {

inline constexpr double kPi = std::numbers::pi;
inline constexpr double kLog2Pi = 1.8378770664093454836;  // ln(2 pi)

// Wrap an angle into (-pi, pi].
inline double wrap_angle(double a) {
  if (a > -kPi && a <= kPi) return a;
  double r = std::remainder(a, 2.0 * kPi);  // in [-pi, pi]
  if (r <= -kPi) r += 2.0 * kPi;
  return r;
}

template <typename Derived>
bool all_finite(const Eigen::MatrixBase<Derived>& m) {
  return m.allFinite();
}

// |M - M^T| <= rel * max(1, max|M|) entrywise.
template <typename Derived>
bool is_symmetric(const Eigen::MatrixBase<Derived>& m, double rel = 1e-9) {
  if (m.rows() != m.cols()) return false;
  const double scale = std::max(1.0, m.cwiseAbs().maxCoeff());
  return ((m - m.transpose()).cwiseAbs().maxCoeff()) <= rel * scale;
}

template <typename Mat>
void symmetrize(Mat& m) {
  m = (0.5 * (m + m.transpose())).eval();
}

// ln|M| from the Cholesky factor of an SPD matrix.
template <typename Llt>
double logdet_from_llt(const Llt& llt) {
  const auto& L = llt.matrixLLT();
  double s = 0.0;
  for (Eigen::Index i = 0; i < L.rows(); ++i) s += std::log(L(i, i));
  return 2.0 * s;
}

// Cholesky with the result checked: info() ok and a strictly positive,
// finite diagonal.
template <typename Mat, typename Llt>
bool checked_llt(const Mat& m, Llt& llt) {
  if (!m.allFinite()) return false;
  llt.compute(m);
  if (llt.info() != Eigen::Success) return false;
  const auto& L = llt.matrixLLT();
  for (Eigen::Index i = 0; i < L.rows(); ++i) {
    const double d = L(i, i);
    if (!(d > 0.0) || !std::isfinite(d)) return false;
  }
  return true;
}

// M^-1 from the Cholesky factor L of an SPD matrix M = L L^T, as
// L^-T L^-1 by plain loops: L^-1 by forward substitution, then the product,
// n^3 / 2 multiplications and no blocking, which for the small matrices of
// a planning step (observation covariances, 2 x 2 for range and bearing) is
// several times faster than llt.solve(Identity) and allocates nothing for a
// fixed-maximum-size Mat. The result is symmetric by construction.
template <typename Llt, typename Mat>
void inverse_from_llt(const Llt& llt, Mat& inv) {
  const auto& L = llt.matrixLLT();  // the lower triangle holds L
  const Eigen::Index n = L.rows();
  Mat li(n, n);  // L^-1, lower triangular
  for (Eigen::Index j = 0; j < n; ++j) {
    li(j, j) = 1.0 / L(j, j);
    for (Eigen::Index i = j + 1; i < n; ++i) {
      double s = 0.0;
      for (Eigen::Index k = j; k < i; ++k) s += L(i, k) * li(k, j);
      li(i, j) = -s / L(i, i);
    }
  }
  inv.resize(n, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index j = 0; j <= i; ++j) {
      double s = 0.0;
      for (Eigen::Index k = i; k < n; ++k) s += li(k, i) * li(k, j);
      inv(i, j) = s;
      inv(j, i) = s;
    }
  }
}

// Symmetric and positive definite (by a checked Cholesky factor).
template <typename Mat>
bool is_spd(const Mat& m, double rel = 1e-9) {
  if (!is_symmetric(m, rel)) return false;
  Eigen::LLT<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, Mat::MaxRowsAtCompileTime,
                            Mat::MaxColsAtCompileTime>>
      llt(m.rows());
  return checked_llt(m, llt);
}

}  // namespace efeplan
