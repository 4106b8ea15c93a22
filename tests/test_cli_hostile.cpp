// The command line against hostile surroundings, through the real binary (SHEARSTUDY_BINARY): stdout or stderr
// that refuses every write (/dev/full), a pipe whose reader is gone, SIGHUP and SIGPIPE in the middle of a study,
// a volume fraction that leaves fewer than two particles, snapshots closer than one time step, odd --out prefixes,
// a database name the shell would split, and the README's command lines against what each command accepts.
#include <gtest/gtest.h>
#include <signal.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "tests/test_support.h"

namespace shearstudy {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace testing_support;
using namespace std::chrono_literals;

bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

// A study of `runs` runs (C values) that each take a few seconds: ~60 particles to strain 40, never converged
// before it (min_strain = max_strain), so that a signal lands while runs are running.
json slow_study(const std::string& name, const json& C_values) {
  json study = tiny_study(name, C_values, json::array({1e3}));
  study["base"]["min_strain"] = 40;
  study["base"]["max_strain"] = 40;
  study["base"]["checkpoint_interval_s"] = 0.2;
  return study;
}

void write_study(const fs::path& path, const json& study) { write_file(path, study.dump(2)); }

// The binary started with stdout and stderr in files of its own (or /dev/full), in `cwd`.
ChildProcess start_binary(const std::vector<std::string>& args, const fs::path& cwd, const fs::path& out,
                          const fs::path& err) {
  std::vector<std::string> argv{SHEARSTUDY_BINARY};
  argv.insert(argv.end(), args.begin(), args.end());
  return ChildProcess(argv, ChildSetup{.cwd = cwd, .out = out, .err = err});
}

bool wait_until(ChildProcess& process, const std::function<bool()>& condition, std::chrono::seconds timeout = 60s) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    if (condition()) return true;
    if (!process.running()) return condition();
    std::this_thread::sleep_for(20ms);
  }
  return false;
}

std::int64_t runs_with_status(const fs::path& db, const std::string& status) {
  const auto rows = query(db, fmt::format("select count(*) from runs where status = '{}'", status));
  return rows && !rows->empty() ? std::stoll(rows->front()) : -1;
}

class CliHostile : public ::testing::Test {
 protected:
  // One database of a finished tiny study, copied into the cases that read one.
  static void SetUpTestSuite() {
    root_.emplace("cli_hostile");
    const fs::path dir = root_->fresh("store");
    write_study(dir / "tiny.json", tiny_study("tiny", json::array({0.5, 0.55}), json::array({1e3})));
    const ProcessResult made = run_binary({"run", "tiny.json", "--db", "results.sqlite", "--quiet"}, dir);
    store_error_ = made.status == 0 ? "" : "making the tiny store failed: " + made.err;
  }
  static void TearDownTestSuite() { root_.reset(); }

  fs::path case_directory(const std::string& name) {
    const fs::path dir = root_->fresh(name);
    fs::copy_file(root_->path() / "store" / "results.sqlite", dir / "results.sqlite");
    fs::copy_file(root_->path() / "store" / "tiny.json", dir / "tiny.json");
    return dir;
  }

  static inline std::optional<TemporaryDirectory> root_;
  static inline std::string store_error_;
};

// ---- stdout and stderr that refuse every write

struct OutputCase {
  std::string name;
  std::vector<std::string> args;
};

std::vector<OutputCase> output_cases() {
  return {
      {"parameters_json", {"parameters", "--json"}},
      {"parameters_table", {"parameters"}},
      {"validate", {"validate", "tiny.json"}},
      {"status", {"status", "--db", "results.sqlite"}},
      {"analyze_balance_json", {"analyze", "balance", "--db", "results.sqlite", "--json"}},
      {"analyze_transition_json", {"analyze", "transition", "--db", "results.sqlite", "--json"}},
      {"simulate_json", {"simulate", "--C", "0.5", "--kstar", "1e3", "--box", "4", "--strain", "0.2", "--json"}},
      {"help", {"--help"}},
      {"run_finished_study", {"run", "tiny.json", "--db", "results.sqlite"}},
  };
}

