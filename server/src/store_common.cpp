// What both stores share: choosing one from --db, and the id arrays of sweeps.
#include <string_view>

#include "efeplan/server/pg_store.hpp"
#include "efeplan/server/sqlite_store.hpp"
#include "efeplan/server/store.hpp"

namespace efeplan::server {

bool is_postgres_uri(const std::string& db) {
  const std::string_view v(db);
  return v.starts_with("postgresql://") || v.starts_with("postgres://");
}

std::string redact_db(const std::string& db) {
  if (!is_postgres_uri(db)) return db;
  // scheme://user:password@host... -> scheme://user:***@host...
  const std::size_t scheme_end = db.find("://") + 3;
  const std::size_t at = db.find('@', scheme_end);
  std::string out = db;
  if (at != std::string::npos) {
    const std::size_t colon = db.find(':', scheme_end);
    if (colon != std::string::npos && colon < at) out = db.substr(0, colon + 1) + "***" + db.substr(at);
  }
  // A password given as a query parameter.
  const std::size_t pw = out.find("password=");
  if (pw != std::string::npos) {
    const std::size_t end = out.find('&', pw);
    out = out.substr(0, pw + 9) + "***" + (end == std::string::npos ? "" : out.substr(end));
  }
  return out;
}

std::unique_ptr<Store> open_store(const std::string& db) {
  if (is_postgres_uri(db)) return std::make_unique<PgStore>(db);
  return std::make_unique<SqliteStore>(db);
}

namespace detail {

std::string join_id_array(const std::vector<std::string>& ids) {
  std::string out = "[";
  for (std::size_t i = 0; i < ids.size(); ++i) {
    for (const char ch : ids[i]) {
      const bool plain = (ch >= '0' && ch <= '9') || (ch >= 'a' && ch <= 'z') ||
                         (ch >= 'A' && ch <= 'Z') || ch == '-' || ch == '_';
      if (!plain) throw StoreError("a run id must be letters, digits, '-' or '_'", StoreError::Kind::kOther);
    }
    out += i > 0 ? ",\"" : "\"";
    out += ids[i];
    out += '"';
  }
  out += ']';
  return out;
}

std::vector<std::string> split_id_array(const std::string& text) {
  std::vector<std::string> out;
  std::size_t i = 0;
  for (;;) {
    const std::size_t open = text.find('"', i);
    if (open == std::string::npos) break;
    const std::size_t close = text.find('"', open + 1);
    if (close == std::string::npos) break;
    out.push_back(text.substr(open + 1, close - open - 1));
    i = close + 1;
  }
  return out;
}

}  // namespace detail

}  // namespace efeplan::server
