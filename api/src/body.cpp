// Untrusted body text -> JSON, and JSON -> response text.
//
// parse_body first scans the text iteratively for its nesting depth, so that
// nothing recursive (nlohmann's dump, copy or comparison) ever sees a
// document deeper than Limits::max_depth, and for strings longer than any
// field takes (lexing a megabyte string costs tens of milliseconds). It then
// parses with a SAX handler that builds the document while tracking the JSON
// pointer of the value being read, so that a number beyond the range of a
// double (1e400), or a repeated key, is reported with the pointer to where it
// stands. The handler also bounds the size of the document it builds
// (entries per array or object, values in all; detail::body_bounds): a body
// of a million numbers where a request takes two is refused after the first
// thousand, before the cost of building and freeing a million JSON values is
// paid.
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "efeplan/api/api.hpp"
#include "field.hpp"

namespace efeplan::api {

ApiError::ApiError(int status, std::vector<ErrorDetail> problems)
    : ApiError(status, problems.empty() ? std::string("invalid_value") : problems.front().code,
               problems.empty() ? std::string("the request is invalid") : problems.front().message,
               problems.empty() ? std::string() : problems.front().path) {
  if (problems.size() > kMaxErrorDetails) problems.resize(kMaxErrorDetails);
  details_ = std::move(problems);
}

std::vector<ErrorDetail> ApiError::details() const {
  if (!details_.empty()) return details_;
  return {ErrorDetail{code_, std::string(what()), path_}};
}

json ApiError::to_json() const {
  json e = json::object();
  e["code"] = code_;
  e["message"] = std::string(what());
  if (!path_.empty()) e["path"] = path_;
  if (status_ == 422) {
    json list = json::array();
    for (const ErrorDetail& d : details()) {
      json one = json::object();
      one["code"] = d.code;
      one["message"] = d.message;
      if (!d.path.empty()) one["path"] = d.path;
      list.push_back(std::move(one));
    }
    e["details"] = std::move(list);
  }
  json out = json::object();
  out["error"] = std::move(e);
  return out;
}

namespace {

struct Shape {
  int deepest = 0;           // deepest nesting of arrays and objects
  bool long_string = false;  // a string or key longer than the bound
};

// The nesting depth of the text outside strings, and whether a string is
// longer than `max_string` bytes; stops (and returns) as soon as `limit` is
// exceeded or such a string is found. Malformed text is scanned all the same:
// the parser reports it afterwards.
Shape scan_shape(std::string_view text, int limit, std::size_t max_string) {
  int depth = 0;
  Shape shape;
  bool in_string = false, escaped = false;
  std::size_t length = 0;
  for (const char c : text) {
    if (in_string) {
      if (escaped) {
        escaped = false;
      } else if (c == '\\') {
        escaped = true;
      } else if (c == '"') {
        in_string = false;
        continue;
      }
      if (++length > max_string) {  // the string's bytes as written
        shape.long_string = true;
        return shape;
      }
      continue;
    }
    switch (c) {
      case '"':
        in_string = true;
        length = 0;
        break;
      case '[':
      case '{':
        if (++depth > shape.deepest) {
          shape.deepest = depth;
          if (shape.deepest > limit) return shape;
        }
        break;
      case ']':
      case '}':
        if (depth > 0) --depth;
        break;
      default:
        break;
    }
  }
  return shape;
}

// Builds the document like nlohmann's own DOM parser, and knows the pointer of
// the value it is about to receive.
class Builder {
 public:
  // No array of any request has more than `max_elements` entries (the
  // longest are filter steps and control sequences, bounded by --max-steps
  // and --max-horizon), no object that many fields, and no request more
  // than `max_values` values.
  Builder(std::size_t max_elements, std::size_t max_values)
      : max_elements_(max_elements), max_values_(max_values) {}

  using number_integer_t = json::number_integer_t;
  using number_unsigned_t = json::number_unsigned_t;
  using number_float_t = json::number_float_t;
  using string_t = json::string_t;
  using binary_t = json::binary_t;

