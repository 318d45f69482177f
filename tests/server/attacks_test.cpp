// What a client without a key can try against the front door, each against
// the real server on an ephemeral loopback port, while a legitimate client
// measures what it sees meanwhile: a /healthz (fresh connection) every
// 50 ms and the paper's plan every 200 ms; /healthz must stay under 0.3 s
// and a plan under 1 s. Every figure is printed.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <fcntl.h>
#include <future>
#include <mutex>
#include <regex>
#include <thread>

#include "harness.hpp"

extern char** environ;

namespace efeplan::test {
namespace {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// A raw loopback connection; `rcvbuf` > 0 shrinks its receive buffer before
// connecting (a client that reads little).
class Conn {
 public:
  explicit Conn(int port, int rcvbuf = 0) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    if (fd_ < 0) return;
    if (rcvbuf > 0) ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(static_cast<uint16_t>(port));
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (::connect(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
      ::close(fd_);
      fd_ = -1;
    }
  }
  ~Conn() {
    if (fd_ >= 0) ::close(fd_);
  }
  Conn(const Conn&) = delete;
  Conn& operator=(const Conn&) = delete;
  [[nodiscard]] bool ok() const { return fd_ >= 0; }

  bool send(const std::string& data) {
    std::size_t sent = 0;
    while (sent < data.size()) {
      const ssize_t n = ::send(fd_, data.data() + sent, data.size() - sent, MSG_NOSIGNAL);
      if (n <= 0) return false;
      sent += static_cast<std::size_t>(n);
    }
    return true;
  }

  // One response (head + Content-Length body), or status 0 on close/timeout.
  RawResponse response(milliseconds limit = milliseconds(10000)) {
    const auto deadline = Clock::now() + limit;
    char buf[16384];
    for (;;) {
      const auto head_end = data_.find("\r\n\r\n");
      if (head_end != std::string::npos) {
        static const std::regex length_re("\r\nContent-Length: *([0-9]+)", std::regex::icase);
        std::smatch m;
        const std::string head = data_.substr(0, head_end);
        std::size_t length = 0;
        if (std::regex_search(head, m, length_re)) length = std::stoul(m[1].str());
        if (data_.size() >= head_end + 4 + length) {
          RawResponse r;
          r.head = head;
          r.body = data_.substr(head_end + 4, length);
          r.status = std::atoi(head.substr(9, 3).c_str());
          data_.erase(0, head_end + 4 + length);
          if (r.status == 100) continue;
          return r;
        }
      }
      const auto left = std::chrono::duration_cast<milliseconds>(deadline - Clock::now()).count();
      if (left <= 0) return {};
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(left)) <= 0) continue;
      const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
      if (n <= 0) return {};
      data_.append(buf, static_cast<std::size_t>(n));
    }
  }

  // Whether the server sent anything (or closed) within `limit`.
  bool readable_within(milliseconds limit) const {
    pollfd p{fd_, POLLIN, 0};
    return ::poll(&p, 1, static_cast<int>(limit.count())) > 0;
  }

 private:
  int fd_ = -1;
  std::string data_;
};

std::string post(const std::string& path, const std::string& body,
                 const std::string& extra = "") {
  return "POST " + path + " HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n" +
         extra + "Content-Length: " + std::to_string(body.size()) + "\r\n\r\n" + body;
}

std::string error_code(const RawResponse& r) {
  try {
    return json::parse(r.body).at("error").at("code").get<std::string>();
  } catch (const std::exception&) {
    return "(no error code: " + r.body.substr(0, 60) + ")";
  }
}

// The legitimate client: /healthz every 50 ms on a fresh connection and the
// paper's plan every 200 ms on its own kept-alive connection, until stopped.
class Bystander {
 public:
  Bystander(int port, std::string api_key = "", bool plans = true)
      : port_(port), key_(std::move(api_key)), plans_(plans) {
    health_ = std::thread([this] {
      while (!stop_) {
        const auto t0 = Clock::now();
        Conn c(port_);
        const bool sent = c.ok() && c.send("GET /healthz HTTP/1.1\r\nHost: localhost\r\n\r\n");
        const RawResponse r = sent ? c.response(milliseconds(5000)) : RawResponse{};
        record(health_ms_, ms_since(t0), r.status == 200, health_fail_);
        sleep_unless_stopped(milliseconds(50));
      }
    });
    if (plans) {
      plan_ = std::thread([this] {
        httplib::Client c("127.0.0.1", port_);
        c.set_keep_alive(true);
        c.set_read_timeout(std::chrono::seconds(10));
        if (!key_.empty()) c.set_bearer_token_auth(key_);
        const std::string body = plan_request().dump();
        while (!stop_) {
          const auto t0 = Clock::now();
          auto r = c.Post("/v1/plan", body, "application/json");
          record(plan_ms_, ms_since(t0), r && r->status == 200, plan_fail_);
          sleep_unless_stopped(milliseconds(200));
        }
      });
    }
  }
  ~Bystander() { finish(); }
  Bystander(const Bystander&) = delete;
  Bystander& operator=(const Bystander&) = delete;

