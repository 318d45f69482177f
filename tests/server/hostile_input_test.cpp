// Hostile bodies and numerical extremes against the real server (Hardening
// items 2 and 6). Every POST route gets JSON bombs (deep nesting, numbers
// beyond a double, a million-element vector, duplicate keys, invalid UTF-8)
// and must answer 400/413/422 with a JSON error quickly and stay up; then a
// table of numerically extreme but well-formed requests, and a seeded random
// sweep of them, must each give 200 (202 for a run) or a 422 with a clear
// message and a JSON pointer, and no response may carry NaN or infinity.
//
// Every figure is printed (std::printf) so it can be quoted.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <csignal>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <map>
#include <optional>
#include <random>
#include <regex>
#include <string>
#include <vector>

#include "../common/json_checks.hpp"
#include "harness.hpp"

namespace efeplan::test {
namespace {

using Clock = std::chrono::steady_clock;

const char* const kPostRoutes[] = {"/v1/filter", "/v1/efe", "/v1/plan", "/v1/landscape",
                                   "/v1/runs"};

// A small, quick run request (the paper's preset, two steps, one repetition).
json run_request() {
  return json::parse(R"({"name": "hostile", "preset": "kouw2024",
    "scenario": {"steps": 2, "horizon": 3,
                 "control_bounds": {"lower": [-1, -1], "upper": [1, 1]}},
    "agents": ["EFE1"], "repetitions": 1, "seed": 7})");
}

json base_request(const std::string& route) {
  if (route == "/v1/filter") return filter_request();
  if (route == "/v1/efe") return efe_request();
  if (route == "/v1/plan") return plan_request();
  if (route == "/v1/landscape") return landscape_request();
  return run_request();
}

// The body text of `request` with the value at `pointer` replaced by the
// raw text `raw` (which need not be valid JSON).
std::string with_raw(json request, const std::string& pointer, const std::string& raw) {
  const std::string marker = "@@efeplan-raw-value@@";
  request[json::json_pointer(pointer)] = marker;
  std::string text = request.dump();
  const std::string quoted = "\"" + marker + "\"";
  const auto at = text.find(quoted);
  text.replace(at, quoted.size(), raw);
  return text;
}

// A numeric field of each route, and a vector field that takes two numbers.
std::string numeric_field(const std::string& route) {
  if (route == "/v1/efe") return "/controls/0/0";
  if (route == "/v1/plan") return "/belief/mean/1";
  if (route == "/v1/landscape") return "/x/min";
  if (route == "/v1/runs") return "/scenario/control_bounds/upper/0";
  return "/model/dynamics/dt";
}
std::string pair_field(const std::string& route) {
  if (route == "/v1/runs") return "/scenario/control_bounds/lower";
  return "/model/sensor/station";
}

struct Timed {
  int status = 0;
  double ms = 0;
  std::string body;
  std::string error;  // transport failure
};

// One POST on a fresh connection, timed by the client (connect to last byte).
Timed timed_post(int port, const std::string& path, const std::string& body) {
  httplib::Client c("127.0.0.1", port);
  c.set_connection_timeout(std::chrono::seconds(5));
  c.set_read_timeout(std::chrono::seconds(30));
  c.set_write_timeout(std::chrono::seconds(30));
  const auto t0 = Clock::now();
  auto r = c.Post(path.c_str(), body, "application/json");
  Timed out;
  out.ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  if (!r) {
    out.error = httplib::to_string(r.error());
    return out;
  }
  out.status = r->status;
  out.body = r->body;
  return out;
}

// The raw text carries no NaN or infinity: outside strings only JSON's
// structural characters, numbers and the literals true/false/null may
// appear, and no string says "nan", "inf" or "Infinity" as a word (a number
// printed into a message).
std::string non_finite_text(const std::string& text) {
  static const std::regex word(R"((^|[^A-Za-z])-?(nan|inf|infinity)([^A-Za-z]|$))",
                               std::regex::icase);
  bool in_string = false, escaped = false;
  std::string outside, inside;
  for (const char c : text) {
    if (in_string) {
      if (escaped) {
        escaped = false;
      } else if (c == '\\') {
        escaped = true;
      } else if (c == '"') {
        in_string = false;
        inside += '\n';
        continue;
      }
      inside += c;
      continue;
    }
    if (c == '"') {
      in_string = true;
      continue;
    }
    outside += c;
  }
  // What is left of true, false and null once their letters are removed.
  std::string rest = outside;
  for (const char* lit : {"true", "false", "null"}) {
    for (auto p = rest.find(lit); p != std::string::npos; p = rest.find(lit)) {
      rest.replace(p, std::strlen(lit), " ");
    }
  }
  for (const char c : rest) {
    if (std::isalpha(static_cast<unsigned char>(c)) && c != 'e' && c != 'E') {
      return "a bare word outside strings: '" + rest.substr(0, 80) + "'";
    }
  }
  if (std::regex_search(inside, word)) return "a string names nan/inf";
  for (const char* s : {"NaN", "Infinity"}) {
    if (text.find(s) != std::string::npos) return std::string("the text contains ") + s;
  }
  return "";
}

// Checks an error body: JSON {"error": {"code", "message", "path"?}} with a
// non-empty message; with `pointer` set, the path must equal it.
void expect_error_body(const std::string& label, const std::string& body,
                       const std::optional<std::string>& pointer = std::nullopt) {
  json j;
  try {
    j = json::parse(body);
  } catch (const std::exception& e) {
    ADD_FAILURE() << label << ": error body is not JSON: " << body.substr(0, 200);
    return;
  }
  ASSERT_TRUE(j.is_object() && j.contains("error") && j["error"].is_object())
      << label << ": " << body.substr(0, 200);
  const json& e = j["error"];
  EXPECT_TRUE(e.contains("code") && e["code"].is_string() && !e["code"].get<std::string>().empty())
      << label << ": " << body.substr(0, 200);
  EXPECT_TRUE(e.contains("message") && e["message"].is_string() &&
              e["message"].get<std::string>().size() >= 10)
      << label << ": " << body.substr(0, 200);
  if (pointer) {
    EXPECT_EQ(e.value("path", std::string("<none>")), *pointer)
        << label << ": " << body.substr(0, 300);
  }
}

bool server_alive(const ServerProcess& s) {
  auto c = s.client();
  c.set_read_timeout(std::chrono::seconds(10));
  auto r = c.Get("/healthz");
  return r && r->status == 200;
}

// One hostile body for every route.
struct Bomb {
  std::string name;
  std::function<std::string(const std::string& route)> body;
  std::vector<int> statuses;                                       // accepted
  std::function<std::optional<std::string>(const std::string&)> pointer;  // expected path
  std::string code;                                                // expected code, if any
};

std::string repeat(const std::string& s, std::size_t n) {
  std::string out;
  out.reserve(s.size() * n);
  for (std::size_t i = 0; i < n; ++i) out += s;
  return out;
}

std::string million_element_array() {
  std::string a = "[";
  a.reserve(2'000'002);
  for (int i = 0; i < 1'000'000; ++i) {
    if (i > 0) a += ',';
    a += '0';
  }
  a += ']';
  return a;
}

std::vector<Bomb> bombs() {
  const auto none = [](const std::string&) { return std::optional<std::string>(); };
  std::vector<Bomb> b;
  b.push_back({"nested-arrays-1e5",
               [](const std::string&) { return repeat("[", 100000) + repeat("]", 100000); },
               {400},
               none,
               "nesting_too_deep"});
  b.push_back({"nested-objects-1e5",
               [](const std::string&) {
                 return repeat("{\"a\":", 100000) + "1" + repeat("}", 100000);
               },
               {400},
               none,
               "nesting_too_deep"});
  b.push_back({"nested-in-field-1e5",
               [](const std::string& route) {
                 return with_raw(base_request(route), numeric_field(route),
                                 repeat("[", 100000) + repeat("]", 100000));
               },
               {400},
               none,
               "nesting_too_deep"});
  b.push_back({"unclosed-arrays-1e5",
               [](const std::string&) { return "{\"a\":" + repeat("[", 100000); },
               {400},
               none,
               ""});
  b.push_back({"1e400-numeric-field",
               [](const std::string& route) {
                 return with_raw(base_request(route), numeric_field(route), "1e400");
               },
               {422},
               [](const std::string& route) { return std::optional(numeric_field(route)); },
               "number_out_of_range"});
  b.push_back({"-1e400-numeric-field",
               [](const std::string& route) {
                 return with_raw(base_request(route), numeric_field(route), "-1e400");
               },
               {422},
               [](const std::string& route) { return std::optional(numeric_field(route)); },
               "number_out_of_range"});
  b.push_back({"1e400-unknown-field",
               [](const std::string& route) {
                 return with_raw(base_request(route), "/comment", "1e400");
               },
               {422},
               [](const std::string&) { return std::optional<std::string>("/comment"); },
               "number_out_of_range"});
  b.push_back({"1e400-in-an-array",
               [](const std::string& route) {
                 return with_raw(base_request(route), "/extra", "[1, 2, 1e400]");
               },
               {422},
               [](const std::string&) { return std::optional<std::string>("/extra/2"); },
               "number_out_of_range"});
  // One string of 2 MB: refused by the scan before the lexer reads it.
  b.push_back({"2MB-string",
               [](const std::string& route) {
                 return with_raw(base_request(route), "/extra",
                                 "\"" + std::string(2'000'000, 'a') + "\"");
               },
               {422},
               none,
               "limit_exceeded"});
  b.push_back({"1e6-element-pair",
               [](const std::string& route) {
                 return with_raw(base_request(route), pair_field(route), million_element_array());
               },
               {422},
               [](const std::string& route) { return std::optional(pair_field(route)); },
               ""});
  b.push_back({"1000-arrays-of-1000",
               [](const std::string& route) {
                 std::string rows = "[";
                 for (int i = 0; i < 1000; ++i) {
                   if (i > 0) rows += ',';
                   rows += "[0" + repeat(",0", 999) + "]";
                 }
                 rows += "]";
                 return with_raw(base_request(route), "/extra", rows);
               },
               {422},
               none,
               ""});
  b.push_back({"object-of-2e5-keys",
               [](const std::string& route) {
                 std::string obj = "{";
                 for (int i = 0; i < 200000; ++i) {
                   if (i > 0) obj += ',';
                   obj += "\"k" + std::to_string(i) + "\":0";
                 }
                 obj += "}";
                 return with_raw(base_request(route), "/extra", obj);
               },
               {422},
               none,
               ""});
  b.push_back({"duplicate-top-key",
               [](const std::string& route) {
                 std::string text = base_request(route).dump();
                 // {"a":..., rest} -> {"a":..., rest, "a": 1}
                 const json j = base_request(route);
                 const std::string first = j.begin().key();
                 text.insert(text.size() - 1, ",\"" + first + "\":1");
                 return text;
               },
               {422},
               [](const std::string& route) {
                 return std::optional("/" + base_request(route).begin().key());
               },
               "duplicate_field"});
  b.push_back({"duplicate-nested-key",
               [](const std::string& route) {
                 return with_raw(base_request(route), "/extra", R"({"k": 1, "k": 2})");
               },
               {422},
               [](const std::string&) { return std::optional<std::string>("/extra/k"); },
               "duplicate_field"});
  // Invalid UTF-8, in a string value where the route reads one, and raw.
  const auto in_string = [](const std::string& bytes) {
    return [bytes](const std::string& route) {
      return with_raw(base_request(route), "/name_field", "\"a" + bytes + "b\"");
    };
  };
  b.push_back({"utf8-raw-0xff", in_string("\xff"), {400}, none, "invalid_json"});
  b.push_back({"utf8-overlong-slash", in_string("\xc0\xaf"), {400}, none, "invalid_json"});
  b.push_back({"utf8-overlong-nul", in_string("\xc0\x80"), {400}, none, "invalid_json"});
  b.push_back({"utf8-overlong-3byte", in_string("\xe0\x80\xaf"), {400}, none, "invalid_json"});
  b.push_back({"utf8-raw-surrogate", in_string("\xed\xa0\x80"), {400}, none, "invalid_json"});
  b.push_back({"utf8-truncated", in_string("\xe2\x82"), {400}, none, "invalid_json"});
  b.push_back({"utf8-beyond-10ffff", in_string("\xf4\x90\x80\x80"), {400}, none, "invalid_json"});
  b.push_back({"escaped-lone-high-surrogate", in_string("\\ud800"), {400}, none, "invalid_json"});
  b.push_back(
      {"escaped-lone-low-surrogate", in_string("\\udc00"), {400}, none, "invalid_json"});
  b.push_back({"escaped-high-then-letter", in_string("\\ud800\\u0041"), {400}, none,
               "invalid_json"});
  b.push_back({"utf8-0xff-in-key",
               [](const std::string& route) {
                 std::string text = base_request(route).dump();
                 text.insert(1, "\"k\xff\":1,");
                 return text;
               },
               {400},
               none,
               "invalid_json"});
  b.push_back({"utf8-0xff-outside-string",
               [](const std::string& route) {
                 std::string text = base_request(route).dump();
                 text.insert(1, "\xff");
                 return text;
               },
               {400},
               none,
               "invalid_json"});
  b.push_back({"nul-byte-in-body",
               [](const std::string& route) {
                 std::string text = base_request(route).dump();
                 text.insert(1, std::string(1, '\0'));
                 return text;
               },
               {400},
               none,
               "invalid_json"});
  return b;
}

class HostileInput : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    write_file(dir_->path() / "web" / "index.html", "<!doctype html><title>efeplan</title>");
    write_file(dir_->path() / "web" / "static-files.txt", "index.html\n");
    // Room for the million-element body (about 2 MB) under --max-body.
    server_ = new ServerProcess(
        dir_->path(), {"--db", (dir_->path() / "runs.db").string(), "--web-root",
                       (dir_->path() / "web").string(), "--max-body", "4194304", "--workers", "1",
                       "--queue-size", "64"});
    server_->start();
  }
  static void TearDownTestSuite() {
    if (server_ != nullptr) {
      EXPECT_EQ(server_->stop(SIGTERM), 0) << "the server did not exit cleanly";
    }
    delete server_;
    delete dir_;
    server_ = nullptr;
    dir_ = nullptr;
  }
  static TempDir* dir_;
  static ServerProcess* server_;
};