  json root;

  // The first error, if any: status, code, message, path.
  bool failed = false;
  int status = 0;
  std::string code, message, path;

  bool null() { return put(json(nullptr)); }
  bool boolean(bool v) { return put(json(v)); }
  bool number_integer(number_integer_t v) { return put(json(v)); }
  bool number_unsigned(number_unsigned_t v) { return put(json(v)); }
  bool number_float(number_float_t v, const string_t& /*text*/) { return put(json(v)); }
  bool string(string_t& v) { return put(json(std::move(v))); }
  bool binary(binary_t& v) { return put(json::binary(std::move(v))); }

  bool start_object(std::size_t /*elements*/) { return open(json::object()); }
  bool start_array(std::size_t /*elements*/) { return open(json::array()); }
  bool end_object() { return close(); }
  bool end_array() { return close(); }

  bool key(string_t& k) {
    auto& obj = stack_.back()->get_ref<json::object_t&>();
    if (obj.size() >= max_elements_) {
      return error(422, api::detail::codes::kLimitExceeded,
                   "the object has more than " + std::to_string(max_elements_) +
                       " fields; no object of a request has that many",
                   paths_.back());
    }
    key_ = k;
    if (obj.find(k) != obj.end()) {
      return error(422, api::detail::codes::kDuplicateField,
                   "field '" + k + "' appears more than once", child_path());
    }
    slot_ = &obj[k];
    return true;
  }

  bool parse_error(std::size_t position, const std::string& /*token*/,
                   const nlohmann::detail::exception& ex) {
    if (ex.id == 406) {  // out_of_range: number overflow
      return error(422, api::detail::codes::kNumberOutOfRange,
                   "number is out of the range of a double (about 1.8e308)", child_path());
    }
    std::string detail = ex.what();
    // nlohmann's messages start with "[json.exception.parse_error.101] ".
    if (const auto p = detail.find("] "); p != std::string::npos) detail = detail.substr(p + 2);
    return error(400, api::detail::codes::kInvalidJson,
                 "the body is not valid JSON (byte " + std::to_string(position) + "): " + detail,
                 "");
  }

 private:
  std::string child_path() const {
    if (stack_.empty()) return "";
    const json* top = stack_.back();
    if (top->is_array()) return paths_.back() + "/" + std::to_string(top->size());
    return paths_.back() + "/" + api::detail::escape_pointer_token(key_);
  }

  // Where the value goes, or nullptr (and the error recorded) when the
  // document would grow past its bounds.
  json* place(json&& v) {
    if (++values_ > max_values_) {
      error(422, api::detail::codes::kLimitExceeded,
            "the body has more than " + std::to_string(max_values_) +
                " values; no request needs that many",
            child_path());
      return nullptr;
    }
    if (stack_.empty()) {
      root = std::move(v);
      return &root;
    }
    json* top = stack_.back();
    if (top->is_array()) {
      auto& arr = top->get_ref<json::array_t&>();
      if (arr.size() >= max_elements_) {
        error(422, api::detail::codes::kLimitExceeded,
              "the array has more than " + std::to_string(max_elements_) +
                  " entries; no field of a request takes that many",
              paths_.back());
        return nullptr;
      }
      arr.push_back(std::move(v));
      return &arr.back();
    }
    *slot_ = std::move(v);
    return slot_;
  }

  bool put(json&& v) { return place(std::move(v)) != nullptr; }

  bool open(json&& container) {
    std::string p = child_path();
    json* j = place(std::move(container));
    if (j == nullptr) return false;
    stack_.push_back(j);
    paths_.push_back(std::move(p));
    return true;
  }

  bool close() {
    stack_.pop_back();
    paths_.pop_back();
    return true;
  }

  bool error(int st, const char* c, std::string msg, std::string p) {
    if (!failed) {
      failed = true;
      status = st;
      code = c;
      message = std::move(msg);
      path = std::move(p);
    }
    return false;
  }

