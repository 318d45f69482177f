// Flag and environment parsing (see config.hpp).
#include "efeplan/server/config.hpp"
#include "efeplan/server/store.hpp"

#include <algorithm>
#include <charconv>
#include <filesystem>
#include <limits>
#include <sstream>
#include <system_error>
#include <thread>

#include <sched.h>

#ifndef EFEPLAN_SOURCE_WEB_ROOT
#define EFEPLAN_SOURCE_WEB_ROOT "web"
#endif
#ifndef EFEPLAN_INSTALL_WEB_ROOT_REL
#define EFEPLAN_INSTALL_WEB_ROOT_REL "share/efeplan/web"
#endif

namespace efeplan::server {

namespace {

enum class Kind { kString, kInt, kSize, kFlag };

struct Option {
  const char* flag;  // without the leading dashes
  const char* env;   // nullptr: no environment fallback
  Kind kind;
  long long min, max;
  const char* help;
  std::function<void(Config&, const std::string&, long long)> set;
};

const std::vector<Option>& options() {
  static const std::vector<Option> opts = {
      {"host", "EFEPLAN_HOST", Kind::kString, 0, 0, "address to listen on (default 127.0.0.1)",
       [](Config& c, const std::string& v, long long) { c.host = v; }},
      {"port", "EFEPLAN_PORT", Kind::kInt, 0, 65535,
       "port (default 8080; 0 picks a free one and prints it)",
       [](Config& c, const std::string&, long long v) { c.port = static_cast<int>(v); }},
      {"db", "EFEPLAN_DB", Kind::kString, 0, 0,
       "SQLite file for runs (default ./data/efeplan.db; its folder is created), or a "
       "postgresql://user@host:port/db URI: a database several servers share",
       [](Config& c, const std::string& v, long long) { c.db = v; }},
      {"web-root", "EFEPLAN_WEB_ROOT", Kind::kString, 0, 0,
       "folder of the dashboard's files (default: share/efeplan/web of the install, else "
       "the source tree's web/)",
       [](Config& c, const std::string& v, long long) { c.web_root = v; }},
      {"api-key", "EFEPLAN_API_KEY", Kind::kString, 0, 0,
       "when set, /v1/ requests need 'Authorization: Bearer <key>'",
       [](Config& c, const std::string& v, long long) { c.api_key = v; }},
      {"threads", "EFEPLAN_THREADS", Kind::kInt, 1, 1024,
       "threads executing requests, one complete request at a time each; one is always "
       "kept from compute requests (default 16)",
       [](Config& c, const std::string&, long long v) { c.threads = static_cast<int>(v); }},
      {"max-connections", "EFEPLAN_MAX_CONNECTIONS", Kind::kInt, 1, 1000000,
       "open connections; a new one beyond this gets 503 and is closed (default 1024)",
       [](Config& c, const std::string&, long long v) {
         c.max_connections = static_cast<int>(v);
       }},
      {"max-inflight", "EFEPLAN_MAX_INFLIGHT", Kind::kInt, 0, 1024,
       "compute requests (POST filter, efe, plan, landscape, runs) executing at once; "
       "0: one per CPU the affinity mask allows (default 0)",
       [](Config& c, const std::string&, long long v) { c.max_inflight = static_cast<int>(v); }},
      {"max-queued", "EFEPLAN_MAX_QUEUED", Kind::kInt, 0, 100000,
       "optional: compute requests that may wait for --max-inflight, beyond which 503 with "
       "Retry-After at once (default: no count limit; --queue-target-ms decides, and "
       "--max-connections bounds the queue)",
       [](Config& c, const std::string&, long long v) { c.max_queued = static_cast<int>(v); }},
      {"queue-target-ms", "EFEPLAN_QUEUE_TARGET_MS", Kind::kInt, 1, 600000,
       "queueing delay a compute request may see: one expected to wait longer, or any "
       "while every one has waited longer for --queue-interval-ms, gets 503 with "
       "Retry-After (default 200)",
       [](Config& c, const std::string&, long long v) {
         c.queue_target_ms = static_cast<int>(v);
       }},
      {"queue-interval-ms", "EFEPLAN_QUEUE_INTERVAL_MS", Kind::kInt, 1, 600000,
       "how long waits may stay over --queue-target-ms before compute requests are "
       "refused: bursts shorter than this are queued, not refused (default 500)",
       [](Config& c, const std::string&, long long v) {
         c.queue_interval_ms = static_cast<int>(v);
       }},
      {"allowed-hosts", "EFEPLAN_ALLOWED_HOSTS", Kind::kString, 0, 0,
       "comma-separated host names served besides IP addresses, localhost, *.localhost "
       "and --host; others get 421 (DNS rebinding); '*' serves any",
       [](Config& c, const std::string& v, long long) { c.allowed_hosts = v; }},
      {"allowed-origins", "EFEPLAN_ALLOWED_ORIGINS", Kind::kString, 0, 0,
       "comma-separated origins (scheme://host[:port]) whose pages may send requests "
       "besides the server's own; others get 403 (cross-site requests); '*' allows any",
       [](Config& c, const std::string& v, long long) { c.allowed_origins = v; }},
      {"header-timeout-ms", "EFEPLAN_HEADER_TIMEOUT_MS", Kind::kInt, 100, 3600000,
       "time for a request's line and headers to arrive, from its first byte; then 408 "
       "(default 10000)",
       [](Config& c, const std::string&, long long v) {
         c.header_timeout_ms = static_cast<int>(v);
       }},
      {"request-timeout-ms", "EFEPLAN_REQUEST_TIMEOUT_MS", Kind::kInt, 100, 3600000,
       "time for a request's body to arrive, and for its response to be written "
       "(default 30000)",
       [](Config& c, const std::string&, long long v) {
         c.request_timeout_ms = static_cast<int>(v);
       }},
      {"lease-ms", "EFEPLAN_LEASE_MS", Kind::kInt, 200, 3600000,
       "with --db postgresql://...: how long a claimed trial stays this server's without "
       "renewal (renewed every quarter of it); a dead server's trials are taken over after it "
       "(default 10000)",
       [](Config& c, const std::string&, long long v) { c.lease_ms = static_cast<int>(v); }},
      {"workers", "EFEPLAN_WORKERS", Kind::kInt, 1, 64, "runs executed at once (default 1)",
       [](Config& c, const std::string&, long long v) { c.workers = static_cast<int>(v); }},
      {"run-threads", "EFEPLAN_RUN_THREADS", Kind::kInt, 1, 64,
       "threads per run for its trials (default 1)",
       [](Config& c, const std::string&, long long v) { c.run_threads = static_cast<int>(v); }},
      {"queue-size", "EFEPLAN_QUEUE_SIZE", Kind::kSize, 1, 100000,
       "runs that may wait for a worker; beyond it POST /v1/runs answers 503 (default 16)",
       [](Config& c, const std::string&, long long v) {
         c.queue_size = static_cast<std::size_t>(v);
       }},
      {"max-horizon", "EFEPLAN_MAX_HORIZON", Kind::kInt, 1, 10000, "default 50",
       [](Config& c, const std::string&, long long v) { c.max_horizon = static_cast<int>(v); }},
      {"max-repetitions", "EFEPLAN_MAX_REPETITIONS", Kind::kInt, 1, 1000000, "default 1000",
       [](Config& c, const std::string&, long long v) { c.max_repetitions = static_cast<int>(v); }},
      {"max-grid", "EFEPLAN_MAX_GRID", Kind::kInt, 1, 10000,
       "landscape points per axis (default 250)",
       [](Config& c, const std::string&, long long v) { c.max_grid = static_cast<int>(v); }},
      {"max-moment-samples", "EFEPLAN_MAX_MOMENT_SAMPLES", Kind::kSize, 100, 1LL << 32,
       "Monte Carlo samples of one /v1/moments reference; an error map may draw ten times "
       "as many in all (default 2000000)",
       [](Config& c, const std::string&, long long v) { c.max_moment_samples = v; }},
      {"max-steps", "EFEPLAN_MAX_STEPS", Kind::kInt, 1, 1000000,
       "steps of a run or a filter request (default 500)",
       [](Config& c, const std::string&, long long v) { c.max_steps = static_cast<int>(v); }},
      {"max-body", "EFEPLAN_MAX_BODY", Kind::kSize, 1, 1LL << 30,
       "request body limit in bytes, larger bodies get 413 (default 1048576)",
       [](Config& c, const std::string&, long long v) {
         c.max_body = static_cast<std::size_t>(v);
       }},
      {"max-run-cost", "EFEPLAN_MAX_RUN_COST", Kind::kSize, 0, 1LL << 62,
       "a run's cost quota in planner step evaluations: agents x repetitions x steps x "
       "horizon x solver max_evaluations; beyond, POST /v1/runs answers 422; 0: none "
       "(default 2000000000)",
       [](Config& c, const std::string&, long long v) {
         c.max_run_cost = static_cast<unsigned long long>(v);
       }},
      {"max-run-values", "EFEPLAN_MAX_RUN_VALUES", Kind::kSize, 0, 1LL << 62,
       "numbers a run's trajectories may store (about 20 bytes each in the database); "
       "beyond, POST /v1/runs answers 422; 0: none (default 50000000)",
       [](Config& c, const std::string&, long long v) {
         c.max_run_values = static_cast<unsigned long long>(v);
       }},
      {"max-sweep-points", "EFEPLAN_MAX_SWEEP_POINTS", Kind::kInt, 1, 100000,
       "runs one sweep may make (the product of its grid's value lists); beyond, POST "
       "/v1/sweeps answers 422 (default 256)",
       [](Config& c, const std::string&, long long v) {
         c.max_sweep_points = static_cast<int>(v);
       }},
      {"max-agents", "EFEPLAN_MAX_AGENTS", Kind::kInt, 1, 10000000,
       "agents the store may hold (all servers together on PostgreSQL); beyond, POST "
       "/v1/agents answers 409 too_many_agents (default 1000)",
       [](Config& c, const std::string&, long long v) { c.max_agents = static_cast<int>(v); }},
      {"max-agent-steps", "EFEPLAN_MAX_AGENT_STEPS", Kind::kInt, 1, 100000000,
       "steps of history kept per agent; past it the oldest are pruned as each new step is "
       "stored, and the agent goes on (default 10000)",
       [](Config& c, const std::string&, long long v) {
         c.max_agent_steps = static_cast<int>(v);
       }},
      {"max-queued-cost", "EFEPLAN_MAX_QUEUED_COST", Kind::kSize, 0, 1LL << 62,
       "summed cost (as --max-run-cost) of the runs queued or executing; a run past it is "
       "refused with 503 and Retry-After (one run alone always fits); 0: none "
       "(default 8000000000)",
       [](Config& c, const std::string&, long long v) {
         c.max_queued_cost = static_cast<unsigned long long>(v);
       }},
      {"keep-alive-max", "EFEPLAN_KEEP_ALIVE_MAX", Kind::kInt, 1, 1000000,
       "requests served on one connection before it is closed (default 100)",
       [](Config& c, const std::string&, long long v) { c.keep_alive_max = static_cast<int>(v); }},
      {"shutdown-timeout-ms", "EFEPLAN_SHUTDOWN_TIMEOUT_MS", Kind::kInt, 0, 600000,
       "how long SIGINT/SIGTERM waits for running work to stop (default 5000)",
       [](Config& c, const std::string&, long long v) {
         c.shutdown_timeout_ms = static_cast<int>(v);
       }},
      {"no-access-log", "EFEPLAN_NO_ACCESS_LOG", Kind::kFlag, 0, 0,
       "do not write one line per request to stderr",
       [](Config& c, const std::string&, long long) { c.access_log = false; }},
  };
  return opts;
}

bool parse_number(const std::string& s, long long& out) {
  if (s.empty()) return false;
  const char* end = s.data() + s.size();
  auto [p, ec] = std::from_chars(s.data(), end, out);
  return ec == std::errc() && p == end;
}

// Applies one value; an error message or "".
std::string apply(const Option& o, const std::string& value, const std::string& source, Config& c) {
  long long n = 0;
  if (o.kind == Kind::kInt || o.kind == Kind::kSize) {
    if (!parse_number(value, n) || n < o.min || n > o.max) {
      return source + ": expected an integer in [" + std::to_string(o.min) + ", " +
             std::to_string(o.max) + "], got '" + value + "'";
    }
  } else if (o.kind == Kind::kFlag) {
    if (!(value.empty() || value == "1" || value == "true" || value == "yes")) {
      if (value == "0" || value == "false" || value == "no") return "";
      return source + ": expected 1/0, true/false or yes/no, got '" + value + "'";
    }
  }
  o.set(c, value, n);
  return "";
}

}  // namespace

std::string usage() {
  std::ostringstream out;
  out << "usage: efeplan-server [options]\n\n"
         "Serves the efeplan v1 HTTP API and the dashboard; runs are stored in SQLite.\n"
         "Each option can also be set by the environment variable shown; a flag wins.\n\n";
  for (const Option& o : options()) {
    std::string left = std::string("  --") + o.flag;
    if (o.kind != Kind::kFlag) left += o.kind == Kind::kString ? "=TEXT" : "=N";
    out << left;
    const std::size_t pad = left.size() < 30 ? 30 - left.size() : 1;
    out << std::string(pad, ' ') << o.help;
    if (o.env != nullptr) out << " [" << o.env << "]";
    out << "\n";
  }
  out << "  --help" << std::string(24, ' ') << "this text\n";
  out << "  --version" << std::string(21, ' ') << "the version\n";
  out << "\nSIGINT/SIGTERM stop the server: running runs are marked failed (interrupted),\n"
         "queued runs stay queued and resume at the next start.\n";
  return out.str();
}

ParseResult parse_config(const std::vector<std::string>& args,
                         const std::function<std::optional<std::string>(const char*)>& env) {
  ParseResult result;
  Config c;
  // Environment first, flags override.
  for (const Option& o : options()) {
    if (o.env == nullptr) continue;
    if (auto v = env(o.env)) {
      if (auto err = apply(o, *v, o.env, c); !err.empty()) {
        result.exit_code = 2;
        result.output = "efeplan-server: " + err + "\n";
        return result;
      }
    }
  }
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a == "--help" || a == "-h") {
      result.output = usage();
      return result;
    }
    if (a == "--version") {
      result.show_version = true;
      return result;
    }
    if (a.rfind("--", 0) != 0) {
      result.exit_code = 2;
      result.output = "efeplan-server: unexpected argument '" + a + "' (see --help)\n";
      return result;
    }
    std::string name = a.substr(2);
    std::optional<std::string> value;
    if (auto eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name.resize(eq);
    }
    const Option* opt = nullptr;
    for (const Option& o : options()) {
      if (name == o.flag) opt = &o;
    }
    if (opt == nullptr) {
      result.exit_code = 2;
      result.output = "efeplan-server: unknown option --" + name + " (see --help)\n";
      return result;
    }
    if (!value && opt->kind != Kind::kFlag) {
      if (i + 1 >= args.size()) {
        result.exit_code = 2;
        result.output = "efeplan-server: --" + name + " needs a value\n";
        return result;
      }
      value = args[++i];
    }
    if (auto err = apply(*opt, value.value_or(""), "--" + name, c); !err.empty()) {
      result.exit_code = 2;
      result.output = "efeplan-server: " + err + "\n";
      return result;
    }
  }
  if (c.web_root.empty()) c.web_root = default_web_root();
  if (c.max_inflight == 0) {
    c.max_inflight = usable_cpus();
  }
  if (c.db.empty()) {
    result.exit_code = 2;
    result.output = "efeplan-server: --db must not be empty\n";
    return result;
  }
  result.config = c;
  return result;
}

