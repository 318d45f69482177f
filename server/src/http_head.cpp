// Request heads, chunked bodies, paths and the header policy (see
// http_head.hpp).
#include "efeplan/server/http_head.hpp"

#include <algorithm>
#include <charconv>

namespace efeplan::server {

namespace {

char lower(char c) { return (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : c; }

bool iequals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (lower(a[i]) != lower(b[i])) return false;
  }
  return true;
}

std::string lowercase(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = lower(c);
  return out;
}

// RFC 9110 5.6.2 tchar.
bool is_tchar(char c) {
  if ((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9')) return true;
  switch (c) {
    case '!': case '#': case '$': case '%': case '&': case '\'': case '*': case '+':
    case '-': case '.': case '^': case '_': case '`': case '|': case '~':
      return true;
    default:
      return false;
  }
}

bool is_token(std::string_view s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), is_tchar);
}

std::string_view trim_ows(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

HeadParse fail(int status, std::string code, std::string message) {
  HeadParse p;
  p.status = HeadStatus::kError;
  p.error.status = status;
  p.error.code = std::move(code);
  p.error.message = std::move(message);
  return p;
}

// A short, printable excerpt of client text for an error message.
std::string excerpt(std::string_view s) {
  std::string out;
  for (char c : s.substr(0, 40)) {
    const auto u = static_cast<unsigned char>(c);
    out += (u < 0x20 || u >= 0x7f || c == '"' || c == '\\') ? '?' : c;
  }
  return out;
}

bool is_reserved_header(std::string_view name) {
  return iequals(name, "REMOTE_ADDR") || iequals(name, "REMOTE_PORT") ||
         iequals(name, "LOCAL_ADDR") || iequals(name, "LOCAL_PORT");
}

// One line of `buf` from `pos`: its text without the terminator, and the
// position after it; nullopt when no LF has arrived yet.
struct Line {
  std::string_view text;
  std::size_t next = 0;
};
std::optional<Line> next_line(std::string_view buf, std::size_t pos) {
  const std::size_t lf = buf.find('\n', pos);
  if (lf == std::string_view::npos) return std::nullopt;
  std::size_t end = lf;
  if (end > pos && buf[end - 1] == '\r') --end;
  return Line{buf.substr(pos, end - pos), lf + 1};
}

bool is_ipv4_literal(std::string_view h) {
  int parts = 0;
  std::size_t i = 0;
  while (i <= h.size()) {
    const std::size_t dot = std::min(h.find('.', i), h.size());
    const std::string_view part = h.substr(i, dot - i);
    if (part.empty() || part.size() > 3 ||
        !std::all_of(part.begin(), part.end(), [](char c) { return c >= '0' && c <= '9'; })) {
      return false;
    }
    if (std::stoi(std::string(part)) > 255) return false;
    ++parts;
    i = dot + 1;
  }
  return parts == 4;
}

// The host of a Host header value, lowercase and without port or a final
// dot; nullopt when the value is not host[:port].
std::optional<std::string> host_name(std::string_view value) {
  if (value.empty()) return std::nullopt;
  std::string_view host = value;
  std::string_view port;
  if (host.front() == '[') {
    const std::size_t close = host.find(']');
    if (close == std::string_view::npos) return std::nullopt;
    port = host.substr(close + 1);
    host = host.substr(0, close + 1);
    if (!port.empty() && port.front() != ':') return std::nullopt;
    if (!port.empty()) port.remove_prefix(1);
    for (char c : host.substr(1, host.size() - 2)) {
      if (!(hex_value(c) >= 0 || c == ':' || c == '.')) return std::nullopt;
    }
  } else {
    const std::size_t colon = host.rfind(':');
    if (colon != std::string_view::npos) {
      port = host.substr(colon + 1);
      host = host.substr(0, colon);
    }
    if (host.empty()) return std::nullopt;
    for (char c : host) {
      const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                      c == '-' || c == '.' || c == '_';
      if (!ok) return std::nullopt;
    }
  }
  if (port.size() > 5 ||
      !std::all_of(port.begin(), port.end(), [](char c) { return c >= '0' && c <= '9'; })) {
    return std::nullopt;
  }
  std::string out = lowercase(host);
  if (out.size() > 1 && out.back() == '.') out.pop_back();
  return out;
}

bool host_allowed(std::string_view value, const HeaderPolicy& policy) {
  const auto name = host_name(value);
  if (!name) return false;
  for (const std::string& h : policy.allowed_hosts) {
    if (h == "*" || h == *name) return true;
  }
  // An IP literal cannot be rebound: a page that reaches the server by its
  // address was served from that address.
  if (name->front() == '[' || is_ipv4_literal(*name)) return true;
  const std::string_view n = *name;
  constexpr std::string_view kLocal = "localhost";
  return n == kLocal ||
         (n.size() > kLocal.size() + 1 && n.substr(n.size() - kLocal.size() - 1) == ".localhost");
}

bool origin_allowed(std::string_view origin, const std::string* host, const HeaderPolicy& policy) {
  const std::string o = lowercase(origin);
  for (const std::string& a : policy.allowed_origins) {
    if (a == "*" || a == o) return true;
  }
  if (o == "null") return false;  // a sandboxed frame or a file: page
  const std::size_t scheme_end = o.find("://");
  if (scheme_end == std::string::npos || host == nullptr) return false;
  const std::string authority = o.substr(scheme_end + 3);
  return !authority.empty() && authority == lowercase(*host);
}

}  // namespace

const std::string* RequestHead::header(std::string_view name) const {
  for (const auto& [n, v] : headers) {
    if (iequals(n, name)) return &v;
  }
  return nullptr;
}

HeadParse parse_head(std::string_view buf, const HeadLimits& limits) {
  std::size_t pos = 0;
  // Empty lines before the request line (a client's CRLF after a body).
  while (pos < buf.size() && (buf[pos] == '\r' || buf[pos] == '\n')) {
    if (buf[pos] == '\r' && pos + 1 < buf.size() && buf[pos + 1] != '\n') {
      return fail(400, "bad_request", "a bare CR before the request line");
    }
    ++pos;
    if (pos > 64) return fail(400, "bad_request", "too many empty lines before the request line");
  }
  const auto line = next_line(buf, pos);
  if (!line) {
    if (buf.size() - pos > limits.max_request_line) {
      return fail(414, "uri_too_long",
                  "the request line is over " + std::to_string(limits.max_request_line) + " bytes");
    }
    return {};
  }
  if (line->text.size() > limits.max_request_line) {
    return fail(414, "uri_too_long",
                "the request line is over " + std::to_string(limits.max_request_line) + " bytes");
  }
  // The head's end, before anything else: its size is checked first.
  std::size_t scan = line->next;
  std::size_t head_end = std::string_view::npos;
  for (;;) {
    const auto l = next_line(buf, scan);
    if (!l) break;
    if (l->text.empty()) {
      head_end = l->next;
      break;
    }
    scan = l->next;
    if (scan > limits.max_head) break;
  }
  if (head_end == std::string_view::npos) {
    if (buf.size() > limits.max_head) {
      return fail(431, "header_too_large",
                  "the request line and headers are over " + std::to_string(limits.max_head) +
                      " bytes");
    }
    return {};
  }
  if (head_end > limits.max_head) {
    return fail(431, "header_too_large",
                "the request line and headers are over " + std::to_string(limits.max_head) +
                    " bytes");
  }

  HeadParse p;
  RequestHead& h = p.head;
  h.head_size = head_end;

  // METHOD SP target SP HTTP/1.x
  const std::string_view rl = line->text;
  const std::size_t sp1 = rl.find(' ');
  const std::size_t sp2 = sp1 == std::string_view::npos ? sp1 : rl.find(' ', sp1 + 1);
  if (sp1 == std::string_view::npos || sp2 == std::string_view::npos ||
      rl.find(' ', sp2 + 1) != std::string_view::npos) {
    return fail(400, "bad_request", "the request line must be 'METHOD target HTTP/1.1'");
  }
  const std::string_view method = rl.substr(0, sp1);
  const std::string_view target = rl.substr(sp1 + 1, sp2 - sp1 - 1);
  const std::string_view version = rl.substr(sp2 + 1);
  if (!is_token(method) || method.size() > 32) {
    return fail(400, "bad_request", "the request method is not a token of at most 32 characters");
  }
  if (target.empty()) return fail(400, "bad_request", "the request target is empty");
  for (char c : target) {
    const auto u = static_cast<unsigned char>(c);
    if (u <= 0x20 || u >= 0x7f) {
      return fail(400, "bad_request",
                  "the request target has a byte that must be percent-encoded");
    }
  }
  if (version != "HTTP/1.1" && version != "HTTP/1.0") {
    return fail(400, "bad_request", "only HTTP/1.1 and HTTP/1.0 are served");
  }
  h.method = std::string(method);
  h.target = std::string(target);
  h.version = std::string(version);
  const std::size_t q = target.find('?');
  const std::string_view raw_path = target.substr(0, q);
  if (q != std::string_view::npos) {
    h.has_query = true;
    h.query = std::string(target.substr(q + 1));
  }
  if (target.find('#') != std::string_view::npos) {
    return fail(400, "bad_request", "the request target must not have a fragment ('#')");
  }
  if (!decode_path(raw_path, h.path)) h.path.clear();  // check_head reports it

  // Header fields.
  int hosts = 0, authorizations = 0, codings = 0;
  bool other_coding = false;
  std::size_t at = line->next;
  while (at < head_end) {
    const auto l = next_line(buf, at);
    if (!l || l->text.empty()) break;
    at = l->next;
    const std::string_view f = l->text;
    if (f.front() == ' ' || f.front() == '\t') {
      return fail(400, "invalid_header", "folded header lines (obs-fold) are not accepted");
    }
    const std::size_t colon = f.find(':');
    if (colon == std::string_view::npos) {
      return fail(400, "invalid_header", "a header line without ':' ('" + excerpt(f) + "')");
    }
    const std::string_view name = f.substr(0, colon);
    if (!is_token(name)) {
      return fail(400, "invalid_header",
                  "the header name '" + excerpt(name) + "' is not a token (no spaces before ':')");
    }
    const std::string_view value = trim_ows(f.substr(colon + 1));
    for (char c : value) {
      const auto u = static_cast<unsigned char>(c);
      if ((u < 0x20 && c != '\t') || u == 0x7f) {
        return fail(400, "invalid_header",
                    "the value of header '" + excerpt(name) + "' has a control character");
      }
    }
    if (is_reserved_header(name)) {
      return fail(400, "invalid_header",
                  "the request header '" + excerpt(name) + "' is reserved for the server");
    }
    if ((iequals(name, "Host") && ++hosts > 1) ||
        (iequals(name, "Authorization") && ++authorizations > 1)) {
      return fail(400, "invalid_header",
                  "the request header '" + excerpt(name) + "' is given more than once");
    }
    if (iequals(name, "Content-Length")) {
      uint64_t v = 0;
      const auto [ptr, ec] = std::from_chars(value.data(), value.data() + value.size(), v);
      if (value.empty() || ec != std::errc() || ptr != value.data() + value.size() ||
          (h.has_length && v != h.content_length)) {
        return fail(400, "invalid_header", "Content-Length must be one non-negative integer");
      }
      h.has_length = true;
      h.content_length = v;
      continue;  // canonical_request writes its own
    }
    if (iequals(name, "Transfer-Encoding")) {
      ++codings;
      if (iequals(value, "chunked")) {
        h.chunked = true;
      } else {
        other_coding = true;
      }
      continue;
    }
    if (iequals(name, "Expect")) {
      if (iequals(value, "100-continue")) h.expect_continue = true;
      continue;  // the front door answers it
    }
    h.headers.emplace_back(std::string(name), std::string(value));
  }
  if (other_coding) {
    return fail(501, "unsupported_transfer_encoding", "only the chunked transfer coding is supported");
  }
  if (codings > 1) {
    return fail(400, "invalid_header", "the request header 'Transfer-Encoding' is given more than once");
  }
  if (h.chunked && h.has_length) {
    return fail(400, "invalid_header",
                "a request must not have both Content-Length and Transfer-Encoding");
  }
  if (h.has_length && h.content_length > limits.max_body) {
    return fail(413, "body_too_large",
                "the request body is over the limit of " + std::to_string(limits.max_body) +
                    " bytes (--max-body)");
  }
  p.status = HeadStatus::kComplete;
  return p;
}

bool decode_path(std::string_view raw, std::string& out) {
  out.clear();
  out.reserve(raw.size());
  for (std::size_t i = 0; i < raw.size(); ++i) {
    if (raw[i] != '%') {
      out += raw[i];
      continue;
    }
    if (i + 2 >= raw.size()) return false;
    const int hi = hex_value(raw[i + 1]);
    const int lo = hex_value(raw[i + 2]);
    if (hi < 0 || lo < 0) return false;
    out += static_cast<char>(hi * 16 + lo);
    i += 2;
  }
  return true;
}

bool is_canonical_path(std::string_view p) {
  if (p.empty() || p.front() != '/') return false;
  for (char c : p) {
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x20 || u == 0x7f) return false;
  }
  std::size_t i = 1;
  while (i <= p.size()) {
    const std::size_t slash = std::min(p.find('/', i), p.size());
    const std::string_view seg = p.substr(i, slash - i);
    if (seg == "." || seg == "..") return false;
    if (seg.empty() && slash != p.size()) return false;  // "//" inside
    i = slash + 1;
  }
  return true;
}

