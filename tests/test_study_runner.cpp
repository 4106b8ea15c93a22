// Tests of the study commands (engine/cli/commands.h) on tiny studies with the real kernel: nothing is written
// for an invalid study, every run is stored once, reruns skip finished runs and run only new points, a changed
// base is refused, results do not depend on the thread count nor on an interruption and resume (bitwise), and
// a failing run is stored failed while the others finish. Also the shipped studies in studies/.
#include "engine/cli/commands.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <set>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/run/progress.h"
#include "engine/store/store.h"
#include "engine/study/study.h"
#include "tests/test_support.h"

namespace shearstudy {
namespace {

using json = nlohmann::json;
namespace fs = std::filesystem;

using namespace testing_support;

// The simulations a study run asked for, and how many of them continued from a checkpoint.
struct SimulationLog {
  std::mutex mutex;
  std::vector<RunSpec> runs;
  int resumed = 0;
};

StudyRunHooks logging_hooks(SimulationLog& log) {
  StudyRunHooks hooks;
  hooks.simulate = [&log](const RunSpec& spec, const RunControl& control) {
    {
      std::lock_guard lock(log.mutex);
      log.runs.push_back(spec);
      if (control.resume_from) ++log.resumed;
    }
    return run_simulation(spec, control);
  };
  return hooks;
}

class StudyRunner : public ::testing::Test {
 protected:
  std::string write_study(const json& study, const std::string& file = "study.json") const {
    const std::string path = (dir_ / file).string();
    std::ofstream(path) << study.dump(2);
    return path;
  }
  std::string db_path(const std::string& file = "results.sqlite") const { return (dir_ / file).string(); }

  int run(const std::string& study_path, const std::string& db, int threads, const StudyRunHooks& hooks = {}) const {
    RunCommandOptions options;
    options.study_path = study_path;
    options.db_path = db;
    options.threads = threads;
    options.quiet = true;
    testing::internal::CaptureStdout();
    const int status = run_study_command(options, hooks);
    last_summary_ = testing::internal::GetCapturedStdout();
    return status;
  }

