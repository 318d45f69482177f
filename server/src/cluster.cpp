// Claiming, simulating and recording trials on a shared store (cluster.hpp).
#include "efeplan/server/cluster.hpp"

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <exception>
#include <random>
#include <set>
#include <utility>

#include "efeplan/rng.hpp"
#include "efeplan/simulation.hpp"

namespace efeplan::server {

namespace {

void log_line(const std::string& text) {
  std::fprintf(stderr, "%s\n", text.c_str());
  std::fflush(stderr);
}

}  // namespace

std::string make_owner_name() {
  char host[256] = {};
  if (gethostname(host, sizeof host - 1) != 0) host[0] = '\0';
  std::random_device rd;
  char buf[320];
  std::snprintf(buf, sizeof buf, "%s:%d:%08x", host, static_cast<int>(getpid()), rd());
  return buf;
}

ClusterWorkers::ClusterWorkers(Store& store, TrialLeases& leases, Options options,
                               Finalize finalize)
    : store_(store), leases_(leases), options_(std::move(options)), finalize_(std::move(finalize)) {
  if (options_.owner.empty()) options_.owner = make_owner_name();
}

ClusterWorkers::~ClusterWorkers() { stop(); }

void ClusterWorkers::start() {
  stopping_ = false;
  for (int i = 0; i < std::max(1, options_.workers); ++i) {
    threads_.emplace_back([this] { worker_loop(); });
  }
  heartbeat_ = std::thread([this] { heartbeat_loop(); });
}

void ClusterWorkers::stop() {
  stopping_ = true;
  {
    std::lock_guard lock(mutex_);
    for (auto& f : flights_) f->cancel = true;
    woken_ = true;
  }
  wake_.notify_all();
  for (auto& t : threads_) {
    if (t.joinable()) t.join();
  }
  threads_.clear();
  if (heartbeat_.joinable()) heartbeat_.join();
}

void ClusterWorkers::wake() {
  {
    std::lock_guard lock(mutex_);
    woken_ = true;
  }
  wake_.notify_all();
}

void ClusterWorkers::cancel_run(const std::string& run_id) {
  std::lock_guard lock(mutex_);
  for (auto& f : flights_) {
    if (f->run_id == run_id) f->cancel = true;
  }
}

int ClusterWorkers::in_flight() const {
  std::lock_guard lock(mutex_);
  return static_cast<int>(flights_.size());
}

ClusterWorkers::Stats ClusterWorkers::stats() const {
  Stats s;
  s.recorded = recorded_.load();
  s.store_seconds = static_cast<double>(store_ns_.load()) * 1e-9;
  s.simulate_seconds = static_cast<double>(simulate_ns_.load()) * 1e-9;
  return s;
}

namespace {

long long ns_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - t0)
      .count();
}

}  // namespace

void ClusterWorkers::idle_wait(int ms) {
  std::unique_lock lock(mutex_);
  wake_.wait_for(lock, std::chrono::milliseconds(ms), [&] { return woken_ || stopping_.load(); });
  woken_ = false;
}

std::shared_ptr<const api::RunSpec> ClusterWorkers::spec_for(const std::string& run_id,
                                                             const std::string& config) {
  {
    std::lock_guard lock(mutex_);
    const auto it = specs_.find(run_id);
    if (it != specs_.end()) return it->second;
  }
  auto spec = std::make_shared<const api::RunSpec>(
      api::run_from_config(api::json::parse(config), options_.limits));
  std::lock_guard lock(mutex_);
  if (specs_.size() >= 64) specs_.clear();  // a few runs at a time are active
  specs_.emplace(run_id, spec);
  return spec;
}

void ClusterWorkers::worker_loop() {
  bool reported = false;  // one log line per outage, not one per poll
  while (!stopping_.load()) {
    std::optional<Claim> claim;
    // Until the claim is a flight (run_claim), the heartbeat must not take
    // it for an orphan.
    ++claiming_;
    bool window_open = true;
    const std::function<void()> close_window = [&] {
      if (window_open) --claiming_;
      window_open = false;
    };
    try {
      const auto t0 = std::chrono::steady_clock::now();
      claim = leases_.claim(options_.owner, options_.lease_ms);
      if (claim) store_ns_ += ns_since(t0);
      if (reported) log_line("cluster: the database answers again");
      reported = false;
    } catch (const StoreError& e) {
      close_window();
      if (!reported) log_line(std::string("cluster: cannot claim trials: ") + e.what());
      reported = true;
      idle_wait(std::max(options_.poll_ms, 250));
      continue;
    }
    if (!claim) {
      close_window();
      idle_wait(options_.poll_ms);
      continue;
    }
    try {
      run_claim(*claim, close_window);
    } catch (const std::exception& e) {
      // The claim is given back by the heartbeat (an orphan), or its lease
      // runs out, and the trial is taken again.
      log_line("cluster: run " + claim->run_id + ": " + e.what());
    }
    close_window();
  }
}