TEST_F(CliHostile, StdoutThatRefusesEveryWriteIsExitOneWithAMessageOnStderr) {
  ASSERT_EQ(store_error_, "");
  for (const OutputCase& c : output_cases()) {
    SCOPED_TRACE(c.name);
    const fs::path dir = case_directory("full_out_" + c.name);
    ChildProcess process = start_binary(c.args, dir, "/dev/full", dir / "err.txt");
    const int status = process.wait(120s);
    EXPECT_EQ(status, 1) << process.err();
    EXPECT_TRUE(contains(process.err(), "shearstudy: cannot write to stdout"))
        << process.err();
  }
}

TEST_F(CliHostile, StderrThatRefusesEveryWriteIsNoCrashAndSaysSoOnStdout) {
  ASSERT_EQ(store_error_, "");
  // Commands that fail and say why on stderr: the message is lost, the process must not abort.
  const std::vector<OutputCase> failing = {
      {"status_missing_db", {"status", "--db", "missing.sqlite"}},
      {"validate_missing_file", {"validate", "missing.json"}},
      {"analyze_missing_db", {"analyze", "balance", "--db", "missing.sqlite"}},
      {"run_missing_study", {"run", "missing.json", "--db", "new.sqlite"}},
  };
  for (const OutputCase& c : failing) {
    SCOPED_TRACE(c.name);
    const fs::path dir = case_directory("full_err_" + c.name);
    ChildProcess process = start_binary(c.args, dir, dir / "out.txt", "/dev/full");
    const int status = process.wait(60s);
    EXPECT_TRUE(status == 1 || status == 2) << "status " << status << ", stdout: " << process.out();
    EXPECT_TRUE(contains(process.out(), "shearstudy: cannot write to stderr")) << process.out();
    EXPECT_FALSE(fs::exists(dir / "new.sqlite"));
  }
  // A study whose progress lines cannot be written still runs to its end; the lost stream makes the status 1.
  const fs::path dir = case_directory("full_err_run");
  write_study(dir / "other.json", tiny_study("other", json::array({0.5}), json::array({1e3})));
  ChildProcess process = start_binary({"run", "other.json", "--db", "other.sqlite"}, dir, dir / "out.txt", "/dev/full");
  EXPECT_EQ(process.wait(120s), 1) << process.out();
  EXPECT_TRUE(contains(process.out(), "shearstudy: cannot write to stderr")) << process.out();
  EXPECT_EQ(runs_with_status(dir / "other.sqlite", "done") + runs_with_status(dir / "other.sqlite", "not_converged"),
            1);
}

// A closed descriptor 1 would be taken by the first file the command opens (the writer lock, a snapshot, a
// socket), and the summary printed into it.
TEST_F(CliHostile, StdoutClosedAtStartIsAFailedWriteNotAWriteIntoAFile) {
  ASSERT_EQ(store_error_, "");
  const fs::path dir = case_directory("closed_stdout");
  const ProcessResult run = run_process(
      {"/bin/bash", "-c", fmt::format("'{}' run tiny.json --db results.sqlite >&-", SHEARSTUDY_BINARY)}, dir);
  EXPECT_EQ(run.status, 1) << run.err;
  EXPECT_TRUE(contains(run.err, "shearstudy: cannot write to stdout: it was closed when the command started"))
      << run.err;
  const ProcessResult snapshot = run_process(
      {"/bin/bash", "-c",
       fmt::format("'{}' snapshot --C 0.5 --kstar 1e3 --box 4 --strain 0.1 --count 2 --every 0.05 --no-png >&-",
                   SHEARSTUDY_BINARY)},
      dir);
  EXPECT_EQ(snapshot.status, 1) << snapshot.err;
  for (int k = 0; k < 2; ++k) {
    const std::string vtp = read_file(dir / fmt::format("snapshot_{}_particles.vtp", k));
    EXPECT_TRUE(vtp.starts_with("<?xml version=\"1.0\"?>\n") && vtp.ends_with("</VTKFile>\n"))
        << "snapshot " << k << " holds other bytes";
  }
  // Nothing was to be written to stderr: closed, it is no failure.
  const ProcessResult status = run_process(
      {"/bin/bash", "-c", fmt::format("'{}' status --db results.sqlite 2>&-", SHEARSTUDY_BINARY)}, dir);
  EXPECT_EQ(status.status, 0) << status.out;
}