std::string encode_path(std::string_view decoded) {
  static constexpr char kHex[] = "0123456789ABCDEF";
  std::string out;
  out.reserve(decoded.size() + 8);
  for (char c : decoded) {
    const auto u = static_cast<unsigned char>(c);
    if (c == '%' || c == '?' || c == '#' || u <= 0x20 || u >= 0x7f) {
      out += '%';
      out += kHex[u >> 4];
      out += kHex[u & 15];
    } else {
      out += c;
    }
  }
  return out;
}

bool is_v1_path(std::string_view p) { return p == "/v1" || p.rfind("/v1/", 0) == 0; }

ChunkedBody::Status ChunkedBody::feed(std::string_view in, std::size_t& pos, std::string& body,
                                      std::size_t max_body) {
  constexpr std::size_t kMaxLine = 4096;
  for (;;) {
    switch (state_) {
      case State::kDone:
        return Status::kDone;
      case State::kSize: {
        const auto l = next_line(in, pos);
        if (!l) {
          if (in.size() - pos > kMaxLine) {
            error_ = "a chunk-size line is over 4096 bytes";
            return Status::kError;
          }
          return Status::kNeedMore;
        }
        std::string_view size = l->text;
        const std::size_t semi = size.find(';');  // chunk extensions: dropped
        size = trim_ows(size.substr(0, semi));
        uint64_t n = 0;
        const auto [ptr, ec] = std::from_chars(size.data(), size.data() + size.size(), n, 16);
        if (size.empty() || ec != std::errc() || ptr != size.data() + size.size()) {
          error_ = "a chunk size is not a hexadecimal number";
          return Status::kError;
        }
        pos = l->next;
        if (n > max_body || body.size() + n > max_body) return Status::kTooLarge;
        left_ = n;
        state_ = n == 0 ? State::kTrailer : State::kData;
        break;
      }
      case State::kData: {
        const std::size_t avail = in.size() - pos;
        const std::size_t take = static_cast<std::size_t>(std::min<uint64_t>(left_, avail));
        body.append(in.data() + pos, take);
        pos += take;
        left_ -= take;
        if (left_ > 0) return Status::kNeedMore;
        state_ = State::kDataEnd;
        break;
      }
      case State::kDataEnd: {
        if (in.size() - pos < 1) return Status::kNeedMore;
        if (in[pos] == '\n') {
          pos += 1;
        } else if (in[pos] == '\r') {
          if (in.size() - pos < 2) return Status::kNeedMore;
          if (in[pos + 1] != '\n') {
            error_ = "a chunk's data is not followed by CRLF";
            return Status::kError;
          }
          pos += 2;
        } else {
          error_ = "a chunk's data is longer than its size";
          return Status::kError;
        }
        state_ = State::kSize;
        break;
      }
      case State::kTrailer: {
        const auto l = next_line(in, pos);
        if (!l) {
          if (in.size() - pos > kMaxLine) {
            error_ = "a trailer line is over 4096 bytes";
            return Status::kError;
          }
          return Status::kNeedMore;
        }
        trailer_bytes_ += l->next - pos;
        pos = l->next;
        if (l->text.empty()) {
          state_ = State::kDone;
          return Status::kDone;
        }
        if (trailer_bytes_ > 64 * 1024) {
          error_ = "the trailer fields are over 64 KiB";
          return Status::kError;
        }
        break;
      }
    }
  }
}

