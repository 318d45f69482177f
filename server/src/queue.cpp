// The bounded run queue (see queue.hpp).
#include "efeplan/server/queue.hpp"

#include <algorithm>
#include <cstdio>
#include <exception>

namespace efeplan::server {

JobQueue::JobQueue(int workers, std::size_t capacity) : capacity_(capacity) {
  const int n = std::max(1, workers);
  alive_ = static_cast<std::size_t>(n);
  threads_.reserve(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) threads_.emplace_back([this] { worker_loop(); });
}

JobQueue::~JobQueue() {
  shutdown(std::chrono::milliseconds::max());
  for (auto& t : threads_) {
    if (t.joinable()) t.detach();  // only reached when a job ignored its token
  }
}

JobQueue::Reservation::~Reservation() {
  if (q_ != nullptr) {
    std::lock_guard lock(q_->mutex_);
    --q_->reserved_;
  }
}

std::optional<JobQueue::Reservation> JobQueue::reserve() {
  std::lock_guard lock(mutex_);
  if (stopping_ || waiting_.size() + reserved_ >= capacity_) return std::nullopt;
  ++reserved_;
  return Reservation(this);
}

bool JobQueue::submit(Reservation&& slot, std::string id, Job job) {
  Reservation held(std::move(slot));
  {
    std::lock_guard lock(mutex_);
    if (stopping_) return false;
    auto e = std::make_shared<Entry>();
    e->id = std::move(id);
    e->job = std::move(job);
    e->token = std::make_shared<CancelToken>();
    waiting_.push_back(std::move(e));
    // The slot now belongs to the waiting entry.
    --reserved_;
    held.q_ = nullptr;
  }
  wake_.notify_one();
  return true;
}

void JobQueue::worker_loop() {
  for (;;) {
    std::shared_ptr<Entry> e;
    {
      std::unique_lock lock(mutex_);
      wake_.wait(lock, [this] { return stopping_ || !waiting_.empty(); });
      if (stopping_) break;
      e = std::move(waiting_.front());
      waiting_.pop_front();
      running_.push_back(e);
    }
    try {
      e->job(*e->token);
    } catch (const std::exception& ex) {
      std::fprintf(stderr, "job %s: unhandled exception: %s\n", e->id.c_str(), ex.what());
    } catch (...) {
      std::fprintf(stderr, "job %s: unhandled exception\n", e->id.c_str());
    }
    {
      std::lock_guard lock(mutex_);
      e->done = true;
      running_.erase(std::remove(running_.begin(), running_.end(), e), running_.end());
    }
    finished_.notify_all();
  }
  {
    std::lock_guard lock(mutex_);
    --alive_;
  }
  finished_.notify_all();
}

JobQueue::CancelResult JobQueue::cancel(const std::string& id, std::chrono::milliseconds wait) {
  std::unique_lock lock(mutex_);
  auto w =
      std::find_if(waiting_.begin(), waiting_.end(), [&](const auto& e) { return e->id == id; });
  if (w != waiting_.end()) {
    waiting_.erase(w);
    return CancelResult::kRemovedQueued;
  }
  auto r =
      std::find_if(running_.begin(), running_.end(), [&](const auto& e) { return e->id == id; });
  if (r == running_.end()) return CancelResult::kNotFound;
  std::shared_ptr<Entry> e = *r;
  e->token->cancel(CancelToken::Reason::kDeleted);
  const bool returned = finished_.wait_for(lock, wait, [&] { return e->done; });
  return returned ? CancelResult::kStoppedRunning : CancelResult::kStillRunning;
}

bool JobQueue::shutdown(std::chrono::milliseconds timeout, std::vector<std::string>* dropped) {
  {
    std::unique_lock lock(mutex_);
    if (!stopping_) {
      stopping_ = true;
      for (auto& e : waiting_) {
        if (dropped != nullptr) dropped->push_back(e->id);
      }
      waiting_.clear();
      for (auto& e : running_) e->token->cancel(CancelToken::Reason::kShutdown);
    }
    wake_.notify_all();
    const auto all_returned = [this] { return alive_ == 0; };
    if (timeout == std::chrono::milliseconds::max()) {
      finished_.wait(lock, all_returned);
    } else if (!finished_.wait_for(lock, timeout, all_returned)) {
      return false;
    }
  }
  for (auto& t : threads_) {
    if (t.joinable()) t.join();
  }
  return true;
}

std::size_t JobQueue::waiting() const {
  std::lock_guard lock(mutex_);
  return waiting_.size() + reserved_;
}

std::size_t JobQueue::running() const {
  std::lock_guard lock(mutex_);
  return running_.size();
}

}  // namespace efeplan::server
