// The v1 routes (see routes.hpp).
#include "efeplan/server/routes.hpp"

#include <sqlite3.h>

#include <unistd.h>
#include <charconv>
#include <cstdio>
#include <fstream>
#include <mutex>
#include <regex>
#include <sstream>

#include "efeplan/server/http.hpp"

namespace efeplan::server {

using api::ApiError;
using api::json;
using httplib::Request;
using httplib::Response;

api::Limits limits_from(const Config& c) {
  api::Limits l;
  l.max_horizon = c.max_horizon;
  l.max_repetitions = c.max_repetitions;
  l.max_grid = c.max_grid;
  l.max_steps = c.max_steps;
  l.max_body = c.max_body;
  return l;
}

namespace {

// Every route with the methods it answers; used for 405 and its Allow header.
struct KnownRoute {
  std::regex pattern;
  const char* allow;
};

const std::vector<KnownRoute>& known_routes() {
  static const std::vector<KnownRoute> routes = [] {
    std::vector<KnownRoute> r;
    const auto add = [&r](const char* re, const char* allow) {
      r.push_back({std::regex(re), allow});
    };
    add("/healthz", "GET, HEAD");
    add("/metrics", "GET, HEAD");
    add("/v1/version", "GET, HEAD");
    add("/v1/openapi\\.json", "GET, HEAD");
    add("/v1/filter", "POST");
    add("/v1/efe", "POST");
    add("/v1/plan", "POST");
    add("/v1/landscape", "POST");
    add("/v1/runs", "GET, HEAD, POST");
    add("/v1/runs/[^/]+", "GET, HEAD, DELETE");
    add("/v1/runs/[^/]+/trajectories", "GET, HEAD");
    return r;
  }();
  return routes;
}

bool is_v1(const std::string& path) { return path == "/v1" || path.rfind("/v1/", 0) == 0; }

// The dashboard's files: every GET path outside /v1 and the service routes.
const char* const kStaticPattern = R"(/(?!v1(?:/|$)).*)";

const char* allowed_methods(const std::string& path) {
  for (const KnownRoute& r : known_routes()) {
    if (std::regex_match(path, r.pattern)) return r.allow;
  }
  if (!is_v1(path)) return "GET, HEAD";  // a static path
  return nullptr;
}

// ?name=N as an integer in [lo, hi], or `fallback` when absent.
int int_param(const Request& req, const char* name, int fallback, int lo, int hi) {
  if (!req.has_param(name)) return fallback;
  if (req.get_param_value_count(name) > 1) {
    throw ApiError(422, "duplicate_field",
                   std::string("query parameter '") + name + "' is given more than once");
  }
  const std::string v = req.get_param_value(name);
  long long n = 0;
  const char* end = v.data() + v.size();
  auto [p, ec] = std::from_chars(v.data(), end, n);
  if (v.empty() || ec != std::errc() || p != end) {
    throw ApiError(422, "not_an_integer",
                   std::string("query parameter '") + name + "' must be an integer");
  }
  if (n < lo || n > hi) {
    throw ApiError(422, "out_of_range",
                   std::string("query parameter '") + name + "' must be in [" + std::to_string(lo) +
                       ", " + std::to_string(hi) + "]");
  }
  return static_cast<int>(n);
}

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

std::string format_ms(double ms) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3f", ms);
  return buf;
}

// Resident set size of this process, bytes (from /proc/self/statm).
double resident_bytes() {
  std::ifstream statm("/proc/self/statm");
  long long pages_total = 0, pages_resident = 0;
  if (!(statm >> pages_total >> pages_resident)) return 0;
  return static_cast<double>(pages_resident) * static_cast<double>(sysconf(_SC_PAGESIZE));
}

std::mutex& log_mutex() {
  static std::mutex m;
  return m;
}

}  // namespace

Routes::Routes(const Config& config, Store& store, JobQueue& queue, RunService& runs,
               Metrics& metrics)
    : config_(config),
      limits_(limits_from(config)),
      store_(store),
      queue_(queue),
      runs_(runs),
      metrics_(metrics),
      static_files_(config.web_root),
      openapi_text_(api::dump(api::openapi_document(limits_))),
      started_(std::chrono::steady_clock::now()) {}

