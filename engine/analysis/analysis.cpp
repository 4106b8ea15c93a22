// Analysis of a results database: crossings of the K* curves with joint resampling, power-law fits for the
// regime exponents, trends of the sensitivity scans, and the energy balance of every run; then the three
// `shearstudy analyze` commands that read the summary view, print and record the results. The choices behind
// each number are documented in analysis.h.
#include "engine/analysis/analysis.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <numbers>
#include <numeric>
#include <ostream>
#include <utility>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/store/store.h"
#include "engine/study/run_spec.h"
#include "engine/study/study.h"
#include "engine/study/study_text.h"
#include "sim/random.h"

#ifndef SHEARSTUDY_VERSION
#define SHEARSTUDY_VERSION "unknown"
#endif

namespace shearstudy {

namespace {

using nlohmann::json;

constexpr double kNaN = kAnalysisNaN;
constexpr double kInfinity = std::numeric_limits<double>::infinity();

// Grid values of one study come from the same JSON numbers and compare exactly; the tolerance only absorbs
// values that went through arithmetic (e.g. a grid written as 0.1 * i by a script).
bool same_value(double a, double b) { return a == b || std::abs(a - b) <= 1e-9 * std::max(std::abs(a), std::abs(b)); }

double sample_stddev(std::span<const double> v) {
  if (v.size() < 2) return kNaN;
  const double m = std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
  double s = 0.0;
  for (double x : v) s += (x - m) * (x - m);
  return std::sqrt(s / static_cast<double>(v.size() - 1));
}

// Standard normal deviates by the Box-Muller transform on Random's portable uniforms, so that a seed gives
// the same resamples with every standard library (std::normal_distribution does not promise that).
class Gaussian {
 public:
  explicit Gaussian(std::uint64_t seed) : random_(seed) {}
  double operator()() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double u1 = 1.0 - random_.uniform();  // (0, 1]: the logarithm stays finite
    const double u2 = random_.uniform();
    const double r = std::sqrt(-2.0 * std::log(u1));
    spare_ = r * std::sin(2.0 * std::numbers::pi * u2);
    has_spare_ = true;
    return r * std::cos(2.0 * std::numbers::pi * u2);
  }

 private:
  Random random_;
  double spare_ = 0.0;
  bool has_spare_ = false;
};

}  // namespace

// ---------------------------------------------------------------------------------------------------------
// Crossings

std::vector<ZeroCrossing> zero_crossings(std::span<const double> x, std::span<const double> d) {
  std::vector<ZeroCrossing> out;
  const std::size_t n = std::min(x.size(), d.size());
  for (std::size_t i = 0; i + 1 < n; ++i) {
    const bool up = d[i] >= 0.0, up_next = d[i + 1] >= 0.0;
    if (up == up_next) continue;
    out.push_back({i, x[i] + (x[i + 1] - x[i]) * d[i] / (d[i] - d[i + 1])});
  }
  return out;
}

namespace {

// The root in [x0, x1] of the polynomial through (xs, ds) (Lagrange form), given that it changes sign there
// (it equals the linear interpolant's end values d0, d1). Bisection: robust, and 60 halvings reach round-off.
double polynomial_root(std::span<const double> xs, std::span<const double> ds, double x0, double x1) {
  auto value = [&](double x) {
    double sum = 0.0;
    for (std::size_t i = 0; i < xs.size(); ++i) {
      double term = ds[i];
      for (std::size_t j = 0; j < xs.size(); ++j)
        if (j != i) term *= (x - xs[j]) / (xs[i] - xs[j]);
      sum += term;
    }
    return sum;
  };
  double lo = x0, hi = x1;
  const bool lo_up = value(lo) >= 0.0;
  for (int it = 0; it < 60; ++it) {
    const double mid = 0.5 * (lo + hi);
    if ((value(mid) >= 0.0) == lo_up) lo = mid;
    else hi = mid;
  }
  return 0.5 * (lo + hi);
}

// The transformed difference of two values: ln a - ln b, or a - b.
double difference(double a, double b, bool logarithmic) { return logarithmic ? std::log(a) - std::log(b) : a - b; }

}  // namespace

