// Crash safety: the server is killed with SIGKILL at random moments while
// Monte Carlo runs are being stored, and restarted, again and again.
//
// After every kill a separate SQLite connection (another process's view)
// finds PRAGMA integrity_check "ok", every run's progress counter equal to
// its stored trial rows, and every stored repetition whole (one entry per
// completed step in each array). After every restart each repetition the
// API had acknowledged before the kill (listed by GET /v1/runs/{id}/
// trajectories) is still there with the same JSON, and the runs the kill cut
// short are failed with error "interrupted". At the end, the same requests
// with the same seeds are submitted once more and reproduce every
// acknowledged repetition (timings aside): what was stored is what the
// Monte Carlo computed.
//
// The kill moments come from a seeded generator; the seed is printed and
// EFEPLAN_CRASH_SEED=<seed> repeats a sequence.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "support.hpp"

namespace efeplan::test::hardening {
namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

constexpr int kKills = 24;
constexpr int kRunsInFlight = 3;  // one running, two queued (one worker)

struct Variant {
  json request;
  int steps;  // scenario steps of each repetition
};

// Three experiments of a few seconds each (28 to 40 trials, long planning
// horizons: much planning per stored byte); each is submitted several times
// over the loop.
std::vector<Variant> variants() {
  return {
      {json::parse(R"({"name": "crash loop A", "preset": "kouw2024", "scenario": {"horizon": 10},
          "agents": ["EFE1", "EFE2", "EFER"], "repetitions": 12, "seed": 101})"),
       30},
      {json::parse(R"({"name": "crash loop B", "preset": "kouw2024",
          "scenario": {"steps": 20, "horizon": 12},
          "agents": ["EFE2", "EFER"], "repetitions": 14, "seed": 202})"),
       20},
      {json::parse(R"({"name": "crash loop C", "preset": "kouw2024",
          "scenario": {"steps": 25, "horizon": 10},
          "agents": ["EFEU", "EFE1"], "repetitions": 20, "seed": 303})"),
       25},
  };
}

struct TrackedRun {
  int variant = 0;
  std::string status = "queued";  // as the API last said
  Repetitions acked;              // every repetition the API listed before a kill
  std::set<std::string> whole;    // stored rows already found whole
};

// Sanitizer builds plan several times slower and set EFEPLAN_TEST_TIME_SCALE
// (scripts/sanitize.sh): the random kill window stretches with them, so that
// runs store as many repetitions between kills as on an optimised build.
int time_scale() {
  const char* v = std::getenv("EFEPLAN_TEST_TIME_SCALE");
  const int s = v != nullptr ? std::atoi(v) : 1;
  return s >= 1 ? s : 1;
}

uint32_t loop_seed() {
  if (const char* s = std::getenv("EFEPLAN_CRASH_SEED"); s != nullptr && *s != '\0') {
    return static_cast<uint32_t>(std::stoul(s));
  }
  std::random_device rd;
  return rd();
}

double ms_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

// The rows as the next process finds them after a kill: progress equals the
// stored trials, a done run is complete, each trial is whole, and every
// acknowledged repetition of `checked` is present. Returns the ids of runs
// the file still shows running (the kill cut them short).
std::set<std::string> check_file_after_kill(const fs::path& db,
                                            std::map<std::string, TrackedRun>& runs,
                                            const std::vector<Variant>& vs,
                                            const std::set<std::string>& checked,
                                            int& trials_inspected) {
  std::set<std::string> running;
  const SqlResult rows = sql(db,
                             "SELECT r.id, r.status, r.completed, r.total, "
                             "(SELECT COUNT(*) FROM trials t WHERE t.run_seq = r.seq), "
                             "r.summary IS NOT NULL FROM runs r");
  EXPECT_EQ(rows.error, "");
  for (const auto& row : rows.rows) {
    const std::string& id = row[0];
    const int completed = std::stoi(row[2]);
    const int total = std::stoi(row[3]);
    const int stored = std::stoi(row[4]);
    EXPECT_EQ(completed, stored) << "run " << id
                                 << ": the progress counter disagrees with its rows";
    EXPECT_LE(completed, total) << id;
    if (row[1] == "done") {
      EXPECT_EQ(completed, total) << id;
      EXPECT_EQ(row[5], "1") << "done run " << id << " without a summary";
    }
    if (row[1] == "running") running.insert(id);
    EXPECT_TRUE(runs.count(id) == 1) << "a run nobody submitted: " << id;
  }
  EXPECT_EQ(sql(db, "PRAGMA foreign_key_check").rows.size(), 0U);

  for (const std::string& id : checked) {
    TrackedRun& t = runs.at(id);
    const int steps = vs.at(static_cast<std::size_t>(t.variant)).steps;
    const SqlResult trials = sql(db,
                                 "SELECT t.agent_name, t.rep, t.ok, t.data FROM trials t "
                                 "JOIN runs r ON r.seq = t.run_seq WHERE r.id = ?1",
                                 {id});
    EXPECT_EQ(trials.error, "");
    std::set<std::string> keys;
    for (const auto& tr : trials.rows) {
      const std::string key = tr[0] + "/" + tr[1];
      keys.insert(key);
      // A row never changes once stored (the API comparison checks that).
      if (!t.whole.insert(key).second) continue;
      ++trials_inspected;
      const json data = json::parse(tr[3], nullptr, false);
      EXPECT_FALSE(data.is_discarded()) << id << " " << key << ": the stored JSON does not parse";
      EXPECT_EQ(trial_shape_problem(data, steps), "") << id << " " << key;
      EXPECT_EQ(tr[2] == "1", data.contains("status") && data["status"].value("ok", false))
          << id << " " << key;
    }
    for (const auto& [key, text] : t.acked) {
      EXPECT_EQ(keys.count(key), 1U)
          << "run " << id << ": acknowledged repetition " << key << " is missing from the file";
    }
  }
  return running;
}

