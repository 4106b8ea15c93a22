// Steady-state statistics: statistical inefficiency, transient cut, stopping rule, energy balance and the
// Student-t interval across replicas. The formulas and the choices behind them are in statistics.h.
#include "engine/run/statistics.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>

#include <fmt/format.h>

namespace shearstudy {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInfinity = std::numeric_limits<double>::infinity();

// sum_{i < n - t} dx_i dx_{i+t}. Four partial sums break the dependency chain of one running sum, so the loop
// runs at the speed of the loads; the order of the sums is fixed, so the result is reproducible.
double lagged_dot(const double* dx, std::size_t n, std::size_t t) {
  const std::size_t m = n - t;
  const double* y = dx + t;
  double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
  std::size_t i = 0;
  for (; i + 4 <= m; i += 4) {
    s0 += dx[i] * y[i];
    s1 += dx[i + 1] * y[i + 1];
    s2 += dx[i + 2] * y[i + 2];
    s3 += dx[i + 3] * y[i + 3];
  }
  for (; i < m; ++i) s0 += dx[i] * y[i];
  return (s0 + s1) + (s2 + s3);
}

double mean_of(std::span<const double> x) {
  double sum = 0.0;
  for (double v : x) sum += v;
  return sum / static_cast<double>(x.size());
}

std::vector<double> column(std::span<const Sample> samples, Quantity q) {
  std::vector<double> v;
  v.reserve(samples.size());
  for (const Sample& s : samples) v.push_back(s[q]);
  return v;
}

// The quantities that share a physical scale with q, for the error floor of a quantity whose mean is zero
// within error (see assess_steady_state in statistics.h). Outside the families the span points at q itself.
std::span<const Quantity> scale_family(const Quantity& q) {
  using enum Quantity;
  static constexpr std::array<std::array<Quantity, 2>, 3> families{{{W, Gamma}, {P, E}, {sigma_xy, sigma_yy}}};
  for (const auto& family : families)
    if (std::find(family.begin(), family.end(), q) != family.end()) return family;
  return {&q, 1};
}

// Student-t probability density, for the Newton steps of the quantile.
double student_t_pdf(double t, double nu) {
  const double log_norm = std::lgamma(0.5 * (nu + 1.0)) - std::lgamma(0.5 * nu) - 0.5 * std::log(nu * std::numbers::pi);
  return std::exp(log_norm - 0.5 * (nu + 1.0) * std::log1p(t * t / nu));
}

// Upper tail 1 - F(t) for t >= 0, computed directly so that quantiles near p = 1 keep their precision.
double student_t_upper_tail(double t, double nu) {
  return 0.5 * regularized_incomplete_beta(0.5 * nu, 0.5, nu / (nu + t * t));
}

}  // namespace

