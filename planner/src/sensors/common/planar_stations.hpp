// Support for the sensors that measure range and/or bearing from the planar
// position to one or more stations (range_bearing, range, bearing, beacons):
// the closed-form derivatives of r = |d| and theta = atan2(d2, d1), d = p - s,
// up to third order, shared by their files.
#pragma once

#include <vector>

#include "efeplan/sensor.hpp"

namespace efeplan::sensors {

class PlanarStations final : public SensorModel {
 public:
  PlanarStations(std::vector<Vec2> stations, bool range, bool bearing);
  [[nodiscard]] int dim() const override { return dim_; }
  [[nodiscard]] unsigned angle_mask() const override { return mask_; }
  Status evaluate(const ReadVec& z, int order, double min_range,
                  SensorDerivatives& out) const override;
  [[nodiscard]] int num_stations() const override { return static_cast<int>(stations_.size()); }
  [[nodiscard]] PointVec station(int i) const override {
    return stations_[static_cast<size_t>(i)];
  }
  // With range and bearing: the first station's pair fixes the position.
  Status position_from_observation(const ObsVec& y, PointVec& p) const override;

 private:
  std::vector<Vec2> stations_;
  bool range_, bearing_;
  int dim_;
  unsigned mask_;
};

// The stations of `params` ("station", or "stations" for several) as points.
std::vector<Vec2> station_points(const ParamMap& params, const char* name);

// The read group of a planar position sensor.
SensorReadGroup planar_position();
// min_range ... the parameter every station sensor shares.
ParamSpec station_spec();
ParamSpec stations_spec();

}  // namespace efeplan::sensors
