// The front door (see front_door.hpp): an epoll reactor that owns
// connections in an explicit state machine, reads whole requests (heads and
// bodies) before a worker sees them, admits compute requests by queueing
// delay, and writes what a worker's response left over.
#include "efeplan/server/front_door.hpp"

#include <fcntl.h>
#include <poll.h>
#include <sys/epoll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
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

// Response bytes a worker gathers before its first send (Connection::write).
constexpr std::size_t kCorkBytes = 64 * 1024;

// Sends data[done, size) without blocking, advancing done and sent: true
// when the socket took all of it or would block (what is left stays for
// later), false when the client is gone.
bool send_some(int fd, const char* data, std::size_t size, std::size_t& done, std::size_t& sent) {
  while (done < size) {
    const ssize_t n = ::send(fd, data + done, size - done, MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n > 0) {
      done += static_cast<std::size_t>(n);
      sent += static_cast<std::size_t>(n);
      continue;
    }
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return true;
    return false;
  }
  return true;
}

// The connection a worker thread is serving (for write_access_line).
thread_local FrontDoor::Connection* t_serving = nullptr;

std::mutex& log_mutex() {
  static std::mutex m;
  return m;
}

void write_log(std::string_view text) {
  std::lock_guard lock(log_mutex());
  std::fwrite(text.data(), 1, text.size(), stderr);
}

const char* reason_phrase(int status) {
  switch (status) {
    case 400: return "Bad Request";
    case 401: return "Unauthorized";
    case 403: return "Forbidden";
    case 404: return "Not Found";
    case 408: return "Request Timeout";
    case 413: return "Payload Too Large";
    case 414: return "URI Too Long";
    case 415: return "Unsupported Media Type";
    case 421: return "Misdirected Request";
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
// failed (the caller closes it: these are small responses).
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

// The access-log line of a response cut off at the write deadline.
std::string cut_off_line(std::string line, std::size_t sent, std::size_t total) {
  if (!line.empty() && line.back() == '\n') line.pop_back();
  line += " cut_off sent=" + std::to_string(sent) + "/" + std::to_string(total) + "\n";
  return line;
}

}  // namespace

void write_access_line(const std::string& line) {
  if (t_serving != nullptr) {
    t_serving->access_line += line;
    return;
  }
  write_log(line);
}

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

ssize_t FrontDoor::Connection::read(char* dst, std::size_t size) {
  // The whole request is in memory; past it is the end of this request.
  const std::size_t n = std::min(size, request.size() - request_pos);
  std::memcpy(dst, request.data() + request_pos, n);
  request_pos += n;
  return static_cast<ssize_t>(n);
}

ssize_t FrontDoor::Connection::write(const char* data, std::size_t size) {
  response_bytes += size;
  if (corked) {
    // A handler's head and body go out in one send (one segment, one
    // wake-up of the client) unless together they are large.
    if (out.size() - out_pos + size <= kCorkBytes) {
      out.append(data, size);
      return static_cast<ssize_t>(size);
    }
    corked = false;
    // What was gathered, first.
    if (!send_some(fd, out.data(), out.size(), out_pos, sent_bytes)) return -1;  // the client is gone
  }
  std::size_t done = 0;
  if (out_pos == out.size()) {  // nothing kept: try the socket
    if (!send_some(fd, data, size, done, sent_bytes)) return -1;  // the client is gone
  }
  if (done < size) {
    if (out_pos > 0 && out_pos == out.size()) {
      out.clear();
      out_pos = 0;
    }
    out.append(data + done, size - done);
  }
  return static_cast<ssize_t>(size);
}

// ---------------------------------------------------------------- set-up

FrontDoor::FrontDoor(FrontDoorOptions options, FrontDoorEvents events, ServeFn serve)
    : options_(std::move(options)),
      events_(std::move(events)),
      serve_(std::move(serve)),
      admission_(options_.queue_target, options_.queue_interval) {
  options_.threads = std::max(options_.threads, 1);
  options_.max_inflight = std::max(options_.max_inflight, 1);
  // One thread always stays free of compute requests for /healthz and reads.
  if (options_.threads > 1) {
    options_.max_inflight = std::min(options_.max_inflight, options_.threads - 1);
  }
  options_.policy.max_body = options_.max_body;
  limits_.max_head = options_.max_head;
  limits_.max_body = options_.max_body;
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
    {
      // Workers finish what they hold, then stop; their connections come
      // back to the reactor, which writes what is left and closes.
      std::lock_guard lock(ready_mutex_);
      workers_stop_ = true;
    }
    ready_cv_.notify_all();
    for (auto& t : workers_) {
      if (t.joinable()) t.join();
    }
    stopping_ = true;
    wake_reactor();
    if (reactor_.joinable()) reactor_.join();
  });
}

