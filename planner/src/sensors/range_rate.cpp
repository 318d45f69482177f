// Range rate (Doppler) to one station: the rate of change of the range,
// y = d^T v / |d|, d = p - s, from the planar position p and velocity v.
// Written once as a function template; its derivatives to third order come
// from forward-mode jets (jet.hpp).
#include "common/planar_stations.hpp"
#include "efeplan/jet.hpp"

namespace efeplan {

namespace {

class RangeRate final : public SensorModel {
 public:
  explicit RangeRate(Vec2 s) : s_(std::move(s)) {}
  [[nodiscard]] int dim() const override { return 1; }
  [[nodiscard]] unsigned angle_mask() const override { return 0U; }

  template <typename T>
  void g(const T* z, T* y) const {
    using std::sqrt;
    const T d1 = z[0] - s_(0), d2 = z[1] - s_(1);
    y[0] = (d1 * z[2] + d2 * z[3]) / sqrt(d1 * d1 + d2 * d2);
  }

  Status evaluate(const ReadVec& z, int order, double min_range,
                  SensorDerivatives& out) const override {
    out.y.resize(1);
    if (!z.allFinite()) return Status::Error(Code::kNonFinite, "state is not finite");
    if (!((Vec2(z(0), z(1)) - s_).norm() >= min_range)) {
      return Status::Error(Code::kSingularSensor,
                           "position is within min_range of the station: the range rate is not "
                           "differentiable there");
    }
    jet_evaluate<4>([this](const auto* zz, auto* yy) { g(zz, yy); }, z, 1, order, out);
    if (!std::isfinite(out.y(0)) || (order >= 1 && !out.J.allFinite())) {
      return Status::Error(Code::kNonFinite, "sensor value is not finite at this state");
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
const SensorType& sensor_type_range_rate();

const SensorType& sensor_type_range_rate() {
  static const SensorType type{
      "range_rate",
      "range rate (Doppler) to one station, from the planar position and velocity",
      "range rate",
      {sensors::planar_position(),
       {"velocity", "velocity_indices", 2, "the state indices of the planar velocity (v1, v2)"}},
      {sensors::station_spec()},
      true,
      [](const ParamMap& p, std::shared_ptr<const SensorModel>& out) {
        out = std::make_shared<RangeRate>(sensors::station_points(p, "station").front());
        return Status::Ok();
      }};
  return type;
}

}  // namespace efeplan
