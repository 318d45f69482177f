// HTTP plumbing shared by the routes: the per-request context (request id,
// start time, route label), the one error mapper, and small helpers. Domain
// code never sees an httplib type; only routes.cpp and this file do.
#pragma once

#include <chrono>
#include <exception>
#include <memory>
#include <string>
#include <string_view>

#include "efeplan/api/api.hpp"
// After Eigen (via api.hpp): glibc's <resolv.h>, which httplib.h pulls in,
// defines a macro `_res` that breaks Eigen's headers when they come later.
#include <httplib.h>

#include "efeplan/server/front_door.hpp"

namespace efeplan::server {

// cpp-httplib's server behind efeplan's front door (front_door.hpp): the
// accepted sockets go to the front door's reactor, and its worker threads
// run cpp-httplib's request parser and router on one complete, canonical
// request at a time. Also a wider accept queue: 0.11.4 listens with a
// backlog of 5, so a burst of new connections overflows it (set_backlog,
// after bind); and no SO_REUSEPORT, so a second server cannot bind a port
// this one listens on.
class HttpServer : public httplib::Server {
 public:
  HttpServer(FrontDoorOptions options, FrontDoorEvents events);
  ~HttpServer() override;
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  bool set_backlog(int backlog);
  [[nodiscard]] FrontDoor::Stats front_door_stats() const { return door_->stats(); }

 private:
  bool process_and_close_socket(socket_t sock) override;
  bool serve_one(FrontDoor::Connection& conn, bool close_connection, bool& connection_closed);

  std::unique_ptr<FrontDoor> door_;
};

// The request being served on this thread. cpp-httplib serves a connection's
// requests one after another on one pool thread, so a thread-local is the
// request's context from the pre-routing handler to the logger.
struct RequestContext {
  bool active = false;
  std::string id;
  std::string route = "unmatched";  // pattern label for metrics and logs
  std::chrono::steady_clock::time_point start;
};
RequestContext& current_request();

// A fresh request id (or the client's X-Request-Id when it is short and
// plain: letters, digits, '.', '_', '-').
std::string make_request_id(std::string_view client_supplied);

// Writes a JSON body.
void send_json(httplib::Response& res, int status, const api::json& body);

// The one error mapper, installed as cpp-httplib's exception handler: every
// exception a handler throws ends here. ApiError (and SaturatedError, with
// Retry-After) become their status and JSON; a busy database becomes 503;
// anything else is a bug: a generic 500 that names the request id, with the
// detail in the log only.
void map_exception(const httplib::Request& req, httplib::Response& res, std::exception_ptr ep);

// Constant-time comparison of the Authorization header with "Bearer <key>".
bool authorized(const httplib::Request& req, const std::string& api_key);

// A path with control bytes escaped, for log lines.
std::string printable(std::string_view s);

void log_error(const std::string& text);

}  // namespace efeplan::server