  std::vector<json*> stack_;
  std::vector<std::string> paths_;
  std::string key_;
  json* slot_ = nullptr;
  std::size_t max_elements_;
  std::size_t max_values_;
  std::size_t values_ = 0;
};

}  // namespace

json parse_body(std::string_view body, const Limits& limits) {
  if (body.size() > limits.max_body) {
    throw ApiError(413, detail::codes::kBodyTooLarge,
                   "the body has " + std::to_string(body.size()) + " bytes; the limit is " +
                       std::to_string(limits.max_body));
  }
  const detail::BodyBounds bounds = detail::body_bounds(limits);
  const Shape shape = scan_shape(body, limits.max_depth, bounds.string_bytes);
  if (shape.deepest > limits.max_depth) {
    throw ApiError(400, detail::codes::kTooDeep,
                   "the body nests arrays or objects deeper than " +
                       std::to_string(limits.max_depth) + " levels");
  }
  if (shape.long_string) {
    throw ApiError(422, detail::codes::kLimitExceeded,
                   "the body has a string longer than " + std::to_string(bounds.string_bytes) +
                       " bytes; no field of a request takes that many");
  }
  Builder builder(bounds.entries, bounds.values);
  const bool ok = json::sax_parse(body.data(), body.data() + body.size(), &builder,
                                  json::input_format_t::json, /*strict=*/true);
  if (builder.failed) {
    throw ApiError(builder.status, builder.code, builder.message, builder.path);
  }
  if (!ok) {
    throw ApiError(400, detail::codes::kInvalidJson, "the body is not valid JSON");
  }
  if (!builder.root.is_object()) {
    throw ApiError(400, detail::codes::kNotAnObject,
                   "the body must be a JSON object, got " + detail::type_name(builder.root));
  }
  return std::move(builder.root);
}

namespace detail {

BodyBounds body_bounds(const Limits& limits) {
  // Generous: a request at every configured limit stays well below them (a
  // filter request of max_steps steps has 7 values a step; no string of a
  // request, names and enum values, comes near 64 KiB).
  const std::size_t longest = std::max<std::size_t>(
      {1024, static_cast<std::size_t>(std::max(limits.max_steps, 0)),
       static_cast<std::size_t>(std::max(limits.max_horizon, 0))});
  return {longest, 16 * longest, 65536};
}

// Whether any number in j is NaN or infinite; iterative.
bool has_non_finite(const json& root) {
  std::vector<const json*> pending{&root};
  while (!pending.empty()) {
    const json* j = pending.back();
    pending.pop_back();
    if (j->is_number_float()) {
      if (!std::isfinite(j->get<double>())) return true;
    } else if (j->is_array() || j->is_object()) {
      for (const auto& e : *j) pending.push_back(&e);
    }
  }
  return false;
}

}  // namespace detail

namespace {

// The pointer of the first non-finite number (after detail::has_non_finite).
std::string non_finite_path(const json& root) {
  std::vector<std::pair<const json*, std::string>> pending{{&root, ""}};
  while (!pending.empty()) {
    auto [j, path] = std::move(pending.back());
    pending.pop_back();
    if (j->is_number_float() && !std::isfinite(j->get<double>())) return path;
    if (j->is_array()) {
      for (std::size_t i = 0; i < j->size(); ++i)
        pending.emplace_back(&(*j)[i], path + "/" + std::to_string(i));
    } else if (j->is_object()) {
      for (auto e = j->begin(); e != j->end(); ++e) {
        pending.emplace_back(&e.value(), path + "/" + detail::escape_pointer_token(e.key()));
      }
    }
  }
  return "";
}

}  // namespace

std::string dump(const json& response) {
  if (detail::has_non_finite(response)) {
    throw std::logic_error("non-finite number in a response at '" + non_finite_path(response) +
                           "'");
  }
  return response.dump(-1, ' ', false, json::error_handler_t::replace);
}

}  // namespace efeplan::api
