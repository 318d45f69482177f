// The front door against the real server over raw loopback sockets: body
// limits with and without Content-Length, compressed bodies, slow heads,
// admission control, the connection limit, header tricks, pipelining and
// Expect: 100-continue. Every figure the checks rest on is printed.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <future>
#include <regex>
#include <thread>

#include "harness.hpp"

namespace efeplan::test {
namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// One client connection with explicit control of what is sent when.
class Raw {
 public:
  explicit Raw(int port) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(static_cast<uint16_t>(port));
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (fd_ >= 0 && ::connect(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
      ::close(fd_);
      fd_ = -1;
    }
  }
  ~Raw() {
    if (fd_ >= 0) ::close(fd_);
  }
  Raw(const Raw&) = delete;
  Raw& operator=(const Raw&) = delete;

  [[nodiscard]] bool ok() const { return fd_ >= 0; }

  // Something to read (or the close) is waiting, without blocking.
  [[nodiscard]] bool has_data() const {
    pollfd p{fd_, POLLIN, 0};
    return ::poll(&p, 1, 0) > 0;
  }

  // False once the server has closed or reset the connection.
  bool send(const std::string& data) {
    std::size_t sent = 0;
    while (sent < data.size()) {
      const ssize_t n = ::send(fd_, data.data() + sent, data.size() - sent, MSG_NOSIGNAL);
      if (n <= 0) return false;
      sent += static_cast<std::size_t>(n);
    }
    return true;
  }

  // Reads until `pred(data)` holds, the server closes, or `limit` passes.
  template <typename Pred>
  std::string read_until(Pred pred, std::chrono::milliseconds limit) {
    const auto deadline = Clock::now() + limit;
    char buf[8192];
    while (!pred(data_)) {
      const auto left =
          std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
      if (left <= 0) break;
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(left)) <= 0) continue;
      const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
      if (n <= 0) {
        closed_ = true;
        break;
      }
      data_.append(buf, static_cast<std::size_t>(n));
    }
    return data_;
  }

  // The next `count` whole responses (head + Content-Length body); they are
  // consumed, and the next call reads the responses after them.
  std::vector<RawResponse> responses(std::size_t count, std::chrono::milliseconds limit) {
    std::vector<RawResponse> out;
    std::size_t end = taken_;
    read_until(
        [&](const std::string& d) {
          out.clear();
          std::size_t pos = taken_;
          while (out.size() < count) {
            const auto head_end = d.find("\r\n\r\n", pos);
            if (head_end == std::string::npos) return false;
            RawResponse r;
            r.head = d.substr(pos, head_end - pos);
            static const std::regex length_re("\r\nContent-Length: *([0-9]+)", std::regex::icase);
            std::smatch m;
            std::size_t length = 0;
            if (std::regex_search(r.head, m, length_re)) length = std::stoul(m[1].str());
            if (d.size() < head_end + 4 + length) return false;
            r.body = d.substr(head_end + 4, length);
            r.status = std::atoi(r.head.substr(9, 3).c_str());
            pos = head_end + 4 + length;
            if (r.status == 100) continue;  // interim
            out.push_back(std::move(r));
          }
          end = pos;
          return true;
        },
        limit);
    if (out.size() == count) taken_ = end;
    return out;
  }

  RawResponse response(std::chrono::milliseconds limit = std::chrono::milliseconds(10000)) {
    auto r = responses(1, limit);
    return r.empty() ? RawResponse{} : r.front();
  }

  // True when the server closed the connection within `limit`.
  bool closed_by_server(std::chrono::milliseconds limit) {
    read_until([](const std::string&) { return false; }, limit);
    return closed_;
  }

  [[nodiscard]] const std::string& data() const { return data_; }

 private:
  int fd_ = -1;
  std::string data_;
  std::size_t taken_ = 0;  // bytes of data_ consumed by responses()
  bool closed_ = false;
};

std::string post(const std::string& path, const std::string& body,
                 const std::string& extra_headers = "") {
  return "POST " + path + " HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n" +
         extra_headers + "Content-Length: " + std::to_string(body.size()) + "\r\n\r\n" + body;
}

