// The front door (see front_door.hpp): an epoll reactor that holds
// connections while requests arrive, admission control for compute
// requests, and deadline-bounded streams for the worker threads.
#include "efeplan/server/front_door.hpp"

#include <fcntl.h>
#include <poll.h>
#include <sys/epoll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstring>
#include <stdexcept>
#include <unordered_map>

#include "efeplan/server/http.hpp"
#include "efeplan/server/route_table.hpp"

namespace efeplan::server {

namespace {

using Clock = std::chrono::steady_clock;

// How long a connection answered for the last time may keep sending.
constexpr std::chrono::milliseconds kLinger{2000};

// Milliseconds until `t`, clamped to [0, cap] for poll().
int ms_until(Clock::time_point t, int cap) {
  const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(t - Clock::now()).count();
  if (left <= 0) return 0;
  return static_cast<int>(std::min<long long>(left, cap));
}

bool iequals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const auto x = static_cast<unsigned char>(a[i]);
    const auto y = static_cast<unsigned char>(b[i]);
    if (std::tolower(x) != std::tolower(y)) return false;
  }
  return true;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) {
    s.remove_suffix(1);
  }
  return s;
}

const char* reason_phrase(int status) {
  switch (status) {
    case 400: return "Bad Request";
    case 408: return "Request Timeout";
    case 413: return "Payload Too Large";
    case 431: return "Request Header Fields Too Large";
    case 501: return "Not Implemented";
    case 503: return "Service Unavailable";
    default: return "Error";
  }
}

void append_json_string(std::string& out, std::string_view s) {
  out += '"';
  for (char ch : s) {
    const auto u = static_cast<unsigned char>(ch);
    if (ch == '"' || ch == '\\') {
      out += '\\';
      out += ch;
    } else if (u < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\u%04x", u);
      out += buf;
    } else {
      out += ch;
    }
  }
  out += '"';
}

void set_nonblocking(int fd) {
  const int flags = ::fcntl(fd, F_GETFL, 0);
  if (flags >= 0) ::fcntl(fd, F_SETFL, flags | O_NONBLOCK);
}

// Writes all of `data` without blocking; false if the socket would block or
// failed (the caller closes it: these are small error responses).
bool send_now(int fd, std::string_view data) {
  while (!data.empty()) {
    const ssize_t n = ::send(fd, data.data(), data.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n > 0) {
      data.remove_prefix(static_cast<std::size_t>(n));
      continue;
    }
    if (n < 0 && errno == EINTR) continue;
    return false;
  }
  return true;
}

// Headers that cpp-httplib adds to every request itself, from the socket; a
// client's copy would be found first and shadow the real value.
bool is_reserved_header(std::string_view name) {
  return iequals(name, "REMOTE_ADDR") || iequals(name, "REMOTE_PORT") ||
         iequals(name, "LOCAL_ADDR") || iequals(name, "LOCAL_PORT");
}

}  // namespace

std::string front_door_error_body(std::string_view code, std::string_view message,
                                  std::string_view request_id) {
  std::string out = R"({"error":{"code":)";
  append_json_string(out, code);
  out += R"(,"message":)";
  append_json_string(out, message);
  out += R"(,"request_id":)";
  append_json_string(out, request_id);
  out += "}}";
  return out;
}

bool is_compute_request(std::string_view method, std::string_view path) {
  // The route table (route_table.hpp) says which routes are compute.
  const Route* route = find_route(method, path);
  return route != nullptr && route->compute;
}

// ---------------------------------------------------------------- streams

ssize_t FrontDoor::Connection::read(char* out, std::size_t size) {
  if (consumed < buffer.size()) {
    const std::size_t n = std::min(size, buffer.size() - consumed);
    std::memcpy(out, buffer.data() + consumed, n);
    consumed += n;
    return static_cast<ssize_t>(n);
  }
  for (;;) {
    const int wait = ms_until(read_deadline, 1000);
    if (wait == 0 && Clock::now() >= read_deadline) return -1;
    pollfd p{fd, POLLIN, 0};
    const int r = ::poll(&p, 1, wait);
    if (r < 0 && errno != EINTR) return -1;
    if (r <= 0) continue;
    const ssize_t n = ::recv(fd, out, size, 0);
    if (n >= 0) return n;
    if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) return -1;
  }
}