double statistical_inefficiency(std::span<const double> x, const InefficiencyOptions& options) {
  const std::size_t n = x.size();
  double lo = kInfinity, hi = -kInfinity;
  for (double v : x) {
    if (!std::isfinite(v)) return kNaN;
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  if (n < 3) return 1.0;
  // A constant series has no fluctuation to correlate. Test it before subtracting the mean: the rounded mean
  // of a constant differs from it by an ulp, which would leave identical residuals and C(t) = 1 at every lag.
  if (hi - lo <= 4.0 * std::numeric_limits<double>::epsilon() * std::max(std::abs(lo), std::abs(hi))) return 1.0;

  const double mean = mean_of(x);
  std::vector<double> dx(n);
  double sum_sq = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    dx[i] = x[i] - mean;
    sum_sq += dx[i] * dx[i];
  }
  const double variance = sum_sq / static_cast<double>(n);
  if (!(variance > 0.0)) return 1.0;

  const double dn = static_cast<double>(n);
  const auto autocorrelation = [&](std::size_t t) {
    return lagged_dot(dx.data(), n, t) / (static_cast<double>(n - t) * variance);
  };
  const auto weight = [&](std::size_t t) { return 1.0 - static_cast<double>(t) / dn; };

  // The last lag pymbar uses; beyond it C(t) rests on a single product.
  const std::size_t t_last = n - 2;
  const std::size_t mintime = options.mintime;
  double sum = 0.0;  // sum_t (1 - t/N) C(t)
  std::size_t last_lag = 0;  // the largest lag in the sum: the window of the mean-subtraction correction
  std::size_t t = 1;
  std::size_t increment = 1;
  double c = autocorrelation(t);
  if (!(c > 0.0) && t > mintime) return 1.0;
  for (;;) {
    if (t >= t_last) {
      sum += weight(t) * c;
      last_lag = t;
      break;
    }
    const std::size_t t_next = std::min(t + increment, t_last);
    const double c_next = autocorrelation(t_next);
    const bool last_segment = !(c_next > 0.0) && t_next > mintime;
    // Lags t .. t_next - 1, with C interpolated linearly between the two evaluated lags. On the last segment
    // the sum ends where the interpolant first reaches zero, as the lag-by-lag sum ends where C does.
    const std::size_t width = t_next - t;
    for (std::size_t k = 0; k < width; ++k) {
      const double ck = c + (c_next - c) * static_cast<double>(k) / static_cast<double>(width);
      if (last_segment && !(ck > 0.0) && t + k > mintime) break;
      sum += weight(t + k) * ck;
      last_lag = t + k;
    }
    if (last_segment) break;
    t = t_next;
    c = c_next;
    if (options.growing_lag_increment && t >= mintime) ++increment;
  }
  // Each autocovariance about the sample mean is low by about Var(mean) (see statistics.h), so the window of
  // 2 M + 1 lags misses (2 M + 1) / N of the variance of the mean. A window of half the series or more cannot
  // be corrected this way; the factor is capped at 2 there.
  const double missed = std::min(0.5, static_cast<double>(2 * last_lag + 1) / dn);
  return std::max(1.0, (1.0 + 2.0 * sum) / (1.0 - missed));
}

Estimate estimate(std::span<const double> x) {
  Estimate e;
  e.n = x.size();
  if (e.n == 0) {
    e.mean = e.stddev = e.standard_error = kNaN;
    return e;
  }
  e.mean = mean_of(x);
  if (e.n == 1) {
    e.n_eff = 1.0;
    e.standard_error = kInfinity;
    return e;
  }
  double sum_sq = 0.0;
  for (double v : x) sum_sq += (v - e.mean) * (v - e.mean);
  e.stddev = std::sqrt(sum_sq / static_cast<double>(e.n - 1));
  e.g = statistical_inefficiency(x);
  e.n_eff = static_cast<double>(e.n) / e.g;
  e.standard_error = e.stddev / std::sqrt(e.n_eff);
  return e;
}

double block_standard_error(std::span<const double> x, std::size_t nblocks) {
  if (nblocks < 2 || x.size() < nblocks) return kNaN;
  const std::size_t block_length = x.size() / nblocks;
  const std::size_t first = x.size() - block_length * nblocks;
  std::vector<double> block_means(nblocks);
  for (std::size_t b = 0; b < nblocks; ++b)
    block_means[b] = mean_of(x.subspan(first + b * block_length, block_length));
  const double mean = mean_of(block_means);
  double sum_sq = 0.0;
  for (double m : block_means) sum_sq += (m - mean) * (m - mean);
  const double dn = static_cast<double>(nblocks);
  return std::sqrt(sum_sq / (dn - 1.0)) / std::sqrt(dn);
}