const char* const kHealthz = "GET /healthz HTTP/1.1\r\nHost: localhost\r\n\r\n";

std::string error_code(const RawResponse& r) {
  try {
    return json::parse(r.body).at("error").at("code").get<std::string>();
  } catch (const std::exception&) {
    return "(not an error body: " + r.body.substr(0, 80) + ")";
  }
}

double resident_mib(ServerProcess& server) {
  auto r = server.client().Get("/metrics");
  if (!r) return -1;
  std::smatch m;
  static const std::regex re("\nefeplan_process_resident_memory_bytes ([0-9.e+]+)");
  if (!std::regex_search(r->body, m, re)) return -1;
  return std::stod(m[1].str()) / (1024.0 * 1024.0);
}

// The slowest of `n` sequential /healthz round trips on fresh connections, ms.
double worst_healthz_ms(int port, int n, int* failures) {
  double worst = 0;
  for (int i = 0; i < n; ++i) {
    const auto t0 = Clock::now();
    Raw c(port);
    const bool sent = c.ok() && c.send(kHealthz);
    const RawResponse r = sent ? c.response(std::chrono::milliseconds(5000)) : RawResponse{};
    worst = std::max(worst, ms_since(t0));
    if (r.status != 200) ++*failures;
  }
  return worst;
}

TEST(FrontDoor, BodiesOverTheLimitGet413WithAndWithoutContentLength) {
  TempDir dir;
  ServerProcess server(dir.path(), {"--max-body", "65536"});
  server.start();
  const double rss_before = resident_mib(server);

  // Declared too large: answered from the head, before any body byte.
  {
    Raw c(server.port());
    const auto t0 = Clock::now();
    ASSERT_TRUE(c.send("POST /v1/plan HTTP/1.1\r\nHost: localhost\r\nContent-Length: 104857600\r\n\r\n"));
    const RawResponse r = c.response();
    const double ms = ms_since(t0);
    std::printf("[front door] Content-Length 100 MiB, limit 64 KiB: %d in %.2f ms\n", r.status, ms);
    EXPECT_EQ(r.status, 413);
    EXPECT_EQ(error_code(r), "body_too_large");
    EXPECT_LT(ms, 2000.0);
    EXPECT_TRUE(c.closed_by_server(std::chrono::milliseconds(3000)));
  }
  // Declared too large and sent anyway, whole, before reading: the 413 is
  // still there to read (the server drains instead of resetting).
  for (int i = 0; i < 3; ++i) {
    Raw c(server.port());
    const std::string body(2 << 20, ' ');
    const bool sent = c.send("POST /v1/plan HTTP/1.1\r\nHost: localhost\r\nContent-Length: " +
                             std::to_string(body.size()) + "\r\n\r\n" + body);
    const RawResponse r = c.response();
    std::printf("[front door] 2 MiB body sent whole (send %s), then read: %d\n",
                sent ? "completed" : "cut", r.status);
    EXPECT_TRUE(sent);
    EXPECT_EQ(r.status, 413);
  }
  // Chunked: 32 MiB offered in 64 KiB chunks; the server stops reading at
  // the limit and answers.
  {
    Raw c(server.port());
    const auto t0 = Clock::now();
    ASSERT_TRUE(c.send("POST /v1/plan HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n"
                       "Transfer-Encoding: chunked\r\n\r\n"));
    const std::string chunk(65536, ' ');
    char size_line[32];
    std::snprintf(size_line, sizeof size_line, "%zx\r\n", chunk.size());
    std::size_t offered = 0;
    for (int i = 0; i < 512; ++i) {
      if (!c.send(size_line + chunk + "\r\n")) break;
      offered += chunk.size();
      if (c.has_data()) break;  // the answer is there
    }
    const RawResponse r = c.response();
    const double ms = ms_since(t0);
    std::printf("[front door] chunked body, limit 64 KiB: %d after %zu bytes sent, %.1f ms\n",
                r.status, offered, ms);
    EXPECT_EQ(r.status, 413);
    EXPECT_EQ(error_code(r), "body_too_large");
    EXPECT_LT(offered, std::size_t{32} << 20);
    EXPECT_LT(ms, 5000.0);
  }
  const double rss_after = resident_mib(server);
  std::printf("[front door] RSS before %.1f MiB, after the 100 MiB and chunked bodies %.1f MiB\n",
              rss_before, rss_after);
  ASSERT_GT(rss_before, 0.0);
  EXPECT_LT(rss_after - rss_before, 8.0);
  EXPECT_EQ(server.client().Get("/healthz")->status, 200);
}

