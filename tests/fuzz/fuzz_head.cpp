// fuzz_head: untrusted bytes through the front door's request-head parser,
// header policy and chunked decoder (server/include/efeplan/server/
// http_head.hpp), as the reactor runs them on what a client sends.
//
// Input: the raw bytes of a connection (head, then body or more requests).
//
// Invariants checked:
//  - parse_head never reads past its input: a complete head is no longer
//    than the input; an error has a status among 400, 413, 414, 431 and
//    501 and a code and message; a prefix of a complete head is incomplete
//    (the parser does not decide on bytes it has not seen);
//  - a complete head has a token method, HTTP/1.0 or 1.1, and a declared
//    body within the limit;
//  - check_head either refuses with one of its documented statuses (400,
//    401, 403, 404, 413, 415, 421) or passes a decoded path that is
//    canonical;
//  - for a head that passes, the chunked or Content-Length body is read as
//    the reactor reads it (within the limit), and canonical_request() parses
//    back to the same method, path and query, a Content-Length equal to the
//    body's size, and exactly its own length: what cpp-httplib is given is
//    the request the front door classified;
//  - encode_path() of the decoded path decodes back to it.
#include <cstdint>
#include <cstdio>
#include <string>
#include <string_view>

#include "efeplan/server/front_door.hpp"
#include "efeplan/server/http_head.hpp"
#include "fuzz_support.hpp"

namespace {

using efeplan_fuzz::expect;
namespace srv = efeplan::server;

bool one_of(int v, std::initializer_list<int> set) {
  for (int s : set) {
    if (v == s) return true;
  }
  return false;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view in(reinterpret_cast<const char*>(data), size);
  srv::HeadLimits limits;
  limits.max_head = 2048;
  limits.max_request_line = 512;
  limits.max_body = 1024;
  const srv::HeadParse p = srv::parse_head(in, limits);
  if (p.status == srv::HeadStatus::kIncomplete) return 0;
  if (p.status == srv::HeadStatus::kError) {
    expect(one_of(p.error.status, {400, 413, 414, 431, 501}),
           "parse_head error status " + std::to_string(p.error.status));
    expect(!p.error.code.empty() && !p.error.message.empty(), "an error without code or message");
    return 0;
  }
  const srv::RequestHead& h = p.head;
  expect(h.head_size > 0 && h.head_size <= in.size(), "head_size beyond the input");
  expect(!h.method.empty() && h.method.size() <= 32, "a method out of bounds");
  expect(h.version == "HTTP/1.1" || h.version == "HTTP/1.0", "a version that is not 1.0 or 1.1");
  expect(h.content_length <= limits.max_body, "a declared body over the limit passed");
  expect(!(h.chunked && h.has_length), "chunked and Content-Length both passed");
  for (const std::size_t cut : {h.head_size - 1, h.head_size / 2}) {
    const srv::HeadParse q = srv::parse_head(in.substr(0, cut), limits);
    expect(q.status != srv::HeadStatus::kComplete,
           "a prefix of " + std::to_string(cut) + " bytes of a head was complete");
  }

  srv::HeaderPolicy policy;
  policy.api_key = "k";
  policy.max_body = limits.max_body;
  policy.allowed_hosts = {"efeplan.example"};
  std::string decoded;
  if (const auto e = srv::check_head(h, policy, decoded)) {
    expect(one_of(e->status, {400, 401, 403, 404, 413, 415, 421}),
           "check_head status " + std::to_string(e->status));
    return 0;
  }
  expect(srv::is_canonical_path(decoded), "a non-canonical path passed check_head");
  std::string back;
  expect(srv::decode_path(srv::encode_path(decoded), back) && back == decoded,
         "encode_path does not round-trip");

  // The body, as the reactor reads it.
  std::string body;
  const std::string_view rest = in.substr(h.head_size);
  if (h.chunked) {
    srv::ChunkedBody dec;
    std::size_t pos = 0;
    const auto s = dec.feed(rest, pos, body, limits.max_body);
    expect(pos <= rest.size(), "the chunked decoder went past its input");
    expect(body.size() <= limits.max_body, "a chunked body over the limit");
    if (s != srv::ChunkedBody::Status::kDone) return 0;
  } else {
    if (rest.size() < h.content_length) return 0;
    body = std::string(rest.substr(0, static_cast<std::size_t>(h.content_length)));
  }

  const std::string canon = srv::canonical_request(h, decoded, body);
  srv::HeadLimits wide = limits;
  wide.max_head = 1 << 20;
  wide.max_request_line = 1 << 20;
  const srv::HeadParse again = srv::parse_head(canon, wide);
  expect(again.status == srv::HeadStatus::kComplete,
         "the canonical request does not parse: " + again.error.message);
  const srv::RequestHead& g = again.head;
  expect(g.method == h.method, "the canonical request changed the method");
  expect(g.path == decoded, "the canonical request changed the path");
  expect(g.has_query == h.has_query && g.query == h.query, "the canonical request changed the query");
  expect(!g.chunked && g.has_length && g.content_length == body.size(),
         "the canonical request's Content-Length is not the body's size");
  expect(g.head_size + body.size() == canon.size(), "the canonical request has bytes after its body");
  expect(srv::is_compute_request(g.method, g.path) == srv::is_compute_request(h.method, decoded),
         "classification differs between the front door and the canonical request");
  std::string decoded_again;
  expect(!srv::check_head(g, policy, decoded_again) && decoded_again == decoded,
         "the canonical request does not pass the policy the original passed");
  if (efeplan_fuzz::verbose()) {
    std::fprintf(stderr, "%s %s body %zu\n", h.method.c_str(), decoded.c_str(), body.size());
  }
  return 0;
}