ssize_t FrontDoor::Connection::write(const char* data, std::size_t size) {
  for (;;) {
    const ssize_t n = ::send(fd, data, size, MSG_NOSIGNAL);
    if (n >= 0) return n;
    if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) return -1;
    const int wait = ms_until(write_deadline, 1000);
    if (wait == 0 && Clock::now() >= write_deadline) return -1;
    pollfd p{fd, POLLOUT, 0};
    if (::poll(&p, 1, wait) < 0 && errno != EINTR) return -1;
  }
}

bool FrontDoor::Connection::readable() {
  if (consumed < buffer.size()) return true;
  pollfd p{fd, POLLIN, 0};
  return ::poll(&p, 1, ms_until(read_deadline, 10000)) > 0;
}

bool FrontDoor::Connection::writable() const {
  pollfd p{fd, POLLOUT, 0};
  return ::poll(&p, 1, ms_until(write_deadline, 10000)) > 0;
}

// ---------------------------------------------------------------- set-up

FrontDoor::FrontDoor(FrontDoorOptions options, FrontDoorEvents events, ServeFn serve)
    : options_(options), events_(std::move(events)), serve_(std::move(serve)) {
  options_.threads = std::max(options_.threads, 1);
  options_.max_inflight = std::max(options_.max_inflight, 1);
  options_.max_queued = std::max(options_.max_queued, 0);
  // One thread always stays free of compute requests for /healthz and reads.
  if (options_.threads > 1) {
    options_.max_inflight = std::min(options_.max_inflight, options_.threads - 1);
  }
  epoll_fd_ = ::epoll_create1(EPOLL_CLOEXEC);
  wake_fd_ = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (epoll_fd_ < 0 || wake_fd_ < 0) throw std::runtime_error("front door: epoll/eventfd failed");
  epoll_event ev{};
  ev.events = EPOLLIN;
  ev.data.fd = wake_fd_;
  ::epoll_ctl(epoll_fd_, EPOLL_CTL_ADD, wake_fd_, &ev);
  for (int i = 0; i < options_.threads; ++i) workers_.emplace_back([this] { worker_loop(); });
  reactor_ = std::thread([this] { reactor_loop(); });
}

FrontDoor::~FrontDoor() {
  shutdown();
  for (auto& c : incoming_) {
    if (c) ::close(c->fd);
  }
  if (epoll_fd_ >= 0) ::close(epoll_fd_);
  if (wake_fd_ >= 0) ::close(wake_fd_);
}

void FrontDoor::wake_reactor() const {
  const uint64_t one = 1;
  [[maybe_unused]] const ssize_t n = ::write(wake_fd_, &one, sizeof one);
}

void FrontDoor::shutdown() {
  std::call_once(shutdown_once_, [this] {
    stopping_ = true;
    wake_reactor();
    if (reactor_.joinable()) reactor_.join();
    {
      std::lock_guard lock(ready_mutex_);
      workers_stop_ = true;
    }
    ready_cv_.notify_all();
    for (auto& t : workers_) {
      if (t.joinable()) t.join();
    }
  });
}

FrontDoor::Stats FrontDoor::stats() const {
  Stats s;
  s.open_connections = open_.load();
  std::lock_guard lock(ready_mutex_);
  s.compute_running = compute_running_;
  s.compute_waiting = static_cast<int64_t>(compute_.size());
  return s;
}

void FrontDoor::adopt(int fd) {
  set_nonblocking(fd);
  if (stopping_ || open_.load() >= options_.max_connections) {
    const std::string id = make_request_id("");
    const std::string body = front_door_error_body(
        stopping_ ? "shutting_down" : "too_many_connections",
        stopping_ ? "the server is stopping" : "the server has too many open connections; retry later",
        id);
    const std::string head = "HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/json\r\n"
                             "Retry-After: 1\r\nX-Request-Id: " + id +
                             "\r\nConnection: close\r\nContent-Length: " +
                             std::to_string(body.size()) + "\r\n\r\n";
    (void)send_now(fd, head + body);
    ::shutdown(fd, SHUT_RDWR);
    ::close(fd);
    if (events_.answered) events_.answered("", "", 503, "too_many_connections", id);
    return;
  }
  ++open_;
  auto c = std::make_unique<Connection>();
  c->fd = fd;
  c->reading = true;  // a new connection must send its head in time
  c->deadline = Clock::now() + options_.header_timeout;
  to_reactor(std::move(c));
}

void FrontDoor::to_reactor(std::unique_ptr<Connection> c) {
  if (stopping_) {
    close_connection(std::move(c));
    return;
  }
  {
    std::lock_guard lock(incoming_mutex_);
    incoming_.push_back(std::move(c));
  }
  wake_reactor();
}

