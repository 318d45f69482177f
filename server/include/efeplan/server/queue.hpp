// A bounded job queue with worker threads for long work (Monte Carlo runs):
// the HTTP threads only enqueue, never wait for a batch.
//
// A slot is reserved before the caller writes anything durable (the run row),
// so "queue full" is answered before a run exists and a request that fails
// leaves nothing behind. Each job gets a cancel token; cancel() stops a
// queued job at once and a running one at its next check of the token.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

namespace efeplan::server {

class CancelToken {
 public:
  enum class Reason { kNone = 0, kDeleted, kShutdown };
  [[nodiscard]] bool cancelled() const { return flag_.load(std::memory_order_acquire); }
  [[nodiscard]] Reason reason() const { return reason_.load(std::memory_order_acquire); }
  // The flag the numerical core polls (efeplan::MonteCarloOptions::cancel).
  // The core may raise it too (when its on_trial callback returns false);
  // reason() then stays kNone.
  [[nodiscard]] std::atomic<bool>* flag() const { return &flag_; }
  void cancel(Reason why) {
    Reason expected = Reason::kNone;
    reason_.compare_exchange_strong(expected, why, std::memory_order_acq_rel);
    flag_.store(true, std::memory_order_release);
  }

 private:
  mutable std::atomic<bool> flag_{false};
  std::atomic<Reason> reason_{Reason::kNone};
};

class JobQueue {
 public:
  using Job = std::function<void(const CancelToken&)>;

  // capacity: jobs that may wait (running ones do not count).
  JobQueue(int workers, std::size_t capacity);
  ~JobQueue();
  JobQueue(const JobQueue&) = delete;
  JobQueue& operator=(const JobQueue&) = delete;

  // A waiting slot, held until submit() or released on destruction.
  class Reservation {
   public:
    Reservation(Reservation&& other) noexcept : q_(other.q_) { other.q_ = nullptr; }
    Reservation& operator=(Reservation&&) = delete;
    Reservation(const Reservation&) = delete;
    Reservation& operator=(const Reservation&) = delete;
    ~Reservation();

   private:
    friend class JobQueue;
    explicit Reservation(JobQueue* q) : q_(q) {}
    JobQueue* q_;
  };

  // nullopt when the queue is full or stopping.
  std::optional<Reservation> reserve();
  // Hands the job to a worker; false (job dropped) when the queue is stopping.
  bool submit(Reservation&& slot, std::string id, Job job);

  enum class CancelResult {
    kNotFound,        // neither waiting nor running
    kRemovedQueued,   // it was waiting; it will never run
    kStoppedRunning,  // it was running and has returned
    kStillRunning,    // it was told to stop but did not return within `wait`
  };
  CancelResult cancel(const std::string& id, std::chrono::milliseconds wait);

  // Refuses new jobs, drops waiting ones (their ids are returned), tells
  // running ones to stop and waits up to `timeout` for the workers. true when
  // every worker has exited (joined).
  bool shutdown(std::chrono::milliseconds timeout, std::vector<std::string>* dropped = nullptr);

  [[nodiscard]] std::size_t waiting() const;  // queued (including reserved slots)
  [[nodiscard]] std::size_t running() const;
  [[nodiscard]] std::size_t capacity() const { return capacity_; }
  [[nodiscard]] int workers() const { return static_cast<int>(threads_.size()); }

 private:
  struct Entry {
    std::string id;
    Job job;
    std::shared_ptr<CancelToken> token;
    bool done = false;
  };

  void worker_loop();

  const std::size_t capacity_;
  mutable std::mutex mutex_;
  std::condition_variable wake_;      // workers: a job arrived or stopping
  std::condition_variable finished_;  // cancel / shutdown: a job returned
  std::deque<std::shared_ptr<Entry>> waiting_;
  std::vector<std::shared_ptr<Entry>> running_;
  std::size_t reserved_ = 0;
  std::size_t alive_ = 0;  // workers not yet returned from worker_loop
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace efeplan::server
