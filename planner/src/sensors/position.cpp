// The planar position itself, y = p: a linear sensor, on which every
// approximation is exact and the filter is the Kalman filter.
#include "common/planar_stations.hpp"

namespace efeplan {

namespace {

class Position final : public SensorModel {
 public:
  [[nodiscard]] int dim() const override { return 2; }
  [[nodiscard]] unsigned angle_mask() const override { return 0U; }
  Status evaluate(const ReadVec& z, int order, double /*min_range*/,
                  SensorDerivatives& out) const override {
    out.y.resize(2);
    if (order >= 1) out.J.resize(2, 2);
    if (!z.allFinite()) return Status::Error(Code::kNonFinite, "position is not finite");
    out.y = z.head(2);
    if (order >= 1) out.J.setIdentity();
    for (size_t i = 0; i < 2; ++i) {
      if (order >= 2) out.H[i].setZero(2, 2);
      if (order >= 3) {
        out.T[i][0].setZero(2, 2);
        out.T[i][1].setZero(2, 2);
      }
    }
    return Status::Ok();
  }
  Status position_from_observation(const ObsVec& y, PointVec& p) const override {
    p = y.head(2);
    return Status::Ok();
  }
};

}  // namespace

// The registry's entry for this file (see planner/CMakeLists.txt).
const SensorType& sensor_type_position();

const SensorType& sensor_type_position() {
  static const SensorType type{"position",
                               "the planar position itself (linear: every approximation is exact)",
                               "x1, x2",
                               {sensors::planar_position()},
                               {},
                               false,
                               [](const ParamMap&, std::shared_ptr<const SensorModel>& out) {
                                 out = std::make_shared<Position>();
                                 return Status::Ok();
                               }};
  return type;
}

}  // namespace efeplan