TEST(FrontDoor, CompressedBodiesGet415) {
  TempDir dir;
  ServerProcess server(dir.path(), {});
  server.start();
  for (const char* coding : {"gzip", "deflate", "br", "x-unknown"}) {
    Raw c(server.port());
    ASSERT_TRUE(c.send(post("/v1/plan", plan_request().dump(),
                            std::string("Content-Encoding: ") + coding + "\r\n")));
    const RawResponse r = c.response();
    EXPECT_EQ(r.status, 415) << coding;
    EXPECT_EQ(error_code(r), "unsupported_encoding") << coding;
  }
  // identity is no encoding.
  Raw c(server.port());
  ASSERT_TRUE(c.send(post("/v1/plan", plan_request().dump(), "Content-Encoding: identity\r\n")));
  EXPECT_EQ(c.response().status, 200);
}

TEST(FrontDoor, SlowHeadsHoldNoThreadAndAreCutOff) {
  TempDir dir;
  ServerProcess server(dir.path(), {"--threads", "2", "--header-timeout-ms", "1500",
                                    "--no-access-log"});
  server.start();
  int failures = 0;
  const double idle_worst = worst_healthz_ms(server.port(), 20, &failures);

  // 300 clients that send part of a head and then nothing: more than a
  // hundred times the two threads.
  std::vector<std::unique_ptr<Raw>> slow;
  for (int i = 0; i < 300; ++i) {
    auto c = std::make_unique<Raw>(server.port());
    ASSERT_TRUE(c->ok());
    ASSERT_TRUE(c->send("POST /v1/plan HTTP/1.1\r\nHost: localhost\r\nX-Slow: "));
    slow.push_back(std::move(c));
  }
  const double held_worst = worst_healthz_ms(server.port(), 20, &failures);
  std::printf("[front door] /healthz worst of 20: %.2f ms idle, %.2f ms with 300 slow heads "
              "open on 2 threads\n",
              idle_worst, held_worst);
  EXPECT_EQ(failures, 0);
  EXPECT_LT(held_worst, 1000.0);

  // After the head timeout each slow client has its 408 and a closed socket.
  const auto t0 = Clock::now();
  int timed_out = 0;
  for (auto& c : slow) {
    const RawResponse r = c->response(std::chrono::milliseconds(6000));
    if (r.status == 408 && error_code(r) == "request_timeout" &&
        c->closed_by_server(std::chrono::milliseconds(2000))) {
      ++timed_out;
    }
  }
  std::printf("[front door] %d of 300 slow heads got 408 and were closed within %.0f ms\n",
              timed_out, ms_since(t0));
  EXPECT_EQ(timed_out, 300);
  EXPECT_EQ(server.client().Get("/healthz")->status, 200);
}