void ClusterWorkers::run_claim(const Claim& claim, const std::function<void()>& registered) {
  std::shared_ptr<const api::RunSpec> spec;
  try {
    spec = spec_for(claim.run_id, claim.config);
  } catch (const std::exception& e) {
    // e.g. the limits of this server are lower than those of the one that
    // accepted the run.
    store_.fail_run(claim.run_id, kFailed, "invalid_config", e.what());
    return;
  }
  if (claim.finalize) {
    finalize_(claim.run_id, *spec);
    return;
  }
  const auto agent_index = static_cast<std::size_t>(claim.agent);
  if (agent_index >= spec->agents.size() || claim.rep >= spec->repetitions) {
    store_.fail_run(claim.run_id, kFailed, "invalid_config", "a claim outside the run's trials");
    return;
  }
  auto flight = std::make_shared<Flight>();
  flight->key = claim.run_id + "/" + std::to_string(claim.agent) + "/" + std::to_string(claim.rep);
  flight->run_id = claim.run_id;
  flight->since = std::chrono::steady_clock::now();
  {
    std::lock_guard lock(mutex_);
    flights_.push_back(flight);
  }
  registered();
  // The flight lasts until the trial is recorded or given back, so the
  // heartbeat never takes its claim for an orphan.
  struct Landing {
    ClusterWorkers& w;
    const std::shared_ptr<Flight>& f;
    ~Landing() {
      std::lock_guard lock(w.mutex_);
      w.flights_.erase(std::remove(w.flights_.begin(), w.flights_.end(), f), w.flights_.end());
    }
  } landing{*this, flight};
  Trial trial;
  const auto sim0 = std::chrono::steady_clock::now();
  try {
    simulate_trial(spec->scenario, spec->agents[agent_index],
                   derive_seed(spec->seed, static_cast<uint64_t>(claim.rep)), trial,
                   &flight->cancel);
  } catch (const std::exception& e) {
    trial.status = Status::Error(Code::kInvalidArgument, std::string("trial failed: ") + e.what());
  }
  simulate_ns_ += ns_since(sim0);
  if (trial.status.code == Code::kCancelled) {
    // Stopping, or the run was cancelled: give the claim back (a no-op when
    // it is gone), so a server that goes on takes it without waiting.
    try {
      leases_.release(options_.owner, claim.run_id, claim.agent, claim.rep);
    } catch (const StoreError&) {  // the lease expires instead
    }
    return;
  }
  TrialRecord rec;
  rec.agent = claim.agent;
  rec.agent_name = spec->agents[agent_index].name;
  rec.rep = claim.rep;
  rec.ok = trial.status.ok();
  rec.message = trial.status.message;
  rec.data = api::dump(api::trial_to_json(trial));
  const auto t0 = std::chrono::steady_clock::now();
  const Recorded r = leases_.record_claimed(options_.owner, claim.run_id, rec);
  store_ns_ += ns_since(t0);
  if (r.stored) ++recorded_;
  if (r.stored && r.completed >= r.total) finalize_(claim.run_id, *spec);
}

void ClusterWorkers::heartbeat_loop() {
  const int period = std::max(50, options_.lease_ms / 4);
  while (!stopping_.load()) {
    {
      std::unique_lock lock(mutex_);
      wake_.wait_for(lock, std::chrono::milliseconds(period), [&] { return stopping_.load(); });
    }
    if (stopping_.load()) return;
    const auto asked = std::chrono::steady_clock::now();
    std::vector<std::string> held;
    try {
      held = leases_.renew(options_.owner, options_.lease_ms);
    } catch (const StoreError&) {
      continue;  // the database is away; records will tell what was lost
    }
    // No worker between a claim and its flight now: every claim the
    // renewal saw is a flight already, or was never this server's work.
    const bool settled = claiming_.load() == 0;
    const std::set<std::string> still(held.begin(), held.end());
    std::set<std::string> flying;
    {
      std::lock_guard lock(mutex_);
      for (auto& f : flights_) {
        flying.insert(f->key);
        // A claim taken after the renewal began may not be in its answer yet.
        if (f->since < asked && still.count(f->key) == 0) f->cancel = true;
      }
    }
    if (!settled) continue;
    // Claims in this server's name that no worker works on (a record that
    // PostgreSQL lost in a crash brings its claim back; a worker that failed
    // between claim and record leaves one) are given back, else they would
    // be renewed for ever and never taken over.
    for (const std::string& key : held) {
      if (flying.count(key) != 0) continue;
      const auto a = key.find('/');
      const auto b = key.rfind('/');
      if (a == std::string::npos || b == a) continue;
      try {
        leases_.release(options_.owner, key.substr(0, a), std::stoi(key.substr(a + 1, b - a - 1)),
                        std::stoi(key.substr(b + 1)));
      } catch (const std::exception&) {  // the next heartbeat tries again
      }
    }
  }
}

}  // namespace efeplan::server