  void finish() {
    stop_ = true;
    if (health_.joinable()) health_.join();
    if (plan_.joinable()) plan_.join();
  }

  // Prints and checks: /healthz under 0.3 s, plans under 1 s, no failure.
  void expect_unharmed(const char* attack) {
    // At least a few samples, however short the attack was (bounded).
    eventually([&] {
      std::lock_guard lock(m_);
      return health_ms_.size() >= 3 && (!plans_ || !plan_ms_.empty());
    }, milliseconds(10000));
    finish();
    std::lock_guard lock(m_);
    const double h = health_ms_.empty() ? -1 : *std::max_element(health_ms_.begin(), health_ms_.end());
    const double p = plan_ms_.empty() ? -1 : *std::max_element(plan_ms_.begin(), plan_ms_.end());
    std::printf("[attack] %s: meanwhile /healthz worst %.1f ms of %zu (%d failed), plan worst "
                "%.1f ms of %zu (%d failed)\n",
                attack, h, health_ms_.size(), health_fail_, p, plan_ms_.size(), plan_fail_);
    EXPECT_GE(health_ms_.size(), 3U) << attack;
    EXPECT_EQ(health_fail_, 0) << attack;
    EXPECT_LT(h, 300.0) << attack;
    if (plans_) {
      EXPECT_GE(plan_ms_.size(), 1U) << attack;
      EXPECT_EQ(plan_fail_, 0) << attack;
      EXPECT_LT(p, 1000.0) << attack;
    }
  }

 private:
  void record(std::vector<double>& v, double ms, bool ok, int& fails) {
    std::lock_guard lock(m_);
    v.push_back(ms);
    if (!ok) ++fails;
  }
  void sleep_unless_stopped(milliseconds d) const {
    const auto until = Clock::now() + d;
    while (!stop_ && Clock::now() < until) std::this_thread::sleep_for(milliseconds(5));
  }

  int port_;
  std::string key_;
  bool plans_;
  std::atomic<bool> stop_{false};
  std::mutex m_;
  std::vector<double> health_ms_, plan_ms_;
  int health_fail_ = 0, plan_fail_ = 0;
  std::thread health_, plan_;
};

std::string metrics_text(ServerProcess& s) {
  auto r = s.client().Get("/metrics");
  return r ? r->body : "";
}

// ------------------------------------------------------------------ paths

