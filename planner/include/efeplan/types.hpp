// Small fixed-capacity Eigen types and the status value used by the core.
//
// Dimensions come from the user (a request, a preset) but are small, so every
// vector and matrix on the hot path has a fixed maximum size: Eigen keeps such
// objects inline and an EFE evaluation never touches the heap.
#pragma once

#include <Eigen/Core>
#include <string>
#include <utility>

namespace efeplan {

inline constexpr int kMaxState = 12;    // D_x
inline constexpr int kMaxControl = 6;   // D_u
inline constexpr int kMaxObs = 16;      // D_y (8 beacons of range and bearing)
inline constexpr int kMaxStations = 8;  // beacons

template <int Rows, int Cols>
using MatMax = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, Rows, Cols>;
template <int Rows>
using VecMax = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, Rows, 1>;

using StateVec = VecMax<kMaxState>;
using StateMat = MatMax<kMaxState, kMaxState>;
using ControlVec = VecMax<kMaxControl>;
using InputMat = MatMax<kMaxState, kMaxControl>;    // B: D_x x D_u
using ObsVec = VecMax<kMaxObs>;
using ObsMat = MatMax<kMaxObs, kMaxObs>;
using CrossMat = MatMax<kMaxState, kMaxObs>;        // Gamma: D_x x D_y
using ObsStateMat = MatMax<kMaxObs, kMaxState>;     // full Jacobian: D_y x D_x
using ObsPosMat = MatMax<kMaxObs, 2>;               // Jacobian in the position: D_y x 2
using Vec2 = Eigen::Vector2d;
using Mat2 = Eigen::Matrix2d;

// Failure is a value: every step that data can make fail returns a Status.
enum class Code {
  kOk = 0,
  kInvalidArgument,   // shapes, non-finite numbers, bad options
  kNotPositiveDefinite,  // a covariance lost positive definiteness
  kSingularSensor,    // the position is at a station (range below min_range)
  kNonFinite,         // a computed number was NaN or infinite
  kCancelled,
};

const char* code_name(Code c);

struct Status {
  Code code = Code::kOk;
  std::string message;
  // The input the failure is about, relative to the object validated
  // ("stations/1", "position_indices"), when the step knows it: the api
  // appends it to the object's JSON pointer instead of guessing.
  std::string field;

  [[nodiscard]] bool ok() const { return code == Code::kOk; }
  static Status Ok() { return {}; }
  static Status Error(Code c, std::string msg) { return {c, std::move(msg), {}}; }
  static Status Error(Code c, std::string msg, std::string field) {
    return {c, std::move(msg), std::move(field)};
  }
};

// A Gaussian N(mean, cov).
struct Gaussian {
  StateVec mean;
  StateMat cov;
};

}  // namespace efeplan
