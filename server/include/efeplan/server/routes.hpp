// The v1 routes on a cpp-httplib server. Handlers are thin: read the body,
// parse it (api::parse_body), call the api layer or the run service, dump the
// answer. Every error goes through map_exception; unknown routes get 404 and
// known routes with another method 405, both as JSON.
#pragma once

#include <chrono>
#include <functional>
#include <string>
#include <string_view>

#include "efeplan/api/api.hpp"
// After Eigen (via api.hpp): glibc's <resolv.h>, which httplib.h pulls in,
// defines a macro `_res` that breaks Eigen's headers when they come later.
#include <httplib.h>
#include "efeplan/server/config.hpp"
#include "efeplan/server/front_door.hpp"
#include "efeplan/server/metrics.hpp"
#include "efeplan/server/queue.hpp"
#include "efeplan/server/route_table.hpp"
#include "efeplan/server/runs.hpp"
#include "efeplan/server/static_assets.hpp"
#include "efeplan/server/store.hpp"
#include "efeplan/server/sweeps.hpp"
// Last: store.hpp's run states (kQueued, kDone) would shadow the front
// door's enumerators if it came before front_door.hpp.
#include "efeplan/server/agents.hpp"

namespace efeplan::server {

api::Limits limits_from(const Config& config);

class Routes {
 public:
  Routes(const Config& config, Store& store, JobQueue& queue, RunService& runs, Metrics& metrics);

  // Installs the handlers, the error and exception handlers, the logger and
  // the server settings (thread pool, body limit, timeouts).
  void install(httplib::Server& svr);

  // A response the front door wrote itself (overload, timeouts, malformed
  // heads): counted in /metrics and written to the access log.
  void front_door_answered(std::string_view method, std::string_view path, int status,
                           std::string_view code, std::string_view request_id);
  // The front door's connection and admission counts, for /metrics.
  void set_front_door_stats(std::function<FrontDoor::Stats()> stats) {
    front_door_stats_ = std::move(stats);
  }

 private:
  // Starts the request's context; true when it already answered (a header
  // with a control byte: 400; a Content-Encoding: 415).
  bool on_request_start(const httplib::Request& req, httplib::Response& res) const;
  void on_request_end(const httplib::Request& req, const httplib::Response& res);
  // Bodies of 404/405/413/400 responses that cpp-httplib produced itself.
  void fill_error(const httplib::Request& req, httplib::Response& res) const;
  // 401 (no key on /v1/), 405 (known route, other method, with Allow) or
  // 404 for a request no handler took; sets the headers on `res`.
  api::ApiError unrouted(const httplib::Request& req, httplib::Response& res) const;

  // One route of the table: marks its label, reads the body (POST,
  // DELETE), checks the key, calls the handler, compresses the answer.
  void dispatch(const Route& route, const httplib::Request& req, httplib::Response& res,
                const httplib::ContentReader* reader) const;
  std::string read_body(const httplib::Request& req, const httplib::ContentReader& reader) const;

  void serve_static(const httplib::Request& req, httplib::Response& res) const;
  void metrics_text(httplib::Response& res) const;

 public:
  // The handlers of route_table() (route_table.hpp).
  using Params = std::vector<std::string>;
  void health(const httplib::Request&, httplib::Response&, const std::string&,
              const Params&) const;
  void metrics(const httplib::Request&, httplib::Response&, const std::string&,
               const Params&) const;
  void version(const httplib::Request&, httplib::Response&, const std::string&,
               const Params&) const;
  void openapi(const httplib::Request&, httplib::Response&, const std::string&,
               const Params&) const;
  void filter(const httplib::Request&, httplib::Response&, const std::string&,
              const Params&) const;
  void efe(const httplib::Request&, httplib::Response&, const std::string&, const Params&) const;
  void plan(const httplib::Request&, httplib::Response&, const std::string&, const Params&) const;
  void landscape(const httplib::Request&, httplib::Response&, const std::string&,
                 const Params&) const;
  void moments(const httplib::Request&, httplib::Response&, const std::string&,
               const Params&) const;
  void capabilities(const httplib::Request&, httplib::Response&, const std::string&,
                    const Params&) const;
  void submit_run(const httplib::Request&, httplib::Response&, const std::string&,
                  const Params&) const;
  void list_runs(const httplib::Request&, httplib::Response&, const std::string&,
                 const Params&) const;
  void get_run(const httplib::Request&, httplib::Response&, const std::string&,
               const Params&) const;
  void delete_run(const httplib::Request&, httplib::Response&, const std::string&,
                  const Params&) const;
  void submit_sweep(const httplib::Request&, httplib::Response&, const std::string&,
                    const Params&) const;
  void list_sweeps(const httplib::Request&, httplib::Response&, const std::string&,
                   const Params&) const;
  void get_sweep(const httplib::Request&, httplib::Response&, const std::string&,
                 const Params&) const;
  void delete_sweep(const httplib::Request&, httplib::Response&, const std::string&,
                    const Params&) const;
  void cancel_run(const httplib::Request&, httplib::Response&, const std::string&,
                  const Params&) const;
  void trajectories(const httplib::Request&, httplib::Response&, const std::string&,
                    const Params&) const;
  void dashboard(const httplib::Request&, httplib::Response&, const std::string&,
                 const Params&) const;
  // Agents (agents.hpp).
  void create_agent(const httplib::Request&, httplib::Response&, const std::string&,
                    const Params&) const;
  void list_agents(const httplib::Request&, httplib::Response&, const std::string&,
                   const Params&) const;
  void get_agent(const httplib::Request&, httplib::Response&, const std::string&,
                 const Params&) const;
  void delete_agent(const httplib::Request&, httplib::Response&, const std::string&,
                    const Params&) const;
  void step_agent(const httplib::Request&, httplib::Response&, const std::string&,
                  const Params&) const;
  void agent_steps(const httplib::Request&, httplib::Response&, const std::string&,
                   const Params&) const;

 private:
  void compute(const char* route, api::json (*fn)(const api::json&, const api::Limits&),
               bool planner_time, const std::string& body, httplib::Response& res) const;

  const Config& config_;
  api::Limits limits_;
  Store& store_;
  JobQueue& queue_;
  RunService& runs_;
  mutable SweepService sweeps_;
  mutable AgentService agents_;
  Metrics& metrics_;
  StaticAssets static_assets_;
  std::string openapi_text_;
  std::chrono::steady_clock::time_point started_;
  std::function<FrontDoor::Stats()> front_door_stats_;
};

}  // namespace efeplan::server