TEST(FrontDoor, ComputeBeyondTheAdmissionLimitIsRefusedFast) {
  TempDir dir;
  ServerProcess server(dir.path(), {"--threads", "4", "--max-inflight", "1", "--max-queued", "1",
                                    "--no-access-log"});
  server.start();
  json req = landscape_request();
  req["x"]["n"] = 200;
  req["y"]["n"] = 200;
  const std::string body = req.dump();

  struct Outcome {
    int status = 0;
    double ms = 0;
    std::string retry_after, code;
  };
  constexpr int kClients = 10;
  std::vector<std::future<Outcome>> futures;
  std::atomic<bool> go{false};
  for (int i = 0; i < kClients; ++i) {
    futures.push_back(std::async(std::launch::async, [&] {
      Raw c(server.port());
      while (!go.load()) std::this_thread::yield();
      const auto t0 = Clock::now();
      Outcome o;
      if (!c.send(post("/v1/landscape", body))) return o;
      const RawResponse r = c.response(std::chrono::milliseconds(60000));
      o.ms = ms_since(t0);
      o.status = r.status;
      std::smatch m;
      static const std::regex re("\r\nRetry-After: *([0-9]+)", std::regex::icase);
      if (std::regex_search(r.head, m, re)) o.retry_after = m[1].str();
      if (r.status != 200) o.code = error_code(r);
      return o;
    }));
  }
  go = true;
  // /healthz while the compute requests run.
  int failures = 0;
  const double healthz_worst = worst_healthz_ms(server.port(), 10, &failures);

  int ok = 0, refused = 0;
  double refused_worst = 0, ok_worst = 0;
  for (auto& f : futures) {
    const Outcome o = f.get();
    if (o.status == 200) {
      ++ok;
      ok_worst = std::max(ok_worst, o.ms);
    } else {
      EXPECT_EQ(o.status, 503);
      EXPECT_EQ(o.code, "overloaded");
      EXPECT_EQ(o.retry_after, "1");
      ++refused;
      refused_worst = std::max(refused_worst, o.ms);
    }
  }
  std::printf("[front door] %d landscapes at once, max-inflight 1 + max-queued 1: %d served "
              "(worst %.1f ms), %d refused (worst %.2f ms); /healthz worst %.2f ms\n",
              kClients, ok, ok_worst, refused, refused_worst, healthz_worst);
  EXPECT_GE(ok, 2);
  EXPECT_GE(refused, 1);
  EXPECT_EQ(ok + refused, kClients);
  EXPECT_LT(refused_worst, ok_worst);
  EXPECT_EQ(failures, 0);

  auto metrics = server.client().Get("/metrics");
  ASSERT_TRUE(metrics);
  EXPECT_NE(metrics->body.find("route=\"refused\""), std::string::npos);
  EXPECT_NE(metrics->body.find("efeplan_http_open_connections "), std::string::npos);
}

// A refusal for overload keeps the connection: requests pipelined behind a
// refused one are answered in order, and the same connection is served once
// the server has room again.
TEST(FrontDoor, RefusedConnectionsStayUsable) {
  TempDir dir;
  ServerProcess server(dir.path(), {"--max-inflight", "1", "--max-queued", "0"});
  server.start();
  json req = landscape_request();
  req["x"]["n"] = 250;
  req["y"]["n"] = 250;
  const std::string big = req.dump();
  auto busy = std::async(std::launch::async, [&] {
    Raw c(server.port());
    if (!c.send(post("/v1/landscape", big))) return 0;
    return c.response(std::chrono::milliseconds(60000)).status;
  });
  ASSERT_TRUE(eventually([&] {
    auto m = server.client().Get("/metrics");
    return m && m->body.find("efeplan_http_compute_executing 1") != std::string::npos;
  }, std::chrono::milliseconds(10000)));

  Raw c(server.port());
  const std::string efe = efe_request().dump();
  ASSERT_TRUE(c.send(post("/v1/efe", efe) + post("/v1/efe", efe) + kHealthz));
  const auto rs = c.responses(3, std::chrono::milliseconds(10000));
  // The landscape may end while the batch is read; then an efe is served.
  if (busy.wait_for(std::chrono::seconds(0)) != std::future_status::ready) {
    ASSERT_EQ(rs.size(), 3U);
    EXPECT_EQ(rs[0].status, 503);
    EXPECT_EQ(error_code(rs[0]), "overloaded");
    EXPECT_EQ(rs[1].status, 503);
    EXPECT_EQ(rs[2].status, 200);
    EXPECT_NE(rs[2].body.find("\"ok\""), std::string::npos);
  }
  EXPECT_EQ(busy.get(), 200);
  // The worker frees its slot just after it has written the landscape; until
  // then a refusal is right, and it too leaves the connection open.
  RawResponse r;
  EXPECT_TRUE(eventually([&] {
    if (!c.send(post("/v1/efe", efe))) return false;
    r = c.response(std::chrono::milliseconds(10000));
    return r.status == 200;
  }, std::chrono::milliseconds(5000))) << r.status << "\n" << r.head << r.body;
  EXPECT_NE(r.body.find("\"efe\""), std::string::npos);
}