void FrontDoor::close_connection(std::unique_ptr<Connection> c) {
  if (!c || c->fd < 0) return;
  ::shutdown(c->fd, SHUT_RDWR);
  ::close(c->fd);
  c->fd = -1;
  --open_;
}

void FrontDoor::linger(std::unique_ptr<Connection> c) {
  if (!c || c->fd < 0) return;
  if (stopping_ || c->eof) {
    close_connection(std::move(c));
    return;
  }
  ::shutdown(c->fd, SHUT_WR);
  c->draining = true;
  c->buffer.clear();
  c->buffer.shrink_to_fit();
  c->deadline = Clock::now() + kLinger;
  to_reactor(std::move(c));
}

void FrontDoor::answer(Connection& c, int status, std::string_view code, std::string_view message,
                       bool keep_open, std::string_view extra_headers) {
  const std::string id = make_request_id("");
  const std::string body = front_door_error_body(code, message, id);
  std::string out = "HTTP/1.1 " + std::to_string(status) + " " + reason_phrase(status) +
                    "\r\nContent-Type: application/json\r\nX-Request-Id: " + id + "\r\n";
  out += extra_headers;
  if (!keep_open) out += "Connection: close\r\n";
  out += "Content-Length: " + std::to_string(body.size()) + "\r\n\r\n";
  out += body;
  if (!send_now(c.fd, out)) c.eof = true;  // could not write: close it
  if (events_.answered) events_.answered(c.method, c.path, status, code, id);
}

// ---------------------------------------------------------------- the head

