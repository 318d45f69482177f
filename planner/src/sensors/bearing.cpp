// Bearing to one station: y = atan2(p2 - s2, p1 - s1), an angle.
#include "common/planar_stations.hpp"

namespace efeplan {

// The registry's entry for this file (see planner/CMakeLists.txt).
const SensorType& sensor_type_bearing();

const SensorType& sensor_type_bearing() {
  static const SensorType type{
      "bearing",
      "bearing from one station to the planar position",
      "bearing (angle)",
      {sensors::planar_position()},
      {sensors::station_spec()},
      true,
      [](const ParamMap& p, std::shared_ptr<const SensorModel>& out) {
        out = std::make_shared<sensors::PlanarStations>(sensors::station_points(p, "station"),
                                                        false, true);
        return Status::Ok();
      }};
  return type;
}

}  // namespace efeplan