// ---- A pipe whose reader is gone, SIGHUP and SIGPIPE

// After the stop: no run left running, every interrupted run has a checkpoint, the lock is free (a second run
// continues and finishes the study).
void expect_stopped_cleanly_and_resumable(const fs::path& dir, const std::string& study, const std::string& db) {
  const fs::path db_path = dir / db;
  EXPECT_EQ(runs_with_status(db_path, "running"), 0) << "a run was left running";
  EXPECT_GE(runs_with_status(db_path, "interrupted") + runs_with_status(db_path, "pending"), 1);
  EXPECT_EQ(query(db_path, "select count(*) from runs r where status = 'interrupted' and not exists (select 1 from "
                           "checkpoints c where c.run_id = r.id)"),
            std::vector<std::string>{"0"})
      << "every interrupted run has a checkpoint to continue from";
  const ProcessResult rerun = run_binary({"run", study, "--db", db, "--quiet", "--threads", "1"}, dir, {.alarm_s = 300});
  EXPECT_EQ(rerun.status, 0) << rerun.err;
  EXPECT_EQ(runs_with_status(db_path, "running") + runs_with_status(db_path, "interrupted") +
                runs_with_status(db_path, "pending"),
            0);
}

TEST_F(CliHostile, RunPipedIntoHeadStopsLikeSigtermAtTheBrokenPipe) {
  const fs::path dir = root_->fresh("head");
  write_study(dir / "slow.json", slow_study("slow", json::array({0.5, 0.52, 0.54})));
  // The first line (the study's plan) reaches head; every later progress line meets a closed pipe.
  const std::string script = fmt::format(
      "'{}' run slow.json --db results.sqlite --threads 1 2>&1 | head -1 > head.txt; exit ${{PIPESTATUS[0]}}",
      SHEARSTUDY_BINARY);
  const ProcessResult result = run_process({"/bin/bash", "-c", script}, dir, {.alarm_s = 300});
  EXPECT_EQ(result.status, 130) << "128 + 13 is death by SIGPIPE; stderr: " << result.err;
  EXPECT_TRUE(contains(read_file(dir / "head.txt"), "slow: 3 runs")) << read_file(dir / "head.txt");
  expect_stopped_cleanly_and_resumable(dir, "slow.json", "results.sqlite");
}

class CliHostileSignal : public CliHostile, public ::testing::WithParamInterface<int> {};

TEST_P(CliHostileSignal, StopsTheStudyWithACheckpointAndReleasesTheLock) {
  const int signal = GetParam();
  const fs::path dir = root_->fresh(fmt::format("signal_{}", signal));
  write_study(dir / "slow.json", slow_study("slow", json::array({0.5, 0.52})));
  ChildProcess study = start_binary({"run", "slow.json", "--db", "results.sqlite", "--threads", "1"}, dir,
                                    dir / "out.txt", dir / "err.txt");
  ASSERT_TRUE(wait_until(study, [&] {
    const auto rows = query(dir / "results.sqlite", "select count(*) from checkpoints c join runs r on "
                                                     "r.id = c.run_id where r.status = 'running'");
    return rows && !rows->empty() && rows->front() != "0";
  })) << "no checkpoint of a running run seen; stderr: " << study.err();
  study.signal(signal);
  EXPECT_EQ(study.wait(60s), 130) << study.err();
  EXPECT_TRUE(contains(study.err(), "stopping")) << study.err();
  EXPECT_TRUE(contains(study.out(), "continue when the same command runs again")) << study.out();
  expect_stopped_cleanly_and_resumable(dir, "slow.json", "results.sqlite");
}

INSTANTIATE_TEST_SUITE_P(SighupAndSigpipe, CliHostileSignal, ::testing::Values(SIGHUP, SIGPIPE),
                         [](const ::testing::TestParamInfo<int>& info) {
                           return std::string(info.param == SIGHUP ? "Sighup" : "Sigpipe");
                         });