TempDir* HostileInput::dir_ = nullptr;
ServerProcess* HostileInput::server_ = nullptr;

TEST_F(HostileInput, BaseRequestsAreValid) {
  // The bombs are variations of these; each must be accepted as it stands.
  for (const char* route : kPostRoutes) {
    const Timed t = timed_post(server_->port(), route, base_request(route).dump());
    EXPECT_TRUE(t.status == 200 || t.status == 202) << route << ": " << t.status << " " << t.body;
  }
}

// The issue's bound is 50 ms on an optimised build; sanitizer builds run
// several times slower and set EFEPLAN_TEST_TIME_SCALE (scripts/sanitize.sh).
double time_scale() {
  const char* v = std::getenv("EFEPLAN_TEST_TIME_SCALE");
  const double s = v != nullptr ? std::atof(v) : 1.0;
  return s >= 1.0 ? s : 1.0;
}

TEST_F(HostileInput, JsonBombsAreRejectedQuicklyOnEveryRoute) {
  const double kLimitMs = 50.0 * time_scale();
  int requests = 0;
  double worst_best = 0;
  std::string worst_name;
  std::printf("[hostile] %-16s %-28s %6s %10s  %s\n", "route", "bomb", "status", "best ms",
              "all attempts (ms)");
  for (const Bomb& bomb : bombs()) {
    for (const char* route : kPostRoutes) {
      const std::string body = bomb.body(route);
      double best = 1e9;
      std::string all;
      // Best of 3; on a loaded machine up to 3 more when those were slow.
      for (int attempt = 0; attempt < 6 && (attempt < 3 || best >= kLimitMs); ++attempt) {
        const Timed t = timed_post(server_->port(), route, body);
        ++requests;
        ASSERT_TRUE(t.error.empty()) << bomb.name << " " << route << ": " << t.error;
        const std::string label = bomb.name + " " + route;
        EXPECT_NE(std::find(bomb.statuses.begin(), bomb.statuses.end(), t.status),
                  bomb.statuses.end())
            << label << ": status " << t.status << " " << t.body.substr(0, 300);
        expect_error_body(label, t.body, bomb.pointer(route));
        if (!bomb.code.empty()) {
          EXPECT_NE(t.body.find("\"" + bomb.code + "\""), std::string::npos)
              << label << ": " << t.body.substr(0, 300);
        }
        EXPECT_EQ(non_finite_text(t.body), "") << label;
        best = std::min(best, t.ms);
        char buf[32];
        std::snprintf(buf, sizeof buf, "%s%.2f", all.empty() ? "" : " ", t.ms);
        all += buf;
        if (attempt == 0) {
          std::printf("[hostile] %-16s %-28s %6d", route, bomb.name.c_str(), t.status);
        }
      }
      std::printf(" %10.2f  %s  (%zu bytes)\n", best, all.c_str(), body.size());
      EXPECT_LT(best, kLimitMs) << bomb.name << " " << route << " took " << best
                                << " ms at best (" << all << ")";
      if (best > worst_best) {
        worst_best = best;
        worst_name = bomb.name + " " + route;
      }
    }
  }
  std::printf("[hostile] %d bomb requests; slowest best attempt: %.2f ms (%s)\n", requests,
              worst_best, worst_name.c_str());
  RecordProperty("bomb_requests", requests);
  RecordProperty("bomb_slowest_best_ms", std::to_string(worst_best));
  EXPECT_TRUE(server_alive(*server_)) << "/healthz does not answer after the bombs";
}

