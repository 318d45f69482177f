// Disk full: the database lives on a 2 MiB tmpfs mounted for the test, and
// the disk is filled for real (a filler file, then a run's own trials).
//
// - POST /v1/runs answers 507 insufficient_storage, both when SQLite itself
//   reports the full disk and afterwards, when the store refuses new data at
//   once; nothing is half-written.
// - A run whose trials no longer fit ends failed with error "disk_full"
//   (no hang), with progress equal to its stored, whole repetitions.
// - GET routes, /healthz (200: the database still answers reads) and the
//   compute endpoints keep working.
// - A kill -9 and a restart on the full disk: the server starts, the killed
//   run is failed/interrupted and a queued run ends failed/disk_full.
// - Once space is back: PRAGMA integrity_check is ok, the runs stored before
//   are intact, and new runs succeed again.
//
// Needs root (mount); when a tmpfs cannot be mounted the binary says why and
// exits 77, which CTest reports as skipped.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/mount.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <string>

#include "support.hpp"

namespace efeplan::test::hardening {
namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

constexpr std::uintmax_t kKiB = 1024;
constexpr const char* kTmpfsSize = "size=2m,mode=0700";
constexpr std::uintmax_t kStoreReserve = 256 * kKiB;  // Store::Options::reserve_bytes

// A tmpfs mounted on `dir` for the lifetime of the object.
class Tmpfs {
 public:
  explicit Tmpfs(fs::path dir) : dir_(std::move(dir)) {
    std::error_code ec;
    fs::create_directories(dir_, ec);
    if (::mount("efeplan-test", dir_.c_str(), "tmpfs", MS_NOSUID | MS_NODEV, kTmpfsSize) != 0) {
      error_ = std::string("mount -t tmpfs -o ") + kTmpfsSize + " on " + dir_.string() + ": " +
               std::strerror(errno);
    }
  }
  ~Tmpfs() {
    if (error_.empty() && ::umount2(dir_.c_str(), 0) != 0) ::umount2(dir_.c_str(), MNT_DETACH);
  }
  Tmpfs(const Tmpfs&) = delete;
  Tmpfs& operator=(const Tmpfs&) = delete;
  [[nodiscard]] const std::string& error() const { return error_; }

 private:
  fs::path dir_;
  std::string error_;
};

std::uintmax_t available(const fs::path& dir) {
  struct statvfs st {};
  if (::statvfs(dir.c_str(), &st) != 0) return 0;
  return static_cast<std::uintmax_t>(st.f_bavail) * st.f_frsize;
}

// Allocates `bytes` (rounded down to whole pages) more to `file`; what was
// taken. With `bytes` = everything available, the disk is full after it.
std::uintmax_t take_space(const fs::path& file, std::uintmax_t bytes) {
  const int fd = ::open(file.c_str(), O_WRONLY | O_CREAT | O_CLOEXEC, 0600);
  if (fd < 0) return 0;
  const off_t start = ::lseek(fd, 0, SEEK_END);
  bytes -= bytes % 4096;
  std::uintmax_t taken = 0;
  // Halve on ENOSPC: something else may have taken a page meanwhile.
  for (std::uintmax_t chunk = bytes; chunk >= 4096 && taken < bytes;) {
    if (::posix_fallocate(fd, start + static_cast<off_t>(taken), static_cast<off_t>(chunk)) == 0) {
      taken += chunk;
      chunk = std::min(chunk, bytes - taken);
    } else {
      chunk /= 2;
      chunk -= chunk % 4096;
    }
  }
  ::close(fd);
  return taken;
}

std::uintmax_t fill_disk(const fs::path& file) {
  return take_space(file, available(file.parent_path()));
}

json small_run(int seed) {
  json j = json::parse(R"({"name": "fits", "preset": "kouw2024", "scenario": {"steps": 8},
    "agents": ["EFE1", "EFER"], "repetitions": 2})");
  j["seed"] = seed;
  return j;
}

// A slow run (long planning horizon) that is still running when it is killed.
json slow_run() {
  return json::parse(R"({"name": "cut short", "preset": "kouw2024", "scenario": {"horizon": 20},
    "agents": ["EFE1", "EFE2", "EFER"], "repetitions": 300, "seed": 10})");
}

