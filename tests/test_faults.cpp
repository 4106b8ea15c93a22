// Faults during a study, with the real binary (SHEARSTUDY_BINARY) on a study of four short runs: kill -9 at
// random moments (tools/kill-test.sh), SIGINT and SIGTERM, a second `run` on the same database, a reader
// during the study, and a database that becomes unwritable mid-study (immutable, or a file size limit standing
// in for a full disk). Each must lose no finished run, and the rerun must end with the uninterrupted results,
// bit for bit.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "tests/test_support.h"

namespace shearstudy {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;
using testing_support::ChildProcess;
using testing_support::query;
using testing_support::read_file;
using testing_support::stored_results;

// Four runs of about half a second each on one thread, checkpointed every 0.05 s so that a stop or a kill
// finds checkpoints to resume from.
constexpr const char* kStudy = R"({
  "name": "faults",
  "base": {"box": 5, "max_strain": 6, "min_strain": 3, "sample_interval": 0.05, "check_interval": 0.5,
           "min_samples": 5, "target_error": 0.05, "checkpoint_interval_s": 0.05},
  "grids": [{"C": [0.5, 0.55, 0.6, 0.62], "kstar": [1e4]}]
})";
constexpr double kMaxStrain = 6;
constexpr int kStudyRuns = 4;
constexpr const char* kFinished = "('done', 'not_converged')";

// ---------------------------------------------------------------------------------------------------------
// Processes

// The binary started with `args` in `cwd`, stdout and stderr in NAME.stdout and NAME.stderr there; killed
// when the test is done with it, so that a failed assertion leaves no study running.
ChildProcess start(const std::vector<std::string>& args, const fs::path& cwd, const std::string& name) {
  std::vector<std::string> argv{SHEARSTUDY_BINARY};
  argv.insert(argv.end(), args.begin(), args.end());
  return ChildProcess(argv, {.cwd = cwd,
                             .out = cwd / (name + ".stdout"),
                             .err = cwd / (name + ".stderr"),
                             .limits = {.alarm_s = 0}});
}

// Polls `condition` every few milliseconds while `process` runs; false if it ends first or time runs out.
bool wait_until(ChildProcess& process, const std::function<bool()>& condition, std::chrono::seconds timeout = 30s) {
  const auto deadline = Clock::now() + timeout;
  while (Clock::now() < deadline && process.running()) {
    if (condition()) return true;
    std::this_thread::sleep_for(5ms);
  }
  return false;
}

struct Finished {
  int status = -1;
  std::string out, err;
};

Finished run_to_end(const std::vector<std::string>& args, const fs::path& cwd, const std::string& name) {
  ChildProcess process = start(args, cwd, name);
  const int status = process.wait(60s);
  return {status, process.out(), process.err()};
}

// ---------------------------------------------------------------------------------------------------------
// The database, read as any reader would: a read-only connection of its own per query.

// The number `sql` counts; -1 while the database or its tables are not there.
long long scalar(const fs::path& db, const std::string& sql) {
  const auto rows = query(db, sql);
  return rows && !rows->empty() ? std::stoll(rows->front()) : -1;
}

std::string finished_runs_where() { return fmt::format("r.status in {}", kFinished); }

long long finished_count(const fs::path& db) {
  return scalar(db, fmt::format("select count(*) from runs where status in {}", kFinished));
}

// ---------------------------------------------------------------------------------------------------------
// The study and its uninterrupted results, made once per test process.

struct Reference {
  testing_support::TemporaryDirectory root{"faults"};
  fs::path study = root / "faults.json";
  std::vector<std::string> rows;
  std::string error;

  Reference() {
    std::ofstream(study) << kStudy;
    const Finished made =
        run_to_end({"run", study.string(), "--db", "results.sqlite", "--threads", "1"}, root.fresh("reference"), "run");
    if (made.status != 0) {
      error = fmt::format("the uninterrupted study exited with {}: {}", made.status, made.err);
      return;
    }
    rows = stored_results(root / "reference" / "results.sqlite");
    if (finished_count(root / "reference" / "results.sqlite") != kStudyRuns) error = "the reference is incomplete";
  }
};

