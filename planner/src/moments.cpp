#include "efeplan/moments.hpp"

#include <Eigen/Cholesky>
#include <cmath>

#include "efeplan/linalg.hpp"
#include "efeplan/rng.hpp"

namespace efeplan {

namespace {

constexpr int kBatches = 100;

// Running sums of one batch (or of all samples): deviations of x from m and
// of y from g(m) (angles wrapped), so that no large mean cancels.
struct Sums {
  long long n = 0;
  StateVec sx;
  StateMat sxx;
  ObsVec sy;
  ObsMat syy;
  CrossMat sxy;
  void reset(int dx, int dy) {
    n = 0;
    sx = StateVec::Zero(dx);
    sxx = StateMat::Zero(dx, dx);
    sy = ObsVec::Zero(dy);
    syy = ObsMat::Zero(dy, dy);
    sxy = CrossMat::Zero(dx, dy);
  }
  void add(const Sums& o) {
    n += o.n;
    sx += o.sx;
    sxx += o.sxx;
    sy += o.sy;
    syy += o.syy;
    sxy += o.sxy;
  }
  [[nodiscard]] ObsVec mean() const { return sy / static_cast<double>(n); }
  [[nodiscard]] ObsMat cov() const {
    const double k = static_cast<double>(n);
    return (syy - sy * sy.transpose() / k) / (k - 1.0);
  }
  [[nodiscard]] StateMat xcov() const {
    const double k = static_cast<double>(n);
    return (sxx - sx * sx.transpose() / k) / (k - 1.0);
  }
  [[nodiscard]] CrossMat cross() const {
    const double k = static_cast<double>(n);
    return (sxy - sx * sy.transpose() / k) / (k - 1.0);
  }
};

template <typename Draw>
Status estimate(const Sensor& sensor, const ObsMat& R, const Gaussian& belief, long long n,
                Draw&& draw, ReferenceMoments& out) {
  const int dx = static_cast<int>(belief.mean.size());
  const int dy = sensor.dim();
  if (n < kBatches) {
    return Status::Error(Code::kInvalidArgument,
                         "the reference needs at least " + std::to_string(kBatches) + " samples",
                         "samples");
  }
  if (belief.cov.rows() != dx || sensor.max_read_index() >= dx || R.rows() != dy) {
    return Status::Error(Code::kInvalidArgument, "belief, sensor and R do not fit together");
  }
  Eigen::LLT<StateMat> ls(dx);
  Eigen::LLT<ObsMat> lr(dy);
  if (!checked_llt(belief.cov, ls)) {
    return Status::Error(Code::kNotPositiveDefinite, "belief covariance is not positive definite");
  }
  if (!checked_llt(R, lr)) {
    return Status::Error(Code::kNotPositiveDefinite, "R is not positive definite");
  }
  const StateMat Ls = ls.matrixL();
  const ObsMat Lr = lr.matrixL();
  ReadVec z0;
  sensor.gather(belief.mean, z0);
  SensorDerivatives d;
  Status st = sensor.evaluate(z0, 0, d);
  if (!st.ok()) return st;
  const ObsVec y0 = d.y;

  Sums all, batch;
  all.reset(dx, dy);
  batch.reset(dx, dy);
  // Batch estimates for the standard errors.
  ObsVec m1 = ObsVec::Zero(dy), m2 = ObsVec::Zero(dy);
  ObsMat c1 = ObsMat::Zero(dy, dy), c2 = ObsMat::Zero(dy, dy);
  CrossMat x1 = CrossMat::Zero(dx, dy), x2 = CrossMat::Zero(dx, dy);
  int batches = 0;
  StateVec zx(dx);
  ObsVec zy(dy);
  ReadVec zs;
  long long skipped = 0;
  for (long long i = 0; i < n; ++i) {
    draw(i, zx, zy);
    const StateVec dxv = Ls * zx;
    const StateVec x = belief.mean + dxv;
    sensor.gather(x, zs);
    st = sensor.evaluate(zs, 0, d);
    if (st.code == Code::kSingularSensor) {
      ++skipped;
    } else if (!st.ok()) {
      return st;
    } else {
      ObsVec dev = d.y - y0;
      wrap_angle_outputs(sensor, dev);
      dev += Lr * zy;
      ++batch.n;
      batch.sx += dxv;
      batch.sxx += dxv * dxv.transpose();
      batch.sy += dev;
      batch.syy += dev * dev.transpose();
      batch.sxy += dxv * dev.transpose();
    }
    const long long end = (n * (batches + 1)) / kBatches;
    if (i + 1 == end) {
      if (batch.n > 1) {
        const ObsVec bm = batch.mean();
        const ObsMat bc = batch.cov();
        const CrossMat bx = batch.cross();
        m1 += bm;
        m2 += bm.cwiseAbs2();
        c1 += bc;
        c2 += bc.cwiseAbs2();
        x1 += bx;
        x2 += bx.cwiseAbs2();
        ++batches;
      } else {
        ++batches;  // an empty batch (all samples skipped) adds no estimate
      }
      all.add(batch);
      batch.reset(dx, dy);
    }
  }
  if (all.n < 2) {
    return Status::Error(Code::kSingularSensor, "every sample is at a station");
  }
  out.samples = all.n;
  out.skipped = skipped;
  out.mean = y0 + all.mean();
  wrap_angle_outputs(sensor, out.mean);
  out.cov = all.cov();
  symmetrize(out.cov);
  out.cross_cov = all.cross();
  const double B = kBatches;
  auto se = [&](const auto& s1, const auto& s2) {
    using M = std::decay_t<decltype(s1)>;
    const M mean = s1 / B;
    const M var = ((s2 / B - mean.cwiseAbs2()) * (B / (B - 1.0))).cwiseMax(0.0);
    return M((var / B).cwiseSqrt());
  };
  out.mean_se = se(m1, m2);
  out.cov_se = se(c1, c2);
  out.cross_cov_se = se(x1, x2);
  // C = Sigma - Gamma^T S^-1 Gamma of the moment-matched joint, with the
  // samples' own S: the Schur complement of one sample covariance matrix,
  // positive semi-definite by construction (with the exact S sampling
  // noise in Gamma could make it indefinite where g is nearly linear).
  StateMat Sx = all.xcov();
  symmetrize(Sx);
  Eigen::LLT<StateMat> lx(dx);
  if (!checked_llt(Sx, lx)) {
    return Status::Error(Code::kNotPositiveDefinite, "the samples' state covariance is singular");
  }
  const CrossMat X = lx.solve(out.cross_cov);
  out.conditional_cov = out.cov - out.cross_cov.transpose() * X;
  symmetrize(out.conditional_cov);
  st = ambiguity(out.conditional_cov, out.ambiguity);
  if (!st.ok()) {
    st.message += " (the reference's conditional covariance; more samples may help)";
    return st;
  }
  out.exact_conditional_entropy =
      0.5 * dy * (kLog2Pi + 1.0) + 0.5 * logdet_from_llt(lr);
  if (!out.mean.allFinite() || !out.cov.allFinite() || !out.cross_cov.allFinite()) {
    return Status::Error(Code::kNonFinite, "reference moments are not finite");
  }
  return Status::Ok();
}

}  // namespace

Status reference_moments(const Sensor& sensor, const ObsMat& R, const Gaussian& belief,
                         long long samples, uint64_t seed, ReferenceMoments& out) {
  Rng rng(seed);
  return estimate(sensor, R, belief, samples,
                  [&](long long, StateVec& zx, ObsVec& zy) {
                    for (Eigen::Index k = 0; k < zx.size(); ++k) zx(k) = rng.normal();
                    for (Eigen::Index k = 0; k < zy.size(); ++k) zy(k) = rng.normal();
                  },
                  out);
}

Status reference_moments_from(const Sensor& sensor, const ObsMat& R, const Gaussian& belief,
                              const Eigen::MatrixXd& z, ReferenceMoments& out) {
  const Eigen::Index dx = belief.mean.size(), dy = sensor.dim();
  if (z.cols() != dx + dy) {
    return Status::Error(Code::kInvalidArgument, "draws must have D_x + D_y columns");
  }
  return estimate(sensor, R, belief, z.rows(),
                  [&](long long i, StateVec& zx, ObsVec& zy) {
                    zx = z.row(static_cast<Eigen::Index>(i)).head(dx).transpose();
                    zy = z.row(static_cast<Eigen::Index>(i)).tail(dy).transpose();
                  },
                  out);
}

Status approximation_error(const Sensor& sensor, const JointGaussian& approx,
                           const ReferenceMoments& ref, ApproximationError& out) {
  Status st = gaussian_kl(ref.mean, ref.cov, approx.mu, approx.Sigma, sensor.angle_mask(), out.kl);
  if (!st.ok()) return st;
  ObsVec e = approx.mu - ref.mean;
  wrap_angle_outputs(sensor, e);
  out.mean = e.cwiseAbs().maxCoeff();
  out.cov = (approx.Sigma - ref.cov).cwiseAbs().maxCoeff();
  out.cross_cov = (approx.Gamma - ref.cross_cov).cwiseAbs().maxCoeff();
  out.conditional_cov = (approx.C - ref.conditional_cov).cwiseAbs().maxCoeff();
  double amb = 0.0;
  st = ambiguity(approx.C, amb);
  if (!st.ok()) return st;
  out.ambiguity = amb - ref.ambiguity;
  return Status::Ok();
}

}  // namespace efeplan
