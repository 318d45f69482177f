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
// The measured rule reacts after an interval; WaitEstimate below predicts:
// a compute request whose expected wait (the requests queued ahead of it
// times the recent interval between completions) is over the target is
// refused at once, so that under a sudden open-loop flood the queue never
// holds much more than the target's worth of work and refusals stay
// immediate. Completions, not service times, are measured: a request
// descheduled on a busy machine does not make the estimate jump, and the
// rate already counts every slot.
//
// Times come from the caller, so the rules are unit-tested without a clock.
#pragma once

#include <array>
#include <chrono>
#include <cstddef>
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

class WaitEstimate {
 public:
  using Clock = std::chrono::steady_clock;
  // A compute request finished at `now`.
  void completed(Clock::time_point now);
  // The wait a request arriving now can expect behind `waiting` others:
  // each takes, on average, the recent interval between completions (over
  // the last kWindow of them), ms; 0 until kMinSamples have completed (the
  // first ones after a start are slow and few; the measured rule covers
  // that time).
  [[nodiscard]] double wait_ms(long waiting) const;

  static constexpr std::size_t kWindow = 64;
  static constexpr std::size_t kMinSamples = kWindow;

 private:
  std::array<Clock::time_point, kWindow> done_{};
  std::size_t count_ = 0;  // completions recorded (all time)
};

}  // namespace efeplan::server
