// Tests of `shearstudy refine` (engine/analysis/refine.h, engine/cli/refine_command.h): where it proposes new C
// values, how a round shares the budget among families, and whole refinements of one and several families on a
// stand-in simulation whose curves cross at a known C_t, through the real study runner and results store.
#include "engine/analysis/refine.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/cli/refine_command.h"
#include "engine/store/store.h"
#include "engine/study/study.h"
#include "tests/test_support.h"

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
// Sharing a round's budget among families

// A family at K* = 1e2, 1e4, 1e6 whose C_t has the given errors and two crossing intervals to refine.
TransitionFamily family_needing(double C_t_err, double statistical, double model) {
  TransitionFamily f = family_with({crossing_in(0.50, 0.60, 0.004, 0.001), crossing_in(0.60, 0.65, 0.002, 0.001)}, {});
  f.kstars = {1e2, 1e4, 1e6};
  f.transition.C_t = 0.58;
  f.transition.used = 2;
  f.transition.C_t_err = C_t_err;
  f.transition.C_t_err_statistical = statistical;
  f.transition.C_t_err_model = model;
  return f;
}

TEST(RefinePlan, ServesTheWorstFamilyFirstButEveryFamilyOnceBeforeAnySecondPoint) {
  const std::vector<TransitionFamily> families = {family_needing(0.02, 0.001, 0.02), family_needing(0.01, 0.001, 0.01),
                                                  family_needing(0.03, 0.001, 0.03)};
  RefineOptions options;
  options.target = 0.005;
  // 12 runs: a point each (9), then the worst family's second (3).
  auto plan = plan_refinement_round(families, options, 12, 1, true);
  ASSERT_EQ(plan.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(plan[i].family, i);
    EXPECT_EQ(plan[i].state, FamilyState::refining);
    EXPECT_EQ(plan[i].runs_per_point, 3);
  }
  EXPECT_EQ(plan[0].points.size(), 1u);
  EXPECT_EQ(plan[1].points.size(), 1u);
  EXPECT_EQ(plan[2].points.size(), 2u);
  // 5 runs: the worst family's first point only; the others cannot afford one.
  plan = plan_refinement_round(families, options, 5, 1, true);
  EXPECT_EQ(plan[2].state, FamilyState::refining);
  EXPECT_EQ(plan[2].points.size(), 1u);
  EXPECT_EQ(plan[0].state, FamilyState::budget_spent);
  EXPECT_EQ(plan[1].state, FamilyState::budget_spent);
  EXPECT_TRUE(plan[0].points.empty());
  // Two replicas double a point's cost.
  plan = plan_refinement_round(families, options, 12, 2, true);
  EXPECT_EQ(plan[2].runs_per_point, 6);
  EXPECT_EQ(plan[2].points.size(), 1u);
  EXPECT_EQ(plan[0].points.size(), 1u);
  EXPECT_EQ(plan[1].state, FamilyState::budget_spent);
}

TEST(RefinePlan, SaysPerFamilyWhyItGetsNoPoints) {
  TransitionFamily no_C_t = family_needing(0.02, 0.001, 0.02);
  no_C_t.transition.C_t = kAnalysisNaN;
  no_C_t.transition.used = 0;
  const TransitionFamily met = family_needing(0.004, 0.001, 0.004);
  const TransitionFamily scattered = family_needing(0.02, 0.002, 0.003);  // 0.0036 in quadrature: Birge-scaled
  TransitionFamily narrow = family_needing(0.02, 0.001, 0.02);
  narrow.transition.crossings = {crossing_in(0.580, 0.584, 0.02, 0.001)};
  const TransitionFamily in_need = family_needing(0.02, 0.001, 0.02);
  const std::vector<TransitionFamily> families = {no_C_t, met, scattered, narrow, in_need};
  RefineOptions options;
  options.target = 0.005;
  auto plan = plan_refinement_round(families, options, 100, 1, true);
  EXPECT_EQ(plan[0].state, FamilyState::no_C_t);
  EXPECT_EQ(plan[1].state, FamilyState::met);
  EXPECT_EQ(plan[2].state, FamilyState::cannot_meet);
  EXPECT_EQ(plan[3].state, FamilyState::no_interval);
  EXPECT_EQ(plan[4].state, FamilyState::refining);
  EXPECT_EQ(plan[4].points.size(), 2u);
  plan = plan_refinement_round(families, options, 100, 1, false);
  EXPECT_EQ(plan[1].state, FamilyState::met);
  EXPECT_EQ(plan[4].state, FamilyState::rounds_spent);
  EXPECT_TRUE(plan[4].points.empty());
}