TransientCut detect_transient(std::span<const double> x, const TransientOptions& options) {
  const std::size_t n = x.size();
  const auto cut_at = [&](std::size_t t0) {
    const double g = statistical_inefficiency(x.subspan(t0));
    return TransientCut{t0, g, static_cast<double>(n - t0) / g};
  };
  const TransientCut whole = cut_at(0);
  TransientCut best = whole;
  const double fraction = std::clamp(options.max_cut_fraction, 0.0, 1.0);
  // Keep at least two samples after any cut, so that every candidate has a fluctuation to measure.
  const std::size_t max_cut =
      std::min(static_cast<std::size_t>(fraction * static_cast<double>(n)), n >= 2 ? n - 2 : std::size_t{0});
  const std::size_t intervals = options.candidates > 1 ? options.candidates - 1 : 0;
  std::size_t previous = 0;
  for (std::size_t k = 1; k <= intervals && max_cut > 0; ++k) {
    const std::size_t t0 = (k * max_cut + intervals / 2) / intervals;
    if (t0 == previous) continue;
    previous = t0;
    const TransientCut candidate = cut_at(t0);
    if (candidate.n_eff > best.n_eff) best = candidate;
  }
  if (best.cut == 0) return best;

  // The significance gate. Null hypothesis: the dropped samples belong to the steady state, so their mean
  // scatters with the kept samples' spread and statistical inefficiency (the dropped part's own spread would
  // include the transient it is meant to test, and a short piece cannot measure its own correlation).
  const Estimate kept = estimate(x.subspan(best.cut));
  const double dropped_mean = mean_of(x.first(best.cut));
  const double dropped_se = kept.stddev * std::sqrt(std::min(1.0, best.g / static_cast<double>(best.cut)));
  const double difference = std::abs(dropped_mean - kept.mean);
  if (!(difference > kTransientSignificanceSigmas * std::hypot(dropped_se, kept.standard_error))) return whole;
  return best;
}

HalvesComparison compare_halves(std::span<const double> x) {
  HalvesComparison h;
  const std::size_t half = x.size() / 2;
  h.first = estimate(x.first(half));
  h.second = estimate(x.subspan(half));
  const double difference = std::abs(h.first.mean - h.second.mean);
  const double combined = std::hypot(h.first.standard_error, h.second.standard_error);
  if (combined > 0.0)
    h.z = difference / combined;
  else
    h.z = difference == 0.0 ? 0.0 : (std::isnan(difference) ? kNaN : kInfinity);
  h.agree = h.z <= kHalvesAgreementSigmas;
  return h;
}