// Sends the head of a POST that declares `declared` body bytes and the first
// `sent` of them, then reads the answer: the server should refuse on the
// declared length without waiting for the rest.
Timed declared_too_large(int port, const std::string& path, const std::string& body,
                         std::size_t sent) {
  const std::string text = "POST " + path +
                           " HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                           "Content-Length: " +
                           std::to_string(body.size()) + "\r\n\r\n" + body.substr(0, sent);
  const auto t0 = Clock::now();
  const RawResponse r = raw_request(port, text);
  Timed out;
  out.ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  out.status = r.status;
  out.body = r.body;
  if (out.status == 0) out.error = "no response";
  return out;
}

TEST_F(HostileInput, BodiesOverTheDefaultLimitGet413) {
  // A second server with the default --max-body (1 MiB): the million-element
  // body (about 2 MB) is refused on its declared length, before it is read.
  TempDir dir;
  ServerProcess small(dir.path(), {"--db", (dir.path() / "runs.db").string(), "--web-root",
                                   (dir.path() / "web").string()});
  small.start();
  // The server may close the connection while a body is still being sent;
  // that must not end this process.
  const auto previous = std::signal(SIGPIPE, SIG_IGN);
  int whole_body_413 = 0, whole_body_closed = 0;
  for (const char* route : kPostRoutes) {
    const std::string body =
        with_raw(base_request(route), pair_field(route), million_element_array());
    double best = 1e9;
    std::string all;
    for (int attempt = 0; attempt < 3; ++attempt) {
      const Timed t = declared_too_large(small.port(), route, body, 65536);
      ASSERT_TRUE(t.error.empty()) << route << ": " << t.error;
      EXPECT_EQ(t.status, 413) << route << ": " << t.body.substr(0, 200);
      expect_error_body(std::string("413 ") + route, t.body);
      EXPECT_NE(t.body.find("body_too_large"), std::string::npos) << t.body;
      best = std::min(best, t.ms);
      char buf[32];
      std::snprintf(buf, sizeof buf, " %.2f", t.ms);
      all += buf;
    }
    std::printf("[hostile] 413 %-16s best %.2f ms, attempts:%s (declared %zu bytes, sent 64 KiB)\n",
                route, best, all.c_str(), body.size());
    EXPECT_LT(best, 50.0 * time_scale()) << route;
    // The whole body sent by a client library: whether the client gets to
    // read the 413 depends on the server draining what it refuses (reported,
    // not asserted: a client that sees the connection reset has been refused
    // all the same).
    const Timed whole = timed_post(small.port(), route, body);
    if (whole.status == 413) {
      ++whole_body_413;
    } else {
      ++whole_body_closed;
      std::printf("[hostile] 413 %-16s whole body: no response (%s) after %.2f ms\n", route,
                  whole.error.c_str(), whole.ms);
    }
  }
  std::signal(SIGPIPE, previous);
  std::printf("[hostile] whole 2 MB bodies: %d read the 413, %d saw the connection closed\n",
              whole_body_413, whole_body_closed);
  EXPECT_TRUE(server_alive(small));
  EXPECT_EQ(small.stop(SIGTERM), 0);
}

