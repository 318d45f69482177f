// The HTTP layer against the real server: the dashboard's files (only what
// web/static-files.txt lists, compressed once, validators and 304s, cache
// lifetimes), compact /v1/plan and /v1/efe answers, run cost quotas, and
// paged trajectories. Where a request could cost the server, a legitimate
// client's /healthz and plan are timed meanwhile.
#include <brotli/decode.h>
#include <gtest/gtest.h>
#include <zlib.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include "harness.hpp"

namespace efeplan::test {
namespace {

using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

std::string header_value(const std::string& head, const std::string& name) {
  const std::regex re("\r\n" + name + ": *([^\r\n]*)", std::regex::icase);
  std::smatch m;
  if (std::regex_search(head, m, re)) return m[1].str();
  return "";
}

RawResponse get(int port, const std::string& target, const std::vector<std::string>& headers) {
  std::string text = "GET " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n";
  for (const std::string& h : headers) text += h + "\r\n";
  return raw_request(port, text + "\r\n");
}

std::string gunzip(const std::string& in) {
  z_stream z{};
  EXPECT_EQ(inflateInit2(&z, 15 + 16), Z_OK);
  std::string out;
  char buf[65536];
  z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(in.data()));
  z.avail_in = static_cast<uInt>(in.size());
  int rc = Z_OK;
  while (rc == Z_OK) {
    z.next_out = reinterpret_cast<Bytef*>(buf);
    z.avail_out = sizeof buf;
    rc = inflate(&z, Z_NO_FLUSH);
    out.append(buf, sizeof buf - z.avail_out);
  }
  inflateEnd(&z);
  EXPECT_EQ(rc, Z_STREAM_END);
  return out;
}

std::string unbrotli(const std::string& in) {
  BrotliDecoderState* s = BrotliDecoderCreateInstance(nullptr, nullptr, nullptr);
  std::string out;
  std::size_t avail_in = in.size();
  const auto* next_in = reinterpret_cast<const uint8_t*>(in.data());
  BrotliDecoderResult rc = BROTLI_DECODER_RESULT_NEEDS_MORE_OUTPUT;
  while (rc == BROTLI_DECODER_RESULT_NEEDS_MORE_OUTPUT) {
    uint8_t buf[65536];
    std::size_t avail_out = sizeof buf;
    uint8_t* next_out = buf;
    rc = BrotliDecoderDecompressStream(s, &avail_in, &next_in, &avail_out, &next_out, nullptr);
    out.append(reinterpret_cast<char*>(buf), sizeof buf - avail_out);
  }
  BrotliDecoderDestroyInstance(s);
  EXPECT_EQ(rc, BROTLI_DECODER_RESULT_SUCCESS);
  return out;
}

// The server with the real dashboard (web/ of this source tree).
class Dashboard : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    server_ = new ServerProcess(dir_->path(), {"--db", (dir_->path() / "runs.db").string(),
                                               "--web-root", EFEPLAN_WEB_ROOT});
    server_->start();
  }
  static void TearDownTestSuite() {
    if (server_ != nullptr) {
      EXPECT_EQ(server_->stop(SIGTERM), 0);
    }
    delete server_;
    delete dir_;
    server_ = nullptr;
    dir_ = nullptr;
  }
  static int port() { return server_->port(); }

  static TempDir* dir_;
  static ServerProcess* server_;
};
TempDir* Dashboard::dir_ = nullptr;
ServerProcess* Dashboard::server_ = nullptr;

