// Steady-state statistics of a run's time series: the statistical inefficiency of correlated samples, error
// bars that say how many independent samples stand behind them, the start-up transient cut, the rule that
// decides when a run may stop, the energy balance, and the Student-t interval across replicas.
// The methods follow Chodera, Swope, Pitera, Seok & Dill, J. Chem. Theory Comput. 3, 26 (2007)
// and Chodera, J. Chem. Theory Comput. 12, 1799 (2016), as in pymbar's timeseries module (own implementation),
// with a correction for short series and a significance gate on the transient cut.
#pragma once

#include <cstddef>
#include <span>
#include <string>
#include <vector>

#include "engine/study/run_spec.h"
#include "sim/quantities.h"

namespace shearstudy {

// ---------------------------------------------------------------------------------------------------------
// Statistical inefficiency
//
// For N samples with mean m and variance s2 = (1/N) sum (x_i - m)^2, the normalised autocorrelation at lag t is
//   C(t) = [1/(N - t)] sum_{i<N-t} (x_i - m)(x_{i+t} - m) / s2,
// and the statistical inefficiency (Chodera 2007, Eq. 16) is
//   g = 1 + 2 sum_{t=1}^{t_max} (1 - t/N) C(t),
// where t_max is the last lag before C first drops to <= 0 (lags up to `mintime` are always summed, so a
// noisy C(1) <= 0 does not end the sum). The variance of the mean is then s2 g / N: g samples make one
// independent sample.
//
// Short series. Every autocovariance about the sample mean is low by about the variance of that mean, s2 g / N
// (the mean follows the data), so the 2 t_max + 1 summed lags miss (2 t_max + 1) / N of the variance of the
// mean. The sum above is therefore divided by 1 - (2 t_max + 1) / N (capped at a factor 2: a window of half the
// series cannot be corrected). The correction matters at the 15-30 independent samples where runs stop, and
// errs a little high on purpose: an error bar that is itself an estimate makes the errors scatter more than the
// bars (E[1/se^2] > 1/E[se^2]). Its figures on AR(1) series: docs/accuracy.md, tests/test_statistics.cpp.
// The result is clamped to g >= 1 (the truncated sum cannot resolve g < 1).
//
// Cost. Each lag costs one O(N) dot product. With `growing_lag_increment` (pymbar's "fast" mode) the lag
// step grows by one after every evaluated lag from mintime on, so lags 1, 2, 3, 5, 8, 12, 17, ... are evaluated:
// about sqrt(2 t_max) dot products instead of t_max. Unlike pymbar, which weights each evaluated C(t) by the
// step (a left rectangle rule that overestimates g for a decaying C), the lags in between are filled in by
// linear interpolation of C, and on the segment where C crosses zero only the lags where the interpolant is
// still positive count. For an AR(1) series this agrees with the lag-by-lag sum to well within its noise.
//
// A constant series has g = 1. A series with a non-finite value has g = NaN. Fewer than 3 samples: g = 1.
struct InefficiencyOptions {
  bool growing_lag_increment = true;  // pymbar's fast mode; false evaluates every lag up to t_max
  std::size_t mintime = 3;            // always sum lags 1..mintime (pymbar's default)
};

double statistical_inefficiency(std::span<const double> x, const InefficiencyOptions& options = {});

// ---------------------------------------------------------------------------------------------------------
// The mean of a correlated series with its error bar.
struct Estimate {
  double mean = 0.0;
  double standard_error = 0.0;  // stddev / sqrt(n_eff): the standard deviation of the mean
  double n_eff = 0.0;           // n / g: effectively independent samples
  double stddev = 0.0;          // sample standard deviation of the series (n - 1 in the denominator)
  std::size_t n = 0;            // samples
  double g = 1.0;               // statistical inefficiency
};

// n = 0: mean, stddev and standard_error are NaN. n = 1: stddev = 0 and standard_error = +infinity (one
// sample says nothing about its own error).
Estimate estimate(std::span<const double> x);

// The cross-check by block averaging (Flyvbjerg & Petersen, J. Chem. Phys. 91, 461 (1989)): the series is cut
// into `nblocks` equal blocks (the first n mod nblocks samples are dropped, the ones nearest the transient),
// and the standard error is the standard deviation of the block means over sqrt(nblocks). It is a fair
// estimate only when a block is much longer than the correlation time. Needs nblocks >= 2 and at least
// nblocks samples; otherwise NaN.
double block_standard_error(std::span<const double> x, std::size_t nblocks);

// ---------------------------------------------------------------------------------------------------------
// Start-up transient (Chodera 2016, pymbar's detectEquilibration), with a significance gate. Chodera's rule
// takes the cut t0 that maximises the number of effectively independent samples after it,
// n_eff(t0) = (N - t0) / g(x[t0:]). Cutting too early keeps the transient, which inflates the variance and g;
// cutting too late throws samples away. Candidates lie on an even grid of about `candidates` points over
// [0, max_cut_fraction * N]; the first maximum wins.
//
// The gate: the cut stands only if the mean of the dropped samples differs from the kept samples' mean by more
// than kTransientSignificanceSigmas combined standard errors, the dropped part's error computed as if it
// belonged to the steady state (the kept part's spread and g); otherwise nothing is cut. Why: on a stationary
// series n_eff(t0) is noisy, and its maximum over the candidates picks the window whose g fluctuated lowest,
// usually just after an excursion that the cut throws away, and that window's error bar is too small. Because
// the dropped part is the best of ~100 candidates, its difference is not one Gaussian test, hence the high
// threshold; a real start-up transient (stresses building up from an unsheared packing) differs by tens of
// sigma and is cut as before. The figures: docs/accuracy.md (tests/test_statistics.cpp,
// tools/error-bar-coverage.py).
struct TransientCut {
  std::size_t cut = 0;  // first sample of the steady state
  double g = 1.0;       // statistical inefficiency of x[cut:]
  double n_eff = 0.0;   // (N - cut) / g
};

struct TransientOptions {
  std::size_t candidates = 100;
  double max_cut_fraction = 0.75;  // never cut more than this share of the samples
};

inline constexpr double kTransientSignificanceSigmas = 5.0;

// A series with a non-finite value is not cut.
TransientCut detect_transient(std::span<const double> x, const TransientOptions& options = {});

// ---------------------------------------------------------------------------------------------------------
// Whether two halves of a steady state agree: |mean_1 - mean_2| <= 3 sqrt(se_1^2 + se_2^2), each half with
// its own statistical inefficiency. A drift or a late jump shows up here even when each half looks quiet.
struct HalvesComparison {
  Estimate first;
  Estimate second;
  double z = 0.0;  // |mean_1 - mean_2| / sqrt(se_1^2 + se_2^2); 0 when both halves are identical constants
  bool agree = false;
};

inline constexpr double kHalvesAgreementSigmas = 3.0;

HalvesComparison compare_halves(std::span<const double> x);

// ---------------------------------------------------------------------------------------------------------
// The stopping rule of a run.
//
// The transient cut is the latest of the cuts detect_transient finds for the key quantities (kKeyQuantities).
// The run has converged only if all of these hold:
//  1. strain reached: the last sample's strain >= s.min_strain;
//  2. a long enough steady window: the strain spanned by the post-cut samples is at least
//     max(half the strain spanned by all samples, s.min_strain / 2). The first half stops the rule from taking
//     a short, falsely quiet window at the end of a long transient; the floor (5 strain units by default)
//     stops it from trusting a few strain units of any run. Lowering min_strain lowers the floor with it.
//  3. enough independent samples: n_eff >= s.min_independent_samples for every key quantity;
//  4. small error bars: standard_error <= s.target_relative_error * |mean| for every key quantity. A quantity
//     whose mean is zero within error (|mean| <= 2 standard_error) has no relative error; it is measured
//     instead against the scale of its family, the largest |mean| among {W, Gamma} (rates), {P, E} (energies),
//     {sigma_xy, sigma_yy} (stresses): standard_error <= target * family scale. A quantity outside these
//     families is measured against its own |mean|.
//  5. the halves agree (compare_halves) for every key quantity;
//  6. every key quantity is finite.
// The estimates of every quantity are over samples [cut, end); for the contact time number, over those of them
// that have a value (it is NaN for an interval in which no contact ended, and in runs that do not measure it). `reason` lists every failed condition,
// separated by "; ", and is empty when converged. The samples must be in increasing strain, equally spaced.
struct SteadyStateAssessment {
  bool converged = false;
  std::size_t cut = 0;          // index of the first steady-state sample
  double cut_strain = 0.0;      // its strain
  std::string reason;           // why not converged yet, human readable; empty when converged
  std::vector<Estimate> estimates;  // one per quantity in kQuantities order, over samples [cut, end)
  bool halves_agree = false;    // condition 5
};

SteadyStateAssessment assess_steady_state(std::span<const Sample> samples, const SteadyStateSettings& s);

// The relative energy balance r = mean(W - Gamma) / mean(W) over steady-state samples, with its error.
// In a steady state d(T + P)/dt = W - Gamma averages to zero, so r should be zero within its error.
// Propagation (first-order delta method for a ratio of means, with time correlation): the error of r is the
// standard error of the mean of the residual series z_i = [(W_i - Gamma_i) - r W_i] / mean(W), whose own
// statistical inefficiency accounts for the correlation of W - Gamma with W. When r = 0 this is exactly
// stderr(W - Gamma) / |mean W|. mean = r; standard_error, n_eff, g and stddev are those of z (for r near 0,
// stddev is the spread of the instantaneous imbalance relative to mean W); n = samples.
// The error is conservative: W - Gamma is the time derivative of the bounded energy E, so its true
// autocorrelation integrates to less than the truncated sum used for g (which is clamped at 1).
// Needs mean W != 0; no samples give a NaN estimate.
Estimate energy_balance(std::span<const Sample> post_cut);

// ---------------------------------------------------------------------------------------------------------
// Replicas: the Student-t interval across independent replica means.
struct ReplicaEstimate {
  double mean = 0.0;
  double half_width_95 = 0.0;   // t_{0.975, n-1} * standard_error
  double standard_error = 0.0;  // s / sqrt(n), s the sample standard deviation of the replica means
  int replicas = 0;
};

// No replicas: mean and errors NaN. One replica: standard_error and half_width_95 are +infinity.
ReplicaEstimate combine_replicas(std::span<const double> replica_means);

// The regularised incomplete beta function I_x(a, b), a, b > 0, 0 <= x <= 1, by its continued fraction
// (DLMF 8.17.22) evaluated with the modified Lentz method; the symmetry I_x(a, b) = 1 - I_{1-x}(b, a) keeps x
// on the side where the fraction converges fast. Accurate to about 1e-14.
double regularized_incomplete_beta(double a, double b, double x);

// Student-t distribution with nu > 0 degrees of freedom: F(t) = 1 - I_{nu/(nu+t^2)}(nu/2, 1/2) / 2 for t >= 0.
double student_t_cdf(double t, double nu);

// The p-quantile of the Student-t distribution, 0 < p < 1: F(t) = p solved by Newton steps kept inside a
// bisection bracket.
double student_t_quantile(double p, double nu);

}  // namespace shearstudy