FrontDoor::Head FrontDoor::examine(Connection& c) {
  // Blank lines before a request line are ignored (RFC 9112, 2.2).
  std::size_t start = 0;
  while (start < c.buffer.size() && (c.buffer[start] == '\r' || c.buffer[start] == '\n')) ++start;
  if (start > 0) c.buffer.erase(0, start);
  if (c.buffer.empty()) return Head::kIncomplete;
  if (!c.reading) {
    c.reading = true;
    c.deadline = Clock::now() + options_.header_timeout;
  }
  if (!c.head_done) {
    // End of the head: an empty line.
    std::size_t end = std::string::npos;
    for (std::size_t i = c.buffer.find('\n'); i != std::string::npos;
         i = c.buffer.find('\n', i + 1)) {
      if (i + 1 < c.buffer.size() && c.buffer[i + 1] == '\n') {
        end = i + 2;
        break;
      }
      if (i + 2 < c.buffer.size() && c.buffer[i + 1] == '\r' && c.buffer[i + 2] == '\n') {
        end = i + 3;
        break;
      }
    }
    if (end == std::string::npos && c.buffer.size() <= options_.max_head) {
      return Head::kIncomplete;
    }
    if (end == std::string::npos || end > options_.max_head) {
      answer(c, 431, "header_too_large",
             "the request line and headers are over " + std::to_string(options_.max_head) + " bytes",
             false);
      return Head::kClose;
    }

    // The request line.
    const std::string_view head(c.buffer.data(), end);
    const std::size_t line_end = head.find('\n');
    const std::string_view line = trim(head.substr(0, line_end));
    const std::size_t sp1 = line.find(' ');
    const std::size_t sp2 = sp1 == std::string_view::npos ? sp1 : line.find(' ', sp1 + 1);
    c.method.clear();
    c.path.clear();
    if (sp1 != std::string_view::npos) {
      c.method = std::string(line.substr(0, std::min<std::size_t>(sp1, 16)));
      std::string_view target = line.substr(sp1 + 1, sp2 == std::string_view::npos
                                                           ? std::string_view::npos
                                                           : sp2 - sp1 - 1);
      target = target.substr(0, target.find('?'));
      c.path = std::string(target.substr(0, 512));
    }

    // The headers the front door needs.
    bool has_length = false;
    bool chunked = false;
    bool other_coding = false;
    bool expect_continue = false;
    int authorizations = 0;
    int hosts = 0;
    std::size_t expect_begin = 0;
    std::size_t expect_end = 0;
    unsigned long long length = 0;
    std::size_t pos = line_end + 1;
    while (pos < end) {
      std::size_t eol = head.find('\n', pos);
      if (eol == std::string_view::npos) eol = end;
      const std::string_view h = head.substr(pos, eol - pos);
      const std::size_t colon = h.find(':');
      if (colon != std::string_view::npos) {
        const std::string_view name = trim(h.substr(0, colon));
        const std::string_view value = trim(h.substr(colon + 1));
        if (is_reserved_header(name)) {
          answer(c, 400, "invalid_header",
                 "the request header '" + std::string(name.substr(0, 32)) +
                     "' is reserved for the server",
                 false);
          return Head::kClose;
        }
        // Fields that must appear once (RFC 9110 5.3, RFC 9112 3.2): with
        // two, which one a check reads would decide (say a proxy checked the
        // other Authorization).
        if ((iequals(name, "Authorization") && ++authorizations > 1) ||
            (iequals(name, "Host") && ++hosts > 1)) {
          answer(c, 400, "invalid_header",
                 "the request header '" + std::string(name.substr(0, 32)) +
                     "' is given more than once",
                 false);
          return Head::kClose;
        }
        if (iequals(name, "Content-Length")) {
          unsigned long long v = 0;
          const auto [p, ec] = std::from_chars(value.data(), value.data() + value.size(), v);
          if (value.empty() || ec != std::errc() || p != value.data() + value.size() ||
              (has_length && v != length)) {
            answer(c, 400, "invalid_header",
                   "Content-Length must be one non-negative integer", false);
            return Head::kClose;
          }
          has_length = true;
          length = v;
        } else if (iequals(name, "Transfer-Encoding")) {
          if (iequals(value, "chunked")) {
            chunked = true;
          } else {
            other_coding = true;
          }
        } else if (iequals(name, "Expect") && iequals(value, "100-continue")) {
          expect_continue = true;
          expect_begin = pos;
          expect_end = eol + 1;
        }
      }
      pos = eol + 1;
    }
    if (other_coding) {
      answer(c, 501, "unsupported_transfer_encoding",
             "only the chunked transfer coding is supported", false);
      return Head::kClose;
    }
    if (chunked && has_length) {
      answer(c, 400, "invalid_header",
             "a request must not have both Content-Length and Transfer-Encoding", false);
      return Head::kClose;
    }
    if (has_length && length > options_.max_body) {
      answer(c, 413, "body_too_large",
             "the request body is over the limit of " + std::to_string(options_.max_body) +
                 " bytes",
             false);
      return Head::kClose;
    }
    c.compute = is_compute_request(c.method, c.path);
    c.head_done = true;
    if (chunked) {
      // Read on the worker under --request-timeout-ms; the connection closes after.
      c.region = end;
      c.need = end;
      c.whole = false;
      return Head::kReady;
    }
    c.region = end + static_cast<std::size_t>(length);
    c.need = c.region;
    c.whole = true;
    if (c.buffer.size() < c.need) {
      c.deadline = Clock::now() + options_.request_timeout;
      if (expect_continue) {
        // The front door asks for the body itself, so the worker's parser
        // must not see the Expect header again.
        c.buffer.erase(expect_begin, expect_end - expect_begin);
        c.region -= expect_end - expect_begin;
        c.need = c.region;
        if (!send_now(c.fd, "HTTP/1.1 100 Continue\r\n\r\n")) return Head::kClose;
      }
    }
  }
  return c.buffer.size() >= c.need ? Head::kReady : Head::kIncomplete;
}

// ---------------------------------------------------------------- threads

std::unique_ptr<FrontDoor::Connection> FrontDoor::dispatch(std::unique_ptr<Connection> c) {
  std::unique_lock lock(ready_mutex_);
  if (workers_stop_) {
    lock.unlock();
    ::epoll_ctl(epoll_fd_, EPOLL_CTL_DEL, c->fd, nullptr);
    close_connection(std::move(c));
    return nullptr;
  }
  const bool full = c->compute && compute_running_ + static_cast<int>(compute_.size()) >=
                                      options_.max_inflight + options_.max_queued;
  lock.unlock();
  if (full) {
    // Refused before any parsing: the body, already in memory, is skipped.
    // A connection kept open stays where it is, watched by the reactor.
    answer(*c, 503, "overloaded",
           "the server is at its limit of " +
               std::to_string(options_.max_inflight + options_.max_queued) +
               " compute requests; retry later",
           c->whole && !c->eof, "Retry-After: 1\r\n");
    if (!c->whole || c->eof) {
      ::epoll_ctl(epoll_fd_, EPOLL_CTL_DEL, c->fd, nullptr);
      linger(std::move(c));
      return nullptr;
    }
    reset_for_next(*c);
    return c;
  }
  // Only the reactor adds requests and workers only take them, so a request
  // found admissible above still is.
  ::epoll_ctl(epoll_fd_, EPOLL_CTL_DEL, c->fd, nullptr);
  lock.lock();
  if (c->compute) {
    compute_.push_back(std::move(c));
  } else {
    light_.push_back(std::move(c));
  }
  lock.unlock();
  ready_cv_.notify_one();
  return nullptr;
}

