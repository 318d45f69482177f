// Shared pieces of the hardening checks (see support.hpp).
#include "support.hpp"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <algorithm>

namespace efeplan::test::hardening {

SqlResult sql(const fs::path& db, const std::string& query,
              const std::vector<std::string>& params) {
  SqlResult out;
  sqlite3* h = nullptr;
  if (sqlite3_open_v2(db.c_str(), &h, SQLITE_OPEN_READWRITE, nullptr) != SQLITE_OK) {
    out.error = "cannot open " + db.string() + ": " + sqlite3_errmsg(h);
    sqlite3_close(h);
    return out;
  }
  sqlite3_busy_timeout(h, 5000);
  sqlite3_stmt* s = nullptr;
  if (sqlite3_prepare_v2(h, query.c_str(), -1, &s, nullptr) != SQLITE_OK) {
    out.error = sqlite3_errmsg(h);
  } else {
    for (std::size_t i = 0; i < params.size(); ++i) {
      sqlite3_bind_text(s, static_cast<int>(i + 1), params[i].c_str(), -1, SQLITE_TRANSIENT);
    }
    int rc = 0;
    while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
      std::vector<std::string> row;
      for (int c = 0; c < sqlite3_column_count(s); ++c) {
        const auto* t = sqlite3_column_text(s, c);
        row.emplace_back(t != nullptr ? std::string(reinterpret_cast<const char*>(t),
                                                    static_cast<size_t>(sqlite3_column_bytes(s, c)))
                                      : std::string());
      }
      out.rows.push_back(std::move(row));
    }
    if (rc != SQLITE_DONE) out.error = sqlite3_errmsg(h);
  }
  sqlite3_finalize(s);
  sqlite3_close(h);
  return out;
}

std::string integrity_check(const fs::path& db) {
  const SqlResult r = sql(db, "PRAGMA integrity_check");
  if (!r.error.empty()) return "error: " + r.error;
  std::string out;
  for (const auto& row : r.rows) {
    if (!out.empty()) out += "; ";
    out += row.empty() ? std::string() : row[0];
  }
  return out;
}

std::string trial_shape_problem(const json& trial, int steps) {
  if (!trial.is_object()) return "not an object";
  const auto n = trial.value("completed_steps", -1);
  if (n < 0 || n > steps) return "completed_steps " + std::to_string(n);
  const auto size_of = [&](const char* key) -> long {
    const auto it = trial.find(key);
    return it != trial.end() && it->is_array() ? static_cast<long>(it->size()) : -1;
  };
  const std::pair<const char*, long> expected[] = {
      {"true_states", n + 1}, {"estimates", n + 1}, {"controls", n}, {"observations", n},
      {"planned", n},         {"solver_status", n}, {"plan_ms", n},  {"evaluations", n}};
  for (const auto& [key, want] : expected) {
    if (size_of(key) != want) {
      return std::string(key) + " has " + std::to_string(size_of(key)) + " entries for " +
             std::to_string(n) + " completed steps";
    }
  }
  const bool ok = trial.contains("status") && trial["status"].value("ok", false);
  if (ok && n != steps) return "an ok trial stopped at step " + std::to_string(n);
  return "";
}

namespace {

std::optional<Reply> reply_of(const httplib::Result& r) {
  if (!r) return std::nullopt;
  Reply out;
  out.status = r->status;
  out.text = r->body;
  out.body = json::parse(r->body, nullptr, false);
  return out;
}

}  // namespace

std::optional<Reply> get(const ServerProcess& s, const std::string& path) {
  auto c = s.client();
  return reply_of(c.Get(path.c_str()));
}

std::optional<Reply> post(const ServerProcess& s, const std::string& path, const json& body) {
  auto c = s.client();
  return reply_of(c.Post(path.c_str(), api::dump(body), "application/json"));
}

std::optional<Repetitions> repetitions(const ServerProcess& s, const std::string& run_id) {
  // Every page: the server answers a page at a time and names the next.
  Repetitions out;
  long long offset = 0;
  for (int pages = 0; pages < 100000; ++pages) {
    const auto r = get(s, "/v1/runs/" + run_id +
                              "/trajectories?limit=200&offset=" + std::to_string(offset));
    if (!r || r->status != 200 || !r->body.contains("trajectories")) return std::nullopt;
    for (const json& e : r->body["trajectories"]) {
      const std::string key =
          e.value("agent", std::string("?")) + "/" + std::to_string(e.value("rep", -1));
      out[key] = e.dump();
    }
    const json next = r->body.value("next_offset", json(nullptr));
    if (!next.is_number_integer() || next.get<long long>() <= offset) break;
    offset = next.get<long long>();
  }
  return out;
}

bool finished_status(const std::string& status) {
  return status == "done" || status == "failed" || status == "cancelled";
}

std::optional<json> wait_finished(const ServerProcess& s, const std::string& run_id,
                                  std::chrono::milliseconds limit) {
  json run;
  const bool finished = eventually(
      [&] {
        const auto r = get(s, "/v1/runs/" + run_id);
        if (!r || r->status != 200) return false;
        run = r->body;
        return finished_status(run.value("status", std::string()));
      },
      limit);
  if (!finished) return std::nullopt;
  return run;
}

Spread spread(std::vector<double> v) {
  Spread out;
  if (v.empty()) return out;
  std::sort(v.begin(), v.end());
  out.min = v.front();
  out.max = v.back();
  out.median = v[v.size() / 2];
  return out;
}

}  // namespace efeplan::test::hardening