TEST(Attacks, OtherSpellingsOfComputeRoutesAreComputeOrRefused) {
  TempDir dir;
  ServerProcess server(dir.path(), {"--threads", "4", "--max-inflight", "1", "--max-queued", "0",
                                    "--no-access-log"});
  server.start();
  // One long landscape holds the only compute slot.
  json big = landscape_request();
  big["x"]["n"] = 250;
  big["y"]["n"] = 250;
  auto busy = std::async(std::launch::async, [&] {
    Conn c(server.port());
    if (!c.send(post("/v1/landscape", big.dump()))) return 0;
    return c.response(milliseconds(60000)).status;
  });
  ASSERT_TRUE(eventually([&] {
    return metrics_text(server).find("efeplan_http_compute_executing 1") != std::string::npos;
  }, milliseconds(10000)));
  const std::string plan = plan_request().dump();
  int refused = 0, not_found = 0;
  // Spellings that decode to a compute route: counted as compute (so
  // refused while the slot is taken), never run beside it.
  for (const char* path : {"/v1/%70lan", "/v1/pl%61n", "/%76%31/plan", "/v1%2fplan",
                           "/v1/%70%6C%61%6E", "/v1/landscap%65", "/v1/%66ilter"}) {
    Conn c(server.port());
    ASSERT_TRUE(c.send(post(path, plan)));
    const RawResponse r = c.response();
    if (busy.wait_for(std::chrono::seconds(0)) == std::future_status::ready) break;
    EXPECT_EQ(r.status, 503) << path << "\n" << r.head << r.body;
    EXPECT_EQ(error_code(r), "overloaded") << path;
    refused += r.status == 503;
  }
  // Dot segments and empty segments: refused, never routed anywhere.
  for (const char* path : {"/v1/./plan", "/v1/../v1/plan", "//v1/plan", "/v1//plan",
                           "/v1/%2e/plan", "/v1/%2E%2E/v1/plan", "/v1/plan/."}) {
    Conn c(server.port());
    ASSERT_TRUE(c.send(post(path, plan)));
    const RawResponse r = c.response();
    EXPECT_EQ(r.status, 404) << path << "\n" << r.head << r.body;
    not_found += r.status == 404;
  }
  EXPECT_EQ(busy.get(), 200);
  std::printf("[attack] compute spellings while the slot is taken: %d refused as compute (503), "
              "%d refused as non-canonical (404)\n",
              refused, not_found);
  EXPECT_GE(refused, 5);
  // Once the slot is free, the encoded spelling is the plan route itself.
  Conn c(server.port());
  ASSERT_TRUE(c.send(post("/v1/%70lan", plan)));
  const RawResponse r = c.response();
  EXPECT_EQ(r.status, 200) << r.body.substr(0, 200);
  EXPECT_NE(r.body.find("\"controls\""), std::string::npos);
}

// ------------------------------------------------------------------ bodies

TEST(Attacks, SlowChunkedBodiesAndBareLfHeadsHoldNoThread) {
  TempDir dir;
  ServerProcess server(dir.path(), {"--threads", "4", "--request-timeout-ms", "3000",
                                    "--no-access-log"});
  server.start();
  Bystander bystander(server.port());
  // 64 chunked bodies that trickle a byte a chunk, and 64 heads that end in
  // bare LF with a Content-Length after them: sixteen times the threads.
  std::vector<std::unique_ptr<Conn>> slow;
  for (int i = 0; i < 64; ++i) {
    auto c = std::make_unique<Conn>(server.port());
    ASSERT_TRUE(c->ok());
    ASSERT_TRUE(c->send("POST /v1/plan HTTP/1.1\r\nHost: localhost\r\nContent-Type: "
                        "application/json\r\nTransfer-Encoding: chunked\r\n\r\n1\r\n{\r\n"));
    slow.push_back(std::move(c));
  }
  for (int i = 0; i < 64; ++i) {
    auto c = std::make_unique<Conn>(server.port());
    ASSERT_TRUE(c->ok());
    ASSERT_TRUE(c->send("POST /v1/plan HTTP/1.1\nHost: localhost\nContent-Type: application/json"
                        "\n\nContent-Length: 100000\r\n\r\n{"));
    slow.push_back(std::move(c));
  }
  // Keep trickling for 2 s (under the 3 s request timeout).
  const auto until = Clock::now() + milliseconds(2000);
  while (Clock::now() < until) {
    for (int i = 0; i < 64; ++i) (void)slow[static_cast<std::size_t>(i)]->send("1\r\n \r\n");
    std::this_thread::sleep_for(milliseconds(100));
  }
  bystander.expect_unharmed("128 slow chunked / bare-LF bodies on 4 threads");
  // The chunked ones are cut off with 408 at the request timeout.
  int timed_out = 0;
  for (int i = 0; i < 64; ++i) {
    const RawResponse r = slow[static_cast<std::size_t>(i)]->response(milliseconds(5000));
    timed_out += r.status == 408 && error_code(r) == "request_timeout";
  }
  std::printf("[attack] %d of 64 trickled chunked bodies got 408\n", timed_out);
  EXPECT_EQ(timed_out, 64);
}