std::string describe(const Config& c) {
  std::ostringstream out;
  out << "  host            " << c.host << "\n"
      << "  port            " << c.port << (c.port == 0 ? " (any free port)" : "") << "\n"
      << "  db              " << redact_db(c.db) << "\n"
      << "  lease-ms        " << c.lease_ms << (is_postgres_uri(c.db) ? "" : " (PostgreSQL only)")
      << "\n"
      << "  web-root        " << c.web_root << "\n"
      << "  api-key         " << (c.api_key.empty() ? "not set (no authentication)" : "set") << "\n"
      << "  threads         " << c.threads << "\n"
      << "  max-connections " << c.max_connections << "\n"
      << "  max-inflight    " << c.max_inflight << "\n"
      << "  max-queued      "
      << (c.max_queued < 0 ? std::string("no count limit") : std::to_string(c.max_queued)) << "\n"
      << "  queue-target-ms " << c.queue_target_ms << "\n"
      << "  queue-interval-ms " << c.queue_interval_ms << "\n"
      << "  allowed-hosts   " << (c.allowed_hosts.empty() ? "(IP addresses, localhost, --host)" : c.allowed_hosts) << "\n"
      << "  allowed-origins " << (c.allowed_origins.empty() ? "(the server's own)" : c.allowed_origins) << "\n"
      << "  header-timeout-ms  " << c.header_timeout_ms << "\n"
      << "  request-timeout-ms " << c.request_timeout_ms << "\n"
      << "  workers         " << c.workers << "\n"
      << "  run-threads     " << c.run_threads << "\n"
      << "  queue-size      " << c.queue_size << "\n"
      << "  max-horizon     " << c.max_horizon << "\n"
      << "  max-repetitions " << c.max_repetitions << "\n"
      << "  max-grid        " << c.max_grid << "\n"
      << "  max-steps       " << c.max_steps << "\n"
      << "  max-moment-samples " << c.max_moment_samples << "\n"
      << "  max-body        " << c.max_body << "\n"
      << "  max-run-cost    " << c.max_run_cost << "\n"
      << "  max-run-values  " << c.max_run_values << "\n"
      << "  max-sweep-points " << c.max_sweep_points << "\n"
      << "  max-agents      " << c.max_agents << "\n"
      << "  max-agent-steps " << c.max_agent_steps << "\n"
      << "  max-queued-cost " << c.max_queued_cost << "\n"
      << "  keep-alive-max  " << c.keep_alive_max << "\n"
      << "  shutdown-timeout-ms " << c.shutdown_timeout_ms << "\n"
      << "  access-log      " << (c.access_log ? "on" : "off") << "\n";
  return out.str();
}

