#include "efeplan/sensor.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace efeplan {

const ParamValue* find_param(const ParamMap& values, std::string_view name) {
  const auto it = values.find(name);
  return it == values.end() ? nullptr : &it->second;
}

double param_number(const ParamMap& values, std::string_view name, double fallback) {
  const ParamValue* v = find_param(values, name);
  return v == nullptr || v->values.empty() ? fallback : v->values.front();
}

Status SensorModel::position_from_observation(const ObsVec& /*y*/, PointVec& /*p*/) const {
  return Status::Error(Code::kInvalidArgument,
                       "an observation of this sensor does not fix a position");
}

const SensorType* find_sensor_type(std::string_view name) {
  for (const SensorType* t : sensor_types()) {
    if (t->name == name) return t;
  }
  return nullptr;
}

namespace {

std::string list(const std::vector<int>& v) {
  std::string s = "[";
  for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + std::to_string(v[i]);
  return s + "]";
}

// The parameters with their defaults filled in; a missing required one
// fails naming it.
Status complete_params(const SensorType& type, const ParamMap& given, ParamMap& out) {
  out = given;
  for (const ParamSpec& p : type.params) {
    if (out.count(p.name) != 0U) continue;
    if (p.required) {
      return Status::Error(Code::kInvalidArgument, "missing parameter '" + p.name + "'", p.name);
    }
    if (p.default_value.empty()) continue;
    ParamValue v;
    v.values = p.default_value;
    v.dim = p.kind == ParamSpec::Kind::kPoint ? static_cast<int>(p.default_value.size()) : 1;
    out.emplace(p.name, std::move(v));
  }
  return Status::Ok();
}

}  // namespace

Status Sensor::make(std::string_view type_name, const ParamMap& params,
                    const std::vector<std::vector<int>>& reads, const StateLayout& layout,
                    int state_dim, const StateMat* A, Sensor& out) {
  const SensorType* type = find_sensor_type(type_name);
  if (type == nullptr) {
    return Status::Error(Code::kInvalidArgument,
                         "unknown sensor type '" + std::string(type_name) + "'", "type");
  }
  Sensor s;
  s.type_ = type;
  Status st = complete_params(*type, params, s.params_);
  if (!st.ok()) return st;
  for (const auto& [name, v] : s.params_) {
    for (double x : v.values) {
      if (!std::isfinite(x)) {
        return Status::Error(Code::kInvalidArgument, "parameter '" + name + "' must be finite",
                             name);
      }
    }
  }
  st = type->create(s.params_, s.model_);
  if (!st.ok()) return st;
  // Read groups: given, else the layout's, else consecutive from x1.
  int next = 0;
  for (size_t g = 0; g < type->reads.size(); ++g) {
    const SensorReadGroup& grp = type->reads[g];
    std::vector<int> idx = g < reads.size() ? reads[g] : std::vector<int>{};
    if (!idx.empty()) {
      if (static_cast<int>(idx.size()) != grp.dim) {
        return Status::Error(Code::kInvalidArgument,
                             grp.param + " must list " + std::to_string(grp.dim) +
                                 " state indices, got " + std::to_string(idx.size()),
                             grp.param);
      }
    } else if (layout.known()) {
      const std::vector<int>& from = grp.name == "velocity" ? layout.velocity : layout.position;
      if (static_cast<int>(from.size()) < grp.dim) {
        return Status::Error(Code::kInvalidArgument,
                             "this sensor reads a " + std::to_string(grp.dim) + "-D " + grp.name +
                                 " but the dynamics' state has a " +
                                 std::to_string(from.size()) + "-D one: give " + grp.param,
                             grp.param);
      }
      idx.assign(from.begin(), from.begin() + grp.dim);
    } else {
      for (int k = 0; k < grp.dim; ++k) idx.push_back(next + k);
      if (grp.name == "position" && A != nullptr && A->rows() == state_dim) {
        // A default position component that the dynamics integrate into
        // another default position component is a velocity, not a position:
        // the layout is not [position, ...] and the user must say which.
        for (int i : idx) {
          for (int j : idx) {
            if (i != j && j < state_dim && i < state_dim && (*A)(i, j) != 0.0 &&
                (*A)(j, i) == 0.0) {
              return Status::Error(
                  Code::kInvalidArgument,
                  "the dynamics integrate x" + std::to_string(j + 1) + " into x" +
                      std::to_string(i + 1) + " (a velocity), so the default " + grp.name +
                      " " + list(idx) + " would read a velocity as a position: give " +
                      grp.param + " (the state indices of the " + std::to_string(grp.dim) +
                      "-D position)",
                  grp.param);
            }
          }
        }
      }
    }
    next = *std::max_element(idx.begin(), idx.end()) + 1;
    s.groups_.push_back(std::move(idx));
  }
  s.n_reads_ = 0;
  for (const auto& g : s.groups_) {
    for (int i : g) {
      if (s.n_reads_ >= kMaxRead) {
        return Status::Error(Code::kInvalidArgument, "a sensor reads at most " +
                                                         std::to_string(kMaxRead) + " components");
      }
      s.reads_[static_cast<size_t>(s.n_reads_++)] = i;
    }
  }
  s.min_range_ = param_number(s.params_, "min_range", 1e-9);
  st = s.validate(state_dim);
  if (!st.ok()) return st;
  out = std::move(s);
  return Status::Ok();
}