void Routes::begin(const char* route, const Request& req) const {
  current_request().route = route;
  if (is_v1(req.path) && !authorized(req, config_.api_key)) {
    throw ApiError(401, "unauthorized",
                   "this server needs 'Authorization: Bearer <key>' on /v1/ requests");
  }
}

std::string Routes::read_body(const Request& req, const httplib::ContentReader& reader) const {
  const bool chunked =
      req.get_header_value("Transfer-Encoding").find("chunked") != std::string::npos;
  const std::string length = req.get_header_value("Content-Length");
  std::string body;
  if (!chunked && (length.empty() || length == "0")) return body;  // no body was sent
  unsigned long long declared = 0;
  const auto [p, ec] = std::from_chars(length.data(), length.data() + length.size(), declared);
  const bool declared_too_large = !chunked && ec == std::errc() &&
                                  p == length.data() + length.size() && declared > config_.max_body;
  bool too_large = false;
  // Counts the bytes after any Content-Encoding is undone, so a small
  // compressed body cannot expand past the limit.
  const bool ok = reader([&](const char* data, size_t n) {
    if (body.size() + n > config_.max_body) {
      too_large = true;
      return false;
    }
    body.append(data, n);
    return true;
  });
  if (too_large || declared_too_large) {
    throw ApiError(
        413, "body_too_large",
        "the request body is over the limit of " + std::to_string(config_.max_body) + " bytes");
  }
  if (!ok) throw ApiError(400, "invalid_body", "the request body could not be read");
  return body;
}

bool Routes::on_request_start(const Request& req, Response& res) const {
  RequestContext& ctx = current_request();
  ctx.active = true;
  ctx.start = std::chrono::steady_clock::now();
  ctx.id = make_request_id(req.get_header_value("X-Request-Id"));
  ctx.route = "unmatched";
  res.set_header("X-Request-Id", ctx.id);
  // cpp-httplib percent-decodes header values, so "%0d%0a" arrives as CR LF:
  // no value with a control byte is let through to a handler.
  for (const auto& [name, value] : req.headers) {
    for (const char ch : value) {
      const auto u = static_cast<unsigned char>(ch);
      if (u < 0x20 && ch != '\t') {
        send_json(res, 400,
                  ApiError(400, "invalid_header",
                           "the value of request header '" + printable(name.substr(0, 64)) +
                               "' has a control character")
                      .to_json());
        return true;
      }
    }
  }
  // Bodies are plain JSON; a compressed one is refused before it is read.
  const std::string coding = req.get_header_value("Content-Encoding");
  if (!coding.empty() && coding != "identity") {
    send_json(res, 415,
              ApiError(415, "unsupported_encoding",
                       "request bodies must not be compressed (Content-Encoding '" +
                           printable(coding.substr(0, 32)) + "'); send plain JSON")
                  .to_json());
    return true;
  }
  return false;
}

void Routes::front_door_answered(std::string_view method, std::string_view path, int status,
                                 std::string_view code, std::string_view request_id) {
  const std::string route = code == "overloaded" ? "refused" : "front_door";
  metrics_.observe_request(route, method.empty() ? "-" : method, status, 0.0);
  if (config_.access_log) {
    const std::string text = "access id=" + printable(request_id.empty() ? "-" : request_id) +
                             " method=" + printable(method.empty() ? "-" : method) +
                             " path=" + printable(path.empty() ? "-" : path) +
                             " status=" + std::to_string(status) + " by=front_door code=" +
                             std::string(code) + "\n";
    std::lock_guard lock(log_mutex());
    std::fwrite(text.data(), 1, text.size(), stderr);
  }
}