// The asset URLs index.html links to (src= and href= values).
std::vector<std::string> linked_assets(const std::string& html) {
  std::vector<std::string> out;
  const std::regex re(R"re((?:src|href)="([^"#:]+)")re");
  for (auto it = std::sregex_iterator(html.begin(), html.end(), re); it != std::sregex_iterator();
       ++it) {
    out.push_back("/" + (*it)[1].str());
  }
  return out;
}

TEST_F(Dashboard, OnlyTheListedFilesAreServed) {
  const fs::path web = EFEPLAN_WEB_ROOT;
  // There on disk, never sent.
  for (const std::string target :
       {"/package.json", "/package-lock.json", "/README.md", "/static-files.txt",
        "/node_modules/plotly.js-cartesian-dist-min/package.json",
        "/node_modules/plotly.js-cartesian-dist-min/README.md",
        "/node_modules/plotly.js-cartesian-dist-min/LICENSE", "/node_modules/.package-lock.json",
        "/node_modules/", "/js/", "/%70ackage.json"}) {
    const RawResponse r = get(port(), target, {});
    EXPECT_EQ(r.status, 404) << target << "\n" << r.head;
  }
  EXPECT_TRUE(fs::exists(web / "package.json"));
  // What the page needs is there: index.html, every file it links, and every
  // module under js/.
  const RawResponse index = get(port(), "/", {});
  ASSERT_EQ(index.status, 200);
  const std::vector<std::string> assets = linked_assets(index.body);
  EXPECT_GE(assets.size(), 4U);
  for (const std::string& a : assets) EXPECT_EQ(get(port(), a, {}).status, 200) << a;
  for (const auto& entry : fs::directory_iterator(web / "js")) {
    const std::string target = "/js/" + entry.path().filename().string();
    EXPECT_EQ(get(port(), target, {}).status, 200) << target;
  }
}

TEST_F(Dashboard, AssetsAreVersionedCompressedAndRevalidated) {
  const std::string accept = "Accept-Encoding: gzip, deflate, br";
  const RawResponse index = get(port(), "/", {accept});
  ASSERT_EQ(index.status, 200);
  EXPECT_EQ(header_value(index.head, "Cache-Control"), "no-cache");
  const std::string page = header_value(index.head, "Content-Encoding") == "br"
                               ? unbrotli(index.body)
                               : header_value(index.head, "Content-Encoding") == "gzip"
                                     ? gunzip(index.body)
                                     : index.body;
  const std::vector<std::string> assets = linked_assets(page);
  ASSERT_FALSE(assets.empty());
  int versioned = 0;
  for (const std::string& a : assets) {
    if (a.find("?v=") == std::string::npos) continue;
    ++versioned;
    const std::string plain_path = a.substr(0, a.find('?'));
    const RawResponse identity = get(port(), plain_path, {});
    ASSERT_EQ(identity.status, 200) << a;
    EXPECT_EQ(header_value(identity.head, "Content-Encoding"), "") << a;
    EXPECT_EQ(header_value(identity.head, "Cache-Control"), "no-cache") << a;

    // With its version: cacheable for a year. Compressed when it helps, and
    // the bytes decode to the file.
    Clock::time_point t0 = Clock::now();
    const RawResponse r = get(port(), a, {accept});
    const double ms = ms_since(t0);
    ASSERT_EQ(r.status, 200) << a;
    EXPECT_EQ(header_value(r.head, "Cache-Control"), "public, max-age=31536000, immutable") << a;
    EXPECT_EQ(header_value(r.head, "Vary"), "Accept-Encoding");
    const std::string coding = header_value(r.head, "Content-Encoding");
    std::string decoded = r.body;
    if (coding == "br") decoded = unbrotli(r.body);
    if (coding == "gzip") decoded = gunzip(r.body);
    EXPECT_EQ(decoded, identity.body) << a;
    if (identity.body.size() > 100000) {
      EXPECT_NE(coding, "") << a << " is large and not compressed";
      EXPECT_LT(r.body.size() * 2, identity.body.size()) << a;
    }
    std::printf("[static] %s: %zu bytes as %s (%zu identity) in %.1f ms\n", plain_path.c_str(),
                r.body.size(), coding.empty() ? "identity" : coding.c_str(),
                identity.body.size(), ms);

    // Revalidation: the ETag, or the date, gets 304 with no body.
    const std::string etag = header_value(r.head, "ETag");
    ASSERT_FALSE(etag.empty());
    const RawResponse again = get(port(), a, {accept, "If-None-Match: " + etag});
    EXPECT_EQ(again.status, 304) << a;
    EXPECT_TRUE(again.body.empty());
    EXPECT_EQ(header_value(again.head, "ETag"), etag);
    const std::string date = header_value(r.head, "Last-Modified");
    ASSERT_FALSE(date.empty());
    EXPECT_EQ(get(port(), a, {accept, "If-Modified-Since: " + date}).status, 304);
    EXPECT_EQ(get(port(), a, {accept, "If-None-Match: \"other\""}).status, 200);
    EXPECT_EQ(get(port(), a, {accept, "If-Modified-Since: Thu, 01 Jan 1970 00:00:00 GMT"}).status,
              200);
    // A stale version is sent, not cached for long.
    const RawResponse stale = get(port(), plain_path + "?v=0000", {});
    EXPECT_EQ(stale.status, 200);
    EXPECT_EQ(header_value(stale.head, "Cache-Control"), "no-cache");
  }
  EXPECT_GE(versioned, 3);
  // index.html revalidates too.
  const std::string etag = header_value(index.head, "ETag");
  EXPECT_EQ(get(port(), "/", {accept, "If-None-Match: " + etag}).status, 304);
  // A client that refuses Brotli gets gzip, one that takes nothing gets the file.
  const std::string bundle = "/node_modules/plotly.js-cartesian-dist-min/plotly-cartesian.min.js";
  EXPECT_EQ(header_value(get(port(), bundle, {"Accept-Encoding: gzip, br;q=0"}).head,
                         "Content-Encoding"),
            "gzip");
  EXPECT_EQ(header_value(get(port(), bundle, {"Accept-Encoding: identity"}).head,
                         "Content-Encoding"),
            "");
}

// Browsers asking for the Plotly bundle with Brotli, many at once: each is
// sent its stored bytes, and /healthz and a plan answer meanwhile.
TEST_F(Dashboard, ManyBrowsersAtOnceDoNotStallTheServer) {
  const std::string bundle = "/node_modules/plotly.js-cartesian-dist-min/plotly-cartesian.min.js";
  std::atomic<int> ok{0};
  std::atomic<bool> stop{false};
  std::vector<std::thread> browsers;
  for (int i = 0; i < 8; ++i) {
    browsers.emplace_back([&] {
      for (int k = 0; k < 10 && !stop; ++k) {
        const RawResponse r = get(port(), bundle, {"Accept-Encoding: gzip, deflate, br"});
        if (r.status == 200 && header_value(r.head, "Content-Encoding") == "br") ++ok;
      }
    });
  }
  double worst_health = 0;
  double worst_plan = 0;
  auto c = server_->client();
  for (int i = 0; i < 10; ++i) {
    Clock::time_point t0 = Clock::now();
    auto h = c.Get("/healthz");
    worst_health = std::max(worst_health, ms_since(t0));
    EXPECT_TRUE(h && h->status == 200);
    t0 = Clock::now();
    auto p = c.Post("/v1/plan", api::dump(plan_request()), "application/json");
    worst_plan = std::max(worst_plan, ms_since(t0));
    EXPECT_TRUE(p && p->status == 200);
  }
  stop = true;
  for (auto& b : browsers) b.join();
  std::printf("[static] 8 browsers fetching the Brotli bundle (%d answers): /healthz <= %.1f ms, "
              "plan <= %.1f ms\n",
              ok.load(), worst_health, worst_plan);
  EXPECT_GT(ok.load(), 0);
  EXPECT_LT(worst_health, 300.0);
  EXPECT_LT(worst_plan, 1000.0);
}

// A server with a small run cost quota and a small queued cost quota.
class Quotas : public ::testing::Test {
 protected:
  void SetUp() override {
    write_file(dir_.path() / "web" / "static-files.txt", "");
    server_ = std::make_unique<ServerProcess>(
        dir_.path(),
        std::vector<std::string>{"--db", (dir_.path() / "runs.db").string(), "--web-root",
                                 (dir_.path() / "web").string(), "--workers", "1",
                                 "--max-run-cost", "100000000", "--max-queued-cost", "150000000",
                                 "--max-run-values", "2000000"});
    server_->start();
  }
  void TearDown() override {
    if (server_ && server_->running()) {
      EXPECT_EQ(server_->stop(SIGTERM), 0);
    }
  }
  TempDir dir_;
  std::unique_ptr<ServerProcess> server_;
};

// kouw2024: 30 steps, horizon 5, 1000 evaluations: 150000 step evaluations
// per trial and agent.
json run_request(int repetitions, int agents) {
  json j = json::parse(R"({"preset": "kouw2024", "seed": 3})");
  j["repetitions"] = repetitions;
  j["agents"] = json::array();
  const std::vector<std::string> names = {"EFE1", "EFE2", "EFER"};
  for (int i = 0; i < agents; ++i) j["agents"].push_back(names.at(static_cast<std::size_t>(i)));
  return j;
}

TEST_F(Quotas, ARunOverTheCostQuotaIsRefusedNamingTheFlag) {
  auto c = server_->client();
  // 3 x 300 x 30 x 5 x 1000 = 1.35e8 > 1e8.
  auto r = c.Post("/v1/runs", api::dump(run_request(300, 3)), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 422) << r->body;
  const json e = body_json(r)["error"];
  EXPECT_EQ(e["code"], "limit_exceeded");
  const std::string message = e["message"].get<std::string>();
  EXPECT_NE(message.find("--max-run-cost"), std::string::npos) << message;
  EXPECT_NE(message.find("135000000"), std::string::npos) << message;
  // Nothing was stored.
  EXPECT_EQ(body_json(c.Get("/v1/runs"))["total"], 0);
  // The numbers stored: 2 agents x 1000 repetitions x 1254 > 2e6.
  json big = run_request(1000, 2);
  big["scenario"] = json::parse(R"({"solver": {"max_evaluations": 10}})");
  r = c.Post("/v1/runs", api::dump(big), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 422) << r->body;
  EXPECT_NE(r->body.find("--max-run-values"), std::string::npos) << r->body;
  // Under both quotas: accepted.
  r = c.Post("/v1/runs", api::dump(run_request(2, 1)), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 202) << r->body;
}

TEST_F(Quotas, QueuedCostIsBoundedAndALegitimateClientIsServedMeanwhile) {
  auto c = server_->client();
  // 3 x 200 x 150000 = 9e7: under the run quota; one such run fits the
  // queued quota (1.5e8), a second does not until the first is done.
  auto first = c.Post("/v1/runs", api::dump(run_request(200, 3)), "application/json");
  ASSERT_TRUE(first);
  ASSERT_EQ(first->status, 202) << first->body;
  const std::string id = body_json(first)["id"].get<std::string>();
  int refused = 0;
  for (int i = 0; i < 8; ++i) {
    auto r = c.Post("/v1/runs", api::dump(run_request(200, 3)), "application/json");
    ASSERT_TRUE(r);
    if (r->status == 503) {
      ++refused;
      EXPECT_FALSE(r->get_header_value("Retry-After").empty());
      EXPECT_NE(r->body.find("--max-queued-cost"), std::string::npos) << r->body;
    } else {
      ADD_FAILURE() << "a run past the queued cost quota was accepted: " << r->status << " "
                    << r->body;
    }
  }
  EXPECT_EQ(refused, 8);
  EXPECT_EQ(body_json(c.Get("/v1/runs"))["total"], 1);
  // /metrics shows the cost held.
  auto m = c.Get("/metrics");
  ASSERT_TRUE(m);
  EXPECT_NE(m->body.find("efeplan_run_queued_cost 90000000"), std::string::npos)
      << m->body.substr(0, 4000);

  // Meanwhile the running run does not slow /healthz or a plan.
  double worst_health = 0;
  double worst_plan = 0;
  for (int i = 0; i < 5; ++i) {
    Clock::time_point t0 = Clock::now();
    auto h = c.Get("/healthz");
    worst_health = std::max(worst_health, ms_since(t0));
    ASSERT_TRUE(h);
    EXPECT_EQ(h->status, 200);
    t0 = Clock::now();
    auto p = c.Post("/v1/plan", api::dump(plan_request()), "application/json");
    worst_plan = std::max(worst_plan, ms_since(t0));
    ASSERT_TRUE(p);
    EXPECT_EQ(p->status, 200);
  }
  std::printf("[quota] while a 9e7-evaluation run executes: /healthz <= %.1f ms, plan <= %.1f ms\n",
              worst_health, worst_plan);
  EXPECT_LT(worst_health, 300.0);
  EXPECT_LT(worst_plan, 1000.0);

  // Deleting the run gives its cost back: the next one is accepted.
  auto d = c.Delete(("/v1/runs/" + id).c_str());
  ASSERT_TRUE(d);
  EXPECT_EQ(d->status, 204);
  auto again = c.Post("/v1/runs", api::dump(run_request(200, 3)), "application/json");
  ASSERT_TRUE(again);
  EXPECT_EQ(again->status, 202) << again->body;
  EXPECT_EQ(c.Delete(("/v1/runs/" + body_json(again)["id"].get<std::string>()).c_str())->status,
            204);
}

// /v1/plan and /v1/efe without the per-step breakdown and the gradient.
class Compact : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    server_ = new ServerProcess(dir_->path(), {"--db", (dir_->path() / "runs.db").string(),
                                               "--web-root", (dir_->path() / "web").string()});
    server_->start();
  }
  static void TearDownTestSuite() {
    if (server_ != nullptr) {
      EXPECT_EQ(server_->stop(SIGTERM), 0);
    }
    delete server_;
    delete dir_;
    server_ = nullptr;
    dir_ = nullptr;
  }
  static TempDir* dir_;
  static ServerProcess* server_;
};
TempDir* Compact::dir_ = nullptr;
ServerProcess* Compact::server_ = nullptr;

