// parse_body and dump: untrusted text in, response text out.
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "api_test_support.hpp"

namespace {

using namespace efeplan_api_test;
using efeplan::api::dump;
using efeplan::api::parse_body;

struct BodyCase {
  const char* name;
  std::string body;
  int status;
  const char* code;
  const char* path;
};

class BodyRejects : public ::testing::TestWithParam<BodyCase> {};

TEST_P(BodyRejects, WithStatusCodeAndPointer) {
  const BodyCase& c = GetParam();
  expect_api_error([&] { parse_body(c.body, Limits{}); }, c.status, c.code, c.path);
}

INSTANTIATE_TEST_SUITE_P(
    Table, BodyRejects,
    ::testing::Values(
        BodyCase{"empty", "", 400, "invalid_json", ""},
        BodyCase{"garbage", "hello", 400, "invalid_json", ""},
        BodyCase{"truncated", "{\"a\": [1, 2", 400, "invalid_json", ""},
        BodyCase{"trailing_comma", "{\"a\": 1,}", 400, "invalid_json", ""},
        BodyCase{"nan_literal", "{\"a\": NaN}", 400, "invalid_json", ""},
        BodyCase{"infinity_literal", "{\"a\": Infinity}", 400, "invalid_json", ""},
        BodyCase{"two_documents", "{} {}", 400, "invalid_json", ""},
        BodyCase{"comment", "{/* x */}", 400, "invalid_json", ""},
        BodyCase{"bad_utf8", std::string("{\"a\": \"\xff\"}"), 400, "invalid_json", ""},
        BodyCase{"array", "[1, 2]", 400, "not_an_object", ""},
        BodyCase{"string", "\"x\"", 400, "not_an_object", ""},
        BodyCase{"number", "3", 400, "not_an_object", ""},
        BodyCase{"null", "null", 400, "not_an_object", ""},
        BodyCase{"overflow_top", "{\"horizon\": 1e400}", 422, "number_out_of_range", "/horizon"},
        BodyCase{"overflow_negative", "{\"a\": -1e400}", 422, "number_out_of_range", "/a"},
        BodyCase{"overflow_nested", "{\"model\": {\"sensor\": {\"R\": [[1, 0], [0, 1e999]]}}}", 422,
                 "number_out_of_range", "/model/sensor/R/1/1"},
        BodyCase{"overflow_in_array_of_objects", "{\"steps\": [{}, {\"control\": [0, 2e308]}]}",
                 422, "number_out_of_range", "/steps/1/control/1"},
        BodyCase{"overflow_escaped_key", "{\"a/b~c\": 1e400}", 422, "number_out_of_range",
                 "/a~1b~0c"},
        BodyCase{"duplicate_key", "{\"a\": 1, \"b\": {\"c\": 1, \"c\": 2}}", 422, "duplicate_field",
                 "/b/c"},
        BodyCase{"too_deep_arrays", std::string(65, '[') + std::string(65, ']'), 400,
                 "nesting_too_deep", ""},
        BodyCase{"too_deep_in_object",
                 "{\"a\": " + std::string(70, '[') + std::string(70, ']') + "}", 400,
                 "nesting_too_deep", ""}),
    [](const auto& test_info) { return std::string(test_info.param.name); });

TEST(Body, DeepNesting100kIsRejectedWithoutCrash) {
  const std::string arrays = std::string(100000, '[') + std::string(100000, ']');
  expect_api_error([&] { parse_body(arrays, Limits{}); }, 400, "nesting_too_deep", "");
  std::string objects;
  for (int i = 0; i < 100000; ++i) objects += "{\"a\":";
  objects += "1";
  objects += std::string(100000, '}');
  expect_api_error([&] { parse_body(objects, Limits{}); }, 400, "nesting_too_deep", "");
  // Unbalanced: only openers.
  expect_api_error([&] { parse_body(std::string(100000, '['), Limits{}); }, 400, "nesting_too_deep",
                   "");
}

TEST(Body, NestingUpToTheLimitParses) {
  Limits l;
  l.max_depth = 64;
  const std::string ok = "{\"a\": " + std::string(63, '[') + std::string(63, ']') + "}";
  EXPECT_NO_THROW(parse_body(ok, l));
  const std::string over = "{\"a\": " + std::string(64, '[') + std::string(64, ']') + "}";
  expect_api_error([&] { parse_body(over, l); }, 400, "nesting_too_deep", "");
}

TEST(Body, BracketsInsideStringsDoNotCount) {
  const std::string s =
      "{\"a\": \"" + std::string(1000, '[') + "\\\"" + std::string(1000, '{') + "\"}";
  const json j = parse_body(s, Limits{});
  EXPECT_EQ(j["a"].get<std::string>().size(), 2001u);
}

TEST(Body, TooLargeIs413) {
  Limits l;
  l.max_body = 10;
  expect_api_error([&] { parse_body("{\"a\": 12345678}", l); }, 413, "body_too_large", "");
}

TEST(Body, NumbersWithinRangeAreKept) {
  const json j = parse_body(
      "{\"big\": 1.7e308, \"tiny\": 1e-400, \"int\": 18446744073709551615, \"neg\": "
      "-9223372036854775808, "
      "\"huge_int\": 100000000000000000000000000000}",
      Limits{});
  EXPECT_EQ(j["big"].get<double>(), 1.7e308);
  EXPECT_EQ(j["tiny"].get<double>(), 0.0);
  EXPECT_EQ(j["int"].get<uint64_t>(), std::numeric_limits<uint64_t>::max());
  EXPECT_EQ(j["neg"].get<int64_t>(), std::numeric_limits<int64_t>::min());
  EXPECT_DOUBLE_EQ(j["huge_int"].get<double>(), 1e29);
}

TEST(Body, ParsesTheSameDocumentAsNlohmann) {
  const std::string text =
      R"({"model": {"a": [1, 2.5, -3e-7, true, false, null, "s\u00e9"]}, "k": {"x": {}, "y": []}})";
  EXPECT_EQ(parse_body(text, Limits{}), json::parse(text));
}

TEST(Dump, RefusesNonFiniteNumbers) {
  json j = json::object();
  j["ok"] = 1.0;
  j["nested"] = json::array({1.0, json::object({{"bad", std::nan("")}})});
  try {
    dump(j);
    ADD_FAILURE() << "dump accepted NaN";
  } catch (const std::logic_error& e) {
    EXPECT_NE(std::string(e.what()).find("/nested/1/bad"), std::string::npos) << e.what();
  }
  j["nested"] = std::numeric_limits<double>::infinity();
  EXPECT_THROW(dump(j), std::logic_error);
}

TEST(Dump, IsCompactAndSorted) {
  json j = json::object();
  j["b"] = 1;
  j["a"] = json::array({0.1, 2});
  EXPECT_EQ(dump(j), "{\"a\":[0.1,2],\"b\":1}");
}

TEST(Dump, DeepResponsesAreWalkedWithoutRecursion) {
  // 20000 levels built in code (never from a body): the non-finite check is
  // iterative. (nlohmann's own dump recurses, so only the check is run here.)
  json root = json::array();
  json* cur = &root;
  for (int i = 0; i < 20000; ++i) {
    cur->push_back(json::array());
    cur = &(*cur)[0];
  }
  cur->push_back(std::nan(""));
  EXPECT_THROW(dump(root), std::logic_error);
}

TEST(ApiErrorJson, HasCodeMessageAndPath) {
  const ApiError e(422, "not_symmetric", "bad R", "/model/sensor/R");
  EXPECT_EQ(dump(e.to_json()),
            R"({"error":{"code":"not_symmetric","details":[{"code":"not_symmetric",)"
            R"("message":"bad R","path":"/model/sensor/R"}],"message":"bad R",)"
            R"("path":"/model/sensor/R"}})");
  const ApiError p(400, "invalid_json", "no");
  EXPECT_EQ(dump(p.to_json()), R"({"error":{"code":"invalid_json","message":"no"}})");
}

// Several mistakes: the first is the error's code, message and path, all
// are details, at most kMaxErrorDetails of them.
TEST(ApiErrorJson, DetailsListEveryMistakeUpToTheCap) {
  using efeplan::api::ErrorDetail;
  using efeplan::api::kMaxErrorDetails;
  const ApiError two(
      422, std::vector<ErrorDetail>{{"unknown_field", "a", "/x"}, {"missing_field", "b", ""}});
  EXPECT_EQ(dump(two.to_json()),
            R"({"error":{"code":"unknown_field","details":[{"code":"unknown_field",)"
            R"("message":"a","path":"/x"},{"code":"missing_field","message":"b"}],)"
            R"("message":"a","path":"/x"}})");
  std::vector<ErrorDetail> many;
  for (std::size_t i = 0; i < kMaxErrorDetails + 5; ++i) {
    many.push_back({"out_of_range", "m" + std::to_string(i), "/a/" + std::to_string(i)});
  }
  const ApiError capped(422, many);
  const auto details = capped.to_json()["error"]["details"];
  ASSERT_EQ(details.size(), kMaxErrorDetails);
  EXPECT_EQ(details.back()["path"], "/a/" + std::to_string(kMaxErrorDetails - 1));
  EXPECT_EQ(capped.path(), "/a/0");
}

}  // namespace
