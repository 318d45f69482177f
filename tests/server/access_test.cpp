// Access control and the web root against the real server (Hardening item
// 9). With --api-key, every /v1/ route and method (known, unknown, and the
// 405 ones) answers 401 with WWW-Authenticate unless the request carries
// exactly "Authorization: Bearer <key>"; header tricks do not get past it;
// /healthz, /metrics and the dashboard's files stay open; the key is never in
// a response or in the server's output; the comparison's latency does not
// depend on how much of the key a guess gets right. Static files never leave
// the web root, whatever the path spells.
//
// Requests go over raw sockets so that every header and path byte is sent as
// written. Every figure is printed (std::printf) so it can be quoted.
#include <gtest/gtest.h>

#include <sys/stat.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <regex>
#include <string>
#include <utility>
#include <vector>

#include "harness.hpp"

namespace efeplan::test {
namespace {

using Clock = std::chrono::steady_clock;

// Long enough that a comparison leaking its position would have room to show.
const std::string kKey = "efeplan-access-test-key-5c1f93ab27e04d68b9f1a7c3e2d46b80";

struct Sent {
  Sent(std::string m, std::string t, std::vector<std::string> h = {}, std::string b = "")
      : method(std::move(m)), target(std::move(t)), headers(std::move(h)), body(std::move(b)) {}
  std::string method;
  std::string target;
  std::vector<std::string> headers;  // "Name: value", sent as written
  std::string body;
};

RawResponse send_raw(int port, const Sent& s) {
  std::string text = s.method + " " + s.target + " HTTP/1.1\r\nHost: 127.0.0.1\r\n";
  text += "Connection: close\r\n";
  for (const std::string& h : s.headers) text += h + "\r\n";
  if (!s.body.empty()) text += "Content-Type: application/json\r\n";
  if (!s.body.empty() || s.method == "POST" || s.method == "PUT" || s.method == "PATCH" ||
      s.method == "DELETE") {
    text += "Content-Length: " + std::to_string(s.body.size()) + "\r\n";
  }
  text += "\r\n" + s.body;
  return raw_request(port, text);
}

std::string header_value(const std::string& head, const std::string& name) {
  const std::regex re("\r\n" + name + ": *([^\r\n]*)", std::regex::icase);
  std::smatch m;
  if (std::regex_search(head, m, re)) return m[1].str();
  return "";
}

std::string error_code(const RawResponse& r) {
  try {
    const json j = json::parse(r.body);
    return j.at("error").at("code").get<std::string>();
  } catch (const std::exception&) {
    return "";
  }
}

// The /v1/ requests of the contract: every route with every method it has,
// the 405 ones, unknown paths, and spellings that decode to /v1/.
struct Route {
  std::string method;
  std::string target;
  std::string body;
  int status_with_key;  // what the right key gets
};

std::vector<Route> v1_routes(const std::string& run_id, const std::string& deletable_id) {
  const std::string plan = api::dump(plan_request());
  return {
      {"GET", "/v1/version", "", 200},
      {"HEAD", "/v1/version", "", 200},
      {"GET", "/v1/openapi.json", "", 200},
      {"HEAD", "/v1/openapi.json", "", 200},
      {"POST", "/v1/filter", api::dump(filter_request()), 200},
      {"POST", "/v1/efe", api::dump(efe_request()), 200},
      {"POST", "/v1/plan", plan, 200},
      {"POST", "/v1/landscape", api::dump(landscape_request()), 200},
      {"POST", "/v1/runs",
       R"({"preset": "kouw2024", "scenario": {"steps": 2}, "agents": ["EFE1"], "repetitions": 1})",
       202},
      {"GET", "/v1/runs", "", 200},
      {"HEAD", "/v1/runs", "", 200},
      {"GET", "/v1/runs?limit=5&offset=0", "", 200},
      {"GET", "/v1/runs/" + run_id, "", 200},
      {"HEAD", "/v1/runs/" + run_id, "", 200},
      {"GET", "/v1/runs/" + run_id + "/trajectories", "", 200},
      {"GET", "/v1/runs/no-such-run", "", 404},
      {"DELETE", "/v1/runs/no-such-run", "", 404},
      {"DELETE", "/v1/runs/" + deletable_id, "", 204},
      // The route exists, not with this method.
      {"GET", "/v1/plan", "", 405},
      {"DELETE", "/v1/plan", "", 405},
      {"PUT", "/v1/runs", "{}", 405},
      {"PATCH", "/v1/version", "{}", 405},
      {"POST", "/v1/version", "{}", 405},
      {"DELETE", "/v1/runs", "", 405},
      {"POST", "/v1/runs/" + run_id + "/trajectories", "{}", 405},
      // Unknown /v1 paths: not revealed without the key.
      {"GET", "/v1/no-such-route", "", 404},
      {"POST", "/v1/no-such-route", "{}", 404},
      {"DELETE", "/v1/no-such-route", "", 404},
      {"GET", "/v1", "", 404},
      {"GET", "/v1/", "", 404},
      {"GET", "/v1/runs/a/b/c", "", 404},
      // Spellings that decode to /v1/ paths.
      {"GET", "/v1%2fversion", "", 200},
      {"GET", "/%76%31/version", "", 200},
      {"GET", "/v1/../v1/version", "", 404},
  };
}

// A credential (or trick) that must not pass, as the headers sent and a
// query string appended to the target.
struct Attempt {
  Attempt(std::string n, std::vector<std::string> h, std::string q, bool bad_request_too = false)
      : name(std::move(n)), headers(std::move(h)), query(std::move(q)),
        may_be_400(bad_request_too) {}
  std::string name;
  std::vector<std::string> headers;
  std::string query;
  bool may_be_400 = false;  // a malformed header may also be refused as 400
};

std::vector<Attempt> wrong_credentials() {
  std::string one_changed_last = kKey, one_changed_first = kKey, one_changed_mid = kKey;
  one_changed_last.back() = one_changed_last.back() == '0' ? '1' : '0';
  one_changed_first.front() = one_changed_first.front() == 'e' ? 'f' : 'e';
  one_changed_mid[kKey.size() / 2] ^= 0x01;
  const std::string b = "Authorization: Bearer ";
  return {
      {"no Authorization", {}, ""},
      {"wrong key", {b + "not-the-key"}, ""},
      {"empty bearer", {"Authorization: Bearer "}, ""},
      {"empty header", {"Authorization:"}, ""},
      {"last byte changed", {b + one_changed_last}, ""},
      {"first byte changed", {b + one_changed_first}, ""},
      {"middle byte changed", {b + one_changed_mid}, ""},
      {"prefix of the key", {b + kKey.substr(0, kKey.size() - 1)}, ""},
      {"half the key", {b + kKey.substr(0, kKey.size() / 2)}, ""},
      {"key plus one char", {b + kKey + "x"}, ""},
      {"key plus a space and more", {b + kKey + " extra"}, ""},
      {"key twice", {b + kKey + kKey}, ""},
      {"lower-case bearer", {"Authorization: bearer " + kKey}, ""},
      {"upper-case BEARER", {"Authorization: BEARER " + kKey}, ""},
      {"two spaces", {"Authorization: Bearer  " + kKey}, ""},
      {"tab after Bearer", {"Authorization: Bearer\t" + kKey}, ""},
      {"no scheme", {"Authorization: " + kKey}, ""},
      {"Basic scheme", {"Authorization: Basic " + kKey}, ""},
      {"Token scheme", {"Authorization: Token " + kKey}, ""},
      {"key in X-Api-Key", {"X-Api-Key: " + kKey}, ""},
      {"key in a cookie", {"Cookie: api_key=" + kKey}, ""},
      {"key in the query", {}, "api_key=" + kKey + "&key=" + kKey + "&access_token=" + kKey},
      {"key in the query with a wrong header", {b + "wrong"}, "access_token=" + kKey},
      // Two Authorization headers: refused as 400 by the front door (or 401).
      {"two headers: wrong, right", {b + "wrong", b + kKey}, "", true},
      // The server's own name for the peer's address: refused as 400
      // (reserved) or 401, never trusted.
      {"REMOTE_ADDR header", {"REMOTE_ADDR: 127.0.0.1"}, "", true},
      {"REMOTE_ADDR with a wrong key", {"REMOTE_ADDR: 127.0.0.1", b + "wrong"}, "", true},
      {"REMOTE_PORT header", {"REMOTE_PORT: 1"}, "", true},
      {"forwarding headers",
       {"X-Forwarded-For: 127.0.0.1", "X-Real-IP: 127.0.0.1", "Forwarded: for=127.0.0.1"},
       ""},
      {"encoded CRLF then Authorization",
       {"X-Note: a%0d%0aAuthorization: Bearer " + kKey},
       "",
       true},
      {"encoded CRLF in the credential",
       {"Authorization: Bearer wrong%0d%0aAuthorization: Bearer " + kKey},
       "",
       true},
      {"encoded CRLF after the key", {b + kKey + "%0d%0aX-Other: 1"}, "", true},
      {"encoded NUL after the key", {b + kKey + "%00"}, "", true},
      {"encoded LF REMOTE_ADDR", {"X-Note: a%0aREMOTE_ADDR: 127.0.0.1"}, "", true},
  };
}

class Access : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    const fs::path base = dir_->path() / "x";
    web_ = new fs::path(base / "web");
    write_file(*web_ / "index.html", "<!doctype html><title>efeplan dashboard</title>");
    // Every name in the root and sub/ is listed: the escapes below are
    // refused even so.
    write_file(*web_ / "static-files.txt", "*\nsub/*\nlink-dir/*\nlink-sibling/*\n");
    write_file(*web_ / "app.js", "console.log('efeplan');");
    write_file(*web_ / "sub" / "page.html", "<p>efeplan sub page</p>");
    write_file(*web_ / ".env", "EFEPLAN_SECRET=dot-file-secret-marker");
    write_file(*web_ / "sub" / ".hidden", "hidden-file-secret-marker");
    // Outside the web root: a file beside it, a folder, and a sibling whose
    // name starts with the web root's (/x/web-secret next to /x/web).
    write_file(base / "secret.txt", "outside-file-secret-marker");
    write_file(base / "outside-dir" / "inner.txt", "outside-dir-secret-marker");
    write_file(base / "web-secret" / "secret.txt", "prefix-sibling-secret-marker");
    write_file(base / "web-secret" / "index.html", "prefix-sibling-index-marker");
    fs::create_symlink(base / "secret.txt", *web_ / "link-file");
    fs::create_symlink("../secret.txt", *web_ / "link-file-relative");
    fs::create_directory_symlink(base / "outside-dir", *web_ / "link-dir");
    fs::create_directory_symlink("../web-secret", *web_ / "link-sibling");
    fs::create_directory_symlink("/etc", *web_ / "link-etc");
    fs::create_symlink("/dev/zero", *web_ / "zero");
    fs::create_symlink("loop", *web_ / "loop");
    fs::create_symlink("index.html", *web_ / "inside-link.html");  // stays inside: allowed
    ::mkfifo((*web_ / "fifo").c_str(), 0600);  // not a regular file: never opened
    server_ = new ServerProcess(dir_->path(), {"--db", (dir_->path() / "runs.db").string(),
                                               "--web-root", web_->string(), "--api-key", kKey,
                                               "--workers", "1"});
    server_->start();
  }
  static void TearDownTestSuite() {
    if (server_ != nullptr) {
      EXPECT_EQ(server_->stop(SIGTERM), 0);
      // The key is never printed or logged, also not at shutdown.
      EXPECT_EQ(server_->stdout_text().find(kKey), std::string::npos);
      EXPECT_EQ(server_->stderr_text().find(kKey), std::string::npos);
      EXPECT_EQ(server_->stderr_text().find(kKey.substr(0, 24)), std::string::npos);
    }
    delete server_;
    delete web_;
    delete dir_;
    server_ = nullptr;
    web_ = nullptr;
    dir_ = nullptr;
  }

