// Every registered sensor and approximation, through the registries: a new
// sensor or approximation file is tested here without listing it.
//  - sensor derivatives against central finite differences of the order below;
//  - on the linear position sensor every approximation is the Kalman filter's
//    exact joint;
//  - each rule's closed-form conditional covariance against its definition
//    Sigma - Gamma^T S^-1 Gamma;
//  - the derivatives of the moments and the exact EFE gradient against
//    finite differences.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <set>
#include <string>

#include "efeplan/efe.hpp"
#include "efeplan/linalg.hpp"
#include "plugin_support.hpp"

using efeplan::Approximation;
using efeplan::ObsMat;
using efeplan::ObsVec;
using efeplan::ReadVec;
using efeplan::Sensor;
using efeplan::SensorDerivatives;
using efeplan::StateMat;
using efeplan::StateVec;

namespace {

std::mt19937_64& rng() {
  static std::mt19937_64 g(20261217);
  return g;
}
double uniform(double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng()); }

// A state whose position is in [-3, 3]^d at least 0.4 from every station
// (and from the vertical through a 3-D station), velocity in [-1, 1].
StateVec random_state(const efeplan::Model& m) {
  const int dx = m.state_dim();
  for (int tries = 0; tries < 1000; ++tries) {
    StateVec x(dx);
    for (int i = 0; i < dx; ++i) x(i) = uniform(-3.0, 3.0);
    for (int i : m.dynamics.layout.velocity) x(i) = uniform(-1.0, 1.0);
    const efeplan::PointVec p = m.sensor.position_of(x);
    bool ok = true;
    for (int s = 0; s < m.sensor.num_stations(); ++s) {
      const efeplan::PointVec st = m.sensor.station(s);
      const auto n = std::min<Eigen::Index>(2, std::min(p.size(), st.size()));
      if ((p.head(n) - st.head(n)).norm() < 0.4) ok = false;
    }
    if (ok) return x;
  }
  throw std::runtime_error("no state found");
}

StateMat random_cov(int n, double scale) {
  Eigen::MatrixXd A(n, n);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) A(i, j) = uniform(-1.0, 1.0);
  }
  return StateMat(scale * (A * A.transpose() / n + 0.2 * Eigen::MatrixXd::Identity(n, n)));
}

ObsVec wrapped(const Sensor& s, ObsVec v) {
  efeplan::wrap_angle_outputs(s, v);
  return v;
}

efeplan::UtParams rule_params(const std::string& name) {
  efeplan::UtParams p;
  // The UT's default alpha = 1e-3 puts weights of 1e6 on its points: its
  // moments are right but their finite differences are not; alpha = 0.5
  // exercises the same formulas at a well-conditioned scale.
  if (name == "UT") p.alpha = 0.5;
  if (name == "GH") p.order = 4;
  return p;
}

double max_abs(const Eigen::MatrixXd& m) { return m.size() == 0 ? 0.0 : m.cwiseAbs().maxCoeff(); }

class EverySensor : public ::testing::TestWithParam<std::string> {};
class EveryApproximation : public ::testing::TestWithParam<std::string> {};

}  // namespace

TEST(Registry, NamesAreUniqueAndEveryEntryIsComplete) {
  std::set<std::string> seen;
  for (const auto* t : efeplan::sensor_types()) {
    EXPECT_TRUE(seen.insert(t->name).second) << t->name;
    EXPECT_FALSE(t->description.empty()) << t->name;
    EXPECT_FALSE(t->reads.empty()) << t->name;
    EXPECT_NE(t->create, nullptr) << t->name;
    EXPECT_EQ(efeplan::find_sensor_type(t->name), t);
  }
  for (const char* n : {"range_bearing", "range", "bearing", "beacons", "position", "range_rate",
                        "range_bearing_elevation", "squared_range"}) {
    EXPECT_NE(efeplan::find_sensor_type(n), nullptr) << n;
  }
  seen.clear();
  for (const auto* t : efeplan::approximation_types()) {
    EXPECT_TRUE(seen.insert(t->name).second) << t->name;
    EXPECT_NE(t->rule, nullptr) << t->name;
    Approximation a;
    ASSERT_TRUE(Approximation::find(t->name, a));
    EXPECT_EQ(a.type(), t);
  }
  for (const char* n : {"ET1", "ET2", "UT", "CKF", "GH"}) {
    EXPECT_NE(efeplan::find_approximation_type(n), nullptr) << n;
  }
}