// ---------------------------------------------------------------------------
// Numerical extremes.

// Whether a response is acceptable: 200 (202 for runs) with finite numbers,
// or 422 with code, message and pointer; never a 500, never NaN/Inf.
struct Verdict {
  int status = 0;
  std::string code;
  std::string path;
  std::string message;
};

Verdict check_response(const std::string& label, const std::string& route, const Timed& t) {
  Verdict v;
  v.status = t.status;
  EXPECT_TRUE(t.error.empty()) << label << ": " << t.error;
  const int ok = route == "/v1/runs" ? 202 : 200;
  EXPECT_TRUE(t.status == ok || t.status == 422)
      << label << ": status " << t.status << " " << t.body.substr(0, 400);
  EXPECT_EQ(non_finite_text(t.body), "") << label << ": " << t.body.substr(0, 400);
  json j;
  try {
    j = json::parse(t.body);
  } catch (const std::exception&) {
    ADD_FAILURE() << label << ": not JSON: " << t.body.substr(0, 200);
    return v;
  }
  std::string where;
  EXPECT_TRUE(all_numbers_finite(j, where)) << label << ": non-finite at " << where;
  if (t.status == 422) {
    expect_error_body(label, t.body);
    const json& e = j["error"];
    v.code = e.value("code", "");
    v.path = e.value("path", "");
    v.message = e.value("message", "");
    EXPECT_FALSE(v.path.empty()) << label << ": a 422 without a pointer: " << t.body;
    EXPECT_EQ(v.path.rfind('/', 0), 0U) << label << ": " << v.path;
    // The pointer names a place in the request (or a field it is missing).
  }
  return v;
}

// A run answered 202: wait for it to finish and check what it stores.
void check_run_outcome(const std::string& label, const ServerProcess& s, const std::string& body,
                       std::string& final_status) {
  const json accepted = json::parse(body);
  const std::string id = accepted.value("id", "");
  ASSERT_FALSE(id.empty()) << label;
  auto c = s.client();
  json run;
  const bool finished = eventually(
      [&] {
        auto r = c.Get(("/v1/runs/" + id).c_str());
        if (!r || r->status != 200) return false;
        EXPECT_EQ(non_finite_text(r->body), "") << label;
        run = json::parse(r->body);
        const std::string st = run.value("status", "");
        return st == "done" || st == "failed" || st == "cancelled";
      },
      std::chrono::milliseconds(120000));
  ASSERT_TRUE(finished) << label << ": the run did not finish: " << run.dump();
  final_status = run.value("status", "");
  std::string where;
  EXPECT_TRUE(all_numbers_finite(run, where)) << label << ": " << where;
  auto r = c.Get(("/v1/runs/" + id + "/trajectories").c_str());
  ASSERT_TRUE(r) << label;
  EXPECT_EQ(r->status, 200) << label << ": " << r->body.substr(0, 200);
  EXPECT_EQ(non_finite_text(r->body), "") << label;
  const json traj = json::parse(r->body);
  EXPECT_TRUE(all_numbers_finite(traj, where)) << label << ": " << where;
  // Keep the store small for the sweep that follows.
  auto d = c.Delete(("/v1/runs/" + id).c_str());
  EXPECT_TRUE(d && d->status == 204) << label;
}

struct Extreme {
  std::string name;
  std::string route;
  std::function<json()> request;
};

json diag4(double a, double b, double c, double d) {
  return json::array({json::array({a, 0, 0, 0}), json::array({0, b, 0, 0}),
                      json::array({0, 0, c, 0}), json::array({0, 0, 0, d})});
}

json scaled_identity(double s, int n) {
  json m = json::array();
  for (int i = 0; i < n; ++i) {
    json row = json::array();
    for (int k = 0; k < n; ++k) row.push_back(i == k ? s : 0.0);
    m.push_back(row);
  }
  return m;
}

template <typename F>
std::function<json()> edit(const std::string& route, F f) {
  return [route, f] {
    json j = base_request(route);
    f(j);
    return j;
  };
}