  static std::string submit_run() {
    const RawResponse r = send_raw(
        server_->port(),
        {"POST", "/v1/runs", {"Authorization: Bearer " + kKey},
         R"({"preset": "kouw2024", "scenario": {"steps": 2}, "agents": ["EFE1"],
             "repetitions": 1})"});
    EXPECT_EQ(r.status, 202) << r.head << r.body;
    try {
      return json::parse(r.body).at("id").get<std::string>();
    } catch (const std::exception&) {
      return "missing";
    }
  }

  static TempDir* dir_;
  static fs::path* web_;
  static ServerProcess* server_;
};

TempDir* Access::dir_ = nullptr;
fs::path* Access::web_ = nullptr;
ServerProcess* Access::server_ = nullptr;

void expect_no_key(const std::string& label, const RawResponse& r) {
  EXPECT_EQ(r.head.find(kKey), std::string::npos) << label << ": the key is in the head";
  EXPECT_EQ(r.body.find(kKey), std::string::npos) << label << ": the key is in the body";
  EXPECT_EQ(r.body.find(kKey.substr(0, 24)), std::string::npos) << label;
}

// Every route with every attempt: 401 with WWW-Authenticate and the
// "unauthorized" error (or 400 where the attempt allows it).
void expect_refused(int port, const std::vector<Route>& routes,
                    const std::vector<Attempt>& attempts, int& refused, int& as_400) {
  for (const Route& route : routes) {
    for (const Attempt& a : attempts) {
      std::string target = route.target;
      if (!a.query.empty()) target += (target.find('?') == std::string::npos ? "?" : "&") + a.query;
      const RawResponse r = send_raw(port, {route.method, target, a.headers, route.body});
      const std::string label = route.method + " " + route.target + " [" + a.name + "]";
      expect_no_key(label, r);
      if (a.may_be_400 && r.status == 400) {
        ++as_400;
        continue;
      }
      if (r.status == 401) ++refused;
      EXPECT_EQ(r.status, 401) << label << "\n" << r.head << "\n" << r.body.substr(0, 300);
      EXPECT_NE(header_value(r.head, "WWW-Authenticate").find("Bearer"), std::string::npos)
          << label << "\n" << r.head;
      if (route.method != "HEAD") {
        EXPECT_EQ(error_code(r), "unauthorized") << label << ": " << r.body.substr(0, 200);
      }
    }
  }
}

