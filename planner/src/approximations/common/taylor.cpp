#include "taylor.hpp"

namespace efeplan::approximations {

namespace {

// The moments with read-component matrices of type RM and observation
// matrices of type OM (observations x reads: ORM): fixed 2 x 2 for one
// planar range-and-bearing station (the common case, where Eigen unrolls
// everything), fixed 2 x 2 reads for any other planar sensor, and the
// fixed-maximum types for any other number of read components.
template <typename RM, typename OM, typename ORM>
void taylor_core(const Sensor& sensor, const ObsMat& R, bool second, const SensorDerivatives& d,
                 const ReadMat& Sss_in, bool gradient, ObsMoments& out) {
  using OV = Eigen::Matrix<double, OM::RowsAtCompileTime, 1, 0, OM::MaxRowsAtCompileTime, 1>;
  const int dy = sensor.dim();
  const int ns = sensor.num_reads();
  const RM Sss = Sss_in;
  const ORM J = d.J;
  const ORM JS = J * Sss;  // D_y x n_s
  OV mu = d.y;
  OM C = R;
  std::array<OM, kMaxRead> dC;
  if (second) {
    // Eq. (taylor2): mu_i = g_i + (1/2) tr(H_i S), C_ij = R_ij + (1/2) tr(H_i S H_j S)
    std::array<RM, kMaxObs> M;
    for (int i = 0; i < dy; ++i) {
      const auto si = static_cast<size_t>(i);
      M[si] = RM(d.H[si]) * Sss;
      mu(i) += 0.5 * M[si].trace();
    }
    for (int i = 0; i < dy; ++i) {
      for (int j = 0; j <= i; ++j) {
        const auto si = static_cast<size_t>(i), sj = static_cast<size_t>(j);
        const double v = 0.5 * (M[si].cwiseProduct(M[sj].transpose())).sum();
        C(i, j) += v;
        if (j != i) C(j, i) += v;
      }
    }
    if (gradient) {
      for (int k = 0; k < ns; ++k) {
        const auto sk = static_cast<size_t>(k);
        std::array<RM, kMaxObs> N;
        OV dmu = J.col(k);
        for (int i = 0; i < dy; ++i) {
          const auto si = static_cast<size_t>(i);
          N[si] = RM(d.T[si][sk]) * Sss;
          dmu(i) += 0.5 * N[si].trace();
        }
        out.dmu[sk] = dmu;
        OM& dCk = dC[sk];
        dCk.resize(dy, dy);
        for (int i = 0; i < dy; ++i) {
          for (int j = 0; j <= i; ++j) {
            const auto si = static_cast<size_t>(i), sj = static_cast<size_t>(j);
            const double v = 0.5 * ((N[si].cwiseProduct(M[sj].transpose())).sum() +
                                    (N[sj].cwiseProduct(M[si].transpose())).sum());
            dCk(i, j) = v;
            dCk(j, i) = v;
          }
        }
        out.dC[sk] = dCk;
      }
    }
  } else if (gradient) {
    for (int k = 0; k < ns; ++k) {
      const auto sk = static_cast<size_t>(k);
      out.dmu[sk] = J.col(k);
      dC[sk] = OM::Zero(dy, dy);
      out.dC[sk] = dC[sk];
    }
  }
  out.Sigma = JS * J.transpose() + C;
  out.C = C;
  if (gradient) {
    // dJ/dz_k: row i is H_i(:, k)^T.
    ORM dJ(dy, ns);
    for (int k = 0; k < ns; ++k) {
      for (int i = 0; i < dy; ++i) dJ.row(i) = d.H[static_cast<size_t>(i)].col(k).transpose();
      const OM t = dJ * JS.transpose();
      out.dSigma[static_cast<size_t>(k)] = t + t.transpose() + dC[static_cast<size_t>(k)];
    }
  }
  out.mu = mu;
  wrap_angle_outputs(sensor, out.mu);
}

}  // namespace

Status taylor_moments(const Sensor& sensor, const ObsMat& R, bool second, const ReadVec& z,
                      const ReadMat& Sss, bool gradient, ObsMoments& out) {
  SensorDerivatives d;
  const int order = (second ? 2 : 1) + (gradient ? 1 : 0);
  Status st = sensor.evaluate(z, order, d);
  if (!st.ok()) return st;
  if (sensor.num_reads() == 2 && sensor.dim() == 2) {
    taylor_core<Mat2, Mat2, Mat2>(sensor, R, second, d, Sss, gradient, out);
  } else if (sensor.num_reads() == 2) {
    taylor_core<Mat2, ObsMat, ObsReadMat>(sensor, R, second, d, Sss, gradient, out);
  } else {
    taylor_core<ReadMat, ObsMat, ObsReadMat>(sensor, R, second, d, Sss, gradient, out);
  }
  return Status::Ok();
}

Status taylor_joint(const Sensor& sensor, const ObsMat& R, bool second, const StateVec& m,
                    const StateMat& S, const CovarianceContext& ctx, JointGaussian& out) {
  ReadVec z;
  sensor.gather(m, z);
  ObsMoments mom;
  Status st = taylor_moments(sensor, R, second, z, ctx.Sss, false, mom);
  if (!st.ok()) return st;
  SensorDerivatives d;
  st = sensor.evaluate(z, 1, d);
  if (!st.ok()) return st;
  out.mu = mom.mu;
  out.Sigma = mom.Sigma;
  out.C = mom.C;
  // Eq. (taylor1): Gamma = S G_x^T = S[:, s] J^T
  out.Gamma = CrossMat::Zero(S.rows(), sensor.dim());
  for (int k = 0; k < sensor.num_reads(); ++k) {
    out.Gamma += S.col(sensor.read_index(k)) * d.J.col(k).transpose();
  }
  return Status::Ok();
}

}  // namespace efeplan::approximations
