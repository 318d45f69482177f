// Sensors y = g(x_s) + v: a non-linear function of some state components x_s
// (the position, and for a Doppler sensor the velocity too).
//
// A sensor type is one file in planner/src/sensors/ (GTSAM's measurement
// functors, manif's small core API): it declares its wire name, its
// parameters (as data, see params.hpp), which state components it reads,
// its output dimension and which outputs are angles, and implements g with
// the derivatives the approximations and the exact EFE gradient need. The
// build collects every file in that directory into the registry
// (sensor_types()); the api, the OpenAPI document, GET /v1/capabilities, the
// run summaries and the dashboard all read the registry, so nothing else
// names a sensor.
#pragma once

#include <array>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "efeplan/params.hpp"
#include "efeplan/types.hpp"

namespace efeplan {

inline constexpr int kMaxRead = 6;  // state components one sensor reads
using ReadVec = VecMax<kMaxRead>;
using ReadMat = MatMax<kMaxRead, kMaxRead>;
using ObsReadMat = MatMax<kMaxObs, kMaxRead>;  // Jacobian in the read components
using PointVec = VecMax<3>;                    // a position or a station (2-D or 3-D)

// g and its derivatives in the read components z, up to the order asked for:
// J(i, k) = d g_i / d z_k, H[i](k, l) = d^2 g_i / d z_k d z_l,
// T[i][k](l, m) = d^3 g_i / d z_k d z_l d z_m.
struct SensorDerivatives {
  ObsVec y;
  ObsReadMat J;
  std::array<ReadMat, kMaxObs> H;
  std::array<std::array<ReadMat, kMaxRead>, kMaxObs> T;
};

// What a sensor file implements.
class SensorModel {
 public:
  virtual ~SensorModel() = default;
  [[nodiscard]] virtual int dim() const = 0;
  // Bit i set: output i is an angle in (-pi, pi].
  [[nodiscard]] virtual unsigned angle_mask() const = 0;
  // order: 0 value, 1 + J, 2 + H, 3 + T (z has the type's read dimension).
  // Fails with Code::kSingularSensor where g is not differentiable (within
  // min_range of a station), never with huge or NaN numbers.
  virtual Status evaluate(const ReadVec& z, int order, double min_range,
                          SensorDerivatives& out) const = 0;
  // Stations (for distances in run summaries and for the pictures).
  [[nodiscard]] virtual int num_stations() const { return 0; }
  [[nodiscard]] virtual PointVec station(int /*i*/) const { return PointVec(); }
  // The position whose observation is y, for sensors that fix one (a goal
  // given as an observation mean is placed there); fails otherwise.
  virtual Status position_from_observation(const ObsVec& y, PointVec& p) const;
};

// A group of state components a sensor reads: the position (of `dim`
// components) or the velocity. `param` is its wire parameter
// ("position_indices"); its default comes from the dynamics' state layout.
struct SensorReadGroup {
  std::string name;
  std::string param;
  int dim = 2;
  std::string description;
};

// The layout of a state vector, where the dynamics know it (the presets):
// the indices of the position and of the velocity components.
struct StateLayout {
  std::vector<int> position, velocity;
  [[nodiscard]] bool known() const { return !position.empty(); }
};

// A registry entry: one per file in planner/src/sensors/.
struct SensorType {
  std::string name;         // wire name, "range_bearing"
  std::string description;  // one line
  std::string outputs;      // what y holds, "range, bearing (angle)"
  std::vector<SensorReadGroup> reads;
  std::vector<ParamSpec> params;  // besides type, R, min_range and the read indices
  bool has_min_range = true;
  // A model from validated parameters; a failure names the parameter in
  // Status::field.
  Status (*create)(const ParamMap& params, std::shared_ptr<const SensorModel>& out) = nullptr;
};

// Every registered sensor type, in file-name order; find by wire name.
const std::vector<const SensorType*>& sensor_types();
const SensorType* find_sensor_type(std::string_view name);

// A sensor of a model: a type, its parameters and the state components it
// reads (a value type; copies share the immutable model).
class Sensor {
 public:
  using Derivatives = SensorDerivatives;