TransitionEstimate estimate_transition(std::span<const Curve> curves, const CrossingOptions& options) {
  // Finite points of each curve in increasing x; curves in increasing label.
  struct Clean {
    std::size_t index;
    double label;
    std::vector<CurvePoint> points;
  };
  std::vector<Clean> clean;
  for (std::size_t k = 0; k < curves.size(); ++k) {
    Clean c{k, curves[k].label, {}};
    for (const CurvePoint& p : curves[k].points)
      if (std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.err)) c.points.push_back(p);
    std::sort(c.points.begin(), c.points.end(), [](const CurvePoint& a, const CurvePoint& b) { return a.x < b.x; });
    clean.push_back(std::move(c));
  }
  std::stable_sort(clean.begin(), clean.end(), [](const Clean& a, const Clean& b) { return a.label < b.label; });

  // Each pair on its common grid: the positions of the common points in either curve.
  struct Pair {
    std::size_t a, b;  // into clean
    std::vector<std::size_t> ia, ib;
    std::vector<double> x;
  };
  std::vector<Pair> pairs;
  for (std::size_t a = 0; a < clean.size(); ++a)
    for (std::size_t b = a + 1; b < clean.size(); ++b) {
      Pair p{a, b, {}, {}, {}};
      const auto& pa = clean[a].points;
      const auto& pb = clean[b].points;
      for (std::size_t i = 0, j = 0; i < pa.size() && j < pb.size();) {
        if (same_value(pa[i].x, pb[j].x)) {
          p.ia.push_back(i);
          p.ib.push_back(j);
          p.x.push_back(pa[i].x);
          ++i, ++j;
        } else if (pa[i].x < pb[j].x) {
          ++i;
        } else {
          ++j;
        }
      }
      if (p.x.size() >= 2) pairs.push_back(std::move(p));
    }

  // Whether the pair may be interpolated in logarithms over common points [first, last].
  auto positive = [&](const Pair& p, std::size_t first, std::size_t last) {
    for (std::size_t i = first; i <= last; ++i)
      if (!(clean[p.a].points[p.ia[i]].y > 0.0) || !(clean[p.b].points[p.ib[i]].y > 0.0)) return false;
    return true;
  };
  auto differences = [&](const Pair& p, bool logarithmic) {
    std::vector<double> d(p.x.size());
    for (std::size_t i = 0; i < d.size(); ++i)
      d[i] = difference(clean[p.a].points[p.ia[i]].y, clean[p.b].points[p.ib[i]].y, logarithmic);
    return d;
  };

  TransitionEstimate out;
  std::vector<std::size_t> crossing_pair;
  for (std::size_t q = 0; q < pairs.size(); ++q) {
    const Pair& p = pairs[q];
    // Sign changes do not depend on the transform (ln a - ln b and a - b have the same sign for a, b > 0).
    const std::vector<double> d_linear = differences(p, false);
    for (const ZeroCrossing& z : zero_crossings(p.x, d_linear)) {
      const std::size_t i = z.interval;
      const bool logarithmic = options.interpolation != Interpolation::linear && positive(p, i, i + 1);
      const std::vector<double> d = logarithmic ? differences(p, true) : d_linear;
      Crossing c;
      c.curve_a = clean[p.a].index;
      c.curve_b = clean[p.b].index;
      c.label_a = clean[p.a].label;
      c.label_b = clean[p.b].label;
      c.x_low = p.x[i];
      c.x_high = p.x[i + 1];
      c.interval = i;
      c.logarithmic = logarithmic;
      const std::array<double, 2> xi = {p.x[i], p.x[i + 1]};
      const std::array<double, 2> di = {d[i], d[i + 1]};
      c.x = zero_crossings(xi, di).front().x;

      if (options.model_error) {
        // The stencil i-1 .. i+2 within the common grid, kept to points where the transform is defined.
        std::size_t first = i > 0 ? i - 1 : i, last = std::min(i + 2, p.x.size() - 1);
        while (logarithmic && first < i && !positive(p, first, i)) ++first;
        while (logarithmic && last > i + 1 && !positive(p, i + 1, last)) --last;
        std::vector<double> alternatives;
        auto polynomial = [&](std::size_t from, std::size_t to) {
          const std::span<const double> xs(p.x.data() + from, to - from + 1);
          const std::span<const double> ds(d.data() + from, to - from + 1);
          alternatives.push_back(polynomial_root(xs, ds, p.x[i], p.x[i + 1]));
        };
        if (last - first + 1 == 4) polynomial(first, last);
        if (first < i) polynomial(first, i + 1);
        if (last > i + 1) polynomial(i, last);
        if (alternatives.empty() && logarithmic && options.interpolation == Interpolation::automatic) {
          const std::array<double, 2> dl = {d_linear[i], d_linear[i + 1]};
          alternatives.push_back(zero_crossings(xi, dl).front().x);
        }
        if (alternatives.empty()) {
          c.x_err_model = (c.x_high - c.x_low) / std::sqrt(12.0);
        } else {
          for (double alternative : alternatives) c.x_err_model = std::max(c.x_err_model, std::abs(alternative - c.x));
        }
      }
      out.crossings.push_back(c);
      crossing_pair.push_back(q);
    }
  }
  if (out.crossings.empty()) return out;

  // Joint resampling: one draw of every point of every curve per resample, shared by all pairs. A draw that
  // leaves a logarithmic crossing's values non-positive is interpolated linearly in that resample.
  const std::size_t n_resamples = static_cast<std::size_t>(std::max(options.resamples, 0));
  const std::size_t n_crossings = out.crossings.size();
  std::vector<double> resampled(n_resamples * n_crossings, kNaN);  // [resample][crossing]
  Gaussian gaussian(options.seed);
  std::vector<std::vector<double>> draw(clean.size());
  for (std::size_t r = 0; r < n_resamples; ++r) {
    for (std::size_t k = 0; k < clean.size(); ++k) {
      draw[k].resize(clean[k].points.size());
      for (std::size_t i = 0; i < draw[k].size(); ++i)
        draw[k][i] = clean[k].points[i].y + clean[k].points[i].err * gaussian();
    }
    for (std::size_t c = 0; c < n_crossings; ++c) {
      const Pair& p = pairs[crossing_pair[c]];
      const std::size_t i = out.crossings[c].interval;
      const std::array<double, 4> y = {draw[p.a][p.ia[i]], draw[p.b][p.ib[i]], draw[p.a][p.ia[i + 1]],
                                       draw[p.b][p.ib[i + 1]]};
      const bool logarithmic = out.crossings[c].logarithmic && std::all_of(y.begin(), y.end(), [](double v) {
                                 return v > 0.0;
                               });
      const std::array<double, 2> x = {p.x[i], p.x[i + 1]};
      const std::array<double, 2> d = {difference(y[0], y[1], logarithmic), difference(y[2], y[3], logarithmic)};
      const auto z = zero_crossings(x, d);
      if (!z.empty()) resampled[r * n_crossings + c] = z.front().x;
    }
  }

  std::vector<std::size_t> used;
  for (std::size_t c = 0; c < n_crossings; ++c) {
    std::vector<double> found;
    for (std::size_t r = 0; r < n_resamples; ++r)
      if (!std::isnan(resampled[r * n_crossings + c])) found.push_back(resampled[r * n_crossings + c]);
    Crossing& crossing = out.crossings[c];
    crossing.probability = n_resamples ? static_cast<double>(found.size()) / static_cast<double>(n_resamples) : 0.0;
    crossing.x_err_statistical = sample_stddev(found);
    crossing.x_err = std::hypot(crossing.x_err_statistical, crossing.x_err_model);
    crossing.used = crossing.probability >= options.min_probability && std::isfinite(crossing.x_err);
    if (crossing.used) used.push_back(c);
  }
  out.used = used.size();
  if (used.empty()) return out;

  std::vector<double> xs;
  for (std::size_t c : used) xs.push_back(out.crossings[c].x);
  out.spread = sample_stddev(xs);

  std::vector<double> exact;
  for (std::size_t c : used)
    if (out.crossings[c].x_err == 0.0) exact.push_back(out.crossings[c].x);
  if (!exact.empty()) {
    out.C_t = std::accumulate(exact.begin(), exact.end(), 0.0) / static_cast<double>(exact.size());
    out.C_t_err = out.C_t_err_statistical = out.C_t_err_model = out.C_t_err_independent = 0.0;
    out.birge = kNaN;
    return out;
  }
  double sum_w = 0.0, sum_wx = 0.0, sum_w_model = 0.0;
  for (std::size_t c : used) {
    const double w = 1.0 / (out.crossings[c].x_err * out.crossings[c].x_err);
    sum_w += w;
    sum_wx += w * out.crossings[c].x;
    sum_w_model += w * out.crossings[c].x_err_model;
  }
  out.C_t = sum_wx / sum_w;
  out.C_t_err_independent = 1.0 / std::sqrt(sum_w);
  out.C_t_err_model = sum_w_model / sum_w;
  std::vector<double> combined;
  for (std::size_t r = 0; r < n_resamples; ++r) {
    double den = 0.0, num = 0.0;
    for (std::size_t c : used) {
      const double x = resampled[r * n_crossings + c];
      if (std::isnan(x)) continue;
      const double w = 1.0 / (out.crossings[c].x_err * out.crossings[c].x_err);
      den += w;
      num += w * x;
    }
    if (den > 0.0) combined.push_back(num / den);
  }
  out.C_t_err_statistical = sample_stddev(combined);
  if (used.size() >= 2) {
    double chi2 = 0.0;
    for (std::size_t c : used) {
      const double r = out.crossings[c].x - out.C_t;
      chi2 += r * r / (out.crossings[c].x_err * out.crossings[c].x_err);
    }
    out.birge = std::sqrt(chi2 / static_cast<double>(used.size() - 1));
  }
  out.C_t_err = std::hypot(out.C_t_err_statistical, out.C_t_err_model) * std::max(1.0, std::isfinite(out.birge) ? out.birge : 1.0);
  return out;
}