// Polls the runs in flight (every 2 ms, up to `limit`) until one is running
// with at least one and at most a third of its trials stored.
bool wait_for_early_progress(const ServerProcess& server, std::map<std::string, TrackedRun>& runs,
                             std::chrono::milliseconds limit) {
  const auto deadline = Clock::now() + limit;
  while (Clock::now() < deadline) {
    int active = 0;
    for (auto& [id, t] : runs) {
      if (finished_status(t.status)) continue;
      const auto r = get(server, "/v1/runs/" + id);
      if (!r || r->status != 200) return false;
      t.status = r->body.value("status", std::string());
      if (finished_status(t.status)) continue;
      ++active;
      const int completed = r->body["progress"].value("completed", 0);
      const int total = r->body["progress"].value("total", 0);
      if (t.status == "running" && completed >= 1 && 3 * completed <= total) return true;
    }
    if (active == 0) return false;
    std::this_thread::sleep_for(2ms);
  }
  return false;
}

TEST(CrashSafety, KillNineLoopKeepsEveryAcknowledgedRepetition) {
  const uint32_t seed = loop_seed();
  std::printf("crash loop: seed %u (EFEPLAN_CRASH_SEED=%u repeats the kill moments)\n", seed, seed);
  std::fflush(stdout);  // before the harness forks
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> wait_ms(0, 2500 * time_scale());
  std::uniform_int_distribution<int> jitter_ms(0, 20);
  const std::vector<Variant> vs = variants();

  TempDir dir;
  const fs::path db = dir.path() / "db" / "runs.db";
  ServerProcess server(
      dir.path(), {"--db", db.string(), "--web-root", (dir.path() / "web").string(), "--workers",
                   "1", "--no-access-log"});
  server.start();
  ASSERT_FALSE(HasFatalFailure());

  std::map<std::string, TrackedRun> runs;
  int submitted = 0;
  int kills_with_running = 0;
  int targeted_kills = 0;
  int targeted_hits = 0;
  int interrupted = 0;
  int resumed_queued = 0;
  int acked_checked = 0;
  int trials_inspected = 0;
  std::map<std::string, int> integrity;
  std::vector<double> restart_ms;
  std::vector<double> kill_after_ms;
  double snapshot_ms = 0, file_check_ms = 0, verify_ms = 0;  // where the loop's time goes
  const auto loop_start = Clock::now();

  for (int k = 0; k < kKills; ++k) {
    int active = 0;
    for (const auto& [id, t] : runs) active += finished_status(t.status) ? 0 : 1;
    for (; active < kRunsInFlight; ++active) {
      const int v = submitted % static_cast<int>(vs.size());
      const auto r = post(server, "/v1/runs", vs[static_cast<std::size_t>(v)].request);
      ASSERT_TRUE(r && r->status == 202) << (r ? r->text : "no answer");
      TrackedRun t;
      t.variant = v;
      runs[r->body.at("id").get<std::string>()] = t;
      ++submitted;
    }

    // Even kills fall at a random moment: any moment will do, a kill right
    // after a submission included. Odd kills first wait (a bounded poll) for
    // a run that has stored its first trials but at most a third of them,
    // then fall 0-20 ms later, so that the loop cuts runs short however fast
    // the machine plans.
    const auto t_wait = Clock::now();
    const bool targeted = k % 2 == 1;
    if (targeted) {
      ++targeted_kills;
      EXPECT_TRUE(wait_for_early_progress(server, runs, 20s))
          << "kill " << k + 1 << ": no run was caught early in its trials";
      std::this_thread::sleep_for(std::chrono::milliseconds(jitter_ms(rng)));
    } else {
      std::this_thread::sleep_for(std::chrono::milliseconds(wait_ms(rng)));
    }
    kill_after_ms.push_back(ms_between(t_wait, Clock::now()));

    // What the API acknowledges as stored, just before the kill.
    const auto t_snapshot = Clock::now();
    std::set<std::string> at_risk;
    for (auto& [id, t] : runs) {
      if (finished_status(t.status)) continue;
      at_risk.insert(id);
      const auto r = get(server, "/v1/runs/" + id);
      ASSERT_TRUE(r && r->status == 200) << id;
      t.status = r->body.value("status", std::string());
      if (r->body["progress"].value("completed", 0) == 0) continue;  // nothing stored yet
      const auto reps = repetitions(server, id);
      ASSERT_TRUE(reps) << id;
      for (const auto& [key, text] : *reps) {
        const auto [it, fresh] = t.acked.emplace(key, text);
        if (!fresh) {
          EXPECT_EQ(it->second, text) << "run " << id << " " << key << " changed";
        }
      }
    }
    server.kill9();
    const auto t_killed = Clock::now();
    snapshot_ms += ms_between(t_snapshot, t_killed);

    const std::string verdict = integrity_check(db);
    ++integrity[verdict];
    EXPECT_EQ(verdict, "ok") << "after kill " << k + 1;
    const std::set<std::string> cut_short =
        check_file_after_kill(db, runs, vs, at_risk, trials_inspected);
    if (!cut_short.empty()) ++kills_with_running;
    if (!cut_short.empty() && targeted) ++targeted_hits;

    const auto t0 = Clock::now();
    file_check_ms += ms_between(t_killed, t0);
    server.start();
    ASSERT_FALSE(HasFatalFailure()) << "restart " << k + 1;
    const auto t_up = Clock::now();
    restart_ms.push_back(ms_between(t0, t_up));

    for (const std::string& id : at_risk) {
      TrackedRun& t = runs.at(id);
      const auto r = get(server, "/v1/runs/" + id);
      ASSERT_TRUE(r && r->status == 200) << id;
      const json& run = r->body;
      t.status = run.value("status", std::string());
      if (cut_short.count(id) == 0 && t.acked.empty()) {
        ++resumed_queued;  // queued at the kill; back on the queue now
        continue;
      }
      const auto reps = repetitions(server, id);
      ASSERT_TRUE(reps) << id;
      if (cut_short.count(id) == 1) {
        ++interrupted;
        EXPECT_EQ(t.status, "failed") << id;
        EXPECT_EQ(run.value("error", std::string()), "interrupted") << run.dump();
        EXPECT_EQ(run["progress"].value("completed", -1), static_cast<int>(reps->size())) << id;
        // (equal when the kill fell between the last trial and the summary)
        EXPECT_LE(run["progress"].value("completed", -1), run["progress"].value("total", -1));
      }
      for (const auto& [key, text] : t.acked) {
        ++acked_checked;
        const auto it = reps->find(key);
        ASSERT_NE(it, reps->end()) << "run " << id << ": acknowledged " << key << " is gone";
        EXPECT_EQ(it->second, text) << "run " << id << ": " << key << " changed";
      }
      for (const auto& [key, text] : *reps) t.acked.emplace(key, text);
    }
    verify_ms += ms_between(t_up, Clock::now());
  }
  const double loop_s = ms_between(loop_start, Clock::now()) / 1000.0;

  // The runs the last restart resumed finish; nothing but an interruption
  // ever failed a run.
  int done = 0;
  int failed = 0;
  for (auto& [id, t] : runs) {
    const auto run = wait_finished(server, id, 120s);
    ASSERT_TRUE(run) << "run " << id << " never finished";
    t.status = run->value("status", std::string());
    if (t.status == "done") {
      ++done;
      EXPECT_EQ((*run)["progress"]["completed"], (*run)["progress"]["total"]);
    } else {
      ++failed;
      EXPECT_EQ(t.status, "failed");
      EXPECT_EQ(run->value("error", std::string()), "interrupted") << run->dump();
    }
  }

  // Every acknowledged repetition of every run, after all the kills.
  int acked_total = 0;
  std::map<std::string, Repetitions> final_reps;
  for (auto& [id, t] : runs) {
    const auto reps = repetitions(server, id);
    ASSERT_TRUE(reps) << id;
    for (const auto& [key, text] : t.acked) {
      ++acked_total;
      const auto it = reps->find(key);
      ASSERT_NE(it, reps->end()) << "run " << id << ": acknowledged " << key << " is gone";
      EXPECT_EQ(it->second, text) << "run " << id << ": " << key << " changed";
    }
    final_reps[id] = *reps;
  }

  // The same requests and seeds once more, uninterrupted: the stored
  // repetitions are the ones the Monte Carlo computes.
  int reproduced = 0;
  int summaries_compared = 0;
  for (std::size_t v = 0; v < vs.size(); ++v) {
    const auto r = post(server, "/v1/runs", vs[v].request);
    ASSERT_TRUE(r && r->status == 202) << (r ? r->text : "no answer");
    const std::string ref_id = r->body.at("id").get<std::string>();
    const auto ref_run = wait_finished(server, ref_id, 120s);
    ASSERT_TRUE(ref_run);
    ASSERT_EQ(ref_run->value("status", std::string()), "done") << ref_run->dump();
    const auto ref = repetitions(server, ref_id);
    ASSERT_TRUE(ref);
    EXPECT_EQ(static_cast<int>(ref->size()), (*ref_run)["progress"].value("total", -1));
    for (const auto& [id, t] : runs) {
      if (t.variant != static_cast<int>(v)) continue;
      for (const auto& [key, text] : final_reps.at(id)) {
        const auto it = ref->find(key);
        ASSERT_NE(it, ref->end()) << key;
        EXPECT_EQ(without_timing(json::parse(text)), without_timing(json::parse(it->second)))
            << "run " << id << " " << key << " differs from the same seed's uninterrupted run";
        ++reproduced;
      }
      if (t.status == "done") {
        const auto got = get(server, "/v1/runs/" + id);
        ASSERT_TRUE(got);
        EXPECT_EQ(without_timing(got->body["summary"]), without_timing((*ref_run)["summary"]));
        ++summaries_compared;
      }
    }
  }

  EXPECT_EQ(server.stop(SIGTERM), 0);
  const std::string final_verdict = integrity_check(db);
  EXPECT_EQ(final_verdict, "ok");

  // The loop really cut runs short, and really had repetitions to lose.
  EXPECT_EQ(targeted_hits, targeted_kills) << "a kill aimed at a running run missed it";
  EXPECT_GE(kills_with_running, kKills / 2);
  EXPECT_GE(interrupted, kKills / 2);
  EXPECT_GE(acked_total, 100);
  EXPECT_EQ(reproduced, [&] {
    int n = 0;
    for (const auto& [id, reps] : final_reps) n += static_cast<int>(reps.size());
    return n;
  }());

  const Spread rs = spread(restart_ms);
  const Spread ks = spread(kill_after_ms);
  std::string verdicts;
  for (const auto& [v, n] : integrity) verdicts += " \"" + v + "\" x" + std::to_string(n);
  std::printf(
      "crash loop: %d kills in %.1f s (kill %.0f..%.0f ms after the last submission, median "
      "%.0f); %d hit a running run, %d of the %d aimed at one\n"
      "crash loop: integrity_check after each kill:%s; final: \"%s\"\n"
      "crash loop: restart to /healthz 200: min %.0f ms, median %.0f ms, max %.0f ms\n"
      "crash loop: %d runs submitted, %d interrupted by a kill (reported failed/interrupted), "
      "%d resumed from the queue; at the end %d done, %d failed\n"
      "crash loop: %d acknowledged repetitions re-checked after restarts, %d checked after the "
      "last one, %d stored trial rows inspected for whole steps\n"
      "crash loop: %d stored repetitions and %d summaries reproduced by re-running the same "
      "seeds\n"
      "crash loop: loop time in API snapshots %.1f s, file checks %.1f s, checks after restart "
      "%.1f s\n",
      kKills, loop_s, ks.min, ks.max, ks.median, kills_with_running, targeted_hits, targeted_kills,
      verdicts.c_str(), final_verdict.c_str(), rs.min, rs.median, rs.max, submitted, interrupted,
      resumed_queued, done, failed, acked_checked, acked_total, trials_inspected, reproduced,
      summaries_compared, snapshot_ms / 1000, file_check_ms / 1000, verify_ms / 1000);
}

}  // namespace
}  // namespace efeplan::test::hardening
