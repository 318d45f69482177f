// Monte Carlo runs as a service: validates a request (api::parse_run), writes
// the run row, queues it, executes it on a worker with the numerical core's
// run_monte_carlo, and stores every finished trial in its own transaction and
// the summary at the end. Reads come back in the wire forms of the api layer.
#pragma once

#include <chrono>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <string>

#include "efeplan/api/api.hpp"
#include "efeplan/server/cluster.hpp"
#include "efeplan/server/queue.hpp"
#include "efeplan/server/store.hpp"

namespace efeplan::server {

// The server is saturated: answered with 503 (or 429) and a Retry-After.
class SaturatedError : public api::ApiError {
 public:
  SaturatedError(int status, std::string code, std::string message, int retry_after_s)
      : api::ApiError(status, std::move(code), std::move(message)), retry_after_s_(retry_after_s) {}
  [[nodiscard]] int retry_after_s() const { return retry_after_s_; }

 private:
  int retry_after_s_;
};

class RunService {
 public:
  struct Options {
    api::Limits limits;
    int run_threads = 1;
    // How long DELETE waits for a running run to reach its next cancellation
    // check (the core checks at every planning step).
    std::chrono::milliseconds cancel_wait{3000};
    // The summed cost (api::run_cost, step evaluations) of the runs queued
    // or executing; a run that would take it past this is refused with 503
    // and Retry-After. 0: no limit.
    unsigned long long max_queued_cost = 0;
    // On a shared store (PostgreSQL): this server's trial workers, their
    // lease and how often an idle one asks for work.
    int cluster_workers = 1;
    int lease_ms = 10000;
    int poll_ms = 100;
    std::string owner;  // empty: make_owner_name()
  };

  RunService(Store& store, JobQueue& queue, Options options);
  ~RunService();
  RunService(const RunService&) = delete;
  RunService& operator=(const RunService&) = delete;

  // A shared store (Store::leases()): runs are not executed by this
  // process's job queue but trial by trial by the ClusterWorkers of every
  // server on the database. start_cluster() starts this server's;
  // stop_cluster() stops them, giving their claims back.
  [[nodiscard]] bool clustered() const { return leases_ != nullptr; }
  void start_cluster();
  void stop_cluster();
  // The trial workers' figures (nullopt unless clustered and started).
  [[nodiscard]] std::optional<ClusterWorkers::Stats> cluster_stats() const;
  [[nodiscard]] int cluster_in_flight() const { return cluster_ ? cluster_->in_flight() : 0; }
  // This server's name in the claims table ("" unless clustered and started).
  [[nodiscard]] std::string cluster_owner() const { return cluster_ ? cluster_->owner() : ""; }

  // POST /v1/runs: {"id", "status": "queued", "config_hash"}. Throws ApiError
  // (422 for a bad request, 503 SaturatedError when the queue is full); on any
  // failure nothing is left in the store.
  api::json submit(const api::json& request);
  // A sweep's point: as submit(), but on a shared store the runs a sweep
  // adds are bounded by the sweep's own limits, not --queue-size.
  api::json submit_point(const api::json& request);

  // Start-up: queued runs of an earlier process go back on the queue (from
  // their stored config). Returns how many.
  int resume_queued();

  // GET /v1/runs/{id}; throws 404.
  [[nodiscard]] api::json get(const std::string& id) const;
  // GET /v1/runs, newest first: the runs `filter` selects, one page.
  [[nodiscard]] api::json list(int limit, int offset) const;
  [[nodiscard]] api::json list(const RunFilter& filter, int limit, int offset) const;
  // GET /v1/runs/{id}/trajectories; throws 404.
  // The JSON text (api::trajectories_text): one page, spliced from the
  // stored trials.
  [[nodiscard]] std::string trajectories(const std::string& id, const TrialFilter& filter) const;
  // DELETE /v1/runs/{id}: cancels it if queued or running, then removes it.
  // Returns the status it had. Throws 404.
  std::string remove(const std::string& id);
  // POST /v1/runs/{id}/cancel: a queued or running run stops (on every
  // server) and becomes cancelled, keeping its finished trials and their
  // summary. Returns the run as GET shows it; throws 404, or 409 when the
  // run has finished already.
  api::json cancel(const std::string& id);
  // The summary ({agent name: summary_to_json}) of the trials the store
  // holds for the run, each agent's in repetition order: the one function
  // every path uses, so a summary is the same whichever server or store
  // ran the trials.
  [[nodiscard]] std::string summary_from_store(const std::string& id,
                                               const api::RunSpec& spec) const;
  // The summed cost of the runs queued or executing (step evaluations).
  [[nodiscard]] unsigned long long queued_cost() const;

 private:
  void execute(const std::string& id, const api::RunSpec& spec, const CancelToken& token);
  bool enqueue(JobQueue::Reservation&& slot, const std::string& id,
               const std::shared_ptr<const api::RunSpec>& spec, std::shared_ptr<void> ticket);
  std::string new_id();
  api::json submit_shared(const api::RunSpec& spec, bool bounded_by_queue);
  // Every trial is stored (shared store): the summary, and done.
  void finalize(const std::string& id, const api::RunSpec& spec);
  // Takes `cost` from the queued-cost budget; the returned ticket gives it
  // back when the run's job is done or dropped. Throws SaturatedError.
  std::shared_ptr<void> take_cost(unsigned long long cost);

  Store& store_;
  JobQueue& queue_;
  Options options_;
  TrialLeases* leases_ = nullptr;
  std::unique_ptr<ClusterWorkers> cluster_;
  std::mutex id_mutex_;
  std::mt19937_64 id_rng_;
  std::shared_ptr<std::mutex> cost_mutex_ = std::make_shared<std::mutex>();
  std::shared_ptr<unsigned long long> queued_cost_ = std::make_shared<unsigned long long>(0);
};

// RFC 3339 UTC with milliseconds: 2026-01-31T12:34:56.789Z.
std::string format_time(int64_t ms_since_epoch);

}  // namespace efeplan::server