// ---------------------------------------------------------------------------------------------------------
// Fits

LinearFit fit_line(std::span<const double> x, std::span<const double> y, std::span<const double> sigma) {
  LinearFit fit;
  std::vector<std::size_t> keep;
  for (std::size_t i = 0; i < std::min({x.size(), y.size(), sigma.size()}); ++i)
    if (std::isfinite(x[i]) && std::isfinite(y[i]) && std::isfinite(sigma[i]) && sigma[i] >= 0.0) keep.push_back(i);
  fit.points = keep.size();
  if (keep.size() < 2) return fit;
  fit.weighted = std::all_of(keep.begin(), keep.end(), [&](std::size_t i) { return sigma[i] > 0.0; });
  auto weight = [&](std::size_t i) { return fit.weighted ? 1.0 / (sigma[i] * sigma[i]) : 1.0; };
  double s = 0.0, sx = 0.0, sy = 0.0;
  for (std::size_t i : keep) {
    s += weight(i);
    sx += weight(i) * x[i];
    sy += weight(i) * y[i];
  }
  const double xm = sx / s, ym = sy / s;
  // Centred sums: no cancellation when x sits far from 0 (ln K* around 9).
  double sxx = 0.0, sxy = 0.0;
  for (std::size_t i : keep) {
    sxx += weight(i) * (x[i] - xm) * (x[i] - xm);
    sxy += weight(i) * (x[i] - xm) * (y[i] - ym);
  }
  if (!(sxx > 0.0)) return fit;
  fit.slope = sxy / sxx;
  fit.intercept = ym - fit.slope * xm;
  fit.dof = static_cast<int>(keep.size()) - 2;
  double chi2 = 0.0;
  for (std::size_t i : keep) {
    const double r = y[i] - fit.intercept - fit.slope * x[i];
    chi2 += weight(i) * r * r;
  }
  if (fit.weighted) {
    fit.chi2 = chi2;
    fit.birge = fit.dof > 0 ? std::sqrt(chi2 / fit.dof) : kNaN;
    fit.slope_err = std::sqrt(1.0 / sxx);
    fit.intercept_err = std::sqrt(1.0 / s + xm * xm / sxx);
  } else if (fit.dof > 0) {
    const double residual_variance = chi2 / fit.dof;
    fit.slope_err = std::sqrt(residual_variance / sxx);
    fit.intercept_err = std::sqrt(residual_variance * (1.0 / s + xm * xm / sxx));
  }
  return fit;
}

PowerLawFit fit_power_law(std::span<const double> x, std::span<const double> y, std::span<const double> err) {
  std::vector<double> lx, ly, ls;
  for (std::size_t i = 0; i < std::min({x.size(), y.size(), err.size()}); ++i) {
    if (!(x[i] > 0.0) || !(y[i] > 0.0) || !std::isfinite(x[i]) || !std::isfinite(y[i])) continue;
    lx.push_back(std::log(x[i]));
    ly.push_back(std::log(y[i]));
    ls.push_back(err[i] / y[i]);
  }
  PowerLawFit out;
  out.line = fit_line(lx, ly, ls);
  out.exponent = out.line.slope;
  out.log_prefactor = out.line.intercept;
  out.exponent_err = out.line.slope_err * (out.line.birge > 1.0 ? out.line.birge : 1.0);
  return out;
}

// ---------------------------------------------------------------------------------------------------------
// Regimes and trends

std::string_view regime_name(Regime regime) {
  switch (regime) {
    case Regime::inertial: return "inertial";
    case Regime::quasi_static: return "quasi-static";
    case Regime::intermediate: return "intermediate";
    case Regime::undetermined: return "undetermined";
  }
  return "?";
}

std::optional<RegimeExponents> regime_exponents(Quantity q) {
  using enum Quantity;
  switch (q) {
    case sigma_xx: case sigma_yy: case sigma_zz: case sigma_xy: case sigma_yx:
    case sigma_xx_contact: case sigma_yy_contact: case sigma_zz_contact: case sigma_xy_contact:
    case sigma_yx_contact: case W: case Gamma: case E:
      return RegimeExponents{0.0, 1.0};
    case P: case P_n: case P_s:
      return RegimeExponents{-0.5, 1.0};
    case coordination:
      return RegimeExponents{-0.5, 0.0};
    case contact_time_number:
      return RegimeExponents{0.0, 0.5};
    default:
      return std::nullopt;
  }
}

Regime classify_regime(double exponent, double err, RegimeExponents exponents) {
  if (!std::isfinite(exponent)) return Regime::undetermined;
  const double tolerance = std::max(kRegimeSigmas * (std::isfinite(err) ? err : 0.0), kRegimeTolerance);
  const bool inertial = std::abs(exponent - exponents.inertial) <= tolerance;
  const bool quasi_static = std::abs(exponent - exponents.quasi_static) <= tolerance;
  if (inertial && quasi_static) return Regime::undetermined;
  if (inertial) return Regime::inertial;
  if (quasi_static) return Regime::quasi_static;
  return Regime::intermediate;
}

std::string_view trend_name(Trend trend) {
  switch (trend) {
    case Trend::increasing: return "increasing";
    case Trend::decreasing: return "decreasing";
    case Trend::flat: return "flat";
    case Trend::non_monotonic: return "non-monotonic";
    case Trend::undetermined: return "undetermined";
  }
  return "?";
}

