// The front door's head parser, chunked decoder, path normalisation, header
// policy and delay admission, without a server (http_head.hpp,
// admission.hpp).
#include <gtest/gtest.h>

#include <string>

#include "efeplan/server/admission.hpp"
#include "efeplan/server/http_head.hpp"

namespace efeplan::server {
namespace {

HeadParse parse(const std::string& text, HeadLimits limits = {}) { return parse_head(text, limits); }

TEST(HttpHead, ParsesAHeadAndItsBodyFraming) {
  const std::string text =
      "\r\nPOST /v1/plan?x=1 HTTP/1.1\r\nHost: localhost:8080\r\nContent-Type: application/json"
      "\r\nContent-Length: 7\r\nX-Pad:   padded \t\r\n\r\n{\"a\":1}";
  const HeadParse p = parse(text);
  ASSERT_EQ(p.status, HeadStatus::kComplete) << p.error.message;
  EXPECT_EQ(p.head.method, "POST");
  EXPECT_EQ(p.head.path, "/v1/plan");
  EXPECT_TRUE(p.head.has_query);
  EXPECT_EQ(p.head.query, "x=1");
  EXPECT_EQ(p.head.content_length, 7U);
  EXPECT_EQ(p.head.head_size, text.size() - 7);
  ASSERT_NE(p.head.header("x-pad"), nullptr);
  EXPECT_EQ(*p.head.header("X-PAD"), "padded");
  // Content-Length is not among the headers passed on: canonical_request
  // writes the body's real length.
  EXPECT_EQ(p.head.header("Content-Length"), nullptr);
}

TEST(HttpHead, IncompleteUntilTheEmptyLine) {
  const std::string text = "GET /healthz HTTP/1.1\r\nHost: a\r\n\r\n";
  for (std::size_t n = 0; n < text.size(); ++n) {
    EXPECT_EQ(parse(text.substr(0, n)).status, HeadStatus::kIncomplete) << n;
  }
  EXPECT_EQ(parse(text).status, HeadStatus::kComplete);
}

TEST(HttpHead, BareLfEndsTheHeadAndWhatFollowsIsBody) {
  // A head that ends in bare LF: the Content-Length after the empty line is
  // not part of it (it is the next request's bytes, or body).
  const std::string text =
      "POST /v1/plan HTTP/1.1\nHost: a\n\nContent-Length: 100000\r\n\r\n";
  const HeadParse p = parse(text);
  ASSERT_EQ(p.status, HeadStatus::kComplete);
  EXPECT_FALSE(p.head.has_length);
  EXPECT_EQ(p.head.head_size, std::string("POST /v1/plan HTTP/1.1\nHost: a\n\n").size());
  EXPECT_FALSE(p.head.has_body());
}

TEST(HttpHead, RefusesMalformedAndAmbiguousHeads) {
  struct Case {
    const char* text;
    int status;
  };
  const Case cases[] = {
      {"GET /a HTTP/1.1\r\nHost: a\r\nHost: b\r\n\r\n", 400},
      {"GET /a HTTP/1.1\r\nAuthorization: x\r\nauthorization: x\r\n\r\n", 400},
      {"POST /a HTTP/1.1\r\nContent-Length: 5\r\nContent-Length: 6\r\n\r\n", 400},
      {"POST /a HTTP/1.1\r\nContent-Length: 5\r\nTransfer-Encoding: chunked\r\n\r\n", 400},
      {"POST /a HTTP/1.1\r\nTransfer-Encoding: chunked\r\nTransfer-Encoding: chunked\r\n\r\n",
       400},
      {"POST /a HTTP/1.1\r\nContent-Length: -5\r\n\r\n", 400},
      {"POST /a HTTP/1.1\r\nContent-Length: 5, 5\r\n\r\n", 400},
      {"POST /a HTTP/1.1\r\nContent-Length: 0x10\r\n\r\n", 400},
      {"POST /a HTTP/1.1\r\nTransfer-Encoding: gzip\r\n\r\n", 501},
      {"POST /a HTTP/1.1\r\nTransfer-Encoding: gzip, chunked\r\n\r\n", 501},
      {"GET /a HTTP/1.1\r\nREMOTE_ADDR: 1.2.3.4\r\n\r\n", 400},
      {"GET /a HTTP/1.1\r\nlocal_port: 1\r\n\r\n", 400},
      {"GET /a HTTP/1.1\r\nX-A: 1\r\n folded\r\n\r\n", 400},
      {"GET /a HTTP/1.1\r\nX-A : 1\r\n\r\n", 400},
      {"GET /a HTTP/1.1\r\nNoColon\r\n\r\n", 400},
      {"GET /a HTTP/1.1\r\nX-A: a\rb\r\n\r\n", 400},
      {"GET /a HTTP/2.0\r\n\r\n", 400},
      {"GET /a\r\n\r\n", 400},
      {"GET  /a HTTP/1.1\r\n\r\n", 400},
      {"G(T /a HTTP/1.1\r\n\r\n", 400},
      {"GET /a#frag HTTP/1.1\r\n\r\n", 400},
      {"GET /\x7f HTTP/1.1\r\n\r\n", 400},
      {"\r\rGET / HTTP/1.1\r\n\r\n", 400},
  };
  for (const Case& c : cases) {
    const HeadParse p = parse(c.text);
    EXPECT_EQ(p.status, HeadStatus::kError) << c.text;
    EXPECT_EQ(p.error.status, c.status) << c.text << ": " << p.error.message;
    EXPECT_FALSE(p.error.code.empty());
    EXPECT_FALSE(p.error.message.empty());
  }
}

TEST(HttpHead, LimitsOnHeadLineAndDeclaredBody) {
  HeadLimits limits;
  limits.max_head = 1024;
  limits.max_request_line = 100;
  limits.max_body = 10;
  EXPECT_EQ(parse("GET /" + std::string(200, 'a') + " HTTP/1.1\r\n\r\n", limits).error.status, 414);
  // Known too long before the line ends.
  EXPECT_EQ(parse("GET /" + std::string(200, 'a'), limits).error.status, 414);
  EXPECT_EQ(parse("GET / HTTP/1.1\r\nX: " + std::string(2000, 'a'), limits).error.status, 431);
  EXPECT_EQ(parse("GET / HTTP/1.1\r\nX: " + std::string(2000, 'a') + "\r\n\r\n", limits).error.status,
            431);
  EXPECT_EQ(parse("POST / HTTP/1.1\r\nContent-Length: 11\r\n\r\n", limits).error.status, 413);
  EXPECT_EQ(parse("POST / HTTP/1.1\r\nContent-Length: 99999999999999999999999\r\n\r\n", limits)
                .error.status,
            400);
  EXPECT_EQ(parse("POST / HTTP/1.1\r\nContent-Length: 10\r\n\r\n", limits).status,
            HeadStatus::kComplete);
}

TEST(HttpHead, PathsAreDecodedAndCheckedForTheCanonicalForm) {
  std::string d;
  ASSERT_TRUE(decode_path("/v1/%70lan", d));
  EXPECT_EQ(d, "/v1/plan");
  ASSERT_TRUE(decode_path("/%76%31%2F%50%4c%41%4E", d));
  EXPECT_EQ(d, "/v1/PLAN");
  EXPECT_FALSE(decode_path("/a%2", d));
  EXPECT_FALSE(decode_path("/a%zz", d));
  EXPECT_FALSE(decode_path("/a%", d));
  for (const char* ok : {"/", "/v1/plan", "/v1/", "/a/b/c.js", "/a/.well-known", "/a/..b", "/%"}) {
    EXPECT_TRUE(is_canonical_path(ok)) << ok;
  }
  for (const char* bad : {"", "v1/plan", "//v1/plan", "/v1//plan", "/v1/./plan", "/v1/../v1/plan",
                          "/.", "/..", "/v1/plan/.", "/a\nb"}) {
    EXPECT_FALSE(is_canonical_path(bad)) << bad;
  }
  EXPECT_FALSE(is_canonical_path(std::string("/a\0b", 4)));
  // encode_path round-trips through a percent-decoder.
  for (const std::string& p : {std::string("/a b/%41?#\x01"), std::string("/v1/plan"),
                              std::string("/\xc3\xa9t\xc3\xa9")}) {
    ASSERT_TRUE(decode_path(encode_path(p), d));
    EXPECT_EQ(d, p);
    EXPECT_EQ(encode_path(p).find_first_of(" ?#"), std::string::npos);
  }
}

TEST(HttpHead, ChunkedBodiesDecodeIncrementallyAndStopAtTheLimit) {
  const std::string wire =
      "4;ext=1\r\nWiki\r\n5\r\npedia\r\nE\r\n in\r\n\r\nchunks.\r\n0\r\nTrailer: x\r\n\r\nNEXT";
  // Fed one byte at a time: the same body, and the bytes after it untouched.
  ChunkedBody dec;
  std::string in, body;
  std::size_t pos = 0;
  ChunkedBody::Status s = ChunkedBody::Status::kNeedMore;
  std::size_t i = 0;
  for (; i < wire.size() && s == ChunkedBody::Status::kNeedMore; ++i) {
    in += wire[i];
    s = dec.feed(in, pos, body, 1000);
  }
  ASSERT_EQ(s, ChunkedBody::Status::kDone) << dec.error();
  EXPECT_EQ(body, "Wikipedia in\r\n\r\nchunks.");
  EXPECT_EQ(wire.substr(i), "NEXT");
  EXPECT_EQ(pos, in.size());

  ChunkedBody small;
  std::string b2;
  std::size_t p2 = 0;
  EXPECT_EQ(small.feed("5\r\nhello\r\n5\r\nworld\r\n0\r\n\r\n", p2, b2, 8),
            ChunkedBody::Status::kTooLarge);
  for (const char* bad : {"zz\r\n", "5\r\nhelloX\r\n", "-1\r\n", "\r\n", "10000000000000000\r\n"}) {
    ChunkedBody d;
    std::string b;
    std::size_t p = 0;
    const auto st = d.feed(bad, p, b, 1u << 20);
    EXPECT_TRUE(st == ChunkedBody::Status::kError || st == ChunkedBody::Status::kTooLarge) << bad;
  }
  ChunkedBody endless;
  std::string b3;
  std::size_t p3 = 0;
  EXPECT_EQ(endless.feed(std::string(5000, '1'), p3, b3, 1u << 20), ChunkedBody::Status::kError);
}

std::optional<HeadError> check(const std::string& text, const HeaderPolicy& policy,
                               std::string* decoded = nullptr) {
  const HeadParse p = parse_head(text, HeadLimits{});
  EXPECT_EQ(p.status, HeadStatus::kComplete) << text << p.error.message;
  std::string d;
  auto e = check_head(p.head, policy, d);
  if (decoded != nullptr) *decoded = d;
  return e;
}

int status_of(const std::string& text, const HeaderPolicy& policy) {
  const auto e = check(text, policy);
  return e ? e->status : 0;
}

TEST(HttpHead, HostPolicyRefusesForeignNames) {
  HeaderPolicy policy;
  policy.allowed_hosts = {"efeplan.lab.example"};
  const auto get = [](const std::string& host) {
    return "GET /healthz HTTP/1.1\r\nHost: " + host + "\r\n\r\n";
  };
  for (const char* ok : {"localhost", "LOCALHOST:8080", "127.0.0.1", "127.0.0.1:1", "[::1]:8080",
                         "[::1]", "10.1.2.3", "app.localhost", "efeplan.lab.example",
                         "EFEPLAN.lab.example.:443"}) {
    EXPECT_EQ(status_of(get(ok), policy), 0) << ok;
  }
  for (const char* bad : {"evil.example", "evil.example:8080", "localhost.evil.example",
                          "127.0.0.1.evil.example", "x", "efeplan.lab.example.evil", "a@b",
                          "localhost:80a", "[::1", "256.1.1.1.example"}) {
    EXPECT_EQ(status_of(get(bad), policy), 421) << bad;
  }
  // No Host (HTTP/1.0): served.
  EXPECT_EQ(status_of("GET /healthz HTTP/1.0\r\n\r\n", policy), 0);
  policy.allowed_hosts = {"*"};
  EXPECT_EQ(status_of(get("evil.example"), policy), 0);
}

TEST(HttpHead, OriginPolicyRefusesCrossSiteRequests) {
  HeaderPolicy policy;
  const auto post = [](const std::string& origin) {
    return "POST /v1/plan HTTP/1.1\r\nHost: localhost:8080\r\nOrigin: " + origin +
           "\r\nContent-Type: application/json\r\nContent-Length: 2\r\n\r\n";
  };
  EXPECT_EQ(status_of(post("http://localhost:8080"), policy), 0);
  EXPECT_EQ(status_of(post("HTTP://LOCALHOST:8080"), policy), 0);
  for (const char* bad : {"http://evil.example", "http://localhost:8081", "null",
                          "http://localhost:8080.evil.example", "localhost:8080", ""}) {
    EXPECT_EQ(status_of(post(bad), policy), 403) << bad;
  }
  policy.allowed_origins = {"http://localhost:5173"};
  EXPECT_EQ(status_of(post("http://localhost:5173"), policy), 0);
  EXPECT_EQ(status_of(post("http://localhost:5174"), policy), 403);
}

TEST(HttpHead, BodiesMustBeJson) {
  HeaderPolicy policy;
  const auto post = [](const std::string& type_line) {
    return "POST /v1/plan HTTP/1.1\r\nHost: localhost\r\n" + type_line +
           "Content-Length: 2\r\n\r\n";
  };
  EXPECT_EQ(status_of(post("Content-Type: application/json\r\n"), policy), 0);
  EXPECT_EQ(status_of(post("Content-Type: Application/JSON; charset=utf-8\r\n"), policy), 0);
  for (const char* bad : {"Content-Type: text/plain\r\n", "Content-Type: text/plain; a=application/json\r\n",
                          "Content-Type: application/x-www-form-urlencoded\r\n",
                          "Content-Type: multipart/form-data; boundary=x\r\n", ""}) {
    EXPECT_EQ(status_of(post(bad), policy), 415) << bad;
  }
  // No body: no type needed.
  EXPECT_EQ(status_of("DELETE /v1/runs/x HTTP/1.1\r\nHost: localhost\r\n\r\n", policy), 0);
  EXPECT_EQ(status_of("POST /v1/plan HTTP/1.1\r\nHost: localhost\r\nTransfer-Encoding: chunked\r\n\r\n",
                      policy),
            415);
}

TEST(HttpHead, KeyIsCheckedOnV1PathsAfterDecoding) {
  HeaderPolicy policy;
  policy.api_key = "sesame";
  const auto get = [](const std::string& target, const std::string& auth) {
    return "GET " + target + " HTTP/1.1\r\nHost: localhost\r\n" + auth + "\r\n";
  };
  for (const char* target : {"/v1/version", "/%76%31/version", "/v1%2fversion", "/v1",
                             "/v1/../v1/version", "/v1/no-such"}) {
    EXPECT_EQ(status_of(get(target, ""), policy), 401) << target;
    EXPECT_EQ(status_of(get(target, "Authorization: Bearer wrong\r\n"), policy), 401) << target;
    const auto e = check(get(target, ""), policy);
    ASSERT_TRUE(e);
    EXPECT_NE(e->extra_headers.find("WWW-Authenticate: Bearer"), std::string::npos);
  }
  EXPECT_EQ(status_of(get("/v1/version", "Authorization: Bearer sesame\r\n"), policy), 0);
  EXPECT_EQ(status_of(get("/v1/../v1/version", "Authorization: Bearer sesame\r\n"), policy), 404);
  EXPECT_EQ(status_of(get("/healthz", ""), policy), 0);
  EXPECT_EQ(status_of(get("/index.html", ""), policy), 0);
  // The key before the body: a POST without it is refused from its head.
  EXPECT_EQ(status_of("POST /v1/plan HTTP/1.1\r\nHost: localhost\r\nContent-Type: text/plain\r\n"
                      "Content-Length: 999\r\n\r\n",
                      policy),
            401);
}

TEST(HttpHead, CanonicalRequestCarriesTheClassifiedPath) {
  HeaderPolicy policy;
  std::string decoded;
  const std::string text =
      "POST /v1/%70lan?a=%20b HTTP/1.1\nHost: localhost\nContent-Type: application/json\n"
      "Transfer-Encoding: chunked\nExpect: 100-continue\n\n";
  ASSERT_FALSE(check(text, policy, &decoded));
  EXPECT_EQ(decoded, "/v1/plan");
  const HeadParse p = parse_head(text, HeadLimits{});
  const std::string canon = canonical_request(p.head, decoded, "{}");
  EXPECT_EQ(canon,
            "POST /v1/plan?a=%20b HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n"
            "Content-Length: 2\r\n\r\n{}");
  // What the canonical request says parses back to the same request.
  const HeadParse again = parse_head(canon, HeadLimits{});
  ASSERT_EQ(again.status, HeadStatus::kComplete);
  EXPECT_EQ(again.head.path, "/v1/plan");
  EXPECT_EQ(again.head.content_length, 2U);
  EXPECT_EQ(again.head.head_size + 2, canon.size());
}

TEST(HttpHead, ConstantTimeEqual) {
  EXPECT_TRUE(constant_time_equal("Bearer k", "Bearer k"));
  EXPECT_FALSE(constant_time_equal("Bearer k2", "Bearer k"));
  EXPECT_FALSE(constant_time_equal("Bearer", "Bearer k"));
  EXPECT_FALSE(constant_time_equal("", "Bearer k"));
}

using std::chrono::milliseconds;

TEST(DelayAdmission, ServesAStandingQueueUnderTheTargetAndRefusesOneAbove) {
  DelayAdmission a(milliseconds(50), milliseconds(500));
  const auto t0 = DelayAdmission::Clock::now();
  // A closed-loop load: every request waits 30 ms, for 10 s.
  for (int ms = 0; ms < 10000; ms += 1) {
    const auto now = t0 + milliseconds(ms);
    a.on_dequeue(milliseconds(30), now);
    EXPECT_FALSE(a.refuse(milliseconds(30), now)) << ms;
  }
  // Waits above the target for less than the interval: a burst, served.
  const auto t1 = t0 + milliseconds(20000);
  for (int ms = 0; ms < 400; ms += 10) {
    EXPECT_FALSE(a.refuse(milliseconds(80), t1 + milliseconds(ms))) << ms;
  }
  a.on_dequeue(milliseconds(10), t1 + milliseconds(400));  // drained
  // Above for a whole interval: refused.
  const auto t2 = t0 + milliseconds(30000);
  bool refused = false;
  int when = -1;
  for (int ms = 0; ms <= 600 && !refused; ms += 10) {
    a.on_dequeue(milliseconds(120), t2 + milliseconds(ms));
    refused = a.refuse(milliseconds(130), t2 + milliseconds(ms));
    when = ms;
  }
  EXPECT_TRUE(refused);
  EXPECT_EQ(when, 500);
  EXPECT_TRUE(a.refusing());
  // One request that waited less than the target ends it...
  const auto t3 = t2 + milliseconds(700);
  a.on_dequeue(milliseconds(20), t3);
  EXPECT_FALSE(a.refusing());
  // ... and a relapse within one interval is refused at once.
  EXPECT_TRUE(a.refuse(milliseconds(60), t3 + milliseconds(100)));
  // An empty queue is good.
  EXPECT_FALSE(a.refuse(std::nullopt, t3 + milliseconds(200)));
  // Long after recovering, a new excursion gets its interval of grace again.
  EXPECT_FALSE(a.refuse(milliseconds(60), t3 + milliseconds(5000)));
}

TEST(DelayAdmission, StuckSlotsAreSeenFromTheOldestWaiter) {
  // Nothing leaves the queue (every slot busy with long requests): the
  // oldest waiter's wait alone shows it.
  DelayAdmission a(milliseconds(50), milliseconds(100));
  const auto t0 = DelayAdmission::Clock::now();
  EXPECT_FALSE(a.refuse(milliseconds(0), t0));
  EXPECT_FALSE(a.refuse(milliseconds(60), t0 + milliseconds(60)));
  EXPECT_FALSE(a.refuse(milliseconds(100), t0 + milliseconds(100)));
  EXPECT_TRUE(a.refuse(milliseconds(160), t0 + milliseconds(160)));
}

TEST(WaitEstimate, PredictsTheWaitFromRecentCompletions) {
  WaitEstimate e;
  const auto t0 = DelayAdmission::Clock::now();
  // Too few completions to say: no estimate (the measured rule covers it).
  for (int i = 0; i < 63; ++i) e.completed(t0 + milliseconds(i));
  EXPECT_EQ(e.wait_ms(100), 0.0);
  // One completion every 2 ms: 100 waiting means about 200 ms.
  WaitEstimate f;
  for (int i = 0; i < 200; ++i) f.completed(t0 + milliseconds(2 * i));
  EXPECT_NEAR(f.wait_ms(100), 200.0, 1e-6);
  EXPECT_EQ(f.wait_ms(0), 0.0);
  // One late completion (a descheduled request) moves it by 1/63 of its delay.
  f.completed(t0 + milliseconds(2 * 199 + 128));
  EXPECT_NEAR(f.wait_ms(100), 100.0 * (2.0 * 62 + 128) / 63.0, 1e-6);
  // The rate follows the last 64 completions: a slower server is seen
  // within them.
  for (int i = 1; i <= 64; ++i) f.completed(t0 + milliseconds(2 * 199 + 128 + 10 * i));
  EXPECT_NEAR(f.wait_ms(10), 100.0, 1e-6);
}

}  // namespace
}  // namespace efeplan::server