TEST(Attacks, TheKeyIsCheckedBeforeAnyBodyByte) {
  TempDir dir;
  const std::string key = "sesame-0123456789";
  ServerProcess server(dir.path(), {"--api-key", key, "--no-access-log"});
  server.start();
  Bystander bystander(server.port(), key);
  double worst = 0;
  for (int i = 0; i < 50; ++i) {
    Conn c(server.port());
    const auto t0 = Clock::now();
    // Declares a 1 MB body and sends none of it.
    ASSERT_TRUE(c.send("POST /v1/plan HTTP/1.1\r\nHost: localhost\r\nContent-Type: "
                       "application/json\r\nContent-Length: 1000000\r\n\r\n"));
    const RawResponse r = c.response(milliseconds(5000));
    worst = std::max(worst, ms_since(t0));
    EXPECT_EQ(r.status, 401);
    EXPECT_EQ(error_code(r), "unauthorized");
    EXPECT_NE(r.head.find("WWW-Authenticate: Bearer"), std::string::npos);
  }
  std::printf("[attack] 50 keyless POSTs declaring 1 MB, no body sent: 401, worst %.2f ms\n", worst);
  EXPECT_LT(worst, 300.0);
  bystander.expect_unharmed("keyless bodies");
}

// ------------------------------------------------------------------ responses

TEST(Attacks, UnreadLargeResponsesHoldNoComputeSlot) {
  TempDir dir;
  ServerProcess server(dir.path(), {"--threads", "4", "--max-inflight", "1",
                                    "--request-timeout-ms", "20000", "--max-steps", "4000"});
  server.start();
  // A filter over 4000 steps: a response (about 5 MB) larger than what the
  // socket buffers take (under 3 MB here, see the cut-off test) for a
  // client that reads nothing with a 4 KiB receive buffer.
  json req = filter_request();
  json steps = json::array();
  for (int i = 0; i < 4000; ++i) steps.push_back(req["steps"][0]);
  req["steps"] = steps;
  const std::string body = req.dump();
  {
    auto r = server.client().Post("/v1/filter", body, "application/json");
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << r->body.substr(0, 200);
    std::printf("[attack] the unread response: %zu bytes\n", r->body.size());
  }
  // One after another (each takes about a second of CPU; sent at once they
  // would be a queue of seconds, which admission rightly refuses), until
  // every hog's handler has run and its response is stuck in its socket.
  const auto served = [&] {
    const std::string m = metrics_text(server);
    std::smatch s;
    static const std::regex re(
        "efeplan_http_requests_total\\{route=\"/v1/filter\",method=\"POST\",status=\"200\"\\} "
        "([0-9]+)");
    return std::regex_search(m, s, re) ? std::stoi(s[1].str()) : 0;
  };
  std::vector<std::unique_ptr<Conn>> hogs;
  for (int i = 0; i < 4; ++i) {
    auto c = std::make_unique<Conn>(server.port(), 4096);
    ASSERT_TRUE(c->ok());
    ASSERT_TRUE(c->send(post("/v1/filter", body)));
    hogs.push_back(std::move(c));
    ASSERT_TRUE(eventually([&] { return served() >= i + 2; }, milliseconds(20000))) << i;
  }
  Bystander bystander(server.port());
  std::this_thread::sleep_for(milliseconds(1500));  // let the bystander plan a few times
  const std::string m = metrics_text(server);
  EXPECT_NE(m.find("efeplan_http_compute_executing 0"), std::string::npos);
  // Their responses are still unread: a slot is free all the same.
  int stuck = 0;
  for (auto& h : hogs) stuck += h->readable_within(milliseconds(0)) ? 1 : 0;
  std::printf("[attack] %d of 4 hogs have bytes waiting unread in their socket\n", stuck);
  EXPECT_EQ(stuck, 4);
  bystander.expect_unharmed("4 clients not reading 5 MB responses, --max-inflight 1");
}

