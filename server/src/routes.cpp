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
#include "efeplan/server/query.hpp"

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
  l.max_moment_samples = c.max_moment_samples;
  l.max_steps = c.max_steps;
  l.max_body = c.max_body;
  l.max_run_cost = c.max_run_cost;
  l.max_run_values = c.max_run_values;
  return l;
}

namespace {

bool is_v1(const std::string& path) { return path == "/v1" || path.rfind("/v1/", 0) == 0; }

// The dashboard's files: every GET path outside /v1 and the service routes.
const char* const kStaticPattern = R"(/(?!v1(?:/|$)).*)";

// The Allow header for a path: the table's methods, or GET and HEAD for a
// static path; nullptr for an unknown /v1/ path.
std::string allowed_for(const std::string& path) {
  std::string allow = allowed_methods(path);
  if (allow.empty() && !is_v1(path)) allow = "GET, HEAD";  // a static path
  return allow;
}

// The route pattern as cpp-httplib's regex: "{name}" -> "([^/]+)", the
// rest literal.
std::string pattern_regex(std::string_view pattern) {
  std::string out;
  for (std::size_t i = 0; i < pattern.size(); ++i) {
    const char c = pattern[i];
    if (c == '{') {
      const std::size_t close = pattern.find('}', i);
      out += "([^/]+)";
      i = close;
    } else if (std::string_view(".[]()*+?^$|\\").find(c) != std::string_view::npos) {
      out += '\\';
      out += c;
    } else {
      out += c;
    }
  }
  return out;
}

// The request's Accept-Encoding as the client sent it. The pre-routing
// handler takes it off the request so that cpp-httplib never compresses a
// response itself (0.11 compresses every text and JSON body with Brotli at
// its highest quality, per request); the routes compress, once or cheaply.
std::string& accepted_encoding() {
  thread_local std::string value;
  return value;
}

// API answers are compressed when larger than a few packets, with a fast
// setting: see server/README.md ("Compression") for the measurements.
constexpr std::size_t kCompressFrom = 4096;
constexpr int kApiGzipLevel = 1;

void compress_answer(httplib::Response& res) {
  // Static files carry their own (precompressed) representations.
  if (res.body.size() < kCompressFrom || res.has_header("Content-Encoding") ||
      res.has_header("ETag")) {
    return;
  }
  const std::string type = res.get_header_value("Content-Type");
  if (type.rfind("application/json", 0) != 0 && type.rfind("text/", 0) != 0) return;
  res.set_header("Vary", "Accept-Encoding");
  if (!accepts_encoding(accepted_encoding(), "gzip")) return;
  auto packed = gzip_compress(res.body, kApiGzipLevel);
  if (!packed || packed->size() >= res.body.size()) return;
  res.body = std::move(*packed);
  res.set_header("Content-Encoding", "gzip");
}

// Whether an If-None-Match value names `etag` (or is "*"); weak
// comparison, as RFC 9110 asks for GET.
bool etag_matches(std::string_view header, std::string_view etag) {
  std::size_t pos = 0;
  while (pos < header.size()) {
    const std::size_t comma = std::min(header.find(',', pos), header.size());
    std::string_view item = header.substr(pos, comma - pos);
    pos = comma + 1;
    while (!item.empty() && item.front() == ' ') item.remove_prefix(1);
    while (!item.empty() && item.back() == ' ') item.remove_suffix(1);
    if (item == "*") return true;
    if (item.rfind("W/", 0) == 0) item.remove_prefix(2);
    if (item == etag) return true;
  }
  return false;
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
      sweeps_(store, runs, SweepService::Options{limits_from(config), config.max_sweep_points}),
      agents_(store, AgentService::Options{limits_from(config), config.max_agents,
                                           config.max_agent_steps}),
      metrics_(metrics),
      static_assets_(config.web_root),
      openapi_text_(api::dump(api::openapi_document(limits_))),
      started_(std::chrono::steady_clock::now()) {
  for (const std::string& problem : static_assets_.problems()) log_error("web root: " + problem);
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
  // The front door has the whole body in memory: one allocation of the
  // declared size instead of a string that doubles its way up (each
  // doubling a copy, and fresh pages to fault in, for a 2 MB body).
  if (!chunked && ec == std::errc() && !declared_too_large) {
    body.reserve(static_cast<std::size_t>(declared));
  }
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
  // The request object is cpp-httplib's own (not const where it lives);
  // see accepted_encoding().
  auto& headers = const_cast<httplib::Headers&>(req.headers);
  accepted_encoding().clear();
  for (auto it = headers.find("Accept-Encoding"); it != headers.end() &&
                                                   it->first == "Accept-Encoding";
       it = headers.erase(it)) {
    if (!accepted_encoding().empty()) accepted_encoding() += ", ";
    accepted_encoding() += it->second.substr(0, 256);
  }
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
  // Every code here is in the error table (api::error_codes()).
  ApiError err = res.status >= 500
                     ? ApiError(500, "internal_error", "internal server error")
                     : ApiError(400, "bad_request", "the HTTP request is malformed");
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
    case 416:
      err = ApiError(416, "range_not_satisfiable",
                     "the Range header does not fit the file (or cannot be read)");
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
  if (const std::string allow = allowed_for(req.path); !allow.empty()) {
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
  const auto asset = static_assets_.find(req.path);
  if (!asset) {
    send_json(res, 404, ApiError(404, "not_found", "no such file").to_json());
    return;
  }
  const StaticAssets::Body& body = StaticAssets::choose(*asset, accepted_encoding());
  // A request naming the current version (index.html's links carry it) may
  // keep the file for a year; anything else revalidates every time.
  const bool versioned =
      !asset->html && req.has_param("v") && req.get_param_value("v") == asset->version;
  res.set_header("Cache-Control", versioned ? "public, max-age=31536000, immutable" : "no-cache");
  res.set_header("ETag", body.etag);
  res.set_header("Last-Modified", asset->last_modified);
  res.set_header("Vary", "Accept-Encoding");
  res.set_header("X-Content-Type-Options", "nosniff");
  // RFC 9110 13.2.2: If-None-Match first; If-Modified-Since only without it.
  // Any representation of the current bytes is still good: a client that
  // holds the gzip one when Brotli is ready keeps it (304 with its ETag).
  bool not_modified = false;
  if (req.has_header("If-None-Match")) {
    const std::string given = req.get_header_value("If-None-Match");
    for (const StaticAssets::Body* b :
         {&asset->identity, asset->gzip ? &*asset->gzip : nullptr,
          asset->brotli ? &*asset->brotli : nullptr}) {
      if (b != nullptr && etag_matches(given, b->etag)) {
        not_modified = true;
        res.headers.erase("ETag");  // set_header adds; one ETag, the one that matched
        res.set_header("ETag", b->etag);
        break;
      }
    }
  } else if (req.has_header("If-Modified-Since")) {
    const auto since = parse_http_date(req.get_header_value("If-Modified-Since"));
    not_modified = since && asset->mtime <= *since;
  }
  if (not_modified) {
    res.status = 304;
    return;
  }
  res.status = 200;
  if (body.coding != nullptr) res.set_header("Content-Encoding", body.coding);
  res.set_content(*body.bytes, asset->content_type);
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
  gauges.push_back({"efeplan_run_queued_cost",
                    "Summed cost of the runs queued or executing, in planner step evaluations "
                    "(at most --max-queued-cost).",
                    "", static_cast<double>(runs_.queued_cost())});
  if (const auto cs = runs_.cluster_stats()) {
    // A shared store (PostgreSQL): this server's trial workers.
    gauges.push_back({"efeplan_cluster_trials_in_flight", "Trials this server is simulating now.",
                      "", static_cast<double>(runs_.cluster_in_flight())});
    gauges.push_back({"efeplan_cluster_trials_recorded",
                      "Trials this server has stored since it started.", "",
                      static_cast<double>(cs->recorded)});
    gauges.push_back({"efeplan_cluster_store_seconds",
                      "Seconds this server's trial workers spent claiming and recording trials.",
                      "", cs->store_seconds});
    gauges.push_back({"efeplan_cluster_simulate_seconds",
                      "Seconds this server's trial workers spent simulating trials.", "",
                      cs->simulate_seconds});
  }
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

// ---------------------------------------------------------------- the table

const std::vector<std::string_view> kNoQuery{};
const std::vector<std::string_view> kListRunsQuery{"status", "name", "limit", "offset"};
const std::vector<std::string_view> kTrajectoriesQuery{"agent", "rep", "limit", "offset"};
const std::vector<std::string_view> kListSweepsQuery{"limit", "offset"};
const std::vector<std::string_view> kListAgentsQuery{"limit", "offset"};
const std::vector<std::string_view> kAgentStepsQuery{"limit", "offset"};

const std::vector<Route>& route_table() {
  static const std::vector<Route> table = {
      {"GET", "/healthz", false, Auth::kOpen, &Routes::health, nullptr},
      {"GET", "/metrics", false, Auth::kOpen, &Routes::metrics, nullptr},
      {"GET", "/v1/version", false, Auth::kKey, &Routes::version, &kNoQuery},
      {"GET", "/v1/openapi.json", false, Auth::kKey, &Routes::openapi, &kNoQuery},
      {"POST", "/v1/filter", true, Auth::kKey, &Routes::filter, &kNoQuery},
      {"POST", "/v1/efe", true, Auth::kKey, &Routes::efe, &kNoQuery},
      {"POST", "/v1/plan", true, Auth::kKey, &Routes::plan, &kNoQuery},
      {"POST", "/v1/landscape", true, Auth::kKey, &Routes::landscape, &kNoQuery},
      {"POST", "/v1/moments", true, Auth::kKey, &Routes::moments, &kNoQuery},
      {"GET", "/v1/capabilities", false, Auth::kKey, &Routes::capabilities, &kNoQuery},
      {"POST", "/v1/runs", true, Auth::kKey, &Routes::submit_run, &kNoQuery},
      {"GET", "/v1/runs", false, Auth::kKey, &Routes::list_runs, &kListRunsQuery},
      {"GET", "/v1/runs/{id}", false, Auth::kKey, &Routes::get_run, &kNoQuery},
      {"DELETE", "/v1/runs/{id}", false, Auth::kKey, &Routes::delete_run, &kNoQuery},
      {"POST", "/v1/runs/{id}/cancel", false, Auth::kKey, &Routes::cancel_run, &kNoQuery},
      {"GET", "/v1/runs/{id}/trajectories", false, Auth::kKey, &Routes::trajectories,
       &kTrajectoriesQuery},
      {"POST", "/v1/sweeps", true, Auth::kKey, &Routes::submit_sweep, &kNoQuery},
      {"GET", "/v1/sweeps", false, Auth::kKey, &Routes::list_sweeps, &kListSweepsQuery},
      {"GET", "/v1/sweeps/{id}", false, Auth::kKey, &Routes::get_sweep, &kNoQuery},
      {"DELETE", "/v1/sweeps/{id}", false, Auth::kKey, &Routes::delete_sweep, &kNoQuery},
      // Agents: a robot in the loop (agents.hpp).
      {"POST", "/v1/agents", true, Auth::kKey, &Routes::create_agent, &kNoQuery},
      {"GET", "/v1/agents", false, Auth::kKey, &Routes::list_agents, &kListAgentsQuery},
      {"GET", "/v1/agents/{id}", false, Auth::kKey, &Routes::get_agent, &kNoQuery},
      {"DELETE", "/v1/agents/{id}", false, Auth::kKey, &Routes::delete_agent, &kNoQuery},
      {"POST", "/v1/agents/{id}/steps", true, Auth::kKey, &Routes::step_agent, &kNoQuery},
      {"GET", "/v1/agents/{id}/steps", false, Auth::kKey, &Routes::agent_steps,
       &kAgentStepsQuery},
      // The dashboard's page; its other files go through the static route
      // registered after the table (the same handler).
      {"GET", "/", false, Auth::kOpen, &Routes::dashboard, nullptr},
  };
  return table;
}

bool route_matches(std::string_view pattern, std::string_view path,
                   std::vector<std::string>* params) {
  if (params != nullptr) params->clear();
  std::size_t p = 0;
  std::size_t q = 0;
  while (p < pattern.size()) {
    if (pattern[p] == '{') {
      const std::size_t close = pattern.find('}', p);
      const std::size_t end = std::min(path.find('/', q), path.size());
      if (end == q) return false;  // an empty segment
      if (params != nullptr) params->emplace_back(path.substr(q, end - q));
      p = close + 1;
      q = end;
    } else {
      if (q >= path.size() || path[q] != pattern[p]) return false;
      ++p;
      ++q;
    }
  }
  return q == path.size();
}

const Route* find_route(std::string_view method, std::string_view path) {
  const std::string_view m = method == "HEAD" ? std::string_view("GET") : method;
  for (const Route& r : route_table()) {
    if (m == r.method && route_matches(r.pattern, path)) return &r;
  }
  return nullptr;
}

std::string allowed_methods(std::string_view path) {
  std::string allow;
  for (const char* method : {"GET", "POST", "DELETE"}) {
    for (const Route& r : route_table()) {
      if (std::string_view(r.method) == method && route_matches(r.pattern, path)) {
        if (!allow.empty()) allow += ", ";
        allow += method;
        if (std::string_view(method) == "GET") allow += ", HEAD";
        break;
      }
    }
  }
  return allow;
}

// ---------------------------------------------------------------- handlers

void Routes::dispatch(const Route& route, const Request& req, Response& res,
                      const httplib::ContentReader* reader) const {
  current_request().route = route.pattern;
  // A body is read (bounded by --max-body) before anything is answered, so
  // the connection's next request starts where this one ends.
  const std::string body = reader != nullptr ? read_body(req, *reader) : std::string();
  if (route.auth == Auth::kKey && !authorized(req, config_.api_key)) {
    throw ApiError(401, "unauthorized",
                   "this server needs 'Authorization: Bearer <key>' on /v1/ requests");
  }
  // A route without query parameters refuses any; those with some check
  // them in their handler (Query), where every mistake is reported at once.
  if (route.query != nullptr && route.query->empty()) Query(req, *route.query).finish();
  std::vector<std::string> params;
  params.reserve(req.matches.size());
  for (std::size_t i = 1; i < req.matches.size(); ++i) params.push_back(req.matches[i].str());
  (this->*route.handler)(req, res, body, params);
  compress_answer(res);
}

void Routes::compute(const char* route, json (*fn)(const json&, const api::Limits&),
                     bool planner_time, const std::string& body, Response& res) const {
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
}

void Routes::filter(const Request&, Response& res, const std::string& body,
                    const Params&) const {
  compute("/v1/filter", &api::filter, false, body, res);
}
void Routes::efe(const Request&, Response& res, const std::string& body, const Params&) const {
  compute("/v1/efe", &api::efe, false, body, res);
}
void Routes::plan(const Request&, Response& res, const std::string& body, const Params&) const {
  compute("/v1/plan", &api::plan, true, body, res);
}
void Routes::landscape(const Request&, Response& res, const std::string& body,
                       const Params&) const {
  compute("/v1/landscape", &api::landscape, false, body, res);
}

void Routes::moments(const Request&, Response& res, const std::string& body,
                     const Params&) const {
  compute("/v1/moments", &api::moments, false, body, res);
}

void Routes::capabilities(const Request&, Response& res, const std::string&,
                          const Params&) const {
  // The registries do not change while the server runs: built once.
  static const std::string text = api::dump(api::capabilities());
  res.status = 200;
  res.set_content(text, "application/json");
  compress_answer(res);
}

void Routes::submit_run(const Request&, Response& res, const std::string& body,
                        const Params&) const {
  const json accepted = runs_.submit(api::parse_body(body, limits_));
  res.set_header("Location", "/v1/runs/" + accepted.at("id").get<std::string>());
  send_json(res, 202, accepted);
}

void Routes::list_runs(const Request& req, Response& res, const std::string&,
                       const Params&) const {
  // Filtered and paged as the OpenAPI document states it: limit 1..100,
  // default 20; next_offset is where the next page starts.
  Query q(req, kListRunsQuery);
  RunFilter filter;
  filter.status = q.choice("status", {"queued", "running", "done", "failed", "cancelled"});
  filter.name = q.text("name", 200);
  const int limit = q.integer("limit", 20, 1, 100);
  const int offset = q.integer("offset", 0, 0, std::numeric_limits<int>::max());
  q.finish();
  send_json(res, 200, runs_.list(filter, limit, offset));
}

void Routes::get_run(const Request&, Response& res, const std::string&,
                     const Params& params) const {
  send_json(res, 200, runs_.get(params.at(0)));
}

void Routes::delete_run(const Request&, Response& res, const std::string&,
                        const Params& params) const {
  runs_.remove(params.at(0));
  res.status = 204;  // removed; no body (the OpenAPI document's deleteRun)
}

void Routes::submit_sweep(const Request&, Response& res, const std::string& body,
                          const Params&) const {
  const json accepted = sweeps_.submit(api::parse_body(body, limits_));
  res.set_header("Location", "/v1/sweeps/" + accepted.at("id").get<std::string>());
  send_json(res, 202, accepted);
}

void Routes::list_sweeps(const Request& req, Response& res, const std::string&,
                         const Params&) const {
  // Paged as the runs are: limit 1..100, default 20; next_offset.
  Query q(req, kListSweepsQuery);
  const int limit = q.integer("limit", 20, 1, 100);
  const int offset = q.integer("offset", 0, 0, std::numeric_limits<int>::max());
  q.finish();
  send_json(res, 200, sweeps_.list(limit, offset));
}

void Routes::get_sweep(const Request&, Response& res, const std::string&,
                       const Params& params) const {
  send_json(res, 200, sweeps_.get(params.at(0)));
}

void Routes::delete_sweep(const Request&, Response& res, const std::string&,
                          const Params& params) const {
  sweeps_.remove(params.at(0));
  res.status = 204;
}

void Routes::cancel_run(const Request&, Response& res, const std::string&,
                        const Params& params) const {
  send_json(res, 200, runs_.cancel(params.at(0)));
}

void Routes::trajectories(const Request& req, Response& res, const std::string&,
                          const Params& params) const {
  Query q(req, kTrajectoriesQuery);
  TrialFilter filter;
  filter.agent_name = q.text("agent", 128);
  if (const auto rep = q.integer("rep", 0, std::numeric_limits<int>::max())) {
    filter.rep = static_cast<int>(*rep);
  }
  // Paged (api.hpp): a default and a largest page, and a byte bound.
  filter.limit = q.integer("limit", api::kTrajectoryPageDefault, 1, api::kTrajectoryPageMax);
  filter.offset = q.integer("offset", 0, 0, std::numeric_limits<int>::max());
  filter.max_bytes = api::kTrajectoryPageBytes;
  q.finish();
  res.status = 200;
  res.set_content(runs_.trajectories(params.at(0), filter), "application/json");
}

// ---------------------------------------------------------------- agents

void Routes::create_agent(const Request&, Response& res, const std::string& body,
                          const Params&) const {
  std::string id;
  const std::string text = agents_.create(api::parse_body(body, limits_), id);
  res.status = 201;
  res.set_header("Location", "/v1/agents/" + id);
  res.set_content(text, "application/json");
}

void Routes::list_agents(const Request& req, Response& res, const std::string&,
                         const Params&) const {
  // Paged as the runs are: limit 1..100, default 20; next_offset.
  Query q(req, kListAgentsQuery);
  const int limit = q.integer("limit", 20, 1, 100);
  const int offset = q.integer("offset", 0, 0, std::numeric_limits<int>::max());
  q.finish();
  send_json(res, 200, agents_.list(limit, offset));
}

void Routes::get_agent(const Request&, Response& res, const std::string&,
                       const Params& params) const {
  send_json(res, 200, agents_.get(params.at(0)));
}

void Routes::delete_agent(const Request&, Response& res, const std::string&,
                          const Params& params) const {
  agents_.remove(params.at(0));
  res.status = 204;
}

void Routes::step_agent(const Request&, Response& res, const std::string& body,
                        const Params& params) const {
  const auto t0 = std::chrono::steady_clock::now();
  std::string text = agents_.step(params.at(0), api::parse_body(body, limits_));
  res.status = 200;
  res.set_header("Server-Timing", "app;dur=" + format_ms(ms_since(t0)));
  res.set_content(std::move(text), "application/json");
}

void Routes::agent_steps(const Request& req, Response& res, const std::string&,
                         const Params& params) const {
  Query q(req, kAgentStepsQuery);
  const int limit = q.integer("limit", 50, 1, 1000);
  const int offset = q.integer("offset", 0, 0, std::numeric_limits<int>::max());
  q.finish();
  res.status = 200;
  res.set_content(agents_.history(params.at(0), limit, offset), "application/json");
}

void Routes::version(const Request&, Response& res, const std::string&, const Params&) const {
  json v = api::version_info();
  // The versions this process runs against (the api layer reports those
  // found at build time).
  if (auto libs = v.find("libraries"); libs != v.end() && libs->is_object()) {
    (*libs)["sqlite"] = sqlite3_libversion();
    (*libs)["cpp_httplib"] = CPPHTTPLIB_VERSION;
  }
  v["store_schema_version"] = kSchemaVersion;
  send_json(res, 200, v);
}

void Routes::openapi(const Request&, Response& res, const std::string&, const Params&) const {
  res.status = 200;
  res.set_content(openapi_text_, "application/json");
}

void Routes::health(const Request&, Response& res, const std::string&, const Params&) const {
  if (!store_.ping()) throw ApiError(503, "unavailable", "the database does not answer");
  json ok = json::object();
  ok["status"] = "ok";
  send_json(res, 200, ok);
}

void Routes::metrics(const Request&, Response& res, const std::string&, const Params&) const {
  metrics_text(res);
}

void Routes::dashboard(const Request& req, Response& res, const std::string&,
                       const Params&) const {
  serve_static(req, res);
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

  for (const Route& route : route_table()) {
    const std::string re = pattern_regex(route.pattern);
    const std::string_view method = route.method;
    if (method == "GET") {
      svr.Get(re, [this, &route](const Request& req, Response& res) {
        dispatch(route, req, res, nullptr);
      });
    } else {
      auto with_body = [this, &route](const Request& req, Response& res,
                                      const httplib::ContentReader& reader) {
        dispatch(route, req, res, &reader);
      };
      if (method == "POST") {
        svr.Post(re, with_body);
      } else {
        svr.Delete(re, with_body);
      }
    }
  }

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

  svr.Get(kStaticPattern, [this](const Request& req, Response& res) { serve_static(req, res); });
}

}  // namespace efeplan::server