TEST_P(EverySensor, DerivativesMatchFiniteDifferences) {
  const auto* type = efeplan::find_sensor_type(GetParam());
  const efeplan::Model m = plugin_test::example_model(*type);
  const Sensor& s = m.sensor;
  const int ns = s.num_reads(), dy = s.dim();
  double worst = 0.0;
  for (int trial = 0; trial < 25; ++trial) {
    const StateVec x = random_state(m);
    ReadVec z;
    s.gather(x, z);
    SensorDerivatives d;
    ASSERT_TRUE(s.evaluate(z, 3, d).ok());
    for (int i = 0; i < dy; ++i) {
      if (s.is_angle(i)) {
        EXPECT_TRUE(d.y(i) > -efeplan::kPi && d.y(i) <= efeplan::kPi);
      }
    }
    const double h = 1e-4;
    for (int k = 0; k < ns; ++k) {
      // f(z + t e_k) at t = -2h..2h, 4th-order central difference.
      auto at = [&](double t, SensorDerivatives& out) {
        ReadVec zt = z;
        zt(k) += t;
        ASSERT_TRUE(s.evaluate(zt, 2, out).ok());
      };
      SensorDerivatives m2, m1, p1, p2;
      at(-2 * h, m2);
      at(-h, m1);
      at(h, p1);
      at(2 * h, p2);
      auto fd = [&](const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, const Eigen::MatrixXd& c,
                    const Eigen::MatrixXd& e) { return Eigen::MatrixXd((a - 8 * b + 8 * c - e) / (12 * h)); };
      // y (angles: differences wrapped relative to the centre)
      const ObsVec dym2 = wrapped(s, m2.y - d.y), dym1 = wrapped(s, m1.y - d.y),
                   dyp1 = wrapped(s, p1.y - d.y), dyp2 = wrapped(s, p2.y - d.y);
      const Eigen::MatrixXd Jfd = fd(dym2, dym1, dyp1, dyp2);
      const double e1 = max_abs(Jfd - Eigen::MatrixXd(d.J.col(k))) / (1.0 + max_abs(d.J.col(k)));
      worst = std::max(worst, e1);
      EXPECT_LT(e1, 1e-6) << GetParam() << " J col " << k;
      // J -> H, H -> T
      for (int i = 0; i < dy; ++i) {
        const auto si = static_cast<size_t>(i);
        const Eigen::MatrixXd Hfd = fd(Eigen::MatrixXd(m2.J.row(i)), Eigen::MatrixXd(m1.J.row(i)),
                                       Eigen::MatrixXd(p1.J.row(i)), Eigen::MatrixXd(p2.J.row(i)));
        const Eigen::MatrixXd Hk = d.H[si].col(k).transpose();
        const double e2 = max_abs(Hfd - Hk) / (1.0 + max_abs(Hk));
        worst = std::max(worst, e2);
        EXPECT_LT(e2, 1e-6) << GetParam() << " H output " << i << " dir " << k;
        const Eigen::MatrixXd Tfd = fd(Eigen::MatrixXd(m2.H[si]), Eigen::MatrixXd(m1.H[si]),
                                       Eigen::MatrixXd(p1.H[si]), Eigen::MatrixXd(p2.H[si]));
        const Eigen::MatrixXd Tk = d.T[si][static_cast<size_t>(k)];
        const double e3 = max_abs(Tfd - Tk) / (1.0 + max_abs(Tk));
        worst = std::max(worst, e3);
        EXPECT_LT(e3, 1e-5) << GetParam() << " T output " << i << " dir " << k;
      }
    }
    // The full-state Jacobian has the read columns and zeros elsewhere.
    efeplan::ObsStateMat Jx;
    ASSERT_TRUE(s.jacobian(x, Jx).ok());
    Eigen::MatrixXd expect = Eigen::MatrixXd::Zero(dy, m.state_dim());
    for (int k = 0; k < ns; ++k) expect.col(s.read_index(k)) = d.J.col(k);
    EXPECT_EQ(max_abs(Eigen::MatrixXd(Jx) - expect), 0.0);
  }
  std::cout << "[" << GetParam() << "] worst relative derivative error " << worst << "\n";
}

INSTANTIATE_TEST_SUITE_P(Registry, EverySensor, ::testing::ValuesIn(plugin_test::sensor_names()));