TEST_F(Compact, AnswersCarryTheSameNumbersInAFractionOfTheBytes) {
  auto c = server_->client();
  for (const std::string path : {"/v1/plan", "/v1/efe"}) {
    json request = path == "/v1/plan" ? plan_request() : efe_request();
    auto full = c.Post(path.c_str(), api::dump(request), "application/json");
    ASSERT_TRUE(full);
    ASSERT_EQ(full->status, 200) << full->body;
    request["response"] = json::parse(R"({"steps": false, "gradient": false})");
    auto small = c.Post(path.c_str(), api::dump(request), "application/json");
    ASSERT_TRUE(small);
    ASSERT_EQ(small->status, 200) << small->body;
    const json f = body_json(full);
    const json s = body_json(small);
    EXPECT_EQ(s["efe"], f["efe"]) << path;
    EXPECT_TRUE(s["efe"]["total"].is_number());
    EXPECT_FALSE(s.contains("steps"));
    EXPECT_FALSE(s.contains("gradient"));
    if (path == "/v1/plan") {
      EXPECT_EQ(s["controls"], f["controls"]);
      EXPECT_EQ(s["solver"]["evaluations"], f["solver"]["evaluations"]);
    }
    std::printf("[compact] %s: %zu bytes in place of %zu\n", path.c_str(), small->body.size(),
                full->body.size());
    EXPECT_LT(small->body.size() * 5, full->body.size());

    request["response"] = json::parse(R"({"steps": 0})");
    auto bad = c.Post(path.c_str(), api::dump(request), "application/json");
    ASSERT_TRUE(bad);
    EXPECT_EQ(bad->status, 422);
    EXPECT_EQ(body_json(bad)["error"]["path"], "/response/steps");
  }
}

}  // namespace
}  // namespace efeplan::test
