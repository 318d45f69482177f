// The v1 wire layer: untrusted JSON in, validated core calls, JSON out.
// Every contract violation is thrown as ApiError with the HTTP status, a
// stable code, a message and the JSON pointer of the offending field
// (../shared/design/api.md, "Errors"). The server maps ApiError to a response
// and anything else to a generic 500.
//
// This header is the boundary between api/ and server/: the server calls
// only what is declared here.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "efeplan/simulation.hpp"

namespace efeplan::api {

using json = nlohmann::json;

struct Limits {
  int max_horizon = 50;
  int max_repetitions = 1000;
  int max_grid = 250;  // per axis
  int max_steps = 500;
  std::size_t max_body = 1 << 20;  // bytes
  int max_depth = 64;              // JSON nesting
  // A run's cost (run_cost below) in step evaluations, and the numbers its
  // trials store; 0: no limit.
  unsigned long long max_run_cost = 2'000'000'000ULL;
  unsigned long long max_run_values = 50'000'000ULL;
  // Monte Carlo samples of one /v1/moments reference; a kl_to_reference
  // landscape may draw ten times as many in all (grid points x samples).
  long long max_moment_samples = 2'000'000;
};

// One mistake of a request: a code of the error table, a message, and where
// it is: a JSON pointer into the body ("/belief/cov/1/1"), "?name" for a
// query parameter, or "" for the request as a whole.
struct ErrorDetail {
  std::string code;
  std::string message;
  std::string path;
};

// The most mistakes one answer lists in error.details (the OpenAPI
// document's Error schema states it).
inline constexpr std::size_t kMaxErrorDetails = 20;

class ApiError : public std::runtime_error {
 public:
  ApiError(int status, std::string code, std::string message, std::string path = "")
      : std::runtime_error(message),
        status_(status),
        code_(std::move(code)),
        path_(std::move(path)) {}
  // Several independent mistakes in one answer: code, message and path are
  // the first one's; details() has them all (at most kMaxErrorDetails;
  // `problems` must not be empty).
  ApiError(int status, std::vector<ErrorDetail> problems);
  [[nodiscard]] int status() const { return status_; }
  [[nodiscard]] const std::string& code() const { return code_; }
  [[nodiscard]] const std::string& path() const { return path_; }
  // Every mistake reported, the first being (code, message, path); one
  // entry for an error made with the first constructor.
  [[nodiscard]] std::vector<ErrorDetail> details() const;
  // {"error": {"code", "message", "path"?, "details"?}}; details (each
  // {"code", "message", "path"?}) on every 422 answer.
  [[nodiscard]] json to_json() const;

