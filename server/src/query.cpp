// Query parameters validated like body fields (see query.hpp).
#include "efeplan/server/query.hpp"

#include <algorithm>
#include <charconv>
#include <set>

#include "efeplan/server/http.hpp"

namespace efeplan::server {

namespace {

// A parameter's name as it may be quoted in a message and a path.
std::string shown(std::string_view name) {
  return printable(name.substr(0, 64));
}

}  // namespace

Query::Query(const httplib::Request& req, const std::vector<std::string_view>& declared)
    : req_(req) {
  std::set<std::string> seen;
  for (const auto& [name, v] : req.params) {
    if (!seen.insert(name).second) continue;  // multimap: one report a name
    if (std::find(declared.begin(), declared.end(), name) == declared.end()) {
      std::string allowed;
      for (const std::string_view d : declared) {
        if (!allowed.empty()) allowed += ", ";
        allowed += d;
      }
      problem("unknown_field",
              "unknown query parameter '" + shown(name) + "'; " +
                  (allowed.empty() ? std::string("this route takes none")
                                   : "allowed: " + allowed),
              name);
    } else if (req.get_param_value_count(name.c_str()) > 1) {
      problem("duplicate_field", "query parameter '" + shown(name) + "' is given more than once",
              name);
    }
  }
}

void Query::problem(std::string code, std::string message, std::string_view name) {
  problems_.push_back({std::move(code), std::move(message), "?" + shown(name)});
}

std::optional<std::string> Query::value(std::string_view name) const {
  const std::string key(name);
  if (!req_.has_param(key.c_str()) || req_.get_param_value_count(key.c_str()) != 1) {
    return std::nullopt;  // absent, or repeated (recorded by the constructor)
  }
  return req_.get_param_value(key.c_str());
}

std::optional<long long> Query::integer(std::string_view name, long long lo, long long hi) {
  const auto v = value(name);
  if (!v) return std::nullopt;
  long long n = 0;
  const char* end = v->data() + v->size();
  const auto [p, ec] = std::from_chars(v->data(), end, n);
  if (v->empty() || ec != std::errc() || p != end) {
    problem("not_an_integer", "query parameter '" + shown(name) + "' must be an integer", name);
    return std::nullopt;
  }
  if (n < lo || n > hi) {
    problem("out_of_range",
            "query parameter '" + shown(name) + "' must be in [" + std::to_string(lo) + ", " +
                std::to_string(hi) + "]",
            name);
    return std::nullopt;
  }
  return n;
}

int Query::integer(std::string_view name, int fallback, int lo, int hi) {
  const auto n = integer(name, static_cast<long long>(lo), static_cast<long long>(hi));
  return n ? static_cast<int>(*n) : fallback;
}

std::optional<std::string> Query::text(std::string_view name, std::size_t max_bytes) {
  auto v = value(name);
  if (!v) return std::nullopt;
  if (v->empty() || v->size() > max_bytes) {
    problem("out_of_range",
            "query parameter '" + shown(name) + "' must have 1 to " + std::to_string(max_bytes) +
                " bytes",
            name);
    return std::nullopt;
  }
  return v;
}

std::optional<std::string> Query::choice(std::string_view name,
                                         std::initializer_list<std::string_view> options) {
  auto v = value(name);
  if (!v) return std::nullopt;
  std::string list;
  for (const std::string_view o : options) {
    if (*v == o) return v;
    if (!list.empty()) list += ", ";
    list += o;
  }
  problem("unknown_value",
          "query parameter '" + shown(name) + "' is '" + shown(*v) + "'; expected one of " + list,
          name);
  return std::nullopt;
}

void Query::finish() const {
  if (!problems_.empty()) throw api::ApiError(422, problems_);
}

}  // namespace efeplan::server