Sensor Sensor::invalid(std::string_view type, Status why) {
  Sensor s;
  StateLayout planar;
  planar.position = {0, 1};
  (void)Sensor::make("position", {}, {}, planar, kMaxState, nullptr, s);
  if (const SensorType* t = find_sensor_type(type)) s.type_ = t;
  s.invalid_ = std::move(why);
  return s;
}

namespace {
Sensor must(std::string_view type, const ParamMap& params) {
  Sensor s;
  StateLayout planar;
  planar.position = {0, 1};
  planar.velocity = {2, 3};
  const Status st = Sensor::make(type, params, {}, planar, kMaxState, nullptr, s);
  return st.ok() ? s : Sensor::invalid(type, st);
}
ParamMap point_param(const char* name, const Vec2& p) {
  ParamMap m;
  m[name] = ParamValue{{p.x(), p.y()}, 1, 2};
  return m;
}
}  // namespace

Sensor Sensor::of_type(std::string_view type, const ParamMap& params) { return must(type, params); }
Sensor Sensor::range_bearing(const Vec2& station) {
  return must("range_bearing", point_param("station", station));
}
Sensor Sensor::range(const Vec2& station) { return must("range", point_param("station", station)); }
Sensor Sensor::bearing(const Vec2& station) {
  return must("bearing", point_param("station", station));
}
Sensor Sensor::beacons(const std::vector<Vec2>& stations) {
  ParamMap m;
  ParamValue v;
  v.dim = 2;
  v.count = static_cast<int>(stations.size());
  for (const Vec2& s : stations) {
    v.values.push_back(s.x());
    v.values.push_back(s.y());
  }
  m["stations"] = std::move(v);
  // Too many (or no) stations give a sensor whose validate() says so.
  return must("beacons", m);
}
Sensor Sensor::position() { return must("position", {}); }

int Sensor::max_read_index() const {
  int m = -1;
  for (int k = 0; k < n_reads_; ++k) m = std::max(m, reads_[static_cast<size_t>(k)]);
  return m;
}

