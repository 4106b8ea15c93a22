// Job-array shards and their merge, through the real binary: `run --shard I/N` runs a deterministic, cost-balanced
// slice of a study into a database of its own, `merge` folds the shards into one database that is bitwise what one
// process stores (tools/compare-databases.sh), merging again changes nothing, and every bad shard, flag or target
// is refused with one line and nothing written. Under MPI (a build with -DSHEARSTUDY_MPI=ON) a shard runs across
// ranks alike.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <thread>
#include <set>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/run/session.h"
#include "engine/study/study.h"
#include "tests/test_support.h"

namespace shearstudy {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace testing_support;

using Args = std::vector<std::string>;

const fs::path kCompare = fs::path(SHEARSTUDY_SOURCE_DIR) / "tools" / "compare-databases.sh";

// Six runs of well under a second each.
json six_runs(const std::string& name = "six") { return tiny_study(name, {0.4, 0.5, 0.6}, {1e2, 1e3}); }

void expect_refusal(const ProcessResult& result, const std::vector<std::string>& names) {
  EXPECT_EQ(result.status, 2) << "stderr: " << result.err << "stdout: " << result.out;
  EXPECT_EQ(result.out, "") << "a refused command prints nothing on stdout";
  EXPECT_EQ(lines_of(result.err).size(), 1u) << result.err;
  for (const std::string& name : names) EXPECT_NE(result.err.find(name), std::string::npos) << "no " << name << " in: " << result.err;
}

class Shards : public ::testing::Test {
 protected:
  // The six-run study in one process and in four shards, shared by the tests (each copies what it changes).
  static void SetUpTestSuite() {
    root_.emplace("shards");
    const fs::path dir = root_->fresh("made");
    write_file(dir / "six.json", six_runs().dump(2));
    const ProcessResult one = run_binary({"run", "six.json", "--db", "one.sqlite", "--threads", "2", "--quiet"}, dir);
    made_error_ = one.status == 0 ? "" : "the one-process run failed: " + one.err;
    for (int i = 1; i <= 4 && made_error_.empty(); ++i) {
      const ProcessResult shard = run_binary({"run", "six.json", "--shard", fmt::format("{}/4", i), "--db",
                                              fmt::format("shard-{}.sqlite", i), "--threads", "2", "--quiet"},
                                             dir);
      shard_out_.push_back(shard.out);
      if (shard.status != 0) made_error_ = fmt::format("shard {} failed: {}", i, shard.err);
    }
  }
  static void TearDownTestSuite() { root_.reset(); }

  void SetUp() override {
    ASSERT_EQ(made_error_, "");
    dir_ = root_->fresh(::testing::UnitTest::GetInstance()->current_test_info()->name());
    for (const std::string file : {"six.json", "one.sqlite", "shard-1.sqlite", "shard-2.sqlite", "shard-3.sqlite",
                                    "shard-4.sqlite"})
      fs::copy_file(made() / file, dir_ / file);
  }

  static fs::path made() { return root_->path() / "made"; }
  fs::path at(const std::string& name) const { return dir_ / name; }
  ProcessResult shearstudy(const Args& args) const { return run_binary(args, dir_); }
  std::map<std::string, std::string> state() const { return directory_state(dir_); }
  ProcessResult merge(const std::string& into, Args shards = {"shard-1.sqlite", "shard-2.sqlite", "shard-3.sqlite",
                                                              "shard-4.sqlite"}) const {
    Args args{"merge"};
    for (const std::string& shard : shards) args.push_back(shard);
    args.push_back("--into");
    args.push_back(into);
    return shearstudy(args);
  }
  ProcessResult compare(const std::string& a, const std::string& b) const {
    return run_process({"/bin/bash", kCompare.string(), a, b}, dir_);
  }