Trend classify_trend(std::span<const double> x, std::span<const double> y, std::span<const double> err) {
  std::vector<std::size_t> order;
  for (std::size_t i = 0; i < std::min({x.size(), y.size(), err.size()}); ++i)
    if (std::isfinite(x[i]) && std::isfinite(y[i]) && std::isfinite(err[i]) && err[i] >= 0.0) order.push_back(i);
  if (order.size() < 2) return Trend::undetermined;
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return x[a] < x[b]; });
  auto error = [&](std::size_t i) { return err[i]; };
  bool up = false, down = false;
  for (std::size_t k = 0; k + 1 < order.size(); ++k) {
    const std::size_t i = order[k], j = order[k + 1];
    const double step = y[j] - y[i];
    const double sigma = std::hypot(error(i), error(j));
    if (std::abs(step) > kTrendStepSigmas * sigma) (step > 0.0 ? up : down) = true;
  }
  if (up && down) return Trend::non_monotonic;
  if (up) return Trend::increasing;
  if (down) return Trend::decreasing;

  const double x_min = x[order.front()], x_max = x[order.back()];
  const bool logarithmic = x_min > 0.0 && x_max > 10.0 * x_min;
  std::vector<double> tx, ty, ts;
  for (std::size_t i : order) {
    tx.push_back(logarithmic ? std::log(x[i]) : x[i]);
    ty.push_back(y[i]);
    ts.push_back(error(i));
  }
  const LinearFit fit = fit_line(tx, ty, ts);
  const double slope_err = fit.slope_err * (fit.birge > 1.0 ? fit.birge : 1.0);
  if (std::isfinite(fit.slope) && std::isfinite(slope_err) && std::abs(fit.slope) > kTrendSlopeSigmas * slope_err)
    return fit.slope > 0.0 ? Trend::increasing : Trend::decreasing;
  return Trend::flat;
}

// ---------------------------------------------------------------------------------------------------------
// Shares and balance

ValueError component_share(ValueError part, ValueError rest) {
  const double total = part.value + rest.value;
  ValueError out;
  out.value = part.value / total;
  out.err = std::sqrt(rest.value * rest.value * part.err * part.err + part.value * part.value * rest.err * rest.err) /
            (total * total);
  return out;
}

BalanceCheck check_balance(double balance, double err) {
  BalanceCheck out{balance, err, kNaN, false};
  if (!std::isfinite(balance) || !std::isfinite(err) || err < 0.0) return out;
  out.z = err > 0.0 ? std::abs(balance) / err : (balance == 0.0 ? 0.0 : kInfinity);
  out.closed = std::abs(balance) <= kBalanceSigmas * err;
  return out;
}

// ---------------------------------------------------------------------------------------------------------
// Point parameters

namespace {

// One SQL column of a point parameter (a box has three).
struct ColumnAccess {
  std::string name;
  const RunParameter* parameter;
  std::size_t side;
  double get(const RunSpec& run) const { return parameter_value(run, *parameter, side); }
};

// The point columns of the runs table, in the order of the summary views.
const std::vector<ColumnAccess>& point_columns() {
  static const std::vector<ColumnAccess> columns = [] {
    std::vector<ColumnAccess> out;
    for (const RunParameter& p : run_parameters()) {
      if (!p.is_point()) continue;
      const std::vector<std::string> names = parameter_columns(p);
      for (std::size_t side = 0; side < names.size(); ++side) out.push_back({names[side], &p, side});
    }
    return out;
  }();
  return columns;
}

const ColumnAccess& column(std::string_view name) {
  for (const ColumnAccess& c : point_columns())
    if (c.name == name) return c;
  throw std::logic_error("analysis: no point column " + std::string(name));
}

std::vector<double> point_key(const RunSpec& point, std::span<const std::string_view> skip = {}) {
  std::vector<double> key;
  for (const ColumnAccess& c : point_columns())
    if (std::find(skip.begin(), skip.end(), c.name) == skip.end()) key.push_back(c.get(point));
  return key;
}

bool same_except(const RunSpec& a, const RunSpec& b, std::span<const std::string_view> skip) {
  for (const ColumnAccess& c : point_columns())
    if (std::find(skip.begin(), skip.end(), c.name) == skip.end() && !same_value(c.get(a), c.get(b))) return false;
  return true;
}

}  // namespace

const std::vector<PointParameter>& point_parameters() {
  static const std::vector<PointParameter> parameters = [] {
    std::vector<PointParameter> out;
    for (const RunParameter& p : run_parameters()) {
      if (!p.is_point()) continue;
      PointParameter point{p.column(), {}, &p};
      for (const ColumnAccess& c : point_columns())
        if (c.parameter == &p) point.columns.push_back(c.name);
      out.push_back(std::move(point));
    }
    return out;
  }();
  return parameters;
}

std::vector<double> parameter_values(const RunSpec& point, const PointParameter& parameter) {
  std::vector<double> values;
  for (std::string_view name : parameter.columns) values.push_back(column(name).get(point));
  return values;
}

// ---------------------------------------------------------------------------------------------------------
// Grid points

std::vector<GridPoint> grid_points(std::span<const RunSummary> runs) {
  struct Accumulator {
    GridPoint point;
    std::array<std::vector<double>, kQuantityCount> means, errs;
  };
  std::map<std::pair<std::int64_t, std::vector<double>>, Accumulator> points;
  for (const RunSummary& run : runs) {
    Accumulator& acc = points[{run.study_id, point_key(run.params)}];
    acc.point.study_id = run.study_id;
    acc.point.study = run.study;
    acc.point.params = run.params;
    acc.point.replicas += 1;
    if (run.status == run_status::not_converged) acc.point.not_converged += 1;
    for (std::size_t q = 0; q < kQuantityCount; ++q) {
      if (std::isnan(run.mean[q])) continue;
      acc.means[q].push_back(run.mean[q]);
      acc.errs[q].push_back(run.err[q]);
    }
  }

  std::vector<GridPoint> out;
  for (auto& [key, acc] : points) {
    GridPoint& p = acc.point;
    for (std::size_t q = 0; q < kQuantityCount; ++q) {
      const auto& m = acc.means[q];
      const auto& e = acc.errs[q];
      const double n = static_cast<double>(m.size());
      if (m.empty()) {
        p.mean[q] = p.err[q] = kNaN;
        continue;
      }
      p.mean[q] = std::accumulate(m.begin(), m.end(), 0.0) / n;
      if (m.size() == 1) {
        p.err[q] = e[0];
        continue;
      }
      double sum_sq = 0.0;
      for (double v : e) sum_sq += v * v;
      const double between = sample_stddev(m) / std::sqrt(n);
      const double within = std::sqrt(sum_sq) / n;
      p.err[q] = std::isfinite(within) ? std::max(between, within) : between;
    }
    out.push_back(std::move(p));
  }
  return out;
}

// ---------------------------------------------------------------------------------------------------------
// Transition

std::vector<Quantity> slope_quantities(Quantity requested) {
  std::vector<Quantity> out;
  for (Quantity q : {Quantity::sigma_xy, Quantity::sigma_yy, Quantity::P, requested, Quantity::coordination,
                     Quantity::mu_eff, Quantity::contact_time_number})
    if (std::find(out.begin(), out.end(), q) == out.end()) out.push_back(q);
  return out;
}