SteadyStateAssessment assess_steady_state(std::span<const Sample> samples, const SteadyStateSettings& s) {
  SteadyStateAssessment a;
  const std::size_t n = samples.size();
  if (n == 0) {
    a.estimates.assign(kQuantityCount, estimate({}));
    a.reason = "no samples";
    return a;
  }

  std::vector<std::vector<double>> key_series;
  for (Quantity q : kKeyQuantities) {
    key_series.push_back(column(samples, q));
    a.cut = std::max(a.cut, detect_transient(key_series.back()).cut);
  }
  a.cut_strain = samples[a.cut].strain;

  const auto steady = samples.subspan(a.cut);
  a.estimates.reserve(kQuantityCount);
  for (std::size_t i = 0; i < kQuantityCount; ++i) {
    std::vector<double> series = column(steady, static_cast<Quantity>(i));
    // The contact time number has no value for an interval in which no contact ended: skip those samples.
    if (static_cast<Quantity>(i) == Quantity::contact_time_number)
      std::erase_if(series, [](double v) { return !std::isfinite(v); });
    a.estimates.push_back(estimate(series));
  }

  std::vector<std::string> reasons;
  const double strain_reached = samples.back().strain;
  if (!(strain_reached >= s.min_strain))
    reasons.push_back(fmt::format("strain {:.4g} has not reached min_strain {:.4g}", strain_reached, s.min_strain));
  const double total_span = samples.back().strain - samples.front().strain;
  const double steady_span = samples.back().strain - a.cut_strain;
  const double required_span = std::max(0.5 * total_span, 0.5 * s.min_strain);
  if (!(steady_span >= required_span))
    reasons.push_back(fmt::format("the post-cut window (from the transient cut at strain {:.4g}) spans {:.4g} "
                                  "strain units, fewer than the {:.4g} required",
                                  a.cut_strain, steady_span, required_span));

  a.halves_agree = true;
  for (std::size_t k = 0; k < kKeyQuantities.size(); ++k) {
    const Quantity q = kKeyQuantities[k];
    const std::string_view name = quantity_name(q);
    const Estimate& e = a.estimates[static_cast<std::size_t>(q)];

    const HalvesComparison halves = compare_halves(std::span(key_series[k]).subspan(a.cut));
    if (!halves.agree) {
      a.halves_agree = false;
      reasons.push_back(fmt::format("{}: the halves of the post-cut samples disagree ({:.4g} and {:.4g}, {:.3g} "
                                    "combined standard errors apart)",
                                    name, halves.first.mean, halves.second.mean, halves.z));
    }

    if (!std::isfinite(e.mean) || !std::isfinite(e.standard_error)) {
      reasons.push_back(fmt::format("{}: no finite estimate (mean {}, standard error {})", name, e.mean,
                                    e.standard_error));
      continue;
    }
    if (!(e.n_eff >= s.min_independent_samples))
      reasons.push_back(fmt::format("{}: {:.1f} independent samples, fewer than {:.4g}", name, e.n_eff,
                                    s.min_independent_samples));
    const double tolerance_fraction = s.target_relative_error;
    if (std::abs(e.mean) > 2.0 * e.standard_error) {
      if (!(e.standard_error <= tolerance_fraction * std::abs(e.mean)))
        reasons.push_back(fmt::format("{}: relative standard error {:.3g} above the target {:.3g}", name,
                                      e.standard_error / std::abs(e.mean), tolerance_fraction));
    } else {
      double scale = 0.0;
      for (Quantity member : scale_family(q)) {
        const double m = std::abs(a.estimates[static_cast<std::size_t>(member)].mean);
        if (std::isfinite(m)) scale = std::max(scale, m);
      }
      if (!(e.standard_error <= tolerance_fraction * scale))
        reasons.push_back(fmt::format("{}: mean {:.4g} is zero within its standard error {:.4g}, which exceeds "
                                      "{:.3g} of the scale {:.4g} of its family",
                                      name, e.mean, e.standard_error, tolerance_fraction, scale));
    }
  }

  a.converged = reasons.empty();
  for (std::size_t i = 0; i < reasons.size(); ++i) a.reason += (i > 0 ? "; " : "") + reasons[i];
  return a;
}

Estimate energy_balance(std::span<const Sample> post_cut) {
  const std::vector<double> w = column(post_cut, Quantity::W);
  const std::vector<double> gamma = column(post_cut, Quantity::Gamma);
  const std::size_t n = w.size();
  if (n == 0) return estimate({});
  std::vector<double> imbalance(n);
  for (std::size_t i = 0; i < n; ++i) imbalance[i] = w[i] - gamma[i];
  const double mean_w = mean_of(w);
  const double r = mean_of(imbalance) / mean_w;
  // The linearised residual of the ratio of means: its mean is zero by construction, and the standard error
  // of that mean is the first-order standard error of r.
  std::vector<double> residual(n);
  for (std::size_t i = 0; i < n; ++i) residual[i] = (imbalance[i] - r * w[i]) / mean_w;
  Estimate e = estimate(residual);
  e.mean = r;
  return e;
}

ReplicaEstimate combine_replicas(std::span<const double> replica_means) {
  ReplicaEstimate r;
  r.replicas = static_cast<int>(replica_means.size());
  if (replica_means.empty()) {
    r.mean = r.standard_error = r.half_width_95 = kNaN;
    return r;
  }
  r.mean = mean_of(replica_means);
  if (replica_means.size() == 1) {
    r.standard_error = r.half_width_95 = kInfinity;
    return r;
  }
  double sum_sq = 0.0;
  for (double m : replica_means) sum_sq += (m - r.mean) * (m - r.mean);
  const double dn = static_cast<double>(replica_means.size());
  r.standard_error = std::sqrt(sum_sq / (dn - 1.0)) / std::sqrt(dn);
  r.half_width_95 = student_t_quantile(0.975, dn - 1.0) * r.standard_error;
  return r;
}