TEST(FrontDoor, ConnectionsBeyondTheLimitGet503) {
  TempDir dir;
  ServerProcess server(dir.path(), {"--max-connections", "3"});
  server.start();
  // The harness's own /healthz connection closes as start() returns; until
  // the reactor has seen that close it still counts, so a held connection
  // that meets the limit is retried (bounded) rather than taken as a failure.
  std::vector<std::unique_ptr<Raw>> held;
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(eventually([&] {
      auto c = std::make_unique<Raw>(server.port());
      if (!c->send("GET /healthz HTTP/1.1\r\nHost: localhost\r\n\r\n")) return false;
      if (c->response().status != 200) return false;  // kept alive
      held.push_back(std::move(c));
      return true;
    }, std::chrono::milliseconds(10000))) << "held connection " << i + 1;
  }
  Raw extra(server.port());
  const RawResponse r = extra.response(std::chrono::milliseconds(5000));
  EXPECT_EQ(r.status, 503);
  EXPECT_EQ(error_code(r), "too_many_connections");
  EXPECT_TRUE(extra.closed_by_server(std::chrono::milliseconds(3000)));
  // The access log names the refusal by the X-Request-Id it was sent with.
  std::smatch m;
  static const std::regex id_re("\r\nX-Request-Id: *([^\r\n]+)", std::regex::icase);
  ASSERT_TRUE(std::regex_search(r.head, m, id_re)) << r.head;
  const std::string logged = "access id=" + m[1].str() + " method=- path=- status=503";
  EXPECT_TRUE(eventually([&] { return server.stderr_text().find(logged) != std::string::npos; },
                         std::chrono::milliseconds(5000)))
      << logged << "\n" << server.stderr_text();
  held.clear();  // once they close, new clients get in again
  EXPECT_TRUE(eventually([&] {
    Raw c(server.port());
    return c.send(kHealthz) && c.response(std::chrono::milliseconds(2000)).status == 200;
  }, std::chrono::milliseconds(10000)));
}

TEST(FrontDoor, HeaderTricksAreRefused) {
  TempDir dir;
  ServerProcess server(dir.path(), {"--api-key", "sesame-0123456789"});
  server.start();
  const auto exchange = [&](const std::string& text) {
    Raw c(server.port());
    EXPECT_TRUE(c.send(text));
    return c.response();
  };
  // A client REMOTE_ADDR would be found before the server's own.
  for (const char* name : {"REMOTE_ADDR", "remote_addr", "REMOTE_PORT", "LOCAL_ADDR"}) {
    const RawResponse r = exchange(std::string("GET /v1/version HTTP/1.1\r\nHost: localhost\r\n") + name +
                                   ": 127.0.0.1\r\nAuthorization: Bearer sesame-0123456789\r\n\r\n");
    EXPECT_EQ(r.status, 400) << name;
    EXPECT_EQ(error_code(r), "invalid_header") << name;
  }
  // Percent-encoded CR LF in a header value is decoded by the parser.
  {
    const RawResponse r = exchange(
        "GET /healthz HTTP/1.1\r\nHost: localhost\r\nX-Request-Id: a%0d%0aSet-Cookie: stolen=1\r\n\r\n");
    EXPECT_EQ(r.status, 400);
    EXPECT_EQ(error_code(r), "invalid_header");
    EXPECT_EQ(r.head.find("stolen"), std::string::npos);
  }
  // Fields that must appear once.
  for (const char* twice : {"Host: localhost\r\nHost: y\r\n",
                            "Host: localhost\r\nAuthorization: Bearer sesame-0123456789\r\n"
                            "authorization: Bearer sesame-0123456789\r\n"}) {
    const RawResponse r = exchange(std::string("GET /v1/version HTTP/1.1\r\n") + twice + "\r\n");
    EXPECT_EQ(r.status, 400) << twice;
    EXPECT_EQ(error_code(r), "invalid_header") << twice;
  }
  // Request smuggling shapes.
  EXPECT_EQ(exchange("POST /v1/plan HTTP/1.1\r\nHost: localhost\r\nContent-Length: 5\r\n"
                     "Content-Length: 6\r\n\r\n123456")
                .status,
            400);
  EXPECT_EQ(exchange("POST /v1/plan HTTP/1.1\r\nHost: localhost\r\nContent-Length: 5\r\n"
                     "Transfer-Encoding: chunked\r\n\r\n0\r\n\r\n")
                .status,
            400);
  EXPECT_EQ(exchange("POST /v1/plan HTTP/1.1\r\nHost: localhost\r\nContent-Length: -5\r\n\r\n").status,
            400);
  EXPECT_EQ(exchange("POST /v1/plan HTTP/1.1\r\nHost: localhost\r\nTransfer-Encoding: gzip\r\n\r\n").status,
            501);
  // A head over 64 KiB.
  EXPECT_EQ(exchange("GET /healthz HTTP/1.1\r\nHost: localhost\r\nX-Big: " + std::string(70000, 'a') +
                     "\r\n\r\n")
                .status,
            431);
  EXPECT_EQ(server.client().Get("/healthz")->status, 200);
}