 private:
  int status_;
  std::string code_;
  std::string path_;
  std::vector<ErrorDetail> details_;  // empty: just this one
};

// Body text -> JSON object. 400 when it is not JSON or not an object, or
// nests deeper than limits.max_depth (checked before nlohmann parses it, so
// hostile nesting cannot exhaust the stack); numbers out of double range are
// rejected with 422.
json parse_body(std::string_view body, const Limits& limits);

// Serialise a response. Throws std::logic_error if a non-finite number would
// leave the server (never sent as NaN or null by accident).
std::string dump(const json& response);

// POST endpoints: request JSON -> response JSON (throws ApiError).
json filter(const json& request, const Limits& limits);
json efe(const json& request, const Limits& limits);
json plan(const json& request, const Limits& limits);
json landscape(const json& request, const Limits& limits);
// POST /v1/moments: every approximation's joint moments beside a Monte Carlo
// reference, and their errors.
json moments(const json& request, const Limits& limits);
// GET /v1/capabilities: the registries (sensors, presets, approximations,
// agents, algorithms, constraint kinds) with parameters and descriptions.
json capabilities();

// POST /v1/runs: a validated run, with the normalised config that is stored
// (and hashed) so the same request replays to the same numbers.
struct RunSpec {
  std::string name;
  json config;              // normalised request (defaults filled, preset expanded)
  std::string config_hash;  // hex SHA-256 of dump(config)
  Scenario scenario;
  std::vector<Agent> agents;
  int repetitions = 0;
  uint64_t seed = 1;
};
// What a run may cost, before it runs:
// - evaluations: agents x repetitions x steps x horizon x max_evaluations,
//   the planner's step evaluations at most (every plan may use its whole
//   evaluation budget, and one evaluation of the expected free energy and
//   its gradient propagates the belief through `horizon` steps);
// - values: the numbers its trials store (per trial: the true states and
//   estimates with their covariances at steps + 1 times, per step the
//   observation, control, planned controls over the horizon, and the
//   solver's status, time and evaluations).
// Saturates at the largest unsigned long long.
struct RunCost {
  unsigned long long evaluations = 0;
  unsigned long long values = 0;
};
RunCost run_cost(const RunSpec& spec);

// Validates a run request; past limits.max_run_cost or max_run_values it
// is 422 limit_exceeded, naming the quota and the flag that raises it.
RunSpec parse_run(const json& request, const Limits& limits);
// Rebuild a RunSpec from a stored normalised config.
RunSpec run_from_config(const json& config, const Limits& limits);

// Stored forms of a run's results.
json trial_to_json(const Trial& trial);
// A stored trial back (what summarize() reads is exact: numbers round-trip
// through the JSON text; null, a non-finite number when stored, reads NaN).
Trial trial_from_json(const json& stored);
json summary_to_json(const AgentSummary& summary);

json openapi_document(const Limits& limits);

// The error codes of the contract: every `code` an error body can carry,
// with its HTTP status and meaning. The one table the code and the OpenAPI
// document share (its Error schema's enum, its description, x-error-codes).
struct ErrorCode {
  std::string_view code;
  int status;
  std::string_view meaning;
};
const std::vector<ErrorCode>& error_codes();
json version_info();

// Additions (beyond the original boundary) ---------------------------------

// Lower-case hex SHA-256 (FIPS 180-4) of the bytes; config_hash is
// sha256_hex(dump(config)).
std::string sha256_hex(std::string_view data);

// The run resources exactly as the OpenAPI document describes them (schemas
// Run, RunList, Trajectories). Optional helpers for the server: it fills a
// RunRecord from its store and serialises it here, so the responses and the
// document cannot drift apart.
struct RunRecord {
  std::string id;
  std::string name;
  std::string status;      // queued, running, done, failed, cancelled
  std::string created_at;  // RFC 3339, UTC
  std::string updated_at;  // RFC 3339, UTC
  int completed = 0;       // finished (agent, repetition) trials
  int total = 0;           // agents x repetitions
  std::string config_hash;
  json config;        // the normalised config (null: left out, as in lists)
  json summary;       // null until done; {agent name: summary_to_json(...)}
  std::string error;  // why it failed ("interrupted", ...); empty if none
};
json run_to_json(const RunRecord& run);
// {"runs": [...], "limit", "offset", "total", "next_offset"}; configs are
// left out of lists; next_offset is null on the last page.
json run_list_to_json(const std::vector<RunRecord>& runs, int limit, int offset, int total);
// One entry of GET /v1/runs/{id}/trajectories: {"agent", "rep", ...trial}
// where trial is trial_to_json(...) (as stored).
json trajectory_entry(const std::string& agent, int rep, json trial);
// Paging of GET /v1/runs/{id}/trajectories: `limit` trials a page (default
// and largest value), and a page ends early once its trials hold this many
// bytes of stored JSON (always at least one trial), so a response's size and
// the server's memory for it stay bounded whatever a run's trials hold.
inline constexpr int kTrajectoryPageDefault = 20;
inline constexpr int kTrajectoryPageMax = 200;
inline constexpr std::size_t kTrajectoryPageBytes = std::size_t{16} << 20;

// {"id", "trajectories": [entries], "limit", "offset", "total",
// "next_offset"}: `total` trials match the request's agent and rep;
// next_offset is where the next page starts (null on the last page).
json trajectories_to_json(const std::string& run_id, std::vector<json> entries, int limit,
                          int offset, long long total);

// The same answer as text, from the trials' stored JSON (each the text of
// trial_to_json, an object): spliced, never parsed, so a page costs its
// bytes once more in memory instead of a JSON tree ten times their size.
// The keys are those of trajectories_to_json; only their order differs.
struct StoredTrial {
  std::string agent;
  int rep = 0;
  std::string data;  // dump(trial_to_json(...))
};
std::string trajectories_text(const std::string& run_id, const std::vector<StoredTrial>& trials,
                              int limit, int offset, long long total);

}  // namespace efeplan::api
