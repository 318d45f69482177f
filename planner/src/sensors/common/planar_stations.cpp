#include "planar_stations.hpp"

#include <cmath>
#include <complex>
#include <string>

#include "efeplan/linalg.hpp"

namespace efeplan::sensors {

namespace {

// Range and bearing of d = p - s and their derivatives up to `order`, written
// into rows i (range) and j (bearing) of out; either index may be -1.
void range_bearing_rows(const Vec2& d, int order, int i, int j, SensorDerivatives& out) {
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
    ReadMat& H = out.H[static_cast<size_t>(j)];
    H.resize(2, 2);
    H(0, 0) = (-iz2).imag();
    H(0, 1) = H(1, 0) = (-I * iz2).imag();
    H(1, 1) = (iz2).imag();  // -i^2 = 1
  }
  if (order < 3) return;
  if (i >= 0) {
    // d^3 r / dp_k dp_l dp_m = (3 n_k n_l n_m - d_kl n_m - d_km n_l - d_lm n_k) / r^2
    for (int k = 0; k < 2; ++k) {
      ReadMat& T = out.T[static_cast<size_t>(i)][static_cast<size_t>(k)];
      T.resize(2, 2);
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
      ReadMat& T = out.T[static_cast<size_t>(j)][static_cast<size_t>(k)];
      T.resize(2, 2);
      for (int l = 0; l < 2; ++l) {
        for (int m = 0; m < 2; ++m) T(l, m) = (c3 * ib[k + l + m]).imag();
      }
    }
  }
}

}  // namespace

PlanarStations::PlanarStations(std::vector<Vec2> stations, bool range, bool bearing)
    : stations_(std::move(stations)), range_(range), bearing_(bearing) {
  const int per = (range ? 1 : 0) + (bearing ? 1 : 0);
  dim_ = per * static_cast<int>(stations_.size());
  mask_ = 0;
  if (bearing) {
    for (size_t s = 0; s < stations_.size(); ++s) mask_ |= 1U << (per * s + (range ? 1 : 0));
  }
}

Status PlanarStations::evaluate(const ReadVec& z, int order, double min_range,
                                SensorDerivatives& out) const {
  out.y.resize(dim_);
  if (order >= 1) out.J.resize(dim_, 2);
  if (!z.allFinite()) return Status::Error(Code::kNonFinite, "position is not finite");
  const Vec2 p(z(0), z(1));
  const int per = (range_ ? 1 : 0) + (bearing_ ? 1 : 0);
  for (size_t s = 0; s < stations_.size(); ++s) {
    const Vec2 d = p - stations_[s];
    if (!(d.norm() >= min_range)) {
      return Status::Error(Code::kSingularSensor,
                           "position is within min_range of station " + std::to_string(s) +
                               ": range and bearing derivatives are not defined there");
    }
    const int base = per * static_cast<int>(s);
    range_bearing_rows(d, order, range_ ? base : -1, bearing_ ? base + (range_ ? 1 : 0) : -1, out);
  }
  if (!out.y.allFinite() || (order >= 1 && !out.J.allFinite())) {
    return Status::Error(Code::kNonFinite, "sensor value is not finite at this position");
  }
  return Status::Ok();
}

Status PlanarStations::position_from_observation(const ObsVec& y, PointVec& p) const {
  if (!(range_ && bearing_) || stations_.empty()) return SensorModel::position_from_observation(y, p);
  p = stations_.front() + y(0) * Vec2(std::cos(y(1)), std::sin(y(1)));
  return Status::Ok();
}

std::vector<Vec2> station_points(const ParamMap& params, const char* name) {
  std::vector<Vec2> out;
  const ParamValue* v = find_param(params, name);
  if (v == nullptr) return out;
  for (int i = 0; i < v->count; ++i) out.emplace_back(v->row(i)[0], v->row(i)[1]);
  return out;
}

SensorReadGroup planar_position() {
  return {"position", "position_indices", 2, "the state indices of the planar position (x1, x2)"};
}

ParamSpec station_spec() {
  ParamSpec p;
  p.name = "station";
  p.kind = ParamSpec::Kind::kPoint;
  p.dim = 2;
  p.required = true;
  p.description = "the station's planar position [s1, s2]";
  p.example = {0.0, 0.0};
  return p;
}

ParamSpec stations_spec() {
  ParamSpec p;
  p.name = "stations";
  p.kind = ParamSpec::Kind::kPoints;
  p.dim = 2;
  p.min_count = 1;
  p.max_count = kMaxStations;
  p.required = true;
  p.description = "the stations' planar positions, 1 to 8 of [s1, s2]";
  p.example = {0.0, 0.0, 2.0, 1.0};
  return p;
}

}  // namespace efeplan::sensors