std::vector<Extreme> extremes() {
  std::vector<Extreme> x;
  const auto add = [&x](std::string name, std::string route, auto f) {
    x.push_back({std::move(name), route, edit(route, f)});
  };
  const json at_station = json::array({0, 0, 0, 0});
  const json near_station = json::array({1e-12, -1e-12, 0, 0});
  const json rank_one = json::parse("[[1,1,0,0],[1,1,0,0],[0,0,1,0],[0,0,0,1]]");
  const json non_symmetric = json::parse("[[1,0.5,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]");

  for (const std::string route : {"/v1/filter", "/v1/efe", "/v1/plan"}) {
    add("belief-at-station", route, [=](json& j) { j["belief"]["mean"] = at_station; });
    add("belief-within-1e-12", route, [=](json& j) { j["belief"]["mean"] = near_station; });
    add("belief-at-station-moving", route,
        [=](json& j) { j["belief"]["mean"] = json::array({0, 0, 1, 1}); });
    add("cov-eig-1e-300", route,
        [](json& j) { j["belief"]["cov"] = diag4(1e-300, 0.5, 0.5, 0.5); });
    add("cov-eig-1e-16", route, [](json& j) { j["belief"]["cov"] = diag4(1e-16, 0.5, 0.5, 0.5); });
    add("cov-all-1e-300", route,
        [](json& j) { j["belief"]["cov"] = diag4(1e-300, 1e-300, 1e-300, 1e-300); });
    add("cov-singular", route, [](json& j) { j["belief"]["cov"] = diag4(0, 0.5, 0.5, 0.5); });
    add("cov-rank-one-block", route, [=](json& j) { j["belief"]["cov"] = rank_one; });
    add("cov-huge-1e300", route, [](json& j) { j["belief"]["cov"] = scaled_identity(1e300, 4); });
    add("cov-1e150", route, [](json& j) { j["belief"]["cov"] = scaled_identity(1e150, 4); });
    add("cov-non-symmetric", route, [=](json& j) { j["belief"]["cov"] = non_symmetric; });
    add("cov-negative-definite", route,
        [](json& j) { j["belief"]["cov"] = scaled_identity(-1, 4); });
    add("mean-1e300", route,
        [](json& j) { j["belief"]["mean"] = json::array({1e300, 1e300, 0, 0}); });
    add("velocity-1e300", route,
        [](json& j) { j["belief"]["mean"] = json::array({1, 1, 1e300, -1e300}); });
    add("R-tiny-1e-300", route,
        [](json& j) { j["model"]["sensor"]["R"] = scaled_identity(1e-300, 2); });
    add("R-huge-1e300", route,
        [](json& j) { j["model"]["sensor"]["R"] = scaled_identity(1e300, 2); });
    add("R-singular", route, [](json& j) {
      j["model"]["sensor"]["R"] = json::parse("[[1e-3, 0], [0, 0]]");
    });
    add("sigma-zero", route,
        [](json& j) { j["model"]["dynamics"]["sigma"] = json::array({0, 0}); });
    add("sigma-1e150", route,
        [](json& j) { j["model"]["dynamics"]["sigma"] = json::array({1e150, 1e150}); });
    add("sigma-1e200", route,
        [](json& j) { j["model"]["dynamics"]["sigma"] = json::array({1e200, 1e200}); });
    add("sigma-1e-300", route,
        [](json& j) { j["model"]["dynamics"]["sigma"] = json::array({1e-300, 1e-300}); });
    add("dt-1e300", route, [](json& j) { j["model"]["dynamics"]["dt"] = 1e300; });
    add("dt-1e-300", route, [](json& j) { j["model"]["dynamics"]["dt"] = 1e-300; });
    add("dt-denormal", route, [](json& j) { j["model"]["dynamics"]["dt"] = 5e-324; });
    add("station-1e300", route, [](json& j) {
      j["model"]["sensor"]["station"] = json::array({1e300, -1e300});
    });
    add("explicit-A-1e300", route, [](json& j) {
      j["model"]["dynamics"] = json::parse(R"({"A": [[1e300,0,0,0],[0,1e300,0,0],[0,0,1,0],
        [0,0,0,1]], "B": [[0,0],[0,0],[1,0],[0,1]], "Q": [[1e-2,0,0,0],[0,1e-2,0,0],
        [0,0,1e-2,0],[0,0,0,1e-2]]})");
    });
    add("Q-non-symmetric", route, [](json& j) {
      j["model"]["dynamics"] = json::parse(R"({"A": [[1,0,0.5,0],[0,1,0,0.5],[0,0,1,0],
        [0,0,0,1]], "B": [[0,0],[0,0],[1,0],[0,1]], "Q": [[1e-2,1e-3,0,0],[0,1e-2,0,0],
        [0,0,1e-2,0],[0,0,0,1e-2]]})");
    });
    add("Q-negative", route, [](json& j) {
      j["model"]["dynamics"] = json::parse(R"({"A": [[1,0,0.5,0],[0,1,0,0.5],[0,0,1,0],
        [0,0,0,1]], "B": [[0,0],[0,0],[1,0],[0,1]], "Q": [[-1,0,0,0],[0,1e-2,0,0],
        [0,0,1e-2,0],[0,0,0,1e-2]]})");
    });
  }
  // The filter's own inputs.
  add("observation-1e300", "/v1/filter", [](json& j) {
    j["steps"][0]["observation"] = json::array({1e300, 1e300});
  });
  add("observation-range-negative", "/v1/filter", [](json& j) {
    j["steps"][0]["observation"] = json::array({-1e300, 0});
  });
  add("control-1e300", "/v1/filter",
      [](json& j) { j["steps"][0]["control"] = json::array({1e300, -1e300}); });
  add("control-into-station", "/v1/filter", [](json& j) {
    // From (0, -1) at rest, u = (0, 4) for dt 0.5 lands on the station.
    j["belief"]["mean"] = json::array({0, -1, 0, 0});
    j["steps"] = json::parse(R"([{"control": [0, 4], "observation": [1, 0]}])");
  });
  add("ut-at-station", "/v1/filter", [](json& j) {
    j["approximation"] = "UT";
    j["belief"]["mean"] = json::array({0, 0, 0, 0});
  });
  add("ut-alpha-1e-300", "/v1/filter", [](json& j) {
    j["approximation"] = "UT";
    j["ut"] = json::parse(R"({"alpha": 1e-300})");
  });
  add("ut-kappa-near-minus-dx", "/v1/filter", [](json& j) {
    j["approximation"] = "UT";
    j["ut"] = json::parse(R"({"kappa": -3.9999999999})");
  });
  add("max-steps", "/v1/filter", [](json& j) {
    json steps = json::array();
    for (int i = 0; i < 500; ++i) {
      steps.push_back(json::parse(R"({"control": [0, 0], "observation": [1, -1.5]})"));
    }
    j["steps"] = steps;
  });
  // EFE and plan goal priors.
  for (const std::string route : {"/v1/efe", "/v1/plan"}) {
    add("goal-state-at-station", route, [=](json& j) { j["goal"]["state"] = at_station; });
    add("goal-state-within-1e-12", route, [=](json& j) { j["goal"]["state"] = near_station; });
    add("goal-mean-range-zero", route, [](json& j) {
      j["goal"] = json::parse(R"({"mean": [0, 0], "cov": [[0.5, 0], [0, 0.5]]})");
    });
    add("goal-cov-1e-300", route,
        [](json& j) { j["goal"]["cov"] = scaled_identity(1e-300, 2); });
    add("goal-cov-1e300", route, [](json& j) { j["goal"]["cov"] = scaled_identity(1e300, 2); });
    add("goal-state-1e300", route,
        [](json& j) { j["goal"]["state"] = json::array({1e300, 1e300, 0, 0}); });
    add("control-precision-1e300", route,
        [](json& j) { j["objective"]["control_precision"] = 1e300; });
    add("control-precision-1e-300", route,
        [](json& j) { j["objective"]["control_precision"] = 1e-300; });
    add("objective-UT-at-station", route, [=](json& j) {
      j["objective"] = json::parse(R"({"approximation": "UT"})");
      j["belief"]["mean"] = at_station;
    });
    add("objective-MPC-huge-goal", route, [](json& j) {
      j["objective"] = json::parse(R"({"agent": "MPC", "goal_state": [1e300, 1e300, 0, 0]})");
    });
  }
  add("controls-1e300", "/v1/efe",
      [](json& j) { j["controls"] = json::parse("[[1e300, -1e300], [1e300, 1e300]]"); });
  add("controls-1e150", "/v1/efe",
      [](json& j) { j["controls"] = json::parse("[[1e150, -1e150], [0, 0]]"); });
  add("controls-into-station", "/v1/efe",
      [](json& j) { j["controls"] = json::parse("[[0, 4], [0, -4]]"); });
  add("controls-50-steps", "/v1/efe", [](json& j) {
    json c = json::array();
    for (int i = 0; i < 50; ++i) c.push_back(json::array({0.1, 0.1}));
    j["controls"] = c;
  });
  add("controls-51-steps", "/v1/efe", [](json& j) {
    json c = json::array();
    for (int i = 0; i < 51; ++i) c.push_back(json::array({0.1, 0.1}));
    j["controls"] = c;
  });
  // Planning options.
  add("bounds-1e300", "/v1/plan", [](json& j) {
    j["control_bounds"] = json::parse(R"({"lower": [-1e300, -1e300], "upper": [1e300, 1e300]})");
  });
  add("bounds-max-double", "/v1/plan", [](json& j) {
    j["control_bounds"] = json::parse(
        R"({"lower": [-1.7976931348623157e308, -1.7976931348623157e308],
            "upper": [1.7976931348623157e308, 1.7976931348623157e308]})");
  });
  add("bounds-1e300-ut", "/v1/plan", [](json& j) {
    j["objective"] = json::parse(R"({"approximation": "UT"})");
    j["control_bounds"] = json::parse(R"({"lower": [-1e300, -1e300], "upper": [1e300, 1e300]})");
  });
  add("bounds-equal", "/v1/plan", [](json& j) {
    j["control_bounds"] = json::parse(R"({"lower": [0.3, -0.2], "upper": [0.3, -0.2]})");
  });
  add("bounds-1e-300-wide", "/v1/plan", [](json& j) {
    j["control_bounds"] = json::parse(R"({"lower": [0, 0], "upper": [1e-300, 1e-300]})");
  });
  add("bounds-inverted", "/v1/plan", [](json& j) {
    j["control_bounds"] = json::parse(R"({"lower": [1, 1], "upper": [-1, -1]})");
  });
  add("horizon-at-limit-50", "/v1/plan", [](json& j) {
    j["horizon"] = 50;
    j["solver"] = json::parse(R"({"time_limit_ms": 3000})");
  });
  add("horizon-over-limit-51", "/v1/plan", [](json& j) { j["horizon"] = 51; });
  add("horizon-1e300", "/v1/plan", [](json& j) { j["horizon"] = 1e300; });
  add("initial-controls-1e300", "/v1/plan", [](json& j) {
    json c = json::array();
    for (int i = 0; i < 5; ++i) c.push_back(json::array({1e300, -1e300}));
    j["initial_controls"] = c;
  });
  add("solver-one-evaluation", "/v1/plan",
      [](json& j) { j["solver"] = json::parse(R"({"max_evaluations": 1})"); });
  add("solver-tolerances-1e300", "/v1/plan", [](json& j) {
    j["solver"] = json::parse(
        R"({"relative_tolerance": 1e300, "absolute_tolerance": 1e300, "x_tolerance": 1e300})");
  });
  for (const char* alg : {"LD_LBFGS", "LD_MMA", "LD_CCSAQ", "LD_TNEWTON", "LD_VAR2"}) {
    add(std::string("bounds-1e300-") + alg, "/v1/plan", [alg](json& j) {
      j["control_bounds"] =
          json::parse(R"({"lower": [-1e300, -1e300], "upper": [1e300, 1e300]})");
      j["solver"] = json{{"algorithm", alg}, {"time_limit_ms", 2000}};
    });
  }
  // Landscapes.
  const std::string ls = "/v1/landscape";
  add("grid-through-station", ls, [](json& j) {
    j["x"] = json::parse(R"({"min": -1, "max": 1, "n": 3})");
    j["y"] = json::parse(R"({"min": -1, "max": 1, "n": 3})");
  });
  add("grid-within-1e-12", ls, [](json& j) {
    j["x"] = json::parse(R"({"min": -1e-12, "max": 1e-12, "n": 3})");
    j["y"] = json::parse(R"({"min": -1e-12, "max": 1e-12, "n": 3})");
  });
  add("grid-single-point-station", ls, [](json& j) {
    j["x"] = json::parse(R"({"min": 0, "max": 0, "n": 1})");
    j["y"] = json::parse(R"({"min": 0, "max": 0, "n": 1})");
  });
  add("grid-1e300", ls, [](json& j) {
    j["x"] = json::parse(R"({"min": -1e300, "max": 1e300, "n": 5})");
    j["y"] = json::parse(R"({"min": -1e300, "max": 1e300, "n": 5})");
  });
  add("grid-max-double", ls, [](json& j) {
    j["x"] = json::parse(R"({"min": -1.7976931348623157e308, "max": 1.7976931348623157e308,
                            "n": 4})");
  });
  add("grid-at-limit-250", ls, [](json& j) {
    j["x"] = json::parse(R"({"min": -2, "max": 2, "n": 250})");
    j["y"] = json::parse(R"({"min": -2, "max": 2, "n": 250})");
    j["objectives"] = json::parse(R"(["EFE2"])");
  });
  add("grid-over-limit-251", ls,
      [](json& j) { j["x"] = json::parse(R"({"min": -2, "max": 2, "n": 251})"); });
  add("ls-cov-eig-1e-300", ls, [](json& j) { j["cov"] = diag4(1e-300, 1, 1, 1); });
  add("ls-cov-1e300", ls, [](json& j) { j["cov"] = scaled_identity(1e300, 4); });
  add("ls-cov-singular", ls, [](json& j) { j["cov"] = diag4(1, 1, 0, 1); });
  add("ls-cov-negative", ls, [](json& j) { j["cov"] = scaled_identity(-1, 4); });
  add("ls-goal-at-station", ls, [=](json& j) { j["goal"]["state"] = at_station; });
  add("ls-goal-cov-1e-300", ls, [](json& j) { j["goal"]["cov"] = scaled_identity(1e-300, 2); });
  add("ls-base-state-1e300", ls,
      [](json& j) { j["base_state"] = json::array({0, 0, 1e300, 1e300}); });
  add("ls-R-1e300", ls, [](json& j) { j["model"]["sensor"]["R"] = scaled_identity(1e300, 2); });
  add("ls-components-through-station", ls, [](json& j) {
    j["x"] = json::parse(R"({"min": -1, "max": 1, "n": 5})");
    j["y"] = json::parse(R"({"min": -1, "max": 1, "n": 5})");
    j["components"] = true;
  });
  // Runs: validated at once, executed by the worker; what they store is
  // checked too.
  const std::string rn = "/v1/runs";
  add("run-start-at-station", rn, [](json& j) {
    j["scenario"]["initial_state"] = json::array({0, 0, 0, 0});
    j["scenario"]["initial_belief"] = json::parse(
        R"({"mean": [0, 0, 0, 0], "cov": [[0.5,0,0,0],[0,0.5,0,0],[0,0,0.5,0],[0,0,0,0.5]]})");
  });
  add("run-start-within-1e-12", rn, [](json& j) {
    j["scenario"]["initial_state"] = json::array({1e-12, 0, 0, 0});
    j["scenario"]["initial_belief"] = json::parse(
        R"({"mean": [1e-12, 0, 0, 0], "cov": [[0.5,0,0,0],[0,0.5,0,0],[0,0,0.5,0],[0,0,0,0.5]]})");
  });
  add("run-belief-cov-1e-300", rn, [](json& j) {
    j["scenario"]["initial_belief"] = json::parse(
        R"({"mean": [0, -1, 0, 0], "cov": [[1e-300,0,0,0],[0,0.5,0,0],[0,0,0.5,0],[0,0,0,0.5]]})");
  });
  add("run-belief-cov-1e300", rn, [](json& j) {
    j["scenario"]["initial_belief"] = json::parse(
        R"({"mean": [0, -1, 0, 0], "cov": [[1e300,0,0,0],[0,1e300,0,0],[0,0,1e300,0],[0,0,0,1e300]]})");
  });
  add("run-bounds-1e300", rn, [](json& j) {
    j["scenario"]["control_bounds"] =
        json::parse(R"({"lower": [-1e300, -1e300], "upper": [1e300, 1e300]})");
  });
  add("run-goal-at-station", rn, [](json& j) {
    j["scenario"]["goal"] = json::parse(R"({"state": [0, 0, 0, 0], "cov": [[0.5,0],[0,0.5]]})");
  });
  add("run-horizon-at-limit", rn, [](json& j) {
    j["scenario"]["horizon"] = 50;
    j["scenario"]["steps"] = 1;
    j["scenario"]["solver"] = json::parse(R"({"time_limit_ms": 3000})");
  });
  add("run-horizon-over-limit", rn, [](json& j) { j["scenario"]["horizon"] = 51; });
  add("run-process-noise-1e150", rn, [](json& j) {
    j["scenario"]["model"] = json::parse(R"({"dynamics": {"preset": "double_integrator_2d",
      "dt": 0.5, "sigma": [1e150, 1e150]}})");
  });
  add("run-true-model-noise-1e150", rn, [](json& j) {
    j["scenario"]["true_model"] = json::parse(R"({"dynamics": {"preset": "double_integrator_2d",
      "dt": 0.5, "sigma": [1e150, 1e150]}, "sensor": {"type": "range_bearing",
      "station": [0, 0], "R": [[1e-3, 0], [0, 1e-3]]}})");
  });
  add("run-R-1e-300", rn, [](json& j) {
    j["scenario"]["model"] = json::parse(R"({"sensor": {"type": "range_bearing",
      "station": [0, 0], "R": [[1e-300, 0], [0, 1e-300]]}})");
  });
  add("run-lost-threshold-1e-300", rn, [](json& j) { j["lost_threshold"] = 1e-300; });
  return x;
}

