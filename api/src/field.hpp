// The validation layer's reader: a JSON value together with its JSON pointer.
// Every accessor checks the type (and range, shape, finiteness) of what it
// reads and turns any violation into ApiError(422, code, message, pointer).
// Nothing here defaults a value of the wrong type: an absent optional field
// is absent, a present one must be right.
#pragma once

#include <cstdint>
#include <initializer_list>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "efeplan/api/api.hpp"
#include "json_eigen.hpp"

namespace efeplan::api::detail {

// Stable error codes (documented in the OpenAPI document's Error schema).
namespace codes {
inline constexpr const char* kInvalidJson = "invalid_json";     // 400
inline constexpr const char* kNotAnObject = "not_an_object";    // 400
inline constexpr const char* kTooDeep = "nesting_too_deep";     // 400
inline constexpr const char* kBodyTooLarge = "body_too_large";  // 413
inline constexpr const char* kMissingField = "missing_field";
inline constexpr const char* kUnknownField = "unknown_field";
inline constexpr const char* kDuplicateField = "duplicate_field";
inline constexpr const char* kConflictingFields = "conflicting_fields";
inline constexpr const char* kWrongType = "wrong_type";
inline constexpr const char* kNotFinite = "not_finite";
inline constexpr const char* kNumberOutOfRange = "number_out_of_range";  // beyond double
inline constexpr const char* kNotAnInteger = "not_an_integer";
inline constexpr const char* kOutOfRange = "out_of_range";
inline constexpr const char* kWrongDimension = "wrong_dimension";
inline constexpr const char* kNotSymmetric = "not_symmetric";
inline constexpr const char* kNotPositiveDefinite = "not_positive_definite";
inline constexpr const char* kNotPositiveSemidefinite = "not_positive_semidefinite";
inline constexpr const char* kUnknownValue = "unknown_value";
inline constexpr const char* kDuplicateValue = "duplicate_value";
inline constexpr const char* kLimitExceeded = "limit_exceeded";
inline constexpr const char* kInvalidBounds = "invalid_bounds";
inline constexpr const char* kInvalidValue = "invalid_value";
inline constexpr const char* kSingularSensor = "singular_sensor";
inline constexpr const char* kNumericalFailure = "numerical_failure";
inline constexpr const char* kPlanFailed = "plan_failed";
}  // namespace codes

// RFC 6901: '~' -> "~0", '/' -> "~1".
std::string escape_pointer_token(std::string_view key);

// Throws ApiError(422, code, message, path).
[[noreturn]] void reject(const std::string& code, const std::string& message,
                         const std::string& path);

// A human name of a JSON value's type for messages ("number", "string", ...).
std::string type_name(const json& j);

// Whether any number in j is NaN or infinite (iterative walk).
bool has_non_finite(const json& root);

// parse_body's bounds on the document it builds (422 limit_exceeded beyond):
// entries of one array or fields of one object, values in the whole body,
// bytes of one string as written.
struct BodyBounds {
  std::size_t entries;
  std::size_t values;
  std::size_t string_bytes;
};
BodyBounds body_bounds(const Limits& limits);

class Field {
 public:
  Field(const json& value, std::string path) : j_(&value), path_(std::move(path)) {}

  [[nodiscard]] const json& value() const { return *j_; }
  [[nodiscard]] const std::string& path() const { return path_; }
  [[nodiscard]] std::string path_to(std::string_view key) const {
    return path_ + "/" + escape_pointer_token(key);
  }
  [[nodiscard]] std::string path_to(std::size_t index) const {
    return path_ + "/" + std::to_string(index);
  }

  [[noreturn]] void fail(const std::string& code, const std::string& message) const {
    reject(code, message, path_);
  }

  // --- objects ---
  const Field& expect_object() const;
  [[nodiscard]] bool has(std::string_view key) const;  // expects an object
  [[nodiscard]] Field required(std::string_view key) const;
  [[nodiscard]] std::optional<Field> optional(std::string_view key) const;
  // Rejects the first key (in order) that is not in `allowed`; `what` names
  // the object in the message.
  void allow_only(std::initializer_list<std::string_view> allowed, std::string_view what) const;
  void allow_only(const std::vector<std::string_view>& allowed, std::string_view what) const;
  // Exactly one of `a` and `b` present: returns true for `a`.
  [[nodiscard]] bool one_of(std::string_view a, std::string_view b) const;

  // --- arrays ---
  // The elements, after checking the array's length is in [min_n, max_n].
  [[nodiscard]] std::vector<Field> elements(std::size_t min_n, std::size_t max_n,
                                            std::string_view what) const;

