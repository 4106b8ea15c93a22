// Tests of the analysis: the crossing finder and its resampled errors against analytic propagation and against
// repeated synthetic experiments, the power-law fits, regime labels and trends on data with known answers, and
// the three analyze commands (and tools/figures.py) on a small synthetic database written through ResultsStore.
#include "engine/analysis/analysis.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/cli/analyze_commands.h"
#include "engine/store/store.h"
#include "engine/study/study.h"
#include "tests/test_support.h"

namespace shearstudy {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

double stddev_of(const std::vector<double>& v) {
  double m = 0.0;
  for (double x : v) m += x;
  m /= static_cast<double>(v.size());
  double s = 0.0;
  for (double x : v) s += (x - m) * (x - m);
  return std::sqrt(s / static_cast<double>(v.size() - 1));
}

double mean_of(const std::vector<double>& v) {
  double m = 0.0;
  for (double x : v) m += x;
  return m / static_cast<double>(v.size());
}

// A curve sampled from a function of C, every point with the same absolute error.
template <typename F>
Curve curve_of(double label, const std::vector<double>& grid, F f, double err) {
  Curve c{label, {}};
  for (double x : grid) c.points.push_back({x, f(x), err});
  return c;
}

// ---------------------------------------------------------------------------------------------------------
// Crossing finder

TEST(ZeroCrossings, FindsEverySignChangeByLinearInterpolation) {
  const std::vector<double> x = {0, 1, 2, 3, 4};
  const std::vector<double> d = {1, -1, -1, 3, 3};
  const auto z = zero_crossings(x, d);
  ASSERT_EQ(z.size(), 2u);
  EXPECT_EQ(z[0].interval, 0u);
  EXPECT_DOUBLE_EQ(z[0].x, 0.5);
  EXPECT_EQ(z[1].interval, 2u);
  EXPECT_DOUBLE_EQ(z[1].x, 2.25);
}

TEST(ZeroCrossings, ZeroAtGridPointIsOneCrossingAndTouchingIsNone) {
  const std::vector<double> x = {0, 1, 2};
  const auto down = zero_crossings(x, std::vector<double>{1, 0, -1});
  ASSERT_EQ(down.size(), 1u);
  EXPECT_DOUBLE_EQ(down[0].x, 1.0);
  const auto up = zero_crossings(x, std::vector<double>{-1, 0, 1});
  ASSERT_EQ(up.size(), 1u);
  EXPECT_DOUBLE_EQ(up[0].x, 1.0);
  EXPECT_TRUE(zero_crossings(x, std::vector<double>{1, 0, 1}).empty());
}

const std::vector<double> kGrid = {0.40, 0.50, 0.55, 0.60, 0.62, 0.65};

// The options under which the crossing of straight lines y(C) is exact and only the data's noise counts: the
// tests of the resampling use them.
CrossingOptions linear_statistical_only() {
  CrossingOptions options;
  options.interpolation = Interpolation::linear;
  options.model_error = false;
  return options;
}

TEST(Crossing, StraightLinesCrossAtTheirIntersection) {
  const std::vector<Curve> curves = {curve_of(1e3, kGrid, [](double C) { return 2.0 - 3.0 * (C - 0.58); }, 0.01),
                                     curve_of(1e2, kGrid, [](double C) { return 2.0 + 5.0 * (C - 0.58); }, 0.01)};
  CrossingOptions options;
  options.interpolation = Interpolation::linear;
  const TransitionEstimate t = estimate_transition(curves, options);
  ASSERT_EQ(t.crossings.size(), 1u);
  const Crossing& c = t.crossings[0];
  EXPECT_NEAR(c.x, 0.58, 1e-12);
  EXPECT_EQ(c.x_low, 0.55);
  EXPECT_EQ(c.x_high, 0.60);
  // Pairs are ordered by K*: the lower label comes first whatever the order of the input.
  EXPECT_EQ(c.label_a, 1e2);
  EXPECT_EQ(c.curve_a, 1u);
  EXPECT_GT(c.probability, 0.99);
  EXPECT_TRUE(c.used);
  EXPECT_EQ(t.used, 1u);
  EXPECT_NEAR(t.C_t, 0.58, 1e-12);
}

TEST(Crossing, ResampledErrorMatchesLinearPropagation) {
  // d(C) = y_a - y_b = 6 (C - 0.58): -0.18 at C = 0.55 and 0.12 at 0.60. The root of the interpolant,
  // C = C_i + h d_i / (d_i - d_j), has dC/dd_i = -h d_j / (d_i - d_j)^2 and dC/dd_j = h d_i / (d_i - d_j)^2,
  // each d with variance 2 sigma^2. The noise is small next to |d|, so first order holds to a few per cent.
  const double sigma = 0.01, h = 0.05, di = -0.18, dj = 0.12;
  const double analytic = h * std::sqrt(di * di + dj * dj) * std::sqrt(2.0) * sigma / ((di - dj) * (di - dj));
  const std::vector<Curve> curves = {curve_of(1, kGrid, [](double C) { return 1.0 + 4.0 * (C - 0.58); }, sigma),
                                     curve_of(2, kGrid, [](double C) { return 1.0 - 2.0 * (C - 0.58); }, sigma)};
  CrossingOptions options = linear_statistical_only();
  options.resamples = 4000;
  const TransitionEstimate t = estimate_transition(curves, options);
  ASSERT_EQ(t.crossings.size(), 1u);
  EXPECT_EQ(t.crossings[0].x_err_model, 0.0);
  EXPECT_EQ(t.crossings[0].x_err, t.crossings[0].x_err_statistical);
  EXPECT_NEAR(t.crossings[0].x_err / analytic, 1.0, 0.06) << t.crossings[0].x_err << " vs " << analytic;
  EXPECT_NEAR(t.C_t_err / analytic, 1.0, 0.06);
  EXPECT_NEAR(t.C_t_err_independent / analytic, 1.0, 0.06);
}

TEST(Crossing, SameSeedGivesSameErrorsAndAnotherSeedOthers) {
  const std::vector<Curve> curves = {curve_of(1, kGrid, [](double C) { return 1.0 + 4.0 * (C - 0.58); }, 0.02),
                                     curve_of(2, kGrid, [](double C) { return 1.0 - 2.0 * (C - 0.58); }, 0.02)};
  CrossingOptions a, b;
  b.seed = a.seed + 1;
  EXPECT_EQ(estimate_transition(curves, a).crossings[0].x_err, estimate_transition(curves, a).crossings[0].x_err);
  EXPECT_NE(estimate_transition(curves, a).crossings[0].x_err, estimate_transition(curves, b).crossings[0].x_err);
}

TEST(Crossing, CurvesThatCrossTwiceReportBothAndTheirSpread) {
  const std::vector<double> grid = {0, 1, 2, 3, 4, 5};
  const std::vector<double> bump = {0, 2, 2, 2, 0, 0};
  Curve flat = curve_of(1, grid, [](double) { return 1.0; }, 0.01);
  Curve other{2, {}};
  for (std::size_t i = 0; i < grid.size(); ++i) other.points.push_back({grid[i], bump[i], 0.01});
  const std::vector<Curve> curves = {flat, other};
  const TransitionEstimate t = estimate_transition(curves, linear_statistical_only());
  ASSERT_EQ(t.crossings.size(), 2u);
  EXPECT_NEAR(t.crossings[0].x, 0.5, 1e-12);
  EXPECT_NEAR(t.crossings[1].x, 3.5, 1e-12);
  EXPECT_EQ(t.used, 2u);
  // Two transitions three units apart are no single C_t: the spread says so, far above the statistical error,
  // and the Birge ratio carries it into C_t_err (two equal-weight crossings: C_t_err = spread / sqrt(2)).
  EXPECT_NEAR(t.spread, 3.0 / std::sqrt(2.0), 1e-9);
  EXPECT_GT(t.spread, 50.0 * t.C_t_err_statistical);
  EXPECT_GT(t.birge, 50.0);
  EXPECT_NEAR(t.C_t_err / (t.spread / std::sqrt(2.0)), 1.0, 0.15);
}

TEST(Crossing, PairsAreComparedOnTheirCommonGridOnly) {
  Curve a{1, {{0.4, 5.0, 0.01}, {0.5, 1.0, 0.01}, {0.6, 0.0, 0.01}}};
  Curve b{2, {{0.5, 0.0, 0.01}, {0.6, 1.0, 0.01}, {0.7, 9.0, 0.01}}};
  const std::vector<Curve> curves = {a, b};
  const TransitionEstimate t = estimate_transition(curves);
  ASSERT_EQ(t.crossings.size(), 1u);
  EXPECT_NEAR(t.crossings[0].x, 0.55, 1e-12);
  EXPECT_EQ(t.crossings[0].x_low, 0.5);
}

TEST(Crossing, PointsWithoutAMeasurementAreIgnored) {
  Curve a = curve_of(1, kGrid, [](double C) { return 1.0 + 4.0 * (C - 0.58); }, 0.01);
  Curve b = curve_of(2, kGrid, [](double C) { return 1.0 - 2.0 * (C - 0.58); }, 0.01);
  a.points[3].y = kAnalysisNaN;  // C = 0.60: the crossing interval becomes [0.55, 0.62]
  const std::vector<Curve> curves = {a, b};
  const TransitionEstimate t = estimate_transition(curves, linear_statistical_only());
  ASSERT_EQ(t.crossings.size(), 1u);
  EXPECT_EQ(t.crossings[0].x_high, 0.62);
  EXPECT_NEAR(t.crossings[0].x, 0.58, 1e-12);
}

TEST(Transition, CombinedErrorMatchesScatterOfRepeatedExperiments) {
  // Four curves through (0.58, 1): six pair crossings from four curves of noise. Repeat the experiment
  // with fresh noise on the means; the scatter of C_t is the truth that C_t_err must estimate. The crossing
  // lies mid-interval, five standard errors of the difference from either end, so it stays in its interval.
  const std::vector<double> grid = {0.505, 0.555, 0.605, 0.655};
  const std::vector<double> slopes = {-2.0, 1.0, 4.0, 7.0};
  const double sigma = 0.01;
  std::mt19937_64 engine(7);
  std::normal_distribution<double> noise(0.0, sigma);
  CrossingOptions options = linear_statistical_only();
  options.resamples = 400;
  std::vector<double> C_t, reported, independent;
  for (int experiment = 0; experiment < 300; ++experiment) {
    std::vector<Curve> curves;
    for (std::size_t k = 0; k < slopes.size(); ++k) {
      Curve c{static_cast<double>(k), {}};
      for (double C : grid) c.points.push_back({C, 1.0 + slopes[k] * (C - 0.58) + noise(engine), sigma});
      curves.push_back(c);
    }
    options.seed = 1000 + static_cast<std::uint64_t>(experiment);
    const TransitionEstimate t = estimate_transition(curves, options);
    ASSERT_EQ(t.used, 6u);
    C_t.push_back(t.C_t);
    reported.push_back(t.C_t_err_statistical);
    independent.push_back(t.C_t_err_independent);
  }
  const double truth = stddev_of(C_t);
  EXPECT_NEAR(mean_of(C_t), 0.58, 3.0 * truth / std::sqrt(300.0));
  EXPECT_NEAR(mean_of(reported) / truth, 1.0, 0.12) << "truth " << truth;
  // The shared curves correlate the pairs: counting six independent crossings understates the error.
  EXPECT_LT(mean_of(independent), 0.85 * truth);
}

TEST(Crossing, LogarithmicInterpolationPlacesCrossingOfExponentialCurvesExactly) {
  // Curves that change by decades between grid points, like P* of stiff systems near C_t: straight lines in
  // ln y, so the logarithmic interpolant is exact and its cubic check agrees; linear interpolation of y is
  // pulled towards the grid point where both curves are small, and its model error must say so.
  auto steep = [](double C) { return 10.0 * std::exp(80.0 * (C - 0.583)); };
  auto falling = [](double C) { return 10.0 * std::exp(-30.0 * (C - 0.583)); };
  const std::vector<Curve> curves = {curve_of(1e6, kGrid, steep, 1e-6), curve_of(1e3, kGrid, falling, 1e-6)};
  const TransitionEstimate log_t = estimate_transition(curves);
  ASSERT_EQ(log_t.crossings.size(), 1u);
  EXPECT_TRUE(log_t.crossings[0].logarithmic);
  EXPECT_NEAR(log_t.crossings[0].x, 0.583, 1e-12);
  EXPECT_LT(log_t.crossings[0].x_err_model, 1e-9);

  CrossingOptions linear;
  linear.interpolation = Interpolation::linear;
  const TransitionEstimate lin_t = estimate_transition(curves, linear);
  ASSERT_EQ(lin_t.crossings.size(), 1u);
  const Crossing& c = lin_t.crossings[0];
  EXPECT_FALSE(c.logarithmic);
  EXPECT_GT(std::abs(c.x - 0.583), 0.005) << c.x;
  EXPECT_LE(std::abs(c.x - 0.583), 2.0 * c.x_err_model) << c.x << " +- " << c.x_err_model;
  EXPECT_NEAR(lin_t.C_t_err, lin_t.C_t_err_model, 1e-3 * lin_t.C_t_err);
}

TEST(Crossing, ModelErrorCoversTheInterpolationErrorAndShrinksWithTheGrid) {
  // ln y = ln K* tanh((C - 0.573) / 0.03): every pair crosses at exactly 0.573, and ln y is curved there, so
  // no interpolant is exact. On grids of spacing h, 2h/4 ... the crossing must lie within two model errors of
  // the truth, and both the error and the model error fall as the grid is refined.
  const double truth = 0.573;
  double previous_error = 1.0, previous_model = 1.0;
  for (double h : {0.05, 0.025, 0.0125}) {
    std::vector<double> grid;
    for (int i = 0; 0.40 + i * h <= 0.70 + 1e-9; ++i) grid.push_back(0.40 + i * h);
    std::vector<Curve> curves;
    for (double kstar : {1e2, 1e4})
      curves.push_back(curve_of(kstar, grid, [&](double C) { return std::exp(std::log(kstar) * std::tanh((C - truth) / 0.03)); },
                                1e-9));
    const TransitionEstimate t = estimate_transition(curves);
    ASSERT_EQ(t.used, 1u) << h;
    const Crossing& c = t.crossings[0];
    const double error = std::abs(c.x - truth);
    EXPECT_LE(error, 2.0 * c.x_err_model) << "h " << h << ": " << c.x << " +- " << c.x_err_model;
    EXPECT_LT(error, previous_error) << h;
    EXPECT_LT(c.x_err_model, previous_model) << h;
    EXPECT_NEAR(t.C_t_err, c.x_err_model, 1e-3 * c.x_err_model);
    previous_error = error;
    previous_model = c.x_err_model;
  }
}

TEST(Crossing, TwoGridPointsWithoutAlternativeAreUniformOnTheirInterval) {
  const std::vector<double> grid = {0.5, 0.6};
  const std::vector<Curve> curves = {curve_of(1, grid, [](double C) { return C - 0.55; }, 1e-9),
                                     curve_of(2, grid, [](double C) { return 0.55 - C; }, 1e-9)};
  const TransitionEstimate t = estimate_transition(curves);  // values <= 0: linear, no stencil, no transform
  ASSERT_EQ(t.crossings.size(), 1u);
  EXPECT_NEAR(t.crossings[0].x, 0.55, 1e-12);
  EXPECT_NEAR(t.crossings[0].x_err_model, 0.1 / std::sqrt(12.0), 1e-12);
}

// ---------------------------------------------------------------------------------------------------------
// Fits

const std::vector<double> kKstars = {1e2, 1e3, 1e4, 1e5, 1e6};

TEST(PowerLaw, RecoversExponentAndPrefactorOfExactPowerLaw) {
  std::vector<double> y, err;
  for (double k : kKstars) {
    y.push_back(3.0 * std::pow(k, 0.7));
    err.push_back(0.01 * y.back());
  }
  const PowerLawFit fit = fit_power_law(kKstars, y, err);
  EXPECT_NEAR(fit.exponent, 0.7, 1e-12);
  EXPECT_NEAR(fit.log_prefactor, std::log(3.0), 1e-10);
  EXPECT_NEAR(fit.line.chi2, 0.0, 1e-12);
  EXPECT_EQ(fit.line.dof, 3);
  // Equal relative errors r: var(slope) = r^2 / sum (ln K - mean ln K)^2, here with ln K = ln 10 * (2..6).
  const double sxx = std::log(10.0) * std::log(10.0) * 10.0;
  EXPECT_NEAR(fit.exponent_err, 0.01 / std::sqrt(sxx), 1e-12);
}

TEST(PowerLaw, ExponentErrorMatchesScatterOfNoisyFits) {
  std::mt19937_64 engine(11);
  std::normal_distribution<double> noise(0.0, 0.02);
  std::vector<double> exponents, errors;
  for (int experiment = 0; experiment < 2000; ++experiment) {
    std::vector<double> y, err;
    for (double k : kKstars) {
      const double exact = 2.0 * std::pow(k, -0.5);
      y.push_back(exact * (1.0 + noise(engine)));
      err.push_back(0.02 * exact);
    }
    const PowerLawFit fit = fit_power_law(kKstars, y, err);
    exponents.push_back(fit.exponent);
    errors.push_back(fit.line.slope_err);
  }
  const double truth = stddev_of(exponents);
  EXPECT_NEAR(mean_of(exponents), -0.5, 3.0 * truth / std::sqrt(2000.0));
  EXPECT_NEAR(mean_of(errors) / truth, 1.0, 0.06);
}

TEST(PowerLaw, ScatterBeyondTheErrorBarsWidensTheExponentError) {
  // Deviations of +-10% around a power law, with error bars of 1%: chi2 per dof far above 1.
  const std::vector<double> wobble = {1.1, 0.9, 1.1, 0.9, 1.1};
  std::vector<double> y, err;
  for (std::size_t i = 0; i < kKstars.size(); ++i) {
    y.push_back(std::pow(kKstars[i], 1.0) * wobble[i]);
    err.push_back(0.01 * y.back());
  }
  const PowerLawFit fit = fit_power_law(kKstars, y, err);
  ASSERT_GT(fit.line.birge, 5.0);
  EXPECT_DOUBLE_EQ(fit.exponent_err, fit.line.slope_err * fit.line.birge);
}

TEST(PowerLaw, SkipsPointsWithoutALogarithm) {
  const std::vector<double> x = {1e2, 1e3, 1e4, 1e5};
  const std::vector<double> y = {1e2, -5.0, 1e4, 0.0};
  const std::vector<double> err = {1.0, 1.0, 100.0, 1.0};
  const PowerLawFit fit = fit_power_law(x, y, err);
  EXPECT_EQ(fit.line.points, 2u);
  EXPECT_NEAR(fit.exponent, 1.0, 1e-12);
}

TEST(LinearFit, NoiselessPointsGiveAnUnweightedExactFit) {
  const std::vector<double> x = {1, 2, 3, 4};
  const std::vector<double> y = {3, 5, 7, 9};
  const std::vector<double> sigma = {0, 0, 0, 0};
  const LinearFit fit = fit_line(x, y, sigma);
  EXPECT_FALSE(fit.weighted);
  EXPECT_NEAR(fit.slope, 2.0, 1e-12);
  EXPECT_NEAR(fit.intercept, 1.0, 1e-12);
  EXPECT_NEAR(fit.slope_err, 0.0, 1e-12);
}

// ---------------------------------------------------------------------------------------------------------
// Regimes, trends, shares, balance

TEST(Regime, LabelsFollowTheExponentsWithinTwoSigmaOrTolerance) {
  const RegimeExponents stress = *regime_exponents(Quantity::sigma_xy);
  EXPECT_EQ(classify_regime(0.05, 0.01, stress), Regime::inertial);
  EXPECT_EQ(classify_regime(0.95, 0.02, stress), Regime::quasi_static);
  EXPECT_EQ(classify_regime(0.50, 0.05, stress), Regime::intermediate);
  EXPECT_EQ(classify_regime(0.30, 0.16, stress), Regime::inertial);       // beyond 0.15, within 2 sigma
  EXPECT_EQ(classify_regime(0.20, 0.01, stress), Regime::intermediate);   // beyond both
  EXPECT_EQ(classify_regime(0.50, 0.40, stress), Regime::undetermined);   // consistent with both
  EXPECT_EQ(classify_regime(kAnalysisNaN, 0.1, stress), Regime::undetermined);

  const RegimeExponents P = *regime_exponents(Quantity::P);
  EXPECT_EQ(P.inertial, -0.5);
  EXPECT_EQ(classify_regime(-0.45, 0.02, P), Regime::inertial);
  EXPECT_EQ(classify_regime(0.0, 0.02, P), Regime::intermediate);
  EXPECT_EQ(classify_regime(1.1, 0.02, P), Regime::quasi_static);
  EXPECT_EQ(regime_exponents(Quantity::coordination)->quasi_static, 0.0);
  EXPECT_EQ(regime_exponents(Quantity::contact_time_number)->inertial, 0.0);
  EXPECT_EQ(regime_exponents(Quantity::contact_time_number)->quasi_static, 0.5);
  EXPECT_FALSE(regime_exponents(Quantity::mu_eff).has_value());
}

TEST(Trend, SignificantStepsDecideTheDirection) {
  const std::vector<double> x = {0.5, 0.6, 0.8, 0.9};
  const std::vector<double> err = {0.1, 0.1, 0.1, 0.1};
  EXPECT_EQ(classify_trend(x, std::vector<double>{1, 2, 3, 4}, err), Trend::increasing);
  // Given out of order: taken in increasing x.
  EXPECT_EQ(classify_trend(std::vector<double>{0.9, 0.5, 0.8, 0.6}, std::vector<double>{1, 4, 2, 3}, err),
            Trend::decreasing);
  EXPECT_EQ(classify_trend(x, std::vector<double>{1, 3, 3, 1}, err), Trend::non_monotonic);
  EXPECT_EQ(classify_trend(x, std::vector<double>{1.0, 1.1, 0.95, 1.05}, err), Trend::flat);
  EXPECT_EQ(classify_trend(std::vector<double>{1}, std::vector<double>{1}, std::vector<double>{0.1}),
            Trend::undetermined);
}

TEST(Trend, GentleTrendShowsInTheFitBeforeAnyStep) {
  std::vector<double> x, y, err;
  for (int i = 0; i < 8; ++i) {
    x.push_back(i);
    y.push_back(1.0 + 0.01 * i);  // steps of 0.7 combined error bars; the fit's slope is 6.5 of its errors
    err.push_back(0.01);
  }
  EXPECT_EQ(classify_trend(x, y, err), Trend::increasing);
}

TEST(Share, PropagatedErrorMatchesMonteCarlo) {
  const ValueError part{3.0, 0.15}, rest{1.0, 0.1};
  const ValueError share = component_share(part, rest);
  EXPECT_DOUBLE_EQ(share.value, 0.75);
  std::mt19937_64 engine(3);
  std::normal_distribution<double> a(part.value, part.err), b(rest.value, rest.err);
  std::vector<double> draws;
  for (int i = 0; i < 100000; ++i) {
    const double p = a(engine), r = b(engine);
    draws.push_back(p / (p + r));
  }
  EXPECT_NEAR(share.err / stddev_of(draws), 1.0, 0.03);
}

TEST(Balance, ClosedWithinThreeErrorBars) {
  EXPECT_TRUE(check_balance(0.010, 0.004).closed);
  EXPECT_TRUE(check_balance(-0.012, 0.004).closed);
  EXPECT_FALSE(check_balance(0.013, 0.004).closed);
  EXPECT_DOUBLE_EQ(check_balance(0.013, 0.004).z, 3.25);
  EXPECT_FALSE(check_balance(0.0, kAnalysisNaN).closed);
}

// ---------------------------------------------------------------------------------------------------------
// A synthetic study in a real database.
//
// Grid C x K* at the reference e and mu, plus scans of mu and e at the reference C and K*. The quantities are
// functions with known answers:
//   sigma_xy = 0.1 K*^s(C) (0.5 + mu) (1.7 - e), s = 0, 0, 0.5, 0.5, 1, 1 at C = 0.40, ..., 0.65
//   P = K*^(C - 0.58) (0.5 + mu) (1.7 - e): ln P is linear in C, so every pair of K* curves crosses at exactly
//   C = 0.58 under the logarithmic interpolation
//   Gamma = W = sigma_xy, Gamma_f / Gamma = mu / (mu + 0.2), P_s / P = mu / (1 + mu), T_r / T and the contact
//   share of sigma_yy constant. Every error is 1% of its value.

const std::vector<double> kStudyC = {0.40, 0.50, 0.55, 0.60, 0.62, 0.65};
const std::vector<double> kStudyExponent = {0.0, 0.0, 0.5, 0.5, 1.0, 1.0};
const std::vector<double> kStudyK = {1e2, 1e3, 1e4, 1e5};

std::array<double, kQuantityCount> synthetic_quantities(const RunSpec& spec) {
  const double C = spec.scene.volume_fraction, K = spec.scene.kstar, e = spec.scene.restitution,
               mu = spec.scene.friction;
  double s = 0.0;
  for (std::size_t i = 0; i < kStudyC.size(); ++i)
    if (std::abs(kStudyC[i] - C) < 1e-12) s = kStudyExponent[i];
  const double factor = (0.5 + mu) * (1.7 - e);
  std::array<double, kQuantityCount> v{};
  auto set = [&](Quantity q, double x) { v[static_cast<std::size_t>(q)] = x; };
  const double sxy = 0.1 * std::pow(K, s) * factor;
  const double P = std::pow(K, C - 0.58) * factor;
  set(Quantity::sigma_xy, sxy);
  set(Quantity::sigma_yx, sxy);
  set(Quantity::sigma_yy, 2.0 * sxy);
  set(Quantity::sigma_xx, 2.0 * sxy);
  set(Quantity::sigma_zz, 2.0 * sxy);
  set(Quantity::sigma_yy_contact, 1.8 * sxy);
  set(Quantity::sigma_yy_kinetic, 0.2 * sxy);
  set(Quantity::P, P);
  set(Quantity::P_s, P * mu / (1.0 + mu));
  set(Quantity::P_n, P / (1.0 + mu));
  set(Quantity::T_t, 1.0);
  set(Quantity::T_r, 0.1);
  set(Quantity::T, 1.1);
  set(Quantity::E, 1.1 + P);
  set(Quantity::W, sxy);
  set(Quantity::Gamma, sxy);
  set(Quantity::Gamma_f, sxy * mu / (mu + 0.2));
  set(Quantity::Gamma_c, sxy * 0.2 / (mu + 0.2));
  set(Quantity::coordination, 2.0 + 4.0 * C);
  set(Quantity::sliding_fraction, 0.1);
  set(Quantity::mu_eff, 0.5);
  return v;
}

class AnalysisDatabase : public ::testing::Test {
 protected:
  std::string db_path() const { return (dir_ / "results.sqlite").string(); }

