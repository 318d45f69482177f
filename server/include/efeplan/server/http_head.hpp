// The front door's view of an HTTP/1.1 request, without sockets or threads:
// the request-head parser, the chunked body decoder, path normalisation, the
// header policy (Host, Origin, Content-Type, the API key) and the canonical
// request handed to cpp-httplib. Everything the server decides about a
// request's head is decided here, once, so that it can be unit-tested and
// fuzzed on its own (tests/server/http_head_test.cpp, tests/fuzz/fuzz_head.cpp).
//
// What reaches cpp-httplib is never the client's bytes but canonical_request():
// the request line with the normalised path, one "Name: value" CRLF line per
// header, the body's exact Content-Length and the de-chunked body. So the
// parser that classified a request (compute or not, which route) and the one
// that routes it cannot disagree: a percent-encoded or dot-segment spelling,
// a head ending in bare LF, or a chunked body means the same thing to both.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace efeplan::server {

struct HeadLimits {
  std::size_t max_head = 64 * 1024;      // request line and headers (431 beyond)
  std::size_t max_request_line = 8192;   // the request line (414 beyond)
  std::size_t max_body = 1 << 20;        // declared or decoded body (413 beyond)
};

// A refusal: the status, the error code of the API's error body, a message,
// and extra response header lines ("Name: value\r\n"...).
struct HeadError {
  int status = 400;
  std::string code;
  std::string message;
  std::string extra_headers;
};

struct RequestHead {
  std::string method;
  std::string target;   // as sent
  std::string path;     // percent-decoded path (without the query)
  std::string query;    // after '?', as sent
  bool has_query = false;
  std::string version;  // "HTTP/1.0" or "HTTP/1.1"
  std::vector<std::pair<std::string, std::string>> headers;  // name, trimmed value
  std::size_t head_size = 0;  // bytes up to and with the empty line that ends the head
  bool has_length = false;
  uint64_t content_length = 0;
  bool chunked = false;
  bool expect_continue = false;

  // The first value of a header (names compare case-insensitively), or null.
  [[nodiscard]] const std::string* header(std::string_view name) const;
  [[nodiscard]] bool has_body() const { return chunked || content_length > 0; }
};

enum class HeadStatus { kIncomplete, kComplete, kError };

struct HeadParse {
  HeadStatus status = HeadStatus::kIncomplete;
  RequestHead head;
  HeadError error;
};

// Parses the request head at the start of `buffer` (empty lines before the
// request line are skipped, RFC 9112 2.2). Lines end in CRLF or a bare LF; a
// CR elsewhere, obs-fold, whitespace before a colon, a name that is not a
// token, control bytes in a value, a malformed request line or an HTTP
// version other than 1.0 and 1.1 are errors (400), as are a Content-Length
// that is not one non-negative integer, two that differ, Content-Length with
// Transfer-Encoding, two Transfer-Encoding, Host or Authorization fields,
// and the names cpp-httplib reserves for the peer's address (REMOTE_ADDR,
// REMOTE_PORT, LOCAL_ADDR, LOCAL_PORT). A transfer coding other than
// chunked is 501; a declared body over max_body 413; a head over max_head
// 431; a request line over max_request_line 414. kIncomplete: more bytes
// are needed (and none of those limits is passed yet).
HeadParse parse_head(std::string_view buffer, const HeadLimits& limits);

// Percent-decodes a path (%XX; a '%' not followed by two hex digits is an
// error: false).
bool decode_path(std::string_view raw, std::string& out);

// A decoded path is canonical when it starts with '/', has no "." or ".."
// segment, no empty segment but a trailing one ("/a//b" is not canonical,
// "/a/" is), and no control byte or NUL.
bool is_canonical_path(std::string_view decoded);

// The path as sent to cpp-httplib: percent-encodes '%', '?', '#', space,
// control bytes and bytes from DEL up, so that cpp-httplib's decoding gives
// `decoded` back (and the result is a valid request target).
std::string encode_path(std::string_view decoded);

// "/v1" or under "/v1/".
bool is_v1_path(std::string_view decoded);

// An incremental decoder of a chunked body (RFC 9112 7.1): chunk extensions
// and trailer fields are read and dropped.
class ChunkedBody {
 public:
  enum class Status { kNeedMore, kDone, kError, kTooLarge };
  // Decodes from in[pos...], advancing pos over what it used and appending
  // the data to `body`; kTooLarge once the body would pass `max_body`.
  Status feed(std::string_view in, std::size_t& pos, std::string& body, std::size_t max_body);
  [[nodiscard]] const std::string& error() const { return error_; }
  void reset() { *this = ChunkedBody(); }

 private:
  enum class State { kSize, kData, kDataEnd, kTrailer, kDone };
  State state_ = State::kSize;
  uint64_t left_ = 0;          // bytes of the current chunk still to come
  std::size_t trailer_bytes_ = 0;
  std::string error_;
};

// Who may talk to the server, from the request head.
struct HeaderPolicy {
  std::string api_key;  // empty: no key
  // Host names (lowercase, without port) served besides IP literals,
  // "localhost" and names under ".localhost"; "*" serves any.
  std::vector<std::string> allowed_hosts;
  // Origins ("scheme://host[:port]", lowercase) that may send requests
  // besides the server's own (an Origin whose host[:port] is the Host
  // header's); "*" allows any.
  std::vector<std::string> allowed_origins;
  std::size_t max_body = 1 << 20;
};

// The checks on a complete head, in order: Host (421 unknown_host), Origin
// (403 forbidden_origin), the API key on /v1 paths (401 unauthorized), a
// path that is not canonical (404 not_found; 400 for malformed
// percent-encoding or a target that is not a path), the declared body's
// size (413 body_too_large) and a body's Content-Type (415
// unsupported_media_type: bodies are application/json). `decoded` is set to
// the decoded path. nullopt: the request may go on.
std::optional<HeadError> check_head(const RequestHead& head, const HeaderPolicy& policy,
                                    std::string& decoded);

// The request as cpp-httplib is given it (see the top of this file).
std::string canonical_request(const RequestHead& head, std::string_view decoded_path,
                              std::string_view body);

// Constant-time (in the length of `expected`) string comparison.
bool constant_time_equal(std::string_view given, std::string_view expected);

}  // namespace efeplan::server