// ---------------------------------------------------------------------------------------------------------
// Whole refinements on a stand-in simulation

// Every pair of K* curves of P crosses at C_t (ln P_a - ln P_b is proportional to tanh((C - C_t) / w)), and
// sigma_xy goes from K*-independent to proportional to K* around it. Errors are 1e-4 of each mean. With
// `drift`, the curve of K* is centred at C_t + drift log10(K* / 1e4): the crossings then disagree. C_t moves with
// friction by `per_mu` (C_t + per_mu (mu - 0.5)), and at mu = `uncrossed_mu` the curves never cross.
struct StandIn {
  double C_t = 0.573;
  double drift = 0.0;
  double per_mu = 0.0;
  double uncrossed_mu = -1.0;
  double C_t_at(double mu) const { return C_t + per_mu * (mu - 0.5); }
  RunOutcome operator()(const RunSpec& spec, const RunControl&) const {
    const double C = spec.scene.volume_fraction, K = spec.scene.kstar, mu = spec.scene.friction;
    const double centre = mu == uncrossed_mu ? 2.0 : C_t_at(mu) + drift * std::log10(K / 1e4);
    std::array<double, kQuantityCount> mean, err;
    for (std::size_t q = 0; q < kQuantityCount; ++q) {
      mean[q] = 1.0;
      if (static_cast<Quantity>(q) == Quantity::P) mean[q] = 2.0 * std::exp(0.8 * std::log(K / 1e4) * std::tanh((C - centre) / 0.03));
      if (static_cast<Quantity>(q) == Quantity::sigma_xy)
        mean[q] = 0.1 * std::pow(K, 0.5 * (1.0 + std::tanh((C - C_t) / 0.02)));
      err[q] = 1e-4 * mean[q];
    }
    return testing_support::converged_outcome(spec, 10.0, mean, err);
  }
};

class Refine : public ::testing::Test {
 protected:
  std::string db() const { return (dir_ / "results.sqlite").string(); }