  // Writes the synthetic study.
  void build() {
    ResultsStore store(db_path());

    RunSpec base;
    json base_json = run_spec_to_json(base);
    base_json.erase("replica");
    const auto study = store.register_study("synthetic", R"({"name": "synthetic"})", base_json.dump());

    std::vector<RunSpec> runs;
    for (double C : kStudyC)
      for (double K : kStudyK) {
        RunSpec r = base;
        r.scene.volume_fraction = C;
        r.scene.kstar = K;
        runs.push_back(r);
      }
    for (double mu : {0.1, 0.25, 1.0}) {
      RunSpec r = base;
      r.scene.friction = mu;
      runs.push_back(r);
    }
    for (double e : {0.5, 0.9}) {
      RunSpec r = base;
      r.scene.restitution = e;
      runs.push_back(r);
    }
    RunSpec second = runs.back();  // a second replica of e = 0.9
    second.replica = 1;
    second.scene.seed = base.scene.seed + 1;
    runs.push_back(second);
    RunSpec failed = base;  // never finishes
    failed.scene.friction = 2.0;
    runs.push_back(failed);

    std::vector<std::string> jsons;
    std::vector<RunSpec> columns;
    for (const RunSpec& r : runs) {
      jsons.push_back(run_spec_to_json(r).dump());
      columns.push_back(r);
    }
    const auto rows = store.sync_runs(study, jsons, columns);
    for (std::size_t i = 0; i + 1 < runs.size(); ++i) {
      FinishedRun f;
      f.run_id = rows[i].id;
      const auto v = synthetic_quantities(runs[i]);
      for (std::size_t q = 0; q < kQuantityCount; ++q) f.quantities[q] = {v[q], 0.01 * std::abs(v[q]), 50.0, 1.0};
      if (runs[i].replica == 1) {  // replicas 0 and 1 of e = 0.9 measure Gamma 3% apart
        const auto gamma = static_cast<std::size_t>(Quantity::Gamma);
        f.quantities[gamma].mean *= 1.03;
        f.quantities[gamma].standard_error *= 1.03;
        replica_gamma_ = {v[gamma], f.quantities[gamma].mean};
      }
      f.energy_balance = 1e-4;
      f.energy_balance_err = 2e-4;
      if (runs[i].scene.volume_fraction == 0.65 && runs[i].scene.kstar == 1e5) {
        f.energy_balance = 0.01;
        f.energy_balance_err = 1e-3;
        flagged_run_ = rows[i].id;
      }
      if (runs[i].scene.volume_fraction == 0.6 && runs[i].scene.kstar == 1e4 && runs[i].scene.friction == 0.5 &&
          runs[i].scene.restitution == 0.7 && runs[i].replica == 0) {
        reference_run_ = rows[i].id;
        for (int k = 0; k < 200; ++k) {
          Sample s;
          s.strain = 0.05 * k;
          for (std::size_t q = 0; q < kQuantityCount; ++q)
            s.values[q] = v[q] * (1.0 + 0.05 * std::sin(0.3 * k + static_cast<double>(q)));
          f.samples.push_back(s);
        }
        f.steady_state_start_strain = 2.0;
      }
      testing_support::complete_finished_run(f, runs[i]);
      store.store_finished_run(f);
    }
    store.store_failed_run(rows.back().id, "synthetic failure", 10, 0.1);
  }