  TemporaryDirectory dir_{"runner"};
  mutable std::string last_summary_;
};

TEST_F(StudyRunner, InvalidStudyPrintsEveryErrorAndWritesNoDatabase) {
  json study = tiny_study("bad", {0.5}, {1e3});
  study["base"]["e"] = 1.5;
  study["base"]["mu_s"] = 0.5;
  SimulationLog log;
  testing::internal::CaptureStderr();
  const int status = run(write_study(study), db_path(), 1, logging_hooks(log));
  const std::string errors = testing::internal::GetCapturedStderr();
  EXPECT_EQ(status, 2);
  EXPECT_FALSE(fs::exists(db_path()));
  EXPECT_TRUE(log.runs.empty());
  EXPECT_NE(errors.find("/base/e:"), std::string::npos) << errors;
  EXPECT_NE(errors.find("/base/mu_s:"), std::string::npos) << errors;
  EXPECT_EQ(std::count(errors.begin(), errors.end(), '\n'), 2) << errors;
}

TEST_F(StudyRunner, StudyOfMoreThanTheLargeLimitIsRefusedWithoutYes) {
  json C = json::array(), kstar = json::array();
  for (int i = 0; i < 101; ++i) C.push_back(0.1 + 0.005 * i);
  for (int j = 0; j < 100; ++j) kstar.push_back(1000.0 + j);
  ASSERT_GT(101u * 100u, kLargeStudyRuns);
  testing::internal::CaptureStderr();
  const int status = run(write_study(tiny_study("huge", C, kstar)), db_path(), 1);
  const std::string errors = testing::internal::GetCapturedStderr();
  EXPECT_EQ(status, 2);
  EXPECT_NE(errors.find("--yes"), std::string::npos) << errors;
  EXPECT_FALSE(fs::exists(db_path()));
}

TEST_F(StudyRunner, EveryRunIsStoredOnceAndARerunRunsNothing) {
  const std::string study = write_study(tiny_study("tiny", {0.45, 0.55}, {1e3, 3e3}));
  SimulationLog first;
  ASSERT_EQ(run(study, db_path(), 2, logging_hooks(first)), 0) << last_summary_;
  ASSERT_EQ(first.runs.size(), 4u);
  std::set<std::string> distinct;
  for (const RunSpec& r : first.runs) distinct.insert(run_spec_to_json(r).dump());
  EXPECT_EQ(distinct.size(), 4u);

  EXPECT_EQ(count(db_path(), "select count(*) from runs"), 4);
  EXPECT_EQ(count(db_path(), "select count(*) from runs where status in ('done', 'not_converged')"), 4);
  EXPECT_EQ(count(db_path(), "select count(*) from results"), 4 * static_cast<std::int64_t>(kQuantityCount));
  EXPECT_EQ(count(db_path(), "select count(distinct run_id) from samples"), 4);
  EXPECT_EQ(count(db_path(), "select count(*) from checkpoints"), 0);
  const std::vector<std::string> before = stored_results(db_path());

  SimulationLog second;
  EXPECT_EQ(run(study, db_path(), 2, logging_hooks(second)), 0);
  EXPECT_TRUE(second.runs.empty());
  EXPECT_EQ(stored_results(db_path()), before);
}

TEST_F(StudyRunner, AddedGridPointRunsAloneOnRerun) {
  ASSERT_EQ(run(write_study(tiny_study("grow", {0.45, 0.55}, {1e3})), db_path(), 2), 0);
  const std::vector<std::string> before = stored_results(db_path());

  SimulationLog log;
  ASSERT_EQ(run(write_study(tiny_study("grow", {0.45, 0.5, 0.55}, {1e3})), db_path(), 2, logging_hooks(log)), 0);
  ASSERT_EQ(log.runs.size(), 1u);
  EXPECT_EQ(log.runs[0].scene.volume_fraction, 0.5);
  EXPECT_EQ(count(db_path(), "select count(*) from runs where status in ('done', 'not_converged')"), 3);
  // The old runs' rows are untouched: every row stored before is still there.
  const std::vector<std::string> after = stored_results(db_path());
  for (const std::string& row : before) EXPECT_NE(std::find(after.begin(), after.end(), row), after.end()) << row;
}

TEST_F(StudyRunner, ChangedBaseIsRefusedWithTheStoreMessage) {
  json study = tiny_study("base", {0.5}, {1e3});
  ASSERT_EQ(run(write_study(study), db_path(), 1), 0);
  const std::vector<std::string> before = stored_results(db_path());

  study["base"]["mu"] = 0.25;
  SimulationLog log;
  testing::internal::CaptureStderr();
  const int status = run(write_study(study), db_path(), 1, logging_hooks(log));
  const std::string errors = testing::internal::GetCapturedStderr();
  EXPECT_EQ(status, 2);
  EXPECT_TRUE(log.runs.empty());
  EXPECT_NE(errors.find("other base settings"), std::string::npos) << errors;
  EXPECT_NE(errors.find("/mu"), std::string::npos) << errors;
  EXPECT_EQ(stored_results(db_path()), before);
}

TEST_F(StudyRunner, ResultsAreBitwiseTheSameWithOneAndTwoThreads) {
  const std::string study = write_study(tiny_study("threads", {0.45, 0.55}, {1e3, 3e3}));
  ASSERT_EQ(run(study, db_path("one.sqlite"), 1), 0);
  ASSERT_EQ(run(study, db_path("two.sqlite"), 2), 0);
  const std::vector<std::string> one = stored_results(db_path("one.sqlite"));
  EXPECT_EQ(one.size(), 4 + 4 * kQuantityCount + static_cast<std::size_t>(count(db_path("one.sqlite"),
                                                                               "select count(*) from samples")));
  EXPECT_EQ(one, stored_results(db_path("two.sqlite")));
}

// A study whose runs cannot converge before strain 1.5, so that a run stopped at strain 1 is mid-run.
json interruptible_study() {
  json study = tiny_study("resume", {0.45, 0.55, 0.6}, {2e3});
  study["base"]["box"] = 5;
  study["base"]["max_strain"] = 3;
  study["base"]["min_strain"] = 1.5;
  return study;
}

TEST_F(StudyRunner, InterruptedStudyResumesToTheUninterruptedResults) {
  const std::string study = write_study(interruptible_study());
  ASSERT_EQ(run(study, db_path("reference.sqlite"), 2), 0);

  // The stop arrives as a signal would: the flag is set while runs are in progress (here by the first run to
  // pass strain 1), and every running run checkpoints.
  std::atomic<bool> stop{false};
  ASSERT_EQ(run(study, db_path(), 2, stop_past_strain(stop, 1.0)), 130) << last_summary_;
  EXPECT_GE(count(db_path(), "select count(*) from runs where status = 'interrupted'"), 1);
  EXPECT_EQ(count(db_path(), "select count(*) from runs where status = 'running'"), 0);
  // Every interrupted run has its checkpoint, the one that set the flag at strain 1 or later.
  EXPECT_EQ(count(db_path(), "select count(*) from checkpoints c join runs r on r.id = c.run_id "
                             "where r.status = 'interrupted' and c.strain > 0"),
            count(db_path(), "select count(*) from runs where status = 'interrupted'"));
  EXPECT_GE(count(db_path(), "select count(*) from checkpoints where strain >= 1.0"), 1);
  testing::internal::CaptureStdout();
  EXPECT_EQ(status_command(db_path()), 0);
  const std::string status = testing::internal::GetCapturedStdout();
  EXPECT_NE(status.find("interrupted"), std::string::npos) << status;
  EXPECT_EQ(status.find("estimated cost left: none"), std::string::npos) << status;

  SimulationLog log;
  ASSERT_EQ(run(study, db_path(), 2, logging_hooks(log)), 0) << last_summary_;
  EXPECT_GE(log.resumed, 1);
  EXPECT_EQ(stored_results(db_path()), stored_results(db_path("reference.sqlite")));
  testing::internal::CaptureStdout();
  EXPECT_EQ(status_command(db_path()), 0);
  const std::string final_status = testing::internal::GetCapturedStdout();
  EXPECT_NE(final_status.find("estimated cost left: none"), std::string::npos) << final_status;
}

TEST_F(StudyRunner, StopAtAnArbitraryMomentResumesToTheUninterruptedResults) {
  const std::string study = write_study(interruptible_study());
  const auto start = std::chrono::steady_clock::now();
  ASSERT_EQ(run(study, db_path("reference.sqlite"), 2), 0);
  const auto uninterrupted = std::chrono::steady_clock::now() - start;

  // From another thread, about halfway through; wherever it lands, the results after the rerun are the same.
  std::atomic<bool> stop{false};
  StudyRunHooks hooks;
  hooks.stop_flag = &stop;
  std::jthread stopper([&] {
    std::this_thread::sleep_for(uninterrupted / 2);
    stop.store(true);
  });
  const int first = run(study, db_path(), 2, hooks);
  stopper.join();
  EXPECT_TRUE(first == 130 || first == 0) << first;
  ASSERT_EQ(run(study, db_path(), 2), 0);
  EXPECT_EQ(stored_results(db_path()), stored_results(db_path("reference.sqlite")));
}

TEST_F(StudyRunner, FailingRunsAreStoredFailedAndTheOthersFinish) {
  StudyRunHooks hooks;
  hooks.simulate = [](const RunSpec& spec, const RunControl& control) {
    if (spec.scene.volume_fraction == 0.5) throw std::runtime_error("injected exception");
    if (spec.scene.volume_fraction == 0.55) {
      RunOutcome outcome;
      outcome.end = RunEnd::failed;
      outcome.error = "unstable: injected NaN";
      return outcome;
    }
    return run_simulation(spec, control);
  };
  const std::string study = write_study(tiny_study("failing", {0.45, 0.5, 0.55, 0.6}, {1e3}));
  EXPECT_EQ(run(study, db_path(), 2, hooks), 1) << last_summary_;
  EXPECT_EQ(count(db_path(), "select count(*) from runs where status in ('done', 'not_converged')"), 2);
  EXPECT_EQ(dump(db_path(), "select C, error from runs where status = 'failed' order by C"),
            (std::vector<std::string>{
                fmt::format("0.5#{:016x} | exception: injected exception", std::bit_cast<std::uint64_t>(0.5)),
                fmt::format("0.55#{:016x} | unstable: injected NaN", std::bit_cast<std::uint64_t>(0.55))}));
  EXPECT_EQ(count(db_path(), "select count(*) from results r join runs u on u.id = r.run_id where u.status = 'failed'"),
            0);

  testing::internal::CaptureStdout();
  EXPECT_EQ(status_command(db_path()), 0);
  const std::string status = testing::internal::GetCapturedStdout();
  EXPECT_NE(status.find("2 failed"), std::string::npos) << status;
  EXPECT_NE(status.find("C=0.5 "), std::string::npos) << status;
  EXPECT_NE(status.find("injected exception"), std::string::npos) << status;
  EXPECT_NE(status.find("unstable: injected NaN"), std::string::npos) << status;

  // Failed runs are not retried by a rerun.
  SimulationLog log;
  EXPECT_EQ(run(study, db_path(), 2, logging_hooks(log)), 1);
  EXPECT_TRUE(log.runs.empty());
}

TEST_F(StudyRunner, StatusOfAMissingStoreFailsWithoutCreatingIt) {
  testing::internal::CaptureStderr();
  EXPECT_EQ(status_command(db_path()), 2);
  testing::internal::GetCapturedStderr();
  EXPECT_FALSE(fs::exists(db_path()));
}

TEST_F(StudyRunner, ValidatePrintsRunCountAndCostOrEveryError) {
  json study = tiny_study("counted", {0.45, 0.55}, {1e3, 3e3, 1e4});
  study["replicas"] = 2;
  testing::internal::CaptureStdout();
  EXPECT_EQ(validate_study_command(write_study(study)), 0);
  const std::string out = testing::internal::GetCapturedStdout();
  EXPECT_NE(out.find("counted: 12 runs (6 points x 2 replicas), estimated cost "), std::string::npos) << out;

  study["base"]["box"] = 2;
  study["grids"][0]["C"] = {0.9};
  testing::internal::CaptureStderr();
  EXPECT_EQ(validate_study_command(write_study(study)), 2);
  const std::string errors = testing::internal::GetCapturedStderr();
  EXPECT_NE(errors.find("/base/box:"), std::string::npos) << errors;
  EXPECT_NE(errors.find("/grids/0/C/0:"), std::string::npos) << errors;
}

TEST(SteadyStateProgress, IsOneOnlyOnceConvergedAndBoundedByTheStrainReached) {
  SteadyStateSettings settings;
  SteadyStateAssessment converged;
  converged.converged = true;
  EXPECT_EQ(steady_state_progress(converged, settings, settings.min_strain), 1.0);

  SteadyStateAssessment early;
  early.estimates.resize(kQuantityCount, Estimate{1.0, 1e-6, 1e6, 1.0, 1000, 1.0});
  EXPECT_LE(steady_state_progress(early, settings, settings.min_strain / 4), 0.25);
  EXPECT_LT(steady_state_progress(early, settings, 2 * settings.min_strain), 1.0);
  EXPECT_GT(steady_state_progress(early, settings, 2 * settings.min_strain), 0.9);
}

// ---------------------------------------------------------------------------------------------------------
// The shipped studies.

const fs::path kStudies = fs::path(SHEARSTUDY_SOURCE_DIR) / "studies";

Study load_shipped(const std::string& file) {
  StudyParseResult result = load_study_file((kStudies / file).string());
  std::string errors;
  for (const StudyError& e : result.errors) errors += "\n  " + e.to_string();
  EXPECT_TRUE(result.study.has_value()) << file << errors;
  return result.study.value_or(Study{});
}

std::set<std::vector<double>> points(const Study& study) {
  std::set<std::vector<double>> out;
  for (const RunSpec& run : study.runs) {
    EXPECT_EQ(run.scene.box, (std::array<double, 3>{10, 10, 10}));
    out.insert({run.scene.volume_fraction, run.scene.kstar, run.scene.restitution, run.scene.friction});
  }
  return out;
}

TEST(ShippedStudies, PaperTransitionIsTheFullCTimesKstarGrid) {
  const Study study = load_shipped("paper-transition.json");
  std::set<std::vector<double>> expected;
  for (double C : {0.40, 0.45, 0.50, 0.55, 0.58, 0.60, 0.62, 0.65})
    for (double kstar : {1e2, 1e3, 1e4, 1e5, 1e6}) expected.insert({C, kstar, 0.7, 0.5});
  EXPECT_EQ(points(study), expected);
  EXPECT_EQ(study.runs.size(), 40u);
}

TEST(ShippedStudies, PaperSensitivityIsTheReferenceAndItsOneAtATimeVariations) {
  const Study study = load_shipped("paper-sensitivity.json");
  const std::vector<double> reference{0.60, 1e4, 0.7, 0.5};
  const std::vector<std::vector<double>> variations{{0.40, 0.50, 0.60, 0.65}, {1e2, 1e4, 1e6}, {0.1, 0.7, 1.0},
                                                    {0.1, 0.5, 0.75}};
  std::set<std::vector<double>> expected;
  for (std::size_t k = 0; k < variations.size(); ++k)
    for (double v : variations[k]) {
      std::vector<double> point = reference;
      point[k] = v;
      expected.insert(point);
    }
  EXPECT_EQ(points(study), expected);
  EXPECT_EQ(study.runs.size(), 10u);
}

TEST(ShippedStudies, QuickIsValidAndSmall) {
  const Study study = load_shipped("quick.json");
  EXPECT_EQ(study.name, "quick");
  double cost = 0;
  for (const RunSpec& run : study.runs) cost += estimated_cost(run);
  // About two minutes on two cores; the estimate is an upper bound (it counts every run to max_strain).
  EXPECT_LT(cost / kReferenceParticleStepsPerSecond, 2 * 10 * 60.0);
}

}  // namespace
}  // namespace shearstudy
