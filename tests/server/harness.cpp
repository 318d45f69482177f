// The test harness for the real server binary (see harness.hpp).
#include "harness.hpp"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <regex>
#include <sstream>
#include <stdexcept>
#include <thread>

extern char** environ;

namespace efeplan::test {

TempDir::TempDir() {
  std::string tmpl = (fs::temp_directory_path() / "efeplan-server-test-XXXXXX").string();
  if (mkdtemp(tmpl.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
  path_ = tmpl;
}

TempDir::~TempDir() {
  std::error_code ec;
  fs::remove_all(path_, ec);
}

void write_file(const fs::path& p, const std::string& bytes) {
  fs::create_directories(p.parent_path());
  std::ofstream out(p, std::ios::binary);
  out << bytes;
}

std::string read_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

ServerProcess::ServerProcess(fs::path dir, std::vector<std::string> args,
                             std::map<std::string, std::string> env)
    : dir_(std::move(dir)), args_(std::move(args)), env_(std::move(env)) {}

ServerProcess::~ServerProcess() {
  if (pid_ > 0) kill9();
}

void ServerProcess::start() {
  ASSERT_LE(pid_, 0) << "already running";
  ++generation_;
  out_ = dir_ / ("server-" + std::to_string(generation_) + ".out");
  err_ = dir_ / ("server-" + std::to_string(generation_) + ".err");

  std::vector<std::string> argv_s = {EFEPLAN_SERVER_BINARY, "--port", "0", "--host", "127.0.0.1"};
  argv_s.insert(argv_s.end(), args_.begin(), args_.end());
  // The environment without inherited EFEPLAN_* settings, plus the test's.
  std::vector<std::string> env_s;
  for (char** e = environ; *e != nullptr; ++e) {
    if (std::strncmp(*e, "EFEPLAN_", 8) != 0) env_s.emplace_back(*e);
  }
  for (const auto& [k, v] : env_) env_s.push_back(k + "=" + v);
  std::vector<char*> argv, envp;
  for (auto& s : argv_s) argv.push_back(s.data());
  argv.push_back(nullptr);
  for (auto& s : env_s) envp.push_back(s.data());
  envp.push_back(nullptr);

  const pid_t pid = fork();
  ASSERT_GE(pid, 0) << std::strerror(errno);
  if (pid == 0) {
    FILE* o = std::freopen(out_.c_str(), "w", stdout);
    FILE* e = std::freopen(err_.c_str(), "w", stderr);
    if (o == nullptr || e == nullptr) _exit(126);
    execve(argv[0], argv.data(), envp.data());
    _exit(127);
  }
  pid_ = pid;

  const std::regex listening(R"(listening on http://127\.0\.0\.1:(\d+))");
  bool exited = false;
  const bool found = eventually(
      [&] {
        int status = 0;
        if (waitpid(pid_, &status, WNOHANG) == pid_) {
          exited = true;
          return true;
        }
        std::smatch m;
        const std::string text = read_file(out_);
        if (std::regex_search(text, m, listening)) {
          port_ = std::stoi(m[1].str());
          return true;
        }
        return false;
      },
      std::chrono::milliseconds(30000));
  if (exited) {
    pid_ = -1;
    FAIL() << "the server exited during start-up:\n" << stdout_text() << stderr_text();
  }
  ASSERT_TRUE(found) << "no 'listening on' line:\n" << stdout_text() << stderr_text();
  httplib::Client c("127.0.0.1", port_);
  c.set_connection_timeout(std::chrono::seconds(2));
  const bool healthy = eventually([&] {
    auto r = c.Get("/healthz");
    return r && r->status == 200;
  });
  ASSERT_TRUE(healthy) << "/healthz never answered 200:\n" << stderr_text();
}

int ServerProcess::stop(int sig, std::chrono::milliseconds limit) {
  if (pid_ <= 0) return -1;
  ::kill(pid_, sig);
  int status = 0;
  const bool exited = eventually([&] { return waitpid(pid_, &status, WNOHANG) == pid_; }, limit);
  if (!exited) {
    kill9();
    return -1;
  }
  const pid_t pid = pid_;
  pid_ = -1;
  expect_no_sanitizer_report(pid);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

void ServerProcess::kill9() {
  if (pid_ <= 0) return;
  const pid_t pid = pid_;
  int status = 0;
  if (waitpid(pid_, &status, WNOHANG) == pid_) {
    // The server ended on its own while the test still held it: a crash, or
    // a sanitizer that stopped it (abort_on_error, halt_on_error).
    ADD_FAILURE() << "the server (pid " << pid << ") had exited before the test stopped it ("
                  << (WIFSIGNALED(status) ? "signal " + std::to_string(WTERMSIG(status))
                                          : "exit status " + std::to_string(WEXITSTATUS(status)))
                  << "):\n"
                  << stderr_text();
  } else {
    ::kill(pid_, SIGKILL);
    waitpid(pid_, &status, 0);
  }
  pid_ = -1;
  expect_no_sanitizer_report(pid);
}

// In a sanitizer build (scripts/sanitize.sh) the server writes its reports of
// memory errors, undefined behaviour, leaks and data races to stderr (unless
// log_path sends them to files, which that script checks). A report fails the
// test even when the server went on answering or still exited with 0.
void ServerProcess::expect_no_sanitizer_report(pid_t pid) const {
  static const std::regex report(R"((SUMMARY|ERROR|WARNING): [A-Za-z]*Sanitizer)");
  const std::string text = stderr_text();
  if (std::regex_search(text, report)) {
    ADD_FAILURE() << "sanitizer report from the server (pid " << pid << "):\n" << text;
  }
}

std::string ServerProcess::stdout_text() const { return read_file(out_); }
std::string ServerProcess::stderr_text() const { return read_file(err_); }

httplib::Client ServerProcess::client(const std::string& api_key) const {
  httplib::Client c("127.0.0.1", port_);
  c.set_connection_timeout(std::chrono::seconds(5));
  c.set_read_timeout(std::chrono::seconds(120));
  c.set_write_timeout(std::chrono::seconds(30));
  if (!api_key.empty()) c.set_bearer_token_auth(api_key);
  return c;
}

RawResponse raw_request(int port, const std::string& request_text) {
  RawResponse out;
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return out;
  timeval tv{10, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    ::close(fd);
    return out;
  }
  std::size_t sent = 0;
  while (sent < request_text.size()) {
    const ssize_t n =
        ::send(fd, request_text.data() + sent, request_text.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) break;
    sent += static_cast<std::size_t>(n);
  }
  // Read one response: up to the end of the head, then Content-Length bytes
  // (or until the server closes).
  std::string data;
  char buf[4096];
  for (int i = 0; i < 100000; ++i) {
    const auto head_end = data.find("\r\n\r\n");
    if (head_end != std::string::npos) {
      static const std::regex length_re("\r\nContent-Length: *([0-9]+)", std::regex::icase);
      std::smatch m;
      const std::string head = data.substr(0, head_end);
      if (std::regex_search(head, m, length_re) &&
          data.size() >= head_end + 4 + std::stoul(m[1].str())) {
        break;
      }
    }
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;
    data.append(buf, static_cast<std::size_t>(n));
  }
  ::close(fd);
  const auto split = data.find("\r\n\r\n");
  out.head = data.substr(0, split);
  if (split != std::string::npos) out.body = data.substr(split + 4);
  if (data.rfind("HTTP/1.", 0) == 0 && data.size() > 12) out.status = std::stoi(data.substr(9, 3));
  return out;
}

json body_json(const httplib::Result& r) {
  if (!r) {
    ADD_FAILURE() << "no response: " << httplib::to_string(r.error());
    return json();
  }
  try {
    return json::parse(r->body);
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not JSON (" << e.what() << "): " << r->body.substr(0, 200);
    return json();
  }
}

json paper_model() {
  return json::parse(R"({
    "dynamics": {"preset": "double_integrator_2d", "dt": 0.5, "sigma": [0.1, 0.1]},
    "sensor": {"type": "range_bearing", "station": [0, 0],
               "R": [[0.001, 0], [0, 0.001]]}})");
}

json paper_belief() {
  return json::parse(R"({"mean": [0, -1, 0, 0],
    "cov": [[0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 0.5, 0], [0, 0, 0, 0.5]]})");
}

json paper_goal() { return json::parse(R"({"state": [0, 1, 0, 0], "cov": [[0.5, 0], [0, 0.5]]})"); }

json plan_request(double start_x2) {
  json j = json::object();
  j["model"] = paper_model();
  j["belief"] = paper_belief();
  j["belief"]["mean"][1] = start_x2;
  j["goal"] = paper_goal();
  j["objective"] = json::parse(R"({"approximation": "ET2", "ambiguity": true})");
  j["horizon"] = 5;
  j["control_bounds"] = json::parse(R"({"lower": [-1, -1], "upper": [1, 1]})");
  return j;
}

json efe_request() {
  json j = json::object();
  j["model"] = paper_model();
  j["belief"] = paper_belief();
  j["goal"] = paper_goal();
  j["objective"] = json::parse(R"({"approximation": "ET2", "ambiguity": true})");
  j["controls"] = json::parse("[[0.1, 0.2], [0, 0.3], [-0.2, 0.1], [0, 0], [0.5, -0.5]]");
  return j;
}

json filter_request() {
  json j = json::object();
  j["model"] = paper_model();
  j["belief"] = paper_belief();
  j["approximation"] = "ET2";
  j["steps"] = json::parse(R"([{"control": [0.1, 0.2], "observation": [1.0, -1.5]},
                               {"control": [0.0, 0.3], "observation": [0.9, -1.4]}])");
  return j;
}

json landscape_request() {
  json j = json::object();
  j["model"] = paper_model();
  j["goal"] = paper_goal();
  j["cov"] = json::parse("[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]");
  j["x"] = json::parse(R"({"min": -1.5, "max": 1.5, "n": 31})");
  j["y"] = json::parse(R"({"min": -0.8, "max": 2.2, "n": 31})");
  j["objectives"] = json::parse(R"(["EFE1", "EFER", "EFE2", "EFEU"])");
  return j;
}

json without_timing(json j) {
  if (j.is_object()) {
    for (const char* key : {"time_ms", "plan_ms", "plan_ms_median", "plan_ms_p90", "plan_ms_max"}) {
      j.erase(key);
    }
    for (auto it = j.begin(); it != j.end(); ++it) *it = without_timing(*it);
  } else if (j.is_array()) {
    for (auto& v : j) v = without_timing(v);
  }
  return j;
}

}  // namespace efeplan::test
