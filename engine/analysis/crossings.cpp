// The crossings of the K* curves: zero crossings of piecewise-linear differences, each pair's crossings placed in
// ln y or y with the interpolation model's error, and their joint resampling into C_t with its errors. The choices
// behind each number are documented in analysis.h.
#include "engine/analysis/analysis.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <numeric>
#include <utility>

#include "sim/random.h"

namespace shearstudy {

namespace {

constexpr double kNaN = kAnalysisNaN;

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

}  // namespace shearstudy
