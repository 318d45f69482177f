// Sensors: values against the definitions y = [|p - s|, atan2(p2 - s2, p1 - s1)],
// Jacobians and Hessians against hand-derived formulas, and every derivative
// order (1, 2, 3; position and full-state forms) against central finite
// differences at identity-like, small, large and random points. Near a station
// the sensor must report Code::kSingularSensor, never a NaN.
#include "test_support.hpp"  // first: see the note on -Wnull-dereference

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "efeplan/model.hpp"

namespace efeplan_test {
namespace {

using efeplan::Code;
using efeplan::Sensor;
using efeplan::Vec2;

struct NamedSensor {
  const char* name;
  Sensor sensor;
};

std::vector<NamedSensor> all_sensors() {
  const Vec2 s0(0.0, 0.0), s1(3.0, -2.0), s2(-1.5, 0.7);
  return {{"range_bearing_origin", Sensor::range_bearing(s0)},
          {"range_bearing_offset", Sensor::range_bearing(s1)},
          {"range", Sensor::range(s1)},
          {"bearing", Sensor::bearing(s2)},
          {"beacons3", Sensor::beacons({s0, s1, s2})},
          {"position", Sensor::position()}};
}

Sensor::Derivatives eval_ok(const Sensor& s, const Vec2& p, int order) {
  Sensor::Derivatives d;
  const efeplan::Status st = s.evaluate(p, order, d);
  EXPECT_TRUE(st.ok()) << st.message;
  return d;
}

// Test positions for a sensor: identity-like offsets from the first station,
// small and large distances and random points, all away from other stations.
std::vector<Vec2> test_points(const RefSensor& ref, TestRng& rng) {
  const Vec2 c = ref.stations.empty() ? Vec2(0.3, -0.2) : ref.stations[0];
  std::vector<Vec2> pts = {c + Vec2(1, 0), c + Vec2(0, 1), c + Vec2(-1, 0), c + Vec2(0, -1),
                           c + Vec2(1, 1)};
  for (double r : {1e-3, 1e-2, 0.1, 30.0}) pts.push_back(on_circle(c, r, rng.uniform(-kPi, kPi)));
  for (int i = 0; i < 12; ++i)
    pts.push_back(on_circle(c, rng.uniform(0.2, 5.0), rng.uniform(-kPi, kPi)));
  // Drop points that come close to another station than the first.
  std::vector<Vec2> keep;
  for (const Vec2& p : pts) {
    bool ok = true;
    for (size_t s = 1; s < ref.stations.size(); ++s) ok = ok && (p - ref.stations[s]).norm() > 0.2;
    if (ok) keep.push_back(p);
  }
  return keep;
}

// Values unwrapped around the value at the base point, so that finite
// differences of bearings are continuous across the atan2 cut.
Vec unwrapped_value(const Sensor& s, const std::vector<bool>& angle, const Vec& y0, const Vec2& p) {
  Vec y = Vec(eval_ok(s, p, 0).y);
  for (int i = 0; i < y.size(); ++i)
    if (angle[static_cast<size_t>(i)]) y(i) = y0(i) + wrap(y(i) - y0(i));
  return y;
}

TEST(Sensor, FactoriesDescribeTheirOutputs) {
  const Vec2 s(1.0, 2.0);
  const Sensor rb = Sensor::range_bearing(s);
  EXPECT_EQ(rb.dim(), 2);
  EXPECT_FALSE(rb.is_angle(0));
  EXPECT_TRUE(rb.is_angle(1));
  EXPECT_TRUE(rb.has_angles());
  EXPECT_EQ(rb.num_stations(), 1);
  EXPECT_EQ(rb.station(0), s);
  const Sensor r = Sensor::range(s);
  EXPECT_EQ(r.dim(), 1);
  EXPECT_FALSE(r.has_angles());
  const Sensor b = Sensor::bearing(s);
  EXPECT_EQ(b.dim(), 1);
  EXPECT_TRUE(b.is_angle(0));
  const Sensor bc = Sensor::beacons({Vec2(0, 0), Vec2(1, 0), Vec2(0, 1)});
  EXPECT_EQ(bc.dim(), 6);
  EXPECT_EQ(bc.num_stations(), 3);
  for (int i = 0; i < 6; ++i) EXPECT_EQ(bc.is_angle(i), i % 2 == 1) << i;
  const Sensor pos = Sensor::position();
  EXPECT_EQ(pos.dim(), 2);
  EXPECT_FALSE(pos.has_angles());
  EXPECT_EQ(pos.num_stations(), 0);
  for (const auto& ns : all_sensors()) {
    EXPECT_TRUE(ns.sensor.validate().ok()) << ns.name;
    const RefSensor ref = RefSensor::from(ns.sensor);
    EXPECT_EQ(ns.sensor.dim(), ref.dim()) << ns.name;
    for (int i = 0; i < ref.dim(); ++i)
      EXPECT_EQ(ns.sensor.is_angle(i), ref.angles()[static_cast<size_t>(i)]) << ns.name << i;
  }
}

TEST(Sensor, ValuesMatchTheDefinition) {
  TestRng rng(11);
  for (const auto& ns : all_sensors()) {
    const RefSensor ref = RefSensor::from(ns.sensor);
    for (const Vec2& p : test_points(ref, rng)) {
      for (int order = 0; order <= 3; ++order) {
        const Vec y = Vec(eval_ok(ns.sensor, p, order).y);
        const Vec yr = ref.g(p);
        ASSERT_EQ(y.size(), yr.size());
        for (int i = 0; i < y.size(); ++i) {
          EXPECT_NEAR(y(i), yr(i), 1e-14 * std::max(1.0, std::abs(yr(i))))
              << ns.name << " output " << i << " at " << p.transpose();
          if (ref.angles()[static_cast<size_t>(i)]) {
            EXPECT_GT(y(i), -kPi) << ns.name;
            EXPECT_LE(y(i), kPi) << ns.name;
          }
        }
      }
      efeplan::ObsVec yf;
      Eigen::Vector4d x(p(0), p(1), 0.7, -0.4);
      ASSERT_TRUE(ns.sensor.value(sv(x), yf).ok());
      EXPECT_LE((Vec(yf) - ref.g(p)).norm(), 1e-14 * std::max(1.0, ref.g(p).norm())) << ns.name;
    }
  }
}

// The header promises bearings in (-pi, pi]. On the negative x1 axis below
// the station the offset's x2 component can be a negative zero, for which
// atan2 gives -pi.
TEST(Sensor, BearingOnTheNegativeAxisIsPlusPi) {
  const Sensor b = Sensor::range_bearing(Vec2(0.0, 0.0));
  for (double x2 : {0.0, -0.0}) {
    const Vec y = Vec(eval_ok(b, Vec2(-1.0, x2), 0).y);
    EXPECT_NEAR(y(0), 1.0, 1e-15);
    EXPECT_GT(y(1), -kPi) << "x2 = " << std::signbit(x2) << ": bearing " << y(1)
                          << " is outside (-pi, pi]";
    EXPECT_LE(y(1), kPi);
  }
}

TEST(Sensor, JacobianAndHessiansMatchHandDerivation) {
  TestRng rng(12);
  for (const auto& ns : all_sensors()) {
    const RefSensor ref = RefSensor::from(ns.sensor);
    for (const Vec2& p : test_points(ref, rng)) {
      const auto d = eval_ok(ns.sensor, p, 2);
      const Mat J = d.J, Jr = ref.jacobian(p);
      const auto Hr = ref.hessians(p);
      for (int i = 0; i < ref.dim(); ++i) {
        EXPECT_LE(rel_err(J.row(i), Jr.row(i)), 1e-13)
            << ns.name << " J row " << i << " at " << p.transpose();
        EXPECT_LE(rel_err(d.H[static_cast<size_t>(i)], Hr[static_cast<size_t>(i)], 1e-300),
                  ref.kind == RefSensor::Kind::kPosition ? 0.0 : 1e-13)
            << ns.name << " H " << i << " at " << p.transpose();
        if (ref.kind == RefSensor::Kind::kPosition) {
          EXPECT_EQ(Mat(d.H[static_cast<size_t>(i)]).norm(), 0.0);
        }
      }
    }
  }
}

struct FdStats {
  double j = 0, h = 0, t = 0, t_hand = 0;
};

TEST(Sensor, AllDerivativeOrdersMatchCentralDifferences) {
  TestRng rng(13);
  FdStats worst;
  for (const auto& ns : all_sensors()) {
    const RefSensor ref = RefSensor::from(ns.sensor);
    const auto angle = ref.angles();
    for (const Vec2& p : test_points(ref, rng)) {
      const double r = std::min(1.0, ref.nearest(p));
      const double h = 1e-3 * r;
      const auto d = eval_ok(ns.sensor, p, 3);
      const Vec y0 = Vec(d.y);
      const int dy = ref.dim();
      for (int k = 0; k < 2; ++k) {
        const Vec2 e = Vec2::Unit(k);
        // d y / d p_k  vs  J(:, k)
        const Vec dy_fd = central_diff(
            [&](double t) { return unwrapped_value(ns.sensor, angle, y0, p + t * e); }, h);
        // d J / d p_k  vs  H_i(:, k)
        const Vec dJ_fd = central_diff(
            [&](double t) { return flatten(Mat(eval_ok(ns.sensor, p + t * e, 1).J)); }, h);
        // d H_i / d p_k  vs  T_i[k]
        const Vec dH_fd = central_diff(
            [&](double t) {
              const auto dd = eval_ok(ns.sensor, p + t * e, 2);
              Vec v(4 * dy);
              for (int i = 0; i < dy; ++i)
                v.segment(4 * i, 4) = flatten(dd.H[static_cast<size_t>(i)]);
              return v;
            },
            h);
        // The same from the hand-derived Hessians (independent of the library).
        const Vec dHr_fd = central_diff(
            [&](double t) {
              const auto Hr = ref.hessians(p + t * e);
              Vec v(4 * dy);
              for (int i = 0; i < dy; ++i)
                v.segment(4 * i, 4) = flatten(Hr[static_cast<size_t>(i)]);
              return v;
            },
            h);
        const Mat dJ = Eigen::Map<const Mat>(dJ_fd.data(), dy, 2);
        for (int i = 0; i < dy; ++i) {
          const auto si = static_cast<size_t>(i);
          const double scale = 1e-12 / r;  // floor for outputs whose derivative vanishes
          const double ej = std::abs(d.J(i, k) - dy_fd(i)) /
                            std::max(std::abs(dy_fd(i)), Vec(d.J.row(i)).norm() + scale);
          const double eh =
              rel_err(Mat(d.H[si]).col(k), dJ.row(i).transpose(), Mat(d.H[si]).norm() + scale / r);
          const Mat Tfd = Eigen::Map<const Mat>(dH_fd.data() + 4 * i, 2, 2);
          const Mat Trfd = Eigen::Map<const Mat>(dHr_fd.data() + 4 * i, 2, 2);
          const Mat T = d.T[si][static_cast<size_t>(k)];
          const double tfloor =
              std::max(T.norm(), Mat(d.T[si][1 - static_cast<size_t>(k)]).norm()) + scale / (r * r);
          const double et = rel_err(T, Tfd, tfloor);
          const double etr = rel_err(T, Trfd, tfloor);
          worst.j = std::max(worst.j, ej);
          worst.h = std::max(worst.h, eh);
          worst.t = std::max(worst.t, et);
          worst.t_hand = std::max(worst.t_hand, etr);
          EXPECT_LE(ej, 1e-6) << ns.name << " J(" << i << "," << k << ") at " << p.transpose();
          EXPECT_LE(eh, 1e-6) << ns.name << " H" << i << "(:," << k << ") at " << p.transpose();
          EXPECT_LE(et, 1e-6) << ns.name << " T" << i << "[" << k << "] at " << p.transpose()
                              << "\nlib\n"
                              << T << "\nfd\n"
                              << Tfd;
          EXPECT_LE(etr, 1e-6) << ns.name << " T" << i << "[" << k << "] (hand H) at "
                               << p.transpose();
        }
      }
      // Third derivatives are symmetric in all three indices.
      for (int i = 0; i < dy; ++i) {
        const auto& T = d.T[static_cast<size_t>(i)];
        const double s = std::max({Mat(T[0]).norm(), Mat(T[1]).norm(), 1e-300});
        EXPECT_LE((Mat(T[0]) - Mat(T[0]).transpose()).norm() / s, 1e-12);
        EXPECT_LE(std::abs(T[0](0, 1) - T[1](0, 0)) / s, 1e-12) << ns.name;
        EXPECT_LE(std::abs(T[0](1, 1) - T[1](0, 1)) / s, 1e-12) << ns.name;
      }
    }
  }
  std::cout << "[sensor FD] max relative error: J " << worst.j << ", H " << worst.h << ", T "
            << worst.t << ", T vs FD of hand H " << worst.t_hand << "\n";
  RecordProperty("max_rel_err_J", fmt(worst.j));
  RecordProperty("max_rel_err_H", fmt(worst.h));
  RecordProperty("max_rel_err_T", fmt(worst.t));
}

TEST(Sensor, FullStateFormsArePaddedPositionDerivatives) {
  TestRng rng(14);
  for (int dx : {2, 4, 6}) {
    for (const auto& ns : all_sensors()) {
      const RefSensor ref = RefSensor::from(ns.sensor);
      const auto angle = ref.angles();
      for (int trial = 0; trial < 6; ++trial) {
        const Vec2 c = ref.stations.empty() ? Vec2::Zero() : ref.stations[0];
        const Vec2 p = on_circle(c, rng.uniform(0.3, 4.0), rng.uniform(-kPi, kPi));
        if (ref.nearest(p) < 0.2) continue;
        Vec x = rng.normal_vec(dx);
        x.head<2>() = p;
        efeplan::ObsStateMat J;
        std::vector<efeplan::StateMat> H;
        ASSERT_TRUE(ns.sensor.jacobian(sv(x), J).ok());
        ASSERT_TRUE(ns.sensor.hessians(sv(x), H).ok());
        ASSERT_EQ(J.rows(), ref.dim());
        ASSERT_EQ(J.cols(), dx);
        ASSERT_EQ(static_cast<int>(H.size()), ref.dim());
        efeplan::ObsVec y0v;
        ASSERT_TRUE(ns.sensor.value(sv(x), y0v).ok());
        const Vec y0 = y0v;
        const double h = 1e-3 * std::min(1.0, ref.nearest(p));
        for (int k = 0; k < dx; ++k) {
          const Vec ek = Vec::Unit(dx, k);
          const Vec dyk = central_diff(
              [&](double t) {
                efeplan::ObsVec y;
                EXPECT_TRUE(ns.sensor.value(sv(x + t * ek), y).ok());
                Vec yy = y;
                for (int i = 0; i < yy.size(); ++i)
                  if (angle[static_cast<size_t>(i)]) yy(i) = y0(i) + wrap(yy(i) - y0(i));
                return yy;
              },
              h);
          const Vec dJk = central_diff(
              [&](double t) {
                efeplan::ObsStateMat Jt;
                EXPECT_TRUE(ns.sensor.jacobian(sv(x + t * ek), Jt).ok());
                return flatten(Mat(Jt));
              },
              h);
          EXPECT_LE(rel_err(Mat(J).col(k), dyk, Mat(J).norm()), 1e-6) << ns.name << " dx " << dx;
          const Mat dJ = Eigen::Map<const Mat>(dJk.data(), ref.dim(), dx);
          for (int i = 0; i < ref.dim(); ++i) {
            const Mat Hi = H[static_cast<size_t>(i)];
            ASSERT_EQ(Hi.rows(), dx);
            EXPECT_LE(rel_err(Hi.col(k), dJ.row(i).transpose(), Hi.norm() + 1e-300), 1e-6)
                << ns.name << " H" << i << " col " << k;
            if (k >= 2) {
              EXPECT_EQ(Hi.col(k).norm(), 0.0);
              EXPECT_EQ(Hi.row(k).norm(), 0.0);
            }
          }
          if (k >= 2) {
            EXPECT_EQ(Mat(J).col(k).norm(), 0.0);
          }
        }
      }
    }
  }
}

TEST(Sensor, NearestStationDistance) {
  TestRng rng(15);
  for (const auto& ns : all_sensors()) {
    const RefSensor ref = RefSensor::from(ns.sensor);
    for (int i = 0; i < 20; ++i) {
      const Vec2 p(rng.uniform(-5, 5), rng.uniform(-5, 5));
      const double d = ns.sensor.nearest_station_distance(p);
      if (ref.stations.empty()) {
        EXPECT_TRUE(std::isinf(d) && d > 0) << ns.name;
      } else {
        EXPECT_NEAR(d, ref.nearest(p), 1e-14 * std::max(1.0, ref.nearest(p))) << ns.name;
      }
    }
  }
}

bool derivatives_finite(const Sensor::Derivatives& d, int dy, int order) {
  bool ok = Vec(d.y).allFinite() && d.y.size() == dy;
  if (order >= 1) ok = ok && Mat(d.J).allFinite();
  for (int i = 0; i < dy; ++i) {
    if (order >= 2) ok = ok && d.H[static_cast<size_t>(i)].allFinite();
    if (order >= 3)
      ok = ok && d.T[static_cast<size_t>(i)][0].allFinite() &&
           d.T[static_cast<size_t>(i)][1].allFinite();
  }
  return ok;
}

TEST(Sensor, SingularWithinMinRangeNeverNaN) {
  for (const auto& ns : all_sensors()) {
    Sensor s = ns.sensor;
    const RefSensor ref = RefSensor::from(s);
    if (ref.stations.empty()) {
      // `position` has no station: defined everywhere.
      for (int order = 0; order <= 3; ++order) {
        Sensor::Derivatives d;
        ASSERT_TRUE(s.evaluate(Vec2::Zero(), order, d).ok());
        EXPECT_TRUE(derivatives_finite(d, s.dim(), order));
      }
      continue;
    }
    for (size_t st = 0; st < ref.stations.size(); ++st) {
      const Vec2 c = ref.stations[st];
      // Exactly at the station with the default min_range.
      for (int order = 0; order <= 3; ++order) {
        Sensor::Derivatives d;
        const efeplan::Status status = s.evaluate(c, order, d);
        if (order >= 1) {
          EXPECT_EQ(status.code, Code::kSingularSensor) << ns.name << " order " << order;
        }
        if (status.ok()) {
          EXPECT_TRUE(derivatives_finite(d, s.dim(), order)) << ns.name << " order " << order;
        } else {
          EXPECT_FALSE(status.message.empty());
        }
      }
      // Just outside the default min_range (1e-9) everything is still finite.
      for (int order = 0; order <= 3; ++order) {
        Sensor::Derivatives d;
        const efeplan::Status status = s.evaluate(c + Vec2(1e-8, 0.0), order, d);
        ASSERT_TRUE(status.ok()) << ns.name << " " << status.message;
        EXPECT_TRUE(derivatives_finite(d, s.dim(), order)) << ns.name << " order " << order;
      }
      // A larger min_range.
      s.set_min_range(0.05);
      EXPECT_EQ(s.min_range(), 0.05);
      for (double r : {0.0, 1e-12, 0.01, 0.049}) {
        for (int order = 0; order <= 3; ++order) {
          Sensor::Derivatives d;
          const efeplan::Status status = s.evaluate(on_circle(c, r, 0.7), order, d);
          if (order >= 1) {
            EXPECT_EQ(status.code, Code::kSingularSensor) << ns.name << " r " << r;
          }
          if (status.ok()) {
            EXPECT_TRUE(derivatives_finite(d, s.dim(), order));
          }
        }
        Eigen::Vector4d x;
        x << on_circle(c, r, 0.7), 0.1, 0.2;
        efeplan::ObsStateMat J;
        std::vector<efeplan::StateMat> H;
        EXPECT_EQ(s.jacobian(sv(x), J).code, Code::kSingularSensor) << ns.name;
        EXPECT_EQ(s.hessians(sv(x), H).code, Code::kSingularSensor) << ns.name;
      }
      for (int order = 0; order <= 3; ++order) {
        Sensor::Derivatives d;
        ASSERT_TRUE(s.evaluate(on_circle(c, 0.051, 0.7), order, d).ok()) << ns.name;
        EXPECT_TRUE(derivatives_finite(d, s.dim(), order));
      }
      s.set_min_range(1e-9);
    }
  }
}

TEST(Sensor, NonFinitePositionIsAnError) {
  for (const auto& ns : all_sensors()) {
    for (double bad :
         {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
      Sensor::Derivatives d;
      const efeplan::Status st = ns.sensor.evaluate(Vec2(bad, 0.5), 2, d);
      EXPECT_FALSE(st.ok()) << ns.name;
    }
  }
}

TEST(Sensor, ValidateRejectsBadConfigurations) {
  std::vector<Vec2> nine;
  for (int i = 0; i < 9; ++i) nine.emplace_back(i, 0.0);
  EXPECT_FALSE(Sensor::beacons(nine).validate().ok());
  EXPECT_FALSE(Sensor::beacons({}).validate().ok());
  std::vector<Vec2> eight(nine.begin(), nine.begin() + 8);
  EXPECT_TRUE(Sensor::beacons(eight).validate().ok());
  EXPECT_EQ(Sensor::beacons(eight).dim(), 16);
  EXPECT_FALSE(Sensor::range_bearing(Vec2(std::nan(""), 0.0)).validate().ok());
  Sensor s = Sensor::range(Vec2::Zero());
  for (double bad : {0.0, -1.0, std::numeric_limits<double>::quiet_NaN(),
                     std::numeric_limits<double>::infinity()}) {
    s.set_min_range(bad);
    EXPECT_FALSE(s.validate().ok()) << bad;
  }
}

TEST(Model, DoubleIntegratorIsEquationThree) {
  Mat A, B, Q;
  ref_double_integrator(0.5, 0.1, 0.2, A, B, Q);
  const efeplan::LinearDynamics d = efeplan::double_integrator_2d(0.5, 0.1, 0.2);
  EXPECT_LE((Mat(d.A) - A).norm(), 1e-15);
  EXPECT_LE((Mat(d.B) - B).norm(), 1e-15);
  EXPECT_LE((Mat(d.Q) - Q).norm(), 1e-15);
  EXPECT_TRUE(d.validate().ok());
  EXPECT_EQ(d.state_dim(), 4);
  EXPECT_EQ(d.control_dim(), 2);
}

TEST(Model, ValidateChecksShapesAndDefiniteness) {
  const efeplan::Model good =
      make_model(Sensor::range_bearing(Vec2::Zero()), Mat::Identity(2, 2) * 1e-6);
  EXPECT_TRUE(good.validate().ok());
  efeplan::Model m = good;
  m.R = om(Mat::Identity(3, 3));
  EXPECT_FALSE(m.validate().ok());
  m = good;
  m.R = om((Mat(2, 2) << 1.0, 2.0, 2.0, 1.0).finished());  // indefinite
  EXPECT_FALSE(m.validate().ok());
  m = good;
  m.dynamics.Q(0, 1) += 1e-3;  // not symmetric
  EXPECT_FALSE(m.validate().ok());
  m = good;
  m.dynamics.Q = sm(-Mat::Identity(4, 4));
  EXPECT_FALSE(m.validate().ok());
  m = good;
  m.dynamics.Q = sm(Mat::Zero(4, 4));  // PSD: a noiseless system is allowed
  EXPECT_TRUE(m.validate().ok());
  m = good;
  m.dynamics.B = efeplan::InputMat(Mat::Zero(3, 2));
  EXPECT_FALSE(m.validate().ok());
  m = good;
  m.dynamics.A(2, 2) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(m.validate().ok());
}

}  // namespace
}  // namespace efeplan_test