void Routes::on_request_end(const Request& req, const Response& res) {
  RequestContext& ctx = current_request();
  if (!ctx.active) {  // cpp-httplib answered before routing (malformed request)
    ctx.start = std::chrono::steady_clock::now();
    ctx.id = make_request_id("");
    ctx.route = "unmatched";
  }
  const double ms = ms_since(ctx.start);
  metrics_.observe_request(ctx.route, req.method, res.status, ms / 1000.0);
  if (config_.access_log) {
    // Never headers or the query string: the API key and anything secret
    // stay out of the log.
    char line[256];
    std::snprintf(line, sizeof line, " status=%d ms=%.3f bytes=%zu", res.status, ms,
                  res.body.size());
    const std::string text = "access id=" + ctx.id + " method=" + printable(req.method) +
                             " path=" + printable(req.path.substr(0, 512)) + line + "\n";
    write_access_line(text);  // once the response is written (front_door.hpp)
  }
  ctx.active = false;
}

void Routes::fill_error(const Request& req, Response& res) const {
  RequestContext& ctx = current_request();
  if (ctx.active && !ctx.id.empty() && !res.has_header("X-Request-Id")) {
    res.set_header("X-Request-Id", ctx.id);
  }
  ApiError err(res.status, "http_error", "the request failed");
  switch (res.status) {
    case 404:
      err = unrouted(req, res);
      break;
    case 413:
      err = ApiError(
          413, "body_too_large",
          "the request body is over the limit of " + std::to_string(config_.max_body) + " bytes");
      break;
    case 414:
      err = ApiError(414, "uri_too_long", "the request URI is too long");
      break;
    case 400:
      err = ApiError(400, "bad_request", "the HTTP request is malformed");
      break;
    default:
      break;
  }
  res.set_content(api::dump(err.to_json()), "application/json");
}

ApiError Routes::unrouted(const Request& req, Response& res) const {
  if (is_v1(req.path) && !authorized(req, config_.api_key)) {
    res.status = 401;
    res.set_header("WWW-Authenticate", "Bearer realm=\"efeplan\"");
    return {401, "unauthorized",
            "this server needs 'Authorization: Bearer <key>' on /v1/ requests"};
  }
  // A GET or HEAD outside /v1/ that the static route did not take (a path
  // the pattern cannot match, such as one with a decoded newline) is a
  // missing file, not a wrong method.
  if (!is_v1(req.path) && (req.method == "GET" || req.method == "HEAD")) {
    res.status = 404;
    return {404, "not_found", "no such file"};
  }
  if (const char* allow = allowed_methods(req.path)) {
    res.status = 405;
    res.set_header("Allow", allow);
    return {405, "method_not_allowed",
            req.method + " is not allowed on this route; allowed: " + allow};
  }
  res.status = 404;
  return {404, "not_found", "no such route"};
}

void Routes::serve_static(const Request& req, Response& res) const {
  current_request().route = "static";
  auto file = static_files_.resolve(req.path);
  if (!file) {
    send_json(res, 404, ApiError(404, "not_found", "no such file").to_json());
    return;
  }
  std::error_code ec;
  const auto size = std::filesystem::file_size(*file, ec);
  std::ifstream in(*file, std::ios::binary);
  if (ec || !in) throw std::runtime_error("cannot read " + file->string());
  std::string data(static_cast<std::size_t>(size), '\0');
  in.read(data.data(), static_cast<std::streamsize>(size));
  data.resize(static_cast<std::size_t>(in.gcount()));
  res.status = 200;
  res.set_header("X-Content-Type-Options", "nosniff");
  res.set_header("Cache-Control", "no-cache");
  res.set_content(data, std::string(StaticFiles::content_type(*file)));
}