  AnalyzeOptions options(std::optional<std::string> study = std::nullopt, std::string quantity = "P",
                         bool json = false) const {
    AnalyzeOptions o;
    o.db_path = db_path();
    o.study = std::move(study);
    o.quantity = std::move(quantity);
    o.json = json;
    return o;
  }

  // Runs a command with --json and parses what it prints.
  json run_json(int (*command)(const AnalyzeOptions&, std::ostream&, std::ostream&),
                std::optional<std::string> study = std::nullopt, std::string quantity = "P") {
    const AnalyzeOptions o = options(std::move(study), std::move(quantity), true);
    std::ostringstream out, err;
    EXPECT_EQ(command(o, out, err), 0) << err.str();
    return json::parse(out.str());
  }

  std::int64_t count(const std::string& sql) { return testing_support::count(db_path(), sql); }

  testing_support::TemporaryDirectory directory_{"analysis"};
  fs::path dir_ = directory_.path();
  std::int64_t flagged_run_ = 0;
  std::int64_t reference_run_ = 0;
  std::pair<double, double> replica_gamma_;
};

TEST_F(AnalysisDatabase, GridPointsCombineReplicasWithTheLargerOfBetweenAndWithinErrors) {
  build();
  ResultsStore store(db_path());
  const auto points = grid_points(store.finished_runs(std::string("synthetic")));
  EXPECT_EQ(points.size(), kStudyC.size() * kStudyK.size() + 5);  // the failed run is not a point
  const GridPoint* e09 = nullptr;
  for (const GridPoint& p : points)
    if (p.params.scene.restitution == 0.9) e09 = &p;
  ASSERT_NE(e09, nullptr);
  EXPECT_EQ(e09->replicas, 2);
  const auto [g0, g1] = replica_gamma_;
  EXPECT_NEAR(e09->value(Quantity::Gamma).value, (g0 + g1) / 2.0, 1e-12);
  // Between replicas: s / sqrt(2) = |g1 - g0| / 2; within: sqrt(se0^2 + se1^2) / 2 with se = 1% of each.
  const double between = std::abs(g1 - g0) / 2.0;
  const double within = std::hypot(0.01 * g0, 0.01 * g1) / 2.0;
  ASSERT_GT(between, within);
  EXPECT_NEAR(e09->value(Quantity::Gamma).err, between, 1e-12);
  // W agrees between the replicas, so the within-run error stands.
  const double w = e09->value(Quantity::W).value;
  EXPECT_NEAR(e09->value(Quantity::W).err, std::hypot(0.01 * w, 0.01 * w) / 2.0, 1e-12);
}

TEST_F(AnalysisDatabase, TransitionFindsTheKnownCrossingAndRegimes) {
  build();
  const json j = run_json(analyze_transition_command, "synthetic");
  ASSERT_EQ(j["studies"].size(), 1u);
  const json& family = j["studies"][0]["families"][0];
  EXPECT_EQ(family["points"], kStudyC.size() * kStudyK.size());
  EXPECT_EQ(family["fixed"]["restitution"], 0.7);
  EXPECT_EQ(family["crossings"].size(), 6u);  // four K* curves, six pairs, one crossing each
  for (const json& c : family["crossings"]) EXPECT_NEAR(c["C"].get<double>(), 0.58, 1e-12);
  EXPECT_NEAR(family["C_t"]["value"].get<double>(), 0.58, 1e-12);
  const double err = family["C_t"]["err"].get<double>();
  EXPECT_GT(err, 0.0);
  EXPECT_LT(err, 0.01);

  std::map<double, std::string> regime;
  for (const json& r : family["slopes"]["sigma_xy"]) {
    regime[r["C"].get<double>()] = r["regime"].get<std::string>();
    const double expected = kStudyExponent[static_cast<std::size_t>(
        std::find(kStudyC.begin(), kStudyC.end(), r["C"].get<double>()) - kStudyC.begin())];
    EXPECT_NEAR(r["exponent"].get<double>(), expected, 1e-10);
  }
  EXPECT_EQ(regime[0.40], "inertial");
  EXPECT_EQ(regime[0.55], "intermediate");
  EXPECT_EQ(regime[0.65], "quasi-static");
  EXPECT_TRUE(family["slopes"]["mu_eff"][0]["regime"].is_null());
  EXPECT_NEAR(family["slopes"]["mu_eff"][0]["exponent"].get<double>(), 0.0, 1e-10);

  // The scans at the reference form one-K* families: nothing to cross, so not reported.
  EXPECT_EQ(j["studies"][0]["families"].size(), 1u);
  EXPECT_EQ(count("select count(*) from analyses where kind = 'transition' and quantity = 'P'"), 1);
  EXPECT_EQ(count("select count(*) from analyses where abs(C_t - 0.58) < 1e-9 and C_t_err > 0"), 1);
}

TEST_F(AnalysisDatabase, TransitionOfAnotherQuantityIsAnalysedAndRecorded) {
  build();
  const json j = run_json(analyze_transition_command, std::nullopt, "coordination");
  const json& family = j["studies"][0]["families"][0];
  // Z = 2 + 4 C for every K*: the curves coincide and never change sign against each other.
  EXPECT_TRUE(family["crossings"].empty());
  EXPECT_TRUE(family["C_t"]["value"].is_null());
  EXPECT_TRUE(family["slopes"].contains("coordination"));
  EXPECT_EQ(count("select count(*) from analyses where quantity = 'coordination' and C_t is null"), 1);
}

TEST_F(AnalysisDatabase, SensitivityGivesTheSignOfEachTrend) {
  build();
  const json j = run_json(analyze_sensitivity_command);
  const json& study = j["studies"][0];
  EXPECT_TRUE(study["reference_found"].get<bool>());
  std::map<std::string, json> by_parameter;
  for (const json& p : study["parameters"]) by_parameter[p["parameter"].get<std::string>()] = p;
  ASSERT_TRUE(by_parameter.contains("mu"));
  ASSERT_TRUE(by_parameter.contains("restitution"));
  ASSERT_TRUE(by_parameter.contains("C"));
  ASSERT_TRUE(by_parameter.contains("kstar"));
  EXPECT_FALSE(by_parameter.contains("box"));  // never varied

  const json& mu = by_parameter["mu"];
  EXPECT_EQ(mu["values"], json({0.1, 0.25, 0.5, 1.0}));  // the failed mu = 2 run has no results
  auto trend = [&](const std::string& parameter, const std::string& indicator) {
    return by_parameter[parameter]["indicators"][indicator]["trend"].get<std::string>();
  };
  EXPECT_EQ(trend("mu", "Gamma"), "increasing");
  EXPECT_EQ(trend("mu", "W"), "increasing");
  EXPECT_EQ(trend("mu", "E"), "increasing");
  EXPECT_EQ(trend("mu", "sigma_yy"), "increasing");
  EXPECT_EQ(trend("mu", "Gamma_f/Gamma"), "increasing");
  EXPECT_EQ(trend("mu", "P_s/P"), "increasing");
  EXPECT_EQ(trend("mu", "T_r/T"), "flat");
  EXPECT_EQ(trend("mu", "sigma_yy_contact/sigma_yy"), "flat");
  EXPECT_EQ(trend("restitution", "Gamma"), "decreasing");
  EXPECT_EQ(trend("restitution", "Gamma_f/Gamma"), "flat");
  EXPECT_EQ(trend("C", "sigma_yy"), "increasing");
  EXPECT_EQ(trend("kstar", "sigma_yy"), "increasing");  // s(0.6) = 0.5

  const json& share = mu["indicators"]["Gamma_f/Gamma"];
  EXPECT_NEAR(share["mean"][2].get<double>(), 0.5 / 0.7, 1e-12);
  EXPECT_GT(share["err"][2].get<double>(), 0.0);
  EXPECT_NEAR(mu["indicators"]["sigma_yy_contact/sigma_yy"]["mean"][0].get<double>(), 0.9, 1e-12);
  EXPECT_EQ(count("select count(*) from analyses where kind = 'sensitivity'"), 1);
}

TEST_F(AnalysisDatabase, BalanceFlagsTheRunNotClosedWithinThreeErrorBars) {
  build();
  const json j = run_json(analyze_balance_command);
  const json& study = j["studies"][0];
  EXPECT_EQ(study["runs_checked"], kStudyC.size() * kStudyK.size() + 6);  // finished runs, replicas included
  EXPECT_EQ(study["not_closed"], 1);
  for (const json& r : study["runs"]) EXPECT_EQ(r["closed"].get<bool>(), r["run_id"] != flagged_run_);
  EXPECT_EQ(count("select count(*) from analyses where kind = 'balance'"), 1);
}

TEST_F(AnalysisDatabase, TablesNameTheResults) {
  build();
  std::ostringstream out, err;
  ASSERT_EQ(analyze_balance_command(options(), out, err), 0);
  EXPECT_NE(out.str().find("1 not closed within 3 error bars"), std::string::npos) << out.str();
  EXPECT_NE(out.str().find("NOT CLOSED"), std::string::npos);
  out.str("");
  ASSERT_EQ(analyze_transition_command(options(), out, err), 0);
  EXPECT_NE(out.str().find("C_t = 0.5800"), std::string::npos) << out.str();
  EXPECT_NE(out.str().find("quasi-static"), std::string::npos);
}

TEST_F(AnalysisDatabase, RefusesMissingDatabaseStudyAndQuantity) {
  std::ostringstream out, err;
  EXPECT_EQ(analyze_sensitivity_command(options(), out, err), 2);
  EXPECT_FALSE(fs::exists(db_path()));  // never created by an analysis
  build();
  EXPECT_EQ(analyze_transition_command(options("nonesuch"), out, err), 2);
  EXPECT_NE(err.str().find("synthetic"), std::string::npos);  // names the studies there are
  EXPECT_EQ(analyze_transition_command(options(std::nullopt, "pressure"), out, err), 2);
}

// ---------------------------------------------------------------------------------------------------------
// tools/figures.py

// Whether the python3 the tools start (their first line; SHEARSTUDY_PYTHON, pinned by CMake) has matplotlib.
// The test then starts the tool as the README does, whatever python3 comes first on PATH.
bool tools_python_has_matplotlib() {
  return std::system(SHEARSTUDY_PYTHON " -c 'import matplotlib' >/dev/null 2>&1") == 0;
}

TEST_F(AnalysisDatabase, FigureCommandWritesNonEmptyPngsAndMarksTheAnalysisCrossings) {
  if (!tools_python_has_matplotlib())
    GTEST_SKIP() << SHEARSTUDY_PYTHON " has no matplotlib (Debian: python3-matplotlib)";
  build();
  const fs::path out = dir_ / "figures", marks = dir_ / "marks.json";
  const std::string command = SHEARSTUDY_SOURCE_DIR "/tools/figures.py --db " + db_path() + " --out " +
                              out.string() + " --shearstudy " SHEARSTUDY_BINARY " --marks " + marks.string() +
                              " > " + (dir_ / "log").string() + " 2>&1";
  const int status = std::system(command.c_str());
  std::ifstream log(dir_ / "log");
  const std::string text{std::istreambuf_iterator<char>(log), std::istreambuf_iterator<char>()};
  ASSERT_EQ(status, 0) << text;
  for (const char* name : {"synthetic_fig1_time_series.png", "synthetic_fig3_sensitivity.png",
                           "synthetic_fig4_stress_vs_kstar.png", "synthetic_fig5_elastic_energy.png"}) {
    const fs::path png = out / name;
    ASSERT_TRUE(fs::exists(png)) << name << "\n" << text;
    EXPECT_GT(fs::file_size(png), 10000u) << name;
    std::ifstream file(png, std::ios::binary);
    char magic[8] = {};
    file.read(magic, 8);
    EXPECT_EQ(std::string(magic + 1, 3), "PNG") << name;
  }
  // Fig. 5 marks exactly the crossings the transition analysis finds in the family it draws, no others.
  std::ifstream marks_file(marks);
  const json drawn = json::parse(marks_file);
  ASSERT_EQ(drawn["fig5_crossings"].size(), 1u) << drawn.dump();
  const json& mark = drawn["fig5_crossings"][0];
  const json analysis = run_json(analyze_transition_command, "synthetic");
  const json* family = nullptr;
  for (const json& f : analysis["studies"][0]["families"])
    if (f["fixed"] == mark["fixed"]) family = &f;
  ASSERT_NE(family, nullptr) << mark.dump();
  std::vector<double> expected;
  for (const json& c : (*family)["crossings"]) expected.push_back(c["C"].get<double>());
  ASSERT_FALSE(expected.empty());
  EXPECT_EQ(mark["crossings"].get<std::vector<double>>(), expected);
}

}  // namespace
}  // namespace shearstudy
