// Request context, error mapping and helpers (see http.hpp).
#include "efeplan/server/http.hpp"

#include <atomic>
#include <cstdio>
#include <mutex>
#include <random>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include "efeplan/server/runs.hpp"
#include "efeplan/server/store.hpp"

namespace efeplan::server {

namespace {

// "ip" and port of a socket address.
void address_of(const sockaddr_storage& addr, std::string& ip, int& port) {
  char buf[INET6_ADDRSTRLEN] = {0};
  if (addr.ss_family == AF_INET) {
    const auto* a = reinterpret_cast<const sockaddr_in*>(&addr);
    ::inet_ntop(AF_INET, &a->sin_addr, buf, sizeof buf);
    port = ntohs(a->sin_port);
  } else if (addr.ss_family == AF_INET6) {
    const auto* a = reinterpret_cast<const sockaddr_in6*>(&addr);
    ::inet_ntop(AF_INET6, &a->sin6_addr, buf, sizeof buf);
    port = ntohs(a->sin6_port);
  } else {
    port = 0;
  }
  ip = buf;
}

// The address lookup(fd) gives (getpeername or getsockname), kept in
// cache_ip / cache_port (port -1: not looked up yet); on failure ip and port
// are left as they are.
void cached_address(int (*lookup)(int, sockaddr*, socklen_t*), int fd, std::string& cache_ip,
                    int& cache_port, std::string& ip, int& port) {
  if (cache_port < 0) {
    sockaddr_storage addr{};
    socklen_t len = sizeof addr;
    if (lookup(fd, reinterpret_cast<sockaddr*>(&addr), &len) != 0) return;
    address_of(addr, cache_ip, cache_port);
  }
  ip = cache_ip;
  port = cache_port;
}

// cpp-httplib's view of a front-door connection during one request.
class ConnectionStream final : public httplib::Stream {
 public:
  explicit ConnectionStream(FrontDoor::Connection& conn) : conn_(conn) {}
  bool is_readable() const override { return conn_.readable(); }
  bool is_writable() const override { return conn_.writable(); }
  ssize_t read(char* ptr, size_t size) override { return conn_.read(ptr, size); }
  ssize_t write(const char* ptr, size_t size) override { return conn_.write(ptr, size); }
  // A connection's addresses do not change: looked up once (two system
  // calls a request otherwise).
  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    cached_address(::getpeername, conn_.fd, conn_.peer_ip, conn_.peer_port, ip, port);
  }
  void get_local_ip_and_port(std::string& ip, int& port) const override {
    cached_address(::getsockname, conn_.fd, conn_.local_ip, conn_.local_port, ip, port);
  }
  socket_t socket() const override { return conn_.fd; }

 private:
  FrontDoor::Connection& conn_;
};

// cpp-httplib's listener hands each accepted socket to its task queue; this
// one passes it straight to the front door on the listener's thread.
class HandToFrontDoor final : public httplib::TaskQueue {
 public:
  explicit HandToFrontDoor(FrontDoor& door) : door_(door) {}
  void enqueue(std::function<void()> fn) override { fn(); }
  void shutdown() override { door_.shutdown(); }

 private:
  FrontDoor& door_;
};

}  // namespace

HttpServer::HttpServer(FrontDoorOptions options, FrontDoorEvents events) {
  door_ = std::make_unique<FrontDoor>(
      options, std::move(events),
      [this](FrontDoor::Connection& conn, bool close_connection, bool& connection_closed) {
        return serve_one(conn, close_connection, connection_closed);
      });
  new_task_queue = [this] { return new HandToFrontDoor(*door_); };
  // cpp-httplib's default sets SO_REUSEPORT, with which a second server on
  // the same port starts too and the kernel splits connections between the
  // two (and their databases). SO_REUSEADDR only lets a restart bind while
  // old connections are in TIME_WAIT; a port someone listens on stays taken.
  set_socket_options([](socket_t sock) {
    int yes = 1;
    ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  });
}

HttpServer::~HttpServer() { door_->shutdown(); }

bool HttpServer::process_and_close_socket(socket_t sock) {
  door_->adopt(sock);
  return true;
}

bool HttpServer::serve_one(FrontDoor::Connection& conn, bool close_connection,
                           bool& connection_closed) {
  ConnectionStream stream(conn);
  const bool ok =
      process_request(stream, close_connection, connection_closed, [](httplib::Request&) {});
  conn.route = current_request().route;
  return ok;
}

bool HttpServer::set_backlog(int backlog) {
  // listen() on a listening socket only updates its backlog (Linux).
  const socket_t fd = svr_sock_.load();
  return fd != INVALID_SOCKET && ::listen(fd, backlog) == 0;
}