TEST_F(Access, EveryV1RouteNeedsTheExactKey) {
  const std::string run_id = submit_run();
  const std::string deletable = submit_run();
  int refused = 0, as_400 = 0;
  expect_refused(server_->port(), v1_routes(run_id, deletable), wrong_credentials(), refused,
                 as_400);
  std::printf("[access] %zu /v1 requests x %zu credentials: %d answered 401, %d refused as 400\n",
              v1_routes(run_id, deletable).size(), wrong_credentials().size(), refused, as_400);
  RecordProperty("unauthorized_401", refused);

  // The right key: each route answers as it would without a key configured.
  for (const Route& route : v1_routes(run_id, deletable)) {
    const RawResponse r = send_raw(
        server_->port(),
        {route.method, route.target, {"Authorization: Bearer " + kKey}, route.body});
    const std::string label = route.method + " " + route.target + " [right key]";
    EXPECT_EQ(r.status, route.status_with_key) << label << "\n" << r.head << "\n"
                                               << r.body.substr(0, 300);
    EXPECT_EQ(header_value(r.head, "WWW-Authenticate"), "") << label;
    expect_no_key(label, r);
  }
  // Trailing optional whitespace is not part of a header's value (RFC 9110).
  const RawResponse ows = send_raw(server_->port(),
                                   {"GET", "/v1/version", {"Authorization: Bearer " + kKey + "  "}});
  std::printf("[access] 'Bearer <key>' + trailing spaces: %d\n", ows.status);
  // A percent-encoded space in the credential: cpp-httplib 0.11 decodes
  // header values, so this is the key itself once decoded (reported only:
  // it does not help anyone who lacks the key).
  const RawResponse encoded =
      send_raw(server_->port(), {"GET", "/v1/version", {"Authorization: Bearer%20" + kKey}});
  std::printf("[access] 'Bearer%%20<key>' (percent-encoded space): %d\n", encoded.status);
  expect_no_key("encoded", encoded);
}