TEST_F(CliHostile, SighupTwiceStillCheckpointsAsAClosedTerminalSendsIt) {
  const fs::path dir = root_->fresh("sighup_twice");
  write_study(dir / "slow.json", slow_study("slow", json::array({0.5, 0.52})));
  ChildProcess study = start_binary({"run", "slow.json", "--db", "results.sqlite", "--threads", "1"}, dir,
                                    dir / "out.txt", dir / "err.txt");
  ASSERT_TRUE(wait_until(study, [&] { return runs_with_status(dir / "results.sqlite", "running") > 0; }))
      << study.err();
  study.signal(SIGHUP);
  study.signal(SIGHUP);
  EXPECT_EQ(study.wait(60s), 130) << study.err();
  expect_stopped_cleanly_and_resumable(dir, "slow.json", "results.sqlite");
}

// The web server's listener had not started to accept when a study with nothing to run stopped it: httplib's
// stop() then did nothing and the command waited in join() for ever.
TEST_F(CliHostile, RunServeOfAFinishedStudyEnds) {
  ASSERT_EQ(store_error_, "");
  const fs::path dir = case_directory("serve_finished");
  for (int attempt = 0; attempt < 5; ++attempt) {
    ChildProcess run = start_binary({"run", "tiny.json", "--db", "results.sqlite", "--serve", "0"}, dir,
                                    dir / "out.txt", dir / "err.txt");
    const int status = run.wait(30s);
    ASSERT_EQ(status, 0) << "attempt " << attempt << " (-1: still running after 30 s): " << run.err();
    EXPECT_TRUE(contains(run.out(), "nothing to run")) << run.out();
  }
}

TEST_F(CliHostile, WordsEchoedInMessagesCannotBreakTheLineOrDriveTheTerminal) {
  ASSERT_EQ(store_error_, "");
  const fs::path dir = case_directory("echoed_words");
  const ProcessResult command = run_binary({"st\natus\x1b]0;x\x07"}, dir);
  EXPECT_EQ(command.status, 2);
  EXPECT_EQ(lines_of(command.err).size(), 1u) << command.err;
  EXPECT_TRUE(contains(command.err, "unknown command 'st\\x0aatus\\x1b]0;x\\x07'")) << command.err;
  const ProcessResult quantity =
      run_binary({"analyze", "transition", "--db", "results.sqlite", "--quantity", "P\x1b[2J"}, dir);
  EXPECT_EQ(quantity.status, 2);
  EXPECT_FALSE(contains(quantity.err, "\x1b")) << quantity.err;
  EXPECT_TRUE(contains(quantity.err, "unknown quantity \"P\\x1b[2J\"")) << quantity.err;
}

// ---- Fewer than two particles

TEST_F(CliHostile, AVolumeFractionThatLeavesFewerThanTwoParticlesIsRefusedWhereverARunIsChecked) {
  const fs::path dir = root_->fresh("few_particles");
  json study = tiny_study("sparse", json::array({1e-300, 0.5}), json::array({1e3}));
  write_study(dir / "sparse.json", study);
  const auto before = directory_state(dir);
  const std::vector<std::vector<std::string>> commands = {
      {"validate", "sparse.json"},
      {"run", "sparse.json", "--db", "results.sqlite"},
      {"simulate", "--C", "1e-300", "--kstar", "1e3", "--box", "4", "--json"},
      {"simulate", "--C", "0.01", "--box", "3"},
      {"snapshot", "--C", "1e-300", "--kstar", "1e3", "--box", "4", "--no-png"},
  };
  for (const std::vector<std::string>& args : commands) {
    SCOPED_TRACE(args[0] + " " + args[1]);
    const ProcessResult result = run_binary(args, dir);
    EXPECT_EQ(result.status, 2) << result.out << result.err;
    const std::vector<std::string> lines = lines_of(result.err);
    ASSERT_EQ(lines.size(), 1u) << result.err;
    EXPECT_TRUE(contains(lines[0], "N >= 2 particles needs C >= ")) << lines[0];
    EXPECT_TRUE(std::regex_search(lines[0], std::regex(R"(C = [0-9.e-]+ gives N = [01] particles)"))) << lines[0];
    EXPECT_EQ(result.out, "");
  }
  EXPECT_EQ(changes(before, directory_state(dir)), std::vector<std::string>{}) << "nothing is written";
  // The named limit is the limit: C at it gives two particles, and validate accepts it.
  const ProcessResult refused = run_binary({"validate", "sparse.json"}, dir);
  std::smatch limit;
  ASSERT_TRUE(std::regex_search(refused.err, limit, std::regex(R"(needs C >= ([0-9.e-]+))"))) << refused.err;
  study["grids"][0]["C"] = json::array({std::stod(limit[1].str())});
  write_study(dir / "at_limit.json", study);
  const ProcessResult accepted = run_binary({"validate", "at_limit.json"}, dir);
  EXPECT_EQ(accepted.status, 0) << accepted.err;
}

