#include "field.hpp"

#include <cmath>
#include <limits>

namespace efeplan::api::detail {

std::string escape_pointer_token(std::string_view key) {
  std::string out;
  out.reserve(key.size());
  for (const char c : key) {
    if (c == '~') {
      out += "~0";
    } else if (c == '/') {
      out += "~1";
    } else {
      out += c;
    }
  }
  return out;
}

void reject(const std::string& code, const std::string& message, const std::string& path) {
  throw ApiError(422, code, message, path);
}

std::string type_name(const json& j) {
  switch (j.type()) {
    case json::value_t::null:
      return "null";
    case json::value_t::boolean:
      return "a boolean";
    case json::value_t::number_integer:
    case json::value_t::number_unsigned:
    case json::value_t::number_float:
      return "a number";
    case json::value_t::string:
      return "a string";
    case json::value_t::array:
      return "an array";
    case json::value_t::object:
      return "an object";
    default:
      return j.type_name();
  }
}

const Field& Field::expect_object() const {
  if (!j_->is_object()) fail(codes::kWrongType, "expected an object, got " + type_name(*j_));
  return *this;
}

bool Field::has(std::string_view key) const {
  expect_object();
  return j_->find(key) != j_->end();
}

Field Field::required(std::string_view key) const {
  expect_object();
  const auto it = j_->find(key);
  if (it == j_->end()) {
    reject(codes::kMissingField, "missing required field '" + std::string(key) + "'", path_to(key));
  }
  return {*it, path_to(key)};
}

std::optional<Field> Field::optional(std::string_view key) const {
  expect_object();
  const auto it = j_->find(key);
  if (it == j_->end()) return std::nullopt;
  return Field(*it, path_to(key));
}

void Field::allow_only(const std::vector<std::string_view>& allowed, std::string_view what) const {
  if (!j_->is_object()) {
    // A wrong form names the accepted one.
    std::string list;
    for (const auto& a : allowed) {
      if (!list.empty()) list += ", ";
      list += a;
    }
    fail(codes::kWrongType, "expected " + std::string(what) + ": an object with the fields " +
                                list + "; got " + type_name(*j_));
  }
  // Every unknown field, in order (the first is the error's own).
  std::vector<ErrorDetail> unknown;
  for (auto it = j_->begin(); it != j_->end(); ++it) {
    bool known = false;
    for (const auto& a : allowed) {
      if (it.key() == a) {
        known = true;
        break;
      }
    }
    if (!known) {
      std::string list;
      for (const auto& a : allowed) {
        if (!list.empty()) list += ", ";
        list += a;
      }
      unknown.push_back(
          {codes::kUnknownField,
           "unknown field '" + it.key() + "' in " + std::string(what) + "; allowed: " + list,
           path_to(it.key())});
      if (unknown.size() == kMaxErrorDetails) break;
    }
  }
  if (!unknown.empty()) throw ApiError(422, std::move(unknown));
}

void Field::allow_only(std::initializer_list<std::string_view> allowed,
                       std::string_view what) const {
  allow_only(std::vector<std::string_view>(allowed), what);
}

bool Field::one_of(std::string_view a, std::string_view b) const {
  const bool ha = has(a), hb = has(b);
  if (ha && hb) {
    reject(codes::kConflictingFields,
           "give either '" + std::string(a) + "' or '" + std::string(b) + "', not both",
           path_to(b));
  }
  if (!ha && !hb) {
    reject(codes::kMissingField,
           "missing required field '" + std::string(a) + "' (or '" + std::string(b) + "')",
           path_to(a));
  }
  return ha;
}

std::vector<Field> Field::elements(std::size_t min_n, std::size_t max_n,
                                   std::string_view what) const {
  if (!j_->is_array()) fail(codes::kWrongType, "expected an array, got " + type_name(*j_));
  const std::size_t n = j_->size();
  if (n < min_n) {
    fail(codes::kWrongDimension, "expected at least " + std::to_string(min_n) + " " +
                                     std::string(what) + ", got " + std::to_string(n));
  }
  if (n > max_n) {
    fail(codes::kWrongDimension, "expected at most " + std::to_string(max_n) + " " +
                                     std::string(what) + ", got " + std::to_string(n));
  }
  std::vector<Field> out;
  out.reserve(n);
  for (std::size_t i = 0; i < n; ++i) out.emplace_back((*j_)[i], path_to(i));
  return out;
}

double Field::number() const {
  if (!j_->is_number()) fail(codes::kWrongType, "expected a number, got " + type_name(*j_));
  const double v = j_->get<double>();
  if (!std::isfinite(v)) fail(codes::kNotFinite, "numbers must be finite");
  return v;
}

double Field::positive() const {
  const double v = number();
  if (!(v > 0)) fail(codes::kOutOfRange, "must be greater than 0");
  return v;
}

double Field::non_negative() const {
  const double v = number();
  if (!(v >= 0)) fail(codes::kOutOfRange, "must not be negative");
  return v;
}

double Field::number_in(double lo, double hi) const {
  const double v = number();
  if (!(v >= lo && v <= hi)) {
    fail(codes::kOutOfRange, "must be in [" + json(lo).dump() + ", " + json(hi).dump() + "]");
  }
  return v;
}

long long Field::integer(long long lo, long long hi) const {
  const json& j = *j_;
  long long v = 0;
  if (j.is_number_unsigned()) {
    const auto u = j.get<uint64_t>();
    if (u > static_cast<uint64_t>(std::numeric_limits<long long>::max())) {
      fail(codes::kOutOfRange, "must be at most " + std::to_string(hi));
    }
    v = static_cast<long long>(u);
  } else if (j.is_number_integer()) {
    v = j.get<long long>();
  } else if (j.is_number_float()) {
    const double d = j.get<double>();
    // Integral floats (3.0) up to 2^53 are exact integers; anything else is not.
    if (!std::isfinite(d) || d != std::floor(d) || std::fabs(d) > 9007199254740992.0) {
      fail(codes::kNotAnInteger, "expected an integer, got " + j.dump());
    }
    v = static_cast<long long>(d);
  } else {
    fail(codes::kWrongType, "expected an integer, got " + type_name(j));
  }
  if (v < lo || v > hi) {
    // An open end (no bound but the type's) is not printed as a number.
    constexpr long long kMax = std::numeric_limits<long long>::max();
    constexpr long long kMin = std::numeric_limits<long long>::min();
    std::string range;
    if (hi == kMax && lo != kMin) {
      range = ">= " + std::to_string(lo);
    } else if (lo == kMin && hi != kMax) {
      range = "<= " + std::to_string(hi);
    } else {
      range = "in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
    }
    fail(codes::kOutOfRange, "must be an integer " + range);
  }
  return v;
}

int Field::limited(int lo, int limit, std::string_view flag) const {
  const long long v = integer(lo, std::numeric_limits<long long>::max());
  if (v > limit) {
    fail(codes::kLimitExceeded, std::to_string(v) + " exceeds this server's limit of " +
                                    std::to_string(limit) + " (" + std::string(flag) + ")");
  }
  return static_cast<int>(v);
}

uint64_t Field::unsigned64() const {
  const json& j = *j_;
  if (j.is_number_unsigned()) return j.get<uint64_t>();
  if (j.is_number_integer()) {
    const auto v = j.get<long long>();
    if (v < 0) fail(codes::kOutOfRange, "must be an integer in [0, 18446744073709551615]");
    return static_cast<uint64_t>(v);
  }
  if (j.is_number_float()) {
    const double d = j.get<double>();
    if (!std::isfinite(d) || d != std::floor(d) || std::fabs(d) > 9007199254740992.0) {
      fail(codes::kNotAnInteger, "expected an integer, got " + j.dump());
    }
    if (d < 0) fail(codes::kOutOfRange, "must be an integer in [0, 18446744073709551615]");
    return static_cast<uint64_t>(d);
  }
  fail(codes::kWrongType, "expected an integer, got " + type_name(j));
}

bool Field::boolean() const {
  if (!j_->is_boolean()) fail(codes::kWrongType, "expected true or false, got " + type_name(*j_));
  return j_->get<bool>();
}

std::string Field::string(std::size_t max_length) const {
  if (!j_->is_string()) fail(codes::kWrongType, "expected a string, got " + type_name(*j_));
  const auto& s = j_->get_ref<const std::string&>();
  if (s.size() > max_length) {
    fail(codes::kOutOfRange, "at most " + std::to_string(max_length) + " bytes");
  }
  return s;
}

void Collector::keep(const ApiError& e) {
  for (ErrorDetail& d : e.details()) {
    if (problems_.size() >= kMaxErrorDetails) return;
    bool seen = false;
    for (const ErrorDetail& p : problems_) seen = seen || p.path == d.path;
    if (!seen) problems_.push_back(std::move(d));
  }
}

void Collector::finish() const {
  if (!problems_.empty()) throw ApiError(422, problems_);
}

}  // namespace efeplan::api::detail
