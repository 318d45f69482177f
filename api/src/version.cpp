// GET /v1/version: the build and the library versions it was built with.
#include <Eigen/Core>
#include <string>

#include "efeplan/api/api.hpp"

#ifndef EFEPLAN_VERSION
#define EFEPLAN_VERSION "unknown"
#endif
#ifndef EFEPLAN_BUILD_TYPE
#define EFEPLAN_BUILD_TYPE "unknown"
#endif
#ifndef EFEPLAN_NLOPT_VERSION
#define EFEPLAN_NLOPT_VERSION ""
#endif
#ifndef EFEPLAN_SQLITE_VERSION
#define EFEPLAN_SQLITE_VERSION ""
#endif
#ifndef EFEPLAN_HTTPLIB_VERSION
#define EFEPLAN_HTTPLIB_VERSION ""
#endif

namespace efeplan::api {

namespace {

void put_version(json& libs, const char* name, const std::string& v) {
  libs[name] = v.empty() ? json(nullptr) : json(v);
}

}  // namespace

json version_info() {
  json libs = json::object();
  put_version(libs, "eigen",
              std::to_string(EIGEN_WORLD_VERSION) + "." + std::to_string(EIGEN_MAJOR_VERSION) +
                  "." + std::to_string(EIGEN_MINOR_VERSION));
  put_version(libs, "nlohmann_json",
              std::to_string(NLOHMANN_JSON_VERSION_MAJOR) + "." +
                  std::to_string(NLOHMANN_JSON_VERSION_MINOR) + "." +
                  std::to_string(NLOHMANN_JSON_VERSION_PATCH));
  put_version(libs, "nlopt", EFEPLAN_NLOPT_VERSION);
  put_version(libs, "sqlite", EFEPLAN_SQLITE_VERSION);
  put_version(libs, "cpp_httplib", EFEPLAN_HTTPLIB_VERSION);
  json j = json::object();
  j["name"] = "efeplan";
  j["version"] = EFEPLAN_VERSION;
  j["api_version"] = "v1";
  j["build_type"] = EFEPLAN_BUILD_TYPE;
#if defined(__clang__)
  j["compiler"] = std::string("clang ") + __clang_version__;
#elif defined(__GNUC__)
  j["compiler"] = std::string("gcc ") + __VERSION__;
#else
  j["compiler"] = nullptr;
#endif
  j["libraries"] = std::move(libs);
  return j;
}

}  // namespace efeplan::api