// ---- Snapshots

TEST_F(CliHostile, SnapshotsCloserThanOneTimeStepAreRefusedNamingEvery) {
  const fs::path dir = root_->fresh("snapshot_every");
  const auto before = directory_state(dir);
  for (const std::string& every : {"1e-300", "1e-9"}) {
    const ProcessResult result = run_binary({"snapshot", "--C", "0.5", "--kstar", "1e3", "--box", "4", "--strain",
                                             "0.1", "--count", "3", "--every", every, "--no-png"},
                                            dir);
    EXPECT_EQ(result.status, 2) << result.out << result.err;
    ASSERT_EQ(lines_of(result.err).size(), 1u) << result.err;
    EXPECT_TRUE(result.err.starts_with("shearstudy snapshot: --every: snapshots 0 and 1 would fall on the same time "
                                       "step"))
        << result.err;
  }
  EXPECT_EQ(changes(before, directory_state(dir)), std::vector<std::string>{}) << "nothing is written";
  // One step apart is allowed: two snapshots, two strains.
  const ProcessResult spaced = run_binary({"snapshot", "--C", "0.5", "--kstar", "1e3", "--box", "4", "--strain", "0.1",
                                           "--count", "2", "--every", "0.05", "--no-png"},
                                          dir);
  EXPECT_EQ(spaced.status, 0) << spaced.err;
  EXPECT_TRUE(fs::exists(dir / "snapshot_1_particles.vtp"));
}

TEST_F(CliHostile, SnapshotOutFollowsTheRuleOfDb) {
  const fs::path dir = root_->fresh("snapshot_out");
  write_study(dir / "study.json", tiny_study("tiny", json::array({0.5}), json::array({1e3})));
  const auto before = directory_state(dir);
  // What `run --db` says of the path, and what `snapshot --out` must say.
  struct Case {
    std::string out, db_message, snapshot_message;
  };
  const std::vector<Case> cases = {
      {"new\nline", "has a control character (byte 0x0a at position 3)",
       "--out: the prefix has a control character (byte 0x0a at position 3)"},
      {"missing/dir/snap", "directory 'missing/dir' does not exist", "--out: directory 'missing/dir' does not exist"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.out);
    const ProcessResult run = run_binary({"run", "study.json", "--db", c.out + ".sqlite"}, dir);
    const ProcessResult snapshot = run_binary(
        {"snapshot", "--C", "0.5", "--kstar", "1e3", "--box", "4", "--strain", "0.1", "--out", c.out, "--no-png"}, dir);
    EXPECT_EQ(snapshot.status, 2) << snapshot.out << snapshot.err;
    EXPECT_EQ(lines_of(snapshot.err).size(), 1u) << snapshot.err;
    EXPECT_TRUE(contains(snapshot.err, c.snapshot_message)) << snapshot.err;
    EXPECT_EQ(run.status, 2);
    EXPECT_TRUE(contains(run.err, c.db_message)) << run.err;
  }
  EXPECT_EQ(changes(before, directory_state(dir)), std::vector<std::string>{}) << "no directory is made";
}

// ---- The printed commands are shell words

