// The bounded run queue: capacity, reservations, cancellation, shutdown.
#include "efeplan/server/queue.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>

using efeplan::server::CancelToken;
using efeplan::server::JobQueue;
using namespace std::chrono_literals;

namespace {

// A job that runs until cancelled (polling like the planner does), with a
// bounded life so a broken test cannot hang.
JobQueue::Job until_cancelled(std::atomic<int>& started, std::atomic<int>& stopped) {
  return [&started, &stopped](const CancelToken& token) {
    ++started;
    const auto deadline = std::chrono::steady_clock::now() + 10s;
    while (!token.cancelled() && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(1ms);
    }
    ++stopped;
  };
}

template <typename Pred>
bool wait_until(Pred pred, std::chrono::milliseconds limit = 5000ms) {
  const auto deadline = std::chrono::steady_clock::now() + limit;
  while (!pred()) {
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(1ms);
  }
  return true;
}

}  // namespace

TEST(JobQueue, RunsJobs) {
  JobQueue q(2, 8);
  std::atomic<int> done{0};
  for (int i = 0; i < 6; ++i) {
    auto slot = q.reserve();
    ASSERT_TRUE(slot);
    ASSERT_TRUE(q.submit(std::move(*slot), "j" + std::to_string(i),
                         [&done](const CancelToken&) { ++done; }));
  }
  EXPECT_TRUE(wait_until([&] { return done.load() == 6; }));
  EXPECT_TRUE(wait_until([&] { return q.running() == 0 && q.waiting() == 0; }));
}

TEST(JobQueue, RefusesBeyondCapacityAndReleasesUnusedSlots) {
  JobQueue q(1, 2);
  std::atomic<int> started{0}, stopped{0};
  {
    auto slot = q.reserve();
    ASSERT_TRUE(q.submit(std::move(*slot), "busy", until_cancelled(started, stopped)));
  }
  ASSERT_TRUE(wait_until([&] { return started.load() == 1; }));
  auto a = q.reserve();
  auto b = q.reserve();
  ASSERT_TRUE(a);
  ASSERT_TRUE(b);
  EXPECT_FALSE(q.reserve());  // two waiting slots taken
  EXPECT_EQ(q.waiting(), 2U);
  b.reset();  // an unused reservation gives its slot back
  EXPECT_EQ(q.waiting(), 1U);
  EXPECT_TRUE(q.reserve());
  a.reset();
  EXPECT_EQ(q.cancel("busy", 2000ms), JobQueue::CancelResult::kStoppedRunning);
}

TEST(JobQueue, CancelQueuedNeverRuns) {
  JobQueue q(1, 4);
  std::atomic<int> started{0}, stopped{0};
  std::atomic<bool> second_ran{false};
  auto s1 = q.reserve();
  ASSERT_TRUE(q.submit(std::move(*s1), "first", until_cancelled(started, stopped)));
  ASSERT_TRUE(wait_until([&] { return started.load() == 1; }));
  auto s2 = q.reserve();
  ASSERT_TRUE(
      q.submit(std::move(*s2), "second", [&second_ran](const CancelToken&) { second_ran = true; }));
  EXPECT_EQ(q.cancel("second", 100ms), JobQueue::CancelResult::kRemovedQueued);
  EXPECT_EQ(q.cancel("nope", 100ms), JobQueue::CancelResult::kNotFound);
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(q.cancel("first", 2000ms), JobQueue::CancelResult::kStoppedRunning);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 500ms);
  EXPECT_EQ(stopped.load(), 1);
  EXPECT_FALSE(second_ran.load());
}

TEST(JobQueue, CancelReportsReason) {
  JobQueue q(1, 4);
  std::atomic<CancelToken::Reason> seen{CancelToken::Reason::kNone};
  std::atomic<bool> started{false};
  auto s = q.reserve();
  ASSERT_TRUE(q.submit(std::move(*s), "x", [&](const CancelToken& token) {
    started = true;
    while (!token.cancelled()) std::this_thread::sleep_for(1ms);
    seen = token.reason();
  }));
  ASSERT_TRUE(wait_until([&] { return started.load(); }));
  EXPECT_EQ(q.cancel("x", 2000ms), JobQueue::CancelResult::kStoppedRunning);
  EXPECT_EQ(seen.load(), CancelToken::Reason::kDeleted);
}

TEST(JobQueue, ShutdownCancelsRunningAndDropsWaiting) {
  JobQueue q(1, 4);
  std::atomic<int> started{0}, stopped{0};
  std::atomic<CancelToken::Reason> seen{CancelToken::Reason::kNone};
  auto s1 = q.reserve();
  ASSERT_TRUE(q.submit(std::move(*s1), "running", [&](const CancelToken& token) {
    ++started;
    while (!token.cancelled()) std::this_thread::sleep_for(1ms);
    seen = token.reason();
    ++stopped;
  }));
  ASSERT_TRUE(wait_until([&] { return started.load() == 1; }));
  auto s2 = q.reserve();
  ASSERT_TRUE(q.submit(std::move(*s2), "waiting", until_cancelled(started, stopped)));
  std::vector<std::string> dropped;
  EXPECT_TRUE(q.shutdown(2000ms, &dropped));
  ASSERT_EQ(dropped.size(), 1U);
  EXPECT_EQ(dropped[0], "waiting");
  EXPECT_EQ(seen.load(), CancelToken::Reason::kShutdown);
  EXPECT_EQ(started.load(), 1);
  EXPECT_FALSE(q.reserve());  // stopping: nothing new
}

TEST(JobQueue, ShutdownTimesOutOnAJobThatIgnoresItsToken) {
  auto q = std::make_unique<JobQueue>(1, 1);
  std::atomic<bool> release{false}, started{false};
  auto s = q->reserve();
  ASSERT_TRUE(q->submit(std::move(*s), "stubborn", [&](const CancelToken&) {
    started = true;
    const auto deadline = std::chrono::steady_clock::now() + 10s;
    while (!release.load() && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(1ms);
    }
  }));
  ASSERT_TRUE(wait_until([&] { return started.load(); }));
  EXPECT_FALSE(q->shutdown(50ms));
  release = true;
  EXPECT_TRUE(q->shutdown(5000ms));
}

TEST(JobQueue, JobExceptionsDoNotKillWorkers) {
  JobQueue q(1, 4);
  std::atomic<bool> after{false};
  auto s1 = q.reserve();
  ASSERT_TRUE(q.submit(std::move(*s1), "throws",
                       [](const CancelToken&) { throw std::runtime_error("boom"); }));
  auto s2 = q.reserve();
  ASSERT_TRUE(q.submit(std::move(*s2), "next", [&](const CancelToken&) { after = true; }));
  EXPECT_TRUE(wait_until([&] { return after.load(); }));
}
