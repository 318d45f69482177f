#include "efeplan/landscape.hpp"

#include <limits>
#include <string>

#include "efeplan/linalg.hpp"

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
        m(0) = out.x[static_cast<size_t>(i)];
        m(1) = out.y[static_cast<size_t>(j)];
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
          L.min_x = m(0);
          L.min_y = m(1);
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

}  // namespace efeplan