Status Sensor::validate(int state_dim) const {
  if (!invalid_.ok()) return invalid_;
  if (model_ == nullptr) return Status::Error(Code::kInvalidArgument, "no sensor");
  if (model_->dim() < 1 || model_->dim() > kMaxObs) {
    return Status::Error(Code::kInvalidArgument,
                         "a sensor has 1 to " + std::to_string(kMaxObs) + " outputs");
  }
  for (size_t g = 0; g < groups_.size(); ++g) {
    const std::string& param = type_->reads[g].param;
    for (size_t a = 0; a < groups_[g].size(); ++a) {
      const int i = groups_[g][a];
      if (i < 0 || i >= state_dim) {
        return Status::Error(Code::kInvalidArgument,
                             param + " " + list(groups_[g]) + " must be state indices below D_x = " +
                                 std::to_string(state_dim),
                             param + "/" + std::to_string(a));
      }
    }
  }
  for (int a = 0; a < n_reads_; ++a) {
    for (int b = 0; b < a; ++b) {
      if (reads_[static_cast<size_t>(a)] == reads_[static_cast<size_t>(b)]) {
        return Status::Error(Code::kInvalidArgument,
                             "a sensor reads each state component once: index " +
                                 std::to_string(reads_[static_cast<size_t>(a)]) + " is given twice",
                             type_->reads.size() > 1 ? type_->reads.back().param
                                                     : type_->reads.front().param);
      }
    }
  }
  if (!(min_range_ > 0.0) || !std::isfinite(min_range_)) {
    return Status::Error(Code::kInvalidArgument, "min_range must be positive and finite",
                         "min_range");
  }
  return Status::Ok();
}

PointVec Sensor::position_of(const StateVec& x) const {
  const std::vector<int>& p = position_indices();
  PointVec out(static_cast<Eigen::Index>(p.size()));
  for (size_t k = 0; k < p.size(); ++k) {
    out(static_cast<Eigen::Index>(k)) = p[k] < x.size() ? x(p[k]) : 0.0;
  }
  return out;
}

void Sensor::gather(const StateVec& x, ReadVec& z) const {
  z.resize(n_reads_);
  for (int k = 0; k < n_reads_; ++k) z(k) = x(reads_[static_cast<size_t>(k)]);
}

void Sensor::gather(const StateMat& S, ReadMat& Sss) const {
  Sss.resize(n_reads_, n_reads_);
  for (int k = 0; k < n_reads_; ++k) {
    for (int l = 0; l < n_reads_; ++l) {
      Sss(k, l) = S(reads_[static_cast<size_t>(k)], reads_[static_cast<size_t>(l)]);
    }
  }
}

double Sensor::nearest_station_distance(const PointVec& p) const {
  double best = std::numeric_limits<double>::infinity();
  for (int i = 0; i < num_stations(); ++i) {
    const PointVec s = station(i);
    const Eigen::Index n = std::min(s.size(), p.size());
    best = std::min(best, (p.head(n) - s.head(n)).norm());
  }
  return best;
}

Status Sensor::value(const StateVec& x, ObsVec& y) const {
  if (max_read_index() >= x.size()) {
    return Status::Error(Code::kInvalidArgument, "the state has fewer components than the sensor reads");
  }
  ReadVec z;
  gather(x, z);
  Derivatives d;
  Status st = evaluate(z, 0, d);
  if (st.ok()) y = d.y;
  return st;
}

Status Sensor::jacobian(const StateVec& x, ObsStateMat& J) const {
  if (max_read_index() >= x.size()) {
    return Status::Error(Code::kInvalidArgument, "the state has fewer components than the sensor reads");
  }
  ReadVec z;
  gather(x, z);
  Derivatives d;
  Status st = evaluate(z, 1, d);
  if (!st.ok()) return st;
  J = ObsStateMat::Zero(dim(), x.size());
  for (int k = 0; k < n_reads_; ++k) J.col(reads_[static_cast<size_t>(k)]) += d.J.col(k);
  return st;
}

Status Sensor::hessians(const StateVec& x, std::vector<StateMat>& H) const {
  if (max_read_index() >= x.size()) {
    return Status::Error(Code::kInvalidArgument, "the state has fewer components than the sensor reads");
  }
  ReadVec z;
  gather(x, z);
  Derivatives d;
  Status st = evaluate(z, 2, d);
  if (!st.ok()) return st;
  H.assign(static_cast<size_t>(dim()), StateMat::Zero(x.size(), x.size()));
  for (int i = 0; i < dim(); ++i) {
    for (int k = 0; k < n_reads_; ++k) {
      for (int l = 0; l < n_reads_; ++l) {
        H[static_cast<size_t>(i)](reads_[static_cast<size_t>(k)], reads_[static_cast<size_t>(l)]) =
            d.H[static_cast<size_t>(i)](k, l);
      }
    }
  }
  return st;
}

}  // namespace efeplan
