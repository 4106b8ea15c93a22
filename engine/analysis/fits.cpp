// The straight-line and power-law fits of analysis.h (weighted least squares; the Birge ratio of the scatter).
#include "engine/analysis/analysis.h"

#include <algorithm>
#include <cmath>

namespace shearstudy {

namespace {

constexpr double kNaN = kAnalysisNaN;

}  // namespace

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

}  // namespace shearstudy