const Reference& reference() {
  static const Reference instance;
  return instance;
}

// A fresh working directory for one test, after the reference exists.
fs::path test_directory(const std::string& name) { return reference().root.fresh(name); }

std::vector<std::string> run_args(const std::string& db = "results.sqlite") {
  return {"run", reference().study.string(), "--db", db, "--threads", "1"};
}

std::size_t count_of(const std::string& text, const std::string& part) {
  std::size_t n = 0;
  for (auto at = text.find(part); at != std::string::npos; at = text.find(part, at + part.size())) ++n;
  return n;
}

bool have_tool(const std::string& tool) {
  return std::system(("command -v " + tool + " >/dev/null 2>&1").c_str()) == 0;
}

// Rerunning the study must finish it with exactly the uninterrupted results, in a sound database.
void expect_rerun_completes_bitwise(const fs::path& dir) {
  const fs::path db = dir / "results.sqlite";
  const Finished rerun = run_to_end(run_args(), dir, "rerun");
  EXPECT_EQ(rerun.status, 0) << rerun.out << rerun.err;
  EXPECT_EQ(query(db, "pragma integrity_check"), std::vector<std::string>{"ok"});
  EXPECT_EQ(scalar(db, "select count(*) from runs"), kStudyRuns) << "each run is stored exactly once";
  EXPECT_EQ(finished_count(db), kStudyRuns);
  EXPECT_EQ(scalar(db, "select count(*) from checkpoints"), 0);
  EXPECT_EQ(stored_results(db), reference().rows) << "the results differ from the uninterrupted study's";
}

// Every run that had finished before a fault is still stored, bitwise, and the rerun completes the study.
void expect_finished_runs_kept(const fs::path& dir, const std::vector<std::string>& finished_before) {
  const fs::path db = dir / "results.sqlite";
  EXPECT_EQ(query(db, "pragma integrity_check"), std::vector<std::string>{"ok"});
  const std::vector<std::string> after = stored_results(db, finished_runs_where());
  for (const std::string& row : finished_before)
    EXPECT_NE(std::find(after.begin(), after.end(), row), after.end()) << "lost: " << row;
  expect_rerun_completes_bitwise(dir);
}

#define ASSERT_REFERENCE() ASSERT_EQ(reference().error, "")

// ---------------------------------------------------------------------------------------------------------
// kill -9

TEST(Faults, KillNineAtRandomMomentsLosesNothingAndResumesBitwise) {
  ASSERT_REFERENCE();
  if (!have_tool("sqlite3") || !have_tool("python3") || !have_tool("bash"))
    GTEST_SKIP() << "tools/kill-test.sh needs bash, sqlite3 and python3";
  const fs::path dir = test_directory("kill");
  const fs::path script = fs::path(SHEARSTUDY_TEST_DATA).parent_path() / "tools" / "kill-test.sh";
  const fs::path log = dir / "kill-test.log";
  const std::string command = fmt::format("SHEARSTUDY='{}' THREADS=1 TMPDIR='{}' bash '{}' '{}' 3 7 > '{}' 2>&1",
                                          SHEARSTUDY_BINARY, dir.string(), script.string(),
                                          reference().study.string(), log.string());
  const int status = std::system(command.c_str());
  EXPECT_EQ(status, 0) << read_file(log);
  EXPECT_NE(read_file(log).find("3 kills landed"), std::string::npos) << read_file(log);
}

// ---------------------------------------------------------------------------------------------------------
// SIGINT and SIGTERM

class FaultsSignal : public ::testing::TestWithParam<int> {};

