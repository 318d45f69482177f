// Gaussian approximations of the joint p(x, y): ET1 (Eq. taylor1), ET2
// (Eq. taylor2) and the unscented transform (Eqs. ut_spoints-ut-sigma-gamma),
// Lemma 1's ambiguity, Theorems 1 and 2, the UT's ambiguity from its
// definition (reported, not asserted as Theorem 3), moments against Monte
// Carlo, derivatives of the moments against finite differences, and the
// Gaussian KL divergence of the risk.
#include "test_support.hpp"  // first: see the note on -Wnull-dereference

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <limits>
#include <sstream>
#include <vector>

#include "efeplan/approximation.hpp"
#include "efeplan/linalg.hpp"

namespace efeplan_test {
namespace {

using efeplan::Approximation;
using efeplan::Code;
using efeplan::JointGaussian;
using efeplan::Sensor;
using efeplan::UtParams;
using efeplan::Vec2;

const double kLn2PiE = std::log(2 * kPi) + 1.0;

std::vector<std::pair<const char*, Sensor>> sensors() {
  return {{"range_bearing", Sensor::range_bearing(Vec2(0.0, 0.0))},
          {"range", Sensor::range(Vec2(0.5, -1.0))},
          {"bearing", Sensor::bearing(Vec2(-0.3, 0.2))},
          {"beacons", Sensor::beacons({Vec2(0, 0), Vec2(2.0, 1.0), Vec2(-1.0, 2.5)})},
          {"position", Sensor::position()}};
}

UtParams ut_params(double alpha, UtParams::Sqrt sqrt, double beta = 2.0, double kappa = 0.0) {
  UtParams u;
  u.alpha = alpha;
  u.beta = beta;
  u.kappa = kappa;
  u.sqrt = sqrt;
  return u;
}

const char* sqrt_name(UtParams::Sqrt s) {
  return s == UtParams::Sqrt::kSymmetric ? "symmetric" : "cholesky";
}

// A random state at distance [rmin, rmax] from the sensor's first station
// (and at least rmin from every station), with random velocities.
Vec random_state(const RefSensor& ref, int dx, double rmin, double rmax, TestRng& rng) {
  for (;;) {
    Vec m = rng.normal_vec(dx);
    const Vec2 c = ref.stations.empty() ? Vec2::Zero() : ref.stations[0];
    m.head<2>() = on_circle(c, rng.uniform(rmin, rmax), rng.uniform(-kPi, kPi));
    if (ref.nearest(m.head<2>()) >= rmin) return m;
  }
}

JointGaussian approx_ok(const Sensor& s, const Mat& R, const Vec& m, const Mat& S, Approximation a,
                        const UtParams& ut) {
  JointGaussian j;
  const efeplan::Status st = efeplan::approximate(s, om(R), sv(m), sm(S), a, ut, j);
  EXPECT_TRUE(st.ok()) << st.message;
  return j;
}

double amb_from_definition(const JointGaussian& j, const Mat& S) {
  efeplan::ObsMat C;
  EXPECT_TRUE(efeplan::conditional_from_definition(j, sm(S), C).ok());
  double v = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(efeplan::ambiguity(C, v).ok());
  return v;
}

double amb_closed(const JointGaussian& j) {
  double v = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(efeplan::ambiguity(j.C, v).ok());
  return v;
}

// ------------------------------------------------------------------ Theorem 1

TEST(Theorem1, Et1AmbiguityIsTheConstantOfR) {
  TestRng rng(101);
  double worst = 0;
  int n = 0;
  for (const auto& [name, sensor] : sensors()) {
    const RefSensor ref = RefSensor::from(sensor);
    const int dy = ref.dim();
    for (int dx : {2, 4, 6}) {
      for (int trial = 0; trial < 40; ++trial) {
        const Vec m = random_state(ref, dx, 0.2, 5.0, rng);
        const Mat S = random_spd(dx, 1e-3, 5.0, rng);
        const Mat R = random_spd(dy, 1e-7, 1e-2, rng);
        const JointGaussian j = approx_ok(sensor, R, m, S, Approximation::kET1, UtParams{});
        // Theorem 1: (D_y/2) ln(2 pi e) + (1/2) ln|R|
        const double expected = 0.5 * dy * kLn2PiE + 0.5 * std::log(R.determinant());
        const double from_def = amb_from_definition(j, S);
        EXPECT_NEAR(from_def, expected, 1e-6) << name << " dx " << dx;
        EXPECT_NEAR(amb_closed(j), expected, 1e-9) << name;
        worst = std::max(worst, std::abs(from_def - expected));
        // The joint itself is Eq. (taylor1).
        const RefJoint<double> r = ref_taylor(ref, R, m, S, false);
        EXPECT_LE(obs_diff(Vec(j.mu), r.mu, ref.angles()).norm(),
                  1e-13 * std::max(1.0, r.mu.norm()));
        EXPECT_LE(rel_err(Mat(j.Sigma), r.Sigma), 1e-12) << name;
        EXPECT_LE(rel_err(Mat(j.Gamma), r.Gamma), 1e-12) << name;
        EXPECT_LE(rel_err(Mat(j.C), R), 1e-12) << name;
        ++n;
      }
    }
  }
  std::cout << "[Theorem 1] " << n
            << " random states: max |ambiguity(definition) - constant| = " << worst << "\n";
  RecordProperty("theorem1_max_abs_err", fmt(worst));
}

// ------------------------------------------------------------------ Theorem 2

TEST(Theorem2, Et2AmbiguityMatchesItsClosedFormWithHandHessians) {
  TestRng rng(102);
  double worst = 0;
  for (const auto& [name, sensor] : sensors()) {
    const RefSensor ref = RefSensor::from(sensor);
    const int dy = ref.dim();
    for (int dx : {2, 4}) {
      for (int trial = 0; trial < 40; ++trial) {
        const Vec m = random_state(ref, dx, 0.2, 5.0, rng);
        const Mat S = random_spd(dx, 1e-3, 2.0, rng);
        const Mat R = random_spd(dy, 1e-7, 1e-2, rng);
        const JointGaussian j = approx_ok(sensor, R, m, S, Approximation::kET2, UtParams{});
        // Theorem 2: (D_y/2) ln(2 pi e) + (1/2) ln|(1/2)[tr(H_i S H_j S)]_ij + R|, with the
        // Hessians written out by hand (test_support.hpp) and padded to the full state.
        const auto H2 = ref.hessians(m.head<2>());
        Mat M = R;
        for (int a = 0; a < dy; ++a) {
          for (int b = 0; b < dy; ++b) {
            Mat Ha = Mat::Zero(dx, dx), Hb = Mat::Zero(dx, dx);
            Ha.topLeftCorner(2, 2) = H2[static_cast<size_t>(a)];
            Hb.topLeftCorner(2, 2) = H2[static_cast<size_t>(b)];
            M(a, b) += 0.5 * (Ha * S * Hb * S).trace();
          }
        }
        const double expected = 0.5 * dy * kLn2PiE + 0.5 * std::log(M.determinant());
        const double from_def = amb_from_definition(j, S);
        EXPECT_NEAR(from_def, expected, 1e-6) << name << " dx " << dx << " at " << m.transpose();
        EXPECT_NEAR(amb_closed(j), expected, 1e-9) << name;
        worst = std::max(worst, std::abs(from_def - expected));
        const RefJoint<double> r = ref_taylor(ref, R, m, S, true);
        EXPECT_LE(obs_diff(Vec(j.mu), r.mu, ref.angles()).norm(),
                  1e-12 * std::max(1.0, r.mu.norm()));
        EXPECT_LE(rel_err(Mat(j.Sigma), r.Sigma), 1e-12) << name;
        EXPECT_LE(rel_err(Mat(j.Gamma), r.Gamma), 1e-12) << name;
      }
    }
  }
  std::cout << "[Theorem 2] max |ambiguity(definition) - closed form| = " << worst << "\n";
  RecordProperty("theorem2_max_abs_err", fmt(worst));
}

// ------------------------------------------------------------------ UT

struct UtCase {
  double alpha;
  UtParams::Sqrt sqrt;
};
std::vector<UtCase> ut_cases() {
  std::vector<UtCase> out;
  for (double a : {1e-3, 0.5, 1.0})
    for (auto s : {UtParams::Sqrt::kSymmetric, UtParams::Sqrt::kCholesky}) out.push_back({a, s});
  return out;
}

TEST(Unscented, JointMatchesNaiveSigmaPointSums) {
  TestRng rng(103);
  int compared = 0;
  double worst_amb = 0;
  for (const auto& [name, sensor] : sensors()) {
    const RefSensor ref = RefSensor::from(sensor);
    const int dy = ref.dim();
    for (const UtCase& uc : ut_cases()) {
      const UtParams ut = ut_params(uc.alpha, uc.sqrt);
      for (int trial = 0; trial < 30; ++trial) {
        const int dx = trial % 2 == 0 ? 4 : 3;
        const Vec m = random_state(ref, dx, 0.3, 3.0, rng);
        Mat S = random_spd(dx, 1e-4, 0.5, rng);
        // Keep the sigma points well away from the stations.
        const double ratio = ut_offset_ratio(ref, m, S, uc.alpha, 0.0);
        if (ratio > 0.4) S *= (0.4 / ratio) * (0.4 / ratio);
        const Mat R =
            trial % 3 == 0 ? Mat(1e-6 * Mat::Identity(dy, dy)) : random_spd(dy, 1e-7, 1e-3, rng);
        const JointGaussian j = approx_ok(sensor, R, m, S, Approximation::kUT, ut);
        const RefJoint<double> r = ref_unscented_d(ref, R, m, S, uc.alpha, 2.0, 0.0,
                                                   uc.sqrt == UtParams::Sqrt::kSymmetric);
        const std::string where = std::string(name) + " alpha " + fmt(uc.alpha) + " " +
                                  sqrt_name(uc.sqrt) + " dx " + std::to_string(dx);
        const Vec g0 = ref.g(Vec2(m.head<2>()));
        const UtRounding lr =
            ut_rounding(ut, dx, g0.norm(), obs_diff(r.mu, g0, ref.angles()).norm());
        EXPECT_LE(obs_diff(Vec(j.mu), r.mu, ref.angles()).norm(),
                  1e-12 * std::max(1.0, r.mu.norm()) + lr.mu)
            << where;
        EXPECT_LE((Mat(j.Sigma) - r.Sigma).norm(),
                  1e-9 * r.Sigma.norm() + lr.cov + 10 * dy * r.rounding)
            << where;
        EXPECT_LE(rel_err(Mat(j.Gamma), r.Gamma, 1e-300), 1e-9) << where;
        // The header's closed form of C against C from the definition.
        EXPECT_LE((Mat(j.C) - r.C).norm(), 1e-9 * r.C.norm() + lr.cov + 10 * dy * r.rounding)
            << where << "\nlib C\n"
            << Mat(j.C) << "\nref C\n"
            << r.C;
        efeplan::ObsMat Cdef;
        ASSERT_TRUE(efeplan::conditional_from_definition(j, sm(S), Cdef).ok());
        EXPECT_LE(rel_err(Mat(Cdef), r.C), 1e-6) << where;
        const double a_lib = amb_closed(j), a_ref = ref_ambiguity(r.C);
        EXPECT_NEAR(a_lib, a_ref, ambiguity_tolerance(r.C, r.rounding + lr.cov, 1e-6)) << where;
        worst_amb = std::max(worst_amb, std::abs(a_lib - a_ref));
        ++compared;
      }
    }
  }
  std::cout << "[UT] " << compared
            << " cases: max |ambiguity(lib) - ambiguity(naive UT)| = " << worst_amb << "\n";
  RecordProperty("ut_max_abs_ambiguity_err", fmt(worst_amb));
}

// The header's closed form C = R + (beta - alpha^2) s s^T + (1/c) sum_k a_k a_k^T,
// evaluated from naive sigma points in long double, equals the definition
// Sigma - Gamma^T S^-1 Gamma; and the library agrees, for the range sensor at
// alpha = 1e-3 where the textbook weights are of size 1e6.
TEST(Unscented, ClosedFormOfConditionalCovarianceOnRangeAtSmallAlpha) {
  TestRng rng(104);
  const Sensor sensor = Sensor::range(Vec2(0.0, 0.0));
  const RefSensor ref = RefSensor::from(sensor);
  for (auto sq : {UtParams::Sqrt::kSymmetric, UtParams::Sqrt::kCholesky}) {
    for (int trial = 0; trial < 25; ++trial) {
      const int dx = 4;
      const Vec m = random_state(ref, dx, 0.3, 3.0, rng);
      const Mat S = random_spd(dx, 1e-3, 1.0, rng);
      const Mat R = Mat::Identity(1, 1) * 1e-6;
      const LD alpha = 1e-3L, beta = 2.0L, kappa = 0.0L;
      const RefJoint<LD> r = ref_unscented<LD>(ref, R.cast<LD>(), m.cast<LD>(), S.cast<LD>(), alpha,
                                               beta, kappa, sq == UtParams::Sqrt::kSymmetric);
      // The closed form from half sums of sigma-point deviations.
      const LD c = alpha * alpha * (dx + kappa);
      MatT<LD> L;
      if (sq == UtParams::Sqrt::kSymmetric) {
        Eigen::SelfAdjointEigenSolver<MatT<LD>> es(S.cast<LD>());
        L = es.eigenvectors() * es.eigenvalues().cwiseSqrt().asDiagonal() *
            es.eigenvectors().transpose();
      } else {
        L = Eigen::LLT<MatT<LD>>(S.cast<LD>()).matrixL();
      }
      const VecT<LD> g0 = ref.g<LD>(m(0), m(1));
      VecT<LD> s = VecT<LD>::Zero(1);
      MatT<LD> Asum = MatT<LD>::Zero(1, 1);
      for (int k = 0; k < dx; ++k) {
        const VecT<LD> xp = m.cast<LD>() + std::sqrt(c) * L.col(k),
                       xm = m.cast<LD>() - std::sqrt(c) * L.col(k);
        const VecT<LD> a = (ref.g<LD>(xp(0), xp(1)) - g0 + ref.g<LD>(xm(0), xm(1)) - g0) / 2;
        s += a / c;
        Asum += a * a.transpose();
      }
      const MatT<LD> Cform = R.cast<LD>() + (beta - alpha * alpha) * s * s.transpose() + Asum / c;
      EXPECT_LE(static_cast<double>(std::abs(Cform(0, 0) - r.C(0, 0)) / std::abs(r.C(0, 0))), 1e-7)
          << "closed form vs definition, naive";
      const JointGaussian j = approx_ok(sensor, R, m, S, Approximation::kUT, ut_params(1e-3, sq));
      const UtRounding lr = ut_rounding(ut_params(1e-3, sq), dx, static_cast<double>(g0.norm()),
                                        static_cast<double>(s.norm()));
      EXPECT_LE(std::abs(j.C(0, 0) - static_cast<double>(r.C(0, 0))),
                1e-9 * static_cast<double>(r.C(0, 0)) + lr.cov)
          << sqrt_name(sq) << " lib C " << j.C(0, 0) << " naive " << static_cast<double>(r.C(0, 0));
      // s = mu - g(m) tends to (1/2) tr(H S), ET2's mean correction, as alpha -> 0.
      const auto H = ref.hessians(m.head<2>());
      const double half_trHS = 0.5 * (H[0] * S.topLeftCorner(2, 2)).trace();
      EXPECT_NEAR(static_cast<double>(s(0)), half_trHS, 1e-5 * std::max(1.0, std::abs(half_trHS)));
    }
  }
}

struct Range {
  double lo = std::numeric_limits<double>::infinity();
  double hi = -std::numeric_limits<double>::infinity();
  void add(double v) {
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
};

// Theorem 3 claims that the UT's ambiguity is (D_y/2) ln(2 pi e) + (1/2) ln|R|
// everywhere. The test only asserts that the library's value equals the one
// computed from the definition (naive sigma points, explicit inverse) and
// prints what the value does over positions at 0.3 .. 3 from the station.
TEST(Unscented, AmbiguityAcrossStatesFromItsDefinition) {
  const Sensor sensor = Sensor::range_bearing(Vec2(0.0, 0.0));
  const RefSensor ref = RefSensor::from(sensor);
  const int dx = 4;
  const Mat R = Mat::Identity(2, 2) * 1e-6;
  const double theorem = kLn2PiE + 0.5 * std::log(R.determinant());
  std::vector<Vec> states;
  for (double r : {0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0}) {
    for (int a = 0; a < 8; ++a) {
      Vec m = Vec::Zero(dx);
      m.head<2>() = on_circle(Vec2::Zero(), r, a * kPi / 4 + 0.1);
      m(2) = 0.2;
      m(3) = -0.1;
      states.push_back(m);
    }
  }
  struct Config {
    std::string label;
    Approximation approx;
    UtParams ut;
    double s;  // S = s I, or (s < 0) the anisotropic S below
  };
  // Anisotropic, with position-velocity correlation: the symmetric and
  // Cholesky roots differ (for S = s I they coincide).
  Mat S_aniso(4, 4);
  S_aniso << 1.0, 0.6, 0.3, 0.0, 0.6, 2.0, 0.0, -0.4, 0.3, 0.0, 1.5, 0.2, 0.0, -0.4, 0.2, 1.0;
  S_aniso *= 0.004;
  std::vector<Config> configs;
  for (double s : {0.01, 1.0, -1.0}) {
    configs.push_back({"ET1", Approximation::kET1, UtParams{}, s});
    configs.push_back({"ET2", Approximation::kET2, UtParams{}, s});
    for (const UtCase& uc : ut_cases()) {
      // With S = I the alpha = 0.5 and 1 sigma points pass the station for
      // r < 1; those are reported for S = 0.01 I only.
      if (s > 0.5 && uc.alpha > 0.01) continue;
      configs.push_back({std::string("UT a=") + fmt(uc.alpha) + " b=2 " + sqrt_name(uc.sqrt),
                         Approximation::kUT, ut_params(uc.alpha, uc.sqrt), s});
    }
    for (double a : {1e-3, 0.5, 1.0}) {
      if (s > 0.5 && a > 0.01) continue;
      configs.push_back({std::string("UT a=") + fmt(a) + " b=a^2 symmetric", Approximation::kUT,
                         ut_params(a, UtParams::Sqrt::kSymmetric, a * a), s});
    }
  }
  std::ostringstream table;
  table
      << "[UT ambiguity] range-bearing at the origin, R = 1e-6 I, positions at 0.3..3 "
         "(56 states); S = s I or aniso = 0.004 [1 .6 .3 0; .6 2 0 -.4; .3 0 1.5 .2; 0 -.4 .2 1]\n"
         "  Theorem 3 value: "
      << std::setprecision(8) << theorem << "\n";
  for (const Config& cfg : configs) {
    const Mat S = cfg.s > 0 ? Mat(cfg.s * Mat::Identity(dx, dx)) : S_aniso;
    Range lib_range;
    double worst = 0, worst_tol = 0;
    for (const Vec& m : states) {
      const JointGaussian j = approx_ok(sensor, R, m, S, cfg.approx, cfg.ut);
      const RefJoint<double> r = ref_joint(ref, R, m, S, cfg.approx, cfg.ut);
      const double a_lib = amb_closed(j);
      const double a_ref = ref_ambiguity(r.C);
      const double tol = ambiguity_tolerance(r.C, r.rounding, 1e-6);
      worst_tol = std::max(worst_tol, tol);
      EXPECT_NEAR(a_lib, a_ref, tol)
          << cfg.label << " S=" << cfg.s << " at " << m.head<2>().transpose();
      worst = std::max(worst, std::abs(a_lib - a_ref));
      lib_range.add(a_lib);
    }
    table << "  S=" << std::setw(5) << (cfg.s > 0 ? fmt(cfg.s) : std::string("aniso")) << "  "
          << std::left << std::setw(30) << cfg.label << std::right << " min " << std::setw(12)
          << lib_range.lo << " max " << std::setw(12) << lib_range.hi << " range " << std::setw(12)
          << lib_range.hi - lib_range.lo << "  (max |lib - naive| " << std::setprecision(2) << worst
          << ", tol " << worst_tol << std::setprecision(8) << ")\n";
    const std::string key = cfg.label + " S=" + (cfg.s > 0 ? fmt(cfg.s) : std::string("aniso"));
    RecordProperty(key + " min", fmt(lib_range.lo, 10));
    RecordProperty(key + " max", fmt(lib_range.hi, 10));
  }
  std::cout << table.str();
}

// Bearings near +-pi: the UT must average the sigma points as angles.
TEST(Unscented, MeanOfAnAngleNearPiDoesNotAverageToZero) {
  const Sensor sensor = Sensor::range_bearing(Vec2(0.0, 0.0));
  const RefSensor ref = RefSensor::from(sensor);
  const Mat R = Mat::Identity(2, 2) * 1e-6;
  TestRng rng(105);
  for (double x2 : {0.0, 1e-4, -1e-4, 0.05, -0.05}) {
    for (const UtCase& uc : ut_cases()) {
      Vec m(4);
      m << -1.5, x2, 0.1, 0.0;
      const Mat S = random_spd(4, 1e-3, 0.02, rng);
      const JointGaussian j =
          approx_ok(sensor, R, m, S, Approximation::kUT, ut_params(uc.alpha, uc.sqrt));
      const RefJoint<double> r =
          ref_unscented_d(ref, R, m, S, uc.alpha, 2.0, 0.0, uc.sqrt == UtParams::Sqrt::kSymmetric);
      EXPECT_LT(std::abs(wrap(j.mu(1) - kPi)), 0.1) << "alpha " << uc.alpha << " x2 " << x2;
      EXPECT_GT(j.mu(1), -kPi);
      EXPECT_LE(j.mu(1), kPi);
      const Vec g0 = ref.g(Vec2(m.head<2>()));
      const UtRounding lr = ut_rounding(ut_params(uc.alpha, uc.sqrt), 4, g0.norm(),
                                        obs_diff(r.mu, g0, ref.angles()).norm());
      EXPECT_LT(std::abs(wrap(j.mu(1) - r.mu(1))), 1e-12 + lr.mu);
      EXPECT_LT(j.Sigma(1, 1), 0.1) << "bearing variance " << j.Sigma(1, 1);
      EXPECT_LE((Mat(j.Sigma) - r.Sigma).norm(), 1e-9 * r.Sigma.norm() + lr.cov + 20 * r.rounding);
    }
    // ET2's mean is wrapped too.
    Vec m(4);
    m << -1.5, x2, 0.1, 0.0;
    const Mat S = Mat::Identity(4, 4) * 0.01;
    const JointGaussian j2 = approx_ok(sensor, R, m, S, Approximation::kET2, UtParams{});
    EXPECT_GT(j2.mu(1), -kPi);
    EXPECT_LE(j2.mu(1), kPi);
    EXPECT_LT(std::abs(wrap(j2.mu(1) - ref_taylor(ref, R, m, S, true).mu(1))), 1e-12);
  }
}

// ------------------------------------------------------------------ linear sensor

TEST(LinearSensor, AllApproximationsAreExact) {
  TestRng rng(106);
  const Sensor sensor = Sensor::position();
  for (int trial = 0; trial < 30; ++trial) {
    const int dx = 4;
    const Vec m = rng.normal_vec(dx);
    const Mat S = random_spd(dx, 1e-3, 3.0, rng);
    const Mat R = random_spd(2, 1e-4, 1.0, rng);
    Mat H = Mat::Zero(2, dx);
    H(0, 0) = H(1, 1) = 1.0;
    const Vec mu = H * m;
    const Mat Sigma = H * S * H.transpose() + R, Gamma = S * H.transpose();
    std::vector<std::pair<Approximation, UtParams>> cases = {{Approximation::kET1, UtParams{}},
                                                             {Approximation::kET2, UtParams{}}};
    for (const UtCase& uc : ut_cases())
      cases.push_back({Approximation::kUT, ut_params(uc.alpha, uc.sqrt)});
    for (const auto& [a, ut] : cases) {
      const JointGaussian j = approx_ok(sensor, R, m, S, a, ut);
      EXPECT_LE((Vec(j.mu) - mu).norm(), 1e-12 * (1 + mu.norm())) << efeplan::approximation_name(a);
      EXPECT_LE(rel_err(Mat(j.Sigma), Sigma), 1e-10) << efeplan::approximation_name(a) << ut.alpha;
      EXPECT_LE(rel_err(Mat(j.Gamma), Gamma), 1e-10) << efeplan::approximation_name(a) << ut.alpha;
      EXPECT_LE(rel_err(Mat(j.C), R), 1e-9) << efeplan::approximation_name(a) << ut.alpha;
    }
  }
}

// ------------------------------------------------------------------ Monte Carlo moments

struct McMoments {
  Vec mean, mean_se;
  Mat cov, cov_se;      // of g(x)
  Mat cross, cross_se;  // Cov[x, g(x)], D_x x D_y
};

// Moments of y = g(x), x ~ N(m, S), from n samples (fixed seed), with the
// standard error of every entry.
McMoments monte_carlo(const RefSensor& ref, const Vec& m, const Mat& S, int n, uint64_t seed) {
  const int dx = static_cast<int>(m.size()), dy = ref.dim();
  std::mt19937_64 gen(seed);
  std::normal_distribution<double> N01;
  const Mat L = Eigen::LLT<Mat>(S).matrixL();
  Mat X(dx, n), Y(dy, n);
  Vec z(dx);
  const auto angle = ref.angles();
  const Vec y0 = ref.g(m.head<2>());
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < dx; ++k) z(k) = N01(gen);
    X.col(i) = m + L * z;
    Y.col(i) = ref.g<double>(X(0, i), X(1, i));
    for (int r = 0; r < dy; ++r)
      if (angle[static_cast<size_t>(r)]) Y(r, i) = y0(r) + wrap(Y(r, i) - y0(r));
  }
  McMoments out;
  const double nn = n;
  out.mean = Y.rowwise().mean();
  const Vec xm = X.rowwise().mean();
  const Mat Yc = Y.colwise() - out.mean, Xc = X.colwise() - xm;
  out.mean_se = (Yc.array().square().rowwise().sum() / (nn - 1)).sqrt() / std::sqrt(nn);
  out.cov.resize(dy, dy);
  out.cov_se.resize(dy, dy);
  out.cross.resize(dx, dy);
  out.cross_se.resize(dx, dy);
  auto moment = [&](const Eigen::ArrayXd& prod, double& val, double& se) {
    val = prod.sum() / (nn - 1);
    const double mp = prod.mean();
    se = std::sqrt((prod - mp).square().sum() / (nn - 1) / nn);
  };
  for (int a = 0; a < dy; ++a) {
    for (int b = 0; b < dy; ++b) {
      const Eigen::ArrayXd prod = Yc.row(a).array() * Yc.row(b).array();
      moment(prod, out.cov(a, b), out.cov_se(a, b));
    }
    for (int k = 0; k < dx; ++k) {
      const Eigen::ArrayXd prod = Xc.row(k).array() * Yc.row(a).array();
      moment(prod, out.cross(k, a), out.cross_se(k, a));
    }
  }
  return out;
}

// Largest |a - b| / se over entries (angles of a vector wrapped).
double max_z(const Mat& a, const Mat& b, const Mat& se) {
  return ((a - b).array().abs() / se.array()).maxCoeff();
}

Mat mc_covariance(double sigma) {
  // Correlated position, and velocity correlated with position.
  Mat S(4, 4);
  S << 1.0, 0.6, 0.3, 0.0, 0.6, 2.0, 0.0, -0.4, 0.3, 0.0, 1.5, 0.2, 0.0, -0.4, 0.2, 1.0;
  return sigma * sigma * S;
}

TEST(MonteCarlo, Et2MomentsMatchSamplesWhereEt1MeanDoesNot) {
  const Sensor sensor = Sensor::range_bearing(Vec2(0.0, 0.0));
  const RefSensor ref = RefSensor::from(sensor);
  const Mat R = Mat::Identity(2, 2) * 1e-12;
  const int n = 1000000;
  for (const Vec2& p : {Vec2(0.8, 0.6), Vec2(-0.5, 1.2)}) {
    Vec m(4);
    m << p, 0.3, -0.2;
    const double r = p.norm();
    const Mat S = mc_covariance(0.02 * r);
    const McMoments mc = monte_carlo(ref, m, S, n, 7);
    const JointGaussian j2 = approx_ok(sensor, R, m, S, Approximation::kET2, UtParams{});
    const double zmu = max_z(obs_diff(Vec(j2.mu), mc.mean, ref.angles()), Vec::Zero(2), mc.mean_se);
    const double zcov = max_z(Mat(j2.Sigma) - R, mc.cov, mc.cov_se);
    const double zcross = max_z(Mat(j2.Gamma), mc.cross, mc.cross_se);
    EXPECT_LT(zmu, 5.0) << "ET2 mean at " << p.transpose();
    EXPECT_LT(zcov, 5.0) << "ET2 covariance at " << p.transpose();
    EXPECT_LT(zcross, 5.0) << "ET2 cross-covariance at " << p.transpose();
    // Power check: ET1's mean g(m) misses the (1/2) tr(H S) term, which at
    // this covariance is several standard errors (hand Hessian), so the same
    // 5-sigma test rejects ET1's range mean.
    const JointGaussian j1 = approx_ok(sensor, R, m, S, Approximation::kET1, UtParams{});
    const double bias = 0.5 * (ref.hessians(p)[0] * S.topLeftCorner(2, 2)).trace();
    ASSERT_GT(bias / mc.mean_se(0), 6.0) << "the configuration has no power";
    const double z1 = std::abs(j1.mu(0) - mc.mean(0)) / mc.mean_se(0);
    EXPECT_GT(z1, 5.0) << "ET1 range mean should be detectably biased";
    std::cout << "[MC sigma/r=0.02 at " << p.transpose() << "] ET2 max z: mean " << zmu << ", cov "
              << zcov << ", Gamma " << zcross << "; ET1 range-mean z " << z1
              << " (expected bias/SE " << bias / mc.mean_se(0) << ")\n";
  }
}

TEST(MonteCarlo, AllApproximationsMatchSamplesForSmallCovariance) {
  const Mat R = Mat::Identity(2, 2) * 1e-12;
  const int n = 1000000;
  for (const Sensor& sensor :
       {Sensor::range_bearing(Vec2(0.0, 0.0)), Sensor::range_bearing(Vec2(0.4, -0.3))}) {
    const RefSensor ref = RefSensor::from(sensor);
    Vec m(4);
    m << 0.9, 0.5, -0.1, 0.2;
    const double r = ref.nearest(m.head<2>());
    const Mat S = mc_covariance(5e-4 * r);
    const McMoments mc = monte_carlo(ref, m, S, n, 8);
    std::vector<std::pair<Approximation, UtParams>> cases = {{Approximation::kET1, UtParams{}},
                                                             {Approximation::kET2, UtParams{}}};
    for (const UtCase& uc : ut_cases())
      cases.push_back({Approximation::kUT, ut_params(uc.alpha, uc.sqrt)});
    for (const auto& [a, ut] : cases) {
      const JointGaussian j = approx_ok(sensor, R, m, S, a, ut);
      const std::string label = std::string(efeplan::approximation_name(a)) + " alpha " +
                                fmt(ut.alpha) + " " + sqrt_name(ut.sqrt);
      const double zmu =
          max_z(obs_diff(Vec(j.mu), mc.mean, ref.angles()), Vec::Zero(2), mc.mean_se);
      const double zcov = max_z(Mat(j.Sigma) - R, mc.cov, mc.cov_se);
      const double zcross = max_z(Mat(j.Gamma), mc.cross, mc.cross_se);
      EXPECT_LT(zmu, 5.0) << label;
      EXPECT_LT(zcov, 5.0) << label;
      EXPECT_LT(zcross, 5.0) << label;
      std::cout << "[MC sigma/r=5e-4] " << label << ": max z mean " << zmu << ", cov " << zcov
                << ", Gamma " << zcross << "\n";
    }
  }
}

// ------------------------------------------------------------------ derivatives of the moments

TEST(ObservationMoments, ValuesMatchTheJointAndDerivativesMatchCentralDifferences) {
  TestRng rng(107);
  double worst = 0;
  int noisy = 0;
  std::string worst_where;
  for (const auto& [name, sensor] : sensors()) {
    const RefSensor ref = RefSensor::from(sensor);
    const int dy = ref.dim();
    const auto angle = ref.angles();
    std::vector<std::pair<Approximation, UtParams>> cases = {{Approximation::kET1, UtParams{}},
                                                             {Approximation::kET2, UtParams{}}};
    for (const UtCase& uc : ut_cases())
      cases.push_back({Approximation::kUT, ut_params(uc.alpha, uc.sqrt)});
    for (const auto& [a, ut] : cases) {
      for (int trial = 0; trial < 14; ++trial) {
        const int dx = 4;
        Vec m;
        Mat S;
        const Vec2 c = ref.stations.empty() ? Vec2(0.2, 0.1) : ref.stations[0];
        if (trial < 2) {  // identity-like: unit offsets, S = I (scaled for the UT)
          m = Vec::Zero(dx);
          m.head<2>() = c + (trial == 0 ? Vec2(1, 0) : Vec2(0, 1));
          S = Mat::Identity(dx, dx);
        } else if (trial < 4) {  // small: close to the station, small covariance
          m = rng.normal_vec(dx);
          m.head<2>() = on_circle(c, 0.05, rng.uniform(-kPi, kPi));
          S = random_spd(dx, 1e-6, 1e-4, rng);
        } else {
          m = random_state(ref, dx, 0.3, 4.0, rng);
          S = random_spd(dx, 1e-3, 1.0, rng);
        }
        if (ref.nearest(m.head<2>()) < 0.04) continue;
        if (a == Approximation::kUT && !ref.stations.empty()) {
          const double ratio = ut_offset_ratio(ref, m, S, ut.alpha, ut.kappa);
          if (ratio > 0.4) S *= (0.4 / ratio) * (0.4 / ratio);
        }
        const Mat R = random_spd(dy, 1e-6, 1e-3, rng);
        efeplan::CovarianceContext ctx;
        ASSERT_TRUE(efeplan::make_covariance_context(sensor, sm(S), a, ut, ctx).ok());
        const Vec2 p = m.head<2>();
        efeplan::ObsMoments mom;
        ASSERT_TRUE(efeplan::observation_moments(sensor, om(R), a, ut, p, ctx, true, mom).ok());
        // Values: the same as the full joint, and as the reference.
        const RefJoint<double> rj = ref_joint(ref, R, m, S, a, ut);
        const std::string where = std::string(name) + " " + efeplan::approximation_name(a) +
                                  " alpha " + fmt(ut.alpha) + " " + sqrt_name(ut.sqrt) + " trial " +
                                  std::to_string(trial);
        const Vec g0 = ref.g(p);
        UtRounding lr;
        if (a == Approximation::kUT)
          lr = ut_rounding(ut, dx, g0.norm(), obs_diff(rj.mu, g0, angle).norm());
        EXPECT_LE(obs_diff(Vec(mom.mu), rj.mu, angle).norm(),
                  1e-12 * std::max(1.0, rj.mu.norm()) + lr.mu)
            << where;
        EXPECT_LE((Mat(mom.Sigma) - rj.Sigma).norm(),
                  1e-9 * rj.Sigma.norm() + lr.cov + 20 * rj.rounding)
            << where;
        EXPECT_LE((Mat(mom.C) - rj.C).norm(), 1e-9 * rj.C.norm() + lr.cov + 20 * rj.rounding)
            << where;
        if (a == Approximation::kUT) {
          // The sigma points' offsets sqrt(c) L_k in the position, from the same root.
          const Mat L = ctx.L;
          EXPECT_LE((L * L.transpose() - S).norm(), 1e-12 * S.norm());
          const double sc = std::sqrt(ut.alpha * ut.alpha * (dx + ut.kappa));
          for (int k = 0; k < dx; ++k) {
            const Vec2 o = sc * L.col(k).head<2>();
            EXPECT_LE((Vec(ctx.offsets.col(k)) - Vec(o)).norm(), 1e-15 * std::max(1.0, o.norm()))
                << where;
          }
        }
        // Central differences in p of mu (unwrapped), Sigma and C.
        const double h = 2e-4 * std::min(1.0, ref.nearest(p));
        const Vec base = Vec(mom.mu);
        auto moments_at = [&](const Vec2& q) {
          efeplan::ObsMoments mq;
          EXPECT_TRUE(efeplan::observation_moments(sensor, om(R), a, ut, q, ctx, false, mq).ok());
          Vec v(dy + 2 * dy * dy);
          Vec mu = Vec(mq.mu);
          for (int i = 0; i < dy; ++i)
            if (angle[static_cast<size_t>(i)]) mu(i) = base(i) + wrap(mu(i) - base(i));
          v << mu, flatten(Mat(mq.Sigma)), flatten(Mat(mq.C));
          return v;
        };
        Mat fd_mu(dy, 2), lib_mu(dy, 2), fd_S(dy * dy, 2), lib_S(dy * dy, 2), fd_C(dy * dy, 2),
            lib_C(dy * dy, 2);
        for (int k = 0; k < 2; ++k) {
          const Vec2 e = Vec2::Unit(k);
          const Vec d = central_diff([&](double t) { return moments_at(p + t * e); }, h);
          fd_mu.col(k) = d.head(dy);
          fd_S.col(k) = d.segment(dy, dy * dy);
          fd_C.col(k) = d.tail(dy * dy);
          lib_mu.col(k) = Vec(mom.dmu[static_cast<size_t>(k)]);
          lib_S.col(k) = flatten(Mat(mom.dSigma[static_cast<size_t>(k)]));
          lib_C.col(k) = flatten(Mat(mom.dC[static_cast<size_t>(k)]));
        }
        // Allowed error: 1e-6 relative (with a floor at 1e-6 of the natural
        // derivative scale |X| / r) plus what the values' own rounding does to
        // a central difference with step h (noise * 1.5 / h).
        const double r0 = std::min(1.0, ref.nearest(p));
        const double eps = std::numeric_limits<double>::epsilon();
        auto check = [&](const Mat& lib, const Mat& fd, double xnorm, double noise,
                         const char* what) {
          const double allowed =
              1e-6 * std::max(fd.norm(), 1e-6 * xnorm / r0) + 1.5 * (10 * eps * xnorm + noise) / h;
          const double err = (lib - fd).norm() / std::max(fd.norm(), 1e-6 * xnorm / r0);
          EXPECT_LE((lib - fd).norm(), allowed) << where << " d" << what << "\nlib\n"
                                                << lib << "\nfd\n"
                                                << fd;
          // Only well-conditioned cases (rounding allowance below 1e-7 of the
          // derivative) enter the reported maximum relative error.
          const bool well =
              1.5 * (10 * eps * xnorm + noise) / h <= 1e-7 * std::max(fd.norm(), 1e-6 * xnorm / r0);
          if (!well) ++noisy;
          return well ? err : 0.0;
        };
        // Sigma and C are both built from terms of the size of Sigma.
        const double e_mu = check(lib_mu, fd_mu, std::max(1.0, Vec(mom.mu).norm()), lr.mu, "mu");
        const double e_S = check(lib_S, fd_S, Mat(mom.Sigma).norm(), lr.cov, "Sigma");
        const double e_C = check(lib_C, fd_C, Mat(mom.Sigma).norm(), lr.cov, "C");
        const double e = std::max({e_mu, e_S, e_C});
        if (e > worst) {
          worst = e;
          worst_where = where;
        }
      }
    }
  }
  std::cout << "[observation_moments FD] max relative error " << worst << " (" << worst_where
            << "); " << noisy
            << " derivative blocks limited by the values' rounding (UT at small alpha)\n";
  RecordProperty("moments_max_rel_err", fmt(worst));
}

// ------------------------------------------------------------------ square roots, contexts

TEST(Unscented, MatrixSquareRootsAndCovarianceContext) {
  TestRng rng(108);
  for (int trial = 0; trial < 20; ++trial) {
    const int dx = 2 + trial % 5;
    const Mat S = random_spd(dx, 1e-3, 4.0, rng);
    efeplan::StateMat L;
    ASSERT_TRUE(efeplan::matrix_sqrt(sm(S), UtParams::Sqrt::kSymmetric, L).ok());
    const Mat Ls = L;
    EXPECT_LE((Ls - Ls.transpose()).norm(), 1e-12 * Ls.norm());
    EXPECT_LE((Ls * Ls - S).norm(), 1e-12 * S.norm());
    Eigen::SelfAdjointEigenSolver<Mat> es(Ls);
    EXPECT_GT(es.eigenvalues().minCoeff(), 0.0);  // the principal root
    ASSERT_TRUE(efeplan::matrix_sqrt(sm(S), UtParams::Sqrt::kCholesky, L).ok());
    const Mat Lc = L;
    EXPECT_EQ(Mat(Lc.triangularView<Eigen::StrictlyUpper>()).norm(), 0.0);
    EXPECT_GT(Lc.diagonal().minCoeff(), 0.0);
    EXPECT_LE((Lc * Lc.transpose() - S).norm(), 1e-12 * S.norm());
    for (auto sq : {UtParams::Sqrt::kSymmetric, UtParams::Sqrt::kCholesky}) {
      const UtParams ut = ut_params(0.7, sq, 2.0, 1.0);
      efeplan::CovarianceContext ctx;
      ASSERT_TRUE(efeplan::make_covariance_context(Sensor::range_bearing(Vec2::Zero()), sm(S), Approximation::kUT, ut, ctx).ok());
      EXPECT_EQ(ctx.dx, dx);
      EXPECT_NEAR(ctx.c, 0.49 * (dx + 1.0), 1e-14);
      EXPECT_EQ((Mat(ctx.Sss) - S.topLeftCorner(2, 2)).norm(), 0.0);
      const Mat Lx = sq == UtParams::Sqrt::kSymmetric ? Ls : Lc;
      EXPECT_LE((Mat(ctx.offsets) - std::sqrt(ctx.c) * Lx.topRows(2)).norm(), 1e-12);
    }
  }
  // Not positive definite.
  Mat bad = Mat::Identity(3, 3);
  bad(2, 2) = -1e-3;
  efeplan::StateMat L;
  EXPECT_FALSE(efeplan::matrix_sqrt(sm(bad), UtParams::Sqrt::kSymmetric, L).ok());
  EXPECT_FALSE(efeplan::matrix_sqrt(sm(bad), UtParams::Sqrt::kCholesky, L).ok());
  efeplan::CovarianceContext ctx;
  EXPECT_FALSE(efeplan::make_covariance_context(Sensor::range_bearing(Vec2::Zero()), sm(bad), Approximation::kUT, UtParams{}, ctx).ok());
  JointGaussian j;
  Vec m = Vec::Zero(3);
  m(0) = 1.0;
  EXPECT_FALSE(efeplan::approximate(Sensor::range_bearing(Vec2::Zero()), om(Mat::Identity(2, 2)),
                                    sv(m), sm(bad), Approximation::kUT, UtParams{}, j)
                   .ok());
}

TEST(Unscented, ParameterValidation) {
  EXPECT_TRUE(UtParams{}.validate(4).ok());
  EXPECT_NEAR(UtParams{}.c(4), 4e-6, 1e-20);
  EXPECT_FALSE(ut_params(0.0, UtParams::Sqrt::kSymmetric).validate(4).ok());
  EXPECT_FALSE(ut_params(-0.5, UtParams::Sqrt::kSymmetric).validate(4).ok());
  EXPECT_FALSE(ut_params(std::nan(""), UtParams::Sqrt::kSymmetric).validate(4).ok());
  EXPECT_FALSE(ut_params(1.0, UtParams::Sqrt::kSymmetric, 2.0, -4.0).validate(4).ok());
  EXPECT_TRUE(ut_params(1.0, UtParams::Sqrt::kSymmetric, 2.0, -3.0).validate(4).ok());
  EXPECT_FALSE(ut_params(1.0, UtParams::Sqrt::kSymmetric, std::numeric_limits<double>::infinity())
                   .validate(4)
                   .ok());
}

// ------------------------------------------------------------------ ambiguity, conditional

TEST(Lemma1, AmbiguityAndConditionalRejectIndefiniteInput) {
  TestRng rng(109);
  for (int trial = 0; trial < 20; ++trial) {
    const int dy = 1 + trial % 4;
    const Mat C = random_spd(dy, 1e-8, 10.0, rng);
    double v = 0;
    ASSERT_TRUE(efeplan::ambiguity(om(C), v).ok());
    EXPECT_NEAR(v, ref_ambiguity(C), 1e-10 * std::max(1.0, std::abs(v)));
  }
  double v = 0;
  EXPECT_FALSE(efeplan::ambiguity(om(Mat::Zero(2, 2)), v).ok());
  EXPECT_FALSE(efeplan::ambiguity(om((Mat(2, 2) << 1.0, 0.0, 0.0, -1.0).finished()), v).ok());
  Mat nanC = Mat::Identity(2, 2);
  nanC(0, 0) = std::nan("");
  EXPECT_FALSE(efeplan::ambiguity(om(nanC), v).ok());
  JointGaussian j;
  j.Sigma = om(Mat::Identity(2, 2));
  j.Gamma = efeplan::CrossMat(Mat::Zero(3, 2));
  efeplan::ObsMat C;
  EXPECT_FALSE(efeplan::conditional_from_definition(j, sm(-Mat::Identity(3, 3)), C).ok());
  EXPECT_TRUE(efeplan::conditional_from_definition(j, sm(Mat::Identity(3, 3)), C).ok());
  EXPECT_LE((Mat(C) - Mat::Identity(2, 2)).norm(), 1e-15);
}

// ------------------------------------------------------------------ KL divergence (Eq. risk)

TEST(Risk, KlOfADistributionWithItselfIsZero) {
  TestRng rng(110);
  for (int trial = 0; trial < 100; ++trial) {
    const int d = 1 + trial % 6;
    const Vec mu = rng.normal_vec(d) * 3.0;
    const Mat S = random_spd(d, 1e-6, 10.0, rng);
    double v = 1;
    ASSERT_TRUE(efeplan::gaussian_kl(ov(mu), om(S), ov(mu), om(S), 0U, v).ok());
    EXPECT_NEAR(v, 0.0, 1e-10);
  }
}

TEST(Risk, KlIsNonNegativeAndMatchesTheClosedForm) {
  TestRng rng(111);
  double min_kl = std::numeric_limits<double>::infinity();
  for (int trial = 0; trial < 2000; ++trial) {
    const int d = 1 + trial % 6;
    const Vec mu1 = rng.normal_vec(d), mu2 = rng.normal_vec(d);
    const Mat S1 = random_spd(d, 1e-3, 5.0, rng), S2 = random_spd(d, 1e-3, 5.0, rng);
    double v = -1;
    ASSERT_TRUE(efeplan::gaussian_kl(ov(mu1), om(S1), ov(mu2), om(S2), 0U, v).ok());
    EXPECT_GE(v, 0.0);
    const double r = ref_kl(mu1, S1, mu2, S2, std::vector<bool>(static_cast<size_t>(d), false));
    EXPECT_NEAR(v, r, 1e-9 * std::max(1.0, std::abs(r)));
    min_kl = std::min(min_kl, v);
    // Nearby pairs: KL is small but not negative.
    const Vec mu3 = mu1 + 1e-6 * rng.normal_vec(d);
    ASSERT_TRUE(efeplan::gaussian_kl(ov(mu1), om(S1), ov(mu3), om(S1), 0U, v).ok());
    EXPECT_GE(v, -1e-12);
  }
  std::cout << "[KL] minimum over 2000 random pairs: " << min_kl << "\n";
}

TEST(Risk, KlMatchesMonteCarloEstimate) {
  TestRng rng(112);
  for (int trial = 0; trial < 4; ++trial) {
    const int d = 2 + trial;
    const Vec mu1 = rng.normal_vec(d), mu2 = rng.normal_vec(d) * 0.5;
    const Mat S1 = random_spd(d, 0.2, 2.0, rng), S2 = random_spd(d, 0.5, 3.0, rng);
    double v = 0;
    ASSERT_TRUE(efeplan::gaussian_kl(ov(mu1), om(S1), ov(mu2), om(S2), 0U, v).ok());
    // E_{p1}[ln p1(x) - ln p2(x)] by sampling.
    const int n = 400000;
    const Mat L1 = Eigen::LLT<Mat>(S1).matrixL();
    const Mat P1 = S1.inverse(), P2 = S2.inverse();
    const double c = 0.5 * (std::log(S2.determinant()) - std::log(S1.determinant()));
    double sum = 0, sum2 = 0;
    for (int i = 0; i < n; ++i) {
      const Vec z = rng.normal_vec(d);
      const Vec x = mu1 + L1 * z;
      const Vec e1 = x - mu1, e2 = x - mu2;
      const double lr = c - 0.5 * e1.dot(P1 * e1) + 0.5 * e2.dot(P2 * e2);
      sum += lr;
      sum2 += lr * lr;
    }
    const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean),
                 se = sd / std::sqrt(double(n));
    EXPECT_LT(std::abs(v - mean), 5 * se) << "KL " << v << " MC " << mean << " +- " << se;
    std::cout << "[KL vs MC] d=" << d << " closed form " << v << ", MC " << mean << " +- " << se
              << "\n";
  }
}