namespace {

std::vector<double> distinct_sorted(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  std::vector<double> out;
  for (double x : v)
    if (out.empty() || !same_value(out.back(), x)) out.push_back(x);
  return out;
}

}  // namespace

std::vector<TransitionFamily> analyze_transition(std::span<const GridPoint> points, Quantity quantity,
                                                 const CrossingOptions& options) {
  static constexpr std::array<std::string_view, 2> kGridColumns = {"C", "kstar"};
  std::map<std::vector<double>, std::vector<std::size_t>> groups;
  std::vector<std::vector<double>> group_order;
  for (std::size_t i = 0; i < points.size(); ++i) {
    auto key = point_key(points[i].params, kGridColumns);
    if (!groups.contains(key)) group_order.push_back(key);
    groups[key].push_back(i);
  }

  std::vector<TransitionFamily> families;
  for (const auto& key : group_order) {
    const std::vector<std::size_t>& members = groups[key];
    TransitionFamily family;
    family.fixed = points[members.front()].params;
    family.fixed.scene.volume_fraction = family.fixed.scene.kstar = 0.0;
    family.points = members.size();
    for (std::size_t i : members) family.not_converged_runs += static_cast<std::size_t>(points[i].not_converged);
    std::vector<double> ks, cs;
    for (std::size_t i : members) {
      ks.push_back(points[i].params.scene.kstar);
      cs.push_back(points[i].params.scene.volume_fraction);
    }
    family.kstars = distinct_sorted(ks);
    family.Cs = distinct_sorted(cs);
    if (family.kstars.size() < 2) continue;

    const auto qi = static_cast<std::size_t>(quantity);
    for (double k : family.kstars) {
      Curve curve{k, {}};
      for (std::size_t i : members)
        if (same_value(points[i].params.scene.kstar, k))
          curve.points.push_back({points[i].params.scene.volume_fraction, points[i].mean[qi], points[i].err[qi]});
      std::sort(curve.points.begin(), curve.points.end(),
                [](const CurvePoint& a, const CurvePoint& b) { return a.x < b.x; });
      family.curves.push_back(std::move(curve));
    }
    family.transition = estimate_transition(family.curves, options);

    for (Quantity q : slope_quantities(quantity)) {
      QuantitySlopes slopes{q, {}};
      const auto i_q = static_cast<std::size_t>(q);
      for (double C : family.Cs) {
        std::vector<double> x, y, e;
        for (std::size_t i : members)
          if (same_value(points[i].params.scene.volume_fraction, C)) {
            x.push_back(points[i].params.scene.kstar);
            y.push_back(points[i].mean[i_q]);
            e.push_back(points[i].err[i_q]);
          }
        RegimeSlope slope{C, fit_power_law(x, y, e), std::nullopt};
        if (slope.fit.line.points < 2 || !std::isfinite(slope.fit.exponent)) continue;
        if (const auto ex = regime_exponents(q))
          slope.regime = classify_regime(slope.fit.exponent, slope.fit.exponent_err, *ex);
        slopes.per_C.push_back(slope);
      }
      family.slopes.push_back(std::move(slopes));
    }
    families.push_back(std::move(family));
  }
  std::stable_sort(families.begin(), families.end(),
                   [](const TransitionFamily& a, const TransitionFamily& b) { return a.points > b.points; });
  return families;
}

// ---------------------------------------------------------------------------------------------------------
// Sensitivity

const std::vector<SensitivityIndicator>& sensitivity_indicators() {
  static const std::vector<SensitivityIndicator> indicators = {
      {"Gamma", Quantity::Gamma, std::nullopt},
      {"W", Quantity::W, std::nullopt},
      {"E", Quantity::E, std::nullopt},
      {"sigma_yy", Quantity::sigma_yy, std::nullopt},
      {"Gamma_f/Gamma", Quantity::Gamma_f, Quantity::Gamma_c},
      {"T_r/T", Quantity::T_r, Quantity::T_t},
      {"P_s/P", Quantity::P_s, Quantity::P_n},
      {"sigma_yy_contact/sigma_yy", Quantity::sigma_yy_contact, Quantity::sigma_yy_kinetic},
  };
  return indicators;
}

ValueError indicator_value(const GridPoint& point, const SensitivityIndicator& indicator) {
  if (!indicator.rest) return point.value(indicator.quantity);
  return component_share(point.value(indicator.quantity), point.value(*indicator.rest));
}

RunSpec reference_point(const std::string& base_json) {
  try {
    return run_spec_from_json(json::parse(base_json));
  } catch (const std::exception&) {
    return RunSpec{};
  }
}

SensitivityAnalysis analyze_sensitivity(std::span<const GridPoint> points, const RunSpec& reference) {
  SensitivityAnalysis out;
  for (std::size_t i = 0; i < points.size() && !out.reference; ++i)
    if (same_except(points[i].params, reference, {})) out.reference = i;
  if (!out.reference) return out;
  const std::size_t ref = *out.reference;

  for (const PointParameter& parameter : point_parameters()) {
    std::vector<std::size_t> members = {ref};
    for (std::size_t i = 0; i < points.size(); ++i)
      if (i != ref && same_except(points[i].params, reference, parameter.columns)) members.push_back(i);
    if (members.size() < 2) continue;
    const std::string_view first = parameter.columns.front();
    std::sort(members.begin(), members.end(), [&](std::size_t a, std::size_t b) {
      return column(first).get(points[a].params) < column(first).get(points[b].params);
    });
    SensitivitySeries series;
    series.parameter = std::string(parameter.name);
    series.reference_value = column(first).get(reference);
    series.points = members;
    for (std::size_t i : members) series.values.push_back(column(first).get(points[i].params));
    for (const SensitivityIndicator& indicator : sensitivity_indicators()) {
      std::vector<ValueError> values;
      std::vector<double> y, e;
      for (std::size_t i : members) {
        values.push_back(indicator_value(points[i], indicator));
        y.push_back(values.back().value);
        e.push_back(values.back().err);
      }
      series.trends.push_back(classify_trend(series.values, y, e));
      series.indicators.push_back(std::move(values));
    }
    out.series.push_back(std::move(series));
  }
  return out;
}

// ---------------------------------------------------------------------------------------------------------
// Balance

std::vector<RunBalance> run_balances(std::span<const RunEnergyBalance> runs) {
  std::vector<RunBalance> out;
  for (const RunEnergyBalance& run : runs)
    out.push_back({run.run_id, run.study_id, run.study, run.status, run.C, run.kstar, run.restitution, run.mu,
                   run.replica, check_balance(run.balance, run.err)});
  return out;
}

