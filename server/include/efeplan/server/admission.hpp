// Admission of compute requests by queueing delay (a CoDel-like rule).
//
// A request that waits for a compute slot is not a problem in itself: a
// closed-loop client (one that waits for each answer before it sends the
// next) keeps at most one request waiting, so however many such clients
// there are, the queue is at most the connection count and drains at the
// server's pace. Overload is a queue that stays: when, for a whole
// --queue-interval-ms, every compute request that left the queue (and the
// oldest one still in it) has waited at least --queue-target-ms, arrivals
// are refused (503 + Retry-After) until one waits less again or the queue
// empties. A queue that went bad again within one interval of recovering is
// refused at once, without a new interval of grace, so sustained overload
// does not oscillate between refusing and a long queue.
//
// Times come from the caller, so the rule is unit-tested without a clock.
#pragma once

#include <chrono>
#include <optional>

namespace efeplan::server {

class DelayAdmission {
 public:
  using Clock = std::chrono::steady_clock;
  using Duration = Clock::duration;

  DelayAdmission(std::chrono::milliseconds target, std::chrono::milliseconds interval)
      : target_(target), interval_(interval) {}

  // A compute request left the queue for a slot after waiting `waited`.
  void on_dequeue(Duration waited, Clock::time_point now) { observe(waited, now); }

  // Whether a compute request arriving `now` is refused. `oldest_wait`: how
  // long the oldest waiting compute request has waited so far (nullopt: none
  // waits).
  bool refuse(std::optional<Duration> oldest_wait, Clock::time_point now);

  [[nodiscard]] bool refusing() const { return refusing_; }
  [[nodiscard]] std::chrono::milliseconds target() const { return target_; }
  [[nodiscard]] std::chrono::milliseconds interval() const { return interval_; }

 private:
  void observe(Duration waited, Clock::time_point now);
  void good(Clock::time_point now);

  std::chrono::milliseconds target_;
  std::chrono::milliseconds interval_;
  std::optional<Clock::time_point> above_since_;  // waits >= target since then
  std::optional<Clock::time_point> recovered_at_;  // refusing ended then
  bool refusing_ = false;
};

}  // namespace efeplan::server
