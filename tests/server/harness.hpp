// Starts the real efeplan-server binary on an ephemeral loopback port with a
// temporary database and web root, and talks to it. Every wait is a bounded
// poll; nothing sleeps for a fixed time or uses a fixed port.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "efeplan/api/api.hpp"
// After Eigen (via api.hpp): see server/include/efeplan/server/http.hpp.
#include <httplib.h>

namespace efeplan::test {

namespace fs = std::filesystem;
using api::json;

class TempDir {
 public:
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  [[nodiscard]] const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

void write_file(const fs::path& p, const std::string& bytes);
std::string read_file(const fs::path& p);

class ServerProcess {
 public:
  // `dir` holds the logs; args are appended after --port 0.
  ServerProcess(fs::path dir, std::vector<std::string> args,
                std::map<std::string, std::string> env = {});
  ~ServerProcess();  // SIGKILL if still running
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  // Starts and waits (bounded) for the printed port and a 200 from /healthz.
  void start();
  // Sends `sig` and waits (bounded) for the exit; returns the exit status, or
  // -1 when it was killed by a signal or did not exit in time.
  int stop(int sig, std::chrono::milliseconds limit = std::chrono::milliseconds(20000));
  void kill9();

  [[nodiscard]] int port() const { return port_; }
  [[nodiscard]] bool running() const { return pid_ > 0; }
  [[nodiscard]] std::string stdout_text() const;
  [[nodiscard]] std::string stderr_text() const;
  [[nodiscard]] httplib::Client client(const std::string& api_key = "") const;

 private:
  void expect_no_sanitizer_report(pid_t pid) const;

  fs::path dir_;
  std::vector<std::string> args_;
  std::map<std::string, std::string> env_;
  pid_t pid_ = -1;
  int port_ = 0;
  int generation_ = 0;
  fs::path out_, err_;
};

// Polls `pred` every few milliseconds until it holds or `limit` passes.
template <typename Pred>
bool eventually(Pred pred, std::chrono::milliseconds limit = std::chrono::milliseconds(30000)) {
  const auto deadline = std::chrono::steady_clock::now() + limit;
  for (;;) {
    if (pred()) return true;
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

// A raw HTTP/1.1 exchange over a loopback socket (for request lines a client
// library would normalise): returns the status code and the body.
struct RawResponse {
  int status = 0;
  std::string head;
  std::string body;
};
RawResponse raw_request(int port, const std::string& request_text);

// The JSON body of a response (fails the test if it is not JSON).
json body_json(const httplib::Result& r);

// The paper's set-up (Section 5) as request pieces.
json paper_model();
json paper_belief();
json paper_goal();
json plan_request(double start_x2 = -1.0);
json efe_request();
json filter_request();
json landscape_request();

// A copy without the fields that measure time (solver.time_ms, plan_ms...).
json without_timing(json j);

}  // namespace efeplan::test