  // --- scalars ---
  [[nodiscard]] double number() const;                         // finite
  [[nodiscard]] double positive() const;                       // > 0
  [[nodiscard]] double non_negative() const;                   // >= 0
  [[nodiscard]] double number_in(double lo, double hi) const;  // lo <= v <= hi
  // An integer in [lo, hi]; an integral float (3.0) is accepted, 3.7 is not.
  [[nodiscard]] long long integer(long long lo, long long hi) const;
  // An integer in [lo, limit] where going past `limit` is a configured
  // server limit (code limit_exceeded, naming `flag`).
  [[nodiscard]] int limited(int lo, int limit, std::string_view flag) const;
  [[nodiscard]] uint64_t unsigned64() const;
  [[nodiscard]] bool boolean() const;
  [[nodiscard]] std::string string(std::size_t max_length = 1000) const;

  template <typename E>
  E choice(std::initializer_list<std::pair<std::string_view, E>> options,
           std::string_view what) const {
    const std::string s = string();
    std::string allowed;
    for (const auto& [name, value] : options) {
      if (s == name) return value;
      if (!allowed.empty()) allowed += ", ";
      allowed += name;
    }
    fail(codes::kUnknownValue,
         "unknown " + std::string(what) + " '" + s + "'; expected one of " + allowed);
  }

  // --- vectors and matrices (through the adl_serializer) ---
  template <typename T>
  T eigen() const {
    try {
      return j_->get<T>();
    } catch (const ShapeError& e) {
      reject(e.code(), e.what(), path_ + e.relative_path());
    }
  }
  // A vector of exactly n entries; `what` explains n ("D_x = 4").
  template <typename V>
  V vector(Eigen::Index n, std::string_view what) const {
    V v = eigen<V>();
    if (v.size() != n) {
      fail(codes::kWrongDimension, "expected " + std::to_string(n) + " numbers (" +
                                       std::string(what) + "), got " + std::to_string(v.size()));
    }
    return v;
  }
  // A rows x cols matrix; -1 leaves that extent free (but not empty).
  template <typename M>
  M matrix(Eigen::Index rows, Eigen::Index cols, std::string_view what) const {
    M m = eigen<M>();
    if (rows >= 0 && m.rows() != rows) {
      fail(codes::kWrongDimension, "expected " + std::to_string(rows) + " rows (" +
                                       std::string(what) + "), got " + std::to_string(m.rows()));
    }
    if (m.rows() == 0) fail(codes::kWrongDimension, "expected at least one row");
    if (cols >= 0 && m.cols() != cols) {
      reject(codes::kWrongDimension,
             "expected " + std::to_string(cols) + " columns (" + std::string(what) + "), got " +
                 std::to_string(m.cols()),
             path_to(std::size_t{0}));
    }
    if (m.cols() == 0)
      reject(codes::kWrongDimension, "rows must not be empty", path_to(std::size_t{0}));
    return m;
  }

 private:
  const json* j_;
  std::string path_;
};

// Validation that goes on after a mistake: the independent parts of a
// request (each top-level field; those that need the model only when the
// model is valid) are checked one after another, each in check() or
// value(), and every 422 they throw is kept. finish() then throws one
// ApiError whose code, message and path are the first mistake's (the one
// validation that stops at the first mistake would report) and whose
// details are all of them, at most kMaxErrorDetails. A mistake at a path
// already reported (a consequence, such as the same missing field found
// twice) is not repeated. Errors other than 422 pass through at once.
class Collector {
 public:
  // Runs f; false (and its mistakes kept) when it throws a 422.
  template <typename F>
  bool check(F&& f) {
    try {
      std::forward<F>(f)();
      return true;
    } catch (const ApiError& e) {
      if (e.status() != 422) throw;
      keep(e);
      return false;
    }
  }
  // f's value, or nullopt (and its mistakes kept) when it throws a 422.
  template <typename F>
  auto value(F&& f) -> std::optional<decltype(std::forward<F>(f)())> {
    try {
      return std::forward<F>(f)();
    } catch (const ApiError& e) {
      if (e.status() != 422) throw;
      keep(e);
      return std::nullopt;
    }
  }
  [[nodiscard]] bool failed() const { return !problems_.empty(); }
  // Throws the kept mistakes as one ApiError, if there is one.
  void finish() const;

 private:
  void keep(const ApiError& e);
  std::vector<ErrorDetail> problems_;
};

}  // namespace efeplan::api::detail