TEST(Attacks, ResponsesCutOffAtTheWriteDeadlineAreLoggedAndCounted) {
  TempDir dir;
  ServerProcess server(dir.path(), {"--request-timeout-ms", "1000", "--max-steps", "8000"});
  server.start();
  json req = filter_request();
  json steps = json::array();
  for (int i = 0; i < 8000; ++i) steps.push_back(req["steps"][0]);
  req["steps"] = steps;
  Conn c(server.port(), 4096);
  ASSERT_TRUE(c.send(post("/v1/filter", req.dump(), "X-Request-Id: never-read-1\r\n")));
  // The server closes it after the deadline; the log says so.
  const auto t0 = Clock::now();
  ASSERT_TRUE(eventually([&] {
    return server.stderr_text().find("access id=never-read-1 ") != std::string::npos;
  }, milliseconds(10000))) << server.stderr_text();
  const double ms = ms_since(t0);
  const std::string log = server.stderr_text();
  const std::size_t at = log.find("access id=never-read-1 ");
  const std::string line = log.substr(at, log.find('\n', at) - at);
  std::printf("[attack] unread response logged after %.0f ms: %s\n", ms, line.c_str());
  EXPECT_NE(line.find(" cut_off sent="), std::string::npos) << line;
  EXPECT_TRUE(eventually([&] {
    return metrics_text(server).find(
               "efeplan_http_responses_cut_off_total{route=\"/v1/filter\"} 1") != std::string::npos;
  }, milliseconds(5000))) << metrics_text(server);
  // A response that was read whole is logged without the mark.
  auto r = server.client().Post("/v1/filter", filter_request().dump(), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_TRUE(eventually([&] {
    const std::string l = server.stderr_text();
    return std::count(l.begin(), l.end(), '\n') > 0 &&
           l.find("path=/v1/filter status=200") != l.rfind(" cut_off") &&
           std::regex_search(l, std::regex("path=/v1/filter status=200 ms=[0-9.]+ bytes=[0-9]+\n"));
  }, milliseconds(5000)));
}

// ------------------------------------------------------------------ metrics

TEST(Attacks, JunkMethodsDoNotGrowMetrics) {
  TempDir dir;
  ServerProcess server(dir.path(), {"--no-access-log"});
  server.start();
  const std::size_t before = metrics_text(server).size();
  // 3000 distinct method tokens, 100 per kept-alive connection.
  for (int k = 0; k < 30; ++k) {
    Conn c(server.port());
    std::string batch;
    for (int i = 0; i < 100; ++i) {
      batch += "JUNK" + std::to_string(k * 100 + i) + " /v1/runs HTTP/1.1\r\nHost: localhost\r\n\r\n";
    }
    ASSERT_TRUE(c.send(batch));
    for (int i = 0; i < 100; ++i) {
      if (c.response(milliseconds(5000)).status == 0) break;
    }
  }
  const auto t0 = Clock::now();
  const std::string after = metrics_text(server);
  const double scrape_ms = ms_since(t0);
  std::printf("[attack] /metrics %zu bytes before, %zu after 3000 junk methods; scrape %.2f ms\n",
              before, after.size(), scrape_ms);
  EXPECT_EQ(after.find("JUNK"), std::string::npos);
  EXPECT_NE(after.find("method=\"other\""), std::string::npos);
  EXPECT_LT(after.size(), before + 4096);
  EXPECT_LT(scrape_ms, 300.0);
}

// ------------------------------------------------------------------ CSRF, rebinding

TEST(Attacks, CrossSiteRequestsAndForeignHostsAreRefused) {
  TempDir dir;
  ServerProcess server(dir.path(), {"--no-access-log"});
  server.start();
  Bystander bystander(server.port());
  const std::string plan = plan_request().dump();
  const auto exchange = [&](const std::string& text) {
    Conn c(server.port());
    EXPECT_TRUE(c.send(text));
    return c.response();
  };
  const std::string self = "localhost:" + std::to_string(server.port());
  // A cross-site form or fetch: text/plain, form-urlencoded, no type.
  for (const char* type : {"text/plain", "application/x-www-form-urlencoded",
                           "multipart/form-data; boundary=x"}) {
    const RawResponse r = exchange("POST /v1/runs HTTP/1.1\r\nHost: " + self +
                                   "\r\nContent-Type: " + type + "\r\nContent-Length: " +
                                   std::to_string(plan.size()) + "\r\n\r\n" + plan);
    EXPECT_EQ(r.status, 415) << type;
    EXPECT_EQ(error_code(r), "unsupported_media_type") << type;
  }
  // A page on another origin, even with the JSON type.
  for (const char* origin : {"http://evil.example", "null", "http://localhost:1"}) {
    const RawResponse r = exchange("POST /v1/plan HTTP/1.1\r\nHost: " + self + "\r\nOrigin: " +
                                   origin + "\r\nContent-Type: application/json\r\n"
                                   "Content-Length: " + std::to_string(plan.size()) +
                                   "\r\n\r\n" + plan);
    EXPECT_EQ(r.status, 403) << origin;
    EXPECT_EQ(error_code(r), "forbidden_origin") << origin;
  }
  // The server's own page is served.
  {
    const RawResponse r = exchange("POST /v1/plan HTTP/1.1\r\nHost: " + self +
                                   "\r\nOrigin: http://" + self +
                                   "\r\nContent-Type: application/json\r\nContent-Length: " +
                                   std::to_string(plan.size()) + "\r\n\r\n" + plan);
    EXPECT_EQ(r.status, 200) << r.body.substr(0, 200);
  }
  // DNS rebinding: a name that resolves to loopback but is not ours.
  for (const char* host : {"evil.example", "evil.example:8080", "localhost.evil.example"}) {
    for (const char* target : {"/v1/runs", "/healthz", "/metrics", "/"}) {
      const RawResponse r =
          exchange(std::string("GET ") + target + " HTTP/1.1\r\nHost: " + host + "\r\n\r\n");
      EXPECT_EQ(r.status, 421) << host << target;
      EXPECT_EQ(error_code(r), "unknown_host") << host << target;
    }
  }
  bystander.expect_unharmed("cross-site and rebinding requests");

  // An operator who names the host serves it.
  TempDir dir2;
  ServerProcess named(dir2.path(), {"--allowed-hosts", "efeplan.lab.example, other.example",
                                    "--allowed-origins", "http://dash.lab.example"});
  named.start();
  Conn c(named.port());
  ASSERT_TRUE(c.send("GET /healthz HTTP/1.1\r\nHost: EFEPLAN.lab.example:8080\r\n\r\n"));
  EXPECT_EQ(c.response().status, 200);
  ASSERT_TRUE(c.send("POST /v1/plan HTTP/1.1\r\nHost: efeplan.lab.example\r\nOrigin: "
                     "http://dash.lab.example\r\nContent-Type: application/json\r\n"
                     "Content-Length: " + std::to_string(plan.size()) + "\r\n\r\n" + plan));
  EXPECT_EQ(c.response().status, 200);
}

// ------------------------------------------------------------------ the port

TEST(Attacks, ASecondServerOnTheSamePortFailsToStart) {
  TempDir dir;
  ServerProcess first(dir.path(), {"--no-access-log"});
  first.start();
  const std::string port = std::to_string(first.port());
  const std::string err = (dir.path() / "second.err").string();
  const std::string db = (dir.path() / "second.db").string();
  std::vector<std::string> args = {EFEPLAN_SERVER_BINARY, "--host", "127.0.0.1", "--port", port,
                                   "--db", db};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&fa, 2, err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
  pid_t pid = -1;
  ASSERT_EQ(posix_spawn(&pid, argv[0], &fa, nullptr, argv.data(), environ), 0);
  posix_spawn_file_actions_destroy(&fa);
  int status = 0;
  const bool exited = eventually([&] { return waitpid(pid, &status, WNOHANG) == pid; },
                                 milliseconds(20000));
  if (!exited) {
    ::kill(pid, SIGKILL);
    waitpid(pid, &status, 0);
  }
  const std::string text = read_file(err);
  std::printf("[attack] a second server on port %s: %s, said: %s", port.c_str(),
              exited ? ("exit " + std::to_string(WEXITSTATUS(status))).c_str() : "kept running",
              text.c_str());
  ASSERT_TRUE(exited) << "the second server started on a port the first listens on";
  EXPECT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 1);
  EXPECT_NE(text.find("in use"), std::string::npos) << text;
  // The first one still serves every request.
  for (int i = 0; i < 20; ++i) {
    auto r = first.client().Get("/healthz");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200);
  }
}

