// A real PostgreSQL 15 cluster for tests: Debian's initdb and pg_ctl in a
// temporary folder, run as an unprivileged user (the tests may run as root,
// which PostgreSQL refuses: then as `nobody` through runuser), listening on a
// free loopback port and on a unix socket in the folder. The destructor
// stops it (immediate mode) and removes the folder, on a failed test too.
//
//   PgCluster pg;
//   if (!pg.ok()) GTEST_SKIP() << pg.why();
//   std::string uri = pg.create_database("t1");
//
// EFEPLAN_PG_BIN names another bin folder (default
// /usr/lib/postgresql/15/bin). Every wait is bounded (pg_ctl -w -t).
#pragma once

#include <arpa/inet.h>
#include <libpq-fe.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace efeplan::test {

class PgCluster {
 public:
  struct Options {
    bool fsync = false;  // off for tests: a crash of the machine loses the test, nothing else
  };

  PgCluster() : PgCluster(Options{}) {}
  explicit PgCluster(Options options) : options_(options) {
    const char* bin = std::getenv("EFEPLAN_PG_BIN");
    bin_ = bin != nullptr ? bin : "/usr/lib/postgresql/15/bin";
    if (!std::filesystem::exists(bin_ / "initdb") || !std::filesystem::exists(bin_ / "pg_ctl")) {
      why_ = "PostgreSQL 15 is not installed (no " + (bin_ / "initdb").string() +
             "; apt-get install postgresql-15, or set EFEPLAN_PG_BIN)";
      return;
    }
    std::string tmpl = (std::filesystem::temp_directory_path() / "efeplan-pg-XXXXXX").string();
    if (mkdtemp(tmpl.data()) == nullptr) {
      why_ = "mkdtemp failed";
      return;
    }
    dir_ = tmpl;
    if (geteuid() == 0) {
      // PostgreSQL will not run as root: the cluster belongs to nobody.
      if (!std::filesystem::exists("/usr/sbin/runuser") && !std::filesystem::exists("/sbin/runuser")) {
        why_ = "running as root and runuser is missing (PostgreSQL refuses to run as root)";
        return;
      }
      as_user_ = "runuser -u nobody -- ";
      if (chown(dir_.c_str(), 65534, 65534) != 0) {
        why_ = "cannot hand " + dir_.string() + " to nobody";
        return;
      }
    }
    if (!sh(as_user_ + q(bin_ / "initdb") + " -D " + q(data()) +
            " -U efeplan --auth=trust -E UTF8 --locale=C --no-sync >" + q(dir_ / "initdb.log") +
            " 2>&1")) {
      why_ = "initdb failed: " + tail(dir_ / "initdb.log");
      return;
    }
    for (int attempt = 0; attempt < 3 && !running_; ++attempt) {
      port_ = free_port();
      running_ = start();
    }
    if (!running_) why_ = "pg_ctl start failed: " + tail(dir_ / "server.log");
  }

  ~PgCluster() {
    if (running_) sh(as_user_ + q(bin_ / "pg_ctl") + " -D " + q(data()) + " -m immediate -w -t 30 stop >/dev/null 2>&1");
    if (!dir_.empty()) {
      std::error_code ec;
      std::filesystem::remove_all(dir_, ec);
    }
  }
  PgCluster(const PgCluster&) = delete;
  PgCluster& operator=(const PgCluster&) = delete;

  [[nodiscard]] bool ok() const { return running_; }
  [[nodiscard]] const std::string& why() const { return why_; }
  [[nodiscard]] int port() const { return port_; }
  [[nodiscard]] const std::filesystem::path& dir() const { return dir_; }

  // The URI of database `name` over TCP on loopback.
  [[nodiscard]] std::string uri(const std::string& name = "postgres") const {
    return "postgresql://efeplan@127.0.0.1:" + std::to_string(port_) + "/" + name;
  }

  // Creates database `name` and returns its URI; throws on failure.
  std::string create_database(const std::string& name) {
    exec("postgres", "CREATE DATABASE " + name);
    return uri(name);
  }

  // Runs one statement on `db` and returns the first value of its first row
  // (or ""); throws on failure.
  std::string exec(const std::string& db, const std::string& sql) const {
    PGconn* c = PQconnectdb(uri(db).c_str());
    if (PQstatus(c) != CONNECTION_OK) {
      std::string m = PQerrorMessage(c);
      PQfinish(c);
      throw std::runtime_error("connect: " + m);
    }
    PGresult* r = PQexec(c, sql.c_str());
    const ExecStatusType st = PQresultStatus(r);
    std::string out;
    if (st == PGRES_TUPLES_OK && PQntuples(r) > 0) out = PQgetvalue(r, 0, 0);
    std::string err = PQresultErrorMessage(r);
    PQclear(r);
    PQfinish(c);
    if (st != PGRES_TUPLES_OK && st != PGRES_COMMAND_OK) throw std::runtime_error(sql + ": " + err);
    return out;
  }

  // Stops the server (fast: connections are cut) and starts it again on the
  // same port; false when it did not come back.
  bool restart() {
    if (!stop()) return false;
    running_ = start();
    return running_;
  }
  // immediate = true: as a crash (SIGQUIT to every process, no checkpoint;
  // recovery from the WAL at the next start).
  bool stop(bool immediate = false) {
    if (!running_) return true;
    running_ = !sh(as_user_ + q(bin_ / "pg_ctl") + " -D " + q(data()) + " -m " +
                   (immediate ? "immediate" : "fast") + " -w -t 30 stop >/dev/null 2>&1");
    return !running_;
  }
  // A crash of PostgreSQL and its recovery.
  bool crash_and_restart() {
    if (!stop(true)) return false;
    running_ = start();
    return running_;
  }
  bool start_again() {
    if (!running_) running_ = start();
    return running_;
  }

 private:
  [[nodiscard]] std::filesystem::path data() const { return dir_ / "data"; }

  bool start() {
    const std::string opts = "-p " + std::to_string(port_) + " -k " + dir_.string() +
                             " -c listen_addresses=127.0.0.1 -c max_connections=200" +
                             (options_.fsync ? "" : " -c fsync=off -c synchronous_commit=off");
    return sh(as_user_ + q(bin_ / "pg_ctl") + " -D " + q(data()) + " -l " +
              q(dir_ / "server.log") + " -o '" + opts + "' -w -t 60 start >/dev/null 2>&1");
  }

  static int free_port() {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = 0;
    socklen_t len = sizeof a;
    int port = 0;
    if (::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0 &&
        ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) == 0) {
      port = ntohs(a.sin_port);
    }
    ::close(fd);
    return port;
  }

  static std::string q(const std::filesystem::path& p) { return "'" + p.string() + "'"; }

  static bool sh(const std::string& cmd) {
    const int rc = std::system(cmd.c_str());  // NOLINT(cert-env33-c): fixed commands, quoted paths
    return rc != -1 && WIFEXITED(rc) && WEXITSTATUS(rc) == 0;
  }

  static std::string tail(const std::filesystem::path& p) {
    std::ifstream in(p);
    std::stringstream ss;
    ss << in.rdbuf();
    std::string s = ss.str();
    return s.size() > 600 ? s.substr(s.size() - 600) : s;
  }

  Options options_;
  std::filesystem::path bin_;
  std::filesystem::path dir_;
  std::string as_user_;
  std::string why_;
  int port_ = 0;
  bool running_ = false;
};

}  // namespace efeplan::test
