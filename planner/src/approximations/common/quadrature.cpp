#include "quadrature.hpp"

namespace efeplan::approximations {

namespace {

using ZetaObsMat = MatMax<kMaxState, kMaxObs>;

// One pass over the points: the moments, G, and with `gradient` their
// derivatives in z. The reference y_ref does not depend on the points, and
// every result is invariant to it, so it is held fixed when differentiating.
Status accumulate(const Sensor& sensor, const ObsMat& R, const ReadVec& z,
                  const CovarianceContext& ctx, bool gradient, ObsMoments& out, ZetaObsMat& G) {
  const int dy = sensor.dim();
  const int ns = sensor.num_reads();
  const size_t np = ctx.weight.size();
  if (np == 0) return Status::Error(Code::kInvalidArgument, "no quadrature points");
  const int nz = static_cast<int>(ctx.zeta.front().size());
  SensorDerivatives d;
  Status st = sensor.evaluate(z, 0, d);
  if (!st.ok()) return st;
  const ObsVec yref = d.y;
  ObsVec s = ObsVec::Zero(dy);                  // sum w dev
  ObsMat E = ObsMat::Zero(dy, dy);              // sum w dev dev^T
  ZetaObsMat Z = ZetaObsMat::Zero(nz, dy);      // sum w zeta dev^T
  StateVec zbar = StateVec::Zero(nz);           // sum w zeta (0 up to rounding)
  ObsReadMat ds = ObsReadMat::Zero(dy, ns);     // sum w J_i
  std::array<ObsMat, kMaxRead> dE;
  std::array<ZetaObsMat, kMaxRead> dZ;
  if (gradient) {
    for (int k = 0; k < ns; ++k) {
      dE[static_cast<size_t>(k)] = ObsMat::Zero(dy, dy);
      dZ[static_cast<size_t>(k)] = ZetaObsMat::Zero(nz, dy);
    }
  }
  const int order = gradient ? 1 : 0;
  for (size_t i = 0; i < np; ++i) {
    const double w = ctx.weight[i];
    st = sensor.evaluate(z + ctx.point_offset[i], order, d);
    if (!st.ok()) return st;
    ObsVec dev = d.y - yref;
    wrap_angle_outputs(sensor, dev);
    const StateVec& zeta = ctx.zeta[i];
    s += w * dev;
    E += w * dev * dev.transpose();
    Z += w * zeta * dev.transpose();
    zbar += w * zeta;
    if (gradient) {
      ds += w * d.J;
      for (int k = 0; k < ns; ++k) {
        const auto sk = static_cast<size_t>(k);
        const ObsMat t = w * d.J.col(k) * dev.transpose();
        dE[sk] += t + t.transpose();
        dZ[sk] += w * zeta * d.J.col(k).transpose();
      }
    }
  }
  out.mu = yref + s;
  wrap_angle_outputs(sensor, out.mu);
  const ObsMat Sg = E - s * s.transpose();
  G = Z - zbar * s.transpose();
  out.Sigma = R + Sg;
  out.C = R + Sg - G.transpose() * G;
  if (gradient) {
    for (int k = 0; k < ns; ++k) {
      const auto sk = static_cast<size_t>(k);
      const ObsVec dsk = ds.col(k);
      out.dmu[sk] = dsk;
      const ObsMat tss = dsk * s.transpose();
      const ObsMat dSg = dE[sk] - tss - tss.transpose();
      const ZetaObsMat dG = dZ[sk] - zbar * dsk.transpose();
      const ObsMat tg = dG.transpose() * G;
      out.dSigma[sk] = dSg;
      out.dC[sk] = dSg - tg - tg.transpose();
    }
  }
  return Status::Ok();
}

}  // namespace

Status quadrature_moments(const Sensor& sensor, const ObsMat& R, const ReadVec& z,
                          const CovarianceContext& ctx, bool gradient, ObsMoments& out) {
  ZetaObsMat G;
  return accumulate(sensor, R, z, ctx, gradient, out, G);
}

Status quadrature_joint(const Sensor& sensor, const ObsMat& R, const StateVec& m,
                        const CovarianceContext& ctx, JointGaussian& out) {
  ReadVec z;
  sensor.gather(m, z);
  ObsMoments mom;
  ZetaObsMat G;
  Status st = accumulate(sensor, R, z, ctx, false, mom, G);
  if (!st.ok()) return st;
  out.mu = mom.mu;
  out.Sigma = mom.Sigma;
  out.C = mom.C;
  out.Gamma = ctx.K * G;
  return Status::Ok();
}

}  // namespace efeplan::approximations