// ---------------------------------------------------------------------------------------------------------
// The commands

namespace {

// The exit statuses of docs/exit-status.md.
constexpr int kExitOk = 0;
constexpr int kExitFailed = 1;  // a store failure mid-work
constexpr int kExitUsage = 2;   // bad input, nothing done

// An open store and the studies to analyse, or the exit status of a failure already reported.
struct Session {
  std::unique_ptr<ResultsStore> store;
  std::vector<StudyRow> studies;
  int status = kExitOk;
  std::string command;
  bool warned = false;  // that the analyses are not recorded
};

// The store is opened read-only: analysing never creates, migrates or converts a file; the analyses row is
// written through ResultsStore::record_analysis().
Session open_session(const AnalyzeOptions& options, std::string_view command, std::ostream& err) {
  Session s;
  s.command = std::string(command);
  try {
    s.store = std::make_unique<ResultsStore>(options.db_path, StoreOptions{.read_only = true});
    s.studies = s.store->studies(options.study);
    if (options.study && s.studies.empty()) {
      std::string known;
      for (const StudyRow& study : s.store->studies()) known += (known.empty() ? "" : ", ") + study.name;
      err << fmt::format("shearstudy analyze {}: no study \"{}\" in {} (studies: {})\n", command, *options.study,
                         options.db_path, known.empty() ? "none" : known);
      s.status = kExitUsage;
      return s;
    }
  } catch (const std::exception& e) {
    err << fmt::format("shearstudy analyze {}: {}\n", command, e.what());
    s.status = kExitUsage;
  }
  return s;
}

// Records one analysis; a store that cannot take it (read-only, busy) gets a warning once, and the analysis
// printed stands.
void record(Session& s, std::ostream& err, std::string_view kind, std::int64_t study_id,
            std::optional<std::string_view> quantity, double C_t, double C_t_err, const json& result) {
  try {
    s.store->record_analysis(kind, study_id, quantity, C_t, C_t_err, result.dump());
  } catch (const StoreError& e) {
    if (!s.warned) err << fmt::format("shearstudy analyze {}: warning: not recorded in the analyses table ({})\n", s.command, e.what());
    s.warned = true;
  }
}

std::string with_err(ValueError v) { return table_number(v.value) + "+-" + table_number(v.err, 2); }

json fixed_parameters_json(const RunSpec& fixed) {
  json j = json::object();
  for (const PointParameter& p : point_parameters()) {
    if (p.name == "C" || p.name == "kstar") continue;
    const auto values = parameter_values(fixed, p);
    if (p.name == "n_dt")
      j["n_dt"] = static_cast<std::int64_t>(values[0]);
    else if (values.size() == 1)
      j[std::string(p.name)] = values[0];
    else
      j[std::string(p.name)] = values;
  }
  return j;
}

// "e = 0.7, mu = 0.5", then every other parameter that is not at its RunSpec default.
std::string describe_fixed(const RunSpec& fixed) {
  std::string out = fmt::format("e = {:g}, mu = {:g}", fixed.scene.restitution, fixed.scene.friction);
  const RunSpec defaults = RunSpec{};
  for (const PointParameter& p : point_parameters()) {
    if (p.name == "C" || p.name == "kstar" || p.name == "restitution" || p.name == "mu") continue;
    const auto v = parameter_values(fixed, p), d = parameter_values(defaults, p);
    bool differs = false;
    for (std::size_t i = 0; i < v.size(); ++i) differs |= !same_value(v[i], d[i]);
    if (!differs) continue;
    out += fmt::format(", {} = {:g}", p.name, v[0]);
    for (std::size_t i = 1; i < v.size(); ++i) out += fmt::format("x{:g}", v[i]);
  }
  return out;
}

std::string list(std::span<const double> v) {
  std::string out;
  for (double x : v) out += (out.empty() ? "" : ", ") + fmt::format("{:g}", x);
  return out;
}

json transition_family_json(const TransitionFamily& f) {
  json j;
  j["fixed"] = fixed_parameters_json(f.fixed);
  j["kstar"] = f.kstars;
  j["C"] = f.Cs;
  j["points"] = f.points;
  j["not_converged_runs"] = f.not_converged_runs;
  j["curves"] = json::array();
  for (const Curve& c : f.curves) {
    json curve{{"kstar", c.label}, {"C", json::array()}, {"mean", json::array()}, {"err", json::array()}};
    for (const CurvePoint& p : c.points) {
      curve["C"].push_back(p.x);
      curve["mean"].push_back(p.y);
      curve["err"].push_back(p.err);
    }
    j["curves"].push_back(curve);
  }
  j["crossings"] = json::array();
  for (const Crossing& c : f.transition.crossings)
    j["crossings"].push_back({{"kstar_a", c.label_a},
                              {"kstar_b", c.label_b},
                              {"C", c.x},
                              {"C_err", c.x_err},
                              {"C_err_statistical", c.x_err_statistical},
                              {"C_err_model", c.x_err_model},
                              {"interpolation", c.logarithmic ? "log" : "linear"},
                              {"probability", c.probability},
                              {"interval", {c.x_low, c.x_high}},
                              {"used", c.used}});
  j["C_t"] = {{"value", f.transition.C_t},
              {"err", f.transition.C_t_err},
              {"err_statistical", f.transition.C_t_err_statistical},
              {"err_model", f.transition.C_t_err_model},
              {"birge", f.transition.birge},
              {"err_independent", f.transition.C_t_err_independent},
              {"spread", f.transition.spread},
              {"crossings_used", f.transition.used}};
  j["slopes"] = json::object();
  for (const QuantitySlopes& s : f.slopes) {
    json rows = json::array();
    for (const RegimeSlope& r : s.per_C)
      rows.push_back({{"C", r.C},
                      {"exponent", r.fit.exponent},
                      {"exponent_err", r.fit.exponent_err},
                      {"chi2", r.fit.line.chi2},
                      {"dof", r.fit.line.dof},
                      {"birge", r.fit.line.birge},
                      {"points", r.fit.line.points},
                      {"regime", r.regime ? json(regime_name(*r.regime)) : json(nullptr)}});
    j["slopes"][std::string(quantity_name(s.quantity))] = rows;
  }
  return j;
}

void print_transition_family(std::ostream& out, const TransitionFamily& f, Quantity q) {
  const std::string_view name = quantity_name(q);
  out << fmt::format("\n  family {}: {} points, K* = {}; C = {}\n", describe_fixed(f.fixed), f.points, list(f.kstars),
                     list(f.Cs));
  if (f.not_converged_runs > 0)
    out << fmt::format("  {} of its runs stopped at max_strain before converging (their error bars are kept)\n",
                       f.not_converged_runs);
  const TransitionEstimate& t = f.transition;
  if (t.crossings.empty()) {
    out << fmt::format("  no crossings of {}(C) between the K* curves\n", name);
  } else {
    out << fmt::format("  crossings of {}(C), interpolated in ln {} where positive; err = statistical (+) model\n"
                       "  {:>10} {:>10} {:>9} {:>9} {:>9} {:>9} {:>6}  {:<16} {:<6} {}\n",
                       name, name, "K*_a", "K*_b", "C", "err", "stat", "model", "prob", "interval", "interp", "used");
    for (const Crossing& c : t.crossings)
      out << fmt::format("  {:>10g} {:>10g} {:>9.5f} {:>9} {:>9} {:>9} {:>6.3f}  {:<16} {:<6} {}\n", c.label_a,
                         c.label_b, c.x, table_number(c.x_err, 3), table_number(c.x_err_statistical, 3), table_number(c.x_err_model, 3),
                         c.probability, fmt::format("[{:g}, {:g}]", c.x_low, c.x_high),
                         c.logarithmic ? "log" : "linear", c.used ? "yes" : "no");
  }
  if (t.used > 0) {
    out << fmt::format("  C_t = {:.4f} +- {} (statistical {} from joint resampling, {} if the pairs were "
                       "independent; interpolation model {}; scaled by the Birge ratio {} of the crossings about "
                       "C_t when above 1); spread {} of {} crossings\n",
                       t.C_t, table_number(t.C_t_err, 2), table_number(t.C_t_err_statistical, 2), table_number(t.C_t_err_independent, 2),
                       table_number(t.C_t_err_model, 2), table_number(t.birge, 3), table_number(t.spread, 2), t.used);
    if (t.birge > 2.0)
      out << "  the crossings disagree beyond their errors: the curves do not cross at one C (the crossing drifts "
             "with K*, or the error bars are too small); C_t is then a summary, not a point\n";
  } else {
    out << "  C_t: no crossing reproduced by enough resamples\n";
  }

  out << "  exponents d ln y / d ln K* per C (weighted least squares in logarithms; error scaled by the Birge "
         "ratio when above 1)\n";
  for (const QuantitySlopes& s : f.slopes) {
    out << fmt::format("  {}\n  {:>8} {:>9} {:>8} {:>10}  {}\n", quantity_name(s.quantity), "C", "exponent", "err",
                       "chi2/dof", "regime");
    for (const RegimeSlope& r : s.per_C)
      out << fmt::format("  {:>8g} {:>9.4f} {:>8} {:>10}  {}\n", r.C, r.fit.exponent, table_number(r.fit.exponent_err, 2),
                         r.fit.line.dof > 0 ? fmt::format("{}/{}", table_number(r.fit.line.chi2, 3), r.fit.line.dof) : "-",
                         r.regime ? regime_name(*r.regime) : "");
  }
}

std::vector<GridPoint> points_of(std::span<const GridPoint> all, std::int64_t study_id) {
  std::vector<GridPoint> out;
  for (const GridPoint& p : all)
    if (p.study_id == study_id) out.push_back(p);
  return out;
}

// Whether any finished run of the points has a value of q (a quantity a study did not measure, such as
// contact_time_number without "contact_time": true, is NULL in every run).
bool measured(std::span<const GridPoint> points, Quantity q) {
  return std::any_of(points.begin(), points.end(),
                     [&](const GridPoint& p) { return !std::isnan(p.mean[static_cast<std::size_t>(q)]); });
}

std::string not_measured_text(const std::string& study, Quantity q) {
  return fmt::format("study \"{}\" never measured {}: none of its finished runs has a value of it{}", study,
                     quantity_name(q),
                     q == Quantity::contact_time_number ? " (a study measures it with \"contact_time\": true)" : "");
}

}  // namespace