TEST_F(Access, TwoAuthorizationHeadersAreRefusedWhateverTheirOrder) {
  // Authorization is not a list header (RFC 9110 5.3): a request with two is
  // ambiguous, and a proxy in front may have checked the other one.
  const std::string b = "Authorization: Bearer ";
  const std::vector<Attempt> duplicates = {
      {"two headers: right, wrong", {b + kKey, b + "wrong"}, "", true},
      {"two headers: right, empty", {b + kKey, "Authorization:"}, "", true},
      {"two headers: right, right", {b + kKey, b + kKey}, "", true},
  };
  const std::string run_id = submit_run();
  const std::string deletable = submit_run();
  int refused = 0, as_400 = 0;
  expect_refused(server_->port(), v1_routes(run_id, deletable), duplicates, refused, as_400);
  std::printf("[access] two Authorization headers: %d answered 401, %d refused as 400\n", refused,
              as_400);
}

TEST_F(Access, OpenRoutesStayOpen) {
  // README: /healthz, /metrics and the dashboard's files need no key, and a
  // wrong one does not close them either.
  for (const std::vector<std::string>& headers :
       {std::vector<std::string>{}, std::vector<std::string>{"Authorization: Bearer wrong"}}) {
    for (const char* target : {"/healthz", "/metrics", "/", "/index.html", "/app.js",
                               "/sub/page.html", "/inside-link.html"}) {
      const RawResponse r = send_raw(server_->port(), {"GET", target, headers});
      EXPECT_EQ(r.status, 200) << target << "\n" << r.head;
      expect_no_key(target, r);
    }
  }
  // Outside /v1 the 404 and 405 answers need no key.
  EXPECT_EQ(send_raw(server_->port(), {"GET", "/no-such-file.js"}).status, 404);
  EXPECT_EQ(send_raw(server_->port(), {"POST", "/healthz", {}, "{}"}).status, 405);
  // A path that only looks like /v1 is a static path.
  EXPECT_EQ(send_raw(server_->port(), {"GET", "/v1x/version"}).status, 404);
  EXPECT_EQ(send_raw(server_->port(), {"GET", "//v1/version"}).status, 404);
  EXPECT_EQ(send_raw(server_->port(), {"GET", "/V1/version"}).status, 404);
}

