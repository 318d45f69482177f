// Helpers for the tests that exercise every registered sensor and
// approximation: a sensor of each type built from its parameters' examples,
// on the dynamics preset whose state layout fits it.
#pragma once

#include <string>
#include <vector>

#include "efeplan/approximation.hpp"
#include "efeplan/model.hpp"

namespace plugin_test {

// The preset whose position has the sensor's largest read group dimension.
inline efeplan::LinearDynamics dynamics_for(const efeplan::SensorType& t) {
  int dim = 2;
  for (const auto& g : t.reads) dim = std::max(dim, g.dim);
  return dim == 3 ? efeplan::double_integrator_3d(0.5, Eigen::Vector3d(0.1, 0.1, 0.1))
                  : efeplan::double_integrator_2d(0.5, 0.1, 0.1);
}

inline efeplan::ParamMap example_params(const efeplan::SensorType& t) {
  efeplan::ParamMap m;
  for (const efeplan::ParamSpec& p : t.params) {
    if (p.example.empty()) continue;
    efeplan::ParamValue v;
    v.values = p.example;
    v.dim = p.dim > 0 ? p.dim : 1;
    v.count = static_cast<int>(p.example.size()) / v.dim;
    m[p.name] = v;
  }
  return m;
}

// A model with the sensor of type t (its examples), R = diag(r2).
inline efeplan::Model example_model(const efeplan::SensorType& t, double r2 = 1e-4) {
  efeplan::Model m;
  m.dynamics = dynamics_for(t);
  efeplan::Sensor s;
  const efeplan::Status st = efeplan::Sensor::make(t.name, example_params(t), {},
                                                   m.dynamics.layout, m.dynamics.state_dim(),
                                                   &m.dynamics.A, s);
  if (!st.ok()) throw std::runtime_error(t.name + ": " + st.message);
  m.sensor = s;
  m.R = efeplan::ObsMat::Identity(s.dim(), s.dim()) * r2;
  return m;
}

// Distance from the sensor's position components of x to its nearest
// station (infinity without stations).
inline double station_distance(const efeplan::Sensor& s, const efeplan::StateVec& x) {
  return s.nearest_station_distance(s.position_of(x));
}

inline std::vector<std::string> sensor_names() {
  std::vector<std::string> n;
  for (const auto* t : efeplan::sensor_types()) n.push_back(t->name);
  return n;
}
inline std::vector<std::string> approximation_names() {
  std::vector<std::string> n;
  for (const auto* t : efeplan::approximation_types()) n.push_back(t->name);
  return n;
}

}  // namespace plugin_test
