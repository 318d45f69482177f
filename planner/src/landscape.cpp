#include "efeplan/landscape.hpp"

#include <limits>
#include <string>

#include "efeplan/linalg.hpp"
#include "efeplan/moments.hpp"
#include "efeplan/rng.hpp"

namespace efeplan {

Status compute_landscape(const Model& model, const Goal& goal, const StateMat& cov,
                         const StateVec& base_state, const GridAxis& x, const GridAxis& y,
                         const std::vector<Objective>& objectives, Landscape& out) {
  out = Landscape{};
  Status st = model.validate();
  if (!st.ok()) return st;
  const int dx = model.state_dim();
  if (cov.rows() != dx || cov.cols() != dx || !is_spd(cov)) {
    return Status::Error(Code::kNotPositiveDefinite,
                         "cov must be a symmetric positive definite " + std::to_string(dx) + "x" +
                             std::to_string(dx) + " matrix");
  }
  if (base_state.size() != dx || !base_state.allFinite()) {
    return Status::Error(Code::kInvalidArgument,
                         "base_state must be finite, of length " + std::to_string(dx));
  }
  for (const GridAxis* a : {&x, &y}) {
    if (a->n < 1 || !std::isfinite(a->min) || !std::isfinite(a->max) || a->min > a->max) {
      return Status::Error(Code::kInvalidArgument, "grid axes need n >= 1 and finite min <= max");
    }
  }
  if (objectives.empty()) return Status::Error(Code::kInvalidArgument, "no objectives");
  out.x.resize(static_cast<size_t>(x.n));
  out.y.resize(static_cast<size_t>(y.n));
  for (int i = 0; i < x.n; ++i) out.x[static_cast<size_t>(i)] = x.at(i);
  for (int j = 0; j < y.n; ++j) out.y[static_cast<size_t>(j)] = y.at(j);
  out.layers.resize(objectives.size());
  // The plane of the map: the first two position components the sensor reads.
  const std::vector<int>& pos = model.sensor.position_indices();
  const int px = pos.at(0), py = pos.size() > 1 ? pos[1] : pos[0];
  ObsMoments mom;
  for (size_t o = 0; o < objectives.size(); ++o) {
    StepCost cost(model, goal, objectives[o]);
    if (!cost.status().ok()) return cost.status();
    CovarianceContext ctx;
    st = cost.context(cov, ctx);
    if (!st.ok()) return st;
    LandscapeLayer& L = out.layers[o];
    L.values.setZero(x.n, y.n);
    L.risk.setZero(x.n, y.n);
    L.ambiguity.setZero(x.n, y.n);
    L.defined.setConstant(x.n, y.n, false);
    double best = std::numeric_limits<double>::infinity();
    StateVec m = base_state;
    for (int i = 0; i < x.n; ++i) {
      for (int j = 0; j < y.n; ++j) {
        m(px) = out.x[static_cast<size_t>(i)];
        m(py) = out.y[static_cast<size_t>(j)];
        double risk = 0, amb = 0;
        st = cost.terms(m, ctx, risk, amb, nullptr, mom);
        if (st.code == Code::kSingularSensor) {
          ++L.undefined_points;
          continue;
        }
        if (!st.ok()) return st;
        L.risk(i, j) = risk;
        L.ambiguity(i, j) = amb;
        const double v = risk + amb;
        L.values(i, j) = v;
        L.defined(i, j) = true;
        if (v < best) {
          best = v;
          L.min_x = m(px);
          L.min_y = m(py);
          L.min_value = v;
        }
      }
    }
    if (L.undefined_points == x.n * y.n) {
      return Status::Error(Code::kSingularSensor, "every grid point is at a station");
    }
  }
  return Status::Ok();
}

Status compute_error_landscape(const Model& model, const StateMat& cov, const StateVec& base_state,
                               const GridAxis& x, const GridAxis& y,
                               const std::vector<Objective>& objectives, long long samples,
                               uint64_t seed, Landscape& out) {
  out = Landscape{};
  Status st = model.validate();
  if (!st.ok()) return st;
  const int dx = model.state_dim(), dy = model.obs_dim();
  if (cov.rows() != dx || cov.cols() != dx || !is_spd(cov)) {
    return Status::Error(Code::kNotPositiveDefinite, "cov must be symmetric positive definite");
  }
  if (base_state.size() != dx || !base_state.allFinite()) {
    return Status::Error(Code::kInvalidArgument, "base_state must be finite, of length D_x");
  }
  if (objectives.empty()) return Status::Error(Code::kInvalidArgument, "no objectives");
  if (samples < 100) {
    return Status::Error(Code::kInvalidArgument, "the reference needs at least 100 samples");
  }
  Rng rng(seed);
  Eigen::MatrixXd z(samples, dx + dy);
  for (Eigen::Index i = 0; i < z.rows(); ++i) {
    for (Eigen::Index k = 0; k < z.cols(); ++k) z(i, k) = rng.normal();
  }
  out.x.resize(static_cast<size_t>(x.n));
  out.y.resize(static_cast<size_t>(y.n));
  for (int i = 0; i < x.n; ++i) out.x[static_cast<size_t>(i)] = x.at(i);
  for (int j = 0; j < y.n; ++j) out.y[static_cast<size_t>(j)] = y.at(j);
  const std::vector<int>& pos = model.sensor.position_indices();
  const int px = pos.at(0), py = pos.size() > 1 ? pos[1] : pos[0];
  out.layers.resize(objectives.size());
  for (LandscapeLayer& L : out.layers) {
    L.values.setZero(x.n, y.n);
    L.risk.setZero(x.n, y.n);
    L.ambiguity.setZero(x.n, y.n);
    L.defined.setConstant(x.n, y.n, false);
    L.min_value = std::numeric_limits<double>::infinity();
  }
  Gaussian b;
  b.mean = base_state;
  b.cov = cov;
  ReferenceMoments ref;
  JointGaussian joint;
  ApproximationError err;
  for (int i = 0; i < x.n; ++i) {
    for (int j = 0; j < y.n; ++j) {
      b.mean(px) = out.x[static_cast<size_t>(i)];
      b.mean(py) = out.y[static_cast<size_t>(j)];
      st = reference_moments_from(model.sensor, model.R, b, z, ref);
      if (st.code == Code::kSingularSensor || st.code == Code::kNotPositiveDefinite) {
        for (LandscapeLayer& L : out.layers) ++L.undefined_points;
        continue;
      }
      if (!st.ok()) return st;
      for (size_t o = 0; o < objectives.size(); ++o) {
        LandscapeLayer& L = out.layers[o];
        st = approximate(model.sensor, model.R, b.mean, b.cov, objectives[o].approximation,
                         objectives[o].ut, joint);
        if (st.ok()) st = approximation_error(model.sensor, joint, ref, err);
        if (st.code == Code::kSingularSensor || st.code == Code::kNotPositiveDefinite) {
          ++L.undefined_points;
          continue;
        }
        if (!st.ok()) return st;
        L.values(i, j) = err.kl;
        L.ambiguity(i, j) = err.ambiguity;
        L.defined(i, j) = true;
        if (err.kl < L.min_value) {
          L.min_value = err.kl;
          L.min_x = b.mean(px);
          L.min_y = b.mean(py);
        }
      }
    }
  }
  for (LandscapeLayer& L : out.layers) {
    if (L.undefined_points == x.n * y.n) {
      return Status::Error(Code::kSingularSensor, "no grid point has a defined reference");
    }
  }
  return Status::Ok();
}

}  // namespace efeplan
