// The error table (api::error_codes()) against the code that answers errors
// and against the OpenAPI document:
// - every (status, code) the sources of api/ and server/ can answer with is
//   in the table with that status: ApiError(status, "code" or codes::kX),
//   SaturatedError(...), reject(codes::kX) and fail(codes::kX) (422), the
//   front door's answer(c, status, "code"), {status, "code", ...};
// - nothing in the table is dead: every code is written in those sources;
// - every code is in the document's Error enum and x-error-codes, and every
//   status of the table is a documented response of some operation.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>
#include <string>

#include "efeplan/api/api.hpp"

namespace {

namespace fs = std::filesystem;
using efeplan::api::json;

std::string read(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Source files of the api and server layers, concatenated per file.
std::map<std::string, std::string> sources() {
  std::map<std::string, std::string> out;
  for (const char* dir : {"api/src", "server/src"}) {
    for (const auto& e : fs::directory_iterator(fs::path(EFEPLAN_SOURCE_DIR) / dir)) {
      if (e.path().extension() == ".cpp" || e.path().extension() == ".hpp") {
        out[e.path().lexically_relative(EFEPLAN_SOURCE_DIR).string()] = read(e.path());
      }
    }
  }
  return out;
}

// codes::kX -> "x_value", from api/src/field.hpp.
std::map<std::string, std::string> code_constants() {
  std::map<std::string, std::string> out;
  const std::string text = read(fs::path(EFEPLAN_SOURCE_DIR) / "api/src/field.hpp");
  const std::regex re(R"re(inline constexpr const char\* (k\w+) = "(\w+)")re");
  for (auto it = std::sregex_iterator(text.begin(), text.end(), re); it != std::sregex_iterator();
       ++it) {
    out[(*it)[1].str()] = (*it)[2].str();
  }
  return out;
}

struct Emitted {
  int status;
  std::string code;
  std::string where;
};

std::vector<Emitted> emitted() {
  const auto constants = code_constants();
  std::vector<Emitted> out;
  const auto code_of = [&](const std::string& literal, const std::string& constant) {
    if (!literal.empty()) return literal;
    const auto it = constants.find(constant);
    return it == constants.end() ? "codes::" + constant + " (unknown constant)" : it->second;
  };
  // status, then a code as "literal" or codes::kName.
  const std::regex with_status(
      R"re((?:ApiError|SaturatedError|answer)\(\s*(?:\*?\w+,\s*)?(\d{3}),\s*(?:"(\w+)"|(?:detail::)?codes::(k\w+)))re");
  const std::regex braced(R"re(return \{(\d{3}), "(\w+)")re");
  const std::regex unprocessable(R"re(\b(?:reject|fail)\(\s*(?:detail::)?codes::(k\w+))re");
  for (const auto& [file, text] : sources()) {
    for (auto it = std::sregex_iterator(text.begin(), text.end(), with_status);
         it != std::sregex_iterator(); ++it) {
      out.push_back({std::stoi((*it)[1].str()), code_of((*it)[2].str(), (*it)[3].str()), file});
    }
    for (auto it = std::sregex_iterator(text.begin(), text.end(), braced);
         it != std::sregex_iterator(); ++it) {
      out.push_back({std::stoi((*it)[1].str()), (*it)[2].str(), file});
    }
    for (auto it = std::sregex_iterator(text.begin(), text.end(), unprocessable);
         it != std::sregex_iterator(); ++it) {
      out.push_back({422, code_of("", (*it)[1].str()), file});
    }
  }
  return out;
}

TEST(ErrorCodes, EveryEmittedCodeIsInTheTableWithItsStatus) {
  std::map<std::string, int> table;
  for (const auto& e : efeplan::api::error_codes()) {
    EXPECT_TRUE(table.emplace(std::string(e.code), e.status).second) << "twice: " << e.code;
    EXPECT_FALSE(e.meaning.empty()) << e.code;
  }
  const std::vector<Emitted> found = emitted();
  EXPECT_GT(found.size(), 60U) << "the source scan finds too little; has the code changed shape?";
  std::set<std::pair<int, std::string>> pairs;
  for (const Emitted& e : found) {
    pairs.emplace(e.status, e.code);
    const auto it = table.find(e.code);
    ASSERT_NE(it, table.end()) << e.where << " answers " << e.status << " " << e.code
                               << ", which is not in api::error_codes()";
    EXPECT_EQ(it->second, e.status) << e.where << " answers " << e.code << " with " << e.status;
  }
  std::printf("[errors] %zu error sites, %zu (status, code) pairs, %zu codes in the table\n",
              found.size(), pairs.size(), table.size());
}

TEST(ErrorCodes, NothingInTheTableIsDead) {
  std::string all;
  for (const auto& [file, text] : sources()) {
    if (file.find("error_codes.cpp") == std::string::npos) all += text;
  }
  const auto constants = code_constants();
  for (const auto& e : efeplan::api::error_codes()) {
    const std::string literal = "\"" + std::string(e.code) + "\"";
    bool used = all.find(literal) != std::string::npos;
    for (const auto& [name, value] : constants) {
      if (value == e.code && all.find("codes::" + name) != std::string::npos) used = true;
    }
    EXPECT_TRUE(used) << e.code << " is in the table but nothing answers it";
  }
}

TEST(ErrorCodes, TheDocumentListsEveryCodeAndStatus) {
  const json doc = efeplan::api::openapi_document(efeplan::api::Limits{});
  const json& codes =
      doc["components"]["schemas"]["Error"]["properties"]["error"]["properties"]["code"]["enum"];
  std::set<std::string> documented_statuses;
  for (const auto& [path, item] : doc["paths"].items()) {
    for (const auto& [method, op] : item.items()) {
      if (method == "parameters") continue;
      for (const auto& [status, r] : op["responses"].items()) documented_statuses.insert(status);
    }
  }
  ASSERT_EQ(doc["x-error-codes"].size(), efeplan::api::error_codes().size());
  for (const auto& e : efeplan::api::error_codes()) {
    EXPECT_NE(std::find(codes.begin(), codes.end(), json(std::string(e.code))), codes.end())
        << e.code;
    EXPECT_EQ(documented_statuses.count(std::to_string(e.status)), 1U)
        << e.status << " (" << e.code << ") is no operation's response";
    EXPECT_NE(doc["info"]["description"].get<std::string>().find("`" + std::string(e.code) + "`"),
              std::string::npos)
        << e.code;
  }
  // The statuses the front door answers before routing are on every operation.
  for (const auto& [path, item] : doc["paths"].items()) {
    for (const auto& [method, op] : item.items()) {
      if (method == "parameters") continue;
      for (const char* s : {"400", "408", "414", "431", "501", "503"}) {
        EXPECT_TRUE(op["responses"].contains(s)) << method << " " << path << " lacks " << s;
      }
    }
  }
}

}  // namespace