FrontDoor::Stats FrontDoor::stats() const {
  Stats s;
  s.open_connections = open_.load();
  std::lock_guard lock(ready_mutex_);
  s.compute_running = compute_running_;
  s.compute_waiting = static_cast<int64_t>(compute_.size());
  s.refusing = admission_.refusing();
  return s;
}

void FrontDoor::adopt(int fd) {
  set_nonblocking(fd);
  if (stopping_ || open_.load() >= options_.max_connections) {
    const std::string id = make_request_id("");
    const std::string body = front_door_error_body(
        stopping_ ? "shutting_down" : "too_many_connections",
        stopping_ ? "the server is stopping"
                  : "the server has too many open connections (--max-connections); retry later",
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
  c->state = State::kHead;  // a new connection must send its head in time
  c->deadline = Clock::now() + options_.header_timeout;
  to_reactor(std::move(c));
}

void FrontDoor::to_reactor(std::unique_ptr<Connection> c) {
  {
    std::lock_guard lock(incoming_mutex_);
    incoming_.push_back(std::move(c));
  }
  wake_reactor();
}

void FrontDoor::watch(Connection& c, uint32_t events) const {
  epoll_event ev{};
  ev.events = events;
  ev.data.fd = c.fd;
  if (::epoll_ctl(epoll_fd_, EPOLL_CTL_MOD, c.fd, &ev) != 0) {
    ::epoll_ctl(epoll_fd_, EPOLL_CTL_ADD, c.fd, &ev);
  }
}

void FrontDoor::unwatch(Connection& c) const { ::epoll_ctl(epoll_fd_, EPOLL_CTL_DEL, c.fd, nullptr); }

void FrontDoor::close_connection(std::unique_ptr<Connection> c) {
  if (!c || c->fd < 0) return;
  unwatch(*c);
  ::shutdown(c->fd, SHUT_RDWR);
  ::close(c->fd);
  c->fd = -1;
  --open_;
}

std::unique_ptr<FrontDoor::Connection> FrontDoor::linger(std::unique_ptr<Connection> c) {
  if (!c || c->fd < 0) return nullptr;
  if (stopping_ || c->eof) {
    close_connection(std::move(c));
    return nullptr;
  }
  ::shutdown(c->fd, SHUT_WR);
  c->state = State::kLinger;
  c->in.clear();
  c->in.shrink_to_fit();
  c->body.clear();
  c->body.shrink_to_fit();
  c->request.clear();
  c->request.shrink_to_fit();
  c->deadline = Clock::now() + kLinger;
  watch(*c, EPOLLIN | EPOLLRDHUP);
  return c;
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
  if (events_.answered) {
    // The path without the query string (which may hold anything secret).
    const std::string path = c.head.target.substr(0, std::min<std::size_t>(
                                                         c.head.target.find('?'), 512));
    events_.answered(c.head.method, path, status, code, id);
  }
}

std::unique_ptr<FrontDoor::Connection> FrontDoor::refuse(std::unique_ptr<Connection> c,
                                                          const HeadError& e) {
  answer(*c, e.status, e.code, e.message, false, e.extra_headers);
  return linger(std::move(c));
}

void FrontDoor::reset_for_next(Connection& c) const {
  c.state = State::kIdle;
  c.head = RequestHead{};
  c.path.clear();
  c.compute = false;
  c.chunks.reset();
  c.body.clear();
  c.continue_sent = false;
  c.request.clear();
  c.request_pos = 0;
  c.out.clear();
  c.out_pos = 0;
  c.response_bytes = 0;
  c.sent_bytes = 0;
  c.close_after = false;
  c.access_line.clear();
  c.route.clear();
  ++c.served;
  c.deadline = Clock::now() + options_.keep_alive_timeout;
}

// ---------------------------------------------------------------- reading

void FrontDoor::read_available(Connection& c) const {
  // Enough for any one request; pipelined ones beyond wait in the socket.
  const std::size_t cap = options_.max_head + options_.max_body + 65536;
  char chunk[16384];
  while (c.in.size() < cap) {
    const ssize_t r = ::recv(c.fd, chunk, sizeof chunk, 0);
    if (r > 0) {
      c.in.append(chunk, static_cast<std::size_t>(r));
      if (static_cast<std::size_t>(r) < sizeof chunk) break;
      continue;
    }
    if (r == 0) {
      c.eof = true;
      break;
    }
    if (errno == EINTR) continue;
    if (errno != EAGAIN && errno != EWOULDBLOCK) c.eof = true;
    break;
  }
}

std::unique_ptr<FrontDoor::Connection> FrontDoor::advance(std::unique_ptr<Connection> c,
                                                          bool hold) {
  for (;;) {
    switch (c->state) {
      case State::kIdle:
      case State::kHead: {
        if (c->in.empty()) {
          if (c->eof) {
            close_connection(std::move(c));
            return nullptr;
          }
          return c;
        }
        if (c->state == State::kIdle) {
          c->state = State::kHead;
          c->deadline = Clock::now() + options_.header_timeout;
        }
        HeadParse p = parse_head(c->in, limits_);
        if (p.status == HeadStatus::kIncomplete) {
          if (c->eof) {  // the client left before sending a whole head
            close_connection(std::move(c));
            return nullptr;
          }
          return c;
        }
        if (p.status == HeadStatus::kError) return refuse(std::move(c), p.error);
        c->head = std::move(p.head);
        if (auto e = check_head(c->head, options_.policy, c->path)) {
          return refuse(std::move(c), *e);
        }
        c->in.erase(0, c->head.head_size);
        c->compute = is_compute_request(c->head.method, c->path);
        c->state = c->head.chunked ? State::kChunked : State::kBody;
        c->deadline = Clock::now() + options_.request_timeout;
        const bool body_here = c->head.chunked ? !c->in.empty()
                                               : c->in.size() >= c->head.content_length;
        if (c->head.expect_continue && !body_here && !c->continue_sent) {
          c->continue_sent = true;
          if (!send_now(c->fd, "HTTP/1.1 100 Continue\r\n\r\n")) {
            close_connection(std::move(c));
            return nullptr;
          }
        }
        break;
      }
      case State::kBody: {
        const auto length = static_cast<std::size_t>(c->head.content_length);
        if (c->in.size() < length) {
          if (c->eof) {
            close_connection(std::move(c));
            return nullptr;
          }
          return c;
        }
        c->body.assign(c->in, 0, length);
        c->in.erase(0, length);
        c->state = State::kQueued;
        break;
      }
      case State::kChunked: {
        std::size_t pos = 0;
        const ChunkedBody::Status s = c->chunks.feed(c->in, pos, c->body, options_.max_body);
        c->in.erase(0, pos);
        if (s == ChunkedBody::Status::kTooLarge) {
          return refuse(std::move(c),
                        HeadError{413, "body_too_large",
                                  "the request body is over the limit of " +
                                      std::to_string(options_.max_body) + " bytes (--max-body)",
                                  ""});
        }
        if (s == ChunkedBody::Status::kError) {
          return refuse(std::move(c),
                        HeadError{400, "invalid_body",
                                  "the chunked request body is malformed: " + c->chunks.error(),
                                  ""});
        }
        if (s == ChunkedBody::Status::kNeedMore) {
          if (c->eof) {
            close_connection(std::move(c));
            return nullptr;
          }
          return c;
        }
        c->state = State::kQueued;
        break;
      }
      case State::kQueued: {
        c->request = canonical_request(c->head, c->path, c->body);
        c->body.clear();
        c->request_pos = 0;
        if (hold) return c;
        c = dispatch(std::move(c));
        if (!c) return nullptr;
        break;  // refused and kept: the next pipelined request
      }
      default:
        return c;
    }
  }
}

// ---------------------------------------------------------------- threads

std::unique_ptr<FrontDoor::Connection> FrontDoor::dispatch(std::unique_ptr<Connection> c) {
  const auto now = Clock::now();
  std::unique_lock lock(ready_mutex_);
  if (workers_stop_) {
    lock.unlock();
    close_connection(std::move(c));
    return nullptr;
  }
  std::string why;
  if (c->compute) {
    const int waiting = static_cast<int>(compute_.size());
    std::optional<DelayAdmission::Duration> oldest;
    if (!compute_.empty()) oldest = now - compute_.front()->queued_at;
    const bool slow = admission_.refuse(oldest, now);
    const bool full = options_.max_queued >= 0 && compute_running_ >= options_.max_inflight &&
                      waiting >= options_.max_queued;
    const double expected_wait = estimate_.wait_ms(waiting);
    if (full) {
      why = "the server is at its limit of " + std::to_string(options_.max_queued) +
            " waiting compute requests (--max-queued); retry later";
    } else if (expected_wait > static_cast<double>(options_.queue_target.count())) {
      why = "the server is overloaded: a compute request would wait about " +
            std::to_string(static_cast<long long>(expected_wait)) +
            " ms for a slot, over " + std::to_string(options_.queue_target.count()) +
            " ms (--queue-target-ms); retry later";
    } else if (slow) {
      why = "the server is overloaded: compute requests have waited over " +
            std::to_string(options_.queue_target.count()) + " ms (--queue-target-ms) for " +
            std::to_string(options_.queue_interval.count()) +
            " ms (--queue-interval-ms); retry later";
    }
  }
  if (!why.empty()) {
    lock.unlock();
    // Refused before any parsing of the body, which is already in memory; a
    // connection kept open stays with the reactor.
    const bool keep = !c->eof;
    answer(*c, 503, "overloaded", why, keep, "Retry-After: 1\r\n");
    if (!keep || c->eof) return linger(std::move(c));
    reset_for_next(*c);
    return c;
  }
  unwatch(*c);
  c->state = State::kQueued;
  c->queued_at = now;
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
    bool stop_now = false;
    bool shed = false;
    {
      std::unique_lock lock(ready_mutex_);
      stop_now = workers_stop_;
      ++idle_workers_;
      ready_cv_.wait(lock, [this] {
        return !light_.empty() || (!compute_.empty() && compute_running_ < options_.max_inflight) ||
               (workers_stop_ && light_.empty() && compute_.empty());
      });
      --idle_workers_;
      if (!light_.empty()) {
        c = std::move(light_.front());
        light_.pop_front();
      } else if (!compute_.empty() && compute_running_ < options_.max_inflight) {
        c = std::move(compute_.front());
        compute_.pop_front();
        const auto now = Clock::now();
        const auto waited = now - c->queued_at;
        admission_.on_dequeue(waited, now);
        // While overloaded, a request that has waited past the target and
        // the interval is refused rather than run: the backlog admitted
        // before either rule took effect (a cold start, a route whose cost
        // jumped) must not keep admitted requests waiting behind it.
        shed = admission_.refusing() &&
               waited >= options_.queue_target + options_.queue_interval;
        if (!shed) ++compute_running_;
      } else {
        return;  // stopping and nothing left
      }
    }
    if (shed) {
      c->state = State::kIdle;
      answer(*c, 503, "overloaded",
             "the server is overloaded: this request waited over --queue-target-ms + "
             "--queue-interval-ms (" +
                 std::to_string((options_.queue_target + options_.queue_interval).count()) +
                 " ms) for a compute slot; retry later",
             !c->eof, "Retry-After: 1\r\n");
      reset_for_next(*c);
      to_reactor(std::move(c));
      continue;
    }
    while (c) c = serve_on_worker(std::move(c), stop_now);
  }
}

std::unique_ptr<FrontDoor::Connection> FrontDoor::serve_on_worker(std::unique_ptr<Connection> c,
                                                                  bool stop_now) {
  const bool compute = c->compute;
  c->state = State::kServing;
  const bool last = c->served + 1 >= options_.keep_alive_max || stop_now || c->eof;
  bool closed = false;
  bool ok = false;
  t_serving = c.get();
  c->corked = true;
  try {
    ok = serve_(*c, last, closed);
  } catch (...) {
    ok = false;  // cpp-httplib's own handler catches a route's exceptions
  }
  c->corked = false;
  t_serving = nullptr;
  // The response's gathered bytes; what the socket does not take now, the
  // reactor writes.
  if (c->out_pos < c->out.size() && flush(*c) && c->eof) ok = false;
  if (compute) {
    // The handler is done: its slot is free, whether or not the client
    // ever reads the response.
    bool waiting = false;
    {
      std::lock_guard lock(ready_mutex_);
      --compute_running_;
      estimate_.completed(Clock::now());
      waiting = !compute_.empty();
    }
    if (waiting) ready_cv_.notify_one();  // the slot's next request
  }
  c->request.clear();
  c->close_after = closed || last || !ok;
  if (c->out_pos < c->out.size()) {
    c->state = State::kWriting;
    c->deadline = Clock::now() + options_.request_timeout;
    to_reactor(std::move(c));
    return nullptr;
  }
  if (!c->access_line.empty()) write_log(c->access_line);
  c->access_line.clear();
  if (!ok) {
    close_connection(std::move(c));
    return nullptr;
  }
  if (!c->close_after && options_.keep_serving.count() > 0) return keep_next(std::move(c));
  to_reactor(std::move(c));  // response_done() on the reactor
  return nullptr;
}

std::unique_ptr<FrontDoor::Connection> FrontDoor::keep_next(std::unique_ptr<Connection> c) {
  // The response is written whole (what response_done() does on the reactor).
  c->out.clear();
  if (c->out.capacity() > kCorkBytes) c->out.shrink_to_fit();
  c->out_pos = 0;
  reset_for_next(*c);
  {
    // Only while another worker is idle: the queue never waits for a worker
    // that waits on one client.
    std::lock_guard lock(ready_mutex_);
    if (workers_stop_ || idle_workers_ < 1) {
      c->state = State::kIdle;
      to_reactor(std::move(c));
      return nullptr;
    }
  }
  // Within the window: wait for bytes, and read on while the request is
  // incomplete (a client may send its head and its body in two segments).
  const auto until = Clock::now() + options_.keep_serving;
  for (;;) {
    if (!c->in.empty() || c->eof) {
      // The same state machine, head checks and refusals as on the reactor.
      c = advance(std::move(c), true);
      if (!c) return nullptr;  // closed
      if (c->state == State::kQueued) break;
      if (c->state == State::kLinger) {  // refused: the reactor lingers
        to_reactor(std::move(c));
        return nullptr;
      }
    }
    // Nothing yet, or half a request (kIdle, kHead, kBody, kChunked).
    const auto left = std::chrono::duration_cast<std::chrono::nanoseconds>(until - Clock::now());
    pollfd p{c->fd, POLLIN | POLLRDHUP, 0};
    const timespec window{static_cast<time_t>(left.count() / 1000000000),
                          static_cast<long>(left.count() % 1000000000)};
    if (left.count() <= 0 || ::ppoll(&p, 1, &window, nullptr) <= 0) {  // EINTR: as a timeout
      to_reactor(std::move(c));  // the reactor reads the rest, with its deadlines
      return nullptr;
    }
    const std::size_t before = c->in.size();
    read_available(*c);
    if (c->in.size() == before && !c->eof) {  // readable yet nothing read
      to_reactor(std::move(c));
      return nullptr;
    }
  }
  const auto now = Clock::now();
  {
    std::unique_lock lock(ready_mutex_);
    if (workers_stop_) {
      lock.unlock();
      close_connection(std::move(c));
      return nullptr;
    }
    // Served here only when the queue would hand it to a worker at once.
    const bool now_ok =
        !c->compute ||
        (compute_.empty() && compute_running_ < options_.max_inflight && !admission_.refusing());
    if (now_ok) {
      c->queued_at = now;
      if (c->compute) {
        admission_.on_dequeue(DelayAdmission::Duration::zero(), now);
        ++compute_running_;
      }
      return c;
    }
  }
  // It must wait (or be refused): the reactor's way.
  c = dispatch(std::move(c));
  if (c) to_reactor(std::move(c));
  return nullptr;
}

bool FrontDoor::flush(Connection& c) {
  if (!send_some(c.fd, c.out.data(), c.out.size(), c.out_pos, c.sent_bytes)) {
    c.eof = true;  // the client is gone
    c.close_after = true;
    return true;
  }
  return c.out_pos == c.out.size();
}

std::unique_ptr<FrontDoor::Connection> FrontDoor::response_done(std::unique_ptr<Connection> c) {
  if (!c->access_line.empty()) write_log(c->access_line);
  c->access_line.clear();
  c->out.clear();
  c->out.shrink_to_fit();
  c->out_pos = 0;
  if (c->close_after || stopping_) return linger(std::move(c));
  reset_for_next(*c);
  watch(*c, EPOLLIN | EPOLLRDHUP);
  return c;
}

void FrontDoor::reactor_loop() {
  std::unordered_map<int, std::unique_ptr<Connection>> held;
  std::vector<epoll_event> events(256);
  auto last_scan = Clock::now();

  const auto keep = [&held](std::unique_ptr<Connection> c) {
    if (!c) return;
    const int fd = c->fd;
    held[fd] = std::move(c);
  };
  // A connection that can read requests again: parse what it has buffered.
  const auto resume = [&](std::unique_ptr<Connection> c) {
    if (c && c->state == State::kIdle && !c->in.empty()) c = advance(std::move(c));
    keep(std::move(c));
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
      switch (c->state) {
        case State::kLinger: {  // read and drop, until the client closes
          char chunk[16384];
          bool done = false;
          for (int k = 0; k < 64; ++k) {
            const ssize_t r = ::recv(c->fd, chunk, sizeof chunk, 0);
            if (r > 0) continue;
            if (r < 0 && errno == EINTR) continue;
            done = r == 0 || (errno != EAGAIN && errno != EWOULDBLOCK);
            break;
          }
          if (done) {
            close_connection(std::move(c));
          } else {
            keep(std::move(c));
          }
          break;
        }
        case State::kWriting:
          if (flush(*c)) {
            resume(response_done(std::move(c)));
          } else {
            keep(std::move(c));
          }
          break;
        default:
          read_available(*c);
          keep(advance(std::move(c)));
          break;
      }
    }
    // response_done() may leave a connection in `held` with buffered bytes:
    // those are parsed when connections arrive below or on the next event.

    // Connections back from workers (or new).
    std::vector<std::unique_ptr<Connection>> arrived;
    {
      std::lock_guard lock(incoming_mutex_);
      arrived.swap(incoming_);
    }
    for (auto& c : arrived) {
      epoll_event ev{};
      ev.data.fd = c->fd;
      if (c->state == State::kWriting) {
        ev.events = EPOLLOUT;
      } else {
        ev.events = EPOLLIN | EPOLLRDHUP;
      }
      if (::epoll_ctl(epoll_fd_, EPOLL_CTL_ADD, c->fd, &ev) != 0 &&
          ::epoll_ctl(epoll_fd_, EPOLL_CTL_MOD, c->fd, &ev) != 0) {
        close_connection(std::move(c));
        continue;
      }
      if (c->state == State::kServing) {  // a response written whole by its worker
        if (c->close_after || stopping_) {
          keep(linger(std::move(c)));
          continue;
        }
        reset_for_next(*c);
        resume(std::move(c));
        continue;
      }
      if (c->state == State::kWriting) {
        keep(std::move(c));
        continue;
      }
      resume(std::move(c));
    }

    // Deadlines, a few times a second.
    const auto now = Clock::now();
    if (now - last_scan >= std::chrono::milliseconds(50)) {
      last_scan = now;
      std::vector<std::unique_ptr<Connection>> late;
      for (auto it = held.begin(); it != held.end();) {
        if (now < it->second->deadline) {
          ++it;
          continue;
        }
        late.push_back(std::move(it->second));
        it = held.erase(it);
      }
      for (auto& c : late) {
        switch (c->state) {
          case State::kHead:
            // A connection that sent nothing closes silently (browsers open
            // spare ones); a head cut short gets 408.
            if (!c->in.empty()) {
              answer(*c, 408, "request_timeout",
                     "the request head did not arrive within " +
                         std::to_string(options_.header_timeout.count()) +
                         " ms (--header-timeout-ms)",
                     false);
              keep(linger(std::move(c)));
            } else {
              close_connection(std::move(c));
            }
            break;
          case State::kBody:
          case State::kChunked:
            answer(*c, 408, "request_timeout",
                   "the request body did not arrive within " +
                       std::to_string(options_.request_timeout.count()) +
                       " ms (--request-timeout-ms)",
                   false);
            keep(linger(std::move(c)));
            break;
          case State::kWriting:
            // The client did not read its response in time.
            write_log(cut_off_line(c->access_line, c->sent_bytes, c->response_bytes));
            c->access_line.clear();
            if (events_.cut_off) events_.cut_off(c->route.empty() ? "unmatched" : c->route);
            close_connection(std::move(c));
            break;
          default:  // kIdle (keep-alive ended), kLinger
            close_connection(std::move(c));
            break;
        }
      }
    }
  }

  // Stopping: responses still being written get a last chance (bounded),
  // then every connection closes.
  const auto give_up = Clock::now() + std::chrono::milliseconds(2000);
  for (auto& [fd, c] : held) {
    if (!c || c->state != State::kWriting) continue;
    while (!flush(*c) && Clock::now() < give_up) {
      pollfd p{c->fd, POLLOUT, 0};
      ::poll(&p, 1, 50);
    }
    if (c->out_pos < c->out.size()) {
      write_log(cut_off_line(c->access_line, c->sent_bytes, c->response_bytes));
      if (events_.cut_off) events_.cut_off(c->route.empty() ? "unmatched" : c->route);
    } else if (!c->access_line.empty()) {
      write_log(c->access_line);
    }
    c->access_line.clear();
  }
  for (auto& [fd, c] : held) close_connection(std::move(c));
  std::vector<std::unique_ptr<Connection>> rest;
  {
    std::lock_guard lock(incoming_mutex_);
    rest.swap(incoming_);
  }
  for (auto& c : rest) {
    if (c && c->state == State::kWriting) {
      (void)flush(*c);
      if (!c->access_line.empty()) write_log(c->access_line);
    }
    close_connection(std::move(c));
  }
}

}  // namespace efeplan::server