TEST_P(FaultsSignal, StopsGracefullyWithCheckpointsAndTheRerunIsBitwiseIdentical) {
  ASSERT_REFERENCE();
  const int signal = GetParam();
  const fs::path dir = test_directory(fmt::format("signal_{}", signal));
  const fs::path db = dir / "results.sqlite";
  ChildProcess study = start(run_args(), dir, "run");
  // Mid-run: a running run with a checkpoint in the first half of its strain.
  ASSERT_TRUE(wait_until(study, [&] {
    return scalar(db, fmt::format("select count(*) from checkpoints c join runs r on r.id = c.run_id where "
                                  "r.status = 'running' and c.strain < {}",
                                  kMaxStrain / 2)) > 0;
  })) << "no checkpoint of a running run seen";
  const long long checkpointed_run = scalar(db, "select c.run_id from checkpoints c join runs r on r.id = c.run_id "
                                                "where r.status = 'running' order by c.strain limit 1");
  ASSERT_EQ(::kill(study.pid(), signal), 0);
  const auto signalled = Clock::now();
  const int status = study.wait(30s);
  const double stop_seconds = std::chrono::duration<double>(Clock::now() - signalled).count();

  EXPECT_EQ(status, 130) << study.err();
  EXPECT_LT(stop_seconds, 10.0) << "a stop waits for the next sampling chunk only";
  EXPECT_NE(study.err().find("stopping"), std::string::npos) << study.err();
  EXPECT_NE(study.out().find("continue when the same command runs again"), std::string::npos)
      << study.out();
  EXPECT_EQ(query(db, "pragma integrity_check"), std::vector<std::string>{"ok"});
  EXPECT_EQ(scalar(db, "select count(*) from runs where status = 'running'"), 0) << "no run is left running";
  EXPECT_GE(scalar(db, "select count(*) from runs where status = 'interrupted'"), 1);
  EXPECT_EQ(scalar(db, "select count(*) from runs r where status = 'interrupted' and not exists (select 1 from "
                       "checkpoints c where c.run_id = r.id)"),
            0)
      << "every interrupted run has a checkpoint to continue from";
  EXPECT_EQ(query(db, fmt::format("select status from runs where id = {}", checkpointed_run)),
            std::vector<std::string>{"interrupted"})
      << "the run that was running at the signal";
  expect_rerun_completes_bitwise(dir);
}

INSTANTIATE_TEST_SUITE_P(SigintAndSigterm, FaultsSignal, ::testing::Values(SIGINT, SIGTERM),
                         [](const ::testing::TestParamInfo<int>& info) {
                           return std::string(info.param == SIGINT ? "Sigint" : "Sigterm");
                         });

TEST(Faults, SecondSigintExitsAtOnceAndLosesNoFinishedRun) {
  ASSERT_REFERENCE();
  const fs::path dir = test_directory("double_sigint");
  const fs::path db = dir / "results.sqlite";
  ChildProcess study = start(run_args(), dir, "run");
  ASSERT_TRUE(wait_until(study, [&] { return finished_count(db) >= 1; })) << "no run seen finished";
  const std::vector<std::string> finished_before = stored_results(db, finished_runs_where());
  ASSERT_EQ(::kill(study.pid(), SIGINT), 0);
  ASSERT_EQ(::kill(study.pid(), SIGINT), 0);
  const auto signalled = Clock::now();
  EXPECT_EQ(study.wait(30s), 130);
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - signalled).count(), 2.0);
  expect_finished_runs_kept(dir, finished_before);
}

// ---------------------------------------------------------------------------------------------------------
// Concurrent processes