double regularized_incomplete_beta(double a, double b, double x) {
  if (!(a > 0.0) || !(b > 0.0) || !(x >= 0.0) || !(x <= 1.0)) return kNaN;
  if (x == 0.0) return 0.0;
  if (x == 1.0) return 1.0;
  // The continued fraction converges quickly for x < (a + 1) / (a + b + 2); use the symmetry otherwise.
  if (x > (a + 1.0) / (a + b + 2.0)) return 1.0 - regularized_incomplete_beta(b, a, 1.0 - x);

  // I_x(a, b) = x^a (1 - x)^b / (a B(a, b)) * 1 / (1 + d_1 / (1 + d_2 / (1 + ...))), DLMF 8.17.22, with
  //   d_{2m} = m (b - m) x / ((a + 2m - 1)(a + 2m)),  d_{2m+1} = -(a + m)(a + b + m) x / ((a + 2m)(a + 2m + 1)).
  const double log_prefactor =
      a * std::log(x) + b * std::log1p(-x) - std::log(a) - (std::lgamma(a) + std::lgamma(b) - std::lgamma(a + b));
  // Modified Lentz evaluation of h = 1 + d_1 / (1 + d_2 / (1 + ...)).
  constexpr double tiny = 1e-300;
  constexpr double tolerance = 1e-15;
  double h = 1.0, lentz_c = 1.0, lentz_d = 0.0;
  for (int j = 1; j <= 10000; ++j) {
    const int m = j / 2;
    const double dm = static_cast<double>(m);
    const double dj = (j % 2 == 0) ? dm * (b - dm) * x / ((a + 2.0 * dm - 1.0) * (a + 2.0 * dm))
                                   : -(a + dm) * (a + b + dm) * x / ((a + 2.0 * dm) * (a + 2.0 * dm + 1.0));
    lentz_d = 1.0 + dj * lentz_d;
    if (std::abs(lentz_d) < tiny) lentz_d = tiny;
    lentz_c = 1.0 + dj / lentz_c;
    if (std::abs(lentz_c) < tiny) lentz_c = tiny;
    lentz_d = 1.0 / lentz_d;
    const double delta = lentz_c * lentz_d;
    h *= delta;
    if (std::abs(delta - 1.0) < tolerance) break;
  }
  return std::exp(log_prefactor) / h;
}

double student_t_cdf(double t, double nu) {
  if (!(nu > 0.0) || std::isnan(t)) return kNaN;
  if (std::isinf(t)) return t > 0.0 ? 1.0 : 0.0;
  const double tail = student_t_upper_tail(std::abs(t), nu);
  return t >= 0.0 ? 1.0 - tail : tail;
}

double student_t_quantile(double p, double nu) {
  if (!(nu > 0.0) || !(p > 0.0) || !(p < 1.0)) return kNaN;
  if (p == 0.5) return 0.0;
  if (p < 0.5) return -student_t_quantile(1.0 - p, nu);
  // Solve upper_tail(t) = q for t > 0; the tail falls monotonically from 1/2 at t = 0.
  const double q = 1.0 - p;
  double lo = 0.0, hi = 1.0;
  while (student_t_upper_tail(hi, nu) > q) {
    lo = hi;
    hi *= 2.0;
    if (!std::isfinite(hi)) return kInfinity;
  }
  double t = 0.5 * (lo + hi);
  for (int iteration = 0; iteration < 200; ++iteration) {
    const double residual = student_t_upper_tail(t, nu) - q;
    if (residual > 0.0)
      lo = t;
    else
      hi = t;
    // Newton on the tail, whose derivative is -pdf; a step that leaves the bracket becomes a bisection.
    double next = t + residual / student_t_pdf(t, nu);
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    if (std::abs(next - t) <= 1e-15 * std::abs(t) || hi - lo <= 1e-15 * hi) return next;
    t = next;
  }
  return t;
}

}  // namespace shearstudy
