// The workers of one server on a shared store (PostgreSQL): each claims one
// trial at a time (TrialLeases::claim), simulates it from its seed
// (derive_seed(run seed, rep), as run_monte_carlo does, so a trial is the
// same on any server), and records it under its lease. A heartbeat renews
// the leases every lease/4; a trial whose claim is gone (taken over after
// this server stalled, or its run cancelled or deleted by any server) is
// cancelled at its next planning step. The server that records a run's last
// trial writes its summary; if it dies first, the next idle claimer does.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "efeplan/api/api.hpp"
#include "efeplan/server/store.hpp"

namespace efeplan::server {

class ClusterWorkers {
 public:
  struct Options {
    int workers = 1;        // trials simulated at once by this server
    int lease_ms = 10000;   // a claim's lease; renewed every lease/4
    int poll_ms = 100;      // how often an idle worker asks for work
    std::string owner;      // this server's name in the claims table (unique)
    api::Limits limits;
  };
  // finalize(run id, spec): every trial is stored; write the summary.
  using Finalize = std::function<void(const std::string&, const api::RunSpec&)>;

  ClusterWorkers(Store& store, TrialLeases& leases, Options options, Finalize finalize);
  ~ClusterWorkers();
  ClusterWorkers(const ClusterWorkers&) = delete;
  ClusterWorkers& operator=(const ClusterWorkers&) = delete;

  void start();
  // Stops claiming; trials in flight are cancelled and their claims given
  // back, so another server takes them at once. Waits for the threads.
  void stop();
  // A run was submitted here: idle workers ask at once.
  void wake();
  // Trials of `run_id` in flight here stop at their next planning step.
  void cancel_run(const std::string& run_id);
  [[nodiscard]] int in_flight() const;
  // Since start: trials this server stored, and the seconds its workers
  // spent in the store (claims and records: the per-trial overhead) and in
  // simulating.
  struct Stats {
    long long recorded = 0;
    double store_seconds = 0;
    double simulate_seconds = 0;
  };
  [[nodiscard]] Stats stats() const;
  [[nodiscard]] const std::string& owner() const { return options_.owner; }

 private:
  struct Flight {
    std::string key;  // "run_id/agent/rep", as renew() reports
    std::string run_id;
    std::chrono::steady_clock::time_point since;
    std::atomic<bool> cancel{false};
  };
  void worker_loop();
  void heartbeat_loop();
  // `registered` is called once the claim is a flight the heartbeat sees.
  void run_claim(const Claim& claim, const std::function<void()>& registered);
  std::shared_ptr<const api::RunSpec> spec_for(const std::string& run_id,
                                               const std::string& config);
  // Waits up to `ms` or until woken or stopping.
  void idle_wait(int ms);

  Store& store_;
  TrialLeases& leases_;
  Options options_;
  Finalize finalize_;
  std::atomic<bool> stopping_{false};
  std::atomic<long long> recorded_{0};
  std::atomic<int> claiming_{0};  // workers between a claim and its flight
  std::atomic<long long> store_ns_{0};
  std::atomic<long long> simulate_ns_{0};
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  bool woken_ = false;
  std::vector<std::shared_ptr<Flight>> flights_;
  std::map<std::string, std::shared_ptr<const api::RunSpec>> specs_;  // by run id
  std::vector<std::thread> threads_;
  std::thread heartbeat_;
};

// A name for this server in the claims table: host, pid and a random part.
std::string make_owner_name();

}  // namespace efeplan::server
