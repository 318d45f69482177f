// Prometheus text rendering of the server's counters (see metrics.hpp).
#include "efeplan/server/metrics.hpp"

#include <cstdio>
#include <initializer_list>

namespace efeplan::server {

namespace {

// Label values are route patterns and methods chosen by the server, but
// escape anyway: backslash, quote and newline.
std::string escape(std::string_view v) {
  std::string out;
  out.reserve(v.size());
  for (char c : v) {
    if (c == '\\' || c == '"') {
      out += '\\';
      out += c;
    } else if (c == '\n') {
      out += "\\n";
    } else {
      out += c;
    }
  }
  return out;
}

// A method label from the methods HTTP defines (RFC 9110, and PATCH);
// anything else a client sends is "other", so junk request lines cannot add
// labels.
std::string_view method_label(std::string_view method) {
  static constexpr std::string_view kKnown[] = {"GET",     "HEAD",    "POST",  "PUT",  "DELETE",
                                                "OPTIONS", "CONNECT", "TRACE", "PATCH"};
  for (std::string_view m : kKnown) {
    if (method == m) return m;
  }
  if (method == "-") return method;  // answered before a request line was read
  return "other";
}

std::string number(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}

}  // namespace

void Metrics::observe_request(std::string_view route, std::string_view method, int status,
                              double seconds) {
  std::lock_guard lock(mutex_);
  auto key = std::make_tuple(std::string(route), std::string(method_label(method)), status);
  ++requests_[key];
  auto it = latency_.find(route);
  if (it == latency_.end()) it = latency_.emplace(std::string(route), Histogram{}).first;
  Histogram& h = it->second;
  std::size_t b = 0;
  while (b < kBuckets.size() && seconds > kBuckets[b]) ++b;
  if (b < kBuckets.size()) ++h.counts[b];
  ++h.count;
  h.sum += seconds;
}

void Metrics::observe_planner(std::string_view route, double seconds) {
  std::lock_guard lock(mutex_);
  auto it = planner_.find(route);
  if (it == planner_.end()) it = planner_.emplace(std::string(route), std::pair{0, 0.0}).first;
  ++it->second.first;
  it->second.second += seconds;
}

void Metrics::observe_cut_off(std::string_view route) {
  std::lock_guard lock(mutex_);
  auto it = cut_off_.find(route);
  if (it == cut_off_.end()) it = cut_off_.emplace(std::string(route), 0).first;
  ++it->second;
}

uint64_t Metrics::cut_off(std::string_view route) const {
  std::lock_guard lock(mutex_);
  const auto it = cut_off_.find(route);
  return it == cut_off_.end() ? 0 : it->second;
}

uint64_t Metrics::requests(std::string_view route, int status) const {
  std::lock_guard lock(mutex_);
  uint64_t n = 0;
  for (const auto& [key, count] : requests_) {
    if (std::get<0>(key) == route && std::get<2>(key) == status) n += count;
  }
  return n;
}

std::string Metrics::render(const std::vector<Gauge>& gauges) const {
  // Built by appending pieces: GCC 12 at -O3 warns (-Wrestrict, a false
  // positive) on `"literal" + std::string` chains.
  std::string out;
  out.reserve(4096);
  const auto put = [&out](std::initializer_list<std::string_view> pieces) {
    for (std::string_view p : pieces) out.append(p);
  };
  {
    std::lock_guard lock(mutex_);
    put(
        {"# HELP efeplan_http_requests_total HTTP requests by route pattern, method and "
         "status.\n# TYPE efeplan_http_requests_total counter\n"});
    for (const auto& [key, count] : requests_) {
      const auto& [route, method, status] = key;
      put({"efeplan_http_requests_total{route=\"", escape(route), "\",method=\"", escape(method),
           "\",status=\"", std::to_string(status), "\"} ", std::to_string(count), "\n"});
    }
    put(
        {"# HELP efeplan_http_request_duration_seconds Time from the parsed request line to "
         "the written response.\n# TYPE efeplan_http_request_duration_seconds histogram\n"});
    for (const auto& [route, h] : latency_) {
      const std::string r = escape(route);
      uint64_t cumulative = 0;
      for (std::size_t b = 0; b < kBuckets.size(); ++b) {
        cumulative += h.counts[b];
        put({"efeplan_http_request_duration_seconds_bucket{route=\"", r, "\",le=\"",
             number(kBuckets[b]), "\"} ", std::to_string(cumulative), "\n"});
      }
      put({"efeplan_http_request_duration_seconds_bucket{route=\"", r, "\",le=\"+Inf\"} ",
           std::to_string(h.count), "\n"});
      put({"efeplan_http_request_duration_seconds_sum{route=\"", r, "\"} ", number(h.sum), "\n"});
      put({"efeplan_http_request_duration_seconds_count{route=\"", r, "\"} ",
           std::to_string(h.count), "\n"});
    }
    put(
        {"# HELP efeplan_http_responses_cut_off_total Responses the client did not read "
         "within --request-timeout-ms: the connection was closed before the whole response "
         "was written.\n# TYPE efeplan_http_responses_cut_off_total counter\n"});
    for (const auto& [route, n] : cut_off_) {
      put({"efeplan_http_responses_cut_off_total{route=\"", escape(route), "\"} ",
           std::to_string(n), "\n"});
    }
    put(
        {"# HELP efeplan_planner_seconds Planner time reported by the numerical core, per "
         "request.\n# TYPE efeplan_planner_seconds summary\n"});
    for (const auto& [route, p] : planner_) {
      const std::string r = escape(route);
      put({"efeplan_planner_seconds_sum{route=\"", r, "\"} ", number(p.second), "\n"});
      put({"efeplan_planner_seconds_count{route=\"", r, "\"} ", std::to_string(p.first), "\n"});
    }
  }
  std::string_view last;
  for (const Gauge& g : gauges) {
    if (g.name != last) {
      put({"# HELP ", g.name, " ", g.help, "\n# TYPE ", g.name, " gauge\n"});
      last = g.name;
    }
    put({g.name});
    if (!g.labels.empty()) put({"{", g.labels, "}"});
    put({" ", number(g.value), "\n"});
  }
  return out;
}

}  // namespace efeplan::server
