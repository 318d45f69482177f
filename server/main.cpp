// efeplan-server: the v1 HTTP API, the run store and the dashboard's files.
//
// Start-up: configuration (flags, environment) printed once; the store is
// opened and migrated; runs a crash left running are marked failed
// ("interrupted"); queued runs go back on the queue; the socket is bound and
// "listening on http://HOST:PORT" is printed (with the real port when --port
// is 0).
// SIGINT / SIGTERM: stop accepting and finish in-flight requests, cancel
// running runs (marked failed, "interrupted"), close the database, exit 0.
#include <pthread.h>
#include <sys/resource.h>
#include <csignal>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "efeplan/api/api.hpp"  // before httplib.h (see http.hpp)
#include "efeplan/server/config.hpp"
#include "efeplan/server/http.hpp"
#include "efeplan/server/metrics.hpp"
#include "efeplan/server/queue.hpp"
#include "efeplan/server/routes.hpp"
#include "efeplan/server/runs.hpp"
#include "efeplan/server/store.hpp"

namespace {

using efeplan::server::Config;

void say(const std::string& text) {
  std::fputs(text.c_str(), stdout);
  std::fflush(stdout);
}

void note(const std::string& text) {
  std::fprintf(stderr, "%s\n", text.c_str());
  std::fflush(stderr);
}

int serve(const Config& config, const sigset_t& signals) {
  using namespace efeplan::server;
  std::unique_ptr<Store> store;
  try {
    store = open_store(config.db);
  } catch (const StoreError& e) {
    note(std::string("efeplan-server: cannot open the database: ") + e.what());
    return 1;
  }
  Metrics metrics;
  auto queue = std::make_unique<JobQueue>(config.workers, config.queue_size);
  RunService::Options run_options;
  run_options.limits = limits_from(config);
  run_options.run_threads = config.run_threads;
  run_options.max_queued_cost = config.max_queued_cost;
  // On a shared store every trial is its own job: as many at once as the
  // runs x threads a single server would execute.
  run_options.cluster_workers = config.workers * config.run_threads;
  run_options.lease_ms = config.lease_ms;
  std::unique_ptr<RunService> runs;
  // Start-up recovery writes to the store; a failure there is reported and
  // ends the process with status 1, not with an uncaught exception.
  try {
    // A shared store's runs may be running on other servers: their trials'
    // leases, not this start, decide what was interrupted.
    if (store->leases() == nullptr) {
      if (const int n =
              store->mark_interrupted("the server stopped while the run was in progress");
          n > 0) {
        note("recovered " + std::to_string(n) + " interrupted run(s): marked failed");
      }
    }
    runs = std::make_unique<RunService>(*store, *queue, run_options);
    if (runs->clustered()) {
      runs->start_cluster();
      note("store " + store->describe() + ": claiming trials as " + runs->cluster_owner() +
           " with a " + std::to_string(config.lease_ms) + " ms lease, " +
           std::to_string(run_options.cluster_workers) + " at a time");
    }
    if (const int n = runs->resume_queued(); n > 0) {
      note("resumed " + std::to_string(n) + " queued run(s)");
    }
  } catch (const StoreError& e) {
    note(std::string("efeplan-server: start-up recovery failed on the database: ") + e.what());
    return 1;
  }

  Routes routes(config, *store, *queue, *runs, metrics);
  FrontDoorOptions door;
  door.threads = config.threads;
  door.max_connections = config.max_connections;
  door.max_inflight = config.max_inflight;
  door.max_queued = config.max_queued;
  door.queue_target = std::chrono::milliseconds(config.queue_target_ms);
  door.queue_interval = std::chrono::milliseconds(config.queue_interval_ms);
  door.policy.api_key = config.api_key;
  door.policy.allowed_hosts = split_list(config.allowed_hosts);
  // The name the server was told to listen on is its own.
  door.policy.allowed_hosts.push_back(split_list(config.host).empty() ? std::string()
                                                                       : split_list(config.host)[0]);
  door.policy.allowed_origins = split_list(config.allowed_origins);
  door.header_timeout = std::chrono::milliseconds(config.header_timeout_ms);
  door.request_timeout = std::chrono::milliseconds(config.request_timeout_ms);
  door.keep_alive_max = config.keep_alive_max;
  door.max_body = config.max_body;
  FrontDoorEvents events;
  events.answered = [&routes](std::string_view method, std::string_view path, int status,
                              std::string_view code, std::string_view request_id) {
    routes.front_door_answered(method, path, status, code, request_id);
  };
  events.cut_off = [&metrics](std::string_view route) { metrics.observe_cut_off(route); };
  HttpServer http(door, std::move(events));
  routes.set_front_door_stats([&http] { return http.front_door_stats(); });
  routes.install(http);

  int port = config.port;
  if (port == 0) {
    port = http.bind_to_any_port(config.host);
    if (port <= 0) {
      note("efeplan-server: cannot bind " + config.host + " to a free port");
      return 1;
    }
  } else if (!http.bind_to_port(config.host, port)) {
    // Without SO_REUSEPORT (http.hpp) a port another server listens on
    // cannot be bound: say so rather than split requests between the two.
    note("efeplan-server: cannot listen on " + config.host + ":" + std::to_string(port) +
         ": the address is in use (is another efeplan-server or another program listening "
         "there?) or cannot be bound; pick another --port");
    return 1;
  }
  if (!http.set_backlog(1024)) note("efeplan-server: could not widen the accept queue");
  const std::string host_text =
      config.host.find(':') != std::string::npos ? "[" + config.host + "]" : config.host;
  say("listening on http://" + host_text + ":" + std::to_string(port) + "\n");

  // Signals are blocked in every thread; this one waits for them.
  std::atomic<bool> done{false};
  std::atomic<bool> stopping{false};
  std::thread waiter([&] {
    while (!done.load()) {
      timespec tick{0, 50L * 1000 * 1000};
      const int sig = sigtimedwait(&signals, nullptr, &tick);
      if (sig > 0 && !stopping.exchange(true)) {
        note(std::string("received ") + (sig == SIGINT ? "SIGINT" : "SIGTERM") + ": stopping");
      }
      // stop() only acts once listen() runs, so repeat until it returns.
      if (stopping.load()) http.stop();
    }
  });

  const bool listened = http.listen_after_bind();
  done = true;
  waiter.join();
  if (!listened && !stopping.load()) note("efeplan-server: the listener failed");

  // No request is in flight any more; stop the runs. A shared store's
  // trials in flight are given back to the other servers.
  runs->stop_cluster();
  std::vector<std::string> dropped;
  const bool joined =
      queue->shutdown(std::chrono::milliseconds(config.shutdown_timeout_ms), &dropped);
  if (!dropped.empty()) {
    note(std::to_string(dropped.size()) + " queued run(s) stay queued for the next start");
  }
  if (!joined) {
    // A run did not reach a cancellation check in time: record it and leave
    // without touching the store the worker still holds (WAL keeps the file
    // consistent).
    try {
      store->mark_interrupted("the server stopped while the run was in progress");
    } catch (const StoreError& e) {
      note(std::string("efeplan-server: could not mark the run interrupted: ") + e.what() +
           " (the next start does)");
    }
    note("efeplan-server: a run did not stop within the shutdown timeout; exiting");
    std::fflush(nullptr);
    std::_Exit(0);
  }
  runs.reset();
  queue.reset();
  store.reset();  // checkpoints the WAL and closes the file
  note("efeplan-server: stopped");
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace efeplan::server;
  const std::vector<std::string> args(argv + 1, argv + argc);
  ParseResult parsed = parse_config(args, [](const char* name) -> std::optional<std::string> {
    const char* v = std::getenv(name);  // NOLINT(concurrency-mt-unsafe): before any thread
    if (v == nullptr) return std::nullopt;
    return std::string(v);
  });
  if (parsed.show_version) {
    say(efeplan::api::dump(efeplan::api::version_info()) + "\n");
    return 0;
  }
  if (!parsed.config) {
    if (parsed.exit_code == 0) {
      say(parsed.output);
    } else {
      std::fputs(parsed.output.c_str(), stderr);
    }
    return parsed.exit_code;
  }
  const Config& config = *parsed.config;

  // Block SIGINT/SIGTERM before any thread starts, so only the waiter sees
  // them; a closed client socket must not kill the process.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  signal(SIGPIPE, SIG_IGN);

  // Every open connection is a descriptor: raise the soft limit to the hard
  // one so that --max-connections, not EMFILE, is what refuses clients.
  rlimit files{};
  if (getrlimit(RLIMIT_NOFILE, &files) == 0 && files.rlim_cur < files.rlim_max) {
    files.rlim_cur = files.rlim_max;
    setrlimit(RLIMIT_NOFILE, &files);
  }

  say("efeplan-server " + efeplan::api::version_info().value("version", std::string("?")) +
      " starting with\n" + describe(config));
  return serve(config, signals);
}