int analyze_transition_command(const AnalyzeOptions& options, std::ostream& out, std::ostream& err) {
  const auto quantity = quantity_from_name(options.quantity);
  if (!quantity) {
    std::string names;
    for (const QuantityInfo& q : kQuantities) names += (names.empty() ? "" : ", ") + std::string(q.name);
    err << fmt::format("shearstudy analyze transition: unknown quantity \"{}\" (known: {})\n", options.quantity, names);
    return kExitUsage;
  }
  Session session = open_session(options, "transition", err);
  if (session.status) return session.status;
  try {
    const CrossingOptions crossing_options;
    const auto all = grid_points(session.store->finished_runs(options.study));
    // A quantity never measured has no crossings to find: that is bad input, not a result. Without --study,
    // the studies that measured it are analysed and the others named.
    std::vector<StudyRow> unmeasured;
    for (const StudyRow& study : session.studies) {
      const auto points = points_of(all, study.id);
      if (!points.empty() && !measured(points, *quantity)) unmeasured.push_back(study);
    }
    if (!unmeasured.empty() && (options.study || unmeasured.size() == session.studies.size())) {
      err << fmt::format("shearstudy analyze transition: {}\n", not_measured_text(unmeasured.front().name, *quantity));
      return kExitUsage;
    }
    std::erase_if(session.studies, [&](const StudyRow& study) {
      return std::any_of(unmeasured.begin(), unmeasured.end(), [&](const StudyRow& u) { return u.id == study.id; });
    });
    for (const StudyRow& study : unmeasured)
      if (!options.json) out << fmt::format("{} (left out)\n\n", not_measured_text(study.name, *quantity));
    json document{{"analysis", "transition"},
                  {"quantity", options.quantity},
                  {"resamples", crossing_options.resamples},
                  {"seed", crossing_options.seed},
                  {"min_probability", crossing_options.min_probability},
                  {"studies", json::array()}};
    for (const StudyRow& study : session.studies) {
      const auto points = points_of(all, study.id);
      const auto families = analyze_transition(points, *quantity, crossing_options);
      json section{{"study", study.name}, {"study_id", study.id}, {"families", json::array()}};
      for (const TransitionFamily& f : families) section["families"].push_back(transition_family_json(f));
      if (!options.json) {
        out << fmt::format("study \"{}\": transition of {} from {} grid points ({} joint resamples)\n", study.name,
                           options.quantity, points.size(), crossing_options.resamples);
        if (families.empty()) out << "  no family of points with two or more K* values\n";
        for (const TransitionFamily& f : families) print_transition_family(out, f, *quantity);
        out << "\n";
      }
      const double C_t = families.empty() ? kNaN : families.front().transition.C_t;
      const double C_t_err = families.empty() ? kNaN : families.front().transition.C_t_err;
      json row = section;
      row["analysis"] = "transition";
      row["quantity"] = options.quantity;
      record(session, err, "transition", study.id, options.quantity, C_t, C_t_err, row);
      document["studies"].push_back(std::move(section));
    }
    if (options.json) out << document.dump(2) << "\n";
  } catch (const std::exception& e) {
    err << fmt::format("shearstudy analyze transition: {}\n", e.what());
    return kExitFailed;
  }
  return kExitOk;
}

