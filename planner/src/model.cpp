#include "efeplan/model.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <complex>
#include <limits>
#include <string>

#include "efeplan/linalg.hpp"

namespace efeplan {

namespace {

std::string dims(Eigen::Index r, Eigen::Index c) {
  return std::to_string(r) + "x" + std::to_string(c);
}

// Range and bearing of d = p - s and their derivatives up to `order`, written
// into rows i (range) and j (bearing) of out; either index may be -1.
void range_bearing_rows(const Vec2& d, int order, int i, int j, Sensor::Derivatives& out) {
  const double r2 = d.squaredNorm();
  const double r = std::sqrt(r2);
  if (i >= 0) out.y(i) = r;
  // atan2 gives -pi for d = (-x, -0.0); bearings are in (-pi, pi].
  if (j >= 0) out.y(j) = wrap_angle(std::atan2(d.y(), d.x()));
  if (order < 1) return;
  const Vec2 n = d / r;
  if (i >= 0) out.J.row(i) = n.transpose();
  // Bearing: theta = Im log z, z = d1 + i d2, so
  // d^a_1 d^b_2 theta = Im((-1)^(k-1) (k-1)! i^b / z^k), k = a + b.
  const std::complex<double> z(d.x(), d.y());
  const std::complex<double> iz = 1.0 / z;
  const std::complex<double> I(0.0, 1.0);
  if (j >= 0) out.J.row(j) << iz.imag(), (I * iz).imag();
  if (order < 2) return;
  if (i >= 0) out.H[static_cast<size_t>(i)] = (Mat2::Identity() - n * n.transpose()) / r;
  const std::complex<double> iz2 = iz * iz;
  if (j >= 0) {
    Mat2& H = out.H[static_cast<size_t>(j)];
    H(0, 0) = (-iz2).imag();
    H(0, 1) = H(1, 0) = (-I * iz2).imag();
    H(1, 1) = (iz2).imag();  // -i^2 = 1
  }
  if (order < 3) return;
  if (i >= 0) {
    // d^3 r / dp_k dp_l dp_m = (3 n_k n_l n_m - d_kl n_m - d_km n_l - d_lm n_k) / r^2
    for (int k = 0; k < 2; ++k) {
      Mat2& T = out.T[static_cast<size_t>(i)][static_cast<size_t>(k)];
      for (int l = 0; l < 2; ++l) {
        for (int m = 0; m < 2; ++m) {
          T(l, m) = (3.0 * n(k) * n(l) * n(m) - (k == l ? n(m) : 0.0) - (k == m ? n(l) : 0.0) -
                     (l == m ? n(k) : 0.0)) /
                    r2;
        }
      }
    }
  }
  if (j >= 0) {
    const std::complex<double> c3 = 2.0 * iz2 * iz;  // 2 / z^3
    // number of d2 derivatives b: factor i^b
    const std::complex<double> ib[4] = {1.0, I, -1.0, -I};
    for (int k = 0; k < 2; ++k) {
      Mat2& T = out.T[static_cast<size_t>(j)][static_cast<size_t>(k)];
      for (int l = 0; l < 2; ++l) {
        for (int m = 0; m < 2; ++m) T(l, m) = (c3 * ib[k + l + m]).imag();
      }
    }
  }
}

}  // namespace

Status LinearDynamics::validate() const {
  const auto n = A.rows();
  if (n < 2 || n > kMaxState || A.cols() != n) {
    return Status::Error(Code::kInvalidArgument,
                         "A must be square with 2 to " + std::to_string(kMaxState) +
                             " rows, got " + dims(A.rows(), A.cols()));
  }
  if (B.rows() != n || B.cols() < 1 || B.cols() > kMaxControl) {
    return Status::Error(Code::kInvalidArgument, "B must be " + std::to_string(n) + "x(1.." +
                                                     std::to_string(kMaxControl) + "), got " +
                                                     dims(B.rows(), B.cols()));
  }
  if (Q.rows() != n || Q.cols() != n) {
    return Status::Error(Code::kInvalidArgument,
                         "Q must be " + dims(n, n) + ", got " + dims(Q.rows(), Q.cols()));
  }
  if (!A.allFinite() || !B.allFinite() || !Q.allFinite()) {
    return Status::Error(Code::kInvalidArgument, "A, B and Q must be finite");
  }
  if (!is_symmetric(Q)) return Status::Error(Code::kInvalidArgument, "Q must be symmetric");
  Eigen::SelfAdjointEigenSolver<StateMat> es(Q, Eigen::EigenvaluesOnly);
  const double scale = std::max(1.0, Q.cwiseAbs().maxCoeff());
  if (es.info() != Eigen::Success || es.eigenvalues().minCoeff() < -1e-12 * scale) {
    return Status::Error(Code::kNotPositiveDefinite, "Q must be positive semi-definite");
  }
  return Status::Ok();
}

LinearDynamics double_integrator_2d(double dt, double sigma1, double sigma2) {
  LinearDynamics d;
  d.A = StateMat::Identity(4, 4);
  d.A(0, 2) = dt;
  d.A(1, 3) = dt;
  d.B = InputMat::Zero(4, 2);
  d.B(2, 0) = dt;
  d.B(3, 1) = dt;
  d.Q = StateMat::Zero(4, 4);
  const double s[2] = {sigma1 * sigma1, sigma2 * sigma2};
  for (int i = 0; i < 2; ++i) {
    d.Q(i, i) = s[i] * dt * dt * dt / 3.0;
    d.Q(i, i + 2) = d.Q(i + 2, i) = s[i] * dt * dt / 2.0;
    d.Q(i + 2, i + 2) = s[i] * dt;
  }
  return d;
}

Sensor::Sensor(Kind kind, int dim, int num_stations, unsigned angle_mask)
    : kind_(kind), dim_(dim), num_stations_(num_stations), angle_mask_(angle_mask) {}

Sensor Sensor::range_bearing(const Vec2& station) {
  Sensor s(Kind::kRangeBearing, 2, 1, 0b10U);
  s.stations_[0] = station;
  return s;
}
Sensor Sensor::range(const Vec2& station) {
  Sensor s(Kind::kRange, 1, 1, 0U);
  s.stations_[0] = station;
  return s;
}
Sensor Sensor::bearing(const Vec2& station) {
  Sensor s(Kind::kBearing, 1, 1, 0b1U);
  s.stations_[0] = station;
  return s;
}
Sensor Sensor::beacons(const std::vector<Vec2>& stations) {
  const int n = static_cast<int>(std::min<size_t>(stations.size(), kMaxStations + 1));
  unsigned mask = 0;
  for (int i = 0; i < std::min(n, kMaxStations); ++i) mask |= 1U << (2 * i + 1);
  Sensor s(Kind::kBeacons, 2 * std::min(n, kMaxStations), n, mask);
  for (int i = 0; i < std::min(n, kMaxStations); ++i) s.stations_[static_cast<size_t>(i)] = stations[static_cast<size_t>(i)];
  return s;
}
Sensor Sensor::position() { return {Kind::kPosition, 2, 0, 0U}; }

const char* Sensor::kind_name() const {
  switch (kind_) {
    case Kind::kRangeBearing: return "range_bearing";
    case Kind::kRange: return "range";
    case Kind::kBearing: return "bearing";
    case Kind::kBeacons: return "beacons";
    case Kind::kPosition: return "position";
  }
  return "unknown";
}

Status Sensor::validate() const {
  if (num_stations_ > kMaxStations) {
    return Status::Error(Code::kInvalidArgument,
                         "at most " + std::to_string(kMaxStations) + " stations");
  }
  if (kind_ == Kind::kBeacons && num_stations_ < 1) {
    return Status::Error(Code::kInvalidArgument, "beacons need at least one station");
  }
  for (int i = 0; i < num_stations_; ++i) {
    if (!stations_[static_cast<size_t>(i)].allFinite()) {
      return Status::Error(Code::kInvalidArgument, "station positions must be finite");
    }
  }
  if (!(min_range_ > 0.0) || !std::isfinite(min_range_)) {
    return Status::Error(Code::kInvalidArgument, "min_range must be positive and finite");
  }
  return Status::Ok();
}

double Sensor::nearest_station_distance(const Vec2& p) const {
  double best = std::numeric_limits<double>::infinity();
  for (int i = 0; i < num_stations_ && i < kMaxStations; ++i) {
    best = std::min(best, (p - stations_[static_cast<size_t>(i)]).norm());
  }
  return best;
}

Status Sensor::evaluate(const Vec2& p, int order, Derivatives& out) const {
  out.y.resize(dim_);
  if (order >= 1) out.J.resize(dim_, 2);
  if (!p.allFinite()) return Status::Error(Code::kNonFinite, "position is not finite");
  if (kind_ == Kind::kPosition) {
    out.y = p;  // finite: p was checked above
    if (order >= 1) out.J.setIdentity();
    for (int i = 0; i < 2; ++i) {
      if (order >= 2) out.H[static_cast<size_t>(i)].setZero();
      if (order >= 3) {
        out.T[static_cast<size_t>(i)][0].setZero();
        out.T[static_cast<size_t>(i)][1].setZero();
      }
    }
    return Status::Ok();
  }
  for (int s = 0; s < std::min(num_stations_, kMaxStations); ++s) {
    const Vec2 d = p - stations_[static_cast<size_t>(s)];
    if (!(d.norm() >= min_range_)) {
      return Status::Error(Code::kSingularSensor,
                           "position is within min_range of station " + std::to_string(s) +
                               ": range and bearing derivatives are not defined there");
    }
    switch (kind_) {
      case Kind::kRangeBearing: range_bearing_rows(d, order, 0, 1, out); break;
      case Kind::kRange: range_bearing_rows(d, order, 0, -1, out); break;
      case Kind::kBearing: range_bearing_rows(d, order, -1, 0, out); break;
      case Kind::kBeacons: range_bearing_rows(d, order, 2 * s, 2 * s + 1, out); break;
      case Kind::kPosition: break;
    }
  }
  if (!out.y.allFinite() || (order >= 1 && !out.J.allFinite())) {
    return Status::Error(Code::kNonFinite, "sensor value is not finite at this position");
  }
  return Status::Ok();
}

Status Sensor::value(const StateVec& x, ObsVec& y) const {
  if (x.size() < 2) return Status::Error(Code::kInvalidArgument, "state needs a position");
  Derivatives d;
  Status st = evaluate(x.head<2>(), 0, d);
  if (st.ok()) y = d.y;
  return st;
}

Status Sensor::jacobian(const StateVec& x, ObsStateMat& J) const {
  if (x.size() < 2) return Status::Error(Code::kInvalidArgument, "state needs a position");
  Derivatives d;
  Status st = evaluate(x.head<2>(), 1, d);
  if (!st.ok()) return st;
  J = ObsStateMat::Zero(dim_, x.size());
  J.leftCols<2>() = d.J;
  return st;
}

Status Sensor::hessians(const StateVec& x, std::vector<StateMat>& H) const {
  if (x.size() < 2) return Status::Error(Code::kInvalidArgument, "state needs a position");
  Derivatives d;
  Status st = evaluate(x.head<2>(), 2, d);
  if (!st.ok()) return st;
  H.assign(static_cast<size_t>(dim_), StateMat::Zero(x.size(), x.size()));
  for (int i = 0; i < dim_; ++i) H[static_cast<size_t>(i)].topLeftCorner<2, 2>() = d.H[static_cast<size_t>(i)];
  return st;
}

Status Model::validate() const {
  Status st = dynamics.validate();
  if (!st.ok()) return st;
  st = sensor.validate();
  if (!st.ok()) return st;
  const int dy = sensor.dim();
  if (R.rows() != dy || R.cols() != dy) {
    return Status::Error(Code::kInvalidArgument, "R must be " + dims(dy, dy) + " for a " +
                                                     sensor.kind_name() + " sensor, got " +
                                                     dims(R.rows(), R.cols()));
  }
  if (!R.allFinite()) return Status::Error(Code::kInvalidArgument, "R must be finite");
  if (!is_spd(R)) {
    return Status::Error(Code::kNotPositiveDefinite,
                         "R must be symmetric positive definite");
  }
  return Status::Ok();
}

}  // namespace efeplan
