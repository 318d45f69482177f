// Load client for the agents resource (bench/agents/run.sh starts a server
// and runs it). Two measurements of POST /v1/agents/{id}/steps on the
// paper's set-up (EFE2, T = 5, range-bearing station, LD_LBFGS warm-started,
// each agent's robot simulated here with its noise drawn from a seed):
//
//   efeplan-agents-load single PORT STEPS
//     one kept-alive connection, one agent, STEPS steps back to back:
//     p50 / p99 / max of the round trip, errors, and p50 / p99 of the
//     server's own time for the step (its Server-Timing: app).
//   efeplan-agents-load single_raw PORT STEPS
//     the same over a plain socket (one send a request, the response read
//     to its Content-Length): the round trip without cpp-httplib's client.
//   efeplan-agents-load fleet PORT AGENTS CONNECTIONS ROUNDS
//     AGENTS agents, CONNECTIONS kept-alive connections (one thread each);
//     connection c steps agents c, c + CONNECTIONS, ... round-robin, ROUNDS
//     times over all agents: steps/s, p50 / p99, errors (any answer but
//     200, any index that is not the next one).
//
// Every step carries its index. Prints one JSON object.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "efeplan/api/api.hpp"
#include "paper_agent.hpp"
// After Eigen (via api.hpp): see server/include/efeplan/server/http.hpp.
#include <httplib.h>

namespace {

using efeplan::api::json;
using Clock = std::chrono::steady_clock;

const char* const kAgent = efeplan::bench::kPaperAgentRequest;

// One agent's robot: the paper's double integrator (dt 0.5), noise drawn
// here; its control is the agent's last answer.
struct Robot {
  std::string id;
  long index = 0;
  double x[4] = {0, -1, 0, 0};
  double u[2] = {0, 0};
  std::mt19937_64 rng;
  std::normal_distribution<double> n{0.0, 1.0};
  std::string next_body() {
    const double dt = 0.5, s = 0.1;
    // x = A x + B u + e (Q with sigma^2, as the preset; its velocity part).
    for (int a = 0; a < 2; ++a) {
      x[a] += dt * x[a + 2] + 0.5 * dt * dt * u[a];
      x[a + 2] += dt * u[a] + s * std::sqrt(dt) * n(rng);
    }
    const double r = std::hypot(x[0], x[1]) + 1e-3 * n(rng);
    const double b = std::atan2(x[1], x[0]) + 1e-3 * n(rng);
    json body = json::object();
    body["index"] = index + 1;
    body["observation"] = {r, b};
    return body.dump();
  }
  bool take(const std::string& answer) {
    const json j = json::parse(answer, nullptr, false);
    if (!j.is_object() || j.value("index", -1L) != index + 1) return false;
    index = j["index"].get<long>();
    u[0] = j["control"][0].get<double>();
    u[1] = j["control"][1].get<double>();
    return true;
  }
};

bool create(httplib::Client& c, Robot& r, uint64_t seed) {
  auto res = c.Post("/v1/agents", kAgent, "application/json");
  if (!res || res->status != 201) return false;
  const json j = json::parse(res->body);
  r.id = j["id"].get<std::string>();
  r.u[0] = j["control"][0].get<double>();
  r.u[1] = j["control"][1].get<double>();
  r.rng.seed(seed);
  return true;
}

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5);
  return v[std::min(i, v.size() - 1)];
}

httplib::Client client(int port) {
  httplib::Client c("127.0.0.1", port);
  c.set_keep_alive(true);
  c.set_tcp_nodelay(true);  // one request a round trip: no Nagle wait on the body
  c.set_read_timeout(30, 0);
  return c;
}

// One connection's figures, one JSON line: round trips and the server's
// own time (Server-Timing: app) per step; exits non-zero on any error.
int report_single(const char* mode, int steps, int errors, const std::vector<double>& ms,
                  const std::vector<double>& app) {
  json out = {{"mode", mode},
              {"steps", steps},
              {"errors", errors},
              {"p50_ms", quantile(ms, 0.5)},
              {"p90_ms", quantile(ms, 0.9)},
              {"p99_ms", quantile(ms, 0.99)},
              {"max_ms", quantile(ms, 1.0)},
              {"server_app_p50_ms", quantile(app, 0.5)},
              {"server_app_p99_ms", quantile(app, 0.99)}};
  std::printf("%s\n", out.dump().c_str());
  return errors == 0 ? 0 : 1;
}

int single(int port, int steps) {
  auto c = client(port);
  Robot r;
  if (!create(c, r, 1)) {
    std::fprintf(stderr, "cannot create the agent\n");
    return 1;
  }
  std::vector<double> ms;
  std::vector<double> app;
  ms.reserve(static_cast<std::size_t>(steps));
  long errors = 0;
  for (int k = 0; k < steps; ++k) {
    const std::string body = r.next_body();
    const auto t0 = Clock::now();
    auto res = c.Post(("/v1/agents/" + r.id + "/steps").c_str(), body, "application/json");
    ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    if (!res || res->status != 200 || !r.take(res->body)) {
      ++errors;
      continue;
    }
    // The server's own time for the step (parse, filter, plan, store, JSON).
    const std::string timing = res->get_header_value("Server-Timing");
    if (const auto at = timing.find("app;dur="); at != std::string::npos) {
      app.push_back(std::atof(timing.c_str() + at + 8));
    }
  }
  // EFEPLAN_LOAD_TRACE=FILE: every step's round trip, ms, one a line.
  if (const char* trace = std::getenv("EFEPLAN_LOAD_TRACE")) {
    if (std::FILE* f = std::fopen(trace, "w")) {
      for (double v : ms) std::fprintf(f, "%.4f\n", v);
      std::fclose(f);
    }
  }
  return report_single("single", steps, errors, ms, app);
}

