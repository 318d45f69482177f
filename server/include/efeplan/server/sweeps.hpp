// Sweeps (api.md "Sweeps"): a base run request and a grid of JSON pointers
// into its normalised config (preset expanded, defaults filled), each with a
// list of values; the product of the lists makes one run per point, each an
// ordinary run (POST /v1/runs of the point's config), so a sweep works on
// either store and, on PostgreSQL, on every server.
//
// Limits: points per sweep (--max-sweep-points) and the summed cost of its
// runs (api::run_cost, at most --max-run-cost for the whole sweep, the run
// budget of one run). On SQLite the runs must also fit the run queue
// (--queue-size) when the sweep is made; on PostgreSQL the shared queue takes
// them all.
#pragma once

#include <string>

#include "efeplan/api/api.hpp"
#include "efeplan/server/runs.hpp"
#include "efeplan/server/store.hpp"

namespace efeplan::server {

class SweepService {
 public:
  struct Options {
    api::Limits limits;
    int max_points = 256;
  };
  SweepService(Store& store, RunService& runs, Options options);

  // POST /v1/sweeps: {"id", "runs": [ids], "points"}. Throws ApiError (422
  // with a pointer into the request, 503 when the runs do not fit the
  // queue); on failure no run of it is left.
  api::json submit(const api::json& request);
  // GET /v1/sweeps/{id}: the sweep, its grid, and per point its values, run
  // id, status, progress and summary (without the per-step trajectory
  // means, which the run has). Throws 404.
  [[nodiscard]] api::json get(const std::string& id) const;
  // GET /v1/sweeps: newest first.
  [[nodiscard]] api::json list(int limit, int offset) const;
  // DELETE /v1/sweeps/{id}: cancels and removes its runs, then the sweep.
  void remove(const std::string& id);

 private:
  std::string new_id();

  Store& store_;
  RunService& runs_;
  Options options_;
};

}  // namespace efeplan::server
