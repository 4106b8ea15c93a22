// The small numerics the analyses share: equality of grid values and the sample standard deviation. The analyses
// themselves are fits.cpp, regimes.cpp, balance.cpp, point_parameters.cpp, grid_points.cpp, transition.cpp,
// crossings.cpp and sensitivity.cpp; the choices behind each number are documented in analysis.h.
#include "engine/analysis/analysis.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace shearstudy {

namespace {

constexpr double kNaN = kAnalysisNaN;

}  // namespace

bool same_value(double a, double b) { return a == b || std::abs(a - b) <= 1e-9 * std::max(std::abs(a), std::abs(b)); }

bool same_values(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (!same_value(a[i], b[i])) return false;
  return true;
}

double sample_stddev(std::span<const double> v) {
  if (v.size() < 2) return kNaN;
  const double m = std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
  double s = 0.0;
  for (double x : v) s += (x - m) * (x - m);
  return std::sqrt(s / static_cast<double>(v.size() - 1));
}

}  // namespace shearstudy