// ------------------------------------------------------------------ admission

// Closed-loop clients, however many, are served: each waits for its answer
// before the next, so the queue they form drains at the server's pace.
TEST(Attacks, ClosedLoopClientsAreServedNotRefused) {
  TempDir dir;
  ServerProcess server(dir.path(), {"--no-access-log"});
  server.start();
  const std::string body = plan_request().dump();
  constexpr int kClients = 128, kEach = 15;
  std::atomic<int> ok{0}, refused{0}, other{0};
  std::atomic<bool> go{false};
  std::vector<std::thread> clients;
  for (int i = 0; i < kClients; ++i) {
    clients.emplace_back([&] {
      Conn c(server.port());
      while (!go) std::this_thread::yield();
      for (int k = 0; k < kEach; ++k) {
        if (!c.send(post("/v1/plan", body))) {
          ++other;
          return;
        }
        const RawResponse r = c.response(milliseconds(30000));
        if (r.status == 200) {
          ++ok;
        } else if (r.status == 503) {
          ++refused;
        } else {
          ++other;
        }
      }
    });
  }
  const auto t0 = Clock::now();
  go = true;
  for (auto& t : clients) t.join();
  const double s = ms_since(t0) / 1000.0;
  std::printf("[attack] %d closed-loop clients x %d plans: %d served, %d refused, %d other in "
              "%.2f s (%.0f plans/s)\n",
              kClients, kEach, ok.load(), refused.load(), other.load(), s, ok.load() / s);
  EXPECT_EQ(ok.load(), kClients * kEach);
  EXPECT_EQ(refused.load(), 0);
  EXPECT_EQ(other.load(), 0);
}

