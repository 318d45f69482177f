// The query parameters of one /v1/ request, validated like body fields.
// Each route declares the parameters it takes (route_table.hpp); any other
// is refused (422 unknown_field), and a declared one given twice is 422
// duplicate_field. Every mistake names its parameter as the error's path,
// "?name", and all the mistakes of one query are answered together
// (error.details), the first as error.code, message and path.
#pragma once

#include <initializer_list>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "efeplan/api/api.hpp"

namespace httplib {
struct Request;
}  // namespace httplib

namespace efeplan::server {

class Query {
 public:
  // Records every parameter of `req` that is not in `declared`, and every
  // declared one given more than once.
  Query(const httplib::Request& req, const std::vector<std::string_view>& declared);

  // ?name=N, an integer in [lo, hi]; nullopt when absent or wrong (the
  // mistake recorded).
  std::optional<long long> integer(std::string_view name, long long lo, long long hi);
  // The same with a value for an absent or wrong parameter.
  int integer(std::string_view name, int fallback, int lo, int hi);
  // ?name=text, 1 to max_bytes bytes.
  std::optional<std::string> text(std::string_view name, std::size_t max_bytes);
  // ?name=one of `options`.
  std::optional<std::string> choice(std::string_view name,
                                    std::initializer_list<std::string_view> options);

  // Throws ApiError 422 with every recorded mistake, if there is one.
  void finish() const;
  [[nodiscard]] const std::vector<api::ErrorDetail>& problems() const { return problems_; }

 private:
  // The parameter's single value, or nullopt when absent or repeated.
  std::optional<std::string> value(std::string_view name) const;
  void problem(std::string code, std::string message, std::string_view name);

  const httplib::Request& req_;
  std::vector<api::ErrorDetail> problems_;
};

}  // namespace efeplan::server