// The same steps over a plain socket: each request written with one send,
// the response read until its Content-Length is complete. The round trip is
// then the server's and the kernel's, without cpp-httplib's client (which
// costs about 0.1 ms of CPU a step here, part of it inside the round trip).
int single_raw(int port, int steps) {
  auto c = client(port);
  Robot r;
  if (!create(c, r, 1)) {
    std::fprintf(stderr, "cannot create the agent\n");
    return 1;
  }
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (fd < 0 || ::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    std::fprintf(stderr, "cannot connect\n");
    return 1;
  }
  const int one = 1;
  ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  const std::string head = "POST /v1/agents/" + r.id +
                           "/steps HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(port) +
                           "\r\nContent-Type: application/json\r\nContent-Length: ";
  std::vector<double> ms;
  std::vector<double> app;
  ms.reserve(static_cast<std::size_t>(steps));
  long errors = 0;
  std::string in;
  char buf[65536];
  for (int k = 0; k < steps; ++k) {
    const std::string body = r.next_body();
    const std::string req = head + std::to_string(body.size()) + "\r\n\r\n" + body;
    const auto t0 = Clock::now();
    bool ok = ::send(fd, req.data(), req.size(), MSG_NOSIGNAL) == static_cast<ssize_t>(req.size());
    std::size_t head_end = std::string::npos;
    std::size_t length = 0;
    in.clear();
    while (ok) {
      const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
      if (n <= 0) {
        ok = false;
        break;
      }
      in.append(buf, static_cast<std::size_t>(n));
      if (head_end == std::string::npos) {
        head_end = in.find("\r\n\r\n");
        if (head_end == std::string::npos) continue;
        const auto at = in.find("\r\nContent-Length: ");
        if (at == std::string::npos || at > head_end) {
          ok = false;
          break;
        }
        length = std::strtoul(in.c_str() + at + 18, nullptr, 10);
      }
      if (in.size() >= head_end + 4 + length) break;
    }
    ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    if (!ok || in.compare(0, 12, "HTTP/1.1 200") != 0 || !r.take(in.substr(head_end + 4, length))) {
      ++errors;
      break;  // the connection's framing is lost
    }
    const auto at = in.find("Server-Timing: app;dur=");
    if (at != std::string::npos && at < head_end) {
      app.push_back(std::atof(in.c_str() + at + 23));
    }
  }
  ::close(fd);
  return report_single("single_raw", steps, errors, ms, app);
}

int fleet(int port, int agents, int connections, int rounds) {
  std::vector<Robot> robots(static_cast<std::size_t>(agents));
  {
    auto c = client(port);
    for (int i = 0; i < agents; ++i) {
      if (!create(c, robots[static_cast<std::size_t>(i)], static_cast<uint64_t>(i) + 1)) {
        std::fprintf(stderr, "cannot create agent %d\n", i);
        return 1;
      }
    }
  }
  std::atomic<long> errors{0};
  std::vector<std::vector<double>> ms(static_cast<std::size_t>(connections));
  const auto t0 = Clock::now();
  std::vector<std::thread> threads;
  for (int t = 0; t < connections; ++t) {
    threads.emplace_back([&, t] {
      auto c = client(port);
      auto& mine = ms[static_cast<std::size_t>(t)];
      for (int round = 0; round < rounds; ++round) {
        for (int i = t; i < agents; i += connections) {
          Robot& r = robots[static_cast<std::size_t>(i)];
          const std::string body = r.next_body();
          const auto s0 = Clock::now();
          auto res = c.Post(("/v1/agents/" + r.id + "/steps").c_str(), body, "application/json");
          mine.push_back(std::chrono::duration<double, std::milli>(Clock::now() - s0).count());
          if (!res || res->status != 200 || !r.take(res->body)) {
            if (errors.fetch_add(1) < 5) {
              std::fprintf(stderr, "error: %s\n",
                           res ? (std::to_string(res->status) + " " + res->body).c_str()
                               : httplib::to_string(res.error()).c_str());
            }
          }
        }
      }
    });
  }
  for (auto& th : threads) th.join();
  const double seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  std::vector<double> all;
  for (const auto& v : ms) all.insert(all.end(), v.begin(), v.end());
  json out = {{"mode", "fleet"},
              {"agents", agents},
              {"connections", connections},
              {"rounds", rounds},
              {"steps", all.size()},
              {"errors", errors.load()},
              {"seconds", seconds},
              {"steps_per_second", static_cast<double>(all.size()) / seconds},
              {"p50_ms", quantile(all, 0.5)},
              {"p99_ms", quantile(all, 0.99)},
              {"max_ms", quantile(all, 1.0)}};
  std::printf("%s\n", out.dump().c_str());
  return errors.load() == 0 ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string mode = argc > 1 ? argv[1] : "";
  if (mode == "single" && argc == 4) return single(std::atoi(argv[2]), std::atoi(argv[3]));
  if (mode == "single_raw" && argc == 4) return single_raw(std::atoi(argv[2]), std::atoi(argv[3]));
  if (mode == "fleet" && argc == 6) {
    return fleet(std::atoi(argv[2]), std::atoi(argv[3]), std::atoi(argv[4]), std::atoi(argv[5]));
  }
  std::fprintf(stderr,
               "usage: efeplan-agents-load single PORT STEPS\n"
               "       efeplan-agents-load single_raw PORT STEPS\n"
               "       efeplan-agents-load fleet PORT AGENTS CONNECTIONS ROUNDS\n");
  return 2;
}
