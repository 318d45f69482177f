// Server configuration: command-line flags with environment fallbacks
// (flag > environment > default), printed once at start-up.
#pragma once

#include <cstddef>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace efeplan::server {

struct Config {
  std::string host = "127.0.0.1";
  int port = 8080;  // 0: any free port
  std::string db = "./data/efeplan.db";
  std::string web_root;         // empty: default_web_root()
  std::string api_key;          // empty: no authentication
  int threads = 16;             // threads executing requests (one request at a time each)
  int max_connections = 1024;   // open connections; beyond: 503 and close
  int max_inflight = 0;         // compute requests executing at once; 0: one per CPU
  int max_queued = -1;          // compute requests waiting; -1: no count limit
  int queue_target_ms = 200;    // admission: acceptable queueing delay of compute requests
  int queue_interval_ms = 500;  // admission: how long waits may stay above the target
  std::string allowed_hosts;    // comma-separated Host names served (besides the defaults)
  std::string allowed_origins;  // comma-separated Origins allowed (besides the server's own)
  int header_timeout_ms = 10000;   // a request's head, from its first byte
  int request_timeout_ms = 30000;  // its body, and writing its response
  int lease_ms = 10000;         // PostgreSQL: how long a claimed trial stays a server's
  int workers = 1;              // run workers: runs executing at once
  int run_threads = 1;          // threads per run (trials of one run in parallel)
  std::size_t queue_size = 16;  // runs that may wait
  int max_horizon = 50;
  int max_repetitions = 1000;
  int max_grid = 250;
  int max_steps = 500;
  long long max_moment_samples = 2'000'000;
  std::size_t max_body = 1 << 20;
  // Run cost quotas (api::run_cost): step evaluations of one run, numbers
  // its trajectories store, and step evaluations of every run queued or
  // executing together; 0: no limit.
  unsigned long long max_run_cost = 2'000'000'000ULL;
  unsigned long long max_run_values = 50'000'000ULL;
  int max_sweep_points = 256;   // runs one sweep may make
  int max_agents = 1000;        // agents in the store
  int max_agent_steps = 10000;  // history kept per agent (oldest pruned)
  unsigned long long max_queued_cost = 8'000'000'000ULL;
  int keep_alive_max = 100;        // requests per connection
  int shutdown_timeout_ms = 5000;  // bound for in-flight work on SIGINT/SIGTERM
  bool access_log = true;
};

struct ParseResult {
  std::optional<Config> config;  // nullopt: exit with `exit_code`
  int exit_code = 0;
  std::string output;         // --help text (stdout) or the error (stderr)
  bool show_version = false;  // --version: main prints it
};

// argv and an environment lookup (getenv in main, a map in tests).
ParseResult parse_config(const std::vector<std::string>& args,
                         const std::function<std::optional<std::string>(const char*)>& env);

std::string usage();

// The settings, one per line, as printed at start-up. The API key is never
// shown: only whether one is set.
std::string describe(const Config& config);

// Where the dashboard's files are when --web-root is not given: the
// installed share/efeplan/web beside the executable's prefix if it exists,
// else the web/ folder of the source tree this binary was built from.
std::string default_web_root();

// The CPUs the process's affinity mask allows (at least 1): the default of
// --max-inflight.
int usable_cpus();

// "a, B,c" -> {"a", "b", "c"}: a comma-separated flag value, trimmed and
// lowercase (host names and origins compare case-insensitively).
std::vector<std::string> split_list(const std::string& text);

}  // namespace efeplan::server
