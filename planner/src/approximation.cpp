#include "efeplan/approximation.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>

#include "efeplan/linalg.hpp"

namespace efeplan {

const char* approximation_name(Approximation a) {
  switch (a) {
    case Approximation::kET1: return "ET1";
    case Approximation::kET2: return "ET2";
    case Approximation::kUT: return "UT";
  }
  return "unknown";
}

Status UtParams::validate(int dx) const {
  if (!std::isfinite(alpha) || !std::isfinite(beta) || !std::isfinite(kappa)) {
    return Status::Error(Code::kInvalidArgument, "UT parameters must be finite");
  }
  if (!(alpha > 0.0)) return Status::Error(Code::kInvalidArgument, "UT alpha must be positive");
  if (!(c(dx) > 0.0)) {
    return Status::Error(Code::kInvalidArgument,
                         "UT needs alpha^2 (D_x + kappa) > 0 (kappa > -D_x)");
  }
  return Status::Ok();
}

Status matrix_sqrt(const StateMat& S, UtParams::Sqrt kind, StateMat& L) {
  if (kind == UtParams::Sqrt::kCholesky) {
    Eigen::LLT<StateMat> llt(S.rows());
    if (!checked_llt(S, llt)) {
      return Status::Error(Code::kNotPositiveDefinite,
                           "state covariance is not positive definite");
    }
    L = llt.matrixL();
    return Status::Ok();
  }
  if (!S.allFinite()) return Status::Error(Code::kNonFinite, "state covariance is not finite");
  Eigen::SelfAdjointEigenSolver<StateMat> es(S);
  if (es.info() != Eigen::Success || !(es.eigenvalues().minCoeff() > 0.0)) {
    return Status::Error(Code::kNotPositiveDefinite, "state covariance is not positive definite");
  }
  L = es.eigenvectors() * es.eigenvalues().cwiseSqrt().asDiagonal() *
      es.eigenvectors().transpose();
  return Status::Ok();
}

Status make_covariance_context(const StateMat& S, Approximation approx, const UtParams& ut,
                               CovarianceContext& ctx) {
  ctx.dx = static_cast<int>(S.rows());
  if (ctx.dx < 2 || S.cols() != S.rows()) {
    return Status::Error(Code::kInvalidArgument, "state covariance must be square, D_x >= 2");
  }
  if (!S.allFinite()) return Status::Error(Code::kNonFinite, "state covariance is not finite");
  ctx.Spp = S.topLeftCorner<2, 2>();
  if (approx == Approximation::kUT) {
    Status st = ut.validate(ctx.dx);
    if (!st.ok()) return st;
    st = matrix_sqrt(S, ut.sqrt, ctx.L);
    if (!st.ok()) return st;
    ctx.c = ut.c(ctx.dx);
    ctx.offsets = std::sqrt(ctx.c) * ctx.L.topRows<2>();
  }
  return Status::Ok();
}

namespace {

void wrap_angles(const Sensor& sensor, ObsVec& v) {
  if (!sensor.has_angles()) return;
  for (int i = 0; i < sensor.dim(); ++i) {
    if (sensor.is_angle(i)) v(i) = wrap_angle(v(i));
  }
}

// dJ/dp_k: row i is H_i(:, k)^T.
void jacobian_derivative(const Sensor::Derivatives& d, int dy, int k, ObsPosMat& dJ) {
  dJ.resize(dy, 2);
  for (int i = 0; i < dy; ++i) dJ.row(i) = d.H[static_cast<size_t>(i)].col(k).transpose();
}

void taylor_moments(const Sensor& sensor, const ObsMat& R, bool second, const Mat2& Spp,
                    const Sensor::Derivatives& d, bool gradient, ObsMoments& out) {
  const int dy = sensor.dim();
  const ObsPosMat JS = d.J * Spp;  // D_y x 2
  out.mu = d.y;
  out.C = R;
  if (second) {
    // Eq. (taylor2): mu_i = g_i + (1/2) tr(H_i S), C_ij = R_ij + (1/2) tr(H_i S H_j S)
    std::array<Mat2, kMaxObs> M;
    for (int i = 0; i < dy; ++i) {
      M[static_cast<size_t>(i)] = d.H[static_cast<size_t>(i)] * Spp;
      out.mu(i) += 0.5 * M[static_cast<size_t>(i)].trace();
    }
    for (int i = 0; i < dy; ++i) {
      for (int j = 0; j <= i; ++j) {
        const double v = 0.5 * (M[static_cast<size_t>(i)].cwiseProduct(M[static_cast<size_t>(j)].transpose())).sum();
        out.C(i, j) += v;
        if (j != i) out.C(j, i) += v;
      }
    }
    if (gradient) {
      for (int k = 0; k < 2; ++k) {
        std::array<Mat2, kMaxObs> N;
        out.dmu[static_cast<size_t>(k)] = d.J.col(k);
        for (int i = 0; i < dy; ++i) {
          N[static_cast<size_t>(i)] = d.T[static_cast<size_t>(i)][static_cast<size_t>(k)] * Spp;
          out.dmu[static_cast<size_t>(k)](i) += 0.5 * N[static_cast<size_t>(i)].trace();
        }
        ObsMat& dC = out.dC[static_cast<size_t>(k)];
        dC.resize(dy, dy);
        for (int i = 0; i < dy; ++i) {
          for (int j = 0; j <= i; ++j) {
            const auto si = static_cast<size_t>(i), sj = static_cast<size_t>(j);
            const double v = 0.5 * ((N[si].cwiseProduct(M[sj].transpose())).sum() +
                                    (N[sj].cwiseProduct(M[si].transpose())).sum());
            dC(i, j) = v;
            dC(j, i) = v;
          }
        }
      }
    }
  } else if (gradient) {
    for (int k = 0; k < 2; ++k) {
      out.dmu[static_cast<size_t>(k)] = d.J.col(k);
      out.dC[static_cast<size_t>(k)] = ObsMat::Zero(dy, dy);
    }
  }
  out.Sigma = JS * d.J.transpose() + out.C;
  if (gradient) {
    ObsPosMat dJ;
    for (int k = 0; k < 2; ++k) {
      jacobian_derivative(d, dy, k, dJ);
      const ObsMat t = dJ * JS.transpose();
      out.dSigma[static_cast<size_t>(k)] = t + t.transpose() + out.dC[static_cast<size_t>(k)];
    }
  }
  wrap_angles(sensor, out.mu);
}

}  // namespace

Status observation_moments(const Sensor& sensor, const ObsMat& R, Approximation approx,
                           const UtParams& ut, const Vec2& p, const CovarianceContext& ctx,
                           bool gradient, ObsMoments& out) {
  const int dy = sensor.dim();
  Sensor::Derivatives d;
  if (approx != Approximation::kUT) {
    const bool second = approx == Approximation::kET2;
    const int order = (second ? 2 : 1) + (gradient ? 1 : 0);
    Status st = sensor.evaluate(p, order, d);
    if (!st.ok()) return st;
    taylor_moments(sensor, R, second, ctx.Spp, d, gradient, out);
  } else {
    // Unscented transform, written in deviations from the central sigma point
    // so that no weight of size 1/alpha^2 multiplies an O(1) number:
    // delta_k+- = g(m +- sqrt(c) L_k) - g(m) (angles wrapped), a_k and d_k
    // their half sum and difference, s = mu - g(m) = (1/c) sum_k a_k,
    // Sigma = R + (1/2c) sum_k (d+ d+^T + d- d-^T) + (beta - alpha^2) s s^T,
    // C = R + (beta - alpha^2) s s^T + (1/c) sum_k a_k a_k^T.
    const int order = gradient ? 1 : 0;
    Status st = sensor.evaluate(p, order, d);
    if (!st.ok()) return st;
    const double c = ctx.c;
    const double wb = ut.beta - ut.alpha * ut.alpha;
    const ObsVec y0 = d.y;
    const ObsPosMat J0 = gradient ? ObsPosMat(d.J) : ObsPosMat();
    ObsVec s = ObsVec::Zero(dy);
    ObsMat Ssum = ObsMat::Zero(dy, dy), Asum = ObsMat::Zero(dy, dy);
    ObsPosMat ds = ObsPosMat::Zero(dy, 2);
    std::array<ObsMat, 2> dSsum, dAsum;
    if (gradient) {
      for (int j = 0; j < 2; ++j) {
        dSsum[static_cast<size_t>(j)] = ObsMat::Zero(dy, dy);
        dAsum[static_cast<size_t>(j)] = ObsMat::Zero(dy, dy);
      }
    }
    out.ut_diff.resize(dy, ctx.dx);
    Sensor::Derivatives dp, dm;
    for (int k = 0; k < ctx.dx; ++k) {
      const Vec2 off = ctx.offsets.col(k);
      if (off.isZero(0.0)) {
        out.ut_diff.col(k).setZero();
        continue;
      }
      st = sensor.evaluate(p + off, order, dp);
      if (!st.ok()) return st;
      st = sensor.evaluate(p - off, order, dm);
      if (!st.ok()) return st;
      ObsVec dplus = dp.y - y0, dminus = dm.y - y0;
      wrap_angles(sensor, dplus);
      wrap_angles(sensor, dminus);
      const ObsVec a = 0.5 * (dplus + dminus);
      out.ut_diff.col(k) = dplus - dminus;
      s += a;
      Ssum += dplus * dplus.transpose() + dminus * dminus.transpose();
      Asum += a * a.transpose();
      if (gradient) {
        const ObsPosMat Dp = dp.J - J0, Dm = dm.J - J0;
        const ObsPosMat Da = 0.5 * (Dp + Dm);
        ds += Da;
        for (int j = 0; j < 2; ++j) {
          const ObsMat tS = Dp.col(j) * dplus.transpose() + Dm.col(j) * dminus.transpose();
          dSsum[static_cast<size_t>(j)] += tS + tS.transpose();
          const ObsMat tA = Da.col(j) * a.transpose();
          dAsum[static_cast<size_t>(j)] += tA + tA.transpose();
        }
      }
    }
    s /= c;
    const ObsMat ss = s * s.transpose();
    out.mu = y0 + s;
    wrap_angles(sensor, out.mu);
    out.Sigma = R + Ssum / (2.0 * c) + wb * ss;
    out.C = R + wb * ss + Asum / c;
    if (gradient) {
      ds /= c;
      for (int j = 0; j < 2; ++j) {
        const auto sj = static_cast<size_t>(j);
        out.dmu[sj] = J0.col(j) + ds.col(j);
        const ObsMat tss = ds.col(j) * s.transpose();
        const ObsMat dss = wb * (tss + tss.transpose());
        out.dSigma[sj] = dSsum[sj] / (2.0 * c) + dss;
        out.dC[sj] = dss + dAsum[sj] / c;
      }
    }
  }
  if (!out.mu.allFinite() || !out.Sigma.allFinite() || !out.C.allFinite()) {
    return Status::Error(Code::kNonFinite, "observation moments are not finite");
  }
  return Status::Ok();
}

Status approximate(const Sensor& sensor, const ObsMat& R, const StateVec& m, const StateMat& S,
                   Approximation approx, const UtParams& ut, JointGaussian& out) {
  if (m.size() != S.rows() || m.size() < 2) {
    return Status::Error(Code::kInvalidArgument, "mean and covariance sizes differ");
  }
  if (R.rows() != sensor.dim() || R.cols() != sensor.dim()) {
    return Status::Error(Code::kInvalidArgument, "R does not match the sensor's dimension");
  }
  CovarianceContext ctx;
  Status st = make_covariance_context(S, approx, ut, ctx);
  if (!st.ok()) return st;
  ObsMoments mom;
  const Vec2 p = m.head<2>();
  st = observation_moments(sensor, R, approx, ut, p, ctx, false, mom);
  if (!st.ok()) return st;
  out.mu = mom.mu;
  out.Sigma = mom.Sigma;
  out.C = mom.C;
  if (approx == Approximation::kUT) {
    // Gamma = sum_i w_i (chi_i - m)(g(chi_i) - mu)^T = (1 / (2 sqrt(c))) sum_k L_k d_k^T
    out.Gamma = ctx.L * mom.ut_diff.transpose() / (2.0 * std::sqrt(ctx.c));
  } else {
    Sensor::Derivatives d;
    st = sensor.evaluate(p, 1, d);
    if (!st.ok()) return st;
    out.Gamma = S.leftCols<2>() * d.J.transpose();  // Eq. (taylor1): Gamma = S G_x^T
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