RequestContext& current_request() {
  thread_local RequestContext ctx;
  return ctx;
}

std::string make_request_id(std::string_view client) {
  if (!client.empty() && client.size() <= 64) {
    bool plain = true;
    for (char c : client) {
      const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                      c == '.' || c == '_' || c == '-';
      plain = plain && ok;
    }
    if (plain) return std::string(client);
  }
  // A random per-process prefix and a counter: unique within and across runs.
  static const uint32_t prefix = [] {
    std::random_device rd;
    return static_cast<uint32_t>(rd());
  }();
  static std::atomic<uint64_t> counter{0};
  char buf[32];
  std::snprintf(buf, sizeof buf, "%08x-%08llx", prefix,
                static_cast<unsigned long long>(counter.fetch_add(1)) + 1ULL);
  return buf;
}

void send_json(httplib::Response& res, int status, const api::json& body) {
  res.status = status;
  res.set_content(api::dump(body), "application/json");
}

namespace {

void send_error(httplib::Response& res, const api::ApiError& e) {
  res.status = e.status();
  res.set_content(api::dump(e.to_json()), "application/json");
}

void send_internal(httplib::Response& res, const std::string& request_id) {
  api::json err = api::json::object();
  err["code"] = "internal_error";
  err["message"] = "internal server error; the log has the detail under request id " + request_id;
  err["request_id"] = request_id;
  api::json body = api::json::object();
  body["error"] = std::move(err);
  res.status = 500;
  res.set_content(api::dump(body), "application/json");
}

}  // namespace

void map_exception(const httplib::Request& req, httplib::Response& res, std::exception_ptr ep) {
  RequestContext& ctx = current_request();
  const std::string id = ctx.active ? ctx.id : make_request_id("");
  // Whatever the handler had started to write is dropped.
  res.body.clear();
  res.headers.erase("Content-Type");
  res.headers.erase("Content-Length");
  res.headers.erase("Server-Timing");
  try {
    std::rethrow_exception(std::move(ep));
  } catch (const SaturatedError& e) {
    res.set_header("Retry-After", std::to_string(e.retry_after_s()));
    send_error(res, e);
  } catch (const api::ApiError& e) {
    if (e.status() == 401 && !res.has_header("WWW-Authenticate")) {
      res.set_header("WWW-Authenticate", "Bearer realm=\"efeplan\"");
    }
    send_error(res, e);
  } catch (const StoreError& e) {
    if (e.busy()) {
      res.set_header("Retry-After", "1");
      send_error(res, api::ApiError(503, "database_busy", "the database is busy; retry later"));
    } else if (e.disk_full()) {
      // Nothing was stored; reads and the compute endpoints keep working.
      log_error("request " + id + " " + req.method + " " + printable(req.path) +
                ": database disk full: " + e.what());
      send_error(res, api::ApiError(507, "insufficient_storage",
                                    "the database's disk is full; nothing was stored (reads "
                                    "still work); retry once space is freed"));
    } else {
      log_error("request " + id + " " + req.method + " " + printable(req.path) +
                ": database error: " + e.what());
      send_internal(res, id);
    }
  } catch (const std::exception& e) {
    log_error("request " + id + " " + req.method + " " + printable(req.path) +
              ": unhandled exception: " + e.what());
    send_internal(res, id);
  } catch (...) {
    log_error("request " + id + " " + req.method + " " + printable(req.path) +
              ": unhandled non-standard exception");
    send_internal(res, id);
  }
}

bool authorized(const httplib::Request& req, const std::string& api_key) {
  if (api_key.empty()) return true;
  // One Authorization header: with two, which one a check reads would decide.
  if (req.get_header_value_count("Authorization") != 1) return false;
  const std::string expected = "Bearer " + api_key;
  const std::string given = req.get_header_value("Authorization");
  // Constant time in the key's length: no early exit on the first mismatch.
  unsigned diff = given.size() == expected.size() ? 0U : 1U;
  for (std::size_t i = 0; i < expected.size(); ++i) {
    const char g = i < given.size() ? given[i] : '\0';
    diff |= static_cast<unsigned>(static_cast<unsigned char>(g) ^
                                  static_cast<unsigned char>(expected[i]));
  }
  return diff == 0;
}

std::string printable(std::string_view s) {
  std::string out;
  out.reserve(s.size());
  for (char c : s) {
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x20 || u == 0x7f || c == '"' || c == '\\') {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\x%02x", u);
      out += buf;
    } else {
      out += c;
    }
  }
  return out;
}

void log_error(const std::string& text) {
  static std::mutex m;
  std::lock_guard lock(m);
  std::fprintf(stderr, "error %s\n", text.c_str());
  std::fflush(stderr);
}

}  // namespace efeplan::server
