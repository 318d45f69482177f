// Linear Gaussian dynamics x_k = A x_{k-1} + B u_k + e_k, e_k ~ N(0, Q)
// (Section 2 of the paper), and the non-linear sensors y_k = g(x_k) + v_k.
#pragma once

#include <array>
#include <vector>

#include "efeplan/types.hpp"

namespace efeplan {

struct LinearDynamics {
  StateMat A;
  InputMat B;
  StateMat Q;

  [[nodiscard]] int state_dim() const { return static_cast<int>(A.rows()); }
  [[nodiscard]] int control_dim() const { return static_cast<int>(B.cols()); }
  // Shapes agree, every entry finite, Q symmetric (relative 1e-9) and
  // positive semi-definite, 2 <= D_x <= kMaxState, 1 <= D_u <= kMaxControl.
  [[nodiscard]] Status validate() const;
};

// The paper's double integrator, Eq. (3): state [x1, x2, v1, v2], control
// [u1, u2] (accelerations); Q is built with sigma_i^2.
LinearDynamics double_integrator_2d(double dt, double sigma1, double sigma2);

// Every sensor reads the planar position p = (x1, x2), the first two state
// components, so its derivatives are those of a function of p alone; the
// full-state Jacobian and Hessians are these padded with zeros.
class Sensor {
 public:
  enum class Kind { kRangeBearing, kRange, kBearing, kBeacons, kPosition };

  // Value and derivatives of g at a position, up to the order asked for:
  // J(i, k) = d g_i / d p_k, H[i](k, l) = d^2 g_i / d p_k d p_l,
  // T[i][k](l, m) = d^3 g_i / d p_k d p_l d p_m.
  struct Derivatives {
    ObsVec y;
    ObsPosMat J;
    std::array<Mat2, kMaxObs> H;
    std::array<std::array<Mat2, 2>, kMaxObs> T;
  };

  static Sensor range_bearing(const Vec2& station);
  static Sensor range(const Vec2& station);
  static Sensor bearing(const Vec2& station);
  static Sensor beacons(const std::vector<Vec2>& stations);
  static Sensor position();

  [[nodiscard]] Kind kind() const { return kind_; }
  [[nodiscard]] const char* kind_name() const;
  [[nodiscard]] int dim() const { return dim_; }
  [[nodiscard]] int num_stations() const { return num_stations_; }
  [[nodiscard]] const Vec2& station(int i) const { return stations_[static_cast<size_t>(i)]; }
  // Output i is an angle in (-pi, pi]: differences on it are wrapped.
  [[nodiscard]] bool is_angle(int i) const { return (angle_mask_ >> i) & 1U; }
  [[nodiscard]] bool has_angles() const { return angle_mask_ != 0; }

  // Below this distance to a station the range and bearing derivatives are
  // not defined (they grow as 1/r^k); evaluation then fails with
  // Code::kSingularSensor instead of producing huge or NaN numbers.
  [[nodiscard]] double min_range() const { return min_range_; }
  void set_min_range(double r) { min_range_ = r; }

  // Stations finite, count within kMaxStations, min_range > 0.
  [[nodiscard]] Status validate() const;

  // order: 0 value, 1 + Jacobian, 2 + Hessians, 3 + third derivatives.
  Status evaluate(const Vec2& p, int order, Derivatives& out) const;

  // Distance from p to the nearest station (infinity for `position`).
  [[nodiscard]] double nearest_station_distance(const Vec2& p) const;

  // Full-state forms for users of the library: g(x), the D_y x D_x Jacobian
  // and the D_y Hessians (D_x x D_x each).
  Status value(const StateVec& x, ObsVec& y) const;
  Status jacobian(const StateVec& x, ObsStateMat& J) const;
  Status hessians(const StateVec& x, std::vector<StateMat>& H) const;

 private:
  Sensor(Kind kind, int dim, int num_stations, unsigned angle_mask);

  Kind kind_;
  int dim_;
  int num_stations_;
  unsigned angle_mask_;
  double min_range_ = 1e-9;
  std::array<Vec2, kMaxStations> stations_{};
};

// The agent's (or the true system's) whole model: dynamics, sensor and the
// measurement noise covariance R (D_y x D_y, symmetric positive definite).
struct Model {
  LinearDynamics dynamics;
  Sensor sensor = Sensor::position();
  ObsMat R;

  [[nodiscard]] int state_dim() const { return dynamics.state_dim(); }
  [[nodiscard]] int control_dim() const { return dynamics.control_dim(); }
  [[nodiscard]] int obs_dim() const { return sensor.dim(); }
  [[nodiscard]] Status validate() const;
};

}  // namespace efeplan