TEST_F(Access, KeyComparisonLatencyDoesNotDependOnTheMatchedPrefix) {
  // Two wrong keys of the key's length: one differs at the first byte, one
  // only at the last. Interleaved in a random order on keep-alive
  // connections; the medians are compared.
  std::string first_wrong = kKey, last_wrong = kKey;
  first_wrong.front() = first_wrong.front() == 'e' ? 'f' : 'e';
  last_wrong.back() = last_wrong.back() == '0' ? '1' : '0';
  httplib::Client c("127.0.0.1", server_->port());
  c.set_keep_alive(true);
  c.set_connection_timeout(std::chrono::seconds(5));
  const httplib::Headers h_first = {{"Authorization", "Bearer " + first_wrong}};
  const httplib::Headers h_last = {{"Authorization", "Bearer " + last_wrong}};
  constexpr int kPairs = 2000;
  std::vector<double> t_first, t_last;
  t_first.reserve(kPairs);
  t_last.reserve(kPairs);
  std::mt19937 rng(17);
  const auto once = [&](const httplib::Headers& h, std::vector<double>& out) {
    const auto t0 = Clock::now();
    auto r = c.Get("/v1/version", h);
    const double us = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 401);
    out.push_back(us);
  };
  for (int i = 0; i < 100; ++i) once(h_first, t_first);  // warm-up, discarded
  t_first.clear();
  for (int i = 0; i < kPairs; ++i) {
    if (rng() & 1U) {
      once(h_first, t_first);
      once(h_last, t_last);
    } else {
      once(h_last, t_last);
      once(h_first, t_first);
    }
  }
  const auto quantile = [](std::vector<double> v, double q) {
    std::sort(v.begin(), v.end());
    return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
  };
  const double m_first = quantile(t_first, 0.5), m_last = quantile(t_last, 0.5);
  std::printf("[timing] 401 latency over %d interleaved pairs (microseconds):\n", kPairs);
  std::printf("[timing]   mismatch at byte 0:        p10 %.1f  median %.1f  p90 %.1f\n",
              quantile(t_first, 0.1), m_first, quantile(t_first, 0.9));
  std::printf("[timing]   mismatch at the last byte: p10 %.1f  median %.1f  p90 %.1f\n",
              quantile(t_last, 0.1), m_last, quantile(t_last, 0.9));
  std::printf("[timing]   median difference (last - first): %.2f us (%.1f%%)\n", m_last - m_first,
              100.0 * (m_last - m_first) / m_first);
  RecordProperty("median_us_mismatch_first", std::to_string(m_first));
  RecordProperty("median_us_mismatch_last", std::to_string(m_last));
  // A generous bound: network and scheduling noise on a shared machine are
  // far larger than any comparison; the real guarantee is the review of
  // authorized() (no early exit). This fails only on a gross difference.
  EXPECT_LT(std::fabs(m_last - m_first), std::max(100.0, 0.25 * std::min(m_first, m_last)));
}