  // Runs the coarse study: C = 0.40, 0.50, 0.60, 0.65 at K* = 1e2, 1e4, 1e6, at each given friction (the base's
  // 0.5 when none is given): one family per friction.
  void run_coarse_study(const StandIn& stand_in, const std::vector<double>& frictions = {}) {
    json grids = json::array();
    const json grid = {{"C", {0.40, 0.50, 0.60, 0.65}}, {"kstar", {1e2, 1e4, 1e6}}};
    if (frictions.empty()) grids.push_back(grid);
    for (double mu : frictions) {
      json g = grid;
      g["mu"] = {mu};
      grids.push_back(g);
    }
    const json study = {{"name", "coarse"}, {"base", {{"box", 4}}}, {"grids", grids}};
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

  TransitionEstimate transition_now(std::optional<double> mu = std::nullopt) {
    ResultsStore store(db());
    const auto families = analyze_transition(grid_points(store.finished_runs(std::string("coarse"))), Quantity::P);
    if (mu) {
      for (const TransitionFamily& f : families)
        if (f.fixed.scene.friction == *mu) return f.transition;
      ADD_FAILURE() << "no family at mu = " << *mu;
      return {};
    }
    return families.front().transition;
  }

  // The number of runs of the study at that friction.
  std::size_t runs_at(double mu) {
    ResultsStore store(db());
    std::size_t n = 0;
    for (const ResultsStore::RunRow& run : store.runs_of_study(store.find_study("coarse").value()))
      n += run_spec_from_json(json::parse(run.spec_json)).scene.friction == mu;
    return n;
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

  testing_support::TemporaryDirectory directory_{"refine"};
  fs::path dir_ = directory_.path();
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

TEST_F(Refine, GrowsEveryFamilyInOneSessionPerRoundAndReportsAFamilyWithoutCt) {
  StandIn stand_in;
  stand_in.per_mu = -0.08;      // C_t = 0.593 at mu = 0.25, 0.573 at mu = 0.5
  stand_in.uncrossed_mu = 1.0;  // no crossing at all
  run_coarse_study(stand_in, {0.25, 0.5, 1.0});
  for (double mu : {0.25, 0.5})
    ASSERT_GT(transition_now(mu).C_t_err, 0.005) << "mu = " << mu << ": the coarse grid must leave C_t uncertain";

  RefineOptions o = options();
  o.target = 0.002;
  o.budget_runs = 150;
  o.quiet = false;
  std::string output;
  ASSERT_EQ(refine(o, stand_in, output), 0) << output;

  // Both families with a crossing met the target, near their own C_t; the third is reported, not fatal.
  for (double mu : {0.25, 0.5}) {
    const TransitionEstimate t = transition_now(mu);
    EXPECT_LE(t.C_t_err, 0.002) << "mu = " << mu;
    EXPECT_NEAR(t.C_t, stand_in.C_t_at(mu), std::max(3.0 * t.C_t_err, 1e-4)) << "mu = " << mu;
    EXPECT_GT(runs_at(mu), 12u) << "mu = " << mu << " was not refined";
  }
  EXPECT_EQ(runs_at(1.0), 12u);
  const auto lines = testing_support::lines_of(output);
  EXPECT_TRUE(std::any_of(lines.begin(), lines.end(), [](const std::string& line) {
    return line.find("[e = 0.7, mu = 1,") != std::string::npos && line.find("no C_t of P") != std::string::npos;
  })) << output;

  // One line per family per round, one study session per round holding the new points of both families.
  std::size_t rounds = 0, family_lines = 0, sessions = 0, both = 0;
  for (const std::string& line : lines) {
    rounds += line.rfind("refine \"coarse\" round ", 0) == 0;
    family_lines += line.rfind("  [", 0) == 0;
    sessions += line.find("new runs of") != std::string::npos && line.find("in one study session") != std::string::npos;
    both += line.find("new runs of 2 families in one study session") != std::string::npos;
  }
  EXPECT_GE(rounds, 2u) << output;
  EXPECT_EQ(family_lines, 3 * rounds) << output;
  EXPECT_EQ(sessions, rounds - 1) << output;
  EXPECT_GE(both, 1u) << output;

  // The summary table: a row per family.
  const auto summary = output.find("refine \"coarse\": ");
  ASSERT_NE(summary, std::string::npos) << output;
  const std::string table = output.substr(summary);
  for (const char* row : {"mu = 0.25", "mu = 0.5", "mu = 1"}) EXPECT_NE(table.find(row), std::string::npos) << table;
  EXPECT_NE(table.find("target met"), std::string::npos) << table;
  EXPECT_NE(table.find("no C_t"), std::string::npos) << table;

  // The grown study file: the three coarse grids, then one grid of a single friction per refined family and round.
  const json grown = json::parse(testing_support::read_file(dir_ / "results.coarse.refined.json"));
  ASSERT_GT(grown["grids"].size(), 4u);
  for (std::size_t i = 3; i < grown["grids"].size(); ++i) {
    const json& g = grown["grids"][i];
    ASSERT_EQ(g["mu"].size(), 1u) << g.dump();
    EXPECT_NE(g["mu"][0].get<double>(), 1.0) << g.dump();
    EXPECT_EQ(g["kstar"].size(), 3u) << g.dump();
  }
  const StudyParseResult parsed = load_study_file((dir_ / "results.coarse.refined.json").string());
  ASSERT_TRUE(parsed.study);
  EXPECT_EQ(parsed.study->runs.size(), run_Cs().size());
}

TEST_F(Refine, IsNotMetWhileOneFamilyWithACtMissesTheTarget) {
  StandIn stand_in;
  stand_in.per_mu = -0.08;
  run_coarse_study(stand_in, {0.25, 0.5});
  RefineOptions o = options();
  o.target = 0.002;
  o.budget_runs = 150;
  o.max_rounds = 1;  // one round cannot bring both to 0.002
  std::string output;
  EXPECT_EQ(refine(o, stand_in, output), 1) << output;
  EXPECT_NE(output.find("rounds spent"), std::string::npos) << output;
}

TEST_F(Refine, RefusesAStudyWithoutACtInAnyFamilyWithoutRunning) {
  StandIn stand_in;
  stand_in.uncrossed_mu = 0.5;
  run_coarse_study(stand_in);
  RefineOptions o = options();
  testing::internal::CaptureStderr();
  std::string output;
  EXPECT_EQ(refine(o, stand_in, output), 2) << output;
  const std::string errors = testing::internal::GetCapturedStderr();
  EXPECT_NE(errors.find("no C_t of P to refine toward"), std::string::npos) << errors;
  EXPECT_EQ(run_Cs().size(), 12u);
  EXPECT_FALSE(fs::exists(dir_ / "results.coarse.refined.json"));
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
