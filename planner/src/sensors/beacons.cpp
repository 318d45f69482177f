// Range and bearing to each of several stations, stacked:
// y = [r_1, theta_1, ..., r_n, theta_n].
#include "common/planar_stations.hpp"

namespace efeplan {

// The registry's entry for this file (see planner/CMakeLists.txt).
const SensorType& sensor_type_beacons();

const SensorType& sensor_type_beacons() {
  static const SensorType type{
      "beacons",
      "range and bearing from the planar position to each of 1 to 8 stations",
      "range_1, bearing_1 (angle), ..., range_n, bearing_n (angle)",
      {sensors::planar_position()},
      {sensors::stations_spec()},
      true,
      [](const ParamMap& p, std::shared_ptr<const SensorModel>& out) {
        const std::vector<Vec2> s = sensors::station_points(p, "stations");
        if (s.empty() || s.size() > static_cast<size_t>(kMaxStations)) {
          return Status::Error(Code::kInvalidArgument,
                               "beacons need 1 to " + std::to_string(kMaxStations) + " stations",
                               "stations");
        }
        out = std::make_shared<sensors::PlanarStations>(s, true, true);
        return Status::Ok();
      }};
  return type;
}

}  // namespace efeplan
