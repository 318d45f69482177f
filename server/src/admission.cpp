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

double WaitEstimate::cost_ms(std::string_view route) const {
  const auto it = cost_.find(route);
  return it == cost_.end() ? 0.0 : it->second;
}

void WaitEstimate::served(std::string_view route, double ms) {
  auto it = cost_.find(route);
  if (it == cost_.end()) {
    cost_.emplace(std::string(route), ms);
    return;
  }
  // A sample is at most four times the mean: a request that was merely
  // descheduled (a busy machine) moves the mean by at most 3/8, while a
  // route whose cost really grew gets there within a few dozen requests.
  it->second += (std::min(ms, 4.0 * it->second) - it->second) / 8.0;
}

}  // namespace efeplan::server
