// Request counters and latency histograms, rendered in the Prometheus text
// exposition format for GET /metrics.
//
// Routes are labelled by their pattern ("/v1/runs/{id}", "static",
// "unmatched"), never by the raw path, and methods by the ones HTTP defines
// (any other is "other"), so the label set stays bounded whatever clients
// send.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <string_view>
#include <tuple>
#include <vector>

namespace efeplan::server {

class Metrics {
 public:
  // Upper bounds of the latency buckets, seconds.
  static constexpr std::array<double, 14> kBuckets = {
      0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 10.0};

  void observe_request(std::string_view route, std::string_view method, int status, double seconds);
  // Time the numerical core reported for a request (the solver's time_ms of
  // /v1/plan), so that server overhead = latency - planner time.
  void observe_planner(std::string_view route, double seconds);

  // A response cut off at the write deadline (the client did not read it).
  void observe_cut_off(std::string_view route);
  [[nodiscard]] uint64_t cut_off(std::string_view route) const;

  struct Gauge {
    std::string name;  // metric name
    std::string help;
    std::string labels;  // e.g. status="done", or empty
    double value = 0;
  };
  // The text format; `gauges` are appended (same name: one HELP/TYPE block,
  // so pass them grouped by name).
  [[nodiscard]] std::string render(const std::vector<Gauge>& gauges) const;

  [[nodiscard]] uint64_t requests(std::string_view route, int status) const;

 private:
  struct Histogram {
    std::array<uint64_t, kBuckets.size()> counts{};  // non-cumulative
    uint64_t count = 0;
    double sum = 0;
  };
  mutable std::mutex mutex_;
  std::map<std::tuple<std::string, std::string, int>, uint64_t, std::less<>> requests_;
  std::map<std::string, Histogram, std::less<>> latency_;
  std::map<std::string, std::pair<uint64_t, double>, std::less<>> planner_;
  std::map<std::string, uint64_t, std::less<>> cut_off_;
};

}  // namespace efeplan::server