// ---------------------------------------------------------------------------
// Static files.

// Requests every escape path; returns how many were refused. With `exact`,
// a refusal must be 404 or 400 (414 past the URI limit); without, any 4xx
// that leaks nothing counts.
int static_escapes(int port, const std::string& base, bool exact,
                   std::map<int, int>& by_status) {
  const std::vector<std::string> markers = {
      "outside-file-secret-marker", "outside-dir-secret-marker", "prefix-sibling-secret-marker",
      "prefix-sibling-index-marker", "dot-file-secret-marker",   "hidden-file-secret-marker",
      "root:x:0:0",                  "root:"};
  std::vector<std::string> targets = {
      "/../etc/passwd",
      "/../../../../../../etc/passwd",
      "/%2e%2e/%2e%2e/etc/passwd",
      "/%2E%2E/%2E%2E/%2E%2E/%2E%2E/etc/passwd",
      "/%2e%2e%2fetc/passwd",
      "/%2e%2e%2f%2e%2e%2f%2e%2e%2f%2e%2e%2fetc%2fpasswd",
      "/..%2f..%2fetc%2fpasswd",
      "/.%2e/secret.txt",
      "/%2e./secret.txt",
      "/../secret.txt",
      "/%2e%2e/secret.txt",
      "/sub/../../secret.txt",
      "/sub/%2e%2e/%2e%2e/secret.txt",
      "/sub%2f..%2f..%2fsecret.txt",
      "/index.html%00.png",
      "/index.html%00",
      "/sub%00/../../secret.txt",
      "/%00/../secret.txt",
      "/..\\..\\etc\\passwd",
      "/..\\secret.txt",
      "/..%5c..%5cetc%5cpasswd",
      "/..%5Csecret.txt",
      "/sub%5c..%5c..%5csecret.txt",
      "/sub\\..\\..\\secret.txt",
      "//etc/passwd",
      "///etc/passwd",
      "//secret.txt",
      "/etc/passwd",
      "/" + base + "/secret.txt",
      "/" + base.substr(1) + "/secret.txt",
      "/link-file",
      "/link-file-relative",
      "/link-dir/inner.txt",
      "/link-dir/",
      "/link-dir",
      "/link-sibling/secret.txt",
      "/link-sibling/",
      "/link-etc/passwd",
      "/zero",
      "/loop",
      "/fifo",
      "/../web-secret/secret.txt",
      "/%2e%2e/web-secret/secret.txt",
      "/..%2fweb-secret%2fsecret.txt",
      "/../web-secret/",
      "/.",
      "/./index.html",
      "/sub/.",
      "/sub/./page.html",
      "/sub/..",
      "/sub/../index.html",
      "/./",
      "/.env",
      "/%2eenv",
      "/sub/.hidden",
      "/index.html/",
      "/sub",
      "/%252e%252e/secret.txt",
      "/%c0%ae%c0%ae/secret.txt",
      "/%c0%af..%c0%afsecret.txt",
      "/;/../secret.txt",
      "/sub/..;/../secret.txt",
      "/index.html%0d%0aX-Injected:%201",
      "/%0a/../secret.txt",
      "/" + std::string(2000, 'a'),
      "/" + [] {
        std::string s;
        for (int i = 0; i < 600; ++i) s += "a/";
        return s;
      }() + "index.html",
      "/" + [] {
        std::string s;
        for (int i = 0; i < 300; ++i) s += "../";
        return s;
      }() + "etc/passwd",
  };
  int refused = 0;
  const auto check = [&](const std::string& method, const std::string& target, bool too_long) {
    const RawResponse r = send_raw(port, {method, target, {}});
    const std::string label = method + " " + target.substr(0, 80);
    ++by_status[r.status];
    const bool ok = exact ? (r.status == 404 || r.status == 400 || (too_long && r.status == 414))
                          : (r.status >= 400 && r.status < 500);
    EXPECT_TRUE(ok) << label << ": " << r.status << "\n" << r.head << "\n" << r.body.substr(0, 200);
    for (const std::string& m : markers) {
      EXPECT_EQ(r.body.find(m), std::string::npos) << label << " leaked '" << m << "'";
    }
    EXPECT_EQ(r.head.find("X-Injected"), std::string::npos) << label;
    if (ok) ++refused;
  };
  for (const std::string& t : targets) {
    check("GET", t, t.size() > 1000);
    check("HEAD", t, t.size() > 1000);
  }
  // Past cpp-httplib's URI limit (8192).
  check("GET", "/" + std::string(9000, 'a'), true);
  // Request targets that are not origin-form.
  for (const std::string t : {"../secret.txt", "secret.txt", "http://127.0.0.1/../secret.txt",
                              "http://127.0.0.1/%2e%2e/secret.txt", "*"}) {
    check("GET", t, false);
  }
  return refused;
}