void Routes::metrics_text(Response& res) const {
  std::vector<Metrics::Gauge> gauges;
  for (const auto& [status, n] : store_.count_by_status()) {
    gauges.push_back({"efeplan_runs", "Stored runs by status.", "status=\"" + status + "\"",
                      static_cast<double>(n)});
  }
  gauges.push_back({"efeplan_run_queue_depth", "Runs waiting for a worker.", "",
                    static_cast<double>(queue_.waiting())});
  gauges.push_back({"efeplan_run_queue_capacity", "Runs that may wait for a worker.", "",
                    static_cast<double>(queue_.capacity())});
  gauges.push_back({"efeplan_runs_executing", "Runs a worker is executing now.", "",
                    static_cast<double>(queue_.running())});
  gauges.push_back(
      {"efeplan_run_workers", "Run worker threads.", "", static_cast<double>(queue_.workers())});
  if (front_door_stats_) {
    const FrontDoor::Stats fd = front_door_stats_();
    gauges.push_back({"efeplan_http_open_connections", "Open client connections.", "",
                      static_cast<double>(fd.open_connections)});
    gauges.push_back({"efeplan_http_compute_executing",
                      "Compute requests executing (at most --max-inflight).", "",
                      static_cast<double>(fd.compute_running)});
    gauges.push_back({"efeplan_http_compute_waiting",
                      "Compute requests waiting (at most --max-queued).", "",
                      static_cast<double>(fd.compute_waiting)});
  }
  gauges.push_back(
      {"efeplan_process_resident_memory_bytes", "Resident set size.", "", resident_bytes()});
  gauges.push_back({"efeplan_uptime_seconds", "Seconds since the server started.", "",
                    ms_since(started_) / 1000.0});
  res.status = 200;
  res.set_content(metrics_.render(gauges), "text/plain; version=0.0.4; charset=utf-8");
}

