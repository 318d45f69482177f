// Range and bearing to one station, Eq. (range-bearing) of the paper:
// y = [|p - s|, atan2(p2 - s2, p1 - s1)].
#include "common/planar_stations.hpp"

namespace efeplan {

// The registry's entry for this file (see planner/CMakeLists.txt).
const SensorType& sensor_type_range_bearing();

const SensorType& sensor_type_range_bearing() {
  static const SensorType type{
      "range_bearing",
      "range and bearing from the planar position to one station (the paper's sensor)",
      "range, bearing (angle)",
      {sensors::planar_position()},
      {sensors::station_spec()},
      true,
      [](const ParamMap& p, std::shared_ptr<const SensorModel>& out) {
        out = std::make_shared<sensors::PlanarStations>(sensors::station_points(p, "station"),
                                                        true, true);
        return Status::Ok();
      }};
  return type;
}

}  // namespace efeplan
