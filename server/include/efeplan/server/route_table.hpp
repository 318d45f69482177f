// The one table of the server's API routes: method, path pattern (the
// OpenAPI document's path template), whether it is a compute request (held
// to --max-inflight by the front door), whether it needs the API key, and
// its handler, and the query parameters it takes. Registration, the 405 Allow header, admission
// (is_compute_request), the access log's and /metrics' route label, and the
// tests that hold the table and the OpenAPI document to each other all read
// it. The dashboard's files (GET outside /v1/) are served by the static
// route behind it.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace httplib {
struct Request;
struct Response;
}  // namespace httplib

namespace efeplan::server {

class Routes;

enum class Auth {
  kOpen,  // never needs the key (/healthz, /metrics)
  kKey,   // needs "Authorization: Bearer <key>" when --api-key is set
};

struct Route {
  // "GET" (HEAD is answered by it too), "POST" or "DELETE".
  const char* method;
  // "/v1/runs/{id}": "{name}" stands for one non-empty path segment.
  const char* pattern;
  bool compute;
  Auth auth;
  // The route's work: the request, its body (read and bounded before the
  // call; empty for GET), and the parameters "{name}" matched, in order.
  void (Routes::*handler)(const httplib::Request& req, httplib::Response& res,
                          const std::string& body, const std::vector<std::string>& params) const;
  // The query parameters the route takes (the OpenAPI document's "in:
  // query" parameters, in its order); any other is refused with 422
  // unknown_field, its path "?name" (query.hpp). nullptr: any query is
  // accepted and ignored (the service routes and the dashboard's files,
  // whose URLs carry cache-busting parameters).
  const std::vector<std::string_view>* query;
};

// The query parameters of the list routes: a filter, then the paging that
// every list shares (limit, offset; the answer's next_offset).
extern const std::vector<std::string_view> kNoQuery;
extern const std::vector<std::string_view> kListRunsQuery;
extern const std::vector<std::string_view> kTrajectoriesQuery;
extern const std::vector<std::string_view> kListSweepsQuery;
extern const std::vector<std::string_view> kListAgentsQuery;
extern const std::vector<std::string_view> kAgentStepsQuery;

// Every API route, in registration order.
const std::vector<Route>& route_table();

// Whether `path` (decoded, without the query) fits `pattern`; `params`
// gets the segments "{name}" matched when given.
bool route_matches(std::string_view pattern, std::string_view path,
                   std::vector<std::string>* params = nullptr);

// The route for this method and path (HEAD finds the GET route), or nullptr.
const Route* find_route(std::string_view method, std::string_view path);

// The Allow header for a path that some route fits ("GET, HEAD, DELETE"),
// or "" when none does.
std::string allowed_methods(std::string_view path);

}  // namespace efeplan::server