void FrontDoor::worker_loop() {
  for (;;) {
    std::unique_ptr<Connection> c;
    {
      std::unique_lock lock(ready_mutex_);
      ready_cv_.wait(lock, [this] {
        return !light_.empty() || (!compute_.empty() && compute_running_ < options_.max_inflight) ||
               (workers_stop_ && light_.empty() && compute_.empty());
      });
      if (!light_.empty()) {
        c = std::move(light_.front());
        light_.pop_front();
      } else if (!compute_.empty() && compute_running_ < options_.max_inflight) {
        c = std::move(compute_.front());
        compute_.pop_front();
        ++compute_running_;
      } else {
        return;  // stopping and nothing left
      }
    }
    const bool compute = c->compute;
    const auto now = Clock::now();
    c->consumed = 0;
    c->read_deadline = now + options_.request_timeout;
    c->write_deadline = now + options_.request_timeout;
    const bool last = c->served + 1 >= options_.keep_alive_max || stopping_ || !c->whole || c->eof;
    bool closed = false;
    bool ok = false;
    try {
      ok = serve_(*c, last, closed);
    } catch (...) {
      ok = false;  // cpp-httplib's own handler catches a route's exceptions
    }
    if (compute) {
      {
        std::lock_guard lock(ready_mutex_);
        --compute_running_;
      }
      ready_cv_.notify_one();
    }
    if (!ok) {
      close_connection(std::move(c));
      continue;
    }
    if (closed || last) {
      linger(std::move(c));
      continue;
    }
    next_request(std::move(c));
  }
}

void FrontDoor::reset_for_next(Connection& c) const {
  // The request's bytes are gone, read or not (a request refused before its
  // body was read); what follows is the next request.
  c.buffer.erase(0, std::min(c.buffer.size(), std::max(c.consumed, c.region)));
  c.method.clear();
  c.path.clear();
  c.consumed = 0;
  c.region = 0;
  c.need = 0;
  c.head_done = false;
  c.reading = false;
  c.compute = false;
  ++c.served;
  c.deadline = Clock::now() + options_.keep_alive_timeout;
}

void FrontDoor::next_request(std::unique_ptr<Connection> c) {
  reset_for_next(*c);
  to_reactor(std::move(c));
}

