// Sweeps: a grid of runs (see sweeps.hpp).
#include "efeplan/server/sweeps.hpp"

#include <algorithm>
#include <cstdio>
#include <map>
#include <mutex>
#include <random>
#include <string_view>
#include <utility>
#include <vector>

namespace efeplan::server {

namespace {

using api::ApiError;
using api::json;

ApiError unprocessable(const std::string& code, const std::string& message,
                       const std::string& path) {
  return {422, code, message, path};
}

struct Axis {
  json::json_pointer pointer;
  std::string path;
  json values;  // a non-empty array
};

std::vector<Axis> parse_grid(const json& grid, const json& config) {
  if (!grid.is_array()) throw unprocessable("wrong_type", "'grid' must be an array", "/grid");
  if (grid.empty()) {
    throw unprocessable("out_of_range", "'grid' needs at least one entry", "/grid");
  }
  std::vector<Axis> axes;
  for (std::size_t i = 0; i < grid.size(); ++i) {
    const std::string at = "/grid/" + std::to_string(i);
    const json& g = grid[i];
    if (!g.is_object()) {
      throw unprocessable("wrong_type",
                          "expected a grid entry: an object with the fields path, values", at);
    }
    for (const auto& [key, v] : g.items()) {
      (void)v;
      if (key != "path" && key != "values") {
        throw unprocessable("unknown_field",
                            "unknown field '" + key + "' in a grid entry; allowed: path, values",
                            at + "/" + key);
      }
    }
    if (!g.contains("path")) {
      throw unprocessable("missing_field", "missing required field 'path'", at + "/path");
    }
    if (!g.contains("values")) {
      throw unprocessable("missing_field", "missing required field 'values'", at + "/values");
    }
    if (!g["path"].is_string()) {
      throw unprocessable("wrong_type", "'path' must be a JSON pointer string", at + "/path");
    }
    Axis axis;
    axis.path = g["path"].get<std::string>();
    // The deprecated scenario field name (RunScenario.initial_belief) is the
    // normalised config's "belief".
    std::string target = axis.path;
    if (const std::string_view old = "/scenario/initial_belief";
        target.compare(0, old.size(), old) == 0 &&
        (target.size() == old.size() || target[old.size()] == '/')) {
      target = "/scenario/belief" + target.substr(old.size());
    }
    try {
      axis.pointer = json::json_pointer(target);
    } catch (const json::exception&) {
      throw unprocessable("invalid_value", "'" + axis.path + "' is not a JSON pointer",
                          at + "/path");
    }
    if (axis.path.empty() || !config.contains(axis.pointer)) {
      throw unprocessable("invalid_value",
                          "'" + axis.path +
                              "' names no field of the base run's normalised config (GET a run "
                              "of the base request to see its fields)",
                          at + "/path");
    }
    for (const Axis& other : axes) {
      if (other.pointer == axis.pointer) {
        throw unprocessable("duplicate_value", "the path '" + axis.path + "' is swept twice",
                            at + "/path");
      }
    }
    if (!g["values"].is_array() || g["values"].empty()) {
      throw unprocessable("wrong_type", "'values' must be a non-empty array", at + "/values");
    }
    axis.values = g["values"];
    axes.push_back(std::move(axis));
  }
  return axes;
}

// The values of point `index` (the first axis varies slowest).
std::vector<std::size_t> point_indices(const std::vector<Axis>& axes, std::size_t index) {
  std::vector<std::size_t> out(axes.size());
  for (std::size_t k = axes.size(); k-- > 0;) {
    const std::size_t n = axes[k].values.size();
    out[k] = index % n;
    index /= n;
  }
  return out;
}

}  // namespace

SweepService::SweepService(Store& store, RunService& runs, Options options)
    : store_(store), runs_(runs), options_(std::move(options)) {}

std::string SweepService::new_id() {
  static std::mutex m;
  static std::mt19937_64 rng{std::random_device{}() ^ (static_cast<uint64_t>(std::random_device{}()) << 32)};
  std::lock_guard lock(m);
  char buf[34];
  std::snprintf(buf, sizeof buf, "s%016llx%015llx", static_cast<unsigned long long>(rng()),
                static_cast<unsigned long long>(rng() >> 4));
  return buf;
}

json SweepService::submit(const json& request) {
  if (!request.is_object()) throw unprocessable("wrong_type", "the body must be an object", "");
  // Every independent mistake of the top level and of the base run in one
  // answer (error.details), as the other requests have them.
  std::vector<api::ErrorDetail> problems;
  for (const auto& [key, v] : request.items()) {
    (void)v;
    if (key != "name" && key != "base" && key != "grid") {
      problems.push_back({"unknown_field",
                          "unknown field '" + key + "' in a sweep request; allowed: name, base, grid",
                          "/" + key});
    }
  }
  std::string name = "sweep";
  if (request.contains("name")) {
    if (!request["name"].is_string()) {
      problems.push_back({"wrong_type", "'name' must be a string", "/name"});
    } else if (request["name"].get<std::string>().size() > 200) {
      problems.push_back({"out_of_range", "'name' must have at most 200 bytes", "/name"});
    } else {
      name = request["name"].get<std::string>();
    }
  }
  api::RunSpec base;
  if (!request.contains("base")) {
    problems.push_back({"missing_field", "missing required field 'base' (a run request)", "/base"});
  } else {
    try {
      base = api::parse_run(request["base"], options_.limits);
    } catch (const ApiError& e) {
      if (e.status() != 422) throw ApiError(e.status(), e.code(), e.what(), "/base" + e.path());
      for (api::ErrorDetail d : e.details()) {
        d.path = "/base" + d.path;
        problems.push_back(std::move(d));
      }
    }
  }
  if (!request.contains("grid")) {
    problems.push_back({"missing_field", "missing required field 'grid'", "/grid"});
  }
  if (!problems.empty()) throw ApiError(422, std::move(problems));
  const std::vector<Axis> axes = parse_grid(request["grid"], base.config);
  // Points, bounded before anything is multiplied out.
  unsigned long long points = 1;
  for (const Axis& a : axes) {
    points *= a.values.size();
    if (points > static_cast<unsigned long long>(options_.max_points)) {
      throw unprocessable("limit_exceeded",
                          "the grid has more than " + std::to_string(options_.max_points) +
                              " points, this server's --max-sweep-points",
                          "/grid");
    }
  }
  // Every point's config, validated as a run, and the summed cost.
  std::vector<json> configs;
  configs.reserve(points);
  unsigned long long cost = 0;
  for (std::size_t p = 0; p < points; ++p) {
    json config = base.config;
    const auto idx = point_indices(axes, p);
    std::string label;
    for (std::size_t k = 0; k < axes.size(); ++k) {
      config[axes[k].pointer] = axes[k].values[idx[k]];
      label += (k > 0 ? ", " : "") + axes[k].path + "=" + api::dump(axes[k].values[idx[k]]);
    }
    if (axes.end() == std::find_if(axes.begin(), axes.end(),
                                   [](const Axis& a) { return a.path == "/name"; })) {
      const std::string point_name = name + " [" + label + "]";
      config["name"] = point_name.size() <= 200 ? point_name : name;
    }
    try {
      const api::RunSpec spec = api::parse_run(config, options_.limits);
      cost += api::run_cost(spec).evaluations;
    } catch (const ApiError& e) {
      // The value of the axis whose path leads to the fault, else the grid.
      std::string at = "/grid";
      for (std::size_t k = 0; k < axes.size(); ++k) {
        if (e.path().rfind(axes[k].pointer.to_string(), 0) == 0) {
          at = "/grid/" + std::to_string(k) + "/values/" + std::to_string(idx[k]);
        }
      }
      throw ApiError(e.status(), e.code(), std::string("point ") + std::to_string(p) + " (" +
                                               label + "): " + e.what(),
                     at);
    }
    configs.push_back(std::move(config));
  }
  if (options_.limits.max_run_cost > 0 && cost > options_.limits.max_run_cost) {
    throw unprocessable("limit_exceeded",
                        "the sweep's runs may cost " + std::to_string(cost) +
                            " step evaluations together, over this server's run cost quota of " +
                            std::to_string(options_.limits.max_run_cost) +
                            " (--max-run-cost, for a sweep summed over its runs)",
                        "/grid");
  }
  // The runs; on any failure the ones made so far go again.
  std::vector<std::string> ids;
  try {
    for (const json& config : configs) {
      ids.push_back(runs_.submit_point(config).at("id").get<std::string>());
    }
    json spec = json::object();
    spec["base"] = base.config;
    spec["grid"] = request["grid"];
    const std::string id = new_id();
    store_.create_sweep(id, name, api::dump(spec), ids);
    json out = json::object();
    out["id"] = id;
    out["runs"] = ids;
    out["points"] = points;
    return out;
  } catch (...) {
    for (const std::string& run : ids) {
      try {
        runs_.remove(run);
      } catch (const std::exception&) {  // gone already
      }
    }
    throw;
  }
}

json SweepService::get(const std::string& id) const {
  const auto s = store_.get_sweep(id);
  if (!s) throw ApiError(404, "not_found", "no sweep with id '" + id + "'", "");
  const json spec = json::parse(s->spec);
  const json& grid = spec["grid"];
  std::vector<Axis> axes;
  for (const json& g : grid) {
    Axis a;
    a.path = g["path"].get<std::string>();
    a.values = g["values"];
    axes.push_back(std::move(a));
  }
  json out = json::object();
  out["id"] = s->id;
  out["name"] = s->name;
  out["created_at"] = format_time(s->created_ms);
  out["grid"] = grid;
  out["base"] = spec["base"];
  json pts = json::array();
  std::map<std::string, int> by_status;
  for (std::size_t p = 0; p < s->run_ids.size(); ++p) {
    json point = json::object();
    point["index"] = p;
    const auto idx = point_indices(axes, p);
    json values = json::array();
    for (std::size_t k = 0; k < axes.size(); ++k) values.push_back(axes[k].values[idx[k]]);
    point["values"] = std::move(values);
    point["run"] = s->run_ids[p];
    const auto run = store_.get_run(s->run_ids[p]);
    if (!run) {
      point["status"] = "deleted";
      point["progress"] = nullptr;
      point["summary"] = nullptr;
    } else {
      point["status"] = run->status;
      json progress = json::object();
      progress["completed"] = run->completed;
      progress["total"] = run->total;
      point["progress"] = std::move(progress);
      json summary = nullptr;
      if (run->summary) {
        summary = json::parse(*run->summary, nullptr, false);
        if (summary.is_object()) {
          for (auto& [agent, v] : summary.items()) {
            (void)agent;
            if (v.is_object()) v.erase("trajectory");
          }
        }
      }
      point["summary"] = std::move(summary);
    }
    ++by_status[point["status"].get<std::string>()];
    pts.push_back(std::move(point));
  }
  out["points"] = std::move(pts);
  out["status_counts"] = by_status;
  return out;
}

json SweepService::list(int limit, int offset) const {
  json items = json::array();
  const auto rows = store_.list_sweeps(limit, offset);
  for (const auto& s : rows) {
    json item = json::object();
    item["id"] = s.id;
    item["name"] = s.name;
    item["created_at"] = format_time(s.created_ms);
    item["points"] = s.run_ids.size();
    item["runs"] = s.run_ids;
    items.push_back(std::move(item));
  }
  json out = json::object();
  out["sweeps"] = std::move(items);
  out["limit"] = limit;
  out["offset"] = offset;
  const int64_t total = store_.count_sweeps();
  out["total"] = total;
  // Paged as the runs and the trajectories are: where the next page
  // starts, or null on the last one.
  const int64_t next = static_cast<int64_t>(offset) + static_cast<int64_t>(rows.size());
  out["next_offset"] = !rows.empty() && next < total ? json(next) : json(nullptr);
  return out;
}

void SweepService::remove(const std::string& id) {
  const auto s = store_.get_sweep(id);
  if (!s) throw ApiError(404, "not_found", "no sweep with id '" + id + "'", "");
  for (const std::string& run : s->run_ids) {
    try {
      runs_.remove(run);
    } catch (const ApiError& e) {
      if (e.status() != 404) throw;  // a run deleted on its own is fine
    }
  }
  if (!store_.delete_sweep(id)) {
    throw ApiError(404, "not_found", "no sweep with id '" + id + "'", "");
  }
}

}  // namespace efeplan::server
