// The front door: efeplan-server's own connection handling in front of
// cpp-httplib's router.
//
// cpp-httplib 0.11.4 gives every connection a pool thread from accept to
// close, times out per read (not per request) and queues without bound. Here
// instead one reactor thread (epoll) owns every connection except while a
// worker thread runs its request's handler, and each connection is in one
// state of an explicit machine (FrontDoor::State):
//
//   kIdle --bytes--> kHead --head--> kBody / kChunked --body--> kQueued
//     ^                |                  |                        |
//     |          408 / 4xx / 5xx    408 / 413 / 400                v
//     |                +-------> kLinger <-----------------+   kServing
//     |                                                    |       |
//     +---------- whole response written <-- kWriting <----+-------+
//
//  - kHead: the head (request line and headers) is read and parsed by
//    parse_head() (http_head.hpp) within --header-timeout-ms of its first
//    byte; check_head() applies the whole header policy (Host, Origin, the
//    API key, the path, the body's size and type) before any body byte is
//    read, and the front door answers a refusal itself.
//  - kBody / kChunked: the body (Content-Length or chunked, de-chunked here)
//    is read into memory within --request-timeout-ms and --max-body. A
//    worker is only given a request that is entirely in memory, rewritten
//    as canonical_request(), so cpp-httplib never reads the socket.
//  - kQueued: waiting for a worker. Compute requests (is_compute_request on
//    the decoded path) also wait for one of --max-inflight slots; they are
//    admitted by queueing delay (admission.hpp: the expected wait and the
//    measured waits against --queue-target-ms over --queue-interval-ms;
//    optionally also by count, --max-queued), refused with 503 +
//    Retry-After by the reactor otherwise. Every other request
//    (/healthz, /metrics, reads, the dashboard) goes ahead of them.
//  - kServing: a worker runs cpp-httplib's process_request; what it writes
//    goes to the socket without blocking, and what the socket does not take
//    at once is kept. The compute slot is released when the handler
//    returns, whether or not the client reads its response.
//  - kWriting: the reactor writes the rest of the response within
//    --request-timeout-ms; a response cut off there is logged as cut off and
//    counted (efeplan_http_responses_cut_off_total).
//  - Keeping a connection: a worker that has written a whole response on a
//    kept-alive connection waits up to FrontDoorOptions::keep_serving (1 ms) for that
//    client's next request while another worker is idle, reads it with the
//    same state machine (kIdle -> kQueued, the same head checks and
//    refusals), and serves it itself when it is admitted at once (a compute
//    request only while none waits and a slot is free); anything else (no
//    request in time, half a request, a refusal, a request that must wait)
//    goes to the reactor or the queue as above. This saves a back-to-back
//    client the two thread hand-offs of a round trip.
//  - kLinger: after a response that ends the connection, the reactor reads
//    and drops what the client still sends for a short while, so that the
//    client reads the response instead of a reset.
//
// At most --max-connections connections are open (a new one beyond gets 503
// and is closed), so memory for waiting requests is bounded by the
// connection count times --max-body.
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

#include "efeplan/server/admission.hpp"
#include "efeplan/server/http_head.hpp"

namespace efeplan::server {

struct FrontDoorOptions {
  int threads = 16;          // threads executing requests
  int max_connections = 1024;
  int max_inflight = 2;      // compute requests executing at once
  int max_queued = -1;       // compute requests that may wait; < 0: no count limit
  std::chrono::milliseconds queue_target{200};    // acceptable queueing delay
  std::chrono::milliseconds queue_interval{500};  // how long it may stay above
  std::chrono::milliseconds header_timeout{10000};   // first byte to end of head
  std::chrono::milliseconds request_timeout{30000};  // body reads, response writes
  std::chrono::milliseconds keep_alive_timeout{5000};  // idle between requests
  int keep_alive_max = 100;  // requests per connection
  // How long a worker waits for a kept-alive client's next request (see
  // "Keeping a connection" above); 0: every connection goes back to the
  // reactor after each response.
  std::chrono::microseconds keep_serving{1000};
  std::size_t max_body = 1 << 20;
  std::size_t max_head = 64 * 1024;  // request line and headers
  HeaderPolicy policy;               // Host, Origin, API key (max_body is set from above)
};

// What the front door reports.
struct FrontDoorEvents {
  // A response written by the front door itself (408, 400, 401, 403, 404,
  // 413, 415, 421, 431, 501, 503): the method and path when known, the
  // status, the reason code and the response's X-Request-Id.
  std::function<void(std::string_view method, std::string_view path, int status,
                     std::string_view code, std::string_view request_id)>
      answered;
  // A response cut off at the write deadline; `route` is the route label
  // the handler set.
  std::function<void(std::string_view route)> cut_off;
};

// The JSON error body the front door writes for its own responses, in the
// API's error shape.
std::string front_door_error_body(std::string_view code, std::string_view message,
                                  std::string_view request_id);

// True for the requests that compete for --max-inflight; `path` is the
// decoded, canonical path.
bool is_compute_request(std::string_view method, std::string_view path);

class FrontDoor {
 public:
  struct Connection;
  // Runs one request of a connection on a worker thread (HttpServer's call
  // into cpp-httplib).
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
    bool refusing = false;  // admission refuses compute requests now
  };
  [[nodiscard]] Stats stats() const;

