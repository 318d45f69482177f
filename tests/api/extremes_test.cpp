// parse_body's bounds on the size of the document it builds: no array or
// object longer than the longest a request can use (max(1024, max_steps,
// max_horizon) entries), no more than 16 times that many values in all, no
// string over 64 KiB. A body of a
// million numbers is refused after the first entries past the bound, with
// the pointer of the array, and quickly.
#include <chrono>
#include <cstdio>
#include <string>

#include "api_test_support.hpp"

namespace {

using namespace efeplan_api_test;
using efeplan::api::parse_body;

std::string zeros(std::size_t n) {
  std::string a = "[";
  for (std::size_t i = 0; i < n; ++i) {
    if (i > 0) a += ',';
    a += '0';
  }
  return a + "]";
}

Limits roomy() {
  Limits l;
  l.max_body = std::size_t{64} << 20;
  return l;
}

TEST(BodyBounds, ArraysUpToTheBoundParse) {
  const json j = parse_body("{\"a\": " + zeros(1024) + "}", roomy());
  EXPECT_EQ(j["a"].size(), 1024U);
}

TEST(BodyBounds, AnArrayPastTheBoundIs422WithItsPointer) {
  expect_api_error([] { (void)parse_body("{\"a\": {\"b\": " + zeros(1025) + "}}", roomy()); },
                   422, "limit_exceeded", "/a/b");
  // An array of arrays: the pointer names the long one.
  expect_api_error(
      [] { (void)parse_body("{\"m\": [[1, 2], " + zeros(5000) + "]}", roomy()); }, 422,
      "limit_exceeded", "/m/1");
}

TEST(BodyBounds, TheBoundFollowsTheConfiguredLimits) {
  Limits l = roomy();
  l.max_steps = 3000;
  EXPECT_EQ(parse_body("{\"steps\": " + zeros(3000) + "}", l)["steps"].size(), 3000U);
  expect_api_error([&] { (void)parse_body("{\"steps\": " + zeros(3001) + "}", l); }, 422,
                   "limit_exceeded", "/steps");
  l.max_steps = 10;
  l.max_horizon = 2000;
  EXPECT_EQ(parse_body("{\"c\": " + zeros(2000) + "}", l)["c"].size(), 2000U);
}

TEST(BodyBounds, ARequestAtTheLimitsParses) {
  // max_steps filter steps of {control, observation}: 7 values a step.
  std::string steps = "[";
  for (int i = 0; i < 500; ++i) {
    steps += std::string(i > 0 ? "," : "") + R"({"control": [0, 0], "observation": [1, 2]})";
  }
  steps += "]";
  EXPECT_EQ(parse_body("{\"steps\": " + steps + "}", Limits{})["steps"].size(), 500U);
}

TEST(BodyBounds, TooManyValuesInAllIs422) {
  // 20 arrays of 1000 entries: each within the bound, 20,020 values in all
  // (the bound is 16 x 1024 = 16,384).
  std::string rows = "[";
  for (int i = 0; i < 20; ++i) rows += (i > 0 ? "," : "") + zeros(1000);
  rows += "]";
  try {
    (void)parse_body("{\"rows\": " + rows + "}", roomy());
    ADD_FAILURE() << "a body of 20,020 values was accepted";
  } catch (const ApiError& e) {
    EXPECT_EQ(e.status(), 422);
    EXPECT_EQ(e.code(), "limit_exceeded");
    EXPECT_EQ(e.path().rfind("/rows/", 0), 0U) << e.path();
  }
  // 20 objects of 1000 fields each count the same way.
  std::string objs = "[";
  for (int n = 0; n < 20; ++n) {
    objs += n > 0 ? ",{" : "{";
    for (int i = 0; i < 1000; ++i) objs += (i > 0 ? ",\"k" : "\"k") + std::to_string(i) + "\":0";
    objs += "}";
  }
  objs += "]";
  try {
    (void)parse_body("{\"o\": " + objs + "}", roomy());
    ADD_FAILURE() << "a body of 20,022 values was accepted";
  } catch (const ApiError& e) {
    EXPECT_EQ(e.code(), "limit_exceeded");
    EXPECT_EQ(e.path().rfind("/o/16/k", 0), 0U) << e.path();
  }
}

TEST(BodyBounds, AnObjectPastTheBoundIs422WithItsPointer) {
  const auto object = [](int fields) {
    std::string obj = "{";
    for (int i = 0; i < fields; ++i) obj += (i > 0 ? ",\"k" : "\"k") + std::to_string(i) + "\":0";
    return obj + "}";
  };
  EXPECT_EQ(parse_body("{\"o\": " + object(1024) + "}", roomy())["o"].size(), 1024U);
  expect_api_error([&] { (void)parse_body("{\"a\": {\"o\": " + object(1025) + "}}", roomy()); },
                   422, "limit_exceeded", "/a/o");
}

TEST(BodyBounds, StringsUpTo64KiBParseLongerOnesAre422) {
  const std::string ok(65536, 'a');
  EXPECT_EQ(parse_body("{\"name\": \"" + ok + "\"}", roomy())["name"].get<std::string>().size(),
            65536U);
  // Escapes count as written.
  EXPECT_EQ(parse_body("{\"name\": \"" + std::string(65534, 'a') + "\\n\"}", roomy())["name"]
                .get<std::string>()
                .size(),
            65535U);
  expect_api_error(
      [&] { (void)parse_body("{\"name\": \"" + ok + "a\"}", roomy()); }, 422,
      "limit_exceeded", "");
  // As a key too, and found before the rest of a long body is lexed.
  expect_api_error(
      [&] {
        (void)parse_body("{\"" + std::string(2000000, 'k') + "\": 1}", roomy());
      },
      422, "limit_exceeded", "");
}

TEST(BodyBounds, AMillionEntriesAreRefusedQuickly) {
  const std::string body = "{\"model\": {\"sensor\": {\"station\": " + zeros(1000000) + "}}}";
  double best = 1e9;
  for (int attempt = 0; attempt < 3; ++attempt) {
    const auto t0 = std::chrono::steady_clock::now();
    expect_api_error([&] { (void)parse_body(body, roomy()); }, 422, "limit_exceeded",
                     "/model/sensor/station");
    best = std::min(best, std::chrono::duration<double, std::milli>(
                              std::chrono::steady_clock::now() - t0)
                              .count());
  }
  std::printf("[bounds] a 2 MB body of 10^6 entries refused in %.2f ms (best of 3)\n", best);
  EXPECT_LT(best, 50.0);
}

}  // namespace