bool constant_time_equal(std::string_view given, std::string_view expected) {
  unsigned diff = given.size() == expected.size() ? 0U : 1U;
  for (std::size_t i = 0; i < expected.size(); ++i) {
    const char g = i < given.size() ? given[i] : '\0';
    diff |= static_cast<unsigned>(static_cast<unsigned char>(g) ^
                                  static_cast<unsigned char>(expected[i]));
  }
  return diff == 0;
}

std::optional<HeadError> check_head(const RequestHead& head, const HeaderPolicy& policy,
                                    std::string& decoded) {
  const std::string* host = head.header("Host");
  if (host != nullptr && !host_allowed(*host, policy)) {
    return HeadError{421, "unknown_host",
                     "this server does not serve the host '" + excerpt(*host) +
                         "'; an operator allows it with --allowed-hosts",
                     ""};
  }
  if (const std::string* origin = head.header("Origin");
      origin != nullptr && !origin_allowed(*origin, host, policy)) {
    return HeadError{403, "forbidden_origin",
                     "requests from the origin '" + excerpt(*origin) +
                         "' are refused; an operator allows it with --allowed-origins",
                     ""};
  }
  std::string_view raw_path = std::string_view(head.target).substr(0, head.target.find('?'));
  if (raw_path.empty() || raw_path.front() != '/') {
    return HeadError{400, "bad_request", "the request target must be a path starting with '/'",
                     ""};
  }
  if (!decode_path(raw_path, decoded)) {
    return HeadError{400, "bad_request",
                     "the request path has a '%' that is not followed by two hex digits", ""};
  }
  if (!policy.api_key.empty() && is_v1_path(decoded)) {
    const std::string* auth = head.header("Authorization");
    const bool ok =
        auth != nullptr && constant_time_equal(*auth, "Bearer " + policy.api_key);
    if (!ok) {
      return HeadError{401, "unauthorized",
                       "this server needs 'Authorization: Bearer <key>' on /v1/ requests",
                       "WWW-Authenticate: Bearer realm=\"efeplan\"\r\n"};
    }
  }
  if (!is_canonical_path(decoded)) {
    return HeadError{404, "not_found",
                     "no such route or file: the path has a '.' or '..' segment, an empty "
                     "segment ('//') or a control character",
                     ""};
  }
  if (head.has_length && head.content_length > policy.max_body) {
    return HeadError{413, "body_too_large",
                     "the request body is over the limit of " + std::to_string(policy.max_body) +
                         " bytes (--max-body)",
                     ""};
  }
  if (head.has_body()) {
    const std::string* type = head.header("Content-Type");
    std::string media;
    if (type != nullptr) media = lowercase(trim_ows(std::string_view(*type).substr(0, type->find(';'))));
    if (media != "application/json") {
      return HeadError{415, "unsupported_media_type",
                       "request bodies must be JSON with 'Content-Type: application/json' (got " +
                           (type == nullptr ? std::string("none") : "'" + excerpt(*type) + "'") +
                           ")",
                       ""};
    }
  }
  return std::nullopt;
}

std::string canonical_request(const RequestHead& head, std::string_view decoded_path,
                              std::string_view body) {
  std::string out;
  out.reserve(256 + body.size());
  out += head.method;
  out += ' ';
  out += encode_path(decoded_path);
  if (head.has_query) {
    out += '?';
    out += head.query;
  }
  out += ' ';
  out += head.version;
  out += "\r\n";
  for (const auto& [name, value] : head.headers) {
    out += name;
    out += ": ";
    out += value;
    out += "\r\n";
  }
  out += "Content-Length: ";
  out += std::to_string(body.size());
  out += "\r\n\r\n";
  out += body;
  return out;
}

}  // namespace efeplan::server
