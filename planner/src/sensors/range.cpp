// Range to one station: y = |p - s|.
#include "common/planar_stations.hpp"

namespace efeplan {

// The registry's entry for this file (see planner/CMakeLists.txt).
const SensorType& sensor_type_range();

const SensorType& sensor_type_range() {
  static const SensorType type{
      "range",
      "range from the planar position to one station",
      "range",
      {sensors::planar_position()},
      {sensors::station_spec()},
      true,
      [](const ParamMap& p, std::shared_ptr<const SensorModel>& out) {
        out = std::make_shared<sensors::PlanarStations>(sensors::station_points(p, "station"),
                                                        true, false);
        return Status::Ok();
      }};
  return type;
}

}  // namespace efeplan