// Two `run`s on one database would each take the other's running runs for what a killed process left and run
// them twice; the writer lock (flock on <db>.lock, engine/store/writer_lock.h) refuses the second one instead.
TEST(Faults, SecondRunOnADatabaseBeingWrittenIsRefusedAndCorruptsNothing) {
  ASSERT_REFERENCE();
  const fs::path dir = test_directory("second_run");
  const fs::path db = dir / "results.sqlite";
  std::ofstream(dir / "other.json") << R"({"name": "other", "base": {"box": 4, "min_strain": 1, "max_strain": 2}})";
  ChildProcess study = start(run_args(), dir, "run");
  ASSERT_TRUE(wait_until(study, [&] { return scalar(db, "select count(*) from runs where status = 'running'") > 0; }))
      << "no run seen running";

  const Finished same = run_to_end(run_args(), dir, "same");
  const Finished other = run_to_end({"run", "other.json", "--db", "results.sqlite", "--threads", "1"}, dir, "other");
  const Finished status = run_to_end({"status", "--db", "results.sqlite"}, dir, "status");
  const bool still_running = study.running();

  for (const Finished* second : {&same, &other}) {
    EXPECT_EQ(second->status, 2) << second->out << second->err;
    EXPECT_EQ(second->out, "");
    EXPECT_EQ(std::count(second->err.begin(), second->err.end(), '\n'), 1) << second->err;
    EXPECT_NE(second->err.find("results.sqlite"), std::string::npos) << second->err;
    EXPECT_NE(second->err.find("another `shearstudy run`"), std::string::npos) << second->err;
  }
  EXPECT_TRUE(still_running) << "the refusals came while the first study ran";
  EXPECT_EQ(status.status, 0) << "a reader is not locked out: " << status.err;
  EXPECT_NE(status.out.find("faults: 4 runs"), std::string::npos) << status.out;

  EXPECT_EQ(study.wait(60s), 0) << study.err();
  EXPECT_FALSE(fs::exists(dir / "results.sqlite.lock")) << "the lock file goes with its holder";
  EXPECT_EQ(scalar(db, "select count(*) from studies"), 1) << "the refused study was not registered";
  EXPECT_EQ(query(db, "pragma integrity_check"), std::vector<std::string>{"ok"});
  EXPECT_EQ(stored_results(db), reference().rows);
}

// Through the sqlite3 shell, as a user would look: a run that is done has all its results and samples, in
// every query made during the study.
TEST(Faults, ReaderDuringAStudySeesOnlyCompleteRuns) {
  ASSERT_REFERENCE();
  if (!have_tool("sqlite3")) GTEST_SKIP() << "needs the sqlite3 shell";
  const fs::path dir = test_directory("reader");
  const fs::path db = dir / "results.sqlite";
  const std::string sql = fmt::format(
      "select (select count(*) from runs where status in {0}), "
      "(select count(*) from runs r where status in {0} and ((select count(*) from results q where q.run_id = r.id) "
      "<> (select count(*) from quantities) or not exists (select 1 from samples s where s.run_id = r.id))), "
      "(select count(*) from summary where status in {0} and (P is null or P_err is null))",
      kFinished);
  const std::string command = fmt::format("sqlite3 '{}' \"{}\" 2>&1", db.string(), sql);
  ChildProcess study = start(run_args(), dir, "run");
  int polls = 0, polls_mid_study = 0;
  std::vector<std::string> bad;
  while (study.running()) {
    std::this_thread::sleep_for(2ms);
    if (!fs::exists(db)) continue;
    FILE* pipe = ::popen(command.c_str(), "r");
    ASSERT_NE(pipe, nullptr);
    char line[256] = {};
    const bool got = std::fgets(line, sizeof line, pipe) != nullptr;
    ::pclose(pipe);
    long long finished = -1, incomplete = -1, incomplete_in_summary = -1;
    if (!got || std::sscanf(line, "%lld|%lld|%lld", &finished, &incomplete, &incomplete_in_summary) != 3)
      continue;  // before the schema exists
    ++polls;
    if (finished > 0 && finished < kStudyRuns) ++polls_mid_study;
    if (incomplete != 0 || incomplete_in_summary != 0) bad.push_back(line);
  }
  EXPECT_EQ(study.wait(60s), 0) << study.err();
  EXPECT_EQ(bad, std::vector<std::string>{}) << "a reader saw a finished run without all its rows";
  EXPECT_GT(polls_mid_study, 0) << "no query fell between the first and the last finished run (" << polls
                                << " queries)";
  EXPECT_EQ(stored_results(db), reference().rows);
}

// ---------------------------------------------------------------------------------------------------------
// The database becomes unwritable mid-study