// Far more repetitions than 2 MiB can hold: the run fills the disk itself.
json big_run() {
  return json::parse(R"({"name": "too big for the disk", "preset": "kouw2024",
    "agents": ["EFE1", "EFE2", "EFER"], "repetitions": 300, "seed": 9})");
}

std::string error_code(const Reply& r) {
  return r.body.is_object() && r.body.contains("error") ? r.body["error"].value("code", "") : "";
}

// Reads and compute requests all answer while writes cannot.
void expect_reads_work(const ServerProcess& s, const std::string& run_id,
                       const Repetitions& expected_reps, int expected_runs) {
  auto r = get(s, "/healthz");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->text;
  r = get(s, "/v1/runs");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->text;
  EXPECT_EQ(r->body.value("total", -1), expected_runs) << r->text;
  r = get(s, "/v1/runs/" + run_id);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(r->body.value("status", std::string()), "done");
  const auto reps = repetitions(s, run_id);
  ASSERT_TRUE(reps);
  EXPECT_EQ(*reps, expected_reps);
  r = post(s, "/v1/plan", plan_request());
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->text;
  r = get(s, "/metrics");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
}

TEST(DiskFull, WritesAnswer507ReadsKeepWorkingAndTheDatabaseRecovers) {
  TempDir dir;
  const fs::path disk = dir.path() / "disk";
  Tmpfs tmpfs(disk);
  ASSERT_EQ(tmpfs.error(), "");
  const fs::path db = disk / "runs.db";
  const fs::path filler = disk / "filler";
  {
    ServerProcess server(dir.path(), {"--db", db.string(), "--web-root",
                                      (dir.path() / "web").string(), "--workers", "1"});
    server.start();
    ASSERT_FALSE(HasFatalFailure());
    std::error_code ec;
    EXPECT_EQ(fs::file_size(db.string() + "-reserve", ec), kStoreReserve) << ec.message();

    // Stored while there is room.
    auto r = post(server, "/v1/runs", small_run(1));
    ASSERT_TRUE(r && r->status == 202) << (r ? r->text : "no answer");
    const std::string before = r->body["id"].get<std::string>();
    const auto before_run = wait_finished(server, before, 60s);
    ASSERT_TRUE(before_run);
    ASSERT_EQ(before_run->value("status", std::string()), "done") << before_run->dump();
    const auto before_reps = repetitions(server, before);
    ASSERT_TRUE(before_reps);
    ASSERT_EQ(before_reps->size(), 4U);
    const std::uintmax_t free_before = available(disk);

    // 1. The disk fills up (a filler file) while the server is idle.
    const std::uintmax_t filled = fill_disk(filler);
    const std::uintmax_t free_full = available(disk);
    EXPECT_EQ(free_full, 0U);
    r = post(server, "/v1/runs", small_run(2));  // SQLite reports SQLITE_FULL
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 507) << r->text;
    EXPECT_EQ(error_code(*r), "insufficient_storage") << r->text;
    EXPECT_NE(r->body["error"].value("message", "").find("disk is full"), std::string::npos);
    r = post(server, "/v1/runs", small_run(3));  // refused by the store at once
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 507) << r->text;
    EXPECT_EQ(error_code(*r), "insufficient_storage");
    int answered_507 = 2;
    expect_reads_work(server, before, *before_reps, 1);
    EXPECT_EQ(integrity_check(db), "ok") << "while the disk is full";
    // The first refusal came from SQLite itself, the second from the store.
    EXPECT_NE(server.stderr_text().find("database or disk is full"), std::string::npos);
    EXPECT_NE(server.stderr_text().find("new data is refused"), std::string::npos);

    // 2. Room again, but only for part of a big run: its trials fill the disk.
    fs::remove(filler);
    const std::uintmax_t room_for_run = 600 * kKiB;
    const std::uintmax_t avail = available(disk);
    ASSERT_GT(avail, room_for_run + 2 * kStoreReserve);
    take_space(filler, avail - room_for_run - kStoreReserve);
    const auto t_submit = Clock::now();
    r = post(server, "/v1/runs", big_run());
    ASSERT_TRUE(r && r->status == 202) << (r ? r->text : "no answer");
    const std::string big = r->body["id"].get<std::string>();
    const auto big_run_end = wait_finished(server, big, 90s);
    ASSERT_TRUE(big_run_end) << "the run hung on the full disk";
    const double fail_s = std::chrono::duration<double>(Clock::now() - t_submit).count();
    EXPECT_EQ(big_run_end->value("status", std::string()), "failed") << big_run_end->dump();
    EXPECT_EQ(big_run_end->value("error", std::string()), "disk_full") << big_run_end->dump();
    EXPECT_NE(big_run_end->value("error_message", std::string()).find("disk is full"),
              std::string::npos);
    const int big_completed = (*big_run_end)["progress"].value("completed", -1);
    const int big_total = (*big_run_end)["progress"].value("total", -1);
    EXPECT_GT(big_completed, 0);
    EXPECT_LT(big_completed, big_total);
    const auto t = get(server, "/v1/runs/" + big + "/trajectories?limit=200");
    ASSERT_TRUE(t && t->status == 200);
    EXPECT_EQ(static_cast<int>(t->body["trajectories"].size()), big_completed);
    for (const json& e : t->body["trajectories"]) EXPECT_EQ(trial_shape_problem(e, 30), "");
    r = post(server, "/v1/runs", small_run(4));
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 507) << r->text;
    ++answered_507;
    expect_reads_work(server, before, *before_reps, 2);
    const std::uintmax_t free_after_run = available(disk);

    // 3. Space is back: new runs are stored again.
    fs::remove(filler);
    const std::uintmax_t free_back = available(disk);
    r = post(server, "/v1/runs", small_run(5));
    ASSERT_TRUE(r && r->status == 202) << (r ? r->text : "no answer");
    const std::string after = r->body["id"].get<std::string>();
    const auto after_run = wait_finished(server, after, 60s);
    ASSERT_TRUE(after_run);
    EXPECT_EQ(after_run->value("status", std::string()), "done") << after_run->dump();

    // 4. kill -9 with one run running and one queued, the disk filled while
    //    the server is down, and a restart on the full disk: start-up
    //    recovery (running -> failed/interrupted) and the queued run's start
    //    are status changes that the reserve lets through; the queued run's
    //    first trial is refused, so it ends failed/disk_full instead of
    //    waiting forever.
    r = post(server, "/v1/runs", slow_run());
    ASSERT_TRUE(r && r->status == 202) << (r ? r->text : "no answer");
    const std::string cut = r->body["id"].get<std::string>();
    r = post(server, "/v1/runs", small_run(6));
    ASSERT_TRUE(r && r->status == 202) << (r ? r->text : "no answer");
    const std::string waiting = r->body["id"].get<std::string>();
    ASSERT_TRUE(eventually(
        [&] {
          const auto g = get(server, "/v1/runs/" + cut);
          return g && g->body["progress"].value("completed", 0) >= 1;
        },
        60s));
    server.kill9();
    const std::uintmax_t filled_while_down = fill_disk(filler);
    EXPECT_EQ(available(disk), 0U);
    const auto t_restart = Clock::now();
    server.start();
    ASSERT_FALSE(HasFatalFailure()) << "no start on the full disk";
    const double restart_full_ms =
        std::chrono::duration<double, std::milli>(Clock::now() - t_restart).count();
    const auto cut_run = get(server, "/v1/runs/" + cut);
    ASSERT_TRUE(cut_run);
    EXPECT_EQ(cut_run->body.value("status", std::string()), "failed") << cut_run->text;
    EXPECT_EQ(cut_run->body.value("error", std::string()), "interrupted") << cut_run->text;
    const auto waiting_run = wait_finished(server, waiting, 60s);
    ASSERT_TRUE(waiting_run) << "the queued run never left the queue on the full disk";
    EXPECT_EQ(waiting_run->value("status", std::string()), "failed") << waiting_run->dump();
    EXPECT_EQ(waiting_run->value("error", std::string()), "disk_full") << waiting_run->dump();
    EXPECT_EQ((*waiting_run)["progress"].value("completed", -1), 0);
    r = post(server, "/v1/runs", small_run(7));
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 507) << r->text;
    ++answered_507;
    expect_reads_work(server, before, *before_reps, 5);
    fs::remove(filler);
    r = post(server, "/v1/runs", small_run(8));
    ASSERT_TRUE(r && r->status == 202) << (r ? r->text : "no answer");
    const auto last_run = wait_finished(server, r->body["id"].get<std::string>(), 60s);
    ASSERT_TRUE(last_run);
    EXPECT_EQ(last_run->value("status", std::string()), "done") << last_run->dump();
    EXPECT_EQ(server.stop(SIGTERM), 0);

    // The file, from another connection, and once more through a restart.
    const std::string verdict = integrity_check(db);
    EXPECT_EQ(verdict, "ok");
    const SqlResult counts = sql(db,
                                 "SELECT r.id, r.completed, (SELECT COUNT(*) FROM trials t "
                                 "WHERE t.run_seq = r.seq) FROM runs r ORDER BY r.seq");
    ASSERT_EQ(counts.rows.size(), 6U) << "a refused POST left a row behind";
    for (const auto& row : counts.rows) EXPECT_EQ(row[1], row[2]) << row[0];
    // (The final checkpoint may not fit on 2 MiB: the whole history is still
    // in the -wal since the kill; SQLite keeps it and reads through it.)
    std::error_code wal_ec;
    const std::uintmax_t wal_after_stop = fs::file_size(db.string() + "-wal", wal_ec);
    server.start();
    ASSERT_FALSE(HasFatalFailure());
    expect_reads_work(server, before, *before_reps, 6);
    const auto big_again = get(server, "/v1/runs/" + big);
    ASSERT_TRUE(big_again);
    EXPECT_EQ(big_again->body.value("error", std::string()), "disk_full");
    EXPECT_EQ(big_again->body["progress"].value("completed", -1), big_completed);
    EXPECT_EQ(server.stop(SIGTERM), 0);

    std::printf(
        "disk full: tmpfs %s; free %ju KiB with one run stored, filler took %ju KiB -> %ju "
        "KiB free\n"
        "disk full: %d POST /v1/runs answered 507 insufficient_storage; GET, /healthz, "
        "/v1/plan and /metrics answered 200 meanwhile\n"
        "disk full: a %d-trial run with %ju KiB of room stored %d trials and ended "
        "failed/disk_full %.1f s after its submission (%ju KiB free after it)\n"
        "disk full: space back (%ju KiB free): a new run done\n"
        "disk full: kill -9 with a run running and one queued, %ju KiB filled while down: "
        "restart on the full disk in %.0f ms, running -> failed/interrupted, queued -> "
        "failed/disk_full; a new run done once the space was freed\n"
        "disk full: integrity_check \"%s\" after a clean stop (-wal %ju KiB); no refused POST "
        "left a row\n",
        kTmpfsSize, free_before / kKiB, filled / kKiB, free_full / kKiB, answered_507, big_total,
        room_for_run / kKiB, big_completed, fail_s, free_after_run / kKiB, free_back / kKiB,
        filled_while_down / kKiB, restart_full_ms, verdict.c_str(),
        wal_ec ? 0 : wal_after_stop / kKiB);
  }
}

