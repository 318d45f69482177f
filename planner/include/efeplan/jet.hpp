// Forward-mode automatic differentiation to third order in N variables, for
// sensors written once as a function template (Ceres' Jet, extended to the
// second and third derivatives that ET2 and its exact gradient need).
//
// A Jet3<N> carries f, its gradient f_k, Hessian f_kl and third derivatives
// f_klm. Products follow Leibniz' rule; a unary function phi(f) follows the
// chain rule to third order (Faa di Bruno):
//   (phi o f)_k   = phi' f_k
//   (phi o f)_kl  = phi' f_kl + phi'' f_k f_l
//   (phi o f)_klm = phi' f_klm + phi'' (f_kl f_m + f_km f_l + f_lm f_k) + phi''' f_k f_l f_m
// Every array is full (not symmetric-packed): N is at most kMaxRead.
#pragma once

#include <array>
#include <cmath>

#include "efeplan/linalg.hpp"
#include "efeplan/sensor.hpp"

namespace efeplan {

template <int N>
struct Jet3 {
  double v = 0.0;
  std::array<double, N> d{};
  std::array<double, N * N> h{};
  std::array<double, N * N * N> t{};

  Jet3() = default;
  Jet3(double value) : v(value) {}  // NOLINT: constants mix with jets
  static Jet3 variable(double value, int k) {
    Jet3 j(value);
    j.d[static_cast<size_t>(k)] = 1.0;
    return j;
  }
};

namespace jet_detail {
template <int N>
Jet3<N> compose(const Jet3<N>& f, double p0, double p1, double p2, double p3) {
  Jet3<N> o(p0);
  for (int k = 0; k < N; ++k) o.d[k] = p1 * f.d[k];
  for (int k = 0; k < N; ++k) {
    for (int l = 0; l < N; ++l) o.h[k * N + l] = p1 * f.h[k * N + l] + p2 * f.d[k] * f.d[l];
  }
  for (int k = 0; k < N; ++k) {
    for (int l = 0; l < N; ++l) {
      for (int m = 0; m < N; ++m) {
        o.t[(k * N + l) * N + m] =
            p1 * f.t[(k * N + l) * N + m] +
            p2 * (f.h[k * N + l] * f.d[m] + f.h[k * N + m] * f.d[l] + f.h[l * N + m] * f.d[k]) +
            p3 * f.d[k] * f.d[l] * f.d[m];
      }
    }
  }
  return o;
}
}  // namespace jet_detail

template <int N>
Jet3<N> operator+(const Jet3<N>& a, const Jet3<N>& b) {
  Jet3<N> o(a.v + b.v);
  for (size_t i = 0; i < a.d.size(); ++i) o.d[i] = a.d[i] + b.d[i];
  for (size_t i = 0; i < a.h.size(); ++i) o.h[i] = a.h[i] + b.h[i];
  for (size_t i = 0; i < a.t.size(); ++i) o.t[i] = a.t[i] + b.t[i];
  return o;
}
template <int N>
Jet3<N> operator-(const Jet3<N>& a) {
  Jet3<N> o(-a.v);
  for (size_t i = 0; i < a.d.size(); ++i) o.d[i] = -a.d[i];
  for (size_t i = 0; i < a.h.size(); ++i) o.h[i] = -a.h[i];
  for (size_t i = 0; i < a.t.size(); ++i) o.t[i] = -a.t[i];
  return o;
}
template <int N>
Jet3<N> operator-(const Jet3<N>& a, const Jet3<N>& b) {
  return a + (-b);
}
template <int N>
Jet3<N> operator*(const Jet3<N>& f, const Jet3<N>& g) {
  Jet3<N> o(f.v * g.v);
  for (int k = 0; k < N; ++k) o.d[k] = f.d[k] * g.v + f.v * g.d[k];
  for (int k = 0; k < N; ++k) {
    for (int l = 0; l < N; ++l) {
      o.h[k * N + l] = f.h[k * N + l] * g.v + f.d[k] * g.d[l] + f.d[l] * g.d[k] + f.v * g.h[k * N + l];
    }
  }
  for (int k = 0; k < N; ++k) {
    for (int l = 0; l < N; ++l) {
      for (int m = 0; m < N; ++m) {
        const int klm = (k * N + l) * N + m;
        o.t[klm] = f.t[klm] * g.v + f.h[k * N + l] * g.d[m] + f.h[k * N + m] * g.d[l] +
                   f.h[l * N + m] * g.d[k] + f.d[k] * g.h[l * N + m] + f.d[l] * g.h[k * N + m] +
                   f.d[m] * g.h[k * N + l] + f.v * g.t[klm];
      }
    }
  }
  return o;
}
// Mixed with plain numbers (a station's coordinates, constants).
template <int N>
Jet3<N> operator+(const Jet3<N>& a, double b) {
  Jet3<N> o = a;
  o.v += b;
  return o;
}
template <int N>
Jet3<N> operator+(double a, const Jet3<N>& b) {
  return b + a;
}
template <int N>
Jet3<N> operator-(const Jet3<N>& a, double b) {
  return a + (-b);
}
template <int N>
Jet3<N> operator-(double a, const Jet3<N>& b) {
  return (-b) + a;
}
template <int N>
Jet3<N> operator*(const Jet3<N>& a, double b) {
  Jet3<N> o(a.v * b);
  for (size_t i = 0; i < a.d.size(); ++i) o.d[i] = a.d[i] * b;
  for (size_t i = 0; i < a.h.size(); ++i) o.h[i] = a.h[i] * b;
  for (size_t i = 0; i < a.t.size(); ++i) o.t[i] = a.t[i] * b;
  return o;
}
template <int N>
Jet3<N> operator*(double a, const Jet3<N>& b) {
  return b * a;
}
template <int N>
Jet3<N> reciprocal(const Jet3<N>& f) {
  const double x = f.v, i1 = 1.0 / x, i2 = i1 * i1;
  return jet_detail::compose(f, i1, -i2, 2.0 * i2 * i1, -6.0 * i2 * i2);
}
template <int N>
Jet3<N> operator/(const Jet3<N>& f, const Jet3<N>& g) {
  return f * reciprocal(g);
}
template <int N>
Jet3<N> operator/(const Jet3<N>& f, double g) {
  return f * (1.0 / g);
}
template <int N>
Jet3<N> operator/(double f, const Jet3<N>& g) {
  return reciprocal(g) * f;
}
template <int N>
Jet3<N> sqrt(const Jet3<N>& f) {
  const double s = std::sqrt(f.v);
  return jet_detail::compose(f, s, 0.5 / s, -0.25 / (s * f.v), 0.375 / (s * f.v * f.v));
}
template <int N>
Jet3<N> atan(const Jet3<N>& f) {
  const double x = f.v, q = 1.0 / (1.0 + x * x);
  return jet_detail::compose(f, std::atan(x), q, -2.0 * x * q * q, (6.0 * x * x - 2.0) * q * q * q);
}
// atan2(y, x) in (-pi, pi]: its derivatives are those of atan(y/x) (or of
// -atan(x/y), which differs by a constant), taken on the better-conditioned
// side; the value is the wrapped std::atan2.
template <int N>
Jet3<N> atan2(const Jet3<N>& y, const Jet3<N>& x) {
  Jet3<N> o = std::abs(x.v) >= std::abs(y.v) ? atan(y / x) : -atan(x / y);
  o.v = wrap_angle(std::atan2(y.v, x.v));
  return o;
}

// Fills out (y, J, H, T up to `order`) from g written as
// `template <class T> void g(const T* z, T* y)` over N read components and
// `dy` outputs.
template <int N, typename G>
void jet_evaluate(const G& g, const ReadVec& z, int dy, int order, SensorDerivatives& out) {
  out.y.resize(dy);
  if (order <= 0) {
    std::array<double, N> zd{};
    std::array<double, kMaxObs> yd{};
    for (int k = 0; k < N; ++k) zd[static_cast<size_t>(k)] = z(k);
    g(zd.data(), yd.data());
    for (int i = 0; i < dy; ++i) out.y(i) = yd[static_cast<size_t>(i)];
    return;
  }
  std::array<Jet3<N>, N> zj;
  for (int k = 0; k < N; ++k) zj[static_cast<size_t>(k)] = Jet3<N>::variable(z(k), k);
  std::array<Jet3<N>, kMaxObs> yj;
  g(zj.data(), yj.data());
  out.J.resize(dy, N);
  for (int i = 0; i < dy; ++i) {
    const Jet3<N>& yi = yj[static_cast<size_t>(i)];
    out.y(i) = yi.v;
    for (int k = 0; k < N; ++k) out.J(i, k) = yi.d[static_cast<size_t>(k)];
    if (order >= 2) {
      ReadMat& H = out.H[static_cast<size_t>(i)];
      H.resize(N, N);
      for (int k = 0; k < N; ++k) {
        for (int l = 0; l < N; ++l) H(k, l) = yi.h[static_cast<size_t>(k * N + l)];
      }
    }
    if (order >= 3) {
      for (int k = 0; k < N; ++k) {
        ReadMat& T = out.T[static_cast<size_t>(i)][static_cast<size_t>(k)];
        T.resize(N, N);
        for (int l = 0; l < N; ++l) {
          for (int m = 0; m < N; ++m) T(l, m) = yi.t[static_cast<size_t>((k * N + l) * N + m)];
        }
      }
    }
  }
}

}  // namespace efeplan