TEST_F(CliHostile, ThePrintedSqliteCommandNamesTheDatabaseAsOneShellWord) {
  const fs::path dir = root_->fresh("quoting");
  write_study(dir / "tiny.json", tiny_study("tiny", json::array({0.5}), json::array({1e3})));
  for (const std::string& db : {"my results.sqlite", "it's $HOME;x.sqlite", "plain.sqlite"}) {
    SCOPED_TRACE(db);
    const ProcessResult result = run_binary({"run", "tiny.json", "--db", db, "--quiet"}, dir);
    ASSERT_EQ(result.status, 0) << result.err;
    std::smatch hint;
    ASSERT_TRUE(std::regex_search(result.out, hint, std::regex(R"(: sqlite3 (.*) 'select C, kstar, P, P_err from summary')")))
        << result.out;
    // The shell reads the word back as the name.
    const ProcessResult echoed = run_process({"/bin/sh", "-c", "printf '%s' " + hint[1].str()}, dir);
    EXPECT_EQ(echoed.out, db) << hint[1].str();
  }
}

// ---- The README's command lines

// Whether a --help text lists `flag` as a whole word (not as the start of a longer flag).
bool lists_flag(const std::string& help, const std::string& flag) {
  for (auto at = help.find(flag); at != std::string::npos; at = help.find(flag, at + 1)) {
    const std::size_t end = at + flag.size();
    const bool starts = at == 0 || help[at - 1] == ' ' || help[at - 1] == ',';
    const bool ends = end == help.size() || std::string_view(" ,=\n").find(help[end]) != std::string_view::npos;
    if (starts && ends) return true;
  }
  return false;
}

// Every flag a README command line shows is one the command takes (`COMMAND --help` lists it).
TEST_F(CliHostile, EveryFlagTheReadmeShowsIsAcceptedByItsCommand) {
  const std::string readme = read_file(fs::path(SHEARSTUDY_SOURCE_DIR) / "README.md");
  std::vector<std::string> commands;  // "shearstudy ..." lines joined with their continuation lines
  std::istringstream lines(readme);
  bool in_code = false;  // inside a ``` block
  for (std::string line; std::getline(lines, line);) {
    if (line.starts_with("```")) in_code = !in_code;
    if (!in_code) continue;
    if (line.starts_with("shearstudy ")) commands.push_back(line);
    else if (!commands.empty() && line.starts_with("    ") && line.find_first_not_of(' ') != std::string::npos &&
             line[line.find_first_not_of(' ')] == '[')
      commands.back() += " " + line;
  }
  ASSERT_GE(commands.size(), 8u);
  std::size_t checked = 0;
  for (std::string command : commands) {
    for (const std::string_view cut : {" #", " | ", ";"})
      if (const auto at = command.find(cut); at != std::string::npos) command.resize(at);
    std::istringstream words(command);
    std::string program, name, sub;
    words >> program >> name;
    std::vector<std::string> subcommands{""};
    if (name == "analyze") {
      words >> sub;
      subcommands.clear();
      for (std::size_t start = 0; start <= sub.size();) {
        const auto bar = std::min(sub.find('|', start), sub.size());
        subcommands.push_back(sub.substr(start, bar - start));
        start = bar + 1;
      }
    }
    std::vector<std::string> flags;
    for (std::smatch m; std::regex_search(command, m, std::regex(R"((--[a-z][a-z-]*))"));
         command = m.suffix().str())
      flags.push_back(m[1].str());
    for (const std::string& s : subcommands) {
      std::vector<std::string> args{name};
      if (!s.empty()) args.push_back(s);
      args.push_back("--help");
      const ProcessResult help = run_binary(args, root_->path());
      ASSERT_EQ(help.status, 0) << name << " " << s << ": " << help.err;
      for (const std::string& flag : flags) {
        EXPECT_TRUE(lists_flag(help.out, flag))
            << "README shows " << flag << " for `shearstudy " << name << (s.empty() ? "" : " " + s)
            << "`, which does not take it";
        ++checked;
      }
    }
  }
  EXPECT_GE(checked, 30u);
}

}  // namespace
}  // namespace shearstudy
