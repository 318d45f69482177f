// Admission by queueing delay (see admission.hpp).
#include "efeplan/server/admission.hpp"

#include <algorithm>

namespace efeplan::server {

void DelayAdmission::good(Clock::time_point now) {
  above_since_.reset();
  if (refusing_) {
    refusing_ = false;
    recovered_at_ = now;
  }
}

void DelayAdmission::observe(Duration waited, Clock::time_point now) {
  if (waited < target_) {
    good(now);
    return;
  }
  if (!above_since_) above_since_ = now;
  const bool relapse = recovered_at_ && now - *recovered_at_ < interval_;
  if (now - *above_since_ >= interval_ || relapse) refusing_ = true;
}

bool DelayAdmission::refuse(std::optional<Duration> oldest_wait, Clock::time_point now) {
  if (oldest_wait) {
    observe(*oldest_wait, now);
  } else {
    good(now);  // the queue is empty: whatever waited has been served
  }
  return refusing_;
}

void WaitEstimate::completed(Clock::time_point now) {
  done_[count_ % kWindow] = now;
  ++count_;
}

double WaitEstimate::wait_ms(long waiting) const {
  if (count_ < kMinSamples || waiting <= 0) return 0.0;
  const std::size_t n = std::min(count_, kWindow);
  const Clock::time_point newest = done_[(count_ - 1) % kWindow];
  const Clock::time_point oldest = done_[(count_ - n) % kWindow];
  const double span_ms = std::chrono::duration<double, std::milli>(newest - oldest).count();
  return static_cast<double>(waiting) * span_ms / static_cast<double>(n - 1);
}

}  // namespace efeplan::server
