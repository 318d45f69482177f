// Range, azimuth and elevation to a station in 3-D, d = p - s:
// y = [|d|, atan2(d2, d1), atan2(d3, sqrt(d1^2 + d2^2))]; azimuth and
// elevation are angles. Written once as a function template; derivatives to
// third order from forward-mode jets (jet.hpp).
#include "common/planar_stations.hpp"
#include "efeplan/jet.hpp"

namespace efeplan {

namespace {

using Vec3 = Eigen::Vector3d;

class RangeBearingElevation final : public SensorModel {
 public:
  explicit RangeBearingElevation(Vec3 s) : s_(std::move(s)) {}
  [[nodiscard]] int dim() const override { return 3; }
  [[nodiscard]] unsigned angle_mask() const override { return 0b110U; }

  template <typename T>
  void g(const T* z, T* y) const {
    using std::sqrt;
    using std::atan2;
    const T d1 = z[0] - s_(0), d2 = z[1] - s_(1), d3 = z[2] - s_(2);
    const T h2 = d1 * d1 + d2 * d2;
    y[0] = sqrt(h2 + d3 * d3);
    y[1] = atan2(d2, d1);
    y[2] = atan2(d3, sqrt(h2));
  }

  Status evaluate(const ReadVec& z, int order, double min_range,
                  SensorDerivatives& out) const override {
    out.y.resize(3);
    if (!z.allFinite()) return Status::Error(Code::kNonFinite, "position is not finite");
    const Vec3 d = Vec3(z(0), z(1), z(2)) - s_;
    if (!(d.head<2>().norm() >= min_range)) {
      return Status::Error(Code::kSingularSensor,
                           "position is within min_range of the vertical through the station: "
                           "azimuth and elevation are not differentiable there");
    }
    jet_evaluate<3>([this](const auto* zz, auto* yy) { g(zz, yy); }, z, 3, order, out);
    if (!out.y.allFinite() || (order >= 1 && !out.J.allFinite())) {
      return Status::Error(Code::kNonFinite, "sensor value is not finite at this position");
    }
    return Status::Ok();
  }
  [[nodiscard]] int num_stations() const override { return 1; }
  [[nodiscard]] PointVec station(int /*i*/) const override { return s_; }
  Status position_from_observation(const ObsVec& y, PointVec& p) const override {
    const double ce = std::cos(y(2));
    p = s_ + y(0) * Vec3(ce * std::cos(y(1)), ce * std::sin(y(1)), std::sin(y(2)));
    return Status::Ok();
  }

 private:
  Vec3 s_;
};

}  // namespace

// The registry's entry for this file (see planner/CMakeLists.txt).
const SensorType& sensor_type_range_bearing_elevation();

const SensorType& sensor_type_range_bearing_elevation() {
  ParamSpec station;
  station.name = "station";
  station.kind = ParamSpec::Kind::kPoint;
  station.dim = 3;
  station.required = true;
  station.description = "the station's position [s1, s2, s3]";
  station.example = {0.0, 0.0, 0.0};
  static const SensorType type{
      "range_bearing_elevation",
      "range, azimuth and elevation from a 3-D position to one station",
      "range, azimuth (angle), elevation (angle)",
      {{"position", "position_indices", 3, "the state indices of the 3-D position (x1, x2, x3)"}},
      {station},
      true,
      [](const ParamMap& p, std::shared_ptr<const SensorModel>& out) {
        const ParamValue* s = find_param(p, "station");
        out = std::make_shared<RangeBearingElevation>(
            Vec3(s->values.at(0), s->values.at(1), s->values.at(2)));
        return Status::Ok();
      }};
  return type;
}

}  // namespace efeplan
