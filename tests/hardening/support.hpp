// Shared pieces of the hardening checks: the real efeplan-server (through
// tests/server/harness), a direct SQLite connection to its database (as
// another process, e.g. an operator's sqlite3 shell, would open it) and the
// run API seen from a client.
#pragma once

#include <chrono>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "harness.hpp"

namespace efeplan::test::hardening {

// A query's rows as text, on a connection of its own (closed on return).
// An empty result with `error` set when the file cannot be opened or read.
struct SqlResult {
  std::vector<std::vector<std::string>> rows;
  std::string error;
};
SqlResult sql(const fs::path& db, const std::string& query,
              const std::vector<std::string>& params = {});

// PRAGMA integrity_check on its own connection: "ok" or the problems.
std::string integrity_check(const fs::path& db);

// What a trial row must look like when its run stored it whole: every array
// of a repetition has one entry per completed step (true_states and
// estimates one more, the start), and an ok trial completed every step.
// Empty when it does, else what is wrong.
std::string trial_shape_problem(const json& trial, int steps);

// GET and POST with the harness's client; nullopt when the server did not
// answer at all.
struct Reply {
  int status = 0;
  json body;
  std::string text;
};
std::optional<Reply> get(const ServerProcess& s, const std::string& path);
std::optional<Reply> post(const ServerProcess& s, const std::string& path, const json& body);

// A stored run's repetitions as the API returns them, keyed by
// "agent/rep", each the JSON text of its entry.
using Repetitions = std::map<std::string, std::string>;
std::optional<Repetitions> repetitions(const ServerProcess& s, const std::string& run_id);

// Polls GET /v1/runs/{id} until the run is done, failed or cancelled.
std::optional<json> wait_finished(const ServerProcess& s, const std::string& run_id,
                                  std::chrono::milliseconds limit);

bool finished_status(const std::string& status);

// min / median / max of a sample, for the printed figures.
struct Spread {
  double min = 0, median = 0, max = 0;
};
Spread spread(std::vector<double> v);

}  // namespace efeplan::test::hardening