  enum class State { kIdle, kHead, kBody, kChunked, kQueued, kServing, kWriting, kLinger };

  struct Connection {
    int fd = -1;
    State state = State::kIdle;
    std::string in;           // bytes read and not yet part of a parsed request
    RequestHead head;         // of the current request (kBody on)
    std::string path;         // its decoded, canonical path
    bool compute = false;
    ChunkedBody chunks;
    std::string body;
    bool continue_sent = false;
    std::string request;      // the canonical request cpp-httplib reads
    std::size_t request_pos = 0;
    std::string out;          // response bytes the socket did not take yet
    std::size_t out_pos = 0;
    std::size_t response_bytes = 0;  // of the current response, written or kept
    std::size_t sent_bytes = 0;
    bool close_after = false;  // close once the response is written
    bool eof = false;          // the client has closed its side
    int served = 0;            // requests served on this connection
    std::chrono::steady_clock::time_point deadline;  // of the current state
    std::chrono::steady_clock::time_point queued_at;
    std::string access_line;   // the access-log line, written when the response is
    std::string route;         // the route label of the current request
    bool corked = false;       // while serving: small writes are gathered in `out`
    std::string peer_ip, local_ip;  // looked up at the first request (http.cpp)
    int peer_port = -1, local_port = -1;

    // Stream operations for cpp-httplib: reads come from `request` only;
    // writes never block (what the socket does not take is kept in `out`).
    ssize_t read(char* dst, std::size_t size);
    ssize_t write(const char* data, std::size_t size);
    [[nodiscard]] bool readable() const { return request_pos < request.size(); }
    [[nodiscard]] bool writable() const { return fd >= 0; }
  };

 private:
  void reactor_loop();
  void worker_loop();
  void to_reactor(std::unique_ptr<Connection> c);
  // Reads what the socket has (up to what one request may need).
  void read_available(Connection& c) const;
  // Moves a connection through kIdle / kHead / kBody / kChunked as far as
  // its bytes allow; returns it when it stays with the reactor.
  // With `hold`, a complete request is returned in kQueued instead of
  // dispatched.
  std::unique_ptr<Connection> advance(std::unique_ptr<Connection> c, bool hold = false);
  // Serves one complete request (kQueued, its compute slot taken when it is
  // compute) on this worker; returns the connection when its next request
  // is complete and admitted to be served here too (keep_next()).
  std::unique_ptr<Connection> serve_on_worker(std::unique_ptr<Connection> c, bool stop_now);
  // After a whole response on a kept-alive connection: waits up to
  // keep_serving for the next request; returns it in kQueued when this
  // worker serves it, else hands the connection on (null).
  std::unique_ptr<Connection> keep_next(std::unique_ptr<Connection> c);
  // Hands a complete request to the workers, or refuses it for overload
  // (503 + Retry-After; the connection stays open and is returned).
  std::unique_ptr<Connection> dispatch(std::unique_ptr<Connection> c);
  // Writes kept response bytes; true once all are written.
  bool flush(Connection& c);
  // The response is written: log it and read the next request or close.
  std::unique_ptr<Connection> response_done(std::unique_ptr<Connection> c);
  void answer(Connection& c, int status, std::string_view code, std::string_view message,
              bool keep_open, std::string_view extra_headers = {});
  // Answers an error and lingers; returns the lingering connection (or null).
  std::unique_ptr<Connection> refuse(std::unique_ptr<Connection> c, const HeadError& e);
  void close_connection(std::unique_ptr<Connection> c);
  void reset_for_next(Connection& c) const;
  // After a response that ends the connection: shut it for writing and let
  // the reactor read and drop what the client still sends, for a bounded
  // time (kLinger), so the client reads the response rather than a reset.
  // Returns the connection for the reactor to hold, or null when closed.
  std::unique_ptr<Connection> linger(std::unique_ptr<Connection> c);
  void watch(Connection& c, uint32_t events) const;
  void unwatch(Connection& c) const;
  void wake_reactor() const;

  FrontDoorOptions options_;
  HeadLimits limits_;
  FrontDoorEvents events_;
  ServeFn serve_;
  int epoll_fd_ = -1;
  int wake_fd_ = -1;
  std::atomic<bool> stopping_{false};
  std::atomic<int64_t> open_{0};

  // Connections handed back by workers (or adopted), for the reactor.
  std::mutex incoming_mutex_;
  std::vector<std::unique_ptr<Connection>> incoming_;

  // Requests ready for a worker, and compute admission.
  mutable std::mutex ready_mutex_;
  std::condition_variable ready_cv_;
  std::deque<std::unique_ptr<Connection>> light_;
  std::deque<std::unique_ptr<Connection>> compute_;
  int compute_running_ = 0;
  int idle_workers_ = 0;  // waiting for a request
  bool workers_stop_ = false;
  DelayAdmission admission_;
  WaitEstimate estimate_;

  std::vector<std::thread> workers_;
  std::thread reactor_;
  std::once_flag shutdown_once_;
};

// Writes a finished request's access-log line: at once, or, on a worker
// serving a front-door connection, when its response has been written (with
// "cut_off" and the bytes written when the write deadline cut it off).
void write_access_line(const std::string& line);

}  // namespace efeplan::server