TEST(Risk, AngleBitsWrapTheMeanDifference) {
  Vec mu1(2), mu2(2);
  mu1 << 1.0, kPi - 0.1;
  mu2 << 1.2, -kPi + 0.1;
  const Mat S1 = Mat::Identity(2, 2) * 0.3, S2 = Mat::Identity(2, 2) * 0.5;
  double wrapped = 0, plain = 0;
  ASSERT_TRUE(efeplan::gaussian_kl(ov(mu1), om(S1), ov(mu2), om(S2), 0b10U, wrapped).ok());
  ASSERT_TRUE(efeplan::gaussian_kl(ov(mu1), om(S1), ov(mu2), om(S2), 0U, plain).ok());
  EXPECT_NEAR(wrapped, ref_kl(mu1, S1, mu2, S2, {false, true}), 1e-12);
  EXPECT_NEAR(plain, ref_kl(mu1, S1, mu2, S2, {false, false}), 1e-12);
  // Wrapped: the bearings are 0.2 apart, not 2 pi - 0.2.
  const double by_hand = 0.5 * (2 * std::log(0.5 / 0.3) - 2 + 2 * 0.3 / 0.5 + (0.04 + 0.04) / 0.5);
  EXPECT_NEAR(wrapped, by_hand, 1e-12);
  EXPECT_GT(plain, wrapped + 30.0);
  double v = 0;
  EXPECT_FALSE(efeplan::gaussian_kl(ov(mu1), om(S1), ov(mu2), om(-S2), 0U, v).ok());
  EXPECT_FALSE(efeplan::gaussian_kl(ov(mu1), om(Mat::Zero(2, 2)), ov(mu2), om(S2), 0U, v).ok());
  EXPECT_FALSE(efeplan::gaussian_kl(ov(Vec::Zero(3)), om(S1), ov(mu2), om(S2), 0U, v).ok());
}

}  // namespace
}  // namespace efeplan_test