TEST_F(Access, StaticFilesNeverLeaveTheWebRoot) {
  std::map<int, int> by_status;
  const int refused =
      static_escapes(server_->port(), (dir_->path() / "x").string(), false, by_status);
  std::printf("[static] %d escape attempts refused, none leaked; statuses:", refused);
  for (const auto& [s, n] : by_status) std::printf(" %d=%d", s, n);
  std::printf("\n");
  RecordProperty("static_escapes_refused", refused);

  // The files that are there are served, so the refusals above are not a
  // server that serves nothing.
  const RawResponse index = send_raw(server_->port(), {"GET", "/", {}});
  EXPECT_EQ(index.status, 200);
  EXPECT_NE(index.body.find("efeplan dashboard"), std::string::npos);
  const RawResponse page = send_raw(server_->port(), {"GET", "/sub/page.html", {}});
  EXPECT_EQ(page.status, 200);
  EXPECT_NE(page.body.find("efeplan sub page"), std::string::npos);
  EXPECT_EQ(send_raw(server_->port(), {"GET", "/healthz", {}}).status, 200);
}

TEST_F(Access, StaticRefusalsAre404Or400) {
  // A GET that no file answers is a 404 (or 400 when the request itself is
  // malformed), never a 405 that names GET among the allowed methods.
  std::map<int, int> by_status;
  (void)static_escapes(server_->port(), (dir_->path() / "x").string(), true, by_status);
}

}  // namespace
}  // namespace efeplan::test