  // A sensor of type `type` with `params` (validated by the caller against
  // the type's specs; missing ones take their defaults) reading the
  // components `reads` gives per read group, or the defaults from `layout`
  // (and, without one, the first components: the position, then the
  // velocity). min_range 0 keeps the default.
  // `A` (may be null) guards the defaults for dynamics without a layout:
  // a default position component that A integrates into another one
  // (A(i, j) != 0, A(j, i) == 0: a velocity) is refused, with a message
  // asking for the indices.
  static Status make(std::string_view type, const ParamMap& params,
                     const std::vector<std::vector<int>>& reads, const StateLayout& layout,
                     int state_dim, const StateMat* A, Sensor& out);

  // The paper's sensors, for C++ callers and tests (reading x1, x2).
  static Sensor range_bearing(const Vec2& station);
  static Sensor range(const Vec2& station);
  static Sensor bearing(const Vec2& station);
  static Sensor beacons(const std::vector<Vec2>& stations);
  static Sensor position();
  // Any registered type with its defaults for a planar [x1, x2, v1, v2]
  // state (throws nothing; an unknown type gives `position`).
  static Sensor of_type(std::string_view type, const ParamMap& params);
  // What the factories above return for parameters make() refuses: a sensor
  // whose validate() gives the reason (and that evaluates as `position`).
  static Sensor invalid(std::string_view type, Status why);

  [[nodiscard]] const SensorType& type() const { return *type_; }
  [[nodiscard]] const char* kind_name() const { return type_->name.c_str(); }
  [[nodiscard]] const SensorModel& model() const { return *model_; }
  [[nodiscard]] const ParamMap& params() const { return params_; }
  [[nodiscard]] int dim() const { return model_->dim(); }
  [[nodiscard]] int num_stations() const { return model_->num_stations(); }
  [[nodiscard]] PointVec station(int i) const { return model_->station(i); }
  [[nodiscard]] bool is_angle(int i) const { return (model_->angle_mask() >> i) & 1U; }
  [[nodiscard]] bool has_angles() const { return model_->angle_mask() != 0; }
  [[nodiscard]] unsigned angle_mask() const { return model_->angle_mask(); }

  // The state components read, per group and flat (in group order).
  [[nodiscard]] const std::vector<std::vector<int>>& read_groups() const { return groups_; }
  [[nodiscard]] int num_reads() const { return n_reads_; }
  [[nodiscard]] int read_index(int k) const { return reads_[static_cast<size_t>(k)]; }
  [[nodiscard]] int max_read_index() const;
  // The position components (the "position" group, or the first group).
  [[nodiscard]] const std::vector<int>& position_indices() const { return groups_.front(); }
  [[nodiscard]] PointVec position_of(const StateVec& x) const;
  // z = x_s: the components read.
  void gather(const StateVec& x, ReadVec& z) const;
  // S_ss: the covariance of the read components.
  void gather(const StateMat& S, ReadMat& Sss) const;

  [[nodiscard]] double min_range() const { return min_range_; }
  void set_min_range(double r) { min_range_ = r; }

  // Read indices valid for `state_dim`, min_range > 0 (finite).
  [[nodiscard]] Status validate(int state_dim = kMaxState) const;

  Status evaluate(const ReadVec& z, int order, Derivatives& out) const {
    return model_->evaluate(z, order, min_range_, out);
  }
  // Distance from a position to the nearest station (infinity without any).
  [[nodiscard]] double nearest_station_distance(const PointVec& p) const;
  Status position_from_observation(const ObsVec& y, PointVec& p) const {
    return model_->position_from_observation(y, p);
  }

  // Full-state forms: g(x), the D_y x D_x Jacobian and the D_y Hessians.
  Status value(const StateVec& x, ObsVec& y) const;
  Status jacobian(const StateVec& x, ObsStateMat& J) const;
  Status hessians(const StateVec& x, std::vector<StateMat>& H) const;

 private:
  const SensorType* type_ = nullptr;
  std::shared_ptr<const SensorModel> model_;
  ParamMap params_;
  std::vector<std::vector<int>> groups_;
  std::array<int, kMaxRead> reads_{};
  int n_reads_ = 0;
  double min_range_ = 1e-9;
  Status invalid_;
};

}  // namespace efeplan
