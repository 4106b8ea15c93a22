// Tests of `shearstudy refine` (engine/analysis/refine.h, engine/cli/refine_command.h): where it proposes new C values, and whole refinements on a
// stand-in simulation whose curves cross at a known C_t, through the real study runner and results store.
#include "engine/analysis/refine.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/cli/refine_command.h"
#include "engine/store/store.h"
#include "engine/study/study.h"

namespace shearstudy {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// ---------------------------------------------------------------------------------------------------------
// Proposals

Crossing crossing_in(double low, double high, double model, double statistical) {
  Crossing c;
  c.x_low = low;
  c.x_high = high;
  c.x = 0.5 * (low + high);
  c.x_err_model = model;
  c.x_err_statistical = statistical;
  c.x_err = std::hypot(model, statistical);
  c.used = true;
  c.label_a = 1e2;
  c.label_b = 1e4;
  return c;
}

RegimeSlope slope_at(double C, Regime regime) {
  RegimeSlope r;
  r.C = C;
  r.regime = regime;
  return r;
}

TransitionFamily family_with(std::vector<Crossing> crossings, std::vector<RegimeSlope> stress_slopes) {
  TransitionFamily f;
  f.transition.crossings = std::move(crossings);
  QuantitySlopes s;
  s.quantity = Quantity::sigma_xy;
  s.per_C = std::move(stress_slopes);
  f.slopes.push_back(s);
  return f;
}

TEST(RefineProposal, CrossingIntervalWithTheLargestModelErrorShareComesFirstThenTheRegimeBoundary) {
  const TransitionFamily f = family_with(
      {crossing_in(0.55, 0.58, 0.0005, 0.001), crossing_in(0.58, 0.60, 0.004, 0.001),
       crossing_in(0.58, 0.60, 0.003, 0.001)},
      {slope_at(0.50, Regime::inertial), slope_at(0.55, Regime::intermediate), slope_at(0.60, Regime::intermediate),
       slope_at(0.65, Regime::quasi_static)});
  RefineOptions options;
  options.points_per_round = 4;
  const auto points = propose_refinement(f, options);
  ASSERT_EQ(points.size(), 4u);
  EXPECT_NEAR(points[0].C, 0.59, 1e-12);  // the interval whose crossings hold most of the model error
  EXPECT_NE(points[0].reason.find("[0.58, 0.6]"), std::string::npos) << points[0].reason;
  // Regime boundaries, widest first: both are 0.05 wide, the first found wins the tie.
  EXPECT_NEAR(points[1].C, 0.525, 1e-12);
  EXPECT_NE(points[1].reason.find("regime boundary"), std::string::npos) << points[1].reason;
  EXPECT_NEAR(points[2].C, 0.565, 1e-12);  // the other crossing interval, rounded to 1e-4
  EXPECT_NEAR(points[3].C, 0.625, 1e-12);
}

TEST(RefineProposal, IntervalsTooNarrowForTheMinimumSpacingAreLeftAlone) {
  const TransitionFamily f = family_with({crossing_in(0.580, 0.584, 0.001, 0.0001)},
                                         {slope_at(0.58, Regime::inertial), slope_at(0.584, Regime::quasi_static)});
  RefineOptions options;
  options.min_spacing = 0.0025;
  EXPECT_TRUE(propose_refinement(f, options).empty());
  options.min_spacing = 0.001;
  const auto points = propose_refinement(f, options);
  ASSERT_EQ(points.size(), 1u);  // the crossing's and the boundary's midpoints coincide: proposed once
  EXPECT_NEAR(points[0].C, 0.582, 1e-12);
}

TEST(RefineProposal, CrossingsNotReproducedByTheResamplesProposeNothing) {
  Crossing c = crossing_in(0.5, 0.6, 0.01, 0.01);
  c.used = false;
  EXPECT_TRUE(propose_refinement(family_with({c}, {}), RefineOptions{}).empty());
}

// ---------------------------------------------------------------------------------------------------------
// Whole refinements on a stand-in simulation

// Every pair of K* curves of P crosses at C_t (ln P_a - ln P_b is proportional to tanh((C - C_t) / w)), and
// sigma_xy goes from K*-independent to proportional to K* around it. Errors are 1e-4 of each mean. With
// `drift`, the curve of K* is centred at C_t + drift log10(K* / 1e4): the crossings then disagree.
struct StandIn {
  double C_t = 0.573;
  double drift = 0.0;
  RunOutcome operator()(const RunSpec& spec, const RunControl&) const {
    const double C = spec.scene.volume_fraction, K = spec.scene.kstar;
    const double centre = C_t + drift * std::log10(K / 1e4);
    RunOutcome out;
    out.end = RunEnd::converged;
    out.particles = 100;
    out.steps = 1000;
    out.strain = 10.0;
    out.assessment.converged = true;
    out.assessment.estimates.resize(kQuantityCount);
    for (std::size_t q = 0; q < kQuantityCount; ++q) {
      double mean = 1.0;
      if (static_cast<Quantity>(q) == Quantity::P) mean = 2.0 * std::exp(0.8 * std::log(K / 1e4) * std::tanh((C - centre) / 0.03));
      if (static_cast<Quantity>(q) == Quantity::sigma_xy)
        mean = 0.1 * std::pow(K, 0.5 * (1.0 + std::tanh((C - C_t) / 0.02)));
      Estimate& e = out.assessment.estimates[q];
      e.mean = mean;
      e.standard_error = 1e-4 * mean;
      e.n_eff = 100;
      e.stddev = 1e-3 * mean;
      e.n = 1000;
    }
    out.energy_balance.mean = 0.0;
    out.energy_balance.standard_error = 1e-3;
    return out;
  }
};

class Refine : public ::testing::Test {
 protected:
  void SetUp() override {
    static int counter = 0;
    dir_ = fs::temp_directory_path() / ("shearstudy_refine_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string db() const { return (dir_ / "results.sqlite").string(); }

  // Runs the coarse study: C = 0.40, 0.50, 0.60, 0.65 at K* = 1e2, 1e4, 1e6.
  void run_coarse_study(const StandIn& stand_in) {
    const json study = {{"name", "coarse"},
                        {"base", {{"box", 4}}},
                        {"grids", json::array({{{"C", {0.40, 0.50, 0.60, 0.65}}, {"kstar", {1e2, 1e4, 1e6}}}})}};
    const std::string path = (dir_ / "coarse.json").string();
    std::ofstream(path) << study.dump(2);
    RunCommandOptions run;
    run.study_path = path;
    run.db_path = db();
    run.threads = 2;
    run.quiet = true;
    testing::internal::CaptureStdout();
    ASSERT_EQ(run_study_command(run, hooks(stand_in)), 0);
    testing::internal::GetCapturedStdout();
  }

  static StudyRunHooks hooks(const StandIn& stand_in) {
    StudyRunHooks h;
    h.simulate = stand_in;
    return h;
  }

  RefineOptions options() const {
    RefineOptions o;
    o.db_path = db();
    o.study = "coarse";
    o.threads = 2;
    o.quiet = true;
    return o;
  }

  // Runs refine, returning its exit status; its stdout goes to `output`.
  int refine(const RefineOptions& o, const StandIn& stand_in, std::string& output) {
    testing::internal::CaptureStdout();
    const int status = refine_command(o, hooks(stand_in));
    output = testing::internal::GetCapturedStdout();
    return status;
  }

  TransitionEstimate transition_now() {
    ResultsStore store(db());
    const auto families = analyze_transition(grid_points(store.finished_runs(std::string("coarse"))), Quantity::P);
    return families.front().transition;
  }

  // The C of every run of the study (those whose status and C pass `keep`), in increasing order.
  std::vector<double> run_Cs(const std::function<bool(const std::string& status, double C)>& keep = {}) {
    ResultsStore store(db());
    std::vector<double> out;
    for (const ResultsStore::RunRow& run : store.runs_of_study(store.find_study("coarse").value())) {
      const double C = run_spec_from_json(json::parse(run.spec_json)).scene.volume_fraction;
      if (!keep || keep(run.status, C)) out.push_back(C);
    }
    std::sort(out.begin(), out.end());
    return out;
  }

  fs::path dir_;
};

TEST_F(Refine, NarrowsTheCrossingUntilTheTargetAndStoresOrdinaryRuns) {
  const StandIn stand_in;
  run_coarse_study(stand_in);
  const TransitionEstimate before = transition_now();
  ASSERT_GT(before.C_t_err, 0.005) << "the coarse grid must leave C_t uncertain for this test to mean anything";

  RefineOptions o = options();
  o.target = 0.002;
  o.budget_runs = 60;
  std::string output;
  ASSERT_EQ(refine(o, stand_in, output), 0) << output;
  EXPECT_NE(output.find("target met"), std::string::npos) << output;

  const TransitionEstimate after = transition_now();
  EXPECT_LE(after.C_t_err, 0.002);
  EXPECT_NEAR(after.C_t, stand_in.C_t, std::max(3.0 * after.C_t_err, 1e-4)) << after.C_t << " +- " << after.C_t_err;
  EXPECT_LT(std::abs(after.C_t - stand_in.C_t), std::abs(before.C_t - stand_in.C_t) + 1e-12);

  // New points are ordinary, finished runs of the study, at every K*, inside the coarse grid, on a 1e-4 grid.
  const std::vector<double> all = run_Cs();
  ASSERT_GT(all.size(), 12u);
  EXPECT_LE(all.size(), 12u + 60u);
  EXPECT_EQ(run_Cs([](const std::string& status, double) { return status != "done"; }).size(), 0u);
  EXPECT_EQ(all.size() % 3, 0u);
  for (double C : run_Cs([](const std::string&, double C) { return C != 0.4 && C != 0.5 && C != 0.6 && C != 0.65; })) {
    EXPECT_GT(C, 0.40);
    EXPECT_LT(C, 0.65);
    EXPECT_NEAR(C * 1e4, std::round(C * 1e4), 1e-6) << C;
  }

  // The grown study file reproduces the study: it validates and expands to exactly the stored runs.
  const fs::path grown = dir_ / "results.coarse.refined.json";
  ASSERT_TRUE(fs::exists(grown));
  const StudyParseResult parsed = load_study_file(grown.string());
  ASSERT_TRUE(parsed.study) << (parsed.errors.empty() ? "" : parsed.errors.front().to_string());
  EXPECT_EQ(parsed.study->runs.size(), all.size());

  // Refining again has nothing to do.
  ASSERT_EQ(refine(o, stand_in, output), 0) << output;
  EXPECT_EQ(run_Cs().size(), all.size());
}

TEST_F(Refine, StopsWhenTheBudgetIsSpent) {
  const StandIn stand_in;
  run_coarse_study(stand_in);
  RefineOptions o = options();
  o.target = 1e-7;
  o.budget_runs = 7;  // two new C values at three K* each; a third would need 9
  std::string output;
  EXPECT_EQ(refine(o, stand_in, output), 1) << output;
  EXPECT_NE(output.find("budget is spent"), std::string::npos) << output;
  EXPECT_EQ(run_Cs().size(), 12u + 6u);
}

TEST_F(Refine, SaysSoWhenTheCrossingsDriftBeyondWhatRefinementCanNarrow) {
  StandIn drifting;
  drifting.drift = 0.01;  // the curves' centres move by 0.01 per decade of K*
  run_coarse_study(drifting);
  RefineOptions o = options();
  o.target = 0.003;
  o.budget_runs = 60;
  std::string output;
  EXPECT_EQ(refine(o, drifting, output), 1) << output;
  EXPECT_NE(output.find("refining cannot meet it"), std::string::npos) << output;
  const TransitionEstimate t = transition_now();
  EXPECT_GT(t.birge, 1.0);
  EXPECT_GT(t.C_t_err, 0.003);
}

TEST_F(Refine, RefusesAMissingDatabaseAnUnknownStudyAndBadOptionsWithoutWriting) {
  RefineOptions o = options();
  testing::internal::CaptureStderr();
  EXPECT_EQ(refine_command(o), 2);
  EXPECT_FALSE(fs::exists(db()));

  run_coarse_study(StandIn{});
  o.study = "nonesuch";
  EXPECT_EQ(refine_command(o), 2);
  o = options();
  o.target = -1.0;
  EXPECT_EQ(refine_command(o), 2);
  o = options();
  o.quantity = "pressure";
  EXPECT_EQ(refine_command(o), 2);
  const std::string errors = testing::internal::GetCapturedStderr();
  EXPECT_NE(errors.find("no results store"), std::string::npos) << errors;
  EXPECT_NE(errors.find("no study \"nonesuch\""), std::string::npos) << errors;
  EXPECT_NE(errors.find("--target"), std::string::npos) << errors;
  EXPECT_NE(errors.find("--quantity"), std::string::npos) << errors;
  EXPECT_EQ(run_Cs().size(), 12u);
  EXPECT_FALSE(fs::exists(dir_ / "results.coarse.refined.json"));
}

}  // namespace
}  // namespace shearstudy
