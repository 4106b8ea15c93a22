// Shares of a total through its two components, and the energy balance (W - Gamma) / W of a run against zero.
#include "engine/analysis/analysis.h"

#include <cmath>
#include <limits>

namespace shearstudy {

namespace {

constexpr double kNaN = kAnalysisNaN;
constexpr double kInfinity = std::numeric_limits<double>::infinity();

}  // namespace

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

}  // namespace shearstudy