TEST(FrontDoor, PipelinedRequestsAndExpectContinue) {
  TempDir dir;
  ServerProcess server(dir.path(), {});
  server.start();
  {
    Raw c(server.port());
    const std::string body = efe_request().dump();
    ASSERT_TRUE(c.send(std::string(kHealthz) + post("/v1/efe", body) +
                       "GET /v1/version HTTP/1.1\r\nHost: localhost\r\n\r\n"));
    const auto rs = c.responses(3, std::chrono::milliseconds(10000));
    ASSERT_EQ(rs.size(), 3U);
    EXPECT_EQ(rs[0].status, 200);
    EXPECT_NE(rs[0].body.find("\"ok\""), std::string::npos);
    EXPECT_EQ(rs[1].status, 200);
    EXPECT_NE(rs[1].body.find("\"efe\""), std::string::npos);
    EXPECT_EQ(rs[2].status, 200);
    EXPECT_NE(rs[2].body.find("\"version\""), std::string::npos);
  }
  {
    Raw c(server.port());
    const std::string body = plan_request().dump();
    ASSERT_TRUE(c.send("POST /v1/plan HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n"
                       "Expect: 100-continue\r\nContent-Length: " +
                       std::to_string(body.size()) + "\r\n\r\n"));
    const std::string interim = c.read_until(
        [](const std::string& d) { return d.find("\r\n\r\n") != std::string::npos; },
        std::chrono::milliseconds(5000));
    EXPECT_EQ(interim.rfind("HTTP/1.1 100 Continue\r\n\r\n", 0), 0U) << interim;
    ASSERT_TRUE(c.send(body));
    const RawResponse r = c.response();
    EXPECT_EQ(r.status, 200);
    // One interim response only.
    EXPECT_EQ(c.data().find("100 Continue", 10), std::string::npos);
  }
}