  static inline std::optional<TemporaryDirectory> root_;
  static inline std::string made_error_;
  static inline std::vector<std::string> shard_out_;
  fs::path dir_;
};

#define EXPECT_UNCHANGED(before) \
  EXPECT_EQ(changes((before), state()), std::vector<std::string>{}) << "the command changed its directory"

TEST(ShardSplit, EveryRunIsInExactlyOneShardAndTheSplitIsBalancedByEstimatedCost) {
  json study = tiny_study("split", {0.4, 0.45, 0.5, 0.55, 0.6, 0.62, 0.65}, {1e2, 1e3, 1e4});
  const StudyParseResult parsed = parse_study(study);
  ASSERT_TRUE(parsed.study);
  const std::vector<RunSpec>& runs = parsed.study->runs;
  for (int count : {1, 2, 4, 7, 30}) {
    SCOPED_TRACE(count);
    std::vector<int> owner(runs.size(), 0);
    double heaviest = 0, lightest = 1e300, largest_run = 0;
    for (int index = 1; index <= count; ++index) {
      const std::vector<std::size_t> mine = shard_runs(runs, {index, count});
      EXPECT_TRUE(std::is_sorted(mine.begin(), mine.end()));
      EXPECT_EQ(mine, shard_runs(runs, {index, count})) << "the split depends on the runs alone";
      double load = 0;
      for (std::size_t run : mine) {
        ++owner[run];
        load += estimated_cost(runs[run]);
        largest_run = std::max(largest_run, estimated_cost(runs[run]));
      }
      heaviest = std::max(heaviest, load);
      lightest = std::min(lightest, load);
    }
    EXPECT_EQ(std::count(owner.begin(), owner.end(), 1), static_cast<std::ptrdiff_t>(runs.size()));
    // Greedy longest-first: no shard carries more than one run's cost beyond the lightest.
    if (count <= static_cast<int>(runs.size())) {
      EXPECT_LE(heaviest - lightest, largest_run * (1 + 1e-12));
    }
  }
}

TEST_F(Shards, FourShardsMergedAreBitwiseWhatOneProcessStores) {
  for (const std::string& out : shard_out_) EXPECT_NE(out.find("six shard "), std::string::npos) << out;
  const ProcessResult merged = merge("merged.sqlite");
  ASSERT_EQ(merged.status, 0) << merged.err;
  EXPECT_NE(merged.out.find("6 runs, 6 finished, 0 failed"), std::string::npos) << merged.out;
  EXPECT_FALSE(fs::exists(at("merged.sqlite.merging")));
  const ProcessResult compared = compare("one.sqlite", "merged.sqlite");
  EXPECT_EQ(compared.status, 0) << compared.out << compared.err;
  for (const std::string table : {"runs: identical (6 rows", "results: identical", "samples: identical"})
    EXPECT_NE(compared.out.find(table), std::string::npos) << compared.out;
  EXPECT_TRUE(same_rows(stored_results(at("merged.sqlite")), stored_results(at("one.sqlite"))));
  EXPECT_EQ(dump(at("merged.sqlite"), "select id, spec from runs order by id"),
            dump(at("one.sqlite"), "select id, spec from runs order by id"))
      << "run ids are those of one process";
  EXPECT_EQ(count(at("merged.sqlite"), "select count(*) from shards"), 0) << "the merged database is no shard";
  EXPECT_EQ(count(at("merged.sqlite"), "select count(distinct run_id) from run_attempts"), 6);

  // Merging again, in any order, changes nothing (byte for byte).
  const std::string bytes = read_file(at("merged.sqlite"));
  const ProcessResult again = merge("merged.sqlite", {"shard-3.sqlite", "shard-1.sqlite", "shard-4.sqlite", "shard-2.sqlite"});
  EXPECT_EQ(again.status, 0) << again.err;
  EXPECT_NE(again.out.find("0 run(s) taken from the shards (nothing changed)"), std::string::npos) << again.out;
  EXPECT_TRUE(read_file(at("merged.sqlite")) == bytes) << "merging again changed the database";
}

TEST_F(Shards, MergingSomeShardsKeepsTheOthersPendingAndTheRestArriveLater) {
  const ProcessResult part = merge("merged.sqlite", {"shard-2.sqlite"});
  ASSERT_EQ(part.status, 0) << part.err;
  EXPECT_NE(part.out.find("shards 1, 3, 4 of 4 were not given"), std::string::npos) << part.out;
  const std::int64_t finished = count(at("merged.sqlite"), "select count(*) from runs where status = 'done' or status = 'not_converged'");
  EXPECT_EQ(finished, count(at("shard-2.sqlite"), "select count(*) from runs where status in ('done', 'not_converged')"));
  EXPECT_EQ(count(at("merged.sqlite"), "select count(*) from runs where status = 'pending'"), 6 - finished);
  const ProcessResult rest = merge("merged.sqlite");
  ASSERT_EQ(rest.status, 0) << rest.err;
  EXPECT_EQ(compare("one.sqlite", "merged.sqlite").status, 0);
}

TEST_F(Shards, RerunningAShardRunsNothingAndAnotherShardOfItsDatabaseIsRefused) {
  const ProcessResult again = shearstudy({"run", "six.json", "--shard", "2/4", "--db", "shard-2.sqlite", "--quiet"});
  EXPECT_EQ(again.status, 0) << again.err;
  EXPECT_NE(again.out.find("nothing to run"), std::string::npos) << again.out;
  const auto before = state();
  expect_refusal(shearstudy({"run", "six.json", "--shard", "3/4", "--db", "shard-2.sqlite"}), {"--shard", "shard 2/4"});
  expect_refusal(shearstudy({"run", "six.json", "--db", "shard-2.sqlite"}), {"shard 2/4", "--shard 2/4"});
  expect_refusal(shearstudy({"run", "six.json", "--shard", "1/4", "--db", "one.sqlite"}), {"--shard", "as a whole"});
  EXPECT_UNCHANGED(before);
  json changed = six_runs();
  changed["base"]["max_strain"] = 3;
  write_file(at("changed.json"), changed.dump());
  const auto with_changed = state();
  expect_refusal(shearstudy({"run", "changed.json", "--shard", "2/4", "--db", "shard-2.sqlite"}),
                 {"--shard", "another definition"});
  EXPECT_UNCHANGED(with_changed);
}

TEST_F(Shards, BadShardFlagsAreRefusedWithOneLineNamingShard) {
  const auto before = state();
  for (const std::string bad : {"0/4", "5/4", "4", "a/b", "1/0", "-1/4", "1/4x", "2/1", ""}) {
    SCOPED_TRACE(bad);
    expect_refusal(shearstudy({"run", "six.json", "--shard", bad, "--db", "new.sqlite"}), {"--shard"});
    EXPECT_UNCHANGED(before);
  }
}

TEST_F(Shards, MergeRefusesShardsOfAnotherStudyDefinitionOrSplitAndWritesNothing) {
  // Another study name, another definition and another N, each made by a real shard run.
  json other = six_runs("other");
  write_file(at("other.json"), other.dump());
  json changed = six_runs();
  changed["base"]["max_strain"] = 2.5;
  write_file(at("changed.json"), changed.dump());
  ASSERT_EQ(shearstudy({"run", "other.json", "--shard", "1/4", "--db", "other-1.sqlite", "--quiet"}).status, 0);
  ASSERT_EQ(shearstudy({"run", "changed.json", "--shard", "1/4", "--db", "changed-1.sqlite", "--quiet"}).status, 0);
  ASSERT_EQ(shearstudy({"run", "six.json", "--shard", "1/3", "--db", "third-1.sqlite", "--quiet"}).status, 0);
  ASSERT_EQ(merge("merged.sqlite").status, 0);
  const auto before = state();
  expect_refusal(merge("merged.sqlite", {"shard-2.sqlite", "other-1.sqlite"}), {"other-1.sqlite", "study 'other'"});
  expect_refusal(merge("new.sqlite", {"shard-2.sqlite", "changed-1.sqlite"}), {"changed-1.sqlite", "another definition"});
  expect_refusal(merge("new.sqlite", {"shard-2.sqlite", "third-1.sqlite"}), {"third-1.sqlite", "1/3"});
  expect_refusal(merge("new.sqlite", {"one.sqlite"}), {"one.sqlite", "as a whole"});
  expect_refusal(merge("new.sqlite", {"missing.sqlite"}), {"missing.sqlite"});
  EXPECT_UNCHANGED(before);
  // A target that is not a results store, or is a shard itself, or holds the study with another definition.
  write_file(at("notes.txt"), "my notes\n");
  const auto with_notes = state();
  expect_refusal(merge("notes.txt"), {"notes.txt"});
  expect_refusal(merge("shard-1.sqlite", {"shard-2.sqlite"}), {"shard-1.sqlite", "holds shard 1/4"});
  expect_refusal(merge("merged.sqlite", {"changed-1.sqlite"}), {"merged.sqlite", "base settings"});
  EXPECT_UNCHANGED(with_notes);
}

TEST_F(Shards, MergeRefusesADamagedShardOrOneWhoseRowsDoNotHoldTogether) {
  // Each copy of shard 1 is broken in one way; the merge refuses it and writes no target.
  const std::int64_t finished =
      std::stoll(execute(at("shard-1.sqlite"), "select min(id) from runs where status in ('done', 'not_converged')"));
  const std::vector<std::pair<std::string, std::string>> damages = {
      {"column C does not hold", fmt::format("update runs set C = 0.45 where id = {}", finished)},
      {"incomplete", fmt::format("delete from results where run_id = {} and quantity = 'P'", finished)},
      {"incomplete", fmt::format("delete from samples where run_id = {} and sample_index = 0", finished)},
      {"column replica does not hold", fmt::format("update runs set spec = json_set(spec, '$.replica', 5) where id = {}", finished)},
      {"does not have", fmt::format("update runs set spec = json_set(spec, '$.replica', 5), replica = 5 where id = {}",
                                    finished)},
      {"holds 5 of the 6 runs", "delete from runs where id = (select max(id) from runs where status = 'pending')"},
      {"as a whole", "delete from shards"},
      {"schema version 4", "pragma user_version = 4"},
  };
  for (std::size_t i = 0; i < damages.size(); ++i) {
    SCOPED_TRACE(damages[i].second);
    const std::string copy = fmt::format("broken-{}.sqlite", i);
    fs::copy_file(at("shard-1.sqlite"), at(copy));
    execute(at(copy), damages[i].second);
    const auto before = state();
    expect_refusal(merge("new.sqlite", {"shard-2.sqlite", copy}), {copy, damages[i].first});
    EXPECT_UNCHANGED(before);
  }
  // Damaged pages: pragma integrity_check (or the open's quick_check) refuses the file.
  std::string bytes = read_file(at("shard-1.sqlite"));
  ASSERT_GT(bytes.size(), 3 * 4096u);
  for (std::size_t i = 4096; i < 3 * 4096; ++i) bytes[i] = '\xff';
  write_file(at("torn.sqlite"), bytes);
  const auto before = state();
  const ProcessResult torn = merge("new.sqlite", {"torn.sqlite"});
  EXPECT_EQ(torn.status, 2) << torn.err;
  EXPECT_NE(torn.err.find("torn.sqlite"), std::string::npos) << torn.err;
  EXPECT_UNCHANGED(before);
}

TEST_F(Shards, ARunFinishedTwiceWithOtherBitsIsRefusedAndTheTargetKeptAsItWas) {
  // Shard 1 run again elsewhere, with one result one bit off: merge refuses it against shard 1 and against a
  // target that holds shard 1's result.
  fs::copy_file(at("shard-1.sqlite"), at("shard-1b.sqlite"));
  const std::int64_t finished =
      std::stoll(execute(at("shard-1.sqlite"), "select min(id) from runs where status in ('done', 'not_converged')"));
  execute(at("shard-1b.sqlite"),
          fmt::format("update results set mean = mean * (1 + 1e-15) where run_id = {} and quantity = 'P'", finished));
  const auto before = state();
  expect_refusal(merge("new.sqlite", {"shard-1.sqlite", "shard-1b.sqlite"}), {"not bitwise equal", "shard-1b.sqlite"});
  EXPECT_UNCHANGED(before);
  ASSERT_EQ(merge("merged.sqlite").status, 0);
  const auto merged = state();
  expect_refusal(merge("merged.sqlite", {"shard-1b.sqlite"}), {"not bitwise equal", "merged.sqlite"});
  EXPECT_UNCHANGED(merged);
  // The same result found twice is one run.
  fs::copy_file(at("shard-1.sqlite"), at("shard-1c.sqlite"));
  ASSERT_EQ(merge("twice.sqlite", {"shard-1.sqlite", "shard-1c.sqlite", "shard-2.sqlite", "shard-3.sqlite",
                                   "shard-4.sqlite"}).status, 0);
  EXPECT_EQ(compare("one.sqlite", "twice.sqlite").status, 0);
}

TEST_F(Shards, AMergeKilledAtAnyPointLeavesTheTargetAsItWasOrComplete) {
  const std::vector<std::string> complete = stored_results(at("one.sqlite"));
  ASSERT_EQ(merge("part.sqlite", {"shard-2.sqlite"}).status, 0);
  const std::vector<std::string> part = stored_results(at("part.sqlite"));
  Args args{SHEARSTUDY_BINARY, "merge", "shard-1.sqlite", "shard-2.sqlite", "shard-3.sqlite", "shard-4.sqlite", "--into"};
  for (int delay_ms : {0, 2, 5, 10, 20, 40, 80}) {
    SCOPED_TRACE(delay_ms);
    // Into a new target: none, or the whole merge.
    fs::remove(at("new.sqlite"));
    Args into_new = args;
    into_new.push_back("new.sqlite");
    {
      ChildProcess killed(into_new, {.cwd = dir_, .out = at("killed.out"), .err = at("killed.err")});
      std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
      killed.signal(SIGKILL);
      killed.wait();
    }
    if (fs::exists(at("new.sqlite"))) {
      EXPECT_TRUE(same_rows(stored_results(at("new.sqlite")), complete));
    }
    // Into an existing target: as it was, or complete.
    fs::copy_file(at("part.sqlite"), at("existing.sqlite"), fs::copy_options::overwrite_existing);
    Args into_existing = args;
    into_existing.push_back("existing.sqlite");
    {
      ChildProcess killed(into_existing, {.cwd = dir_, .out = at("killed.out"), .err = at("killed.err")});
      std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
      killed.signal(SIGKILL);
      killed.wait();
    }
    const std::vector<std::string> after = stored_results(at("existing.sqlite"));
    EXPECT_TRUE(after == part || after == complete) << after.size() << " rows";
  }
  // A merge after a killed one completes (the half-built new target is replaced).
  ASSERT_EQ(merge("new.sqlite").status, 0);
  EXPECT_EQ(compare("one.sqlite", "new.sqlite").status, 0);
  EXPECT_FALSE(fs::exists(at("new.sqlite.merging")));
}

TEST_F(Shards, FailedRunsArriveWithTheirReasonAndCheckpointsOfUnfinishedRunsAreCarried) {
  // Shard 1 as a killed job leaves it: one run failed with its reason, one interrupted with a checkpoint, and
  // (in another copy) the same run with a checkpoint further on.
  const std::vector<std::string> mine = dump(at("shard-1.sqlite"), "select id from runs where status in ('done', 'not_converged')");
  ASSERT_GE(mine.size(), 1u);
  const std::int64_t pending =
      std::stoll(execute(at("shard-2.sqlite"), "select min(id) from runs where status = 'pending'"));
  const std::int64_t other =
      std::stoll(execute(at("shard-2.sqlite"), "select max(id) from runs where status = 'pending'"));
  ASSERT_NE(pending, other);
  execute(at("shard-2.sqlite"),
          fmt::format("update runs set status = 'failed', error = 'unstable: energy grew', steps = 10 where id = {};"
                      "update runs set status = 'running', steps = 5, total_strain = 0.5 where id = {};"
                      "insert into checkpoints (run_id, strain, steps, state) values ({}, 0.5, 5, x'0102')",
                      pending, other, other));
  fs::copy_file(at("shard-2.sqlite"), at("shard-2-later.sqlite"));
  execute(at("shard-2-later.sqlite"),
          fmt::format("update checkpoints set steps = 9, strain = 0.9, state = x'0909' where run_id = {}", other));
  ASSERT_EQ(merge("merged.sqlite", {"shard-2.sqlite", "shard-2-later.sqlite"}).status, 0);
  EXPECT_EQ(dump(at("merged.sqlite"), fmt::format("select status, error from runs where id = {}", pending)),
            std::vector<std::string>{"failed | unstable: energy grew"});
  EXPECT_EQ(dump(at("merged.sqlite"), fmt::format("select r.status, c.steps, hex(c.state) from runs r join checkpoints c "
                                                  "on c.run_id = r.id where r.id = {}", other)),
            std::vector<std::string>{"interrupted | 9 | 0909"})
      << "the furthest checkpoint, and no run is left running";
  const ProcessResult status = shearstudy({"status", "--db", "merged.sqlite"});
  EXPECT_NE(status.out.find("unstable: energy grew"), std::string::npos) << status.out;
  // A finished run supersedes the failure and the checkpoint: the merged database is then one process's.
  ASSERT_EQ(merge("merged.sqlite", {"shard-1.sqlite", "shard-3.sqlite", "shard-4.sqlite"}).status, 0);
  EXPECT_EQ(count(at("merged.sqlite"), "select count(*) from checkpoints"), 0);
  EXPECT_EQ(compare("one.sqlite", "merged.sqlite").status, 0);
}

TEST_F(Shards, StatusOfAShardDatabaseSaysWhichShardItHolds) {
  const ProcessResult status = shearstudy({"status", "--db", "shard-3.sqlite"});
  EXPECT_EQ(status.status, 0) << status.err;
  EXPECT_NE(status.out.find("shard 3/4 of the study"), std::string::npos) << status.out;
}

#ifdef SHEARSTUDY_MPIEXEC
// A shard under MPI: the ranks share the one session, which runs only the shard's runs. (Named Mpi* for the MPI
// build's test selection.)
class MpiShards : public Shards {};

TEST_F(MpiShards, AShardRunsAcrossRanksAndMergesToOneProcess) {
  for (int i = 1; i <= 2; ++i) {
    Args args{SHEARSTUDY_MPIEXEC};
    if (::geteuid() == 0) args.push_back("--allow-run-as-root");
    for (const std::string a : {"--oversubscribe", "-n", "2", SHEARSTUDY_BINARY, "run", "six.json", "--shard"})
      args.push_back(a);
    args.push_back(fmt::format("{}/2", i));
    const std::string db = fmt::format("mpi-{}.sqlite", i);
    for (const std::string a : {"--db", db.c_str(), "--threads", "1", "--quiet"}) args.push_back(a);
    const ProcessResult ran = run_process(args, dir_, {.alarm_s = 300});
    ASSERT_EQ(ran.status, 0) << ran.out << ran.err;
    EXPECT_NE(ran.out.find(fmt::format("six shard {}/2", i)), std::string::npos) << ran.out;
  }
  ASSERT_EQ(merge("merged.sqlite", {"mpi-1.sqlite", "mpi-2.sqlite"}).status, 0);
  EXPECT_EQ(compare("one.sqlite", "merged.sqlite").status, 0);
}
#endif

}  // namespace
}  // namespace shearstudy