// A linear sensor: every approximation must give the exact joint of the
// Kalman filter, mu = H m, Sigma = H S H^T + R, Gamma = S H^T, C = R.
TEST_P(EveryApproximation, IsTheKalmanFilterOnALinearSensor) {
  Approximation a;
  ASSERT_TRUE(Approximation::find(GetParam(), a));
  const efeplan::Model m = plugin_test::example_model(*efeplan::find_sensor_type("position"), 0.03);
  for (int trial = 0; trial < 10; ++trial) {
    const StateVec x = random_state(m);
    const StateMat S = random_cov(m.state_dim(), uniform(0.01, 2.0));
    efeplan::JointGaussian j;
    ASSERT_TRUE(efeplan::approximate(m.sensor, m.R, x, S, a, efeplan::UtParams{}, j).ok());
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(2, m.state_dim());
    H(0, 0) = H(1, 1) = 1.0;
    const Eigen::MatrixXd Sd = S;
    const double tol = GetParam() == "UT" ? 1e-7 : 1e-12;  // UT: 1/alpha^2 = 1e6 weights
    const double sc = 1.0 + max_abs(Sd);
    EXPECT_LT(max_abs(Eigen::VectorXd(j.mu) - H * Eigen::VectorXd(x)), tol * (1 + x.norm()));
    EXPECT_LT(max_abs(Eigen::MatrixXd(j.Sigma) - (H * Sd * H.transpose() + Eigen::MatrixXd(m.R))), tol * sc);
    EXPECT_LT(max_abs(Eigen::MatrixXd(j.Gamma) - Sd * H.transpose()), tol * sc);
    EXPECT_LT(max_abs(Eigen::MatrixXd(j.C) - Eigen::MatrixXd(m.R)), tol * sc);
  }
}

// C in each rule's closed form equals Sigma - Gamma^T S^-1 Gamma from its
// own Sigma and Gamma, on every sensor.
TEST_P(EveryApproximation, ConditionalCovarianceIsItsDefinition) {
  Approximation a;
  ASSERT_TRUE(Approximation::find(GetParam(), a));
  const efeplan::UtParams p = rule_params(GetParam());
  for (const auto* t : efeplan::sensor_types()) {
    const efeplan::Model m = plugin_test::example_model(*t, 1e-3);
    for (int trial = 0; trial < 6; ++trial) {
      const StateVec x = random_state(m);
      const StateMat S = random_cov(m.state_dim(), 0.01);
      efeplan::JointGaussian j;
      const efeplan::Status st = efeplan::approximate(m.sensor, m.R, x, S, a, p, j);
      if (st.code == efeplan::Code::kSingularSensor) continue;  // a point at a station
      ASSERT_TRUE(st.ok()) << t->name << ": " << st.message;
      ObsMat C;
      ASSERT_TRUE(efeplan::conditional_from_definition(j, S, C).ok());
      EXPECT_LT(max_abs(Eigen::MatrixXd(C - j.C)), 1e-9 * (1.0 + max_abs(Eigen::MatrixXd(j.Sigma))))
          << GetParam() << " on " << t->name;
    }
  }
}

// d mu / dz, d Sigma / dz, d C / dz against finite differences of the
// moments, on every sensor.
TEST_P(EveryApproximation, MomentDerivativesMatchFiniteDifferences) {
  Approximation a;
  ASSERT_TRUE(Approximation::find(GetParam(), a));
  const efeplan::UtParams p = rule_params(GetParam());
  double worst = 0.0;
  for (const auto* t : efeplan::sensor_types()) {
    const efeplan::Model m = plugin_test::example_model(*t, 1e-3);
    const Sensor& s = m.sensor;
    for (int trial = 0; trial < 5; ++trial) {
      const StateVec x = random_state(m);
      const StateMat S = random_cov(m.state_dim(), 0.01);
      efeplan::CovarianceContext ctx;
      ASSERT_TRUE(efeplan::make_covariance_context(s, S, a, p, ctx).ok());
      ReadVec z;
      s.gather(x, z);
      efeplan::ObsMoments mom;
      const efeplan::Status st = efeplan::observation_moments(s, m.R, a, p, z, ctx, true, mom);
      if (st.code == efeplan::Code::kSingularSensor) continue;
      ASSERT_TRUE(st.ok()) << t->name << ": " << st.message;
      const double h = 1e-4;
      for (int k = 0; k < s.num_reads(); ++k) {
        efeplan::ObsMoments q[4];
        const double steps[4] = {-2 * h, -h, h, 2 * h};
        bool ok = true;
        for (int i = 0; i < 4; ++i) {
          ReadVec zt = z;
          zt(k) += steps[i];
          ok = ok && efeplan::observation_moments(s, m.R, a, p, zt, ctx, false, q[i]).ok();
        }
        if (!ok) continue;
        auto fdv = [&](auto get) {
          return Eigen::MatrixXd((get(q[0]) - 8 * get(q[1]) + 8 * get(q[2]) - get(q[3])) / (12 * h));
        };
        const auto sk = static_cast<size_t>(k);
        const Eigen::MatrixXd dmu = fdv([&](const efeplan::ObsMoments& o) {
          return Eigen::MatrixXd(wrapped(s, o.mu - mom.mu));
        });
        const Eigen::MatrixXd dS = fdv([](const efeplan::ObsMoments& o) { return Eigen::MatrixXd(o.Sigma); });
        const Eigen::MatrixXd dC = fdv([](const efeplan::ObsMoments& o) { return Eigen::MatrixXd(o.C); });
        const double e = std::max({max_abs(dmu - Eigen::MatrixXd(mom.dmu[sk])) / (1 + max_abs(dmu)),
                                   max_abs(dS - Eigen::MatrixXd(mom.dSigma[sk])) / (1 + max_abs(dS)),
                                   max_abs(dC - Eigen::MatrixXd(mom.dC[sk])) / (1 + max_abs(dC))});
        worst = std::max(worst, e);
        EXPECT_LT(e, 1e-6) << GetParam() << " on " << t->name << " dir " << k;
      }
    }
  }
  std::cout << "[" << GetParam() << "] worst relative moment-derivative error " << worst << "\n";
}