// The run that filled the disk is deleted on the full disk: the DELETE
// commits (204), its space goes back to the file system, and new runs are
// stored again; /healthz and a plan answer quickly throughout.
TEST(DiskFull, DeletingTheRunThatFilledTheDiskFreesItsSpace) {
  TempDir dir;
  const fs::path disk = dir.path() / "disk";
  Tmpfs tmpfs(disk);
  ASSERT_EQ(tmpfs.error(), "");
  const fs::path db = disk / "runs.db";
  const fs::path filler = disk / "filler";
  ServerProcess server(dir.path(), {"--db", db.string(), "--web-root",
                                    (dir.path() / "web").string(), "--workers", "1"});
  server.start();
  ASSERT_FALSE(HasFatalFailure());
  // Debian's SQLite defaults: secure_delete on, auto_vacuum off. The store's
  // file has incremental vacuum.
  const SqlResult vacuum = sql(db, "PRAGMA auto_vacuum");
  ASSERT_EQ(vacuum.rows.size(), 1U) << vacuum.error;
  EXPECT_EQ(vacuum.rows[0].at(0), "2");

  // A filler leaves room for part of a big run; the run fills the rest.
  const std::uintmax_t room_for_run = 900 * kKiB;
  const std::uintmax_t avail = available(disk);
  ASSERT_GT(avail, room_for_run + 2 * kStoreReserve);
  take_space(filler, avail - room_for_run - kStoreReserve);
  auto r = post(server, "/v1/runs", big_run());
  ASSERT_TRUE(r && r->status == 202) << (r ? r->text : "no answer");
  const std::string big = r->body["id"].get<std::string>();
  const auto end = wait_finished(server, big, 90s);
  ASSERT_TRUE(end);
  EXPECT_EQ(end->value("error", std::string()), "disk_full") << end->dump();
  const int stored = (*end)["progress"].value("completed", -1);
  EXPECT_GT(stored, 0);
  const std::uintmax_t free_full = available(disk);
  r = post(server, "/v1/runs", small_run(1));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 507) << r->text;

  // DELETE on the full disk.
  const auto t0 = Clock::now();
  auto c = server.client();
  auto d = c.Delete(("/v1/runs/" + big).c_str());
  const double delete_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  ASSERT_TRUE(d);
  EXPECT_EQ(d->status, 204) << d->body;
  const std::uintmax_t free_after = available(disk);
  std::error_code ec;
  const std::uintmax_t db_after = fs::file_size(db, ec);
  std::error_code wal_ec;
  const std::uintmax_t wal_after = fs::file_size(db.string() + "-wal", wal_ec);
  EXPECT_GT(free_after, free_full + 300 * kKiB)
      << free_full / kKiB << " KiB free before the delete, " << free_after / kKiB
      << " after; database " << db_after / kKiB << " KiB, -wal " << wal_after / kKiB
      << " KiB\n" << server.stderr_text().substr(server.stderr_text().size() > 3000 ? server.stderr_text().size() - 3000 : 0);
  EXPECT_EQ(get(server, "/v1/runs/" + big)->status, 404);

  // Meanwhile and after: a legitimate client is served at once.
  auto t1 = Clock::now();
  const auto health = get(server, "/healthz");
  const double health_ms = std::chrono::duration<double, std::milli>(Clock::now() - t1).count();
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
  EXPECT_LT(health_ms, 300.0);
  t1 = Clock::now();
  const auto plan = post(server, "/v1/plan", plan_request());
  const double plan_ms = std::chrono::duration<double, std::milli>(Clock::now() - t1).count();
  ASSERT_TRUE(plan);
  EXPECT_EQ(plan->status, 200);
  EXPECT_LT(plan_ms, 1000.0);

  // New runs are stored again, on the space the delete gave back.
  r = post(server, "/v1/runs", small_run(2));
  ASSERT_TRUE(r && r->status == 202) << (r ? r->text : "no answer");
  const auto fits = wait_finished(server, r->body["id"].get<std::string>(), 60s);
  ASSERT_TRUE(fits);
  EXPECT_EQ(fits->value("status", std::string()), "done") << fits->dump();
  EXPECT_EQ(server.stop(SIGTERM), 0);
  EXPECT_EQ(integrity_check(db), "ok");
  std::printf(
      "disk full: the run that filled the disk (%d trials stored, %ju KiB free) deleted on "
      "the full disk in %.0f ms: 204, %ju KiB free after (database %ju KiB); /healthz %.1f ms, "
      "plan %.1f ms; a new run done\n",
      stored, free_full / kKiB, delete_ms, free_after / kKiB, ec ? 0 : db_after / kKiB,
      health_ms, plan_ms);
}

}  // namespace
}  // namespace efeplan::test::hardening

// Skipped (exit 77) where a tmpfs cannot be mounted, with the reason.
int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  {
    const efeplan::test::TempDir probe_dir;
    const efeplan::test::hardening::Tmpfs probe(probe_dir.path() / "probe");
    if (!probe.error().empty()) {
      std::printf(
          "disk-full test skipped: cannot mount a tmpfs for the database (%s); it needs "
          "root with CAP_SYS_ADMIN\n",
          probe.error().c_str());
      return 77;
    }
  }
  return RUN_ALL_TESTS();
}
