// Squared range to one station, y = |p - s|^2: a polynomial of degree 2, so
// its second-order Taylor expansion is exact and ET2's moments of y are the
// exact ones (E[y] = |m - s|^2 + tr S, Cov[y] = 4 d^T S d + 2 tr(S^2) + R for
// Gaussian p, d = m - s): the exact check for the approximations.
#include "common/planar_stations.hpp"

namespace efeplan {

namespace {

class SquaredRange final : public SensorModel {
 public:
  explicit SquaredRange(Vec2 s) : s_(std::move(s)) {}
  [[nodiscard]] int dim() const override { return 1; }
  [[nodiscard]] unsigned angle_mask() const override { return 0U; }
  Status evaluate(const ReadVec& z, int order, double /*min_range*/,
                  SensorDerivatives& out) const override {
    out.y.resize(1);
    if (!z.allFinite()) return Status::Error(Code::kNonFinite, "position is not finite");
    const Vec2 d = Vec2(z(0), z(1)) - s_;
    out.y(0) = d.squaredNorm();
    if (order >= 1) {
      out.J.resize(1, 2);
      out.J.row(0) = 2.0 * d.transpose();
    }
    if (order >= 2) out.H[0] = 2.0 * Mat2::Identity();
    if (order >= 3) {
      out.T[0][0].setZero(2, 2);
      out.T[0][1].setZero(2, 2);
    }
    if (!std::isfinite(out.y(0))) {
      return Status::Error(Code::kNonFinite, "sensor value is not finite at this position");
    }
    return Status::Ok();
  }
  [[nodiscard]] int num_stations() const override { return 1; }
  [[nodiscard]] PointVec station(int /*i*/) const override { return s_; }

 private:
  Vec2 s_;
};

}  // namespace

// The registry's entry for this file (see planner/CMakeLists.txt).
const SensorType& sensor_type_squared_range();

const SensorType& sensor_type_squared_range() {
  static const SensorType type{
      "squared_range",
      "squared range |p - s|^2 to one station (a polynomial: ET2 is exact on it)",
      "squared range",
      {sensors::planar_position()},
      {sensors::station_spec()},
      false,
      [](const ParamMap& p, std::shared_ptr<const SensorModel>& out) {
        out = std::make_shared<SquaredRange>(sensors::station_points(p, "station").front());
        return Status::Ok();
      }};
  return type;
}

}  // namespace efeplan