// The EFE's exact gradient in the controls against central differences.
TEST_P(EveryApproximation, EfeGradientMatchesFiniteDifferences) {
  Approximation a;
  ASSERT_TRUE(Approximation::find(GetParam(), a));
  double worst = 0.0;
  for (const auto* t : efeplan::sensor_types()) {
    const efeplan::Model m = plugin_test::example_model(*t, 1e-3);
    efeplan::Objective o;
    o.approximation = a;
    o.ut = rule_params(GetParam());
    const StateVec x0 = random_state(m), xg = random_state(m);
    efeplan::Goal g;
    ASSERT_TRUE(m.sensor.value(xg, g.mean).ok());
    g.cov = ObsMat::Identity(m.obs_dim(), m.obs_dim()) * 0.5;
    efeplan::Gaussian b{x0, random_cov(m.state_dim(), 0.01)};
    efeplan::EfeEvaluator ev(m, b, g, o, 3);
    ASSERT_TRUE(ev.status().ok()) << ev.status().message;
    const int n = ev.num_variables();
    std::vector<double> u(static_cast<size_t>(n)), grad(static_cast<size_t>(n));
    for (double& v : u) v = uniform(-0.3, 0.3);
    double f = 0;
    const efeplan::Status st = ev.evaluate(u.data(), grad.data(), f);
    if (st.code == efeplan::Code::kSingularSensor) continue;
    ASSERT_TRUE(st.ok()) << t->name << ": " << st.message;
    for (int i = 0; i < n; ++i) {
      const double h = 1e-5;
      double fs[4];
      const double steps[4] = {-2 * h, -h, h, 2 * h};
      bool ok = true;
      for (int k = 0; k < 4; ++k) {
        std::vector<double> ut = u;
        ut[static_cast<size_t>(i)] += steps[k];
        ok = ok && ev.evaluate(ut.data(), nullptr, fs[k]).ok();
      }
      if (!ok) continue;
      const double fd = (fs[0] - 8 * fs[1] + 8 * fs[2] - fs[3]) / (12 * h);
      const double e = std::abs(fd - grad[static_cast<size_t>(i)]) / (1.0 + std::abs(fd));
      worst = std::max(worst, e);
      EXPECT_LT(e, 1e-5) << GetParam() << " on " << t->name << " control " << i;
    }
  }
  std::cout << "[" << GetParam() << "] worst relative EFE-gradient error " << worst << "\n";
}

// Theorem 3's premise, from the algebra: ET1's C is R at every belief
// (constant ambiguity); for a non-linear sensor ET2's is not.
TEST(Registry, Et1AmbiguityIsConstantAndEt2IsNotOnANonLinearSensor) {
  const efeplan::Model m = plugin_test::example_model(*efeplan::find_sensor_type("range_bearing"), 1e-4);
  const StateMat S = random_cov(4, 0.05);
  double a1[2], a2[2];
  for (int i = 0; i < 2; ++i) {
    StateVec x = StateVec::Zero(4);
    x(0) = i == 0 ? 0.5 : 2.5;
    x(1) = 0.3;
    efeplan::JointGaussian j1, j2;
    ASSERT_TRUE(efeplan::et1(m.sensor, m.R, x, S, j1).ok());
    ASSERT_TRUE(efeplan::et2(m.sensor, m.R, x, S, j2).ok());
    EXPECT_EQ(max_abs(Eigen::MatrixXd(j1.C - m.R)), 0.0);
    ASSERT_TRUE(efeplan::ambiguity(j1.C, a1[i]).ok());
    ASSERT_TRUE(efeplan::ambiguity(j2.C, a2[i]).ok());
  }
  EXPECT_EQ(a1[0], a1[1]);
  EXPECT_GT(a2[0] - a2[1], 0.1);  // nearer the station: more ambiguous
}

INSTANTIATE_TEST_SUITE_P(Registry, EveryApproximation,
                         ::testing::ValuesIn(plugin_test::approximation_names()));