// Open-loop overload (new requests arrive whatever the answers) is refused
// fast, with Retry-After, once waits stay over the target.
TEST(Attacks, OpenLoopOverloadIsRefusedFast) {
  TempDir dir;
  ServerProcess server(dir.path(), {"--threads", "8", "--max-inflight", "1",
                                    "--queue-target-ms", "20", "--queue-interval-ms", "100",
                                    "--no-access-log"});
  server.start();
  json req = landscape_request();  // about 10 ms of CPU each
  req["x"]["n"] = 60;
  req["y"]["n"] = 60;
  const std::string body = req.dump();
  Bystander bystander(server.port(), "", false);
  struct Outcome {
    int status = 0;
    double ms = 0;
    bool retry_after = false;
  };
  std::mutex m;
  std::vector<Outcome> outcomes;
  // 20 senders, each a new request every 10 ms without waiting for earlier
  // answers (each on its own connection, read by a helper): 2000 requests/s
  // offered, many times the capacity, for 2 s.
  std::vector<std::thread> senders;
  const auto until = Clock::now() + milliseconds(2000);
  for (int s = 0; s < 20; ++s) {
    senders.emplace_back([&] {
      std::vector<std::future<Outcome>> pending;
      while (Clock::now() < until) {
        pending.push_back(std::async(std::launch::async, [&] {
          Outcome o;
          Conn c(server.port());
          const auto t0 = Clock::now();
          if (!c.send(post("/v1/landscape", body, "Connection: close\r\n"))) return o;
          const RawResponse r = c.response(milliseconds(30000));
          o.ms = ms_since(t0);
          o.status = r.status;
          o.retry_after = r.head.find("\r\nRetry-After: 1") != std::string::npos;
          return o;
        }));
        std::this_thread::sleep_for(milliseconds(10));
      }
      for (auto& f : pending) {
        const Outcome o = f.get();
        std::lock_guard lock(m);
        outcomes.push_back(o);
      }
    });
  }
  for (auto& t : senders) t.join();
  bystander.expect_unharmed("open-loop overload of landscapes");
  std::vector<double> served, refused;
  int without_retry = 0, other = 0;
  for (const Outcome& o : outcomes) {
    if (o.status == 200) {
      served.push_back(o.ms);
    } else if (o.status == 503) {
      refused.push_back(o.ms);
      without_retry += !o.retry_after;
    } else {
      ++other;
    }
  }
  const auto quantile = [](std::vector<double> v, double q) {
    if (v.empty()) return -1.0;
    std::sort(v.begin(), v.end());
    return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
  };
  const auto p99 = [&](const std::vector<double>& v) { return quantile(v, 0.99); };
  std::printf("[attack] open-loop: %zu offered in 2 s, %zu served (p50 %.1f, p99 %.1f ms), %zu "
              "refused (p50 %.1f, p99 %.1f ms), %d other\n",
              outcomes.size(), served.size(), quantile(served, 0.5), p99(served), refused.size(),
              quantile(refused, 0.5), p99(refused), other);
  EXPECT_GT(refused.size(), outcomes.size() / 2);
  EXPECT_GT(served.size(), 20U);
  EXPECT_EQ(without_retry, 0);
  EXPECT_EQ(other, 0);
  // Refused at arrival, in about a round trip; the backlog that built up in
  // the first interval is refused from the queue, after at most about
  // target + interval.
  EXPECT_LT(quantile(refused, 0.5), 50.0);
  EXPECT_LT(p99(refused), 500.0);
  // Admitted requests wait about the target, not the whole backlog.
  EXPECT_LT(p99(served), 1000.0);
}

}  // namespace
}  // namespace efeplan::test