void Routes::install(httplib::Server& svr) {
  // Threads, connections and admission are the front door's (HttpServer).
  svr.set_payload_max_length(config_.max_body);
  svr.set_keep_alive_max_count(static_cast<size_t>(config_.keep_alive_max));
  svr.set_keep_alive_timeout(5);
  svr.set_read_timeout(10, 0);
  svr.set_write_timeout(10, 0);
  svr.set_tcp_nodelay(true);

  svr.set_pre_routing_handler([this](const Request& req, Response& res) {
    return on_request_start(req, res) ? httplib::Server::HandlerResponse::Handled
                                      : httplib::Server::HandlerResponse::Unhandled;
  });
  svr.set_logger([this](const Request& req, const Response& res) { on_request_end(req, res); });
  svr.set_exception_handler(map_exception);
  svr.set_error_handler(
      httplib::Server::HandlerWithResponse([this](const Request& req, Response& res) {
        if (!res.body.empty()) return httplib::Server::HandlerResponse::Unhandled;  // ours
        fill_error(req, res);
        return httplib::Server::HandlerResponse::Handled;
      }));

  // POST /v1/{filter,efe,plan,landscape}: body -> api -> JSON.
  const auto compute = [this](const char* route, json (*fn)(const json&, const api::Limits&),
                              bool planner_time) {
    return [this, route, fn, planner_time](const Request& req, Response& res,
                                           const httplib::ContentReader& reader) {
      current_request().route = route;
      const std::string body = read_body(req, reader);
      begin(route, req);
      const auto t0 = std::chrono::steady_clock::now();
      const json response = fn(api::parse_body(body, limits_), limits_);
      std::string text = api::dump(response);
      std::string timing = "app;dur=" + format_ms(ms_since(t0));
      if (planner_time) {
        const auto solver = response.find("solver");
        if (solver != response.end() && solver->is_object()) {
          const auto t = solver->find("time_ms");
          if (t != solver->end() && t->is_number()) {
            const double planner_ms = t->get<double>();
            metrics_.observe_planner(route, planner_ms / 1000.0);
            timing += ", planner;dur=" + format_ms(planner_ms);
          }
        }
      }
      res.status = 200;
      res.set_header("Server-Timing", timing);
      res.set_content(text, "application/json");
    };
  };
  svr.Post("/v1/filter", compute("/v1/filter", &api::filter, false));
  svr.Post("/v1/efe", compute("/v1/efe", &api::efe, false));
  svr.Post("/v1/plan", compute("/v1/plan", &api::plan, true));
  svr.Post("/v1/landscape", compute("/v1/landscape", &api::landscape, false));

  svr.Post("/v1/runs",
           [this](const Request& req, Response& res, const httplib::ContentReader& reader) {
             current_request().route = "/v1/runs";
             const std::string body = read_body(req, reader);
             begin("/v1/runs", req);
             const json accepted = runs_.submit(api::parse_body(body, limits_));
             res.set_header("Location", "/v1/runs/" + accepted.at("id").get<std::string>());
             send_json(res, 202, accepted);
           });
  svr.Get("/v1/runs", [this](const Request& req, Response& res) {
    begin("/v1/runs", req);
    // Paging as the OpenAPI document states it: limit 1..100, default 20.
    const int limit = int_param(req, "limit", 20, 1, 100);
    const int offset = int_param(req, "offset", 0, 0, std::numeric_limits<int>::max());
    send_json(res, 200, runs_.list(limit, offset));
  });
  svr.Get(R"(/v1/runs/([^/]+)/trajectories)", [this](const Request& req, Response& res) {
    begin("/v1/runs/{id}/trajectories", req);
    TrialFilter filter;
    if (req.has_param("agent")) {
      const std::string agent = req.get_param_value("agent");
      if (agent.empty() || agent.size() > 128) {
        throw ApiError(422, "invalid_value", "query parameter 'agent' must name an agent");
      }
      filter.agent_name = agent;
    }
    if (req.has_param("rep")) {
      filter.rep = int_param(req, "rep", 0, 0, std::numeric_limits<int>::max());
    }
    filter.limit = int_param(req, "limit", -1, 1, std::numeric_limits<int>::max());
    filter.offset = int_param(req, "offset", 0, 0, std::numeric_limits<int>::max());
    send_json(res, 200, runs_.trajectories(req.matches[1].str(), filter));
  });
  svr.Get(R"(/v1/runs/([^/]+))", [this](const Request& req, Response& res) {
    begin("/v1/runs/{id}", req);
    send_json(res, 200, runs_.get(req.matches[1].str()));
  });
  svr.Delete(R"(/v1/runs/([^/]+))",
             [this](const Request& req, Response& res, const httplib::ContentReader& reader) {
               current_request().route = "/v1/runs/{id}";
               (void)read_body(req, reader);  // a DELETE has no body; drain one if sent
               begin("/v1/runs/{id}", req);
               runs_.remove(req.matches[1].str());
               res.status = 204;  // removed; no body (the OpenAPI document's deleteRun)
             });

  // Any other DELETE, PUT or PATCH: answered here, because cpp-httplib 0.11
  // would otherwise wait for a body that a request without Content-Length
  // never sends.
  const auto unrouted_with_body = [this](const Request& req, Response& res,
                                         const httplib::ContentReader& reader) {
    (void)read_body(req, reader);
    throw unrouted(req, res);
  };
  svr.Delete(".*", unrouted_with_body);
  svr.Put(".*", unrouted_with_body);
  svr.Patch(".*", unrouted_with_body);

  svr.Get("/v1/version", [this](const Request& req, Response& res) {
    begin("/v1/version", req);
    json v = api::version_info();
    // The versions this process runs against (the api layer reports those
    // found at build time).
    if (auto libs = v.find("libraries"); libs != v.end() && libs->is_object()) {
      (*libs)["sqlite"] = sqlite3_libversion();
      (*libs)["cpp_httplib"] = CPPHTTPLIB_VERSION;
    }
    v["store_schema_version"] = kSchemaVersion;
    send_json(res, 200, v);
  });
  svr.Get("/v1/openapi.json", [this](const Request& req, Response& res) {
    begin("/v1/openapi.json", req);
    res.status = 200;
    res.set_content(openapi_text_, "application/json");
  });
  svr.Get("/healthz", [this](const Request& req, Response& res) {
    begin("/healthz", req);
    if (!store_.ping()) throw ApiError(503, "unavailable", "the database does not answer");
    json ok = json::object();
    ok["status"] = "ok";
    send_json(res, 200, ok);
  });
  svr.Get("/metrics", [this](const Request& req, Response& res) {
    begin("/metrics", req);
    metrics_text(res);
  });
  svr.Get(kStaticPattern, [this](const Request& req, Response& res) { serve_static(req, res); });
}

}  // namespace efeplan::server
