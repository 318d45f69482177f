// The front door: efeplan-server's own connection handling in front of
// cpp-httplib's request parser and router.
//
// cpp-httplib 0.11.4 gives every connection a pool thread from accept to
// close, times out per read (not per request) and queues without bound. Here
// instead:
//   - one reactor thread (epoll) holds every connection while its request is
//     arriving; a thread is given a request only once its head and, for a
//     Content-Length body within --max-body, its whole body are in memory. A
//     client trickling its head gets no thread and is cut off after
//     --header-timeout-ms (408); one trickling a body, after
//     --request-timeout-ms;
//   - compute requests (POST /v1/filter, efe, plan, landscape, runs) are
//     admitted up to --max-inflight executing plus --max-queued waiting;
//     beyond that the reactor answers 503 with Retry-After at once, without
//     parsing the body. Every other request (/healthz, /metrics, reads,
//     the dashboard) goes ahead of waiting compute requests;
//   - at most --max-connections connections are open; a new one beyond that
//     gets 503 and is closed;
//   - a request head with a REMOTE_ADDR-style header (which cpp-httplib would
//     let shadow the peer's address), two Content-Length headers, or both
//     Content-Length and Transfer-Encoding is refused with 400 here;
//   - reads and writes on a worker have an absolute deadline per request.
// The worker then runs cpp-httplib's own process_request on a stream that
// serves the buffered bytes first.
#pragma once

#include <sys/types.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

namespace efeplan::server {

struct FrontDoorOptions {
  int threads = 16;          // threads executing requests
  int max_connections = 1024;
  int max_inflight = 2;      // compute requests executing at once
  int max_queued = 2;        // compute requests waiting for a slot
  std::chrono::milliseconds header_timeout{10000};   // first byte to end of head
  std::chrono::milliseconds request_timeout{30000};  // body reads, response writes
  std::chrono::milliseconds keep_alive_timeout{5000};  // idle between requests
  int keep_alive_max = 100;  // requests per connection
  std::size_t max_body = 1 << 20;
  std::size_t max_head = 64 * 1024;  // request line and headers
};

// What the front door reports about the requests it answers itself.
struct FrontDoorEvents {
  // A response written by the front door (408, 400, 431, 503): the method and
  // path when known, the status, the reason code and the response's
  // X-Request-Id.
  std::function<void(std::string_view method, std::string_view path, int status,
                     std::string_view code, std::string_view request_id)>
      answered;
};

// The JSON error body the front door writes for its own responses, in the
// API's error shape.
std::string front_door_error_body(std::string_view code, std::string_view message,
                                  std::string_view request_id);

// True for the requests that compete for --max-inflight.
bool is_compute_request(std::string_view method, std::string_view path);

class FrontDoor {
 public:
  // `serve` runs one request of a connection on a worker thread (it is
  // HttpServer's call into cpp-httplib); see Connection below.
  struct Connection;
  using ServeFn = std::function<bool(Connection& conn, bool close_connection,
                                     bool& connection_closed)>;

  FrontDoor(FrontDoorOptions options, FrontDoorEvents events, ServeFn serve);
  ~FrontDoor();
  FrontDoor(const FrontDoor&) = delete;
  FrontDoor& operator=(const FrontDoor&) = delete;

  // Takes an accepted socket (it becomes non-blocking and is owned here).
  void adopt(int fd);
  // Stops taking requests, finishes the ones in progress, closes every
  // connection and joins the threads. Idempotent.
  void shutdown();

  struct Stats {
    int64_t open_connections = 0;
    int64_t compute_running = 0;
    int64_t compute_waiting = 0;
  };
  [[nodiscard]] Stats stats() const;

  // One client connection: the socket, the bytes read but not yet used, and
  // the request being served.
  struct Connection {
    int fd = -1;
    std::string buffer;          // bytes read, not yet consumed
    std::size_t consumed = 0;    // of buffer, by the current request
    std::size_t region = 0;      // bytes of the current request in buffer (0: unknown)
    bool whole = false;          // the current request is entirely in buffer
    bool compute = false;
    int served = 0;              // requests served on this connection
    bool reading = false;        // part of a request has arrived
    bool head_done = false;      // the head is complete; waiting for the body
    bool eof = false;            // the client has closed its side
    bool draining = false;       // answered and shut for writing; input is discarded
    std::size_t need = 0;        // bytes of buffer the request needs (head + body)
    std::chrono::steady_clock::time_point deadline;  // idle or head deadline
    std::chrono::steady_clock::time_point read_deadline;
    std::chrono::steady_clock::time_point write_deadline;
    std::string method, path;

    // Stream operations for cpp-httplib: buffered bytes first, then the
    // socket, each bounded by the request's deadlines.
    ssize_t read(char* out, std::size_t size);
    ssize_t write(const char* data, std::size_t size);
    [[nodiscard]] bool readable();
    [[nodiscard]] bool writable() const;
  };

 private:
  enum class Head { kIncomplete, kReady, kClose };
  Head examine(Connection& c);
  void reactor_loop();
  void worker_loop();
  void to_reactor(std::unique_ptr<Connection> c);
  // Hands a complete request to the workers, or refuses it for overload
  // (503 + Retry-After). Returns the connection when it stays with the
  // reactor: refused, kept open and still in the epoll set.
  std::unique_ptr<Connection> dispatch(std::unique_ptr<Connection> c);
  void answer(Connection& c, int status, std::string_view code, std::string_view message,
              bool keep_open, std::string_view extra_headers = {});
  void close_connection(std::unique_ptr<Connection> c);
  // A request is answered and the connection stays open: drop its bytes,
  // reset the per-request state and give the connection back to the reactor.
  void next_request(std::unique_ptr<Connection> c);
  void reset_for_next(Connection& c) const;
  // After a response that ends the connection: shut it for writing and let
  // the reactor read and drop what the client still sends, for a bounded
  // time, before closing. Closing with unread input would reset the
  // connection, and the client could lose the response (say a 413 while it
  // is still sending its body).
  void linger(std::unique_ptr<Connection> c);
  void wake_reactor() const;

  FrontDoorOptions options_;
  FrontDoorEvents events_;
  ServeFn serve_;
  int epoll_fd_ = -1;
  int wake_fd_ = -1;
  std::atomic<bool> stopping_{false};
  std::atomic<int64_t> open_{0};

  // Connections handed back by workers (or adopted), for the reactor.
  std::mutex incoming_mutex_;
  std::vector<std::unique_ptr<Connection>> incoming_;

  // Requests ready for a worker.
  mutable std::mutex ready_mutex_;
  std::condition_variable ready_cv_;
  std::deque<std::unique_ptr<Connection>> light_;
  std::deque<std::unique_ptr<Connection>> compute_;
  int compute_running_ = 0;
  int busy_workers_ = 0;
  bool workers_stop_ = false;

  std::vector<std::thread> workers_;
  std::thread reactor_;
  std::once_flag shutdown_once_;
};

}  // namespace efeplan::server