// A worker that has written a whole response waits a moment for the same
// client's next request and serves it itself (front_door.hpp, "Keeping a
// connection"). Whatever arrives then goes through the same checks as on
// the reactor: back-to-back requests are answered in order, a wrong key
// right after a response is 401 and closes, half a head after a pause far
// longer than the wait is finished by the reactor, one byte of a head and
// then nothing is cut off at the head timeout without holding a thread, and
// a compute request behind a light one waits for the compute slot (here:
// refused, as the queue is full) instead of slipping past it.
TEST(FrontDoor, KeptConnectionsAreServedBackToBackUnderTheSameRules) {
  TempDir dir;
  const std::string key = "k3pt-c0nnecti0ns-key-0123456789";
  ServerProcess server(dir.path(),
                       {"--threads", "3", "--max-inflight", "1", "--max-queued", "0",
                        "--header-timeout-ms", "1000", "--api-key", key, "--no-access-log"});
  server.start();
  const std::string auth = "Authorization: Bearer " + key + "\r\n";
  const std::string plan = plan_request().dump();
  const std::string healthz = "GET /healthz HTTP/1.1\r\nHost: localhost\r\n\r\n";
  {
    Raw c(server.port());
    for (int i = 0; i < 90; ++i) {  // within --keep-alive-max (100)
      ASSERT_TRUE(c.send(i % 2 == 0 ? post("/v1/plan", plan, auth) : healthz)) << i;
      const RawResponse r = c.response(std::chrono::milliseconds(10000));
      ASSERT_EQ(r.status, 200) << i << "\n" << r.head << r.body;
      EXPECT_NE(r.body.find(i % 2 == 0 ? "\"controls\"" : "\"ok\""), std::string::npos) << i;
    }
    // At once after a response: a wrong key.
    ASSERT_TRUE(c.send(post("/v1/plan", plan, "Authorization: Bearer wrong\r\n")));
    const RawResponse r = c.response(std::chrono::milliseconds(10000));
    EXPECT_EQ(r.status, 401) << r.head << r.body;
    EXPECT_TRUE(c.closed_by_server(std::chrono::milliseconds(5000)));
  }
  {
    // Half a head, a pause 100 times the worker's wait, the rest.
    Raw c(server.port());
    ASSERT_TRUE(c.send(healthz));
    ASSERT_EQ(c.response().status, 200);
    const std::string next = post("/v1/plan", plan, auth);
    ASSERT_TRUE(c.send(next.substr(0, 40)));
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    ASSERT_TRUE(c.send(next.substr(40)));
    const RawResponse r = c.response(std::chrono::milliseconds(10000));
    EXPECT_EQ(r.status, 200) << r.head << r.body;
    EXPECT_NE(r.body.find("\"controls\""), std::string::npos);
  }
  {
    // One byte of the next head on three connections (as many as threads),
    // then nothing: /healthz stays prompt, each gets 408 and is closed.
    std::vector<std::unique_ptr<Raw>> stalled;
    for (int i = 0; i < 3; ++i) {
      auto c = std::make_unique<Raw>(server.port());
      ASSERT_TRUE(c->send(healthz));
      ASSERT_EQ(c->response().status, 200);
      ASSERT_TRUE(c->send("P"));
      stalled.push_back(std::move(c));
    }
    int failures = 0;
    const double worst = worst_healthz_ms(server.port(), 10, &failures);
    std::printf(
        "[front door] /healthz worst of 10 with 3 kept connections stalled in a head: "
        "%.2f ms\n",
        worst);
    EXPECT_EQ(failures, 0);
    EXPECT_LT(worst, 500.0);
    for (auto& c : stalled) {
      const RawResponse r = c->response(std::chrono::milliseconds(5000));
      EXPECT_EQ(r.status, 408) << r.head;
      EXPECT_TRUE(c->closed_by_server(std::chrono::milliseconds(3000)));
    }
  }
  {
    // The only compute slot taken by a landscape: a plan pipelined behind a
    // /healthz on a kept connection is refused like any other.
    json req = landscape_request();
    req["x"]["n"] = 250;
    req["y"]["n"] = 250;
    const std::string big = req.dump();
    auto busy = std::async(std::launch::async, [&] {
      Raw b(server.port());
      if (!b.send(post("/v1/landscape", big, auth))) return 0;
      return b.response(std::chrono::milliseconds(60000)).status;
    });
    ASSERT_TRUE(eventually(
        [&] {
          auto m = server.client().Get("/metrics", {{"Authorization", "Bearer " + key}});
          return m && m->body.find("efeplan_http_compute_executing 1") != std::string::npos;
        },
        std::chrono::milliseconds(10000)));
    Raw c(server.port());
    ASSERT_TRUE(c.send(healthz + post("/v1/plan", plan, auth)));
    const auto rs = c.responses(2, std::chrono::milliseconds(10000));
    if (busy.wait_for(std::chrono::seconds(0)) != std::future_status::ready) {
      ASSERT_EQ(rs.size(), 2U);
      EXPECT_EQ(rs[0].status, 200);
      EXPECT_EQ(rs[1].status, 503) << rs[1].body;
      EXPECT_EQ(error_code(rs[1]), "overloaded");
    }
    EXPECT_EQ(busy.get(), 200);
  }
}

}  // namespace
}  // namespace efeplan::test