// Runs the study until a first run has finished, applies `fault`, and expects a clear error naming the database
// and `reason`, exit status 1, every run finished before the fault intact, and, once `lift` has run, a rerun
// that completes the study bitwise.
void expect_fault_mid_study(const std::string& name, const std::function<bool(ChildProcess&, const fs::path&)>& fault,
                            const std::function<void(const fs::path&)>& lift, const std::string& reason) {
  const fs::path dir = test_directory(name);
  const fs::path db = dir / "results.sqlite";
  ChildProcess study = start(run_args(), dir, "run");
  ASSERT_TRUE(wait_until(study, [&] { return finished_count(db) >= 1; })) << "no run seen finished";
  const std::vector<std::string> finished_before = stored_results(db, finished_runs_where());
  const long long finished_before_count = finished_count(db);
  const bool applied = fault(study, db);
  const int status = study.wait(60s);
  lift(db);
  ASSERT_TRUE(applied) << "the fault could not be applied";

  const std::string out = study.out(), err = study.err();
  EXPECT_EQ(status, 1) << out << err;
  ASSERT_LT(finished_before_count, kStudyRuns) << "the study finished before the fault";
  const std::string message = "stopped by a results store error: results store 'results.sqlite': ";
  EXPECT_NE(out.find(message), std::string::npos) << out;
  EXPECT_NE(out.find(reason), std::string::npos) << out;
  EXPECT_EQ(count_of(err, "stopping the study"), 1) << "the error is told once: " << err;
  EXPECT_LE(static_cast<std::size_t>(std::count(out.begin(), out.end(), '\n')), 5u) << "a short summary: " << out;

  expect_finished_runs_kept(dir, finished_before);
}

// chmod does not stop root, nor a process that has the file open already; the immutable attribute stops
// both. It needs CAP_LINUX_IMMUTABLE, and a file system that has the attribute.
TEST(Faults, DatabaseMadeReadOnlyMidStudyStopsWithAClearErrorAndLosesNoFinishedRun) {
  ASSERT_REFERENCE();
  if (!have_tool("chattr")) GTEST_SKIP() << "needs chattr";
  {
    const fs::path probe = test_directory("immutable_probe") / "probe";
    std::ofstream(probe) << "x";
    const bool settable = std::system(fmt::format("chattr +i '{}' 2>/dev/null", probe.string()).c_str()) == 0;
    std::system(fmt::format("chattr -i '{}' 2>/dev/null", probe.string()).c_str());
    if (!settable) GTEST_SKIP() << "cannot set the immutable attribute here (needs root and ext4, xfs, btrfs...)";
  }
  auto files = [](const fs::path& db) { return fmt::format("'{0}' '{0}-wal'", db.string()); };
  expect_fault_mid_study(
      "immutable",
      [&](ChildProcess&, const fs::path& db) {
        return std::system(fmt::format("chattr +i {}", files(db)).c_str()) == 0;
      },
      [&](const fs::path& db) { std::system(fmt::format("chattr -i {} 2>/dev/null", files(db)).c_str()); },
      "cannot be written");
}

// A full disk, without root: the file size limit makes every write that grows a file fail (EFBIG), as a full
// disk does (ENOSPC). prlimit(2) sets it on the running study, so that the first runs are stored first.
TEST(Faults, FullDiskMidStudyStopsWithAClearErrorAndLosesNoFinishedRun) {
  ASSERT_REFERENCE();
  expect_fault_mid_study(
      "file_size_limit",
      [](ChildProcess& study, const fs::path&) {
        struct rlimit limit {};
        if (::prlimit(study.pid(), RLIMIT_FSIZE, nullptr, &limit) != 0) return false;
        limit.rlim_cur = 4096;  // less than one WAL frame: the next transaction cannot be written
        return ::prlimit(study.pid(), RLIMIT_FSIZE, &limit, nullptr) == 0;
      },
      [](const fs::path&) {}, "file size limit");
}

}  // namespace
}  // namespace shearstudy