std::vector<std::string> split_list(const std::string& text) {
  std::vector<std::string> out;
  std::size_t i = 0;
  while (i <= text.size()) {
    const std::size_t comma = std::min(text.find(',', i), text.size());
    std::string item = text.substr(i, comma - i);
    while (!item.empty() && (item.front() == ' ' || item.front() == '\t')) item.erase(0, 1);
    while (!item.empty() && (item.back() == ' ' || item.back() == '\t')) item.pop_back();
    for (char& ch : item) {
      if (ch >= 'A' && ch <= 'Z') ch = static_cast<char>(ch - 'A' + 'a');
    }
    if (!item.empty()) out.push_back(item);
    i = comma + 1;
  }
  return out;
}

int usable_cpus() {
  // The CPUs this process may run on: a cpuset (taskset, docker
  // --cpuset-cpus) limits them below the machine's count.
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof(set), &set) == 0) {
    const int n = CPU_COUNT(&set);
    if (n > 0) return n;
  }
  return static_cast<int>(std::max(1U, std::thread::hardware_concurrency()));
}

std::string default_web_root() {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    // <prefix>/bin/efeplan-server -> <prefix>/share/efeplan/web
    const fs::path installed = exe.parent_path().parent_path() / EFEPLAN_INSTALL_WEB_ROOT_REL;
    if (fs::is_directory(installed, ec)) return installed.string();
  }
  return EFEPLAN_SOURCE_WEB_ROOT;
}

}  // namespace efeplan::server