int analyze_sensitivity_command(const AnalyzeOptions& options, std::ostream& out, std::ostream& err) {
  Session session = open_session(options, "sensitivity", err);
  if (session.status) return session.status;
  try {
    const auto all = grid_points(session.store->finished_runs(options.study));
    json document{{"analysis", "sensitivity"}, {"studies", json::array()}};
    for (const StudyRow& study : session.studies) {
      const auto points = points_of(all, study.id);
      const RunSpec reference = reference_point(study.base);
      const SensitivityAnalysis analysis = analyze_sensitivity(points, reference);
      json section{{"study", study.name},
                   {"study_id", study.id},
                   {"reference", fixed_parameters_json(reference)},
                   {"reference_found", analysis.reference.has_value()},
                   {"parameters", json::array()}};
      section["reference"]["C"] = reference.scene.volume_fraction;
      section["reference"]["kstar"] = reference.scene.kstar;
      if (!options.json) {
        out << fmt::format("study \"{}\": sensitivity around C = {:g}, K* = {:g}, {} (the study's base)\n", study.name,
                           reference.scene.volume_fraction, reference.scene.kstar, describe_fixed(reference));
        if (!analysis.reference) out << "  no finished run at the reference state\n";
        else if (analysis.series.empty()) out << "  no parameter varied alone around the reference state\n";
      }
      const auto& indicators = sensitivity_indicators();
      for (const SensitivitySeries& s : analysis.series) {
        json p{{"parameter", s.parameter},
               {"reference_value", s.reference_value},
               {"values", s.values},
               {"replicas", json::array()},
               {"indicators", json::object()}};
        for (std::size_t i : s.points) p["replicas"].push_back(points[i].replicas);
        for (std::size_t k = 0; k < indicators.size(); ++k) {
          json values = json::array(), errs = json::array();
          for (const ValueError& v : s.indicators[k]) {
            values.push_back(v.value);
            errs.push_back(v.err);
          }
          p["indicators"][std::string(indicators[k].name)] = {
              {"mean", values}, {"err", errs}, {"trend", trend_name(s.trends[k])}};
        }
        section["parameters"].push_back(std::move(p));
        if (options.json) continue;
        out << fmt::format("\n  {} (reference {:g})\n  {:<26}", s.parameter, s.reference_value, "indicator");
        for (double v : s.values) out << fmt::format(" {:>17g}", v);
        out << fmt::format("  {}\n", "trend");
        for (std::size_t k = 0; k < indicators.size(); ++k) {
          out << fmt::format("  {:<26}", indicators[k].name);
          for (const ValueError& v : s.indicators[k]) out << fmt::format(" {:>17}", with_err(v));
          out << fmt::format("  {}\n", trend_name(s.trends[k]));
        }
      }
      if (!options.json) out << "\n";
      json row = section;
      row["analysis"] = "sensitivity";
      record(session, err, "sensitivity", study.id, std::nullopt, kNaN, kNaN, row);
      document["studies"].push_back(std::move(section));
    }
    if (options.json) out << document.dump(2) << "\n";
  } catch (const std::exception& e) {
    err << fmt::format("shearstudy analyze sensitivity: {}\n", e.what());
    return kExitFailed;
  }
  return kExitOk;
}

int analyze_balance_command(const AnalyzeOptions& options, std::ostream& out, std::ostream& err) {
  Session session = open_session(options, "balance", err);
  if (session.status) return session.status;
  try {
    const auto all = run_balances(session.store->energy_balances(options.study));
    json document{{"analysis", "balance"}, {"sigmas", kBalanceSigmas}, {"studies", json::array()}};
    for (const StudyRow& study : session.studies) {
      json runs = json::array();
      std::size_t checked = 0, not_closed = 0;
      std::string table;
      for (const RunBalance& b : all) {
        if (b.study_id != study.id) continue;
        ++checked;
        if (!b.check.closed) ++not_closed;
        runs.push_back({{"run_id", b.run_id},
                        {"C", b.C},
                        {"kstar", b.kstar},
                        {"restitution", b.restitution},
                        {"mu", b.mu},
                        {"replica", b.replica},
                        {"status", b.status},
                        {"balance", b.check.balance},
                        {"err", b.check.err},
                        {"z", b.check.z},
                        {"closed", b.check.closed}});
        table += fmt::format("  {:>6} {:>6g} {:>9g} {:>6g} {:>6g} {:>4} {:<14} {:>11} {:>9} {:>7}  {}\n", b.run_id,
                             b.C, b.kstar, b.restitution, b.mu, b.replica, b.status, table_number(b.check.balance, 3),
                             table_number(b.check.err, 2), table_number(b.check.z, 3), b.check.closed ? "" : "NOT CLOSED");
      }
      json section{{"study", study.name}, {"study_id", study.id}, {"runs_checked", checked},
                   {"not_closed", not_closed}, {"runs", runs}};
      if (!options.json) {
        out << fmt::format("study \"{}\": energy balance (W - Gamma) / W of {} finished runs; {} not closed within "
                           "{:g} error bars\n",
                           study.name, checked, not_closed, kBalanceSigmas);
        if (checked > 0)
          out << fmt::format("  {:>6} {:>6} {:>9} {:>6} {:>6} {:>4} {:<14} {:>11} {:>9} {:>7}\n", "run", "C", "K*",
                             "e", "mu", "rep", "status", "balance", "err", "z")
              << table;
        out << "\n";
      }
      json row = section;
      row["analysis"] = "balance";
      row["sigmas"] = kBalanceSigmas;
      record(session, err, "balance", study.id, std::nullopt, kNaN, kNaN, row);
      document["studies"].push_back(std::move(section));
    }
    if (options.json) out << document.dump(2) << "\n";
  } catch (const std::exception& e) {
    err << fmt::format("shearstudy analyze balance: {}\n", e.what());
    return kExitFailed;
  }
  return kExitOk;
}

int analyze_transition_command(const AnalyzeOptions& options) {
  return analyze_transition_command(options, std::cout, std::cerr);
}
int analyze_sensitivity_command(const AnalyzeOptions& options) {
  return analyze_sensitivity_command(options, std::cout, std::cerr);
}
int analyze_balance_command(const AnalyzeOptions& options) {
  return analyze_balance_command(options, std::cout, std::cerr);
}

}  // namespace shearstudy
