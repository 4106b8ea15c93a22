// Regime labels of an exponent against K* (inertial, quasi-static) and trend labels of a series against a varied
// parameter, with the rules of analysis.h.
#include "engine/analysis/analysis.h"

#include <algorithm>
#include <cmath>

namespace shearstudy {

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

}  // namespace shearstudy