TEST_F(HostileInput, NumericalExtremesGiveAnAnswerOrAClear422) {
  int n200 = 0, n422 = 0, other = 0, runs_done = 0, runs_failed = 0;
  std::printf("[extremes] %-14s %-32s %6s %9s  %s\n", "route", "case", "status", "ms",
              "code path (or run outcome)");
  for (const Extreme& e : extremes()) {
    const std::string label = e.route + " " + e.name;
    const Timed t = timed_post(server_->port(), e.route, e.request().dump());
    const Verdict v = check_response(label, e.route, t);
    std::string detail = v.code + " " + v.path;
    if (v.status == 202) {
      std::string outcome;
      check_run_outcome(label, *server_, t.body, outcome);
      detail = "run " + outcome;
      (outcome == "done" ? runs_done : runs_failed)++;
    }
    if (v.status == 200 || v.status == 202) {
      ++n200;
    } else if (v.status == 422) {
      ++n422;
    } else {
      ++other;
    }
    std::printf("[extremes] %-14s %-32s %6d %9.2f  %s\n", e.route.c_str(), e.name.c_str(),
                v.status, t.ms, detail.c_str());
    if (v.status == 422) std::printf("[extremes]     message: %s\n", v.message.c_str());
  }
  std::printf("[extremes] %d answered (200/202), %d rejected (422), %d other; runs %d done, %d "
              "failed\n",
              n200, n422, other, runs_done, runs_failed);
  RecordProperty("extremes_answered", n200);
  RecordProperty("extremes_rejected", n422);
  EXPECT_EQ(other, 0);
  EXPECT_TRUE(server_alive(*server_));
}

