// UT: the unscented transform, Eqs. (ut_spoints)-(ut-sigma-gamma), with
// 2 D_x + 1 sigma points m +- sqrt(c) L_k, c = alpha^2 (D_x + kappa).
//
// Written in deviations from the central sigma point so that no weight of
// size 1/alpha^2 multiplies an O(1) number: delta_k+- = g(m +- sqrt(c) L_k) -
// g(m) (angles wrapped), a_k and d_k their half sum and difference,
// s = mu - g(m) = (1/c) sum_k a_k,
//   Sigma = R + (1/2c) sum_k (d+ d+^T + d- d-^T) + (beta - alpha^2) s s^T,
//   C     = R + (beta - alpha^2) s s^T + (1/c) sum_k a_k a_k^T,
//   Gamma = (1 / (2 sqrt(c))) sum_k L_k d_k^T.
// The closed form of C is derived in docs/unscented-ambiguity.md: the UT's
// ambiguity depends on the state unless beta = alpha^2 and alpha -> 0.
#include <cmath>
#include <limits>

#include "common/sqrt_param.hpp"
#include "efeplan/approximation.hpp"

namespace efeplan {

namespace {

class Unscented final : public ApproximationRule {
 public:
  Status validate(const UtParams& p, const Sensor& /*sensor*/, int dx) const override {
    return p.validate(dx);
  }
  Status prepare(const Sensor& sensor, const StateMat& S, const UtParams& p,
                 CovarianceContext& ctx) const override {
    Status st = matrix_sqrt(S, p.sqrt, ctx.L);
    if (!st.ok()) return st;
    ctx.c = p.c(ctx.dx);
    const int ns = sensor.num_reads();
    ctx.offsets.resize(ns, ctx.dx);
    for (int r = 0; r < ns; ++r) {
      ctx.offsets.row(r) = std::sqrt(ctx.c) * ctx.L.row(sensor.read_index(r));
    }
    return Status::Ok();
  }

  Status moments(const Sensor& sensor, const ObsMat& R, const UtParams& p, const ReadVec& z,
                 const CovarianceContext& ctx, bool gradient, ObsMoments& out) const override {
    return core(sensor, R, p, z, ctx, gradient, out, nullptr);
  }

  Status joint(const Sensor& sensor, const ObsMat& R, const UtParams& p, const StateVec& m,
               const StateMat& /*S*/, const CovarianceContext& ctx,
               JointGaussian& out) const override {
    ReadVec z;
    sensor.gather(m, z);
    ObsMoments mom;
    ObsStateMat diffs;
    Status st = core(sensor, R, p, z, ctx, false, mom, &diffs);
    if (!st.ok()) return st;
    out.mu = mom.mu;
    out.Sigma = mom.Sigma;
    out.C = mom.C;
    // Gamma = sum_i w_i (chi_i - m)(g(chi_i) - mu)^T = (1 / (2 sqrt(c))) sum_k L_k d_k^T
    out.Gamma = ctx.L * diffs.transpose() / (2.0 * std::sqrt(ctx.c));
    return Status::Ok();
  }

 private:
  static Status core(const Sensor& sensor, const ObsMat& R, const UtParams& ut, const ReadVec& z,
                     const CovarianceContext& ctx, bool gradient, ObsMoments& out,
                     ObsStateMat* diffs) {
    const int dy = sensor.dim();
    const int ns = sensor.num_reads();
    const int order = gradient ? 1 : 0;
    SensorDerivatives d;
    Status st = sensor.evaluate(z, order, d);
    if (!st.ok()) return st;
    const double c = ctx.c;
    const double wb = ut.beta - ut.alpha * ut.alpha;
    const ObsVec y0 = d.y;
    const ObsReadMat J0 = gradient ? ObsReadMat(d.J) : ObsReadMat();
    ObsVec s = ObsVec::Zero(dy);
    ObsMat Ssum = ObsMat::Zero(dy, dy), Asum = ObsMat::Zero(dy, dy);
    ObsReadMat ds = ObsReadMat::Zero(dy, ns);
    std::array<ObsMat, kMaxRead> dSsum, dAsum;
    if (gradient) {
      for (int j = 0; j < ns; ++j) {
        dSsum[static_cast<size_t>(j)] = ObsMat::Zero(dy, dy);
        dAsum[static_cast<size_t>(j)] = ObsMat::Zero(dy, dy);
      }
    }
    if (diffs != nullptr) diffs->resize(dy, ctx.dx);
    SensorDerivatives dp, dm;
    for (int k = 0; k < ctx.dx; ++k) {
      const ReadVec off = ctx.offsets.col(k);
      if (off.isZero(0.0)) {
        if (diffs != nullptr) diffs->col(k).setZero();
        continue;
      }
      st = sensor.evaluate(z + off, order, dp);
      if (!st.ok()) return st;
      st = sensor.evaluate(z - off, order, dm);
      if (!st.ok()) return st;
      ObsVec dplus = dp.y - y0, dminus = dm.y - y0;
      wrap_angle_outputs(sensor, dplus);
      wrap_angle_outputs(sensor, dminus);
      const ObsVec a = 0.5 * (dplus + dminus);
      if (diffs != nullptr) diffs->col(k) = dplus - dminus;
      s += a;
      Ssum += dplus * dplus.transpose() + dminus * dminus.transpose();
      Asum += a * a.transpose();
      if (gradient) {
        const ObsReadMat Dp = dp.J - J0, Dm = dm.J - J0;
        const ObsReadMat Da = 0.5 * (Dp + Dm);
        ds += Da;
        for (int j = 0; j < ns; ++j) {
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
    wrap_angle_outputs(sensor, out.mu);
    out.Sigma = R + Ssum / (2.0 * c) + wb * ss;
    out.C = R + wb * ss + Asum / c;
    if (gradient) {
      ds /= c;
      for (int j = 0; j < ns; ++j) {
        const auto sj = static_cast<size_t>(j);
        out.dmu[sj] = J0.col(j) + ds.col(j);
        const ObsMat tss = ds.col(j) * s.transpose();
        const ObsMat dss = wb * (tss + tss.transpose());
        out.dSigma[sj] = dSsum[sj] / (2.0 * c) + dss;
        out.dC[sj] = dss + dAsum[sj] / c;
      }
    }
    return Status::Ok();
  }
};

ParamSpec number(const char* name, double def, const char* what, double min, bool exclusive) {
  ParamSpec p;
  p.name = name;
  p.kind = ParamSpec::Kind::kNumber;
  p.default_value = {def};
  p.description = what;
  p.min = min;
  p.min_exclusive = exclusive;
  return p;
}

}  // namespace

// The registry's entry for this file (see planner/CMakeLists.txt).
const ApproximationType& approximation_type_ut();

const ApproximationType& approximation_type_ut() {
  static const Unscented rule;
  static const ApproximationType type{
      "UT",
      "unscented transform with 2 D_x + 1 sigma points; its ambiguity depends on the state "
      "unless beta = alpha^2 and alpha -> 0",
      "ut",
      {number("alpha", 1e-3, "spread of the sigma points, > 0", 0.0, true),
       number("beta", 2.0, "prior-knowledge weight of the central point (2 for a Gaussian)",
              -std::numeric_limits<double>::infinity(), false),
       number("kappa", 0.0, "secondary scaling; alpha^2 (D_x + kappa) must be positive",
              -std::numeric_limits<double>::infinity(), false),
       approximations::sqrt_param()},
      &rule};
  return type;
}

}  // namespace efeplan
