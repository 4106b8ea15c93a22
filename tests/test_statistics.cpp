// Tests of the steady-state statistics (engine/run/statistics.h) against series whose answers are known from theory:
// AR(1) processes (g = (1 + phi) / (1 - phi)), transients of known shape, closed forms of the incomplete beta
// function and published Student-t table values. All series are seeded, so every test is deterministic.
#include "engine/run/statistics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <numbers>
#include <random>
#include <vector>

namespace shearstudy {
namespace {

// x_t = phi x_{t-1} + sigma_innovation * eta_t, started from the stationary distribution so that there is no
// transient. Stationary variance: sigma_innovation^2 / (1 - phi^2).
std::vector<double> ar1_series(double phi, std::size_t n, std::uint64_t seed, double sigma_innovation = 1.0) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> eta(0.0, 1.0);
  std::vector<double> x(n);
  x[0] = eta(rng) * sigma_innovation / std::sqrt(1.0 - phi * phi);
  for (std::size_t i = 1; i < n; ++i) x[i] = phi * x[i - 1] + sigma_innovation * eta(rng);
  return x;
}

double ar1_stddev(double phi) { return 1.0 / std::sqrt(1.0 - phi * phi); }
double ar1_inefficiency(double phi) { return (1.0 + phi) / (1.0 - phi); }

// A run's samples at strain (i + 1) * interval: every key quantity follows base_q * (shape(strain) + noise x_t),
// with x an AR(1) series of unit stationary variance of its own seed; the other quantities stay zero.
std::vector<Sample> key_samples(std::size_t n, double phi, double noise, std::uint64_t seed,
                                const std::function<double(double)>& shape, double interval = 0.02) {
  std::vector<Sample> samples(n);
  for (std::size_t i = 0; i < n; ++i) samples[i].strain = interval * static_cast<double>(i + 1);
  for (std::size_t k = 0; k < kKeyQuantities.size(); ++k) {
    const std::vector<double> x = ar1_series(phi, n, seed * 1000 + k);
    const double base = 2.0 + static_cast<double>(k);
    for (std::size_t i = 0; i < n; ++i)
      samples[i][kKeyQuantities[k]] = base * (shape(samples[i].strain) + noise * x[i] / ar1_stddev(phi));
  }
  return samples;
}

const Estimate& key_estimate(const SteadyStateAssessment& a, Quantity q) {
  return a.estimates[static_cast<std::size_t>(q)];
}

// ----------------------------------------------------------------------------------------------------------
// Statistical inefficiency

void expect_ar1_inefficiency(double phi, const InefficiencyOptions& options) {
  const double exact = ar1_inefficiency(phi);
  const std::vector<double> x = ar1_series(phi, 200000, 42);
  // 15%: the estimator's own scatter at this length is about 4% for phi = 0.9 (less for smaller phi).
  EXPECT_NEAR(statistical_inefficiency(x, options), exact, 0.15 * exact) << "phi = " << phi;
}

TEST(StatisticalInefficiency, MatchesExactValueOfAr1) {
  for (double phi : {0.0, 0.5, 0.9}) expect_ar1_inefficiency(phi, {});
}

TEST(StatisticalInefficiency, LagByLagSumMatchesExactValueOfAr1) {
  for (double phi : {0.0, 0.5, 0.9}) expect_ar1_inefficiency(phi, {.growing_lag_increment = false});
}

TEST(StatisticalInefficiency, StronglyCorrelatedSeriesIsResolved) {
  const std::vector<double> x = ar1_series(0.99, 200000, 7);
  // At phi = 0.99 the series holds about 1000 independent samples, so g itself is only known to ~15%.
  EXPECT_NEAR(statistical_inefficiency(x), ar1_inefficiency(0.99), 0.3 * ar1_inefficiency(0.99));
}

TEST(StatisticalInefficiency, ConstantSeriesHasNoCorrelation) {
  EXPECT_EQ(statistical_inefficiency(std::vector<double>(1000, 0.0)), 1.0);
  // 0.1 has no exact binary mean, so a careless residual x - mean would be a constant ulp: C(t) = 1 everywhere.
  EXPECT_EQ(statistical_inefficiency(std::vector<double>(1000, 0.1)), 1.0);
  EXPECT_EQ(statistical_inefficiency(std::vector<double>(1000, -3.7e5)), 1.0);
}

TEST(StatisticalInefficiency, IsNeverBelowOne) {
  // An alternating series is anti-correlated: its truncated sum is negative, and g is clamped at 1.
  std::vector<double> x(1000);
  for (std::size_t i = 0; i < x.size(); ++i) x[i] = (i % 2 == 0) ? 1.0 : -1.0;
  EXPECT_EQ(statistical_inefficiency(x), 1.0);
  EXPECT_EQ(statistical_inefficiency(x, {.mintime = 0}), 1.0);
}

TEST(StatisticalInefficiency, NonFiniteValueGivesNaN) {
  std::vector<double> x = ar1_series(0.5, 1000, 3);
  x[500] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(std::isnan(statistical_inefficiency(x)));
}

// ----------------------------------------------------------------------------------------------------------
// Estimates and error bars

TEST(Estimate, ErrorBarCoversTrueMeanOfAr1) {
  // 200 seeded AR(1) series (phi = 0.9, g = 19, about 105 independent samples each) of true mean 0. The
  // interval mean +- 1.96 standard_error is a nominal 95% interval; at least 90% must cover 0.
  constexpr int trials = 200;
  int covered = 0;
  int covered_ignoring_correlation = 0;
  for (int trial = 0; trial < trials; ++trial) {
    const std::vector<double> x = ar1_series(0.9, 2000, 1000 + static_cast<std::uint64_t>(trial));
    const Estimate e = estimate(x);
    if (std::abs(e.mean) <= 1.96 * e.standard_error) ++covered;
    if (std::abs(e.mean) <= 1.96 * e.stddev / std::sqrt(static_cast<double>(e.n))) ++covered_ignoring_correlation;
  }
  EXPECT_GE(covered, 180);
  // Not inflated beyond use either: a nominal 95% interval should miss now and then.
  EXPECT_LE(covered, 199);
  // The test has teeth: the naive error bar (g = 1) is sqrt(19) times too small and covers about 35%.
  EXPECT_LT(covered_ignoring_correlation, 120);
}

TEST(Estimate, StandardErrorMatchesTheoryForAr1) {
  const double phi = 0.9;
  const std::vector<double> x = ar1_series(phi, 100000, 11);
  const Estimate e = estimate(x);
  const double exact_se = ar1_stddev(phi) * std::sqrt(ar1_inefficiency(phi) / 1e5);
  EXPECT_EQ(e.n, 100000u);
  EXPECT_NEAR(e.stddev, ar1_stddev(phi), 0.03 * ar1_stddev(phi));
  EXPECT_NEAR(e.standard_error, exact_se, 0.1 * exact_se);
  EXPECT_NEAR(e.n_eff, 1e5 / ar1_inefficiency(phi), 0.15 * 1e5 / ar1_inefficiency(phi));
  EXPECT_DOUBLE_EQ(e.n_eff, 1e5 / e.g);
  EXPECT_DOUBLE_EQ(e.standard_error, e.stddev / std::sqrt(e.n_eff));
}

TEST(Estimate, BlockAveragingAgreesWithInefficiency) {
  const double phi = 0.9;
  const std::vector<double> x = ar1_series(phi, 100000, 12);
  const double exact_se = ar1_stddev(phi) * std::sqrt(ar1_inefficiency(phi) / 1e5);
  // 50 blocks of 2000 samples, 200 correlation times each: the block error is itself known to ~10%.
  const double block_se = block_standard_error(x, 50);
  EXPECT_NEAR(block_se, exact_se, 0.3 * exact_se);
  EXPECT_NEAR(block_se, estimate(x).standard_error, 0.3 * exact_se);
  EXPECT_TRUE(std::isnan(block_standard_error(x, 1)));
}

TEST(Estimate, DegenerateSeriesHaveDefinedErrors) {
  const Estimate empty = estimate({});
  EXPECT_EQ(empty.n, 0u);
  EXPECT_TRUE(std::isnan(empty.mean));
  const std::vector<double> one{4.0};
  const Estimate single = estimate(one);
  EXPECT_EQ(single.mean, 4.0);
  EXPECT_TRUE(std::isinf(single.standard_error));
  const Estimate constant = estimate(std::vector<double>(50, 2.5));
  EXPECT_DOUBLE_EQ(constant.mean, 2.5);
  EXPECT_EQ(constant.standard_error, 0.0);
  EXPECT_EQ(constant.n_eff, 50.0);
}

TEST(StatisticalInefficiency, ShortSeriesVarianceOfMeanIsNotUnderestimated) {
  // 400 AR(1) series of 750 samples with g = 50: 15 independent samples each. The autocovariances about the
  // sample mean are low by the variance of that mean, so the uncorrected sum gives an error bar whose square
  // averages 0.89 of the true variance of the mean; corrected for its window it averages about 1.15.
  const double phi = std::exp(-1.0 / 25.0);
  constexpr std::size_t n = 750;
  const double exact_variance_of_mean = ar1_stddev(phi) * ar1_stddev(phi) * ar1_inefficiency(phi) / n;
  double ratio_sum = 0.0;
  for (std::uint64_t seed = 0; seed < 400; ++seed) {
    const Estimate e = estimate(ar1_series(phi, n, 4000 + seed));
    ratio_sum += e.standard_error * e.standard_error / exact_variance_of_mean;
  }
  const double mean_ratio = ratio_sum / 400.0;
  EXPECT_GE(mean_ratio, 0.95);
  EXPECT_LE(mean_ratio, 1.4);
}

// ----------------------------------------------------------------------------------------------------------
// Transient detection

TEST(DetectTransient, StepTransientIsCutAtItsEnd) {
  // Offset of 3 stationary standard deviations for the first 1000 of 4000 AR(1) samples (phi = 0.9).
  // Tolerance: no more than two grid steps (~60 samples) early, where the offset left in biases the mean by
  // less than 0.8 of its standard error, and no more than 10% of the series late. 18 of 20 seeds must land
  // inside it, and none may cut more than half the series.
  const double phi = 0.9;
  constexpr std::size_t n = 4000, transient_end = 1000;
  int inside = 0;
  for (std::uint64_t seed = 0; seed < 20; ++seed) {
    std::vector<double> x = ar1_series(phi, n, 500 + seed);
    for (std::size_t i = 0; i < transient_end; ++i) x[i] += 3.0 * ar1_stddev(phi);
    const TransientCut cut = detect_transient(x);
    if (cut.cut + 61 >= transient_end && cut.cut <= transient_end + n / 10) ++inside;
    EXPECT_LE(cut.cut, n / 2) << "seed " << seed;
    EXPECT_DOUBLE_EQ(cut.n_eff, static_cast<double>(n - cut.cut) / cut.g);
  }
  EXPECT_GE(inside, 18);
}

TEST(DetectTransient, ExponentialTransientIsCutWhereItsBiasDropsBelowTheError) {
  // x_t = A exp(-t/tau) + AR(1), A = 10 stationary standard deviations, tau = 200 samples, 4000 samples.
  // Maximising n_eff trades bias for samples, so it leaves a bias of the order of the error bar. Not too early:
  // the transient left after the cut biases the post-cut mean by at most 1.5 exact standard errors of that mean.
  // Not too late: at the cut the transient is still at least 2% of a standard deviation (t <= tau ln(A / 0.02)
  // = 1243 samples). 18 of 20 seeds must satisfy both.
  const double phi = 0.9, sd = ar1_stddev(phi), amplitude = 10.0 * sd, tau = 200.0;
  constexpr std::size_t n = 4000;
  int inside = 0;
  for (std::uint64_t seed = 0; seed < 20; ++seed) {
    std::vector<double> x = ar1_series(phi, n, 900 + seed);
    for (std::size_t i = 0; i < n; ++i) x[i] += amplitude * std::exp(-static_cast<double>(i) / tau);
    const double t0 = static_cast<double>(detect_transient(x).cut);
    const double remaining = static_cast<double>(n) - t0;
    const double bias_of_mean = amplitude * tau * std::exp(-t0 / tau) / remaining;
    const double exact_se = sd * std::sqrt(ar1_inefficiency(phi) / remaining);
    if (bias_of_mean <= 1.5 * exact_se && amplitude * std::exp(-t0 / tau) >= 0.02 * sd) ++inside;
  }
  EXPECT_GE(inside, 18);
}

TEST(DetectTransient, StationarySeriesKeepsItsEarlySamples) {
  int early = 0;
  for (std::uint64_t seed = 0; seed < 20; ++seed)
    if (detect_transient(ar1_series(0.9, 4000, 1300 + seed)).cut < 400) ++early;
  EXPECT_GE(early, 16);
}

TEST(DetectTransient, StationarySeriesErrorBarIsNotOptimistic) {
  // 400 stationary AR(1) series of 1500 samples with g = 50 (30 independent samples, where the stopping rule
  // usually ends a run), each cut by detect_transient and averaged after the cut; the true mean is 0. A cut
  // chosen where n_eff(t0) = (N - t0) / g(x[t0:]) is largest (Chodera's rule) picks the window whose g
  // fluctuated low: its error bars cover 0 in 56% of these series and the errors scatter 1.42 times the bars.
  // Honest bars cover about 68% with a scatter near 1 (a little above: the bars are themselves estimates); the
  // gated cut gives about 68% and 1.04.
  const double phi = std::exp(-1.0 / 25.0);
  constexpr int trials = 400;
  int covered = 0;
  double sum_z2 = 0.0;
  for (int trial = 0; trial < trials; ++trial) {
    const std::vector<double> x = ar1_series(phi, 1500, 7000 + static_cast<std::uint64_t>(trial));
    const TransientCut cut = detect_transient(x);
    const Estimate e = estimate(std::span<const double>(x).subspan(cut.cut));
    const double z = e.mean / e.standard_error;
    sum_z2 += z * z;
    if (std::abs(z) <= 1.0) ++covered;
  }
  EXPECT_GE(covered, static_cast<int>(0.62 * trials));
  EXPECT_LE(covered, static_cast<int>(0.76 * trials));
  EXPECT_LE(std::sqrt(sum_z2 / trials), 1.2);
}

TEST(DetectTransient, NeverCutsMoreThanTheCap) {
  // A steady ramp: every later cut looks better, so the cut runs into the cap of 75%.
  std::vector<double> x(1000);
  for (std::size_t i = 0; i < x.size(); ++i) x[i] = static_cast<double>(i);
  EXPECT_EQ(detect_transient(x).cut, 750u);
  // With half the ramp kept, its own g (the trend correlates every lag) is so large that the dropped half is no
  // longer significant against it, and the gate keeps everything; either way the cut stays within the cap.
  EXPECT_LE(detect_transient(x, {.candidates = 11, .max_cut_fraction = 0.5}).cut, 500u);
}

// ----------------------------------------------------------------------------------------------------------
// The stopping rule

TEST(SteadyState, StationarySeriesOfManySamplesConverges) {
  // 40 strain units, 1% noise, phi = 0.5.
  const auto samples = key_samples(2000, 0.5, 0.01, 1, [](double) { return 1.0; });
  const SteadyStateAssessment a = assess_steady_state(samples, SteadyStateSettings{});
  EXPECT_TRUE(a.converged) << a.reason;
  EXPECT_TRUE(a.reason.empty());
  EXPECT_TRUE(a.halves_agree);
  EXPECT_LT(a.cut_strain, 20.0);
  ASSERT_EQ(a.estimates.size(), kQuantityCount);
  for (std::size_t k = 0; k < kKeyQuantities.size(); ++k) {
    const Estimate& e = key_estimate(a, kKeyQuantities[k]);
    EXPECT_NEAR(e.mean, 2.0 + static_cast<double>(k), 4.0 * e.standard_error);
    EXPECT_EQ(e.n, samples.size() - a.cut);
  }
}

TEST(SteadyState, ShortRunIsNotConverged) {
  // The same quiet series, but only 8 strain units of it: below min_strain = 10.
  const auto samples = key_samples(400, 0.5, 0.01, 2, [](double) { return 1.0; });
  const SteadyStateAssessment a = assess_steady_state(samples, SteadyStateSettings{});
  EXPECT_FALSE(a.converged);
  EXPECT_NE(a.reason.find("min_strain"), std::string::npos) << a.reason;
}

TEST(SteadyState, ShortQuietWindowAfterLongTransientIsNotAccepted) {
  // A slow wandering over strain 0..28, then 12 strain units of quiet. The quiet window alone has hundreds of
  // independent samples and tiny errors, so only the window-length rule stands between it and convergence.
  const auto samples = key_samples(2000, 0.5, 0.01, 3, [](double strain) {
    return strain < 28.0 ? 1.0 + 0.2 * std::sin(strain) : 1.0;
  });
  const SteadyStateAssessment a = assess_steady_state(samples, SteadyStateSettings{});
  EXPECT_FALSE(a.converged);
  EXPECT_GE(a.cut_strain, 26.0);
  EXPECT_NE(a.reason.find("post-cut window"), std::string::npos) << a.reason;
  for (Quantity q : kKeyQuantities) {
    EXPECT_GE(key_estimate(a, q).n_eff, 30.0);
    EXPECT_LE(key_estimate(a, q).standard_error, 0.02 * key_estimate(a, q).mean);
  }
}

TEST(SteadyState, QuietStartFollowedByJumpIsNotConverged) {
  // Quiet at one level for strain 0..9, then 10% higher until strain 12. Assessed just after the jump, the quiet
  // start must not pass for a steady state, and neither may the three units after the jump.
  const auto samples = key_samples(600, 0.5, 0.01, 4, [](double strain) { return strain < 9.0 ? 1.0 : 1.1; });
  const SteadyStateAssessment a = assess_steady_state(samples, SteadyStateSettings{});
  EXPECT_FALSE(a.converged);
  EXPECT_GE(a.cut_strain, 8.5) << a.reason;
}

TEST(SteadyState, HalvesCheckCatchesSlowDrift) {
  // White noise of 1% with a drift of 0.3% over 80 strain units: too slow to lift the autocorrelation above
  // its noise, so neither the transient cut nor n_eff notices it, but the halves differ by ~4.7 errors.
  const auto samples = key_samples(4000, 0.0, 0.01, 5, [](double strain) { return 1.0 + 0.003 * strain / 80.0; });
  const SteadyStateAssessment a = assess_steady_state(samples, SteadyStateSettings{});
  EXPECT_FALSE(a.converged);
  EXPECT_FALSE(a.halves_agree);
  EXPECT_NE(a.reason.find("halves"), std::string::npos) << a.reason;
  EXPECT_EQ(a.reason.find("post-cut window"), std::string::npos) << a.reason;
  // Without the drift the same noise converges.
  const auto steady = key_samples(4000, 0.0, 0.01, 5, [](double) { return 1.0; });
  EXPECT_TRUE(assess_steady_state(steady, SteadyStateSettings{}).converged);
}

// Replays the stopping rule as run_simulation applies it (a check every 2 strain units) on a stationary series
// of key quantities with true means 2, 3, ..., 7 and returns z = (mean - true mean) / standard_error of every key
// quantity at the check where the run stopped.
std::vector<double> stopped_run_z(double phi, double noise, std::uint64_t seed) {
  const SteadyStateSettings settings;
  const auto samples = key_samples(10000, phi, noise, seed, [](double) { return 1.0; });
  constexpr std::size_t samples_per_check = 100;
  std::vector<double> z;
  for (std::size_t n = samples_per_check; n <= samples.size(); n += samples_per_check) {
    const SteadyStateAssessment a = assess_steady_state(std::span(samples).first(n), settings);
    if (!a.converged && n < samples.size()) continue;
    for (std::size_t k = 0; k < kKeyQuantities.size(); ++k) {
      const Estimate& e = key_estimate(a, kKeyQuantities[k]);
      z.push_back((e.mean - (2.0 + static_cast<double>(k))) / e.standard_error);
    }
    break;
  }
  return z;
}

TEST(SteadyState, LongStoppedRunsHaveCalibratedErrorBars) {
  // 200 stationary runs of six independent AR(1) key quantities with g = 50 and 5% noise, each stopped by the
  // rule (typically at strain 40-50, n_eff just above 30 for the slowest quantity). Pooled over the 1200 key
  // estimates, the error bars must cover the true mean in about 68% of the cases and the errors must scatter
  // about once the bars. With the ungated cut and the uncorrected g: coverage 60%, scatter 1.20 times the bars.
  const double phi = std::exp(-1.0 / 25.0);
  int covered = 0, count = 0;
  double sum_z2 = 0.0;
  for (std::uint64_t seed = 0; seed < 200; ++seed) {
    for (double z : stopped_run_z(phi, 0.05, 9000 + seed)) {
      sum_z2 += z * z;
      covered += std::abs(z) <= 1.0;
      ++count;
    }
  }
  ASSERT_EQ(count, 1200);
  EXPECT_GE(covered, static_cast<int>(0.64 * count));
  EXPECT_LE(std::sqrt(sum_z2 / count), 1.08);
}

TEST(CompareHalves, DetectsDriftAndAcceptsStationarySeries) {
  std::vector<double> x = ar1_series(0.5, 4000, 21);
  EXPECT_TRUE(compare_halves(x).agree);
  for (std::size_t i = 0; i < x.size(); ++i) x[i] += 0.5 * static_cast<double>(i) / 4000.0;
  const HalvesComparison h = compare_halves(x);
  EXPECT_FALSE(h.agree);
  EXPECT_GT(h.z, kHalvesAgreementSigmas);
  EXPECT_EQ(h.first.n + h.second.n, x.size());
}

TEST(SteadyState, QuantityWithZeroMeanIsJudgedAgainstItsFamilyScale) {
  // sigma_xy fluctuating about zero (a frictionless, nearly static packing): its relative error is undefined,
  // but its error is small next to sigma_yy, so the run converges.
  auto samples = key_samples(2000, 0.5, 0.01, 6, [](double) { return 1.0; });
  const std::vector<double> noise = ar1_series(0.0, samples.size(), 77);
  for (std::size_t i = 0; i < samples.size(); ++i) samples[i][Quantity::sigma_xy] = 0.05 * noise[i];
  const SteadyStateAssessment a = assess_steady_state(samples, SteadyStateSettings{});
  EXPECT_TRUE(a.converged) << a.reason;
  // With a noisier zero-mean sigma_xy (error above 2% of sigma_yy) it does not.
  for (std::size_t i = 0; i < samples.size(); ++i) samples[i][Quantity::sigma_xy] = 20.0 * noise[i];
  const SteadyStateAssessment noisy = assess_steady_state(samples, SteadyStateSettings{});
  EXPECT_FALSE(noisy.converged);
  EXPECT_NE(noisy.reason.find("sigma_xy"), std::string::npos) << noisy.reason;
}

TEST(SteadyState, NonFiniteSampleIsNotConverged) {
  auto samples = key_samples(2000, 0.5, 0.01, 8, [](double) { return 1.0; });
  samples[1990][Quantity::E] = std::numeric_limits<double>::quiet_NaN();
  const SteadyStateAssessment a = assess_steady_state(samples, SteadyStateSettings{});
  EXPECT_FALSE(a.converged);
  EXPECT_NE(a.reason.find("E: no finite estimate"), std::string::npos) << a.reason;
  EXPECT_FALSE(assess_steady_state({}, SteadyStateSettings{}).converged);
}

TEST(SteadyState, ContactTimeNumberIsEstimatedOverTheIntervalsInWhichContactsEnded) {
  // Every fourth interval saw no contact end (NaN); the others measured 2 + noise. One NaN must not void the
  // estimate, and the skipped intervals must not count as samples.
  auto samples = key_samples(2000, 0.5, 0.01, 9, [](double) { return 1.0; });
  for (std::size_t i = 0; i < samples.size(); ++i)
    samples[i][Quantity::contact_time_number] =
        i % 4 == 3 ? std::numeric_limits<double>::quiet_NaN() : 2.0 + 0.01 * std::sin(static_cast<double>(i));
  const SteadyStateAssessment a = assess_steady_state(samples, SteadyStateSettings{});
  const Estimate& e = a.estimates[static_cast<std::size_t>(Quantity::contact_time_number)];
  EXPECT_NEAR(e.mean, 2.0, 0.01);
  EXPECT_TRUE(std::isfinite(e.standard_error));
  std::size_t finite = 0;
  for (std::size_t i = a.cut; i < samples.size(); ++i) finite += std::isfinite(samples[i][Quantity::contact_time_number]);
  EXPECT_EQ(e.n, finite);
  // A run that does not measure it keeps it NaN.
  for (Sample& s : samples) s[Quantity::contact_time_number] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(std::isnan(assess_steady_state(samples, SteadyStateSettings{})
                             .estimates[static_cast<std::size_t>(Quantity::contact_time_number)]
                             .mean));
}

// ----------------------------------------------------------------------------------------------------------
// Energy balance

std::vector<Sample> power_samples(const std::vector<double>& w, const std::vector<double>& gamma) {
  std::vector<Sample> samples(w.size());
  for (std::size_t i = 0; i < w.size(); ++i) {
    samples[i].strain = 0.02 * static_cast<double>(i + 1);
    samples[i][Quantity::W] = w[i];
    samples[i][Quantity::Gamma] = gamma[i];
  }
  return samples;
}

TEST(EnergyBalance, BalancedSeriesIsZeroWithinItsError) {
  // W = 10 + a, Gamma = 10 + b, a and b independent AR(1) (phi = 0.5, unit innovations): W - Gamma has
  // variance 2 * 4/3 and g = 3, so the error of r is sqrt(8/3 * 3 / n) / 10.
  constexpr std::size_t n = 20000;
  std::vector<double> w = ar1_series(0.5, n, 31), gamma = ar1_series(0.5, n, 32);
  for (double& v : w) v += 10.0;
  for (double& v : gamma) v += 10.0;
  const Estimate r = energy_balance(power_samples(w, gamma));
  const double expected_se = std::sqrt(8.0 / 3.0 * 3.0 / static_cast<double>(n)) / 10.0;
  EXPECT_NEAR(r.standard_error, expected_se, 0.15 * expected_se);
  EXPECT_LE(std::abs(r.mean), 4.0 * r.standard_error);
  EXPECT_EQ(r.n, n);
}

TEST(EnergyBalance, KnownImbalanceIsRecovered) {
  // Gamma = 0.9 W + noise: 10% of the input is not dissipated.
  constexpr std::size_t n = 20000;
  std::vector<double> w = ar1_series(0.5, n, 33), noise = ar1_series(0.5, n, 34);
  for (double& v : w) v += 10.0;
  std::vector<double> gamma(n);
  for (std::size_t i = 0; i < n; ++i) gamma[i] = 0.9 * w[i] + noise[i];
  const Estimate r = energy_balance(power_samples(w, gamma));
  EXPECT_GT(r.standard_error, 0.0);
  EXPECT_NEAR(r.mean, 0.1, 4.0 * r.standard_error);
}

TEST(EnergyBalance, ExactlyProportionalDissipationHasNoError) {
  // Gamma = 0.95 W sample by sample: the ratio is exact however much W fluctuates. The propagation through the
  // ratio's residual knows this; stderr(W - Gamma) / mean W alone would report 5% of W's error.
  constexpr std::size_t n = 5000;
  std::vector<double> w = ar1_series(0.9, n, 35);
  for (double& v : w) v += 10.0;
  std::vector<double> gamma(n);
  for (std::size_t i = 0; i < n; ++i) gamma[i] = 0.95 * w[i];
  const Estimate r = energy_balance(power_samples(w, gamma));
  EXPECT_NEAR(r.mean, 0.05, 1e-12);
  EXPECT_LE(r.standard_error, 1e-12);
}

// ----------------------------------------------------------------------------------------------------------
// Student t and replicas

TEST(IncompleteBeta, MatchesClosedForms) {
  for (double x : {0.0, 0.01, 0.2, 0.5, 0.77, 0.999, 1.0}) {
    EXPECT_NEAR(regularized_incomplete_beta(1.0, 1.0, x), x, 1e-13);
    EXPECT_NEAR(regularized_incomplete_beta(3.5, 1.0, x), std::pow(x, 3.5), 1e-13);
    EXPECT_NEAR(regularized_incomplete_beta(1.0, 4.0, x), 1.0 - std::pow(1.0 - x, 4.0), 1e-13);
    EXPECT_NEAR(regularized_incomplete_beta(0.5, 0.5, x), 2.0 / std::numbers::pi * std::asin(std::sqrt(x)), 1e-13);
    // I_x(2, 2) = 3x^2 - 2x^3.
    EXPECT_NEAR(regularized_incomplete_beta(2.0, 2.0, x), 3.0 * x * x - 2.0 * x * x * x, 1e-13);
  }
  EXPECT_TRUE(std::isnan(regularized_incomplete_beta(-1.0, 1.0, 0.5)));
}

TEST(StudentT, CdfMatchesClosedForms) {
  for (double t : {-30.0, -2.0, -0.3, 0.0, 0.7, 4.0, 100.0}) {
    // nu = 1 is the Cauchy distribution; nu = 2 has F(t) = 1/2 + t / (2 sqrt(2 + t^2)).
    EXPECT_NEAR(student_t_cdf(t, 1.0), 0.5 + std::atan(t) / std::numbers::pi, 1e-13);
    EXPECT_NEAR(student_t_cdf(t, 2.0), 0.5 + t / (2.0 * std::sqrt(2.0 + t * t)), 1e-13);
  }
}

TEST(StudentT, QuantilesMatchPublishedTable) {
  // Two-sided 95% critical values from standard t tables (three decimals).
  EXPECT_NEAR(student_t_quantile(0.975, 1.0), 12.706, 5e-4);
  EXPECT_NEAR(student_t_quantile(0.975, 4.0), 2.776, 5e-4);
  EXPECT_NEAR(student_t_quantile(0.975, 29.0), 2.045, 5e-4);
  // Large nu: the normal quantile 1.959964.
  EXPECT_NEAR(student_t_quantile(0.975, 1e6), 1.959964, 1e-5);
  // nu = 2 in closed form: t_p = (2p - 1) / sqrt(2 p (1 - p)).
  for (double p : {0.6, 0.9, 0.975, 0.9995})
    EXPECT_NEAR(student_t_quantile(p, 2.0), (2.0 * p - 1.0) / std::sqrt(2.0 * p * (1.0 - p)), 1e-9);
  EXPECT_DOUBLE_EQ(student_t_quantile(0.025, 4.0), -student_t_quantile(0.975, 4.0));
  EXPECT_EQ(student_t_quantile(0.5, 3.0), 0.0);
  for (double p : {0.51, 0.8, 0.99, 0.999999}) EXPECT_NEAR(student_t_cdf(student_t_quantile(p, 7.0), 7.0), p, 1e-12);
}

TEST(Replicas, IntervalUsesStudentT) {
  const std::vector<double> means{1.0, 2.0, 3.0, 4.0, 5.0};
  const ReplicaEstimate r = combine_replicas(means);
  // s = sqrt(2.5), se = s / sqrt(5) = 0.70711, half width = t_{0.975,4} se = 2.776 * 0.70711.
  EXPECT_EQ(r.replicas, 5);
  EXPECT_DOUBLE_EQ(r.mean, 3.0);
  EXPECT_NEAR(r.standard_error, 0.70711, 1e-5);
  EXPECT_NEAR(r.half_width_95, 2.776 * 0.70711, 1e-3);
  const std::vector<double> one{2.0};
  EXPECT_TRUE(std::isinf(combine_replicas(one).half_width_95));
  EXPECT_TRUE(std::isnan(combine_replicas({}).mean));
}

TEST(Replicas, IntervalCoversTrueMeanOfNormalReplicas) {
  // 200 trials of 5 replica means drawn from N(3, 0.5^2): the t interval (nominal 95%) covers 3 in at least
  // 90% of them. The normal interval 1.96 se, too narrow for 4 degrees of freedom (nominal 88%), covers fewer.
  std::mt19937_64 rng(2024);
  std::normal_distribution<double> replica_mean(3.0, 0.5);
  int covered = 0, covered_normal = 0;
  for (int trial = 0; trial < 200; ++trial) {
    std::vector<double> means(5);
    for (double& m : means) m = replica_mean(rng);
    const ReplicaEstimate r = combine_replicas(means);
    if (std::abs(r.mean - 3.0) <= r.half_width_95) ++covered;
    if (std::abs(r.mean - 3.0) <= 1.96 * r.standard_error) ++covered_normal;
  }
  EXPECT_GE(covered, 180);
  EXPECT_LT(covered_normal, covered);
}

}  // namespace
}  // namespace shearstudy