void FrontDoor::reactor_loop() {
  std::unordered_map<int, std::unique_ptr<Connection>> held;
  std::vector<epoll_event> events(256);
  auto last_scan = Clock::now();
  const std::size_t read_cap = options_.max_head + options_.max_body + 4096;

  // Examines a connection's bytes; hands it to a worker, keeps it, or closes it.
  auto advance = [&](std::unique_ptr<Connection> c) -> std::unique_ptr<Connection> {
    Head h = examine(*c);
    // A request refused for overload leaves the connection here; pipelined
    // requests behind it are examined at once.
    while (h == Head::kReady) {
      c = dispatch(std::move(c));
      if (!c) return nullptr;
      h = examine(*c);
    }
    if (h == Head::kClose) {  // answered with an error: the client may still be sending
      ::epoll_ctl(epoll_fd_, EPOLL_CTL_DEL, c->fd, nullptr);
      linger(std::move(c));
      return nullptr;
    }
    if (c->eof) {  // the client left before sending a whole request
      ::epoll_ctl(epoll_fd_, EPOLL_CTL_DEL, c->fd, nullptr);
      close_connection(std::move(c));
      return nullptr;
    }
    return c;
  };

  while (!stopping_) {
    const int n = ::epoll_wait(epoll_fd_, events.data(), static_cast<int>(events.size()), 50);
    if (n < 0 && errno != EINTR) break;
    for (int i = 0; i < n; ++i) {
      const int fd = events[static_cast<std::size_t>(i)].data.fd;
      if (fd == wake_fd_) {
        uint64_t v = 0;
        [[maybe_unused]] const ssize_t r = ::read(wake_fd_, &v, sizeof v);
        continue;
      }
      auto it = held.find(fd);
      if (it == held.end()) continue;
      std::unique_ptr<Connection> c = std::move(it->second);
      held.erase(it);
      char chunk[16384];
      if (c->draining) {  // read and drop, until the client closes
        bool done = false;
        for (int k = 0; k < 64; ++k) {
          const ssize_t r = ::recv(c->fd, chunk, sizeof chunk, 0);
          if (r > 0) continue;
          if (r < 0 && errno == EINTR) continue;
          done = r == 0 || (errno != EAGAIN && errno != EWOULDBLOCK);
          break;
        }
        if (done) {
          ::epoll_ctl(epoll_fd_, EPOLL_CTL_DEL, c->fd, nullptr);
          close_connection(std::move(c));
        } else {
          const int kfd = c->fd;
          held.emplace(kfd, std::move(c));
        }
        continue;
      }
      // Read what is there, up to what one request may need.
      for (;;) {
        if (c->buffer.size() >= read_cap) break;
        const ssize_t r = ::recv(c->fd, chunk, sizeof chunk, 0);
        if (r > 0) {
          c->buffer.append(chunk, static_cast<std::size_t>(r));
          if (static_cast<std::size_t>(r) < sizeof chunk) break;
          continue;
        }
        if (r == 0) {
          c->eof = true;
          break;
        }
        if (errno == EINTR) continue;
        if (errno != EAGAIN && errno != EWOULDBLOCK) c->eof = true;
        break;
      }
      if (c->eof && c->buffer.empty()) {
        ::epoll_ctl(epoll_fd_, EPOLL_CTL_DEL, c->fd, nullptr);
        close_connection(std::move(c));
        continue;
      }
      if (auto kept = advance(std::move(c))) {
        const int kfd = kept->fd;
        held.emplace(kfd, std::move(kept));
      }
    }

    // Connections back from workers (or new): pipelined bytes first.
    std::vector<std::unique_ptr<Connection>> arrived;
    {
      std::lock_guard lock(incoming_mutex_);
      arrived.swap(incoming_);
    }
    for (auto& c : arrived) {
      epoll_event ev{};
      ev.events = EPOLLIN | EPOLLRDHUP;
      ev.data.fd = c->fd;
      if (::epoll_ctl(epoll_fd_, EPOLL_CTL_ADD, c->fd, &ev) != 0) {
        close_connection(std::move(c));
        continue;
      }
      if (!c->buffer.empty()) {
        if (auto kept = advance(std::move(c))) {
          const int kfd = kept->fd;
          held.emplace(kfd, std::move(kept));
        }
        continue;
      }
      const int kfd = c->fd;
      held.emplace(kfd, std::move(c));
    }

    // Deadlines, a few times a second.
    const auto now = Clock::now();
    if (now - last_scan >= std::chrono::milliseconds(50)) {
      last_scan = now;
      std::vector<std::unique_ptr<Connection>> late_ones;  // answered 408: linger
      for (auto it = held.begin(); it != held.end();) {
        Connection& c = *it->second;
        if (now < c.deadline) {
          ++it;
          continue;
        }
        ::epoll_ctl(epoll_fd_, EPOLL_CTL_DEL, c.fd, nullptr);
        // A connection that sent nothing closes silently (browsers open
        // spare ones); a request cut short gets 408.
        if (!c.draining && c.reading && !c.buffer.empty()) {
          answer(c, 408, "request_timeout",
                 c.head_done ? "the request body did not arrive within " +
                                   std::to_string(options_.request_timeout.count()) + " ms"
                             : "the request head did not arrive within " +
                                   std::to_string(options_.header_timeout.count()) + " ms",
                 false);
          std::unique_ptr<Connection> late = std::move(it->second);
          it = held.erase(it);
          late_ones.push_back(std::move(late));
          continue;
        }
        close_connection(std::move(it->second));
        it = held.erase(it);
      }
      for (auto& c : late_ones) linger(std::move(c));
    }
  }

  // Stopping: connections between requests, or still sending one, close.
  for (auto& [fd, c] : held) {
    ::epoll_ctl(epoll_fd_, EPOLL_CTL_DEL, fd, nullptr);
    close_connection(std::move(c));
  }
  std::vector<std::unique_ptr<Connection>> rest;
  {
    std::lock_guard lock(incoming_mutex_);
    rest.swap(incoming_);
  }
  for (auto& c : rest) close_connection(std::move(c));
}

}  // namespace efeplan::server