// Pointers of every number in a document (the leaves a sweep may replace).
void number_leaves(const json& j, const std::string& path, std::vector<std::string>& out) {
  if (j.is_number()) {
    out.push_back(path);
  } else if (j.is_array()) {
    for (std::size_t i = 0; i < j.size(); ++i) number_leaves(j[i], path + "/" + std::to_string(i), out);
  } else if (j.is_object()) {
    for (auto it = j.begin(); it != j.end(); ++it) number_leaves(it.value(), path + "/" + it.key(), out);
  }
}

TEST_F(HostileInput, RandomExtremeSweep) {
  // Seeded; EFEPLAN_SWEEP_SEED replays another sweep.
  uint64_t seed = 20240611;
  if (const char* s = std::getenv("EFEPLAN_SWEEP_SEED")) seed = std::strtoull(s, nullptr, 10);
  int count = 400;
  if (const char* s = std::getenv("EFEPLAN_SWEEP_COUNT")) count = std::atoi(s);
  std::printf("[sweep] seed %llu, %d requests\n", static_cast<unsigned long long>(seed), count);
  RecordProperty("sweep_seed", std::to_string(seed));
  std::mt19937_64 rng(seed);
  const std::vector<double> palette = {0.0,      -0.0,    1e-300, -1e-300, 5e-324, 1e-16,
                                       -1e-16,   1e-12,   -1e-12, 1.0,     -1.0,   1e16,
                                       1e150,    -1e150,  1e300,  -1e300,  1.7976931348623157e308,
                                       -1.7976931348623157e308, 2.2250738585072014e-308};
  // Quicker bases than the table's: short horizons and small grids.
  const auto sweep_base = [](const std::string& route) {
    json j = base_request(route);
    if (route == "/v1/plan") {
      j["horizon"] = 3;
      j["solver"] = json::parse(R"({"time_limit_ms": 500})");
    }
    if (route == "/v1/landscape") {
      j["x"]["n"] = 7;
      j["y"]["n"] = 7;
    }
    if (route == "/v1/runs") {
      j["scenario"]["solver"] = json::parse(R"({"time_limit_ms": 200})");
      j["scenario"]["initial_state"] = json::array({0.1, -1, 0, 0});
      j["scenario"]["initial_belief"] = paper_belief();
      j["scenario"]["goal"] = paper_goal();
      j["scenario"]["model"] = paper_model();
    }
    return j;
  };
  std::map<std::string, std::map<int, int>> tally;
  std::map<std::string, int> codes;
  double slowest = 0;
  std::string slowest_label;
  for (int i = 0; i < count; ++i) {
    // One run in twenty (each runs to completion before the next request).
    const std::size_t r = (i % 20 == 19) ? 4 : std::uniform_int_distribution<std::size_t>(0, 3)(rng);
    const std::string route = kPostRoutes[r];
    json req = sweep_base(route);
    std::vector<std::string> leaves;
    number_leaves(req, "", leaves);
    const int edits = std::uniform_int_distribution<int>(1, 3)(rng);
    std::string what;
    for (int k = 0; k < edits; ++k) {
      const std::string& leaf =
          leaves[std::uniform_int_distribution<std::size_t>(0, leaves.size() - 1)(rng)];
      const double v = palette[std::uniform_int_distribution<std::size_t>(0, palette.size() - 1)(rng)];
      req[json::json_pointer(leaf)] = v;
      // Half the edits of a square matrix's entry keep it symmetric, so that
      // the sweep gets past the symmetry check as often as not.
      const auto slash = leaf.rfind('/');
      const auto slash2 = slash == 0 ? std::string::npos : leaf.rfind('/', slash - 1);
      if (slash2 != std::string::npos && (rng() & 1U)) {
        const std::string parent = leaf.substr(0, slash2);
        const std::string row = leaf.substr(slash2 + 1, slash - slash2 - 1);
        const std::string col = leaf.substr(slash + 1);
        const json& m = req[json::json_pointer(parent)];
        const bool digits = !row.empty() && !col.empty() &&
                            row.find_first_not_of("0123456789") == std::string::npos &&
                            col.find_first_not_of("0123456789") == std::string::npos;
        if (digits && m.is_array() && m.size() > 1 && m[0].is_array() &&
            m[0].size() == m.size()) {
          req[json::json_pointer(parent + "/" + col + "/" + row)] = v;
        }
      }
      char buf[96];
      std::snprintf(buf, sizeof buf, " %s=%.17g", leaf.c_str(), v);
      what += buf;
    }
    const std::string label = "sweep #" + std::to_string(i) + " " + route + what;
    const Timed t = timed_post(server_->port(), route, req.dump());
    const Verdict v = check_response(label, route, t);
    ++tally[route][v.status];
    if (!v.code.empty()) ++codes[v.code];
    if (v.status == 202) {
      std::string outcome;
      check_run_outcome(label, *server_, t.body, outcome);
      ++codes["run:" + outcome];
    }
    if (t.ms > slowest) {
      slowest = t.ms;
      slowest_label = label;
    }
    if (::testing::Test::HasFailure()) {
      std::printf("[sweep] failing request: %s\n", label.c_str());
      break;
    }
  }
  for (const auto& [route, by_status] : tally) {
    std::printf("[sweep] %-14s", route.c_str());
    for (const auto& [status, n] : by_status) std::printf("  %d: %d", status, n);
    std::printf("\n");
  }
  std::printf("[sweep] codes:");
  for (const auto& [code, n] : codes) std::printf(" %s=%d", code.c_str(), n);
  std::printf("\n[sweep] slowest %.1f ms: %s\n", slowest, slowest_label.c_str());
  EXPECT_TRUE(server_alive(*server_));
}

}  // namespace
}  // namespace efeplan::test
